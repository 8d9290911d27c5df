//! The run's schedule, its error records, why it stopped, and the callbacks of a running
//! simulation.

use serde::Serialize;

use saltus_dem_core::Grains;

use crate::CouplingError;

/// Run phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Before averaging.
    SpinUp,
    /// Collecting statistics.
    Averaging,
    /// Finished.
    Done,
}

/// One error-versus-run-time record.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ErrorRecord {
    /// Simulated time (√(d/g̃)).
    pub time: f64,
    /// Averaging time so far (√(d/g̃)).
    pub averaged: f64,
    /// Wall-clock seconds since the run began (including earlier segments of a resumed run).
    pub wall: f64,
    /// Samples so far.
    pub samples: usize,
    /// Running mean of Q (ρp d √(g̃d)) and its standard error.
    pub q: (f64, f64),
    /// Running mean of τ_g(0) (ρp g̃ d) and its standard error.
    pub tau_g0: (f64, f64),
    /// Running mean of M0 (ρp d) and its standard error.
    pub m0: (f64, f64),
    /// Instantaneous Q now (ρp d √(g̃d)), also during spin-up.
    pub q_now: f64,
}

/// Schedule of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clock {
    /// Phase.
    pub phase: Phase,
    /// When averaging starts.
    pub t_average: f64,
    /// When the run ends at the latest.
    pub t_end: f64,
    /// Next statistics sample.
    pub next_sample: f64,
    /// Next report.
    pub next_report: f64,
    /// Next VTK snapshot.
    pub next_snapshot: f64,
    /// Next simulated-time checkpoint.
    pub next_checkpoint: f64,
    /// Snapshots written.
    pub snapshots: u64,
    /// Wall seconds of earlier segments (resumed runs).
    pub wall_before: f64,
}

/// Why a run stopped.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// Still running (intermediate outputs written at a checkpoint).
    Running,
    /// Averaging duration reached.
    Duration,
    /// Target error reached.
    TargetError,
    /// Wall-clock limit reached.
    WallClock,
    /// Stopped by the caller.
    Interrupted,
    /// Numerical instability (what, where, when).
    Unstable(String),
    /// An output written through [`Control`] (a checkpoint or a snapshot) failed, e.g. a
    /// full disk: not an instability. The run stopped inside a step of its loop, so the
    /// simulation's own state is not a point to resume from; resume from the last
    /// checkpoint the `Control` wrote, once the cause is fixed.
    OutputFailed(String),
}

/// Callbacks of a running simulation (progress, outputs); all have no-op defaults.
pub trait Control {
    /// After each report interval.
    fn report(&mut self, _rec: &ErrorRecord, _phase: Phase, _t_end: f64) {}
    /// A snapshot is due at simulated time `t`.
    fn snapshot(&mut self, _index: u64, _t: f64, _grains: &Grains) -> Result<(), CouplingError> {
        Ok(())
    }
    /// Whether a checkpoint should be written now. Asked after every stretch of steps,
    /// between fluid updates or not: at every event and at least every
    /// max(2·10⁶ / grains, 1) steps; not asked when a simulated-time checkpoint
    /// (`outputs.checkpoint_every_time`) is written anyway.
    fn checkpoint_due(&mut self, _wall: f64) -> bool {
        false
    }
    /// Write a checkpoint of these bytes; `report` is the run so far (for outputs).
    fn checkpoint(
        &mut self,
        _bytes: &[u8],
        _report: &crate::output::RunReport,
    ) -> Result<(), CouplingError> {
        Ok(())
    }
    /// Return true to stop the run at the next event.
    fn interrupted(&self) -> bool {
        false
    }
}

impl Control for () {}
