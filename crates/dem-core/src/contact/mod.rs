//! Contact models: the `ContactModel` trait and the built-in laws.
//!
//! Geometry and sign conventions (quasi-2D, x–z plane, spin ω about y):
//!
//! * n = (x_j − x_i)/|x_j − x_i| points from grain i to grain j; overlap δ = r_i + r_j − |x_j − x_i|.
//! * t = (n_z, −n_x). A point at offset r from a centre spinning at ω_y moves with ω_y (r_z, −r_x),
//!   so the contact points move with v_i + ω_i r_i t and v_j − ω_j r_j t.
//! * The contact point lies in the middle of the overlap, at lever arms l_i = r_i − δ/2 and
//!   l_j = r_j − δ/2 from the centres (l_i + l_j = |x_j − x_i|), so that torques conserve
//!   angular momentum exactly.
//! * Relative contact velocity (j's point minus i's): normal part `vn` (< 0 approaching) and
//!   tangential part `vt` = (v_j − v_i)·t − (ω_i l_i + ω_j l_j).
//! * A model returns the normal force magnitude `fn_` ≥ 0 (repulsive) and the tangential
//!   force `ft` acting on i along t. The force on i is −fn_ n + ft t, on j its opposite;
//!   the torques are τ_i = l_i ft and τ_j = l_j ft (both with the same sign).

mod hertz;
mod linear;
pub mod restitution;

pub use hertz::{Hertz, HertzMindlin, HertzPair};
pub use linear::{Linear, LinearPair, LinearSpringDashpot, MEDIAN_MASS, Tangential};

use serde::{Deserialize, Serialize};

/// Per-contact state carried between steps (e.g. a tangential spring elongation).
///
/// It must round-trip through a flat list of f64 for checkpoints and state hashes.
pub trait HistoryState:
    Copy + Default + Send + Sync + std::fmt::Debug + PartialEq + 'static
{
    /// Number of f64 values.
    const LEN: usize;
    /// Appends the state's values.
    fn write(&self, out: &mut Vec<f64>);
    /// Reads a state from exactly `LEN` values.
    fn read(values: &[f64]) -> Self;
    /// `self` if `keep`, else the default (a contact that ended forgets its history). The
    /// kernels call it for every pair of the list, so implementations should be branch-free
    /// (the default is a plain `if`).
    #[inline(always)]
    fn keep_if(self, keep: bool) -> Self {
        if keep { self } else { Self::default() }
    }
}

impl HistoryState for () {
    const LEN: usize = 0;
    fn write(&self, _out: &mut Vec<f64>) {}
    fn read(_values: &[f64]) -> Self {}
}

impl HistoryState for f64 {
    const LEN: usize = 1;
    fn write(&self, out: &mut Vec<f64>) {
        out.push(*self);
    }
    fn read(values: &[f64]) -> Self {
        values[0]
    }
    #[inline(always)]
    fn keep_if(self, keep: bool) -> Self {
        select(keep, self, 0.0)
    }
}

/// What a model knows about one body of a contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    /// Radius (`f64::INFINITY` for a flat wall).
    pub radius: f64,
    /// Inverse mass (0 for glued grains and walls).
    pub inv_mass: f64,
}

impl Body {
    /// A flat immobile wall.
    pub const WALL: Body = Body {
        radius: f64::INFINITY,
        inv_mass: 0.0,
    };
}

/// Clamps `x` to [−cap, cap] with plain compare-selects (one minsd/maxsd each). Unlike
/// `f64::max/min` it does not special-case NaN: a NaN here can only come from a non-finite
/// position, which the integrator reports.
#[inline(always)]
pub fn clamp_symmetric(x: f64, cap: f64) -> f64 {
    let lo = if x < -cap { -cap } else { x };
    if lo > cap { cap } else { lo }
}

/// `if c { a } else { b }` as a bit select, so that the compiler emits a blend rather than an
/// unpredictable branch.
#[inline(always)]
pub fn select(c: bool, a: f64, b: f64) -> f64 {
    let mask = (c as u64).wrapping_neg();
    f64::from_bits((a.to_bits() & mask) | (b.to_bits() & !mask))
}

/// Effective mass 1/(1/m_i + 1/m_j); infinite for two immobile bodies.
#[inline]
pub fn effective_mass(a: &Body, b: &Body) -> f64 {
    1.0 / (a.inv_mass + b.inv_mass)
}

/// Effective radius r_i r_j/(r_i + r_j) (r_i for a wall).
#[inline]
pub fn effective_radius(a: &Body, b: &Body) -> f64 {
    if a.radius.is_infinite() {
        b.radius
    } else if b.radius.is_infinite() {
        a.radius
    } else {
        a.radius * b.radius / (a.radius + b.radius)
    }
}

/// A contact force law. Implement it to plug a custom model into the DEM; the kernels are
/// generic over it (no dynamic dispatch in the hot loop).
pub trait ContactModel: Send + Sync + std::fmt::Debug {
    /// Per-contact history.
    type History: HistoryState;
    /// Per-pair constants computed once when a pair enters the neighbour list (e.g. the
    /// effective mass and damping coefficient), so that the per-step kernel avoids divisions
    /// and square roots.
    type Pair: Copy + Send + Sync + Default + std::fmt::Debug;

    /// Short name.
    fn name(&self) -> &'static str;

    /// Pair constants for bodies `a`, `b`.
    fn pair(&self, a: &Body, b: &Body) -> Self::Pair;

    /// Forces for an overlapping contact (`overlap` > 0): returns (fn_ ≥ 0, ft) in the
    /// conventions of this module. `vn`, `vt` are the relative contact velocities, `dt`
    /// the time step (for history integration).
    fn force(
        &self,
        pair: &Self::Pair,
        overlap: f64,
        vn: f64,
        vt: f64,
        hist: &mut Self::History,
        dt: f64,
    ) -> (f64, f64);

    /// Duration of a binary collision of bodies `a` and `b` at normal impact speed
    /// `impact_speed` (for the time-step choice; models with linear springs ignore the speed;
    /// 0 means the model's reference speed).
    fn contact_time(&self, a: &Body, b: &Body, impact_speed: f64) -> f64;

    /// Elastic energy stored in a contact (for energy diagnostics; 0 if not defined).
    fn elastic_energy(&self, _pair: &Self::Pair, _overlap: f64, _hist: &Self::History) -> f64 {
        0.0
    }
}

/// The contact models a scene can name.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum ContactChoice {
    /// Linear spring–dashpot with exact restitution and Coulomb-capped friction.
    Linear(LinearSpringDashpot),
    /// Hertz–Mindlin with exact restitution.
    HertzMindlin(HertzMindlin),
}

impl Default for ContactChoice {
    fn default() -> Self {
        ContactChoice::Linear(LinearSpringDashpot::default())
    }
}

impl ContactChoice {
    /// Validates the parameters.
    pub fn validate(&self) -> Result<(), crate::DemError> {
        match self {
            ContactChoice::Linear(m) => m.validate(),
            ContactChoice::HertzMindlin(m) => m.validate(),
        }
    }
}

pub(crate) fn check_range(
    field: &'static str,
    value: f64,
    lo: f64,
    hi: f64,
    allowed: &'static str,
) -> Result<(), crate::DemError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(crate::DemError::Invalid {
            field,
            value,
            allowed,
        })
    }
}
