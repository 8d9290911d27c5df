//! The coupled DEM–RANS simulation, generic over drag law, contact model and closure.
//!
//! This module holds the simulation and its step loop (construction, the stretch of DEM
//! steps between fluid updates, the event loop of samples, reports, snapshots and
//! checkpoints); [`fluid`] the fluid part and its exchange with the grains; [`control`] the
//! run's schedule, records and callbacks; [`stats`] the statistics sampled along a run and
//! the averages drawn from them.

mod control;
mod fluid;
mod stats;

pub use control::{Clock, Control, ErrorRecord, Phase, StopReason};
pub use fluid::FluidPart;
pub use stats::{FLIGHT_HEIGHT, FlightSums, Stats};

use std::time::Instant;

use saltus_analysis::stats::{ProfileAccumulator, batch_means_converged};
use saltus_dem_core::bed::Uniform;
use saltus_dem_core::{ContactModel, DVec2, Dem, DemParams, GRAIN_CHUNK, Gravity};
use saltus_drag_laws::{DragLaw, Fluid};
use saltus_fluid_rans::{Column, ColumnParams, TurbulenceClosure};

use crate::forces::{ExchangeBuffers, FluidForce, SLAB_DEPTH, VelocityTable, drag_constants};
use crate::scene::{BedSource, Coupling, Resolved, Scene};
use crate::window::Block;
use crate::{CouplingError, Observer};

/// The coupled simulation.
pub struct Simulation<D: DragLaw, C: ContactModel, T: TurbulenceClosure> {
    /// The scene.
    pub scene: Scene,
    /// Its condition in internal units.
    pub resolved: Resolved,
    /// The DEM.
    pub dem: Dem<C>,
    /// The fluid (`None` for DEM-only scenes).
    pub fluid: Option<FluidPart<D, T>>,
    /// Statistics.
    pub stats: Stats,
    /// Schedule.
    pub clock: Clock,
    /// User observers, called at every statistics sample.
    pub observers: Vec<Box<dyn Observer>>,
    wall_start: Instant,
}

/// Grain-steps (about 0.1–1 s of work) after which the run loop checks the wall clock,
/// interruptions and checkpoints even when no output event is due (a tiny `dt` would
/// otherwise run for hours between checks).
const MAX_WORK: u64 = 2_000_000;

/// Below this many grains a run uses one thread by default: the DEM's passes then have a
/// single grain chunk (512 grains) and run serially anyway. Above it two threads pay since
/// passes of two chunks run in parallel (`saltus bench coupled --repeat 3 --threads 1|2`,
/// default scene, 1 079 grains: 60.7 → 42.1 ns per grain-step; `--length 66`, 594 grains
/// in a 512 + 82 split: 58.1 → 53.2). Results are identical either way.
pub const SERIAL_BELOW_GRAINS: usize = GRAIN_CHUNK + 1;

/// The thread count used when the caller does not pin one: 1 for small systems, else the
/// size of rayon's global pool (which honours `RAYON_NUM_THREADS`). Always a concrete count:
/// the DEM then runs on a dedicated pool that the step loop enters once per call, rather
/// than handing every pass from the calling thread to the global pool (with
/// `RAYON_NUM_THREADS=1` that hand-off made a 3 200-grain run 3x slower than `--threads 1`).
pub(crate) fn default_threads(grains: usize) -> Option<usize> {
    Some(if grains < SERIAL_BELOW_GRAINS {
        1
    } else {
        rayon::current_num_threads()
    })
}

pub(crate) fn dem_params(scene: &Scene) -> DemParams {
    DemParams {
        length: scene.domain.length,
        height: scene.domain.height,
        steps_per_contact: scene.time.steps_per_contact,
        dt: scene.time.dt,
        ..Default::default()
    }
}

impl<D: DragLaw, C: ContactModel + Copy, T: TurbulenceClosure> Simulation<D, C, T> {
    /// Builds a simulation: prepares (or loads) the bed, computes the initial fluid profile
    /// over it, and launches surface grains. `law` and `closure` are only used when the
    /// scene has a flow. `bed_progress(t, ke)` reports bed settling. (To stop, checkpoint
    /// and resume during the bed preparation, see [`crate::prepare::build_resumable`].)
    pub fn new(
        scene: Scene,
        law: D,
        contact: C,
        closure: T,
        base_dir: &std::path::Path,
        threads: Option<usize>,
        mut bed_progress: impl FnMut(f64, f64),
    ) -> Result<Self, CouplingError> {
        scene.validate()?;
        crate::prepare::check_fluid(&scene)?;
        let dem = match &scene.domain.bed {
            BedSource::Prepare => {
                let mut st = crate::prepare::start_settling(contact, &scene)?;
                while !st.step(&mut bed_progress)? {}
                crate::prepare::finish_settling(st)
            }
            BedSource::File(path) => {
                crate::prepare::load_bed(contact, &scene, &base_dir.join(path))?
            }
        };
        Self::from_bed(scene, law, closure, dem, threads)
    }

    /// The simulation over a prepared (or loaded) bed: computes the initial fluid profile
    /// over it and launches surface grains.
    pub(crate) fn from_bed(
        scene: Scene,
        law: D,
        closure: T,
        mut dem: Dem<C>,
        threads: Option<usize>,
    ) -> Result<Self, CouplingError> {
        let resolved = scene.resolve()?;
        if let Some(t) = threads.or_else(|| default_threads(dem.grains().len())) {
            dem = dem.with_threads(t)?;
        }
        // the contact diagnostics are the run's: the grains raining onto the bed while it
        // settled (impacts on the glued layer, the largest overlaps) are not part of it
        dem.reset_contact_stats();
        let mut sim = Self::assemble(scene, resolved, dem, law, closure)?;
        sim.stats.bed_surface = sim.bed_top();
        sim.initial_fluid().map_err(|e| {
            crate::prepare::fluid_failure(
                &sim.scene,
                &sim.resolved,
                "the initial fluid profile over the bed",
                e,
            )
        })?;
        sim.launch();
        Ok(sim)
    }

    /// Counts the wall clock (reported wall times and `time.max_wall_seconds`) from
    /// `start` instead of from construction: a run's clock starts when the run starts,
    /// bed preparation included.
    pub fn set_wall_start(&mut self, start: Instant) {
        self.wall_start = start;
    }

    /// Resumes from checkpoint bytes written by this scene's run.
    pub fn resume(
        scene: Scene,
        law: D,
        contact: C,
        closure: T,
        bytes: &[u8],
        threads: Option<usize>,
    ) -> Result<Self, CouplingError> {
        scene.validate()?;
        let ck = crate::checkpoint::read(bytes, &scene)?;
        Self::from_checkpoint(scene, law, contact, closure, ck, threads)
    }

    fn from_checkpoint(
        scene: Scene,
        law: D,
        contact: C,
        closure: T,
        ck: crate::checkpoint::Checkpoint,
        threads: Option<usize>,
    ) -> Result<Self, CouplingError> {
        let resolved = scene.resolve()?;
        let mut dem = Dem::new(contact, dem_params(&scene), ck.dem.grains.clone())?;
        dem.import_state(ck.dem.clone())?;
        if let Some(t) = threads.or_else(|| default_threads(dem.grains().len())) {
            dem = dem.with_threads(t)?;
        }
        let mut sim = Self::assemble(scene, resolved, dem, law, closure)?;
        crate::checkpoint::restore(&mut sim, ck)?;
        Ok(sim)
    }

    /// Resumes a run from a checkpoint of the same scene with a longer averaging duration:
    /// `scene` is the run's scene with `time.duration` raised (the checkpoint's scene may
    /// differ from it there and nowhere else). The run continues as if it had been started
    /// with the longer duration, also from the checkpoint written when it finished.
    ///
    /// From a checkpoint written before the old end this is bitwise the longer run. From
    /// one written at the old end it is bitwise the longer run when the old end is one of
    /// that run's stops of the loop, which [`extension_is_exact`] checks (the old duration
    /// a multiple of `time.sample_every`, so that the old end is a sample time;
    /// `tests/coupled.rs` `a_finished_run_extended_is_bitwise_the_longer_run`). Otherwise
    /// the old end adds a stop the longer run did not make, and an event (sample, report)
    /// due within half a step after it fires one step early: the same physics, other bits.
    ///
    /// Refused: a shorter duration and a longer one for a scene with a target error (by
    /// [`crate::checkpoint::read_for_extension`], as [`CouplingError::Extension`]), and a
    /// run that stopped at its target error.
    pub fn resume_extended(
        scene: Scene,
        law: D,
        contact: C,
        closure: T,
        bytes: &[u8],
        threads: Option<usize>,
    ) -> Result<Self, CouplingError> {
        scene.validate()?;
        // refuses a shorter duration, and a longer one with a target error
        let (ck, saved_duration) = crate::checkpoint::read_for_extension(bytes, &scene)?;
        let duration = scene.time.duration;
        let mut sim = Self::from_checkpoint(scene, law, contact, closure, ck, threads)?;
        if duration != saved_duration {
            sim.extend_clock()?;
        }
        Ok(sim)
    }

    /// Moves the end of the run to `t_average + time.duration` (bitwise the value a run
    /// started with that duration computes, `t0 + spin_up + duration`) and, if the
    /// checkpoint was written at the old end, undoes what ending changed: the phase goes
    /// back to averaging, and the statistics block that the report at the old end would
    /// have opened (had the run gone on) is opened now.
    fn extend_clock(&mut self) -> Result<(), CouplingError> {
        let dt = self.dem.dt();
        let t = self.dem.time();
        let t_end = self.clock.t_average + self.scene.time.duration;
        let at_old_end = t >= self.clock.t_end - 0.5 * dt;
        if self.clock.phase == Phase::Done && !at_old_end {
            return Err(CouplingError::Invalid {
                field: "checkpoint",
                value: t,
                allowed: "the run stopped at its target error before its end; it cannot be extended",
            });
        }
        // at the old end: the checkpoint the run wrote when it ended, or (older binaries)
        // one written at its last step before the end was decided
        if at_old_end && t < t_end - 0.5 * dt {
            self.clock.phase = Phase::Averaging;
            // the run loop opens the next block at a report during averaging unless the
            // run ends there
            if self.stats.records.last().is_some_and(|r| r.time == t)
                && self
                    .stats
                    .blocks
                    .last()
                    .is_some_and(|b| b.profile.samples > 0)
            {
                self.stats.start_block(t);
            }
        }
        self.clock.t_end = t_end;
        Ok(())
    }

    /// Common construction of the fluid part, statistics and schedule.
    fn assemble(
        scene: Scene,
        resolved: Resolved,
        dem: Dem<C>,
        law: D,
        closure: T,
    ) -> Result<Self, CouplingError> {
        let fluid = match &scene.flow {
            None => None,
            Some(f) => {
                let grid = f.grid.spec(scene.domain.height).build()?;
                let n = grid.len();
                let column = Column::new(
                    closure,
                    grid,
                    ColumnParams {
                        rho_f: resolved.rho_f(),
                        nu: resolved.nu(),
                        form: f.momentum_form,
                    },
                )?;
                Some(FluidPart {
                    law,
                    column,
                    coupling: f.coupling,
                    every: f.fluid_every,
                    fluid: Fluid {
                        density: resolved.rho_f(),
                        viscosity: resolved.nu(),
                    },
                    buffers: ExchangeBuffers::new(n),
                    table: VelocityTable::default(),
                    steps_since_update: 0,
                })
            }
        };
        let mut dem = dem;
        if let Some(f) = &fluid {
            let (law, fl) = (&f.law, f.fluid);
            dem.set_external_constants(|r| drag_constants(law, fl, r));
        }
        let t0 = dem.time();
        let t = &scene.time;
        let o = &scene.outputs;
        let clock = Clock {
            phase: if t.spin_up > 0.0 {
                Phase::SpinUp
            } else {
                Phase::Averaging
            },
            t_average: t0 + t.spin_up,
            t_end: t0 + t.spin_up + t.duration,
            next_sample: t0 + t.spin_up,
            next_report: t0 + o.report_every,
            next_snapshot: o.snapshots_every.map_or(f64::INFINITY, |_| t0),
            next_checkpoint: o.checkpoint_every_time.map_or(f64::INFINITY, |c| t0 + c),
            snapshots: 0,
            wall_before: 0.0,
        };
        let mut stats = Stats {
            blocks: Vec::new(),
            empty_profile: ProfileAccumulator::new(
                0.0,
                scene.domain.height,
                o.profile_bin,
                scene.domain.length * SLAB_DEPTH,
            ),
            fluid_cells: fluid.as_ref().map_or(0, |f| f.column.grid().len()),
            t: Vec::new(),
            q: Vec::new(),
            tau_g0: Vec::new(),
            m0: Vec::new(),
            in_flight: Vec::new(),
            mean_speed: Vec::new(),
            flight: FlightSums::default(),
            bed_surface: 0.0,
            records: Vec::new(),
        };
        if clock.phase == Phase::Averaging {
            stats.start_block(t0);
        }
        Ok(Self {
            scene,
            resolved,
            dem,
            fluid,
            stats,
            clock,
            observers: Vec::new(),
            wall_start: Instant::now(),
        })
    }

    /// Height of the bed surface before transport: the mean height of the grains in the top
    /// 10 % of the mobile grains (a first estimate, refined from the profiles).
    fn bed_top(&self) -> f64 {
        let g = self.dem.grains();
        let mut z: Vec<f64> = (0..g.len())
            .filter(|&i| !g.is_glued(i))
            .map(|i| g.pos[i].y)
            .collect();
        if z.is_empty() {
            return 0.0;
        }
        z.sort_by(f64::total_cmp);
        let k = z.len() - (z.len() / 10).max(1);
        z[k..].iter().sum::<f64>() / (z.len() - k) as f64
    }

    /// Steady fluid profile over the resting bed (grains at rest: drag f(u) on each),
    /// by implicit pseudo-time steps with the grains' drag linearised about the current u.
    fn initial_fluid(&mut self) -> Result<(), CouplingError> {
        let tau = self.resolved.tau();
        let length = self.scene.domain.length;
        let Some(f) = self.fluid.as_mut() else {
            return Ok(());
        };
        let grains = self.dem.grains();
        let zero = vec![DVec2::ZERO; grains.len()];
        // clear-water start, then the bed's drag
        f.column.solve_steady(tau, None, 1e-10, 2000)?;
        f.refresh_table();
        if f.coupling == Coupling::OneWay {
            return Ok(());
        }
        let big = 1e6 * self.dem.dt();
        // resting grains: treat all as glued (drag of the current u, derivative as β)
        let mut resting = grains.clone();
        resting.inv_mass.iter_mut().for_each(|m| *m = 0.0);
        // on the run's pool, as the updates of the run (a one-thread run stays on one thread)
        self.dem.install(|| {
            for _ in 0..200 {
                let u = f.column.velocity().to_vec();
                f.exchange_step(&resting, &zero, &u, 1.0, big, tau, length)?;
                let du = f
                    .column
                    .velocity()
                    .iter()
                    .zip(&u)
                    .fold(0.0f64, |a, (p, q)| a.max((p - q).abs()));
                let umax = u.iter().fold(0.0f64, |a, &b| a.max(b.abs())).max(1e-300);
                if du < 1e-10 * umax {
                    break;
                }
            }
            Ok(())
        })
    }

    /// Launches a fraction of the grains near the bed top (scene `time.launch`).
    fn launch(&mut self) {
        let Some(l) = self.scene.time.launch else {
            return;
        };
        let ustar = if self.fluid.is_some() {
            self.resolved.ustar()
        } else {
            1.0
        };
        let speed = l.speed_over_ustar * ustar;
        let mut rng = Uniform::new(self.scene.seed ^ 0x5a17_0000_1a0c_4b1d);
        let g = self.dem.grains();
        let top = (0..g.len())
            .filter(|&i| !g.is_glued(i))
            .map(|i| g.pos[i].y)
            .fold(f64::NEG_INFINITY, f64::max);
        let picks: Vec<usize> = (0..g.len())
            .filter(|&i| !g.is_glued(i) && g.pos[i].y > top - 1.5)
            .collect();
        let gm = self.dem.grains_mut();
        let mut order: Vec<usize> = picks;
        order.sort_unstable_by_key(|&i| gm.id[i]);
        for i in order {
            if rng.next_f64() < l.fraction {
                gm.vel[i] = DVec2::new(rng.range(0.0, speed), rng.range(0.3 * speed, speed));
            }
        }
    }

    /// Wall seconds of this run (including earlier segments).
    pub fn wall(&self) -> f64 {
        self.clock.wall_before + self.wall_start.elapsed().as_secs_f64()
    }

    /// Advances `steps` DEM steps, updating the fluid every [`FluidPart::every`] steps
    /// (the scene's `flow.fluid_every`).
    ///
    /// The whole stretch runs on the DEM's pool, entered once here: the DEM runs between
    /// fluid updates and the updates themselves then stay on its threads without a hand-off
    /// each (on one thread that hand-off, a wake-up of the pool's worker per fluid update,
    /// cost about 7 % of the default scene's run: `saltus bench coupled --threads 1`).
    fn advance(&mut self, steps: u64) -> Result<(), CouplingError> {
        let run = Stretch {
            length: self.scene.domain.length,
            tau: self.resolved.tau(),
            averaging: self.clock.phase == Phase::Averaging,
        };
        // only the parts the stretch touches cross to the pool (observers need not be Send)
        let (dem, fluid, blocks) = (&mut self.dem, &mut self.fluid, &mut self.stats.blocks);
        match dem.pool() {
            Some(pool) => pool.install(|| run.advance(dem, fluid, blocks, steps)),
            None => run.advance(dem, fluid, blocks, steps),
        }
    }

    /// Advances exactly `steps` DEM steps (with the fluid updates they contain) without
    /// statistics, reports or checkpoints: for benchmarks and custom drivers.
    pub fn step(&mut self, steps: u64) -> Result<(), CouplingError> {
        self.advance(steps)
    }

    /// The running estimates with batch-means errors.
    pub fn record(&self) -> ErrorRecord {
        let est = |v: &[f64]| {
            batch_means_converged(v).unwrap_or((v.first().copied().unwrap_or(f64::NAN), f64::NAN))
        };
        ErrorRecord {
            time: self.dem.time(),
            averaged: (self.dem.time() - self.clock.t_average).max(0.0),
            wall: self.wall(),
            samples: self.stats.q.len(),
            q: est(&self.stats.q),
            tau_g0: est(&self.stats.tau_g0),
            m0: est(&self.stats.m0),
            q_now: self.q_now(),
        }
    }

    /// Runs to the end (or until a stop condition), calling `ctl`. Instabilities stop the
    /// run with [`StopReason::Unstable`] naming what, where and when; a failed output of
    /// `ctl` (checkpoint, snapshot) with [`StopReason::OutputFailed`]; the state so far stays
    /// available for output.
    pub fn run(&mut self, ctl: &mut dyn Control) -> StopReason {
        let dt = self.dem.dt();
        let at_end = self.dem.time() >= self.clock.t_end - 0.5 * dt;
        if self.clock.phase == Phase::Done || at_end {
            // resumed from a checkpoint written when the run ended (or, by binaries before
            // the end was decided ahead of the checkpoint, at its last step): nothing is
            // left to do (a step here would make the resumed run differ from the
            // uninterrupted one)
            self.clock.phase = Phase::Done;
            return if at_end {
                StopReason::Duration
            } else {
                StopReason::TargetError
            };
        }
        match self.run_inner(ctl) {
            Ok(r) => r,
            Err(e) => StopReason::Unstable(format!(
                "{e} (at t = {:.4} sqrt(d/g~), step {})",
                self.dem.time(),
                self.dem.step_count()
            )),
        }
    }

    fn run_inner(&mut self, ctl: &mut dyn Control) -> Result<StopReason, CouplingError> {
        let dt = self.dem.dt();
        let time = &self.scene.time;
        let outs = &self.scene.outputs;
        let (sample_every, report_every) = (time.sample_every, outs.report_every);
        let (snap_every, ckpt_every) = (outs.snapshots_every, outs.checkpoint_every_time);
        let (target, max_wall) = (time.target_error, time.max_wall_seconds);
        let speed_limit = 1e3 * (1.0 + self.resolved.ustar());
        loop {
            let t = self.dem.time();
            let c = self.clock;
            let next = [
                c.t_end,
                if c.phase == Phase::Averaging {
                    c.next_sample
                } else {
                    c.t_average
                },
                c.next_report,
                c.next_snapshot,
                c.next_checkpoint,
            ]
            .into_iter()
            .fold(f64::INFINITY, f64::min);
            // at most MAX_WORK grain-steps between the checks below (wall clock, signals,
            // checkpoints), however far away the next event is: cutting a run does not
            // change its result (dem-core `segmented_runs_are_identical`)
            let steps = (((next - t) / dt) - 1e-9).ceil().max(1.0) as u64;
            let most = (MAX_WORK / self.dem.grains().len().max(1) as u64).max(1);
            self.advance(steps.min(most))?;
            let t = self.dem.time();
            // energy blow-up check: any grain faster than 1000 u* (or 1000 √(g̃d))
            let vmax = self
                .dem
                .grains()
                .vel
                .iter()
                .map(|v| v.length_squared())
                .fold(0.0, f64::max)
                .sqrt();
            if vmax > speed_limit {
                return Err(CouplingError::Unstable(format!(
                    "grain speed {vmax:.3e} sqrt(g~ d) exceeds {speed_limit:.1e} (energy blow-up)"
                )));
            }
            if self.clock.phase == Phase::SpinUp && t >= self.clock.t_average - 0.5 * dt {
                self.clock.phase = Phase::Averaging;
                self.stats.bed_surface = self.bed_top();
                self.stats.start_block(t);
            }
            if self.clock.phase == Phase::Averaging && t >= self.clock.next_sample - 0.5 * dt {
                self.sample();
                self.clock.next_sample += sample_every;
            }
            if t >= self.clock.next_snapshot - 0.5 * dt {
                if let Err(e) = ctl.snapshot(self.clock.snapshots, t, self.dem.grains()) {
                    return Ok(output_failed("snapshot", &e, t));
                }
                self.clock.snapshots += 1;
                self.clock.next_snapshot += snap_every.unwrap_or(f64::INFINITY);
            }
            let reported = t >= self.clock.next_report - 0.5 * dt;
            if reported {
                self.update_bed_surface();
                let rec = self.record();
                if self.clock.phase == Phase::Averaging {
                    self.stats.records.push(rec);
                    // the next report interval is the next block of the window
                    if self
                        .stats
                        .blocks
                        .last()
                        .is_some_and(|b| b.profile.samples > 0)
                        && t < self.clock.t_end - 0.5 * dt
                    {
                        self.stats.start_block(t);
                    }
                }
                ctl.report(&rec, self.clock.phase, self.clock.t_end);
                self.clock.next_report += report_every;
            }
            // the end and the target error are decided before a checkpoint due at this step
            // is written, so that such a checkpoint carries the ended phase: resumed from it,
            // the run ends at once, as from the final checkpoint, instead of taking a step
            // more (and skipping the target test of this report)
            let ended = if t >= self.clock.t_end - 0.5 * dt {
                Some(StopReason::Duration)
            } else if let (Some(tgt), true) = (target, reported && self.stats.q.len() >= 50)
                // the target error counts only once Q is stationary, over the part kept
                // (checked at the reports, where the window gains a block)
                && let Some(st) = self.stationarity()
                && st.detection.stationary
                && st.samples_kept >= 50
                && st.q.1.is_finite()
                && st.q.0 != 0.0
                && (st.q.1 / st.q.0).abs() < tgt
            {
                Some(StopReason::TargetError)
            } else {
                None
            };
            if ended.is_some() {
                self.clock.phase = Phase::Done;
            }
            // a checkpoint may fall between two fluid updates: it carries the fluid's phase
            // and the grains' drag impulse accumulated since the last update (in the DEM
            // state). (Waiting for an update boundary here, as before, let the wall-clock
            // checkpoints of a paper-scale run lapse for many minutes: the checks fall on a
            // boundary only when the steps between events happen to line up with the
            // fluid's cadence.)
            let ckpt_time = t >= self.clock.next_checkpoint - 0.5 * dt;
            if ckpt_time || ctl.checkpoint_due(self.wall()) {
                // the clock advances before it is written, as for samples, reports and
                // snapshots above: a run resumed from this checkpoint then waits for the
                // next one instead of writing the same checkpoint again one step later
                if ckpt_time {
                    self.clock.next_checkpoint += ckpt_every.unwrap_or(f64::INFINITY);
                }
                let bytes = crate::checkpoint::write(self);
                let report = crate::output::RunReport::of(self);
                if let Err(e) = ctl.checkpoint(&bytes, &report) {
                    return Ok(output_failed("checkpoint", &e, t));
                }
            }
            if let Some(stop) = ended {
                return Ok(stop);
            }
            // the wall-clock limit applies per invocation (a resumed run gets it afresh)
            if max_wall.is_some_and(|w| self.wall_start.elapsed().as_secs_f64() >= w) {
                return Ok(StopReason::WallClock);
            }
            if ctl.interrupted() {
                return Ok(StopReason::Interrupted);
            }
        }
    }
}

/// The constants of a stretch of steps between two events of the run loop.
struct Stretch {
    length: f64,
    tau: f64,
    averaging: bool,
}

impl Stretch {
    /// Advances `steps` DEM steps, updating the fluid every [`FluidPart::every`] steps (and
    /// adding each update to the current block of the averaging window when averaging).
    fn advance<D: DragLaw, C: ContactModel, T: TurbulenceClosure>(
        &self,
        dem: &mut Dem<C>,
        fluid: &mut Option<FluidPart<D, T>>,
        blocks: &mut [Block],
        mut steps: u64,
    ) -> Result<(), CouplingError> {
        let (length, tau) = (self.length, self.tau);
        while steps > 0 {
            match fluid.as_mut() {
                None => {
                    dem.run(steps, &Gravity::default())?;
                    steps = 0;
                }
                Some(f) => {
                    let left = (f.every - f.steps_since_update) as u64;
                    let n = left.min(steps);
                    {
                        let ext = FluidForce {
                            law: &f.law,
                            table: &f.table,
                        };
                        dem.run(n, &ext)?;
                    }
                    f.steps_since_update += n as u32;
                    steps -= n;
                    if f.steps_since_update == f.every {
                        f.steps_since_update = 0;
                        let interval = f.every as f64 * dem.dt();
                        let acc = dem.take_external_accumulator();
                        let u_old = if f.coupling == Coupling::TwoWay {
                            let u = f.column.velocity().to_vec();
                            // already on the run's pool (`Simulation::advance`)
                            f.exchange_step(
                                dem.grains(),
                                &acc,
                                &u,
                                interval,
                                interval,
                                tau,
                                length,
                            )?;
                            Some(u)
                        } else {
                            None
                        };
                        if self.averaging
                            && let Some(b) = blocks.last_mut()
                        {
                            f.accumulate(&mut b.fluid, u_old.as_deref(), interval);
                        }
                    }
                }
            }
        }
        Ok(())
    }
}

/// The stop of a run whose output `what` failed at simulated time `t` (an I/O problem, not
/// an instability: the run stays resumable).
fn output_failed(what: &str, e: &CouplingError, t: f64) -> StopReason {
    StopReason::OutputFailed(format!(
        "writing a {what} failed at t = {t:.4} sqrt(d/g~): {e}"
    ))
}

/// Whether extending a run that reached the end of its `old_duration` (√(d/g̃)) is bitwise
/// the run started with the longer duration of `time` ([`Simulation::resume_extended`]):
/// when `old_duration` is a whole number of `time.sample_every`, the old end is a sample
/// time, where the longer run's loop stops too.
pub fn extension_is_exact(time: &crate::scene::TimeSpec, old_duration: f64) -> bool {
    let k = old_duration / time.sample_every;
    (k - k.round()).abs() <= 1e-9 * k.abs().max(1.0)
}
