//! Where a time series becomes stationary.
//!
//! Runs start far from equilibrium (a launched, then relaxing saltation layer), so averaging
//! from a fixed spin-up can bias the mean by tens of percent, and the batch-means error,
//! which assumes stationarity, cannot tell. Following Chodera (2016, "A simple method for
//! automated equilibration detection in molecular simulations", J. Chem. Theory Comput. 12,
//! 1799), the start t₀ of the stationary part is the one that **maximises the number of
//! effectively uncorrelated samples** N_eff(t₀) = (n − t₀)/g(t₀) of what remains, g being the
//! statistical inefficiency (integrated autocorrelation time in samples). Discarding an
//! initial transient shrinks the variance and hence g faster than it shrinks n − t₀; once the
//! transient is gone, discarding more only loses samples. MSER (White 1997: the start that
//! minimises the squared standard error of the remaining mean, ignoring correlation) is
//! computed alongside as a cross-check.
//!
//! A series is reported **not stationary** when, after the chosen start, fewer than
//! [`MIN_EFFECTIVE_SAMPLES`] effectively independent samples remain, when the start lies in
//! the last quarter of the series, or when the two halves of the retained part differ by
//! more than three standard errors (a drift or an oscillation as long as the window).

use serde::Serialize;

/// Fewest effectively independent samples a stationary part must hold.
pub const MIN_EFFECTIVE_SAMPLES: f64 = 8.0;
/// Candidate starts are tried on a grid of this many points over the first 3/4 of the series.
pub const CANDIDATES: usize = 48;

/// The detected start of stationarity.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Equilibration {
    /// Index of the first sample of the stationary part.
    pub start: usize,
    /// Samples in the series.
    pub len: usize,
    /// Statistical inefficiency g of the retained part (samples per independent sample).
    pub inefficiency: f64,
    /// Effectively independent samples in the retained part, (n − start)/g.
    pub n_eff: f64,
    /// Mean of the retained part.
    pub mean: f64,
    /// Its standard error, √(var · g/(n − start)).
    pub error: f64,
    /// The start MSER chooses (for comparison).
    pub mser_start: usize,
    /// Whether the retained part passes the checks (see the module documentation).
    pub stationary: bool,
    /// Why it does not, if it does not.
    pub reason: Option<String>,
}

/// Mean and variance (n − 1 denominator) of `x`.
fn mean_var(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let v = if x.len() > 1 {
        x.iter().map(|a| (a - m) * (a - m)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (m, v)
}

/// Statistical inefficiency g = 1 + 2 Σ_t (1 − t/n) C(t)/C(0) of `x` (≥ 1), the sum truncated
/// at the first lag where the normalised autocorrelation C(t)/C(0) is ≤ 0, with lags spaced
/// increasingly (t += 1 + ⌊t/20⌋, each evaluated lag standing for the ones it skips). This
/// is in the spirit of the `fast` option of pymbar's `statisticalInefficiency` but not the
/// same spacing (pymbar grows the increment by one per evaluated lag), so values differ from
/// pymbar's in the last digits. A constant series gives 1.
pub fn statistical_inefficiency(x: &[f64]) -> f64 {
    let n = x.len();
    if n < 3 {
        return 1.0;
    }
    let (m, v) = mean_var(x);
    if !(v > 0.0) {
        return 1.0;
    }
    let c0 = v * (n as f64 - 1.0) / n as f64;
    let mut g = 1.0;
    let mut t = 1usize;
    while t < n - 1 {
        let c = x[..n - t]
            .iter()
            .zip(&x[t..])
            .map(|(a, b)| (a - m) * (b - m))
            .sum::<f64>()
            / ((n - t) as f64 * c0);
        if c <= 0.0 {
            break;
        }
        let step = 1 + t / 20;
        g += 2.0 * c * (1.0 - t as f64 / n as f64) * step as f64;
        t += step;
    }
    g.max(1.0)
}

/// MSER: the start d (on `d ∈ [0, n/2]`) minimising Σ_{i≥d}(x_i − x̄_d)²/(n − d)².
pub fn mser_start(x: &[f64]) -> usize {
    let n = x.len();
    if n < 4 {
        return 0;
    }
    // suffix sums of x and x²
    let mut s1 = vec![0.0; n + 1];
    let mut s2 = vec![0.0; n + 1];
    for i in (0..n).rev() {
        s1[i] = s1[i + 1] + x[i];
        s2[i] = s2[i + 1] + x[i] * x[i];
    }
    let mut best = (f64::INFINITY, 0);
    for d in 0..=n / 2 {
        let k = (n - d) as f64;
        let ss = s2[d] - s1[d] * s1[d] / k;
        let crit = ss / (k * k);
        if crit < best.0 {
            best = (crit, d);
        }
    }
    best.1
}

/// Detects the start of stationarity of `x` (see the module documentation); `None` for fewer
/// than 16 samples.
pub fn detect(x: &[f64]) -> Option<Equilibration> {
    let n = x.len();
    if n < 16 {
        return None;
    }
    let last = 3 * n / 4;
    let mut best: (f64, usize, f64) = (f64::NEG_INFINITY, 0, 1.0);
    for c in 0..CANDIDATES {
        let t0 = c * last / (CANDIDATES - 1);
        let g = statistical_inefficiency(&x[t0..]);
        let n_eff = (n - t0) as f64 / g;
        if n_eff > best.0 {
            best = (n_eff, t0, g);
        }
    }
    let (n_eff, start, g) = best;
    Some(verdict(x, start, n_eff, g, last))
}

/// The same test as [`detect`] over all of `x`, its start fixed at the first sample (no
/// transient dropped): for a window chosen beforehand and averaged whole (`saltus analyze
/// --window`); `None` for fewer than 16 samples.
pub fn assess_whole(x: &[f64]) -> Option<Equilibration> {
    let n = x.len();
    if n < 16 {
        return None;
    }
    let g = statistical_inefficiency(x);
    Some(verdict(x, 0, n as f64 / g, g, 3 * n / 4))
}

/// The verdict on `x` from `start` on, with its inefficiency `g` and `n_eff` effectively
/// independent samples (`last`: the latest start [`detect`] considers).
fn verdict(x: &[f64], start: usize, n_eff: f64, g: f64, last: usize) -> Equilibration {
    let n = x.len();
    let kept = &x[start..];
    let (mean, var) = mean_var(kept);
    let error = (var * g / kept.len() as f64).sqrt();
    // the two halves of the retained part, each with the retained part's inefficiency (a
    // trend inside a half would inflate that half's own estimate and hide itself)
    let h = kept.len() / 2;
    let (m1, v1) = mean_var(&kept[..h]);
    let (m2, v2) = mean_var(&kept[h..]);
    let e1 = (v1 * g / h as f64).sqrt();
    let e2 = (v2 * g / (kept.len() - h) as f64).sqrt();
    let drift = (m1 - m2).abs();
    let allowed = 3.0 * (e1 * e1 + e2 * e2).sqrt();
    let reason = if n_eff < MIN_EFFECTIVE_SAMPLES {
        Some(format!(
            "only {n_eff:.1} effectively independent samples after the detected start (need {MIN_EFFECTIVE_SAMPLES}): correlations as long as the window"
        ))
    } else if start >= last {
        Some("the detected start is in the last quarter of the series: it is still relaxing".into())
    } else if drift > allowed && drift > 1e-12 * mean.abs() {
        Some(format!(
            "the two halves of the retained part differ by {drift:.3e} (> 3 standard errors, {allowed:.3e}): drift or an oscillation as long as the window"
        ))
    } else {
        None
    };
    Equilibration {
        start,
        len: n,
        inefficiency: g,
        n_eff,
        mean,
        error,
        mser_start: mser_start(x),
        stationary: reason.is_none(),
        reason,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An AR(1) series (coefficient `phi`, unit innovations from a fixed LCG) plus `f(i)`.
    fn series(n: usize, phi: f64, f: impl Fn(usize) -> f64) -> Vec<f64> {
        let mut state: u64 = 0x1234_5678_9abc_def1;
        let mut uniform = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut y = 0.0;
        (0..n)
            .map(|i| {
                // a sum of 12 uniforms: a near-Gaussian innovation of unit variance
                let e: f64 = (0..12).map(|_| uniform()).sum::<f64>() - 6.0;
                y = phi * y + e;
                f(i) + y
            })
            .collect()
    }

    #[test]
    fn inefficiency_of_ar1_matches_theory() {
        // g = (1 + φ)/(1 − φ) for AR(1): 19 at φ = 0.9
        let x = series(200_000, 0.9, |_| 0.0);
        let g = statistical_inefficiency(&x);
        assert!((g - 19.0).abs() < 2.0, "g = {g}");
        let w = series(50_000, 0.0, |_| 0.0);
        assert!(statistical_inefficiency(&w) < 1.2);
    }

    #[test]
    fn a_transient_is_cut_off() {
        // stationary level 10 with AR(1) noise (σ ≈ 2.3), plus a transient 40 e^{−i/100}
        let x = series(4000, 0.9, |i| 10.0 + 40.0 * (-(i as f64) / 100.0).exp());
        let e = detect(&x).unwrap();
        assert!(e.stationary, "{e:?}");
        // the transient is below one standard error of the mean (~0.1) after ~600 samples;
        // the detected start must remove most of it and keep most of the series
        assert!(e.start >= 250 && e.start <= 1500, "start {}", e.start);
        assert!(
            (e.mean - 10.0).abs() < 3.0 * e.error + 0.05,
            "mean {} ± {}",
            e.mean,
            e.error
        );
        // averaging from 0 would be biased far beyond the error
        let all = x.iter().sum::<f64>() / x.len() as f64;
        assert!(all - 10.0 > 5.0 * e.error);
    }

    #[test]
    fn a_stationary_series_keeps_almost_everything() {
        let x = series(4000, 0.8, |_| 3.0);
        let e = detect(&x).unwrap();
        assert!(e.stationary, "{e:?}");
        assert!(e.start < 400, "start {}", e.start);
    }

    #[test]
    fn a_drift_is_not_stationary() {
        let x = series(4000, 0.5, |i| 3e-3 * i as f64);
        let e = detect(&x).unwrap();
        assert!(!e.stationary, "{e:?}");
        assert!(e.reason.is_some());
    }
}
