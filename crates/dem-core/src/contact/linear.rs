//! Linear spring–dashpot with exact restitution and Coulomb-capped friction.

use serde::{Deserialize, Serialize};

use super::restitution::{linear_contact_duration, linear_damping_ratio};
use super::{Body, ContactModel, check_range, clamp_symmetric, effective_mass, select};
use crate::DemError;

/// Mass of a median grain in internal units (ρp = d = 1): the unit of the stiffness
/// parameters is m g̃/d with this m.
pub const MEDIAN_MASS: f64 = std::f64::consts::FRAC_PI_6;

/// Tangential law of [`LinearSpringDashpot`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Tangential {
    /// Viscous friction capped by Coulomb, F_t = sign(v_t) min(ν_t |v_t|, μ F_n), no history
    /// (Luding 1998 eq. 48, as in the Durán-model reimplementation of physics.md §1.5).
    /// ν_t = `damping_ratio` × the normal dashpot coefficient of the pair.
    ViscousCoulomb {
        /// ν_t/ν_n (≥ 0; default 1).
        #[serde(default = "one")]
        damping_ratio: f64,
    },
    /// Cundall–Strack tangential spring with dashpot, capped by Coulomb (static friction):
    /// ξ += v_t dt, F_t = k_t ξ + c_t v_t, |F_t| ≤ μ F_n with ξ rescaled when sliding
    /// (the rule of LAMMPS `gran/hooke/history`).
    Spring {
        /// k_t/k_n (> 0; default 2/7).
        #[serde(default = "two_sevenths")]
        stiffness_ratio: f64,
        /// c_t/c_n (≥ 0; default 1/2).
        #[serde(default = "half")]
        damping_ratio: f64,
    },
}

fn one() -> f64 {
    1.0
}
fn two_sevenths() -> f64 {
    2.0 / 7.0
}
fn half() -> f64 {
    0.5
}

impl Default for Tangential {
    fn default() -> Self {
        Tangential::ViscousCoulomb { damping_ratio: 1.0 }
    }
}

/// Parameters of the linear spring–dashpot model. The dashpot of each pair is computed from
/// the target restitution and the pair's effective mass (and the force is never attractive),
/// so the restitution is exactly `restitution` for every pair and every impact speed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinearSpringDashpot {
    /// Normal stiffness k_n in units of m g̃/d, m = (π/6) ρp d³ the mass of a median grain.
    /// `None` (the default in scene files): chosen by the coupled scene from the condition's
    /// expected impact speed (`saltus_coupling::scene::auto_contact`). The programmatic
    /// default is 5000 (Durán et al. 2012, physics.md §1.4); fast impacts (Mars, Pluto) need
    /// far more to keep overlaps ≲ 2 % d.
    #[serde(default)]
    pub stiffness: Option<f64>,
    /// Normal coefficient of restitution e ∈ (0, 1]. Default 0.9 (the seed).
    pub restitution: f64,
    /// Contact friction coefficient μc ≥ 0. Default 0.5 (the seed).
    pub friction: f64,
    /// Tangential law. Default viscous–Coulomb.
    pub tangential: Tangential,
}

impl Default for LinearSpringDashpot {
    fn default() -> Self {
        Self {
            stiffness: Some(5000.0),
            restitution: 0.9,
            friction: 0.5,
            tangential: Tangential::default(),
        }
    }
}

impl LinearSpringDashpot {
    /// Validates the parameters.
    pub fn validate(&self) -> Result<(), DemError> {
        if let Some(k) = self.stiffness {
            check_range(
                "stiffness",
                k,
                1e-300,
                f64::MAX,
                "must be a finite number > 0 (units m g~/d), or None to choose it from the condition",
            )?;
        }
        check_range(
            "restitution",
            self.restitution,
            1e-12,
            1.0,
            "must lie in (0, 1]",
        )?;
        check_range(
            "friction",
            self.friction,
            0.0,
            f64::MAX,
            "must be a finite number >= 0",
        )?;
        match self.tangential {
            Tangential::ViscousCoulomb { damping_ratio } => check_range(
                "damping_ratio",
                damping_ratio,
                0.0,
                f64::MAX,
                "must be a finite number >= 0",
            ),
            Tangential::Spring {
                stiffness_ratio,
                damping_ratio,
            } => {
                check_range(
                    "stiffness_ratio",
                    stiffness_ratio,
                    1e-300,
                    f64::MAX,
                    "must be a finite number > 0",
                )?;
                check_range(
                    "damping_ratio",
                    damping_ratio,
                    0.0,
                    f64::MAX,
                    "must be a finite number >= 0",
                )
            }
        }
    }

    /// The model with its derived constants (damping ratio from e by exact inversion).
    pub fn model(&self) -> Result<Linear, DemError> {
        self.validate()?;
        let Some(stiffness) = self.stiffness else {
            return Err(DemError::Invalid {
                field: "stiffness",
                value: f64::NAN,
                allowed: "not given (None): a coupled scene chooses it from the condition's expected impact speed; a bare DEM needs a value (units m g~/d)",
            });
        };
        let k = stiffness * MEDIAN_MASS;
        let zeta = linear_damping_ratio(self.restitution);
        let (spring, kt, ct_ratio) = match self.tangential {
            Tangential::ViscousCoulomb { damping_ratio } => (false, 0.0, damping_ratio),
            Tangential::Spring {
                stiffness_ratio,
                damping_ratio,
            } => (true, stiffness_ratio * k, damping_ratio),
        };
        Ok(Linear {
            params: *self,
            k,
            zeta,
            mu: self.friction,
            spring,
            kt,
            inv_kt: if kt > 0.0 { 1.0 / kt } else { 0.0 },
            ct_ratio,
        })
    }
}

/// The linear model ready for the kernels (see [`LinearSpringDashpot`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linear {
    params: LinearSpringDashpot,
    k: f64,
    zeta: f64,
    mu: f64,
    spring: bool,
    kt: f64,
    inv_kt: f64,
    ct_ratio: f64,
}

/// Per-pair constants of [`Linear`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LinearPair {
    /// Normal dashpot coefficient c_n = 2ζ√(k m_eff).
    pub c_n: f64,
}

impl Linear {
    /// The parameters.
    pub fn params(&self) -> &LinearSpringDashpot {
        &self.params
    }
    /// Normal stiffness in internal units.
    pub fn stiffness(&self) -> f64 {
        self.k
    }
    /// Damping ratio ζ = c_n/(2√(k m_eff)).
    pub fn damping_ratio(&self) -> f64 {
        self.zeta
    }
}

impl ContactModel for Linear {
    type History = f64;
    type Pair = LinearPair;

    fn name(&self) -> &'static str {
        "linear-spring-dashpot"
    }

    #[inline]
    fn pair(&self, a: &Body, b: &Body) -> LinearPair {
        LinearPair {
            c_n: 2.0 * self.zeta * (self.k * effective_mass(a, b)).sqrt(),
        }
    }

    #[inline(always)]
    fn force(
        &self,
        p: &LinearPair,
        overlap: f64,
        vn: f64,
        vt: f64,
        hist: &mut f64,
        dt: f64,
    ) -> (f64, f64) {
        // never attractive: a compare-select (no NaN special case: a NaN can only come from a
        // non-finite position, which the integrator reports)
        let raw = self.k * overlap - p.c_n * vn;
        let fn_ = if raw > 0.0 { raw } else { 0.0 };
        let cap = self.mu * fn_;
        let ct = self.ct_ratio * p.c_n;
        if self.spring {
            // Coulomb cap without a data-dependent branch (sliding and sticking alternate
            // unpredictably across contacts): selects, compiled to blends
            let trial_xi = *hist + vt * dt;
            let trial = self.kt * trial_xi + ct * vt;
            let f = clamp_symmetric(trial, cap);
            let sliding = trial.abs() > cap;
            *hist = select(sliding, (f - ct * vt) * self.inv_kt, trial_xi);
            (fn_, f)
        } else {
            (fn_, clamp_symmetric(ct * vt, cap))
        }
    }

    fn elastic_energy(&self, _p: &LinearPair, overlap: f64, hist: &f64) -> f64 {
        0.5 * self.k * overlap * overlap
            + if self.spring {
                0.5 * self.kt * hist * hist
            } else {
                0.0
            }
    }

    fn contact_time(&self, a: &Body, b: &Body, _impact_speed: f64) -> f64 {
        linear_contact_duration(self.zeta) / (self.k / effective_mass(a, b)).sqrt()
    }
}
