//! The seed paper's scaling laws for the cessation threshold and the transport rate, in
//! dimensionless ("+") and dimensional form, with their validity limits.
//!
//! Equation names are the seed's LaTeX labels: (Ut), (Utgeneral), (Dgeneral), (Q),
//! (Qgeneral), (utDimensional), (QDimensional), (delta_vs).

use serde::Serialize;

pub mod kinematics;

use saltus_units::{ControlParameters, Environment};

/// Parameters (D*_min, u⁺_{*t,min}) of the cessation-threshold law (Ut).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ThresholdLaw {
    /// Location D*_min of the minimum of u⁺_{*t}(D*).
    pub d_star_min: f64,
    /// Minimum value u⁺_{*t,min}.
    pub u_min: f64,
}

impl ThresholdLaw {
    /// The fit to the seed's simulations: (16, 1.6).
    pub const SIMULATIONS: ThresholdLaw = ThresholdLaw {
        d_star_min: 16.0,
        u_min: 1.6,
    };
    /// The fit to experiments: (18, 2.3) (also the constants of (utDimensional)).
    pub const EXPERIMENTS: ThresholdLaw = ThresholdLaw {
        d_star_min: 18.0,
        u_min: 2.3,
    };

    /// (Ut): u⁺_{*t} = u⁺_min max[(D*/D*_min)^{−1/2}, (D*/D*_min)^{1/2}] (saltation).
    pub fn saltation(&self, d_star: f64) -> f64 {
        let r = d_star / self.d_star_min;
        self.u_min * r.powf(-0.5).max(r.sqrt())
    }

    /// (Utgeneral): √f_s times (Ut), bridging saltation and turbulent bedload.
    pub fn general(&self, s: f64, d_star: f64) -> f64 {
        f_s(s).sqrt() * self.saltation(d_star)
    }
}

/// The bedload correction f_s = (1 + √(10/s))⁻¹ of (Utgeneral) and (Qgeneral).
pub fn f_s(s: f64) -> f64 {
    1.0 / (1.0 + (10.0 / s).sqrt())
}

/// Which D* to use in the threshold laws.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum DStar {
    /// D* = √s d⁺ (continuum drag, Re_c = 24).
    Standard,
    /// (Dgeneral): D* = √f_Kn √s d⁺ (rarefied drag, Re_c = 24/f_Kn).
    Rarefied,
}

/// (Q): Q⁺ = d⁺^{3/2} [1.7 s^{1/3}(Θ−Θt) + 12 s^{1/3}(Θ−Θt)²] for saltation with Ga√s > 81;
/// 0 below threshold.
pub fn transport_rate_saltation(s: f64, d_plus: f64, theta: f64, theta_t: f64) -> f64 {
    let x = (theta - theta_t).max(0.0);
    d_plus.powf(1.5) * s.cbrt() * (1.7 * x + 12.0 * x * x)
}

/// (Qgeneral): Q⁺ = d⁺^{3/2} [1.7 s^{1/3}(Θ−Θt) + 13 f_s s^{1/3}(Θ−Θt)²]; 0 below threshold.
pub fn transport_rate_general(s: f64, d_plus: f64, theta: f64, theta_t: f64) -> f64 {
    let x = (theta - theta_t).max(0.0);
    d_plus.powf(1.5) * s.cbrt() * (1.7 * x + 13.0 * f_s(s) * x * x)
}

/// Hop height near threshold predicted from (delta_vs), u⁺_{*t} (v_z⁺²)‾_t = 1.5 v_s⁺^{3/4},
/// with v_s⁺ = D*²/18: returns (v_z²)‾_t/(g̃ d), the seed's regime variable (calibrated on
/// saltation simulations only).
pub fn hop_height_over_d(ustar_t_plus: f64, d_star: f64, d_plus: f64) -> f64 {
    let vs = d_star * d_star / 18.0;
    1.5 * vs.powf(0.75) / ustar_t_plus / d_plus
}

/// Dimensional forms.
pub mod dimensional {
    use super::ThresholdLaw;
    use saltus_units::Environment;

    /// (utDimensional): u*t = u_min (g̃ν)^{1/3} max[(D*/D*_min)^{−1/2}, (D*/D*_min)^{1/2}], m/s.
    pub fn ustar_t(env: &Environment, law: &ThresholdLaw, d_star: f64) -> f64 {
        law.saltation(d_star) * (env.g_tilde() * env.nu).cbrt()
    }

    /// (QDimensional), corrected: the transport rate Q in kg/(m s) of law (Q),
    ///
    /// Q = 1.7 s^{1/3} ρf √(d/g̃)(u*² − u*t²) + 12 s^{−2/3} ρf (g̃³d)^{−1/2}(u*² − u*t²)².
    ///
    /// **Correction of the seed.** The seed prints the prefactors with ρp instead of ρf. From
    /// Q = ρp ν Q⁺, ν d⁺^{3/2} = √(g̃ d³) and Θ = u*²/(s g̃ d):
    /// Q = ρp √(g̃d³)[1.7 s^{1/3} Δ/(s g̃ d) + 12 s^{1/3} Δ²/(s g̃ d)²] with Δ = u*² − u*t²,
    /// = 1.7 s^{−2/3} ρp √(d/g̃) Δ + 12 s^{−5/3} ρp (g̃³d)^{−1/2} Δ², and ρp s^{−1} = ρf.
    /// The printed form is larger by exactly a factor s (2000 for Earth air).
    pub fn transport_rate(env: &Environment, ustar: f64, ustar_t: f64) -> f64 {
        let s = env.s();
        let gt = env.g_tilde();
        let delta = (ustar * ustar - ustar_t * ustar_t).max(0.0);
        1.7 * s.cbrt() * env.rho_f * (env.d / gt).sqrt() * delta
            + 12.0 * s.powf(-2.0 / 3.0) * env.rho_f / (gt.powi(3) * env.d).sqrt() * delta * delta
    }

    /// The seed's (QDimensional) exactly as printed (with ρp): kept only to document and test
    /// the discrepancy; do not use.
    pub fn transport_rate_as_printed(env: &Environment, ustar: f64, ustar_t: f64) -> f64 {
        let s = env.s();
        let gt = env.g_tilde();
        let delta = (ustar * ustar - ustar_t * ustar_t).max(0.0);
        1.7 * s.cbrt() * env.rho_p * (env.d / gt).sqrt() * delta
            + 12.0 * s.powf(-2.0 / 3.0) * env.rho_p / (gt.powi(3) * env.d).sqrt() * delta * delta
    }
}

/// Transport regime near threshold (the seed's criterion: bedload if (v_z²)‾_t/g̃ < d).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Regime {
    /// Hop height ≥ d.
    Saltation,
    /// Hop height < d, Ga√s > 81 (grains penetrate the log layer: turbulent bedload).
    TurbulentBedload,
    /// Hop height < d with Ga√s ≤ 81: viscous bedload, outside the laws' calibration.
    ViscousBedload,
}

/// A warning about the applicability of a law: a code and the reason.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Warning {
    /// Stable identifier.
    pub code: &'static str,
    /// Human-readable reason.
    pub message: String,
}

/// Threshold prediction of one parameter set.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ThresholdPrediction {
    /// Which fit: "simulations (16, 1.6)" or "experiments (18, 2.3)".
    pub fit: &'static str,
    /// The law's parameters.
    pub law: ThresholdLaw,
    /// u⁺_{*t} from (Ut) (saltation).
    pub ustar_t_plus_saltation: f64,
    /// u⁺_{*t} from (Utgeneral).
    pub ustar_t_plus_general: f64,
    /// Θt from (Ut).
    pub theta_t_saltation: f64,
    /// Θt from (Utgeneral).
    pub theta_t_general: f64,
    /// Dimensional u*t (m/s) from (Ut), if the environment is dimensional.
    pub ustar_t_saltation_m_s: Option<f64>,
    /// Dimensional u*t (m/s) from (Utgeneral).
    pub ustar_t_general_m_s: Option<f64>,
}

/// Transport-rate prediction of one parameter set at a given Θ.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RatePrediction {
    /// Which threshold fit was used.
    pub fit: &'static str,
    /// Q⁺ from (Q) with Θt from (Ut).
    pub q_plus_saltation: f64,
    /// Q⁺ from (Qgeneral) with Θt from (Utgeneral).
    pub q_plus_general: f64,
    /// Q (kg/(m s)) from (Q), if dimensional.
    pub q_saltation_kg_m_s: Option<f64>,
    /// Q (kg/(m s)) from (Qgeneral), if dimensional.
    pub q_general_kg_m_s: Option<f64>,
}

/// Everything `saltus predict` reports for one condition.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Prediction {
    /// Density ratio s.
    pub s: f64,
    /// Galileo number Ga.
    pub ga: f64,
    /// d⁺.
    pub d_plus: f64,
    /// D* = √s d⁺.
    pub d_star: f64,
    /// Knudsen number, if known.
    pub kn: Option<f64>,
    /// f_Kn (1 if unknown).
    pub f_kn: f64,
    /// The D* used in the threshold laws (rarefied when Kn is known and s ≥ 10⁶).
    pub d_star_used: f64,
    /// Which D* was used.
    pub d_star_kind: DStar,
    /// Ga√s.
    pub ga_sqrt_s: f64,
    /// f_s.
    pub f_s: f64,
    /// Predicted hop height (v_z²)‾_t/(g̃d) from (delta_vs) with the simulation fit.
    pub hop_height_over_d: f64,
    /// Predicted regime.
    pub regime: Regime,
    /// Threshold for both parameter sets (simulations first).
    pub thresholds: Vec<ThresholdPrediction>,
    /// Shields number asked for, if any.
    pub theta: Option<f64>,
    /// Shear velocity asked for (m/s), if dimensional.
    pub ustar_m_s: Option<f64>,
    /// Transport rates at `theta`, per parameter set.
    pub rates: Vec<RatePrediction>,
    /// Where the laws do not apply, and why.
    pub warnings: Vec<Warning>,
}

/// Above this s drag rarefaction matters (the seed: "f_Kn ≃ 1 for s ≲ 10⁶").
const RAREFIED_S: f64 = 1e6;

impl Prediction {
    /// The first quantity of the prediction that is not a finite number, with its value
    /// (inputs far outside any physical range, e.g. d = 1e300 m, overflow the laws).
    pub fn first_non_finite(&self) -> Option<(&'static str, f64)> {
        let mut all: Vec<(&'static str, f64)> = vec![
            ("s", self.s),
            ("Ga", self.ga),
            ("d+", self.d_plus),
            ("D*", self.d_star),
            ("f_Kn", self.f_kn),
            ("D* used", self.d_star_used),
            ("Ga sqrt(s)", self.ga_sqrt_s),
            ("f_s", self.f_s),
            ("hop height", self.hop_height_over_d),
        ];
        if let Some(k) = self.kn {
            all.push(("Kn", k));
        }
        for t in &self.thresholds {
            all.extend([
                ("u*t+ (Ut)", t.ustar_t_plus_saltation),
                ("u*t+ (Utgeneral)", t.ustar_t_plus_general),
                ("Theta_t (Ut)", t.theta_t_saltation),
                ("Theta_t (Utgeneral)", t.theta_t_general),
            ]);
            all.extend(t.ustar_t_saltation_m_s.map(|v| ("u*t (Ut) [m/s]", v)));
            all.extend(t.ustar_t_general_m_s.map(|v| ("u*t (Utgeneral) [m/s]", v)));
        }
        for r in &self.rates {
            all.extend([
                ("Q+ (Q)", r.q_plus_saltation),
                ("Q+ (Qgeneral)", r.q_plus_general),
            ]);
            all.extend(r.q_saltation_kg_m_s.map(|v| ("Q (Q) [kg/(m s)]", v)));
            all.extend(r.q_general_kg_m_s.map(|v| ("Q (Qgeneral) [kg/(m s)]", v)));
        }
        all.into_iter().find(|(_, v)| !v.is_finite())
    }
}

/// Predicts threshold, regime and (with `theta`) transport rate.
///
/// `env` (optional) supplies dimensional conversions; `control` the dimensionless numbers.
pub fn predict(
    control: &ControlParameters,
    env: Option<&Environment>,
    theta: Option<f64>,
) -> Prediction {
    let s = control.s;
    let d_plus = control.d_plus();
    let d_star = control.d_star();
    let mut warnings = Vec::new();
    let (d_star_used, d_star_kind) = match control.kn {
        Some(_) if s >= RAREFIED_S => (control.d_star_rarefied(), DStar::Rarefied),
        Some(kn) => {
            if control.f_kn() > 1.05 {
                warnings.push(Warning {
                    code: "rarefaction_below_1e6",
                    message: format!(
                        "f_Kn = {:.3} (Kn = {kn:.3}) although s < 1e6; the seed applies (Dgeneral) only for s >= 1e6, so the standard D* is used",
                        control.f_kn()
                    ),
                });
            }
            (d_star, DStar::Standard)
        }
        None => {
            if s >= RAREFIED_S {
                warnings.push(Warning {
                    code: "rarefaction_unknown",
                    message: "s >= 1e6 but no gas properties (speed of sound) given: drag rarefaction (Dgeneral) ignored, D* may be too small".into(),
                });
            }
            (d_star, DStar::Standard)
        }
    };
    let ga_sqrt_s = control.ga_sqrt_s();
    if ga_sqrt_s <= 81.0 {
        warnings.push(Warning {
            code: "viscous_bedload",
            message: format!(
                "Ga*sqrt(s) = {ga_sqrt_s:.3} <= 81: the laws (Q), (Qgeneral) and (Utgeneral) were calibrated for Ga*sqrt(s) > 81; viscous bedload is not covered"
            ),
        });
    }
    let sim = ThresholdLaw::SIMULATIONS;
    let hop = hop_height_over_d(sim.saltation(d_star_used), d_star_used, d_plus);
    let regime = if hop >= 1.0 {
        Regime::Saltation
    } else if ga_sqrt_s > 81.0 {
        Regime::TurbulentBedload
    } else {
        Regime::ViscousBedload
    };
    if regime != Regime::Saltation {
        warnings.push(Warning {
            code: "bedload",
            message: format!(
                "predicted hop height {hop:.3} d < d: bedload; use the generalised laws (Utgeneral), (Qgeneral); (Ut), (Q) and the hop-height relation (delta_vs) are saltation fits"
            ),
        });
    }
    if s < 10.0 && d_star_used < sim.d_star_min {
        warnings.push(Warning {
            code: "bedload_small_d_star",
            message: format!(
                "s < 10 and D* = {d_star_used:.3} < 16: the seed's turbulent-bedload generalisation is defined for D* >~ D*_min (Ga s^(1/4) >~ 64)"
            ),
        });
    }
    let thresholds: Vec<ThresholdPrediction> = [
        ("simulations (16, 1.6)", sim),
        ("experiments (18, 2.3)", ThresholdLaw::EXPERIMENTS),
    ]
    .into_iter()
    .map(|(fit, law)| {
        let us = law.saltation(d_star_used);
        let ug = law.general(s, d_star_used);
        let scale = env.map(|e| e.plus_velocity());
        ThresholdPrediction {
            fit,
            law,
            ustar_t_plus_saltation: us,
            ustar_t_plus_general: ug,
            theta_t_saltation: control.theta(us),
            theta_t_general: control.theta(ug),
            ustar_t_saltation_m_s: scale.map(|v| us * v),
            ustar_t_general_m_s: scale.map(|v| ug * v),
        }
    })
    .collect();
    let mut rates = Vec::new();
    if let Some(theta) = theta {
        for t in &thresholds {
            let qs = transport_rate_saltation(s, d_plus, theta, t.theta_t_saltation);
            let qg = transport_rate_general(s, d_plus, theta, t.theta_t_general);
            rates.push(RatePrediction {
                fit: t.fit,
                q_plus_saltation: qs,
                q_plus_general: qg,
                q_saltation_kg_m_s: env.map(|e| e.q_from_plus(qs)),
                q_general_kg_m_s: env.map(|e| e.q_from_plus(qg)),
            });
        }
        if theta
            <= thresholds[0]
                .theta_t_general
                .min(thresholds[0].theta_t_saltation)
        {
            warnings.push(Warning {
                code: "below_threshold",
                message: format!(
                    "Theta = {theta:.4e} is below the cessation threshold Theta_t = {:.4e} (simulation fit): no equilibrium transport (Q = 0)",
                    thresholds[0].theta_t_general
                ),
            });
        }
    }
    Prediction {
        s,
        ga: control.ga,
        d_plus,
        d_star,
        kn: control.kn,
        f_kn: control.f_kn(),
        d_star_used,
        d_star_kind,
        ga_sqrt_s,
        f_s: f_s(s),
        hop_height_over_d: hop,
        regime,
        thresholds,
        theta,
        ustar_m_s: env.zip(theta).map(|(e, t)| e.ustar(t)),
        rates,
        warnings,
    }
}
