//! Campaign analysis as functions of run summaries (no simulation needed): each run's
//! `summary.json` is read into a compact [`RunRecord`]; runs are grouped per condition
//! (s, Ga, Kn, drag law); per condition the cessation threshold is extrapolated two ways —
//! τ_t from the seed's eq. (taug), τ_g(0) = τ − τ_t, and Θ_t from Q(Θ) with the law's form
//! Q = c1(u*² − u*t²) + c2(u*² − u*t²)² — and the regime is read from the hop height at the
//! threshold. Tables (CSV, JSON) and figures (PNG, SVG) follow.
//!
//! Internal units (d = g̃ = ρp = 1): τ = Θ, u* = √(sΘ), Q in ρp d √(g̃d); "+" units use
//! ρp, g̃, ν: u*⁺ = √(Θ s d⁺), and s^{-1/3} Q⁺/d⁺^{3/2} = s^{-1/3} Q.
//!
//! **Which runs enter the fits.** A run is used when it finished (`status` "finished"),
//! reports Q and τ_g(0), is not flagged "never stationary" (`equilibration.stationary`
//! false) and its transport did not cease. Transport counts as **ceased** when the summary
//! says so (`transport_ceased`, the run's own test on its full Q series: [`transport_ceased`];
//! for summaries without it, the same test on the tail reconstructed from the running means
//! in `error_vs_time`), or Q ≤ 0. Separately, a run whose Q is within 2 σ_Q of 0 is left out
//! as **no measurable transport** (a creeping or resting bed: its τ_g(0) ≈ τ). Eq. (taug)
//! holds for continuous transport only: a resting bed carries the whole stress and would drag
//! τ_t to 0.
//!
//! **Fits.** Slope fixed at 1 (the seed's method): τ_t = Σ w_i (τ_i − τ_g,i(0))/Σ w_i with
//! w_i = 1/σ_i² from each run's batch-means error of τ_g(0) (unweighted when an error is
//! missing), standard error √(1/Σw) × max(1, √χ²_red). Slope free (a diagnostic):
//! τ_g(0) = a + b τ by weighted least squares, τ_t = −a/b, covariance (XᵀWX)⁻¹ ×
//! max(1, χ²_red), delta method for τ_t. Θ_t from Q(Θ): `fit::fit_threshold` on (u*, Q)
//! (≥ 3 runs; errors with ≥ 4). The two estimates **disagree** when they differ by more than
//! [`DISAGREE_SIGMAS`] combined standard errors.
//!
//! **Third estimate, and which to trust.** In steady transport eq. (taug) can be read on
//! either side of the bed surface: τ_g(0) = τ − τ_t, or τ_f(z_s) = τ_t for the fluid shear
//! stress at the surface. They agree only when the whole column is steady. The column's
//! momentum adjusts over several H/(κ u*) (~60 √(d/g̃) at s = 2000 with H = 115 d), longer
//! than the near-bed flow, which follows the grains within a few hop times; a run whose
//! column still drains or gains momentum carries the difference in τ_g (we measured τ_g in
//! the bed at 2τ after a 15 √(d/g̃) window, and τ − τ_g(0) < 0), while its τ_f(z_s) stayed
//! within 20 % of the law. So: runs whose raw balance is off by more than
//! [`BALANCE_LIMIT`] are left out of the τ_g(0) and Q fits, and τ_t is also reported as the
//! mean τ_f(z_s) of the transporting runs (docs/paper_subset.md). The mean assumes, as
//! eq. (taug) does, that τ_f(z_s) does not depend on Θ; where it does (it rose by 21 % from
//! Θ = 0.1 to 0.2 in subaqueous bedload, docs/sensitivity.md) the trend enters the error bar
//! as scatter, and runs.csv lists every run's value to see it. In a steady column it is the
//! slope-1 estimate read on the other side of z_s, not an independent measurement; it differs
//! from it by what the column has not yet settled. The balance screen uses the maximum over
//! all heights, so it is dominated by the slow upper column: it is meant to catch exactly
//! that.
//!
//! **Regime** (the seed's criterion near the threshold, not at the run's Θ): the hop height
//! (v_z²)‾/g̃ and the transport-layer thickness z̄ of the used runs, extrapolated linearly in
//! Θ to the condition's Θ_t (τ fit, else Q fit, else the (Utgeneral) prediction; a single
//! run's value when there is one); bedload if (v_z²)‾_t/g̃ < d, saltation otherwise.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::AnalysisError;
use crate::fit::fit_threshold;
use crate::laws::{ThresholdLaw, f_s};
use crate::plot::{Figure, Series};

mod figures;
mod tables;
mod window;

pub use window::{TimeSeries, WINDOW_MIN_SAMPLES, Window};

/// Transport counts as ceased when the mean Q over the last [`CEASED_TAIL`] of the samples is
/// below this fraction of its mean over the whole window (a finite box near the threshold can
/// lose its last grains in flight; eq. (taug) then no longer applies). The one definition:
/// runs report it (`transport_ceased` in `summary.json`, from [`transport_ceased`]) and the
/// analysis uses theirs.
pub const CEASED_FRACTION: f64 = 0.05;

/// A run whose raw momentum balance max_z |τ_f + τ_g − τ|/τ exceeds this is not steady: its
/// fluid column is still gaining or losing momentum, so τ_g(0) = τ − τ_t does not hold (the
/// missing momentum shows up in τ_g, by up to a factor 2 in short windows) and it is left out
/// of the τ_g(0) and Q fits. Its τ_f(z_s), set by the near-bed flow that adjusts within a few
/// hop times, still enters the fluid-stress estimate.
pub const BALANCE_LIMIT: f64 = 0.2;

/// The tail of the averaging window (fraction of its samples) that [`CEASED_FRACTION`] looks at.
pub const CEASED_TAIL: f64 = 0.2;

/// Whether transport ceased in the sampled series `q` of the averaging window (see
/// [`CEASED_FRACTION`]); `None` below 20 samples.
pub fn transport_ceased(q: &[f64]) -> Option<bool> {
    (q.len() >= 20).then(|| {
        let all = q.iter().sum::<f64>() / q.len() as f64;
        all > 0.0 && tail_mean(q) < CEASED_FRACTION * all
    })
}

/// Mean of the last [`CEASED_TAIL`] of `q` (at least its last sample; NaN if empty): what
/// [`transport_ceased`] compares with the whole mean, and a record's `q_last_quarter`.
pub(crate) fn tail_mean(q: &[f64]) -> f64 {
    let n = q.len();
    if n == 0 {
        return f64::NAN;
    }
    let tail = ((n as f64 * CEASED_TAIL).round() as usize).max(1);
    q[n - tail..].iter().sum::<f64>() / tail as f64
}

/// The two threshold estimates disagree beyond this many combined standard errors.
pub const DISAGREE_SIGMAS: f64 = 2.0;

/// A value with its standard error (if known).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ValueErr {
    /// Value.
    pub value: f64,
    /// Standard error.
    pub error: Option<f64>,
}

/// A run's drag law as its summary reports it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DragInfo {
    /// Law name (spherical, stokes_only, rarefied_knudsen).
    pub law: String,
    /// Re_c parameter (None for rarefied).
    pub re_c: Option<f64>,
    /// C_d∞.
    pub cd_inf: f64,
    /// Knudsen number (rarefied).
    pub knudsen: Option<f64>,
    /// Effective Re_c at the median diameter.
    pub re_c_effective: f64,
}

impl DragInfo {
    /// A short label, e.g. `spherical(Re_c=24, Cd_inf=0.5)`.
    pub fn label(&self) -> String {
        match self.law.as_str() {
            "rarefied_knudsen" => format!(
                "rarefied_knudsen(Kn={}, Cd_inf={})",
                self.knudsen.unwrap_or(f64::NAN),
                self.cd_inf
            ),
            "stokes_only" => format!("stokes_only(Re_c={})", self.re_c.unwrap_or(f64::NAN)),
            _ => format!(
                "{}(Re_c={}, Cd_inf={})",
                self.law,
                self.re_c.unwrap_or(f64::NAN),
                self.cd_inf
            ),
        }
    }
}

/// The compact record of one run, read from its `summary.json` (internal units). Fields a
/// summary lacks are `None`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Run id.
    pub id: String,
    /// Summary status: finished, unstable, running (partial outputs), interrupted (stopped
    /// resumably), failed (an error stopped it, e.g. an output it could not write; its
    /// outputs are those of its last checkpoint).
    pub status: String,
    /// Density ratio s.
    pub s: f64,
    /// Galileo number Ga.
    pub ga: f64,
    /// Shields number Θ (= τ).
    pub theta: f64,
    /// Knudsen number.
    pub kn: Option<f64>,
    /// d⁺.
    pub d_plus: f64,
    /// The drag law (`None`: not reported, assumed the standard Re_c = 24).
    pub drag: Option<DragInfo>,
    /// D* of the drag law (√(24 s/Re_c) d⁺).
    pub d_star: f64,
    /// Seed.
    pub seed: Option<u64>,
    /// Transport rate Q (ρp d √(g̃d)).
    pub q: Option<ValueErr>,
    /// τ_g(0) (ρp g̃ d).
    pub tau_g0: Option<ValueErr>,
    /// M0 (ρp d).
    pub m0: Option<f64>,
    /// Hop height (v_z²)‾/g̃ (d).
    pub hop_height: Option<f64>,
    /// Transport-layer thickness z̄ (d).
    pub z_bar: Option<f64>,
    /// Mean Q over the last quarter of the averaging window.
    pub q_last_quarter: Option<f64>,
    /// Averaging time (√(d/g̃)).
    pub averaged: Option<f64>,
    /// `equilibration.stationary`.
    pub stationary: Option<bool>,
    /// `transport_ceased` as the summary reports it.
    pub ceased_reported: Option<bool>,
    /// The time-averaged fluid shear stress at the bed surface τ_f(z_s) (ρp g̃ d): the seed's
    /// eq. (taug) in its fluid form, τ_f(0) = τ_t (`results.tau_f_surface`, or interpolated
    /// from the run's `fluid.csv` by `saltus analyze`).
    #[serde(default)]
    pub tau_f_surface: Option<f64>,
    /// The raw momentum balance max_z |τ_f + τ_g − τ|/τ over the window
    /// (`momentum_balance.max_relative_deviation`): how far the column was from steady.
    #[serde(default)]
    pub balance: Option<f64>,
    /// Detected start of stationarity of Q (`equilibration.t_stationary`, √(d/g̃)).
    #[serde(default)]
    pub t_stationary: Option<f64>,
    /// Averaging time kept after it (`equilibration.averaged_kept`, √(d/g̃)).
    #[serde(default)]
    pub averaged_kept: Option<f64>,
    /// Wall-clock time of the run (`time.wall`, s).
    #[serde(default)]
    pub wall: Option<f64>,
    /// The window that `q`, `tau_g0`, `m0`, `q_last_quarter`, `ceased_reported`,
    /// `stationary`, `t_stationary` and `averaged_kept` were averaged over by
    /// [`RunRecord::rewindow`] (`saltus analyze --window`), instead of the run's own window;
    /// `None` (and absent from the JSON): the run's own. The other fields (hop height, z̄,
    /// τ_f(z_s), the momentum balance, the status) stay the run's own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<Window>,
}

fn num(v: &Value, path: &[&str]) -> Option<f64> {
    let mut x = v;
    for p in path {
        x = x.get(p)?;
    }
    x.as_f64()
}

impl RunRecord {
    /// Reads the record of run `id` from its summary JSON. Errors only when the condition
    /// (s, Ga, Θ) is missing; every other field is optional.
    pub fn from_summary(id: &str, v: &Value) -> Result<Self, AnalysisError> {
        let need = |name: &'static str| {
            num(v, &["condition", name, "value"]).ok_or(AnalysisError::Invalid {
                field: name,
                value: f64::NAN,
                allowed: "summary.json must give condition.<name>.value",
            })
        };
        let s = need("s")?;
        let ga = need("Ga")?;
        let theta = need("Theta")?;
        let kn = num(v, &["condition", "Kn", "value"]);
        let d_plus = num(v, &["condition", "d_plus", "value"]).unwrap_or((ga * ga / s).cbrt());
        let drag = v.get("drag").filter(|d| d.is_object()).map(|d| DragInfo {
            law: d["law"].as_str().unwrap_or("unknown").to_string(),
            re_c: num(d, &["re_c", "value"]),
            cd_inf: num(d, &["cd_inf", "value"]).unwrap_or(f64::NAN),
            knudsen: num(d, &["knudsen", "value"]),
            re_c_effective: num(d, &["re_c_effective", "value"]).unwrap_or(24.0),
        });
        let d_star = num(v, &["D_star_drag", "value"])
            .or_else(|| {
                // Re_c = 0 (no viscous term) has no D* of this form: fall back to √s d⁺
                drag.as_ref()
                    .filter(|d| d.re_c_effective > 0.0)
                    .map(|d| (24.0 * s / d.re_c_effective).sqrt() * d_plus)
            })
            .unwrap_or(s.sqrt() * d_plus);
        let ve = |name: &str| -> Option<ValueErr> {
            let r = v.get("results")?.get(name)?;
            Some(ValueErr {
                value: r.get("value")?.as_f64()?,
                error: r.get("error").and_then(Value::as_f64),
            })
        };
        let res = |name: &str| num(v, &["results", name, "value"]);
        // mean Q of the window's tail from the running means (summaries without
        // `transport_ceased`): (Q_end T_end − Q_a T_a)/(T_end − T_a) with T_a the record
        // nearest to (1 − CEASED_TAIL) T_end
        let q_last_quarter = v
            .get("error_vs_time")
            .and_then(Value::as_array)
            .and_then(|recs| {
                let pts: Vec<(f64, f64)> = recs
                    .iter()
                    .filter_map(|r| Some((r.get("averaged")?.as_f64()?, r.get("Q")?.as_f64()?)))
                    .filter(|(t, q)| *t > 0.0 && q.is_finite())
                    .collect();
                let &(t_end, q_end) = pts.last()?;
                let &(t_a, q_a) = pts.iter().min_by(|a, b| {
                    let at = (1.0 - CEASED_TAIL) * t_end;
                    (a.0 - at).abs().total_cmp(&(b.0 - at).abs())
                })?;
                (t_end - t_a > 0.05 * t_end).then(|| (q_end * t_end - q_a * t_a) / (t_end - t_a))
            });
        Ok(RunRecord {
            id: id.to_string(),
            status: v["status"].as_str().unwrap_or("unknown").to_string(),
            s,
            ga,
            theta,
            kn,
            d_plus,
            drag,
            d_star,
            seed: v["scene"]["seed"].as_u64(),
            q: ve("Q"),
            tau_g0: ve("tau_g0"),
            m0: res("M0"),
            hop_height: res("hop_height"),
            z_bar: res("z_bar"),
            q_last_quarter,
            averaged: num(v, &["time", "averaged", "value"]),
            stationary: v
                .get("equilibration")
                .and_then(|e| e.get("stationary"))
                .and_then(Value::as_bool),
            ceased_reported: v
                .get("transport_ceased")
                .or_else(|| v.get("results").and_then(|r| r.get("transport_ceased")))
                .and_then(Value::as_bool),
            tau_f_surface: res("tau_f_surface"),
            balance: num(v, &["momentum_balance", "max_relative_deviation"]),
            t_stationary: num(v, &["equilibration", "t_stationary", "value"]),
            averaged_kept: num(v, &["equilibration", "averaged_kept", "value"]),
            wall: num(v, &["time", "wall", "value"]),
            window: None,
        })
    }

    /// The condition this run belongs to.
    pub fn condition_key(&self) -> String {
        format!(
            "s={} Ga={} Kn={} drag={}",
            self.s,
            self.ga,
            self.kn.map_or("-".to_string(), |k| format!("{k}")),
            self.drag
                .as_ref()
                .map_or("unknown (Re_c=24 assumed)".to_string(), DragInfo::label)
        )
    }

    /// Whether transport ceased (see the module documentation), with the reason.
    pub fn ceased(&self) -> Option<String> {
        if self.ceased_reported == Some(true) {
            return Some("the summary reports transport_ceased".into());
        }
        let q = self.q?;
        if q.value <= 0.0 {
            return Some(format!("Q = {:.3e} <= 0", q.value));
        }
        if let Some(e) = q.error
            && q.value <= 2.0 * e
        {
            return Some(format!(
                "no measurable transport: Q = {:.3e} is within 2 sigma ({e:.3e}) of 0",
                q.value
            ));
        }
        if self.ceased_reported.is_none()
            && let Some(l) = self.q_last_quarter
            && l < CEASED_FRACTION * q.value
        {
            return Some(format!(
                "Q of the last {CEASED_TAIL} of the window {l:.3e} < {CEASED_FRACTION} x mean {:.3e}",
                q.value
            ));
        }
        None
    }
}

/// The records file (`records.json`): compact records of a campaign's runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Records {
    /// Always "saltus-run-records".
    pub format: String,
    /// Format version (1).
    pub version: u32,
    /// The records.
    pub records: Vec<RunRecord>,
}

impl Records {
    /// Wraps records.
    pub fn new(records: Vec<RunRecord>) -> Self {
        Self {
            format: "saltus-run-records".into(),
            version: 1,
            records,
        }
    }
    /// Parses a records file.
    pub fn parse(text: &str) -> Result<Self, AnalysisError> {
        let r: Records = serde_json::from_str(text).map_err(|e| AnalysisError::Csv {
            line: e.line() as u64,
            reason: format!("not a saltus records file: {e}"),
        })?;
        if r.format != "saltus-run-records" || r.version != 1 {
            return Err(AnalysisError::Csv {
                line: 0,
                reason: format!(
                    "format '{}' version {}: expected saltus-run-records version 1",
                    r.format, r.version
                ),
            });
        }
        Ok(r)
    }
}

/// A fitted threshold, in internal and "+" units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Threshold {
    /// Θ_t = τ_t (internal units).
    pub theta_t: f64,
    /// Its standard error.
    pub theta_t_err: Option<f64>,
    /// u*t⁺ = √(Θ_t s d⁺) (`None` when Θ_t ≤ 0: no physical threshold).
    pub ustar_t_plus: Option<f64>,
    /// Its standard error.
    pub ustar_t_plus_err: Option<f64>,
}

impl Threshold {
    fn of(theta_t: f64, err: Option<f64>, s: f64, d_plus: f64) -> Self {
        let u = (theta_t > 0.0).then(|| (theta_t * s * d_plus).sqrt());
        Self {
            theta_t,
            theta_t_err: err,
            ustar_t_plus: u,
            ustar_t_plus_err: u.zip(err).map(|(u, e)| u * e / (2.0 * theta_t)),
        }
    }
}

/// The free-slope diagnostic fit τ_g(0) = a + b τ.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FreeSlope {
    /// Slope b (1 in eq. (taug)).
    pub slope: f64,
    /// Its standard error.
    pub slope_err: Option<f64>,
    /// Intercept a (ρp g̃ d).
    pub intercept: f64,
    /// The threshold −a/b.
    pub threshold: Threshold,
}

/// One condition's results.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConditionResult {
    /// The condition key.
    pub key: String,
    /// s.
    pub s: f64,
    /// Ga.
    pub ga: f64,
    /// Kn.
    pub kn: Option<f64>,
    /// Drag label.
    pub drag: String,
    /// d⁺.
    pub d_plus: f64,
    /// D* of the drag law.
    pub d_star: f64,
    /// Runs of the condition.
    pub runs: usize,
    /// Runs used in the fits.
    pub used: usize,
    /// Runs whose transport ceased.
    pub ceased: usize,
    /// τ_t from eq. (taug), slope 1.
    pub tau_fit: Option<Threshold>,
    /// The free-slope diagnostic.
    pub free_slope: Option<FreeSlope>,
    /// Θ_t from Q(Θ).
    pub q_fit: Option<Threshold>,
    /// τ_t as the mean fluid shear stress at the bed surface, τ_f(z_s), over the finished runs
    /// with transport, stationary in Q or not (standard error of the mean across runs).
    pub fluid_fit: Option<Threshold>,
    /// Runs in the fluid-stress estimate.
    pub fluid_runs: usize,
    /// `Some(true)` when the two estimates disagree beyond their errors.
    pub disagree: Option<bool>,
    /// The (Utgeneral) (16, 1.6) prediction for this D*.
    pub predicted: Threshold,
    /// Hop height at the threshold (d).
    pub hop_height_t: Option<f64>,
    /// Transport-layer thickness at the threshold (d).
    pub z_bar_t: Option<f64>,
    /// "saltation", "bedload", or "unknown".
    pub regime: String,
    /// How the regime was obtained.
    pub regime_basis: String,
}

/// One run's verdict.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunVerdict {
    /// Run id.
    pub id: String,
    /// Its condition key.
    pub condition: String,
    /// Used in the fits.
    pub used: bool,
    /// Transport ceased (with why).
    pub ceased: Option<String>,
    /// Why it is not used (if not).
    pub excluded: Option<String>,
    /// The run's own regime at its Θ (hop height vs d).
    pub regime: Option<String>,
}

/// A campaign's analysis.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CampaignAnalysis {
    /// Per condition, sorted by s, Ga, Kn, drag.
    pub conditions: Vec<ConditionResult>,
    /// Per run, in record order.
    pub runs: Vec<RunVerdict>,
}

/// Weighted linear fit y = a + b x; returns (a, b, cov matrix [[aa, ab], [ab, bb]]).
fn wls_line(x: &[f64], y: &[f64], w: &[f64]) -> Option<(f64, f64, [[f64; 2]; 2])> {
    let n = x.len();
    if n < 2 {
        return None;
    }
    let sw: f64 = w.iter().sum();
    let sx: f64 = w.iter().zip(x).map(|(w, x)| w * x).sum();
    let sy: f64 = w.iter().zip(y).map(|(w, y)| w * y).sum();
    let sxx: f64 = w.iter().zip(x).map(|(w, x)| w * x * x).sum();
    let sxy: f64 = (0..n).map(|i| w[i] * x[i] * y[i]).sum();
    let det = sw * sxx - sx * sx;
    if !(det.abs() > 1e-300) || det.abs() < 1e-12 * sw * sxx {
        return None;
    }
    let b = (sw * sxy - sx * sy) / det;
    let a = (sy - b * sx) / sw;
    let chi2: f64 = (0..n).map(|i| w[i] * (y[i] - a - b * x[i]).powi(2)).sum();
    let scale = if n > 2 {
        (chi2 / (n - 2) as f64).max(1.0)
    } else {
        1.0
    };
    let cov = [
        [sxx / det * scale, -sx / det * scale],
        [-sx / det * scale, sw / det * scale],
    ];
    Some((a, b, cov))
}

/// The fits of one condition's runs (module documentation).
pub fn fit_condition(
    runs: &[&RunRecord],
) -> (Option<Threshold>, Option<FreeSlope>, Option<Threshold>) {
    let Some(first) = runs.first() else {
        return (None, None, None);
    };
    let (s, d_plus) = (first.s, first.d_plus);
    let pts: Vec<(f64, f64, Option<f64>)> = runs
        .iter()
        .filter_map(|r| r.tau_g0.map(|t| (r.theta, t.value, t.error)))
        .collect();
    let weighted = !pts.is_empty()
        && pts
            .iter()
            .all(|p| p.2.is_some_and(|e| e.is_finite() && e > 0.0));
    let w: Vec<f64> = pts
        .iter()
        .map(|p| {
            if weighted {
                1.0 / p.2.unwrap_or(1.0).powi(2)
            } else {
                1.0
            }
        })
        .collect();
    let tau_fit = (!pts.is_empty()).then(|| {
        let y: Vec<f64> = pts.iter().map(|p| p.0 - p.1).collect();
        let sw: f64 = w.iter().sum();
        let m: f64 = y.iter().zip(&w).map(|(y, w)| y * w).sum::<f64>() / sw;
        let n = y.len();
        let err = if weighted {
            let chi2: f64 = y.iter().zip(&w).map(|(y, w)| w * (y - m).powi(2)).sum();
            let red = if n > 1 { chi2 / (n - 1) as f64 } else { 1.0 };
            Some((1.0 / sw).sqrt() * red.max(1.0).sqrt())
        } else if n > 1 {
            let var = y.iter().map(|y| (y - m).powi(2)).sum::<f64>() / (n - 1) as f64;
            Some((var / n as f64).sqrt())
        } else {
            None
        };
        Threshold::of(m, err, s, d_plus)
    });
    let free = {
        let x: Vec<f64> = pts.iter().map(|p| p.0).collect();
        let y: Vec<f64> = pts.iter().map(|p| p.1).collect();
        wls_line(&x, &y, &w).and_then(|(a, b, cov)| {
            (b != 0.0).then(|| {
                let t = -a / b;
                let j = [-1.0 / b, a / (b * b)];
                let var = j[0] * j[0] * cov[0][0]
                    + 2.0 * j[0] * j[1] * cov[0][1]
                    + j[1] * j[1] * cov[1][1];
                FreeSlope {
                    slope: b,
                    slope_err: Some(cov[1][1].sqrt()),
                    intercept: a,
                    threshold: Threshold::of(t, (var >= 0.0).then(|| var.sqrt()), s, d_plus),
                }
            })
        })
    };
    let qpts: Vec<(f64, f64)> = runs
        .iter()
        .filter_map(|r| r.q.map(|q| ((r.s * r.theta).sqrt(), q.value)))
        .filter(|p| p.1 > 0.0)
        .collect();
    let q_fit = fit_threshold(&qpts).ok().map(|f| {
        let theta_t = f.ustar_t * f.ustar_t / s;
        let err = f.sigma_ustar_t.map(|e| 2.0 * f.ustar_t * e / s);
        Threshold::of(theta_t, err, s, d_plus)
    });
    (tau_fit, free, q_fit)
}

/// Linear extrapolation of (Θ, v) to Θ_t (a single point: its value), clamped at 0.
fn at_threshold(pts: &[(f64, f64)], theta_t: f64) -> Option<f64> {
    match pts.len() {
        0 => None,
        1 => Some(pts[0].1),
        _ => {
            let x: Vec<f64> = pts.iter().map(|p| p.0).collect();
            let y: Vec<f64> = pts.iter().map(|p| p.1).collect();
            let w = vec![1.0; x.len()];
            match wls_line(&x, &y, &w) {
                Some((a, b, _)) => Some((a + b * theta_t).max(0.0)),
                None => Some(y.iter().sum::<f64>() / y.len() as f64),
            }
        }
    }
}

/// Analyses a campaign's records.
pub fn analyze(records: &[RunRecord]) -> CampaignAnalysis {
    // (record index, record) per condition; verdicts are kept in record order
    let mut groups: BTreeMap<String, Vec<(usize, &RunRecord)>> = BTreeMap::new();
    let mut verdicts: Vec<Option<RunVerdict>> = vec![None; records.len()];
    for (i, r) in records.iter().enumerate() {
        groups.entry(r.condition_key()).or_default().push((i, r));
    }
    let mut conditions = Vec::new();
    for (key, runs) in &groups {
        let mut used = Vec::new();
        let mut fluid = Vec::new();
        let mut ceased = 0;
        for &(i, r) in runs {
            let c = r.ceased();
            if c.is_some() {
                ceased += 1;
            }
            // a run re-averaged over a common window covers all of it (`rewindow`): a run
            // stopped after it (`--until`, status interrupted) or still going is usable
            let covered = r.covers_its_window();
            let excluded = if r.status != "finished" && !covered {
                Some(format!("status {}", r.status))
            } else if r.q.is_none() || r.tau_g0.is_none() {
                Some("no Q or tau_g(0) in the summary".into())
            } else if r.stationary == Some(false) {
                Some(if r.window.is_some() {
                    "not stationary over the window".into()
                } else {
                    "never stationary".into()
                })
            } else if let Some(c) = &c {
                Some(format!("transport ceased: {c}"))
            } else {
                r.balance.filter(|b| *b > BALANCE_LIMIT).map(|b| {
                    format!(
                        "column not steady: raw momentum balance off by {:.0} % (> {:.0} %); tau_g(0) = tau - tau_t needs a steady column (its tau_f(z_s) is kept in the fluid estimate)",
                        100.0 * b,
                        100.0 * BALANCE_LIMIT
                    )
                })
            };
            if excluded.is_none() {
                used.push(r);
            }
            // not screened on the stationarity of Q: τ_f(z_s) follows the near-bed flow,
            // which stays at the threshold while Q still relaxes (docs/paper_subset.md: at
            // s = 200 the runs flagged never stationary gave 0.0106 and 0.0106, the
            // stationary ones 0.0104 and 0.0098)
            if (r.status == "finished" || covered)
                && r.q.is_some()
                && c.is_none()
                && let Some(tf) = r.tau_f_surface
            {
                fluid.push(tf);
            }
            verdicts[i] = Some(RunVerdict {
                id: r.id.clone(),
                condition: key.clone(),
                used: excluded.is_none(),
                ceased: c,
                excluded,
                regime: r
                    .hop_height
                    .map(|h| if h < 1.0 { "bedload" } else { "saltation" }.to_string()),
            });
        }
        let r0 = runs[0].1;
        let (tau_fit, free_slope, q_fit) = fit_condition(&used);
        let fluid_fit = (!fluid.is_empty()).then(|| {
            let n = fluid.len() as f64;
            let m = fluid.iter().sum::<f64>() / n;
            let err = (fluid.len() > 1).then(|| {
                (fluid.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt()
            });
            Threshold::of(m, err, r0.s, r0.d_plus)
        });
        let disagree = match (tau_fit, q_fit) {
            (Some(a), Some(b)) => match (a.theta_t_err, b.theta_t_err) {
                (Some(ea), Some(eb)) => Some(
                    (a.theta_t - b.theta_t).abs() > DISAGREE_SIGMAS * (ea * ea + eb * eb).sqrt(),
                ),
                _ => None,
            },
            _ => None,
        };
        let law = ThresholdLaw::SIMULATIONS;
        let u_pred = law.general(r0.s, r0.d_star);
        let predicted = Threshold::of(u_pred * u_pred / (r0.s * r0.d_plus), None, r0.s, r0.d_plus);
        let (theta_t, basis) = match (tau_fit, q_fit) {
            (Some(t), _) if t.theta_t > 0.0 => (t.theta_t, "tau fit"),
            (_, Some(q)) => (q.theta_t, "Q fit"),
            _ => (predicted.theta_t, "(Utgeneral) prediction"),
        };
        let hop_pts: Vec<(f64, f64)> = used
            .iter()
            .filter_map(|r| r.hop_height.map(|h| (r.theta, h)))
            .collect();
        let z_pts: Vec<(f64, f64)> = used
            .iter()
            .filter_map(|r| r.z_bar.map(|z| (r.theta, z)))
            .collect();
        let hop_t = at_threshold(&hop_pts, theta_t);
        let z_t = at_threshold(&z_pts, theta_t);
        let regime = hop_t.map_or("unknown", |h| if h < 1.0 { "bedload" } else { "saltation" });
        conditions.push(ConditionResult {
            key: key.clone(),
            s: r0.s,
            ga: r0.ga,
            kn: r0.kn,
            drag: r0
                .drag
                .as_ref()
                .map_or("unknown (Re_c=24 assumed)".to_string(), DragInfo::label),
            d_plus: r0.d_plus,
            d_star: r0.d_star,
            runs: runs.len(),
            used: used.len(),
            ceased,
            tau_fit,
            free_slope,
            q_fit,
            fluid_fit,
            fluid_runs: fluid.len(),
            disagree,
            predicted,
            hop_height_t: hop_t,
            z_bar_t: z_t,
            regime: regime.into(),
            regime_basis: match hop_pts.len() {
                0 => "no used run reports a hop height".into(),
                1 => format!("the one used run's hop height (Theta_t = {theta_t:.4e} from the {basis})"),
                n => format!("hop height of {n} runs extrapolated linearly in Theta to Theta_t = {theta_t:.4e} ({basis})"),
            },
        });
    }
    conditions.sort_by(|a, b| {
        a.s.total_cmp(&b.s)
            .then(a.ga.total_cmp(&b.ga))
            .then(a.kn.unwrap_or(-1.0).total_cmp(&b.kn.unwrap_or(-1.0)))
            .then(a.drag.cmp(&b.drag))
    });
    CampaignAnalysis {
        conditions,
        runs: verdicts.into_iter().flatten().collect(),
    }
}
