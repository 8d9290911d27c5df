//! Building a run that can be stopped and resumed during bed preparation: the wall-clock
//! limit of the scene counts from the start of the run (preparation included), the
//! preparation is checkpointed at the scene's cadence (`outputs.checkpoint_every` wall
//! seconds, `outputs.checkpoint_every_time` of simulated settling time), and a preparation
//! checkpoint ([`crate::checkpoint::write_preparing`]) continues bitwise identically to an
//! uninterrupted preparation.
//!
//! Also the checks that need more than the scene's fields: the clear-water fluid profile
//! must be solvable (before minutes of bed preparation, with an error naming Ga), and the
//! output cadences must not be shorter than the time step.

use std::path::Path;
use std::time::Instant;

use saltus_dem_core::bed::{BedSpec, Settling};
use saltus_dem_core::{ContactModel, Dem};
use saltus_drag_laws::DragLaw;
use saltus_fluid_rans::{ClosureModel, Column, ColumnParams, TurbulenceClosure};

use crate::dispatch_impl::Runnable;
use crate::scene::{BedSource, Limits, Resolved};
use crate::sim::{Simulation, StopReason, default_threads, dem_params};
use crate::{CouplingError, Scene, Visit};

/// Callbacks while a run is being built (bed preparation); all have no-op defaults.
pub trait BuildControl {
    /// Settling progress: simulated preparation time (√(d/g̃)) and kinetic energy per
    /// mobile grain (ρp d³ g̃ d), after every settling unit (about 1 √(d/g̃)).
    fn progress(&mut self, _t: f64, _ke: f64) {}
    /// Whether a (wall-clock) checkpoint of the preparation is due now.
    fn checkpoint_due(&mut self) -> bool {
        false
    }
    /// Save a preparation checkpoint taken at preparation time `t` (give the bytes back to
    /// [`build_resumable`] as `bed_checkpoint` to continue).
    fn checkpoint(&mut self, _bytes: &[u8], _t: f64) -> Result<(), CouplingError> {
        Ok(())
    }
    /// Return true to stop the preparation after the current slice (a fraction of a second).
    fn interrupted(&self) -> bool {
        false
    }
}

impl BuildControl for () {}

/// What [`build_resumable`] produced.
pub enum Built {
    /// The run, ready to [`Runnable::run`].
    Ready(Box<dyn Runnable>),
    /// The bed preparation was stopped (wall-clock limit or interruption) and can be
    /// continued from `checkpoint`.
    Stopped {
        /// [`StopReason::WallClock`] or [`StopReason::Interrupted`].
        reason: StopReason,
        /// Preparation checkpoint bytes.
        checkpoint: Vec<u8>,
        /// Simulated preparation time reached (√(d/g̃)).
        time: f64,
    },
}

/// Options of [`build_resumable`].
#[derive(Debug, Clone, Copy)]
pub struct BuildOptions<'a> {
    /// Directory that relative paths of the scene (bed files) are relative to.
    pub base: &'a Path,
    /// Worker threads (`None`: 1 below [`crate::SERIAL_BELOW_GRAINS`] grains, else all).
    pub threads: Option<usize>,
    /// When the run started: `time.max_wall_seconds` and the reported wall times count
    /// from here, bed preparation included.
    pub started: Instant,
    /// A preparation checkpoint to continue from (written through
    /// [`BuildControl::checkpoint`] by an earlier, stopped build of the same scene).
    pub bed_checkpoint: Option<&'a [u8]>,
}

/// Builds the run a scene describes like [`crate::build`], but stoppable and resumable
/// during bed preparation (see the module documentation).
pub fn build_resumable(
    scene: Scene,
    opts: BuildOptions<'_>,
    ctl: &mut dyn BuildControl,
) -> Result<Built, CouplingError> {
    let s = scene.clone();
    crate::dispatch(&s, Resumable { scene, opts, ctl })?
}

struct Resumable<'a, 'c> {
    scene: Scene,
    opts: BuildOptions<'a>,
    ctl: &'c mut dyn BuildControl,
}

impl Visit for Resumable<'_, '_> {
    type Out = Result<Built, CouplingError>;
    fn visit<D, C, T>(self, drag: D, contact: C, closure: T) -> Self::Out
    where
        D: DragLaw + 'static,
        C: ContactModel + Copy + 'static,
        T: TurbulenceClosure + 'static,
    {
        let Resumable { scene, opts, ctl } = self;
        scene.validate()?;
        check_fluid(&scene)?;
        let dem = match &scene.domain.bed {
            BedSource::File(path) => load_bed(contact, &scene, &opts.base.join(path))?,
            BedSource::Prepare => {
                let mut st = match opts.bed_checkpoint {
                    None => start_settling(contact, &scene)?,
                    Some(bytes) => {
                        let state = crate::checkpoint::read_preparing(bytes, &scene)?;
                        let mut dem = Dem::new(contact, dem_params(&scene), state.grains.clone())?;
                        dem.import_state(state)?;
                        Settling::resume(dem, &bed_spec(&scene))?
                    }
                };
                if let Some(t) = opts
                    .threads
                    .or_else(|| default_threads(st.dem().grains().len()))
                {
                    st = st.with_threads(t)?;
                }
                let every = scene.outputs.checkpoint_every_time;
                let next_after =
                    |t: f64| every.map_or(f64::INFINITY, |e| ((t / e).floor() + 1.0) * e);
                let mut next = next_after(st.dem().time());
                let max_wall = scene.time.max_wall_seconds;
                loop {
                    if st.step(|t, ke| ctl.progress(t, ke))? {
                        break;
                    }
                    let t = st.dem().time();
                    let stop =
                        if max_wall.is_some_and(|w| opts.started.elapsed().as_secs_f64() >= w) {
                            Some(StopReason::WallClock)
                        } else if ctl.interrupted() {
                            Some(StopReason::Interrupted)
                        } else {
                            None
                        };
                    if let Some(reason) = stop {
                        return Ok(Built::Stopped {
                            reason,
                            checkpoint: crate::checkpoint::write_preparing(&scene, st.dem()),
                            time: t,
                        });
                    }
                    if t >= next || ctl.checkpoint_due() {
                        ctl.checkpoint(&crate::checkpoint::write_preparing(&scene, st.dem()), t)?;
                        next = next_after(t);
                    }
                }
                finish_settling(st)
            }
        };
        check_cadences(&scene, dem.dt())?;
        let mut sim = Simulation::from_bed(scene, drag, closure, dem, opts.threads)?;
        sim.set_wall_start(opts.started);
        Ok(Built::Ready(Box::new(sim)))
    }
}

fn bed_spec(scene: &Scene) -> BedSpec {
    BedSpec {
        layers: scene.domain.bed_layers,
        polydispersity: scene.domain.polydispersity,
        seed: scene.seed,
        ke_threshold: scene.domain.settle_ke,
        ..Default::default()
    }
}

/// The loose bed of a `Prepare` scene, ready to settle.
pub(crate) fn start_settling<C: ContactModel + Copy>(
    contact: C,
    scene: &Scene,
) -> Result<Settling<C>, CouplingError> {
    let st = Settling::start(contact, dem_params(scene), &bed_spec(scene))?;
    check_cadences(scene, st.dem().dt())?;
    Ok(st)
}

/// The settled bed (a warning if it did not reach the kinetic-energy threshold).
pub(crate) fn finish_settling<C: ContactModel + Copy>(st: Settling<C>) -> Dem<C> {
    let (dem, report) = st.finish();
    if !report.settled {
        tracing::warn!("bed did not reach the kinetic-energy threshold: {report:?}");
    }
    dem
}

/// A bed file's DEM, checked against the scene's domain.
pub(crate) fn load_bed<C: ContactModel + Copy>(
    contact: C,
    scene: &Scene,
    path: &Path,
) -> Result<Dem<C>, CouplingError> {
    let params = dem_params(scene);
    let (grains, length, height) = saltus_dem_core::io::load_bed(path)?;
    if (length - params.length).abs() > 1e-9 || height > params.height + 1e-9 {
        return Err(CouplingError::OutOfRange {
            field: "domain.bed",
            value: length,
            allowed: format!(
                "the bed file {} is {length} d long and {height} d high; it needs domain.length = {length} and domain.height >= {height} (the scene has {} and {})",
                path.display(),
                params.length,
                params.height
            ),
        });
    }
    if grains.len() > Limits::MAX_GRAINS {
        return Err(CouplingError::OutOfRange {
            field: "domain.bed",
            value: grains.len() as f64,
            allowed: format!(
                "the bed file {} holds more grains than the limit {:e}",
                path.display(),
                Limits::MAX_GRAINS as f64
            ),
        });
    }
    let dem = Dem::new(contact, params, grains)?;
    check_cadences(scene, dem.dt())?;
    Ok(dem)
}

/// The output cadences must be at least one time step: a shorter one would take a sample
/// (or a snapshot, a report) at every step without advancing its schedule.
pub(crate) fn check_cadences(scene: &Scene, dt: f64) -> Result<(), CouplingError> {
    let o = &scene.outputs;
    let t = &scene.time;
    for (field, v) in [
        ("time.sample_every", Some(t.sample_every)),
        ("outputs.report_every", Some(o.report_every)),
        ("outputs.snapshots_every", o.snapshots_every),
        ("outputs.checkpoint_every_time", o.checkpoint_every_time),
    ] {
        if let Some(v) = v
            && v < dt
        {
            return Err(CouplingError::OutOfRange {
                field,
                value: v,
                allowed: format!(
                    "must be at least the DEM time step dt = {dt:.4e} sqrt(d/g~) (from the contact model and time.steps_per_contact, or time.dt)"
                ),
            });
        }
    }
    Ok(())
}

/// Solves the clear-water fluid profile of the scene's column (cheap: one steady 1-D
/// solve) so that a condition the column cannot resolve is refused before the bed is
/// prepared, with an error naming the Galileo number.
pub fn check_fluid(scene: &Scene) -> Result<(), CouplingError> {
    let Some(f) = &scene.flow else {
        return Ok(());
    };
    let resolved = scene.resolve()?;
    let grid = f.grid.spec(scene.domain.height).build()?;
    let params = ColumnParams {
        rho_f: resolved.rho_f(),
        nu: resolved.nu(),
        form: f.momentum_form,
    };
    let tau = resolved.tau();
    let solved = match f.closure {
        ClosureModel::MixingLengthDamped(c) => {
            Column::new(c, grid, params)?.solve_steady(tau, None, 1e-10, 2000)
        }
        ClosureModel::Prandtl(c) => {
            Column::new(c, grid, params)?.solve_steady(tau, None, 1e-10, 2000)
        }
    };
    solved
        .map(|_| ())
        .map_err(|e| fluid_failure(scene, &resolved, "the clear-water fluid profile", e.into()))
}

/// A failed fluid solve at the start of a run, as an error naming the Galileo number and
/// the grid (other errors pass through).
pub(crate) fn fluid_failure(
    scene: &Scene,
    resolved: &Resolved,
    what: &str,
    e: CouplingError,
) -> CouplingError {
    let CouplingError::Fluid(inner) = &e else {
        return e;
    };
    let dz = scene.flow.as_ref().map_or(f64::NAN, |f| f.grid.dz);
    let sublayer = resolved.nu() / resolved.ustar();
    CouplingError::OutOfRange {
        field: "environment.ga",
        value: resolved.control.ga,
        allowed: format!(
            "the fluid column cannot be solved at this Galileo number ({what}: {inner}); its viscous sublayer nu/u* = {sublayer:.3e} d is {:.2e} times thinner than the first cell (flow.grid.dz = {dz} d): lower Ga, or refine flow.grid.dz (runs have worked up to Ga ~ 1e5)",
            dz / sublayer
        ),
    }
}
