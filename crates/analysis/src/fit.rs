//! The extrapolation the seed recommends for experiments (its section 4.2):
//! Q = c1 (u*² − u*t²) + c2 (u*² − u*t²)², fitted to (u*, Q) data by nonlinear least squares
//! (Levenberg–Marquardt), with parameter uncertainties from the covariance matrix.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{DMatrix, DVector, Dyn, Matrix3, OMatrix, OVector, Owned, U3, Vector3};
use serde::Serialize;

use crate::AnalysisError;

/// Result of [`fit_threshold`]. Units are those of the data (u* in m/s and Q in kg/(m s)
/// from `saltus fit`; c1 then in kg s/m³ and c2 in kg s³/m⁵).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ThresholdFit {
    /// Extrapolated cessation threshold u*t.
    pub ustar_t: f64,
    /// Linear coefficient c1.
    pub c1: f64,
    /// Quadratic coefficient c2.
    pub c2: f64,
    /// Standard error of u*t (`None` with fewer than 4 points).
    pub sigma_ustar_t: Option<f64>,
    /// Standard error of c1.
    pub sigma_c1: Option<f64>,
    /// Standard error of c2.
    pub sigma_c2: Option<f64>,
    /// Parameter correlation matrix (u*t, c1, c2), if uncertainties exist.
    pub correlation: Option<[[f64; 3]; 3]>,
    /// Residual sum of squares.
    pub rss: f64,
    /// Number of points used.
    pub n: usize,
    /// Whether the minimiser reported success.
    pub converged: bool,
}

struct Problem<'a> {
    u2: &'a [f64],
    q: &'a [f64],
    p: Vector3<f64>,
}

impl LeastSquaresProblem<f64, Dyn, U3> for Problem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, U3>;
    type ParameterStorage = Owned<f64, U3>;

    fn set_params(&mut self, x: &Vector3<f64>) {
        self.p = *x;
    }
    fn params(&self) -> Vector3<f64> {
        self.p
    }
    // Parameters (T, c1, c2) with T = u*t²: the model is smooth in T, while in u*t its
    // derivative −2u*t(c1 + 2c2Δ) vanishes at u*t = 0.
    fn residuals(&self) -> Option<OVector<f64, Dyn>> {
        let (t, c1, c2) = (self.p[0], self.p[1], self.p[2]);
        Some(OVector::<f64, Dyn>::from_iterator(
            self.u2.len(),
            self.u2.iter().zip(self.q).map(|(&u2, &q)| {
                let d = u2 - t;
                c1 * d + c2 * d * d - q
            }),
        ))
    }
    fn jacobian(&self) -> Option<OMatrix<f64, Dyn, U3>> {
        let (t, c1, c2) = (self.p[0], self.p[1], self.p[2]);
        let mut j = OMatrix::<f64, Dyn, U3>::zeros(self.u2.len());
        for (i, &u2) in self.u2.iter().enumerate() {
            let d = u2 - t;
            j[(i, 0)] = -(c1 + 2.0 * c2 * d);
            j[(i, 1)] = d;
            j[(i, 2)] = d * d;
        }
        Some(j)
    }
}

/// Linear least squares for (c1, c2) at fixed u*t; returns (c1, c2, rss).
fn linear_fit(u2: &[f64], q: &[f64], ut: f64) -> Option<(f64, f64, f64)> {
    let n = u2.len();
    let a = DMatrix::from_fn(n, 2, |i, k| {
        let d = u2[i] - ut * ut;
        if k == 0 { d } else { d * d }
    });
    let b = DVector::from_column_slice(q);
    let sol = a.clone().svd(true, true).solve(&b, 1e-14).ok()?;
    let r = &a * &sol - &b;
    Some((sol[0], sol[1], r.norm_squared()))
}

/// Fits Q = c1 (u*² − u*t²) + c2 (u*² − u*t²)² to points (u*, Q) with Q > 0.
///
/// Start: for u*t on a grid in [0, min u*), (c1, c2) by linear least squares; the best start
/// is refined by Levenberg–Marquardt over (u*t², c1, c2). Standard errors are
/// √diag(σ̂² (JᵀJ)⁻¹) with σ̂² = RSS/(n − 3) (needs n ≥ 4), mapped to u*t by the delta
/// method (at u*t → 0 this error diverges: the threshold is then not resolved).
pub fn fit_threshold(points: &[(f64, f64)]) -> Result<ThresholdFit, AnalysisError> {
    for &(u, q) in points {
        if !(u.is_finite() && u > 0.0) {
            return Err(AnalysisError::Invalid {
                field: "ustar",
                value: u,
                allowed: "shear velocities must be finite and > 0",
            });
        }
        if !(q.is_finite() && q > 0.0) {
            return Err(AnalysisError::Invalid {
                field: "Q",
                value: q,
                allowed: "the fit uses transporting points only (finite Q > 0); remove points below threshold",
            });
        }
    }
    if points.len() < 3 {
        return Err(AnalysisError::Invalid {
            field: "points",
            value: points.len() as f64,
            allowed: "need at least 3 (u*, Q) points for 3 parameters (4 for uncertainties)",
        });
    }
    // Q is a quadratic in u*² (three coefficients): fewer than 3 distinct u* determine
    // nothing, whatever the minimiser reports
    let mut distinct: Vec<f64> = points.iter().map(|p| p.0).collect();
    distinct.sort_by(f64::total_cmp);
    distinct.dedup_by(|a, b| (*a - *b).abs() <= 1e-12 * b.abs());
    if distinct.len() < 3 {
        return Err(AnalysisError::Invalid {
            field: "distinct ustar values",
            value: distinct.len() as f64,
            allowed: "degenerate data: the fit has 3 parameters and needs at least 3 distinct u* values (repeated points add no information)",
        });
    }
    let u2: Vec<f64> = points.iter().map(|p| p.0 * p.0).collect();
    let q: Vec<f64> = points.iter().map(|p| p.1).collect();
    let umin = points.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
    let mut best = (f64::INFINITY, 0.0, 0.0, 0.0);
    for k in 0..400 {
        let ut = umin * k as f64 / 400.0;
        if let Some((c1, c2, rss)) = linear_fit(&u2, &q, ut)
            && rss < best.0
        {
            best = (rss, ut, c1, c2);
        }
    }
    let start = Vector3::new(best.1 * best.1, best.2, best.3);
    let problem = Problem {
        u2: &u2,
        q: &q,
        p: start,
    };
    let (problem, report) = LevenbergMarquardt::new()
        .with_ftol(1e-15)
        .with_xtol(1e-15)
        .with_gtol(1e-15)
        .minimize(problem);
    let mut p = problem.params();
    let mut rss = problem
        .residuals()
        .map(|r| r.norm_squared())
        .unwrap_or(f64::INFINITY);
    // LM should never do worse than its start; keep the start if it did.
    if !(rss <= best.0) {
        p = start;
        rss = best.0;
    }
    if p[0] < 0.0 {
        return Err(AnalysisError::Invalid {
            field: "ustar_t^2",
            value: p[0],
            allowed: "the best fit has a negative u*t^2: the data do not extrapolate to a positive threshold",
        });
    }
    if !(p.iter().all(|v| v.is_finite()) && rss.is_finite()) {
        return Err(AnalysisError::Invalid {
            field: "fit",
            value: rss,
            allowed: "degenerate data: the least-squares problem has no finite solution",
        });
    }
    let ut = p[0].sqrt();
    let n = points.len();
    let (mut sig, mut corr) = (None, None);
    if n > 3 {
        let jac = Problem { u2: &u2, q: &q, p }.jacobian().expect("jacobian");
        let jtj: Matrix3<f64> = jac.transpose() * &jac;
        if let Some(inv) = jtj.try_inverse() {
            let s2 = rss / (n - 3) as f64;
            // delta method for u*t = √T: σ(u*t) = σ_T/(2u*t); rows/columns of T scale by 1/(2u*t)
            let mut cov = inv * s2;
            let scale = 1.0 / (2.0 * ut);
            for k in 0..3 {
                cov[(0, k)] *= scale;
                cov[(k, 0)] *= scale;
            }
            let sd = [cov[(0, 0)].sqrt(), cov[(1, 1)].sqrt(), cov[(2, 2)].sqrt()];
            let mut c = [[0.0; 3]; 3];
            for a in 0..3 {
                for b in 0..3 {
                    c[a][b] = cov[(a, b)] / (sd[a] * sd[b]);
                }
            }
            sig = Some(sd);
            corr = Some(c);
        }
    }
    Ok(ThresholdFit {
        ustar_t: ut,
        c1: p[1],
        c2: p[2],
        sigma_ustar_t: sig.map(|s| s[0]),
        sigma_c1: sig.map(|s| s[1]),
        sigma_c2: sig.map(|s| s[2]),
        correlation: corr,
        rss,
        n,
        converged: report.termination.was_successful(),
    })
}

/// Reads (u*, Q) pairs from CSV text: the first two columns of each record; `#` starts a
/// comment; an optional header line (non-numeric first record) is skipped. Errors name the
/// line.
pub fn read_ustar_q_csv(text: &str) -> Result<Vec<(f64, f64)>, AnalysisError> {
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(false)
        .comment(Some(b'#'))
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let mut out = Vec::new();
    let mut first = true;
    for rec in rdr.records() {
        let rec = rec.map_err(|e| AnalysisError::Csv {
            line: e.position().map_or(0, |p| p.line()),
            reason: e.to_string(),
        })?;
        let line = rec.position().map_or(0, |p| p.line());
        if rec.iter().all(|f| f.is_empty()) {
            continue;
        }
        let parse = |i: usize| -> Result<f64, String> {
            let f = rec
                .get(i)
                .ok_or_else(|| format!("expected 2 columns (ustar, Q), found {}", rec.len()))?;
            f.parse::<f64>()
                .map_err(|_| format!("column {} is '{f}', not a number", i + 1))
        };
        match (parse(0), parse(1)) {
            (Ok(u), Ok(q)) => {
                if !u.is_finite() || !q.is_finite() {
                    return Err(AnalysisError::Csv {
                        line,
                        reason: format!("non-finite value ({u}, {q})"),
                    });
                }
                out.push((u, q));
            }
            (Err(e), _) | (_, Err(e)) => {
                if first && rec.iter().any(|f| f.parse::<f64>().is_err()) && rec.len() >= 2 {
                    // header line
                } else {
                    return Err(AnalysisError::Csv { line, reason: e });
                }
            }
        }
        first = false;
    }
    if out.is_empty() {
        return Err(AnalysisError::Csv {
            line: 0,
            reason: "no data rows".into(),
        });
    }
    Ok(out)
}
