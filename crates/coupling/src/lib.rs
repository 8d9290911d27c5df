//! # saltus-coupling: coupled DEM–RANS runs
//!
//! Composes the plugins into a simulation of equilibrium sediment transport:
//!
//! * [`Scene`]: a versioned, strict RON description (environment, drag law, contact model,
//!   closure, domain, time stepping, outputs, seed); [`DEFAULT_SCENE`] is embedded.
//! * [`Simulation`]: generic over the [`DragLaw`], [`ContactModel`] and
//!   [`TurbulenceClosure`]; the scene's enums are matched once ([`dispatch`]) and the step
//!   loop is monomorphised. A scene pays only for what it uses: no fluid at all without a
//!   flow, no exchange work with one-way coupling.
//! * Forces on grains: gravity with buoyancy (g̃) and drag from the fluid velocity
//!   interpolated at the grain, through the drag law's stable velocity update.
//! * Two-way exchange: the drag the grains received over a fluid interval, projected onto
//!   the cells by exact sphere-slice volumes, is the fluid's momentum sink (exactly minus what
//!   the grains got), implicit through its linearisation β (stable for s from 2.65 to 10⁷).
//! * Statistics as the seed defines them, with batch-means errors versus run time.
//!
//! Internal units: d = g̃ = ρp = 1; ρf = 1/s, ν = √s/Ga, τ = Θ.
#![warn(missing_docs)]

pub mod bench;
pub mod checkpoint;
mod dispatch_impl;
pub mod forces;
pub mod output;
pub mod prepare;
mod ron_context;
pub mod scene;
mod sim;
pub mod window;

pub use dispatch_impl::{
    Runnable, Visit, WithContact, WithDrag, build, build_with_contact, build_with_drag, dispatch,
    resume, resume_extended,
};
pub use prepare::{BuildControl, BuildOptions, Built, build_resumable};
pub use scene::{
    BedSource, Coupling, DEFAULT_SCENE, DomainSpec, EnvironmentSpec, FlowSpec, FluidGrid, Launch,
    Limits, OutputSpec, Resolved, SCENE_VERSION, Scene, SceneSize, TimeSpec,
};
pub use sim::{
    Clock, Control, ErrorRecord, FLIGHT_HEIGHT, FlightSums, FluidPart, Phase, SERIAL_BELOW_GRAINS,
    Simulation, Stats, StopReason, extension_is_exact,
};

pub use saltus_dem_core::ContactModel;
pub use saltus_drag_laws::DragLaw;
pub use saltus_fluid_rans::TurbulenceClosure;

/// What an observer sees at a statistics sample.
pub struct SampleView<'a> {
    /// Simulated time (√(d/g̃)).
    pub time: f64,
    /// All grains.
    pub grains: &'a saltus_dem_core::Grains,
    /// Fluid velocity at the cell centres (√(g̃d)), if there is a flow.
    pub fluid_velocity: Option<&'a [f64]>,
}

/// A user observer, called at every statistics sample (not in the hot loop).
pub trait Observer {
    /// One sample.
    fn on_sample(&mut self, _view: &SampleView<'_>) {}
}

impl Observer for () {}

/// Errors of coupled runs.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CouplingError {
    /// The scene text is not valid RON for a scene (with line:column).
    #[error("scene: {0}")]
    Parse(String),
    /// Wrong scene version.
    #[error("scene version {found} is not supported (this saltus reads version {expected})")]
    Version {
        /// Version in the file.
        found: u32,
        /// Version supported.
        expected: u32,
    },
    /// A field has an invalid value.
    #[error("invalid scene field {field} = {value}: {allowed}")]
    Invalid {
        /// Field path.
        field: &'static str,
        /// Value given.
        value: f64,
        /// What is allowed.
        allowed: &'static str,
    },
    /// A field has a value outside a limit that depends on other fields (e.g. the run would
    /// not fit in memory).
    #[error("invalid scene field {field} = {value}: {allowed}")]
    OutOfRange {
        /// Field path.
        field: &'static str,
        /// Value given.
        value: f64,
        /// What is allowed, with the numbers it depends on.
        allowed: String,
    },
    /// A component's own validation error (contact model, drag law, closure, grain sizes,
    /// environment), with the scene field that holds the component.
    #[error("in scene field {field}: {error}")]
    In {
        /// Field path of the component.
        field: &'static str,
        /// The component's error (in the message, not a separate cause).
        error: Box<CouplingError>,
    },
    /// Environment / unit errors.
    #[error(transparent)]
    Units(#[from] saltus_units::UnitsError),
    /// Drag-law errors.
    #[error(transparent)]
    Drag(#[from] saltus_drag_laws::DragError),
    /// Fluid errors (including non-finite fluid velocity).
    #[error(transparent)]
    Fluid(#[from] saltus_fluid_rans::FluidError),
    /// DEM errors (including non-finite grain states and excessive overlaps).
    #[error(transparent)]
    Dem(#[from] saltus_dem_core::DemError),
    /// Analysis / output errors.
    #[error(transparent)]
    Analysis(#[from] saltus_analysis::AnalysisError),
    /// A run's checkpoint cannot be continued to the scene's `time.duration`: it is shorter
    /// than the checkpoint's, or the scene has a target error
    /// ([`checkpoint::read_for_extension`]).
    #[error("the run cannot be extended: {field} = {value}: {allowed}")]
    Extension {
        /// Field path (`time.duration` or `time.target_error`).
        field: &'static str,
        /// Value given.
        value: f64,
        /// The checkpoint's `time.duration` (√(d/g̃)).
        saved: f64,
        /// Why not, with the checkpoint's duration.
        allowed: String,
    },
    /// An instability detected by the run loop.
    #[error("unstable: {0}")]
    Unstable(String),
    /// I/O.
    #[error("{path}: {reason}")]
    Io {
        /// File.
        path: String,
        /// What went wrong.
        reason: String,
    },
}

/// Scene errors are coupling errors.
pub type SceneError = CouplingError;
