//! # saltus-dem-core: a quasi-2D soft-sphere DEM
//!
//! Spheres (3D mass and moment of inertia) moving in the vertical x–z plane with spin about
//! y, periodic in x, a glued bottom layer, an optional flat bottom wall and a reflective
//! top. Usable on its own: build a bed ([`bed`]), step it ([`Dem::run`]), plug in your own
//! [`ContactModel`] or [`ExternalForce`] without touching this crate.
//!
//! Internal units: median diameter d = 1, grain density ρp = 1, gravity g̃ = 1 (so a grain of
//! diameter dp has mass (π/6)dp³ and stiffness is in units of m g̃/d with m = π/6).
//!
//! Determinism: all parallel work writes to per-pair or per-grain slots and every sum runs
//! in a fixed order, so results are bitwise identical for any number of threads
//! ([`Dem::state_hash`]).
#![warn(missing_docs)]

pub mod bed;
pub mod contact;
mod grains;
pub mod io;
pub mod neighbor;
mod sim;

pub use contact::{
    Body, ContactChoice, ContactModel, HertzMindlin, HistoryState, LinearSpringDashpot, Tangential,
};
pub use glam::DVec2;
pub use grains::Grains;
pub use sim::stats;
pub use sim::{
    ContactStats, Dem, DemParams, DemState, Diagnostics, ExternalForce, FLOW_BLOCK, Flow,
    FlowLanes, FlowOut, Fnv, GRAIN_CHUNK, GrainRef, Gravity, LinearDamping, MAX_THREADS,
};

/// Errors of the DEM.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DemError {
    /// A parameter is out of range.
    #[error("invalid DEM parameter {field} = {value}: {allowed}")]
    Invalid {
        /// Parameter name.
        field: &'static str,
        /// Value given.
        value: f64,
        /// What is allowed.
        allowed: &'static str,
    },
    /// A grain's state became non-finite.
    #[error("non-finite {what} of grain {grain} at step {step}")]
    NonFinite {
        /// Grain id.
        grain: u32,
        /// Step number.
        step: u64,
        /// Which quantity.
        what: &'static str,
    },
    /// An overlap exceeded the configured limit.
    #[error(
        "overlap {overlap:.4} d exceeds the limit {limit} d at step {step}: contacts too soft for the impact speeds (raise the stiffness) or time step too large"
    )]
    Overlap {
        /// Largest overlap (d).
        overlap: f64,
        /// Configured limit (d).
        limit: f64,
        /// Step number.
        step: u64,
    },
    /// The thread pool could not be built.
    #[error("thread pool: {0}")]
    Threads(String),
    /// Reading or writing a file failed.
    #[error("{path}: {reason}")]
    Io {
        /// File.
        path: String,
        /// What went wrong.
        reason: String,
    },
}
