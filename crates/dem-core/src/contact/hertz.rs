//! Hertz–Mindlin contact with exact restitution.

use serde::{Deserialize, Serialize};

use super::restitution::{hertz_collision, hertz_damping_coefficient};
use super::{Body, ContactModel, check_range, clamp_symmetric, effective_mass, effective_radius};
use crate::DemError;

/// Parameters of the Hertz–Mindlin model (no-slip Mindlin tangential stiffness with
/// Coulomb cap), with Tsuji-type damping whose coefficient is computed from the target
/// restitution by solving the dimensionless collision exactly, so that the restitution is
/// `restitution` for every pair and impact speed.
///
/// Normal: F_n = max(0, (4/3)E*√R* δ^{3/2} + α √(m* k_H) δ^{1/4} δ̇).
/// Tangential: k_t = 8G*√(R*δ), ξ += v_t dt, F_t = k_t ξ + α √(m* k_t) v_t, |F_t| ≤ μF_n.
/// Same material for both bodies: E* = E/(2(1−ν²)), G* = E/(4(2−ν)(1+ν)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HertzMindlin {
    /// Young's modulus E in units of ρp g̃ d. `None` (the default in scene files): chosen by
    /// the coupled scene from the condition's expected impact speed. The programmatic default
    /// is 10⁷ (an overlap of ~1 % d at impact speed 10 √(g̃d)); real minerals are ~10¹⁰ and
    /// need a far smaller time step.
    #[serde(default)]
    pub young: Option<f64>,
    /// Poisson ratio ν ∈ [0, 0.5). Default 0.3.
    pub poisson: f64,
    /// Normal coefficient of restitution e ∈ (0, 1]. Default 0.9.
    pub restitution: f64,
    /// Contact friction coefficient μc ≥ 0. Default 0.5.
    pub friction: f64,
    /// Impact speed (in √(g̃d)) used to choose the time step: the Hertz contact time
    /// shrinks as v^{-1/5}. Default 10.
    pub reference_speed: f64,
}

impl Default for HertzMindlin {
    fn default() -> Self {
        Self {
            young: Some(1e7),
            poisson: 0.3,
            restitution: 0.9,
            friction: 0.5,
            reference_speed: 10.0,
        }
    }
}

impl HertzMindlin {
    /// Validates the parameters.
    pub fn validate(&self) -> Result<(), DemError> {
        if let Some(e) = self.young {
            check_range(
                "young",
                e,
                1e-300,
                f64::MAX,
                "must be a finite number > 0 (units rho_p g~ d), or None to choose it from the condition",
            )?;
        }
        check_range(
            "poisson",
            self.poisson,
            0.0,
            0.499_999,
            "must lie in [0, 0.5)",
        )?;
        check_range(
            "restitution",
            self.restitution,
            1e-6,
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
        check_range(
            "reference_speed",
            self.reference_speed,
            1e-300,
            f64::MAX,
            "must be a finite number > 0",
        )
    }

    /// The model with derived constants.
    pub fn model(&self) -> Result<Hertz, DemError> {
        self.validate()?;
        let Some(young) = self.young else {
            return Err(DemError::Invalid {
                field: "young",
                value: f64::NAN,
                allowed: "not given (None): a coupled scene chooses it from the condition's expected impact speed; a bare DEM needs a value (units rho_p g~ d)",
            });
        };
        let nu = self.poisson;
        let alpha = hertz_damping_coefficient(self.restitution);
        let (_, duration) = hertz_collision(alpha);
        Ok(Hertz {
            params: *self,
            e_star: young / (2.0 * (1.0 - nu * nu)),
            g_star: young / (4.0 * (2.0 - nu) * (1.0 + nu)),
            alpha,
            duration,
        })
    }
}

/// The Hertz–Mindlin model ready for the kernels (see [`HertzMindlin`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hertz {
    params: HertzMindlin,
    e_star: f64,
    g_star: f64,
    alpha: f64,
    duration: f64,
}

impl Hertz {
    /// The parameters.
    pub fn params(&self) -> &HertzMindlin {
        &self.params
    }
    /// The Tsuji damping coefficient α (from the restitution).
    pub fn alpha(&self) -> f64 {
        self.alpha
    }
}

/// Per-pair constants of [`Hertz`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct HertzPair {
    k_h: f64,
    c_h: f64,
    kt0: f64,
    inv_kt0: f64,
    ct0: f64,
}

impl ContactModel for Hertz {
    type History = f64;
    type Pair = HertzPair;

    fn name(&self) -> &'static str {
        "hertz-mindlin"
    }

    fn pair(&self, a: &Body, b: &Body) -> HertzPair {
        let m = effective_mass(a, b);
        let r = effective_radius(a, b);
        let k_h = 4.0 / 3.0 * self.e_star * r.sqrt();
        let kt0 = 8.0 * self.g_star * r.sqrt();
        HertzPair {
            k_h,
            c_h: self.alpha * (m * k_h).sqrt(),
            kt0,
            inv_kt0: 1.0 / kt0,
            ct0: self.alpha * (m * kt0).sqrt(),
        }
    }

    #[inline(always)]
    fn force(
        &self,
        p: &HertzPair,
        overlap: f64,
        vn: f64,
        vt: f64,
        hist: &mut f64,
        dt: f64,
    ) -> (f64, f64) {
        let s = overlap.sqrt();
        let q = s.sqrt();
        let fn_ = (p.k_h * overlap * s - p.c_h * q * vn).max(0.0);
        let cap = self.params.friction * fn_;
        let kt = p.kt0 * s;
        let ct = p.ct0 * q;
        let trial_xi = *hist + vt * dt;
        let trial = kt * trial_xi + ct * vt;
        let f = clamp_symmetric(trial, cap);
        // branch-free Coulomb cap (see the linear model); overlap > 0 so 1/k_t is finite
        let sliding = (trial.abs() > cap) as u8 as f64;
        *hist = sliding * ((f - ct * vt) * (p.inv_kt0 / s)) + (1.0 - sliding) * trial_xi;
        (fn_, f)
    }

    fn elastic_energy(&self, p: &HertzPair, overlap: f64, hist: &f64) -> f64 {
        // ∫ k_H δ^{3/2} dδ = (2/5) k_H δ^{5/2}; tangential spring at the current stiffness
        0.4 * p.k_h * overlap * overlap * overlap.sqrt()
            + 0.5 * p.kt0 * overlap.sqrt() * hist * hist
    }

    fn contact_time(&self, a: &Body, b: &Body, impact_speed: f64) -> f64 {
        let v = if impact_speed > 0.0 {
            impact_speed
        } else {
            self.params.reference_speed
        };
        let k_h = 4.0 / 3.0 * self.e_star * effective_radius(a, b).sqrt();
        // t0 = δ0/v0 = (m*/k_H)^{2/5} v^{-1/5}
        self.duration * (effective_mass(a, b) / k_h).powf(0.4) * v.powf(-0.2)
    }
}
