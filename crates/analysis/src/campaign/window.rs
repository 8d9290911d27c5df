//! A common averaging window over a run's sampled series (`saltus analyze --window`):
//! [`TimeSeries`] (a run's `timeseries.csv`) and [`RunRecord::rewindow`].

use serde::{Deserialize, Serialize};

use super::{RunRecord, ValueErr, transport_ceased};
use crate::AnalysisError;

/// A common averaging window of [`RunRecord::rewindow`]: t0 ≤ t − origin ≤ t1 (√(d/g̃)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Window {
    /// Start, counted from `origin` (√(d/g̃)).
    pub t0: f64,
    /// End, counted from `origin` (√(d/g̃)).
    pub t1: f64,
    /// The simulated time the window counts from: 0, or with `from_start` the run's start
    /// of averaging (its first sample) (√(d/g̃)).
    pub origin: f64,
    /// Whether the window counts from the run's start of averaging.
    pub from_start: bool,
}

/// The sampled series of a run's averaging window, as its `timeseries.csv` holds them:
/// time t (√(d/g̃)), Q (ρp d √(g̃d)), τ_g(0) (ρp g̃ d) and M0 (ρp d) per sample.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TimeSeries {
    /// Sample times (√(d/g̃)), ascending.
    pub t: Vec<f64>,
    /// Q (ρp d √(g̃d)).
    pub q: Vec<f64>,
    /// τ_g(0) (ρp g̃ d).
    pub tau_g0: Vec<f64>,
    /// M0 (ρp d).
    pub m0: Vec<f64>,
}

/// Fewest samples in a window for [`RunRecord::rewindow`]: blocking
/// ([`crate::stats::batch_means_converged`]) needs at least two levels of 8 blocks.
pub const WINDOW_MIN_SAMPLES: usize = 16;

impl TimeSeries {
    /// Parses a run's `timeseries.csv`: a header whose columns start `t [`, `Q [`, then
    /// `tau_g0 [` and `M0 [` (found by name), and one sample per line.
    pub fn parse(text: &str) -> Result<Self, AnalysisError> {
        let mut lines = text.lines();
        let header: Vec<&str> = lines
            .next()
            .ok_or(AnalysisError::Csv {
                line: 1,
                reason: "empty file: expected the header of timeseries.csv".into(),
            })?
            .split(',')
            .collect();
        let col = |name: &str| {
            header
                .iter()
                .position(|h| h.starts_with(name))
                .ok_or_else(|| AnalysisError::Csv {
                    line: 1,
                    reason: format!(
                        "no column starting {name:?} in the header {header:?} (timeseries.csv \
                         has t, Q, Q+, tau_g0, M0)"
                    ),
                })
        };
        let cols = [col("t [")?, col("Q [")?, col("tau_g0 [")?, col("M0 [")?];
        let mut s = Self::default();
        for (k, l) in lines.enumerate() {
            if l.trim().is_empty() {
                continue;
            }
            let f: Vec<&str> = l.split(',').collect();
            let mut v = [0.0; 4];
            for (x, &c) in v.iter_mut().zip(&cols) {
                *x = f
                    .get(c)
                    .and_then(|x| x.trim().parse::<f64>().ok())
                    .ok_or_else(|| AnalysisError::Csv {
                        line: k as u64 + 2,
                        reason: format!("column {} of {l:?} is not a number", c + 1),
                    })?;
            }
            if !v[0].is_finite() {
                return Err(AnalysisError::Csv {
                    line: k as u64 + 2,
                    reason: format!("time {} is not finite", v[0]),
                });
            }
            if s.t.last().is_some_and(|&t| v[0] <= t) {
                return Err(AnalysisError::Csv {
                    line: k as u64 + 2,
                    reason: format!("time {} does not follow {}", v[0], s.t[s.t.len() - 1]),
                });
            }
            s.t.push(v[0]);
            s.q.push(v[1]);
            s.tau_g0.push(v[2]);
            s.m0.push(v[3]);
        }
        Ok(s)
    }
}

impl RunRecord {
    /// Re-averages Q, τ_g(0) and M0 over the samples of `series` with t0 ≤ t − origin ≤ t1
    /// (√(d/g̃)), with the batch-means error by blocking
    /// ([`crate::stats::batch_means_converged`]), for comparing runs over one common window
    /// (`saltus analyze --window`). `from_start`: the origin is the run's start of averaging
    /// (its first sample), so that runs whose beds settled at different times are compared
    /// at the same age of the flow; otherwise 0 (absolute simulated time). Also from the
    /// window: `q_last_quarter` (the mean Q of its last [`super::CEASED_TAIL`]), `ceased_reported`
    /// ([`transport_ceased`]), `stationary` (the runs' own test over all of the window's
    /// samples, [`crate::equilibrium::assess_whole`]: no transient is dropped, since the
    /// whole window is averaged), `t_stationary` and `averaged_kept` (its first sample and
    /// its span). A sample within a quarter sampling interval of an edge counts as inside.
    /// Errors when the window is not finite and ordered, when the series does not cover it
    /// (its first sample more than one sampling interval after the window's start, or its
    /// last more than one before the window's end), when it holds fewer than
    /// [`WINDOW_MIN_SAMPLES`] samples or has a gap, or when a sample inside it is not
    /// finite.
    pub fn rewindow(
        &mut self,
        series: &TimeSeries,
        t0: f64,
        t1: f64,
        from_start: bool,
    ) -> Result<(), AnalysisError> {
        if !(t0.is_finite() && t1.is_finite() && t0 < t1) {
            return Err(AnalysisError::Window(format!(
                "{t0}:{t1}: a window t0:t1 needs finite times with t0 < t1"
            )));
        }
        let n_all = series.t.len();
        if n_all < WINDOW_MIN_SAMPLES {
            return Err(AnalysisError::Window(format!(
                "the series has only {n_all} samples (a window needs at least \
                 {WINDOW_MIN_SAMPLES})"
            )));
        }
        let origin = if from_start { series.t[0] } else { 0.0 };
        let (first, last) = (series.t[0], series.t[n_all - 1]);
        // the sampling interval: uniform in a run's series, each sample within dt/2 of it
        let step = (last - first) / (n_all - 1) as f64;
        let (a, b) = (origin + t0, origin + t1);
        // covered: the series starts at most one interval after the window's start and ends
        // at most one before its end (1 % of an interval of slack for the samples' timing)
        let slack = 1.01 * step;
        if first > a + slack || last < b - slack {
            return Err(AnalysisError::Window(format!(
                "the series covers t = {first}-{last}, not the whole window t = {a}-{b} \
                 (a run is averaged over the whole window or left out)"
            )));
        }
        // a sample within a quarter interval of an edge counts as on it: a sample's time is
        // the grid's to within dt/2, and dt differs between the runs compared
        let edge = 0.25 * step;
        let inside: Vec<usize> = (0..n_all)
            .filter(|&k| {
                let t = series.t[k] - origin;
                t >= t0 - edge && t <= t1 + edge
            })
            .collect();
        if inside.len() < WINDOW_MIN_SAMPLES {
            return Err(AnalysisError::Invalid {
                field: "window (samples inside it)",
                value: inside.len() as f64,
                allowed: "at least 16 samples of timeseries.csv inside the window",
            });
        }
        if let Some(w) = inside
            .windows(2)
            .find(|w| series.t[w[1]] - series.t[w[0]] > 1.5 * step)
        {
            return Err(AnalysisError::Window(format!(
                "the series has a gap from t = {} to {} inside the window (samples every {step})",
                series.t[w[0]], series.t[w[1]]
            )));
        }
        for (name, x) in [
            ("Q", &series.q),
            ("tau_g0", &series.tau_g0),
            ("M0", &series.m0),
        ] {
            if let Some(&k) = inside.iter().find(|&&k| !x[k].is_finite()) {
                return Err(AnalysisError::Csv {
                    line: k as u64 + 2,
                    reason: format!(
                        "{name} = {} at t = {} inside the window: every sample there must be finite",
                        x[k], series.t[k]
                    ),
                });
            }
        }
        let pick = |x: &[f64]| inside.iter().map(|&k| x[k]).collect::<Vec<f64>>();
        let (q, tg, m0) = (pick(&series.q), pick(&series.tau_g0), pick(&series.m0));
        let ve = |x: &[f64]| {
            crate::stats::batch_means_converged(x).map(|(value, error)| ValueErr {
                value,
                error: Some(error),
            })
        };
        let (w_first, w_last) = (series.t[inside[0]], series.t[inside[inside.len() - 1]]);
        let n = q.len();
        self.q = ve(&q);
        self.tau_g0 = ve(&tg);
        self.m0 = Some(m0.iter().sum::<f64>() / n as f64);
        self.q_last_quarter = Some(super::tail_mean(&q));
        self.ceased_reported = transport_ceased(&q);
        // the whole window is averaged, so the whole window is tested (no transient dropped)
        self.stationary = crate::equilibrium::assess_whole(&q).map(|e| e.stationary);
        self.t_stationary = Some(w_first);
        self.averaged_kept = Some(w_last - w_first);
        self.window = Some(Window {
            t0,
            t1,
            origin,
            from_start,
        });
        Ok(())
    }

    /// Whether this run was re-averaged over a common window ([`RunRecord::rewindow`], which
    /// requires the window covered) and stopped after it or is still going: then its status
    /// (interrupted, running, or failed: an error stopped it, e.g. an output it could not
    /// write, and its series is that of its last checkpoint) does not keep it out of the
    /// analysis, since the window's coverage is checked against that series. An unstable
    /// run is never used.
    pub fn covers_its_window(&self) -> bool {
        self.window.is_some()
            && matches!(self.status.as_str(), "interrupted" | "running" | "failed")
    }
}
