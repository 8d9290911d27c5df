//! Scenes: a versioned, strict RON description of a run that maps one-to-one onto the
//! plugins (drag law, contact model, turbulence closure), and its resolution into internal
//! units (d = g̃ = ρp = 1).

use serde::{Deserialize, Serialize};

use saltus_dem_core::ContactChoice;
use saltus_dem_core::bed::Polydispersity;
use saltus_drag_laws::DragModel;
use saltus_fluid_rans::{ClosureModel, MomentumForm};
use saltus_units::{ControlParameters, Environment, Planet};

use crate::SceneError;

/// The scene format version this build reads.
pub const SCENE_VERSION: u32 = 1;

/// The embedded default scene (terrestrial aeolian saltation), with a comment on every
/// field. `saltus scene` prints it; `saltus run` without a scene runs it.
pub const DEFAULT_SCENE: &str = include_str!("../scenes/default.ron");

/// Largest runs a scene may ask for: generous for research (10⁵–10⁶ grains and long tall
/// domains are real), small enough that a typo (`length: 1e12`, `dz: 1e-7`) is refused with
/// a message instead of aborting on a failed allocation. A run near the grain limit needs
/// about 2 GB of memory.
#[derive(Debug, Clone, Copy)]
pub struct Limits;

impl Limits {
    /// Grains (mobile + glued) of a prepared bed.
    pub const MAX_GRAINS: usize = 4_000_000;
    /// Periodic length (d).
    pub const MAX_LENGTH: f64 = 1e7;
    /// Domain height (d).
    pub const MAX_HEIGHT: f64 = 1e6;
    /// Length × height (d²): bounds the neighbour-search cell grid (~0.5 cells per d²).
    pub const MAX_AREA: f64 = 2e8;
    /// Cells of the fluid column.
    pub const MAX_FLUID_CELLS: usize = 1_000_000;
    /// Height bins of the profiles.
    pub const MAX_PROFILE_BINS: usize = 1_000_000;
    /// Time steps per contact time.
    pub const MAX_STEPS_PER_CONTACT: f64 = 1e5;
}

/// What a run of a scene allocates ([`Scene::size`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SceneSize {
    /// Grains (mobile + glued) of a prepared bed.
    pub grains: usize,
    /// Fluid cells (0 without a flow).
    pub fluid_cells: usize,
    /// Profile height bins.
    pub profile_bins: usize,
}

/// A run description. Unknown fields are errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Scene format version; must be [`SCENE_VERSION`].
    pub version: u32,
    /// Free-text name.
    #[serde(default)]
    pub name: String,
    /// Random seed of the bed, the launch and everything else random.
    pub seed: u64,
    /// The transport condition.
    pub environment: EnvironmentSpec,
    /// The fluid; `None` for a DEM-only scene (gravity only, no fluid solve at all).
    #[serde(default)]
    pub flow: Option<FlowSpec>,
    /// Contact model and its parameters.
    pub contact: ContactChoice,
    /// Domain and bed.
    pub domain: DomainSpec,
    /// Time stepping and run control.
    pub time: TimeSpec,
    /// Outputs and their cadence.
    #[serde(default)]
    pub outputs: OutputSpec,
}

/// The transport condition: dimensionless, a planet preset, or dimensional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum EnvironmentSpec {
    /// The seed's numbers: density ratio s, Galileo number Ga, Shields number Θ, and
    /// optionally the Knudsen number at the median diameter.
    Dimensionless {
        /// s = ρp/ρf (> 1).
        s: f64,
        /// Ga = √(s g̃ d³)/ν (> 0).
        ga: f64,
        /// Θ = u*²/(s g̃ d) (> 0).
        theta: f64,
        /// Kn = λ/d (≥ 0), for `RarefiedKnudsen` drag.
        #[serde(default)]
        knudsen: Option<f64>,
    },
    /// A planet preset at median diameter `d` (m) with either `ustar` (m/s) or `theta`.
    Planet {
        /// Planet preset.
        planet: Planet,
        /// Median grain diameter, m.
        d: f64,
        /// Shear velocity u*, m/s.
        #[serde(default)]
        ustar: Option<f64>,
        /// Shields number Θ.
        #[serde(default)]
        theta: Option<f64>,
    },
    /// Dimensional values (SI) with either `ustar` (m/s) or `theta`.
    Dimensional {
        /// The environment.
        env: Environment,
        /// Shear velocity u*, m/s.
        #[serde(default)]
        ustar: Option<f64>,
        /// Shields number Θ.
        #[serde(default)]
        theta: Option<f64>,
    },
}

/// Two-way or one-way coupling.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Coupling {
    /// Grains feel the fluid and the fluid feels the grains (the seed's model).
    #[default]
    TwoWay,
    /// Grains feel a fixed clear-water fluid profile; no feedback is computed at all.
    OneWay,
}

/// The fluid column and its coupling.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlowSpec {
    /// Drag law, e.g. `Spherical(re_c: 24, cd_inf: 0.5)`.
    pub drag: DragModel,
    /// Turbulence closure.
    #[serde(default)]
    pub closure: ClosureModel,
    /// Coupling mode.
    #[serde(default)]
    pub coupling: Coupling,
    /// Form of the momentum equation.
    #[serde(default)]
    pub momentum_form: MomentumForm,
    /// DEM steps per fluid update (≥ 1).
    #[serde(default = "ten")]
    pub fluid_every: u32,
    /// Vertical grid (the column spans the domain height).
    #[serde(default)]
    pub grid: FluidGrid,
}

fn ten() -> u32 {
    10
}

/// The fluid grid, lengths in d; the top is the domain height.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FluidGrid {
    /// Uniform cell size near the bed (d).
    pub dz: f64,
    /// Height up to which cells are uniform (d).
    pub uniform_height: f64,
    /// Growth ratio of the cells above.
    pub stretch: f64,
}

impl Default for FluidGrid {
    fn default() -> Self {
        Self {
            dz: 0.05,
            uniform_height: 20.0,
            stretch: 1.05,
        }
    }
}

impl FluidGrid {
    /// The grid specification of a column up to `height` (d, the domain height).
    pub fn spec(&self, height: f64) -> saltus_fluid_rans::GridSpec {
        saltus_fluid_rans::GridSpec {
            dz: self.dz,
            uniform_height: self.uniform_height,
            stretch: self.stretch,
            height,
        }
    }
}

/// Where the bed comes from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum BedSource {
    /// Rain and settle a new bed (reproducible from the seed).
    Prepare,
    /// Load a bed written by `saltus_dem_core::io::save_bed` (path relative to the scene).
    File(String),
}

/// Domain and bed, lengths in d.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DomainSpec {
    /// Periodic length L (d).
    pub length: f64,
    /// Domain height H: reflective top and fluid-column top (d).
    pub height: f64,
    /// Mobile grain layers of the bed (≥ 1; the bed holds layers × L/d̄ mobile grains).
    pub bed_layers: f64,
    /// Grain sizes (uniform in [min, max] d; median 1).
    #[serde(default)]
    pub polydispersity: Polydispersity,
    /// Bed source.
    #[serde(default = "prepare")]
    pub bed: BedSource,
    /// A prepared bed counts as settled when the mean kinetic energy per mobile grain falls
    /// below this (> 0, ρp d³ g̃ d; default 10⁻⁵, i.e. speeds ~0.006 √(g̃d): enough for a bed
    /// about to be sheared).
    #[serde(default = "settle_ke")]
    pub settle_ke: f64,
}

fn settle_ke() -> f64 {
    1e-5
}

fn prepare() -> BedSource {
    BedSource::Prepare
}

/// Initial kick of surface grains to start transport quickly (a mean-flow RANS cannot
/// initiate transport near the cessation threshold).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Launch {
    /// Fraction of the grains within 1.5 d of the bed top that are launched.
    pub fraction: f64,
    /// Largest launch speed in units of u* (v_x ∈ U[0, s], v_z ∈ U[0.3 s, s]).
    pub speed_over_ustar: f64,
}

impl Default for Launch {
    fn default() -> Self {
        Self {
            fraction: 0.3,
            speed_over_ustar: 1.0,
        }
    }
}

/// Time stepping and run control; times in √(d/g̃).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeSpec {
    /// Time steps per shortest binary contact time (dt = t_c/N, N ≥ 10).
    #[serde(default = "twenty")]
    pub steps_per_contact: f64,
    /// Explicit time step, overriding `steps_per_contact`.
    #[serde(default)]
    pub dt: Option<f64>,
    /// Spin-up before averaging starts.
    pub spin_up: f64,
    /// Averaging duration (the run stops after spin_up + duration at the latest).
    pub duration: f64,
    /// Interval between statistics samples.
    #[serde(default = "quarter")]
    pub sample_every: f64,
    /// Stop when the relative standard error of Q falls below this (after ≥ 50 samples).
    #[serde(default)]
    pub target_error: Option<f64>,
    /// Stop after this much wall-clock time (s) in one invocation, counted from the start
    /// of the run (bed preparation included; a resumed run gets it afresh).
    #[serde(default)]
    pub max_wall_seconds: Option<f64>,
    /// Initial launch of surface grains; `None`: no launch.
    #[serde(default)]
    pub launch: Option<Launch>,
}

fn twenty() -> f64 {
    20.0
}
fn quarter() -> f64 {
    0.25
}

/// Outputs and their cadence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSpec {
    /// Simulated time between error-versus-run-time records and progress reports.
    pub report_every: f64,
    /// Height bin of the profiles (d).
    pub profile_bin: f64,
    /// Simulated time between VTK particle snapshots; `None`: no snapshots.
    pub snapshots_every: Option<f64>,
    /// Wall-clock seconds between checkpoints.
    pub checkpoint_every: f64,
    /// Simulated time between checkpoints (in addition to the wall-clock cadence); `None`:
    /// wall clock only.
    pub checkpoint_every_time: Option<f64>,
    /// PNG plots of profiles and of Q with its error band.
    pub plots: bool,
}

impl Default for OutputSpec {
    fn default() -> Self {
        Self {
            report_every: 5.0,
            profile_bin: 0.1,
            snapshots_every: None,
            checkpoint_every: 60.0,
            checkpoint_every_time: None,
            plots: true,
        }
    }
}

/// Parse options: newtype variants unwrap (`Spherical(re_c: 24)`), `Option`s may be bare.
pub fn ron_options() -> ron::Options {
    ron::Options::default().with_default_extension(
        ron::extensions::Extensions::UNWRAP_VARIANT_NEWTYPES
            | ron::extensions::Extensions::IMPLICIT_SOME,
    )
}

#[derive(Deserialize)]
#[serde(rename = "Scene")]
struct VersionProbe {
    version: u32,
}

impl Scene {
    /// Parses and validates a scene: the version first, then every field.
    pub fn parse(text: &str) -> Result<Self, SceneError> {
        let opts = ron_options();
        let probe: VersionProbe = opts
            .from_str(text)
            .map_err(|e| SceneError::Parse(crate::ron_context::describe(text, &e)))?;
        if probe.version != SCENE_VERSION {
            return Err(SceneError::Version {
                found: probe.version,
                expected: SCENE_VERSION,
            });
        }
        let scene: Scene = opts
            .from_str(text)
            .map_err(|e| SceneError::Parse(crate::ron_context::describe(text, &e)))?;
        scene.validate()?;
        Ok(scene)
    }

    /// The embedded default scene.
    pub fn default_scene() -> Self {
        Self::parse(DEFAULT_SCENE).expect("the embedded default scene is valid")
    }

    /// The scene as RON text.
    pub fn to_ron(&self) -> String {
        // written with the extensions the parser enables: `flow: (..)` rather than
        // `Some((..))`, `drag: Spherical(re_c: ..)` rather than `Spherical(Spherical(..))`
        let cfg = ron::ser::PrettyConfig::default()
            .struct_names(false)
            .extensions(
                ron::extensions::Extensions::UNWRAP_VARIANT_NEWTYPES
                    | ron::extensions::Extensions::IMPLICIT_SOME,
            );
        let body = ron::ser::to_string_pretty(self, cfg).unwrap_or_default();
        // drop the `#![enable(..)]` header ron writes for the extensions (the parser enables
        // them anyway) and name the top-level struct like the hand-written scenes
        let body = body
            .lines()
            .filter(|l| !l.starts_with("#![enable"))
            .collect::<Vec<_>>()
            .join("\n");
        format!("Scene{}", body.trim_start())
    }

    /// Checks every field; the error names the field, the value and what is allowed.
    /// Besides each field's own range, the sizes of what a run allocates (grains, fluid
    /// cells, profile bins, neighbour cells) are estimated and refused above the limits of
    /// [`Limits`], before anything is allocated.
    pub fn validate(&self) -> Result<(), SceneError> {
        let pos = |field: &'static str, v: f64| -> Result<(), SceneError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SceneError::Invalid {
                    field,
                    value: v,
                    allowed: "must be a finite number > 0",
                })
            }
        };
        let within = |field: &'static str, v: f64, max: f64, what: &str| {
            if v <= max {
                Ok(())
            } else {
                Err(SceneError::OutOfRange {
                    field,
                    value: v,
                    allowed: format!("{what} (limit {max:e}; see saltus_coupling::scene::Limits)"),
                })
            }
        };
        let inside = |field: &'static str| {
            move |e: SceneError| SceneError::In {
                field,
                error: Box::new(e),
            }
        };
        self.resolve()?;
        self.contact
            .validate()
            .map_err(|e| inside("contact")(e.into()))?;
        let d = &self.domain;
        pos("domain.length", d.length)?;
        within(
            "domain.length",
            d.length,
            Limits::MAX_LENGTH,
            "must be at most the length limit in d",
        )?;
        pos("domain.height", d.height)?;
        within(
            "domain.height",
            d.height,
            Limits::MAX_HEIGHT,
            "must be at most the height limit in d",
        )?;
        if !(d.bed_layers.is_finite() && d.bed_layers >= 1.0) {
            return Err(SceneError::Invalid {
                field: "domain.bed_layers",
                value: d.bed_layers,
                allowed: "must be a finite number >= 1 (mobile grain layers; below one layer there is no bed)",
            });
        }
        d.polydispersity
            .validate()
            .map_err(|e| inside("domain")(e.into()))?;
        if !(d.settle_ke.is_finite() && d.settle_ke > 0.0) {
            return Err(SceneError::Invalid {
                field: "domain.settle_ke",
                value: d.settle_ke,
                allowed: "must be a finite number > 0 (kinetic energy per grain, rho_p d^3 g~ d)",
            });
        }
        // the grains, before the domain checks that depend on them
        let size = self.size();
        if size.grains > Limits::MAX_GRAINS {
            return Err(SceneError::OutOfRange {
                field: "domain.length",
                value: d.length,
                allowed: format!(
                    "with bed_layers = {} the bed would hold about {:.3e} grains (bed_layers x length / mean diameter + a glued layer); the limit is {:e}",
                    d.bed_layers,
                    size.grains as f64,
                    Limits::MAX_GRAINS as f64
                ),
            });
        }
        if d.length * d.height > Limits::MAX_AREA {
            return Err(SceneError::OutOfRange {
                field: "domain.height",
                value: d.height,
                allowed: format!(
                    "length x height = {:.3e} d^2 exceeds {:e} d^2 (the neighbour search spans the area the grains reach)",
                    d.length * d.height,
                    Limits::MAX_AREA
                ),
            });
        }
        if d.height < d.bed_layers + 5.0 {
            return Err(SceneError::Invalid {
                field: "domain.height",
                value: d.height,
                allowed: "must exceed the bed (about bed_layers d) by at least 5 d",
            });
        }
        if d.bed == BedSource::Prepare {
            let top =
                saltus_dem_core::bed::loose_grid_top(d.length, d.bed_layers, &d.polydispersity);
            if top >= d.height {
                return Err(SceneError::OutOfRange {
                    field: "domain.height",
                    value: d.height,
                    allowed: format!(
                        "the bed is rained from a loose grid reaching {top:.1} d (bed_layers = {} in length {}): raise domain.height above it or lower bed_layers",
                        d.bed_layers, d.length
                    ),
                });
            }
        }
        if let BedSource::File(path) = &d.bed
            && path.trim().is_empty()
        {
            return Err(SceneError::Invalid {
                field: "domain.bed",
                value: f64::NAN,
                allowed: "File(\"...\") needs a bed file path (relative to the scene file)",
            });
        }
        if let Some(f) = &self.flow {
            // a RarefiedKnudsen law may take its Kn from the environment: that is filled in
            // and checked by `resolve`; here only its other parameters
            match f.drag {
                DragModel::RarefiedKnudsen(mut r) if r.knudsen.is_none() => {
                    r.knudsen = Some(0.0);
                    r.validate().map_err(|e| inside("flow.drag")(e.into()))?;
                }
                d => d.validate().map_err(|e| inside("flow.drag")(e.into()))?,
            }
            f.closure
                .validate()
                .map_err(|e| inside("flow.closure")(e.into()))?;
            if f.fluid_every == 0 {
                return Err(SceneError::Invalid {
                    field: "flow.fluid_every",
                    value: 0.0,
                    allowed: "must be >= 1 DEM step",
                });
            }
            pos("flow.grid.dz", f.grid.dz)?;
            if f.grid.dz >= d.height {
                return Err(SceneError::OutOfRange {
                    field: "flow.grid.dz",
                    value: f.grid.dz,
                    allowed: format!(
                        "the fluid cell size must be smaller than domain.height = {} d (the column spans the domain)",
                        d.height
                    ),
                });
            }
            if !(f.grid.uniform_height.is_finite() && f.grid.uniform_height >= 0.0) {
                return Err(SceneError::Invalid {
                    field: "flow.grid.uniform_height",
                    value: f.grid.uniform_height,
                    allowed: "must be a finite number >= 0 (d)",
                });
            }
            if !(1.0..=1.2).contains(&f.grid.stretch) {
                return Err(SceneError::Invalid {
                    field: "flow.grid.stretch",
                    value: f.grid.stretch,
                    allowed: "must lie in [1, 1.2]",
                });
            }
            if size.fluid_cells > Limits::MAX_FLUID_CELLS {
                return Err(SceneError::OutOfRange {
                    field: "flow.grid.dz",
                    value: f.grid.dz,
                    allowed: format!(
                        "the fluid column would have about {:.3e} cells (uniform_height {} d, stretch {}, height {} d); the limit is {:e}",
                        size.fluid_cells as f64,
                        f.grid.uniform_height,
                        f.grid.stretch,
                        d.height,
                        Limits::MAX_FLUID_CELLS as f64
                    ),
                });
            }
        }
        let t = &self.time;
        if !(t.steps_per_contact.is_finite() && t.steps_per_contact >= 10.0) {
            return Err(SceneError::Invalid {
                field: "time.steps_per_contact",
                value: t.steps_per_contact,
                allowed: "must be >= 10",
            });
        }
        within(
            "time.steps_per_contact",
            t.steps_per_contact,
            Limits::MAX_STEPS_PER_CONTACT,
            "time steps per contact time must be at most the limit",
        )?;
        if let Some(dt) = t.dt {
            pos("time.dt", dt)?;
        }
        if !(t.spin_up.is_finite() && t.spin_up >= 0.0) {
            return Err(SceneError::Invalid {
                field: "time.spin_up",
                value: t.spin_up,
                allowed: "must be a finite number >= 0",
            });
        }
        pos("time.duration", t.duration)?;
        pos("time.sample_every", t.sample_every)?;
        if let Some(e) = t.target_error {
            pos("time.target_error", e)?;
        }
        if let Some(w) = t.max_wall_seconds {
            pos("time.max_wall_seconds", w)?;
        }
        if let Some(l) = t.launch {
            if !(l.fraction.is_finite() && (0.0..=1.0).contains(&l.fraction)) {
                return Err(SceneError::Invalid {
                    field: "time.launch.fraction",
                    value: l.fraction,
                    allowed: "must lie in [0, 1]",
                });
            }
            pos("time.launch.speed_over_ustar", l.speed_over_ustar)?;
        }
        let o = &self.outputs;
        pos("outputs.report_every", o.report_every)?;
        pos("outputs.profile_bin", o.profile_bin)?;
        if size.profile_bins > Limits::MAX_PROFILE_BINS {
            return Err(SceneError::OutOfRange {
                field: "outputs.profile_bin",
                value: o.profile_bin,
                allowed: format!(
                    "domain.height / profile_bin = {:.3e} profile bins; the limit is {:e}",
                    size.profile_bins as f64,
                    Limits::MAX_PROFILE_BINS as f64
                ),
            });
        }
        pos("outputs.checkpoint_every", o.checkpoint_every)?;
        if let Some(s) = o.snapshots_every {
            pos("outputs.snapshots_every", s)?;
        }
        if let Some(s) = o.checkpoint_every_time {
            pos("outputs.checkpoint_every_time", s)?;
        }
        Ok(())
    }

    /// What a run of this scene allocates, estimated from the scene alone (a prepared bed's
    /// grains: bed_layers × length / mean diameter mobile grains plus a glued layer of
    /// length / mean diameter; a bed file's grain count is only known when it is read).
    pub fn size(&self) -> SceneSize {
        let d = &self.domain;
        let mean = d.polydispersity.mean().max(1e-300);
        let est = |x: f64| {
            if x.is_finite() {
                x.clamp(0.0, 1e300)
            } else {
                1e300
            }
        };
        let grains = est((d.bed_layers + 1.0) * d.length / mean);
        let fluid_cells = self.flow.as_ref().map_or(0.0, |f| {
            let g = f.grid;
            let h = d.height;
            let uniform = est(g.uniform_height.min(h) / g.dz);
            let rest = (h - g.uniform_height).max(0.0);
            let above = if g.stretch > 1.0 {
                est((1.0 + rest * (g.stretch - 1.0) / (g.dz * g.stretch)).ln() / g.stretch.ln())
            } else {
                est(rest / g.dz)
            };
            uniform + above + 1.0
        });
        let profile_bins = est(d.height / self.outputs.profile_bin);
        let clamp = |x: f64| x.min(u64::MAX as f64 / 2.0) as usize;
        SceneSize {
            grains: clamp(grains),
            fluid_cells: clamp(fluid_cells),
            profile_bins: clamp(profile_bins),
        }
    }

    /// The condition in internal units.
    pub fn resolve(&self) -> Result<Resolved, SceneError> {
        let pick = |ustar: Option<f64>,
                    theta: Option<f64>,
                    env: &Environment|
         -> Result<f64, SceneError> {
            match (ustar, theta) {
                (Some(u), None) => {
                    if !(u.is_finite() && u > 0.0) {
                        return Err(SceneError::Invalid {
                            field: "environment.ustar",
                            value: u,
                            allowed: "must be a finite number > 0 (m/s)",
                        });
                    }
                    Ok(env.theta(u))
                }
                (None, Some(t)) => Ok(t),
                _ => Err(SceneError::Invalid {
                    field: "environment.ustar",
                    value: f64::NAN,
                    allowed: "give exactly one of ustar (m/s) or theta",
                }),
            }
        };
        let (control, theta, env) = match &self.environment {
            EnvironmentSpec::Dimensionless {
                s,
                ga,
                theta,
                knudsen,
            } => {
                let mut c = ControlParameters::new(*s, *ga).map_err(in_environment)?;
                c.kn = *knudsen;
                c.validate().map_err(in_environment)?;
                (c, *theta, None)
            }
            EnvironmentSpec::Planet {
                planet,
                d,
                ustar,
                theta,
            } => {
                let env = planet.environment(*d).map_err(in_environment)?;
                let th = pick(*ustar, *theta, &env)?;
                (env.control(), th, Some(env))
            }
            EnvironmentSpec::Dimensional { env, ustar, theta } => {
                env.validate().map_err(in_environment)?;
                let th = pick(*ustar, *theta, env)?;
                (env.control(), th, Some(env.clone()))
            }
        };
        if !(theta.is_finite() && theta > 0.0) {
            return Err(SceneError::Invalid {
                field: "environment.theta",
                value: theta,
                allowed: "Shields number must be a finite number > 0",
            });
        }
        // fill in the Knudsen number of RarefiedKnudsen drag from the environment
        let drag = self.flow.as_ref().map(|f| match f.drag {
            DragModel::RarefiedKnudsen(mut r) => {
                if r.knudsen.is_none() {
                    r.knudsen = control.kn;
                }
                DragModel::RarefiedKnudsen(r)
            }
            other => other,
        });
        if let Some(d) = &drag {
            d.validate().map_err(|e| SceneError::In {
                field: "flow.drag",
                error: Box::new(e.into()),
            })?;
        }
        let (contact, stiffness_source) =
            auto_contact(self.contact, &control, theta, drag.as_ref())?;
        Ok(Resolved {
            control,
            theta,
            env,
            drag,
            contact,
            stiffness_source,
        })
    }
}

fn in_environment(e: saltus_units::UnitsError) -> SceneError {
    SceneError::In {
        field: "environment",
        error: Box::new(e.into()),
    }
}

/// A scene's condition in internal units (d = g̃ = ρp = 1).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Resolved {
    /// s, Ga, Kn.
    pub control: ControlParameters,
    /// Shields number Θ (= the imposed stress τ in internal units).
    pub theta: f64,
    /// The dimensional environment, when the scene gives one.
    pub env: Option<Environment>,
    /// The drag law with everything filled in (Kn from the environment).
    pub drag: Option<DragModel>,
    /// The contact model with everything filled in: a stiffness (or Young's modulus) the
    /// scene leaves out (`None`) is chosen from the condition ([`auto_contact`]).
    pub contact: ContactChoice,
    /// How the contact stiffness was chosen, for the outputs.
    pub stiffness_source: String,
}

/// Impacts should overlap at most this (relative to d) when the stiffness is chosen from the
/// condition.
pub const AUTO_OVERLAP: f64 = 0.02;

/// The normal component of the expected impact speed that sets the 99th percentile of the
/// impact overlaps: impacts on a rough bed meet contact normals of every inclination, so the
/// normal approach speeds spread below the impact speed. 0.4 is measured: in the default scene
/// (s = 2000, Ga = 10, Θ = 0.05, k = 2·10⁵ m g̃/d, expected impact speed 31 √(g̃d)) the
/// 99th percentile of the impact peak overlaps was 0.022 d, i.e. a normal speed of
/// 0.022 √(k/m) ≈ 9.8 √(g̃d) = 0.32 × 31; 0.4 leaves a margin. Every run reports the measured
/// percentile and warns when the largest overlap exceeds [`AUTO_OVERLAP`].
pub const AUTO_NORMAL_FRACTION: f64 = 0.4;

/// The chosen stiffness is never below Durán et al.'s 5000 m g̃/d (physics notes §1.4): slow
/// conditions (bedload) must still hold the bed's own weight with small overlaps (a 10-layer
/// bed presses ~10 m g̃ on its lowest contacts: 0.2 % d at 5000).
pub const AUTO_MIN_STIFFNESS: f64 = 5000.0;

/// Fills in a contact stiffness the scene leaves to the condition: the linear spring with
/// k = (m/m₀)(f_n v/δ)² in m₀ g̃/d, the Hertz modulus with E = 2(1 − ν²)·15 m (f_n v)²/
/// (16 √R* δ^{5/2}), for a median grain (m = m₀, R* = d/4) meeting a bed grain at the normal
/// speed f_n v ([`AUTO_NORMAL_FRACTION`] of the expected impact speed v of
/// `saltus_analysis::laws::kinematics::expected_impact_speed`) with peak overlap
/// δ = [`AUTO_OVERLAP`] d. Returns the model and a note saying how it was chosen. A DEM-only
/// scene (no flow) has no impact speed to go by: it must give the value.
pub fn auto_contact(
    contact: ContactChoice,
    control: &ControlParameters,
    theta: f64,
    drag: Option<&DragModel>,
) -> Result<(ContactChoice, String), SceneError> {
    let needs = match contact {
        ContactChoice::Linear(m) => m.stiffness.is_none(),
        ContactChoice::HertzMindlin(m) => m.young.is_none(),
    };
    if !needs {
        return Ok((contact, "given by the scene".into()));
    }
    let Some(drag) = drag else {
        return Err(SceneError::Invalid {
            field: "contact.stiffness",
            value: f64::NAN,
            allowed: "a scene without flow has no impact speed to choose the stiffness from: give stiffness (Linear) or young (HertzMindlin)",
        });
    };
    let d_star = crate::output::d_star_of_drag(drag, control).unwrap_or(control.d_star());
    let v = saltus_analysis::laws::kinematics::expected_impact_speed(
        control.s, control.ga, theta, d_star,
    );
    if !(v.is_finite() && v > 0.0) {
        return Err(SceneError::Invalid {
            field: "contact.stiffness",
            value: v,
            allowed: "the expected impact speed of the condition is not a positive number: give the stiffness explicitly",
        });
    }
    let vn = AUTO_NORMAL_FRACTION * v;
    let m = saltus_dem_core::contact::MEDIAN_MASS;
    Ok(match contact {
        ContactChoice::Linear(mut p) => {
            // δ = v_n √(m/k)  ⇒  k = m (v_n/δ)², in units of m₀ g̃/d
            let k = (vn / AUTO_OVERLAP).powi(2).max(AUTO_MIN_STIFFNESS);
            p.stiffness = Some(k);
            (
                ContactChoice::Linear(p),
                format!(
                    "chosen from the condition: k = max((f_n v/delta)^2, {AUTO_MIN_STIFFNESS}) = {k:.4e} m g~/d for an expected impact speed v = {v:.3} sqrt(g~ d), f_n = {AUTO_NORMAL_FRACTION}, delta = {AUTO_OVERLAP} d"
                ),
            )
        }
        ContactChoice::HertzMindlin(mut p) => {
            let r_star: f64 = 0.25;
            let e_star = 15.0 * m * vn * vn / (16.0 * r_star.sqrt() * AUTO_OVERLAP.powf(2.5));
            // never softer than E = 10 k_min m (a floor, not an equivalence with the linear
            // one): under the weight of 10 layers (F = 10 m g̃, R* = d/4, ν = 0.3) it gives a
            // static overlap of 6.7e-3 d, where the linear floor k_min gives 2e-3 d
            let e =
                (2.0 * (1.0 - p.poisson * p.poisson) * e_star).max(AUTO_MIN_STIFFNESS * m * 10.0);
            p.young = Some(e);
            (
                ContactChoice::HertzMindlin(p),
                format!(
                    "chosen from the condition: E = {e:.4e} rho_p g~ d for an expected impact speed v = {v:.3} sqrt(g~ d), f_n = {AUTO_NORMAL_FRACTION}, delta = {AUTO_OVERLAP} d"
                ),
            )
        }
    })
}

impl Resolved {
    /// Fluid density 1/s.
    pub fn rho_f(&self) -> f64 {
        self.control.rho_f_internal()
    }
    /// Kinematic viscosity √s/Ga.
    pub fn nu(&self) -> f64 {
        self.control.nu_internal()
    }
    /// Imposed shear stress τ = ρf u*² = Θ.
    pub fn tau(&self) -> f64 {
        self.theta
    }
    /// Shear velocity u* = √(sΘ) (√(g̃d)).
    pub fn ustar(&self) -> f64 {
        (self.control.s * self.theta).sqrt()
    }
}
