//! The local worker pool: `--jobs N` child processes `saltus run --resume RUNDIR --threads T
//! --quiet`, each in its own process group with its output in `RUNDIR/run.log`.
//!
//! Interrupts: the caller counts SIGINT/SIGTERM in an atomic counter. At the first, the
//! pool stops launching runs and forwards SIGINT to every child (which checkpoints and exits
//! 4); at the second it kills them (their last checkpoint remains). Either way it waits for
//! the children, records their states and rewrites the manifest before it returns.

use std::collections::{BTreeMap, VecDeque};
use std::fs::OpenOptions;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use crate::dir::{Lock, Manifest};
use crate::state::{State, read_state, write_status};
use crate::{CampaignError, io_err};

/// Options of a local sweep.
#[derive(Debug, Clone)]
pub struct LocalOptions {
    /// The `saltus` binary.
    pub binary: PathBuf,
    /// Runs at once.
    pub jobs: usize,
    /// Threads per run.
    pub threads: usize,
    /// Run failed runs again.
    pub retry_failed: bool,
}

/// What happened to one run, for progress output.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// A run was launched (`resumed`: from a checkpoint).
    Started {
        /// Run id.
        id: String,
        /// Resumed from a checkpoint.
        resumed: bool,
    },
    /// A run's process ended.
    Ended {
        /// Run id.
        id: String,
        /// Its state now.
        state: State,
        /// Why.
        reason: String,
        /// Wall seconds of this process.
        wall: f64,
    },
}

/// Counts for a progress line.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Progress {
    /// Runs in the campaign.
    pub total: usize,
    /// Done.
    pub done: usize,
    /// Failed.
    pub failed: usize,
    /// Unstable.
    pub unstable: usize,
    /// Running now.
    pub running: usize,
    /// Still to run.
    pub pending: usize,
    /// Estimated seconds to the end (from the cost of the runs finished so far).
    pub eta: Option<f64>,
    /// An interrupt was received.
    pub stopping: bool,
}

/// How a local sweep ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// The final counts.
    pub progress: Progress,
    /// Stopped by an interrupt.
    pub interrupted: bool,
    /// Runs worked on by another process (not launched).
    pub busy_elsewhere: Vec<String>,
}

struct Active {
    id: String,
    child: Child,
    started: Instant,
    sim_time: Option<f64>,
}

fn signal(child: &Child, sig: nix::sys::signal::Signal) {
    if let Ok(pid) = i32::try_from(child.id()) {
        let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid), sig);
    }
}

/// The last line of `run.log` that reports an error.
fn last_error(log: &Path) -> Option<String> {
    let text = std::fs::read_to_string(log).ok()?;
    text.lines()
        .rev()
        .find(|l| l.contains("error"))
        .map(|l| l.trim().to_string())
}

/// Runs every pending run of campaign directory `dir` (prepared by [`crate::prepare`]).
pub fn run_local(
    dir: &Path,
    opts: &LocalOptions,
    interrupts: &AtomicUsize,
    on_event: &mut dyn FnMut(&Event),
    on_progress: &mut dyn FnMut(&Progress),
) -> Result<Outcome, CampaignError> {
    let _lock = Lock::acquire(dir)?;
    let mut manifest = Manifest::read(dir)?;
    manifest.refresh(dir)?;
    let cost: BTreeMap<String, f64> = manifest
        .runs
        .iter()
        .map(|r| (r.id.clone(), r.cost()))
        .collect();
    let checkpoint_every: BTreeMap<String, f64> = manifest
        .runs
        .iter()
        .map(|r| (r.id.clone(), r.checkpoint_every))
        .collect();
    let mut busy_elsewhere = Vec::new();
    let mut todo: VecDeque<String> = VecDeque::new();
    // runs queued in a Slurm job array of this directory are left to it
    let queued = crate::slurm::queued_runs(dir);
    for r in &manifest.runs {
        match r.state {
            State::Pending | State::Failed if queued.contains(&r.id) => {
                busy_elsewhere.push(r.id.clone())
            }
            State::Pending => todo.push_back(r.id.clone()),
            State::Failed if opts.retry_failed => todo.push_back(r.id.clone()),
            State::Running => busy_elsewhere.push(r.id.clone()),
            _ => {}
        }
    }
    let host = crate::hostname();
    let mut active: Vec<Active> = Vec::new();
    let start = Instant::now();
    let mut finished_cost = 0.0;
    let mut forwarded = 0usize;
    let mut last_tick = Instant::now() - Duration::from_secs(10);
    let jobs = opts.jobs.max(1);
    loop {
        let n_int = interrupts.load(Ordering::SeqCst);
        if n_int > forwarded {
            for a in &active {
                signal(
                    &a.child,
                    if n_int >= 2 {
                        nix::sys::signal::Signal::SIGKILL
                    } else {
                        nix::sys::signal::Signal::SIGINT
                    },
                );
            }
            forwarded = n_int;
        }
        let stopping = n_int > 0;
        while !stopping && active.len() < jobs {
            let Some(id) = todo.pop_front() else { break };
            let rd = dir.join("runs").join(&id);
            let before = read_state(&rd, checkpoint_every[&id], &host);
            let log = OpenOptions::new()
                .create(true)
                .append(true)
                .open(rd.join("run.log"))
                .map_err(|e| io_err(&rd.join("run.log"), e))?;
            let err = log.try_clone().map_err(|e| io_err(&rd, e))?;
            let spawned = Command::new(&opts.binary)
                .arg("run")
                .arg("--resume")
                .arg(&rd)
                .arg("--threads")
                .arg(opts.threads.max(1).to_string())
                .arg("--quiet")
                .stdin(Stdio::null())
                .stdout(log)
                .stderr(err)
                .process_group(0)
                .spawn();
            let child = match spawned {
                Ok(c) => c,
                Err(e) => {
                    // the others go on; this run is marked with the reason
                    let reason = format!("cannot start {}: {e}", opts.binary.display());
                    write_status(&rd, "failed", &reason, before.sim_time)?;
                    manifest.refresh_run(dir, &id);
                    manifest.write(dir)?;
                    on_event(&Event::Ended {
                        id,
                        state: State::Failed,
                        reason,
                        wall: 0.0,
                    });
                    continue;
                }
            };
            on_event(&Event::Started {
                id: id.clone(),
                resumed: before.has_checkpoint,
            });
            active.push(Active {
                id,
                child,
                started: Instant::now(),
                sim_time: before.sim_time,
            });
        }
        // reap
        let mut k = 0;
        while k < active.len() {
            let status = active[k].child.try_wait().map_err(|e| io_err(dir, e))?;
            let Some(status) = status else {
                k += 1;
                continue;
            };
            let a = active.swap_remove(k);
            let rd = dir.join("runs").join(&a.id);
            let mut st = read_state(&rd, checkpoint_every[&a.id], &host);
            let terminal_written =
                matches!(st.state, State::Done | State::Unstable | State::Failed)
                    || (st.state == State::Pending && st.reason.starts_with("interrupted"));
            if !terminal_written {
                let (state, reason) = match (status.code(), status.signal()) {
                    (Some(0), _) => ("failed", "exited 0 without a final status.json".to_string()),
                    (Some(3), _) => ("unstable", "exit code 3 (unstable)".to_string()),
                    (Some(4), _) => ("interrupted", "exit code 4".to_string()),
                    (Some(c), _) => (
                        "failed",
                        format!(
                            "exit code {c}: {}",
                            last_error(&rd.join("run.log")).unwrap_or_else(|| "see run.log".into())
                        ),
                    ),
                    (None, Some(sig)) => ("interrupted", format!("killed by signal {sig}")),
                    (None, None) => ("interrupted", "ended without an exit code".to_string()),
                };
                write_status(&rd, state, &reason, st.sim_time)?;
                st = read_state(&rd, checkpoint_every[&a.id], &host);
            }
            // a run that stopped resumably by itself (its wall-clock limit) and made
            // progress goes on in this sweep
            if st.state == State::Pending
                && !stopping
                && st.sim_time.unwrap_or(0.0) > a.sim_time.unwrap_or(0.0)
            {
                todo.push_back(a.id.clone());
            }
            if st.state.is_final() || st.state == State::Failed {
                finished_cost += cost[&a.id];
            }
            on_event(&Event::Ended {
                id: a.id.clone(),
                state: st.state,
                reason: st.reason.clone(),
                wall: a.started.elapsed().as_secs_f64(),
            });
            manifest.refresh_run(dir, &a.id);
            manifest.write(dir)?;
        }
        let done_looping = active.is_empty() && (stopping || todo.is_empty());
        if done_looping || last_tick.elapsed() >= Duration::from_secs(1) {
            last_tick = Instant::now();
            let mut p = Progress {
                total: manifest.runs.len(),
                stopping,
                ..Default::default()
            };
            for r in &manifest.runs {
                let running = active.iter().any(|a| a.id == r.id);
                match r.state {
                    _ if running => p.running += 1,
                    State::Done => p.done += 1,
                    State::Failed => p.failed += 1,
                    State::Unstable => p.unstable += 1,
                    State::Running => p.running += 1,
                    State::Pending => p.pending += 1,
                }
            }
            let remaining: f64 = todo.iter().map(|id| cost[id]).sum::<f64>()
                + active.iter().map(|a| 0.5 * cost[&a.id]).sum::<f64>();
            if finished_cost > 0.0 {
                p.eta = Some(start.elapsed().as_secs_f64() * remaining / finished_cost);
            }
            on_progress(&p);
            if done_looping {
                manifest.refresh(dir)?;
                return Ok(Outcome {
                    progress: p,
                    interrupted: stopping,
                    busy_elsewhere,
                });
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}
