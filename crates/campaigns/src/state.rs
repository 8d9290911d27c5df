//! Run states read from the run directories themselves (`status.json`, else
//! `summary.json`), so that local sweeps, Slurm array tasks and `saltus sweep status` agree
//! without any accounting database.

use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// A run's state in the manifest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum State {
    /// Not started, or stopped resumably (interrupted, stale): a sweep runs it.
    Pending,
    /// A live process works on it.
    Running,
    /// Finished (at its duration or target error).
    Done,
    /// An error stopped it (reason says which).
    Failed,
    /// Numerical instability (reason says what, where, when).
    Unstable,
}

impl State {
    /// The manifest's word.
    pub fn as_str(&self) -> &'static str {
        match self {
            State::Pending => "pending",
            State::Running => "running",
            State::Done => "done",
            State::Failed => "failed",
            State::Unstable => "unstable",
        }
    }
    /// Finished for good: never redone (done, unstable).
    pub fn is_final(&self) -> bool {
        matches!(self, State::Done | State::Unstable)
    }
}

/// A run's state with what is known about it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunState {
    /// The state.
    pub state: State,
    /// Why (the run's own reason, or how the state was inferred).
    pub reason: String,
    /// Simulated time reached (√(d/g̃)), if known.
    pub sim_time: Option<f64>,
    /// Whether a checkpoint exists (a pending run resumes from it).
    pub has_checkpoint: bool,
    /// summary.json's `equilibration.stationary`, if the run reports it.
    pub stationary: Option<bool>,
    /// Process id of a running run.
    pub pid: Option<i64>,
    /// Host of a running run.
    pub host: Option<String>,
}

fn read_json(path: &Path) -> Option<Value> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

/// A `running` status counts as stale (its process gone) when it was not updated for this
/// many seconds: about three checkpoint intervals plus a minute (the contract).
pub fn stale_after(checkpoint_every: f64) -> f64 {
    3.0 * checkpoint_every + 60.0
}

/// Reads the state of run directory `dir`. `checkpoint_every` is the run's wall-clock
/// checkpoint interval (s), for staleness; `host` this machine's name: a `running` run of
/// this host whose process is gone is pending at once.
pub fn read_state(dir: &Path, checkpoint_every: f64, host: &str) -> RunState {
    let has_checkpoint = dir.join("checkpoint.bin").exists();
    let status = read_json(&dir.join("status.json"));
    // summary.json (large: it holds the error-versus-time records) only when it can matter:
    // a final state's stationarity, or no status.json at all
    let final_state = status.as_ref().is_some_and(|v| {
        matches!(
            v.get("state").and_then(Value::as_str),
            Some("finished" | "unstable")
        )
    });
    let summary = if status.is_none() || final_state {
        read_json(&dir.join("summary.json"))
    } else {
        None
    };
    let stationary = summary
        .as_ref()
        .and_then(|s| s.get("equilibration")?.get("stationary")?.as_bool());
    let mut st = RunState {
        state: State::Pending,
        reason: "not started".into(),
        sim_time: None,
        has_checkpoint,
        stationary,
        pid: None,
        host: None,
    };
    if let Some(v) = status {
        let word = v.get("state").and_then(Value::as_str).unwrap_or("");
        let reason = v
            .get("reason")
            .and_then(Value::as_str)
            .unwrap_or("")
            .to_string();
        st.sim_time = v.get("sim_time").and_then(Value::as_f64);
        st.pid = v.get("pid").and_then(Value::as_i64);
        st.host = v.get("host").and_then(Value::as_str).map(str::to_string);
        let updated = v.get("updated_unix").and_then(Value::as_f64).unwrap_or(0.0);
        match word {
            "finished" => {
                st.state = State::Done;
                st.reason = reason;
            }
            "unstable" => {
                st.state = State::Unstable;
                st.reason = reason;
            }
            "failed" => {
                st.state = State::Failed;
                st.reason = reason;
            }
            "interrupted" => {
                st.state = State::Pending;
                st.reason = format!("interrupted ({reason}); resumes from its checkpoint");
            }
            "running" => {
                let age = crate::now_unix() - updated;
                let gone =
                    st.host.as_deref() == Some(host) && !st.pid.is_some_and(crate::pid_alive);
                if gone {
                    st.state = State::Pending;
                    st.reason = format!(
                        "was running (pid {}) but its process is gone; resumes from its checkpoint",
                        st.pid.unwrap_or(0)
                    );
                } else if age > stale_after(checkpoint_every) {
                    st.state = State::Pending;
                    st.reason = format!(
                        "stale: status not updated for {age:.0} s (> {:.0} s); resumes from its checkpoint",
                        stale_after(checkpoint_every)
                    );
                } else {
                    st.state = State::Running;
                    st.reason = format!(
                        "pid {} on {}",
                        st.pid.unwrap_or(0),
                        st.host.as_deref().unwrap_or("?")
                    );
                }
            }
            other => {
                st.reason = format!("unknown status.json state '{other}'");
            }
        }
        return st;
    }
    if let Some(s) = &summary {
        match s.get("status").and_then(Value::as_str) {
            Some("finished") => {
                st.state = State::Done;
                st.reason = s
                    .get("stop_reason")
                    .and_then(Value::as_str)
                    .unwrap_or("finished")
                    .into();
            }
            Some("unstable") => {
                st.state = State::Unstable;
                st.reason = s
                    .get("stop_reason")
                    .and_then(Value::as_str)
                    .unwrap_or("unstable")
                    .into();
            }
            _ => st.reason = "has partial outputs; resumes from its checkpoint".into(),
        }
        st.sim_time = s
            .get("time")
            .and_then(|t| t.get("simulated")?.get("value")?.as_f64());
    }
    st
}

/// Writes `status.json` for a run whose process ended without leaving a final state (it
/// was killed, or crashed before writing one). Same fields as `saltus run` writes.
pub fn write_status(
    dir: &Path,
    state: &str,
    reason: &str,
    sim_time: Option<f64>,
) -> Result<(), crate::CampaignError> {
    let v = serde_json::json!({
        "state": state, "reason": reason, "sim_time": sim_time,
        "updated_unix": crate::now_unix(), "pid": std::process::id(), "host": crate::hostname(),
        "saltus_version": env!("CARGO_PKG_VERSION"), "written_by": "saltus sweep (the run's process ended without a final state)",
    });
    crate::write_atomic(
        &dir.join("status.json"),
        &serde_json::to_string_pretty(&v).unwrap_or_default(),
    )
}
