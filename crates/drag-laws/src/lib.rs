//! # saltus-drag-laws: fluid drag on single grains
//!
//! A [`DragLaw`] gives the drag coefficient C_d of a sphere; everything else (force,
//! acceleration, settling velocity, response time and a **stable velocity update** for a
//! time step of any length) is derived from it by provided methods, which the laws of the
//! seed paper override with exact closed forms.
//!
//! Conventions: `u_rel` is the fluid velocity minus the grain velocity, u_r = u − v (the
//! seed's **u_r**). The drag on the grain is F = (π/8) ρf d² C_d |u_r| u_r: it points along
//! u_r, i.e. against the grain's velocity relative to the fluid. All methods are
//! unit-agnostic (any consistent system; saltus uses d = g̃ = ρp = 1).
//!
//! The seed's drag coefficient (its eq. Drag) is
//!
//! C_d = (√(Re_c/Re_p) + √C_d∞)², Re_p = |u_r| d/ν,
//!
//! implemented by [`PaperForm`] and used by [`Spherical`] (Re_c = 24, C_d∞ = 0.5),
//! [`StokesOnly`] (C_d∞ = 0) and [`RarefiedKnudsen`] (Re_c = 24/f_Kn). [`DragModel`] is the
//! serde enum a scene file names, e.g. `Spherical(re_c: 96, cd_inf: 0.0)`.
#![warn(missing_docs)]

use glam::DVec2;
use serde::{Deserialize, Serialize};

pub mod integrate;
mod paper;
pub use integrate::{DragRates, DragStep, GrainConstants, drag_step, drag_step_in_profile};
pub use paper::{PaperForm, RarefiedKnudsen, Spherical, StokesOnly};

/// Fluid properties seen by a grain.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Fluid {
    /// Fluid density ρf.
    pub density: f64,
    /// Kinematic viscosity ν.
    pub viscosity: f64,
}

/// A spherical grain.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Grain {
    /// Diameter d_p.
    pub diameter: f64,
    /// Density ρp.
    pub density: f64,
}

impl Grain {
    /// Mass ρp π d³/6.
    pub fn mass(&self) -> f64 {
        self.density * std::f64::consts::FRAC_PI_6 * self.diameter.powi(3)
    }
}

/// Errors of drag-law parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DragError {
    /// A parameter is out of range.
    #[error("invalid drag parameter {field} = {value}: {allowed}")]
    Invalid {
        /// Parameter name as written in a scene.
        field: &'static str,
        /// The value given.
        value: f64,
        /// What is allowed.
        allowed: &'static str,
    },
}

/// A single-sphere drag law.
///
/// Implementors supply [`DragLaw::drag_coefficient`]; the provided methods derive the rest.
/// Requirements for the provided methods to be correct: C_d > 0 and C_d Re_p² increasing in
/// Re_p (so that the force magnitude increases with |u_r|), which all physical laws satisfy.
pub trait DragLaw: Send + Sync + std::fmt::Debug {
    /// Short name for output headers.
    fn name(&self) -> &'static str;

    /// Drag coefficient C_d at particle Reynolds number `re_p` = |u_r| d/ν (> 0) for a grain
    /// of diameter `diameter` (the diameter matters for rarefied gases, where Kn = λ/d).
    fn drag_coefficient(&self, re_p: f64, diameter: f64) -> f64;

    /// Magnitude of the drag force at relative speed `w` = |u_r| ≥ 0.
    fn force_magnitude(&self, w: f64, fluid: Fluid, diameter: f64) -> f64 {
        if w <= 0.0 {
            return 0.0;
        }
        let re_p = w * diameter / fluid.viscosity;
        std::f64::consts::FRAC_PI_8
            * fluid.density
            * diameter
            * diameter
            * self.drag_coefficient(re_p, diameter)
            * w
            * w
    }

    /// Drag force on the grain, F = (π/8) ρf d² C_d |u_r| u_r.
    fn force(&self, u_rel: DVec2, fluid: Fluid, diameter: f64) -> DVec2 {
        let w = u_rel.length();
        if w == 0.0 {
            return DVec2::ZERO;
        }
        u_rel * (self.force_magnitude(w, fluid, diameter) / w)
    }

    /// Acceleration of the grain by drag, F/m.
    fn acceleration(&self, u_rel: DVec2, fluid: Fluid, grain: Grain) -> DVec2 {
        self.force(u_rel, fluid, grain.diameter) / grain.mass()
    }

    /// d|F|/dw at relative speed `w` (central difference by default).
    fn force_derivative(&self, w: f64, fluid: Fluid, diameter: f64) -> f64 {
        let h = (w.abs() * 1e-6).max(1e-12);
        let lo = (w - h).max(0.0);
        (self.force_magnitude(w + h, fluid, diameter) - self.force_magnitude(lo, fluid, diameter))
            / (w + h - lo)
    }

    /// Particle response time τ_p(w) = w/|a(w)|: the e-folding time of the relative speed
    /// under the locally linearised drag. At w → 0 it tends to the Stokes response time.
    fn response_time(&self, w: f64, fluid: Fluid, grain: Grain) -> f64 {
        let w = w.max(1e-12 * fluid.viscosity / grain.diameter);
        w * grain.mass() / self.force_magnitude(w, fluid, grain.diameter)
    }

    /// Terminal settling speed under a (buoyancy-reduced) gravity `g_tilde`: the w at which
    /// |F(w)| = m g̃. The default solves the balance by a bracketed secant/bisection search to
    /// machine precision; closed forms override it.
    fn settling_velocity(&self, fluid: Fluid, grain: Grain, g_tilde: f64) -> f64 {
        let weight = grain.mass() * g_tilde;
        let f = |w: f64| self.force_magnitude(w, fluid, grain.diameter) - weight;
        let mut hi = 1.0_f64.max(g_tilde * self.response_time(0.0, fluid, grain));
        while f(hi) < 0.0 {
            hi *= 2.0;
        }
        bracketed_root(f, 0.0, hi)
    }

    /// Constants of this law for one grain in one fluid, computed once per grain (they are
    /// carried in a grain column and passed to [`DragLaw::rates`] every step). The default
    /// stores (d, 1/m, ρf, ν) for the default `rates`; the seed's laws store the coefficients
    /// of φ(w) = c₀ + c₁√w + c₂w.
    fn grain_constants(&self, fluid: Fluid, grain: Grain) -> GrainConstants {
        GrainConstants([
            grain.diameter,
            1.0 / grain.mass(),
            fluid.density,
            fluid.viscosity,
        ])
    }

    /// The drag rates at relative speed `w` ≥ 0 for a grain with constants `c` (from
    /// [`DragLaw::grain_constants`]): φ = a(w)/w and λ∥ = da/dw (a = |F|/m), as used by
    /// [`integrate::drag_step`]. The default evaluates [`DragLaw::force_magnitude`] and
    /// [`DragLaw::force_derivative`] (φ at w → 0 from Re_p = 10⁻⁹).
    fn rates(&self, w: f64, c: &GrainConstants) -> DragRates {
        let [d, inv_m, density, viscosity] = c.0;
        let fluid = Fluid { density, viscosity };
        let w_eff = w.max(1e-9 * viscosity / d);
        DragRates {
            phi: self.force_magnitude(w_eff, fluid, d) / w_eff * inv_m,
            slope: self.force_derivative(w, fluid, d) * inv_m,
        }
    }

    /// **Stable velocity update.** The relative velocity after a time `dt` under drag alone,
    /// with the fluid velocity held fixed: du_r/dt = −a(u_r). Under drag alone u_r keeps its
    /// direction and its magnitude decays monotonically, so the update returns
    /// `u_rel · w(dt)/w(0)`, with 0 ≤ w(dt) ≤ w(0) for every `dt` however large.
    ///
    /// The default is backward Euler in the magnitude (w₁ + dt a(w₁) = w₀, solved to machine
    /// precision): unconditionally monotone and non-overshooting, first-order accurate.
    /// [`PaperForm`] overrides it with the exact solution.
    fn relax(&self, u_rel: DVec2, fluid: Fluid, grain: Grain, dt: f64) -> DVec2 {
        let w0 = u_rel.length();
        if w0 == 0.0 || dt <= 0.0 {
            return u_rel;
        }
        let m = grain.mass();
        let g = |w: f64| w + dt * self.force_magnitude(w, fluid, grain.diameter) / m - w0;
        let w1 = bracketed_root(g, 0.0, w0);
        u_rel * (w1 / w0)
    }
}

/// Root of an increasing function on [lo, hi] with f(lo) ≤ 0 ≤ f(hi), by Illinois-modified
/// regula falsi with bisection safeguard, to machine precision.
pub(crate) fn bracketed_root(f: impl Fn(f64) -> f64, mut lo: f64, mut hi: f64) -> f64 {
    let mut flo = f(lo);
    let mut fhi = f(hi);
    if flo >= 0.0 {
        return lo;
    }
    if fhi <= 0.0 {
        return hi;
    }
    let mut side = 0i8;
    for _ in 0..200 {
        let mut x = (lo * fhi - hi * flo) / (fhi - flo);
        if !(x > lo && x < hi) {
            x = 0.5 * (lo + hi);
        }
        let fx = f(x);
        if fx == 0.0 {
            return x;
        }
        if fx < 0.0 {
            lo = x;
            flo = fx;
            if side == -1 {
                fhi *= 0.5;
            }
            side = -1;
        } else {
            hi = x;
            fhi = fx;
            if side == 1 {
                flo *= 0.5;
            }
            side = 1;
        }
        if hi - lo <= 4.0 * f64::EPSILON * hi.abs().max(f64::MIN_POSITIVE) {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// The drag laws a scene can name. `DragModel::law` is matched once per run; the step loop
/// is generic over the chosen law.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum DragModel {
    /// The seed's law with free parameters, default (Re_c, C_d∞) = (24, 0.5).
    Spherical(Spherical),
    /// Stokes drag only, C_d = Re_c/Re_p (C_d∞ = 0).
    StokesOnly(StokesOnly),
    /// Knudsen-corrected Stokes part, Re_c = 24/f_Kn(λ/d_p).
    RarefiedKnudsen(RarefiedKnudsen),
}

impl Default for DragModel {
    fn default() -> Self {
        DragModel::Spherical(Spherical::default())
    }
}

impl DragModel {
    /// Validates the parameters.
    pub fn validate(&self) -> Result<(), DragError> {
        match self {
            DragModel::Spherical(l) => l.validate(),
            DragModel::StokesOnly(l) => l.validate(),
            DragModel::RarefiedKnudsen(l) => l.validate(),
        }
    }
    /// The law's parameters in the seed's form for a grain of diameter `diameter`.
    pub fn paper_form(&self, diameter: f64) -> PaperForm {
        match self {
            DragModel::Spherical(l) => l.form(),
            DragModel::StokesOnly(l) => l.form(),
            DragModel::RarefiedKnudsen(l) => l.form(diameter),
        }
    }
}
