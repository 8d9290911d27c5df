//! The coupled DEM–RANS simulation, generic over drag law, contact model and closure.

use std::time::Instant;

use serde::Serialize;

use saltus_analysis::stats::{
    GrainSample, ProfileAccumulator, TransportQuantities, batch_means_converged,
};
use saltus_dem_core::bed::Uniform;
use saltus_dem_core::{ContactModel, DVec2, Dem, DemParams, GRAIN_CHUNK, Grains, Gravity};
use saltus_drag_laws::{DragLaw, Fluid};
use saltus_fluid_rans::{
    Column, ColumnParams, Exchange, GridSpec, MIN_FLUID_FRACTION, MomentumForm, TurbulenceClosure,
};

use crate::forces::{
    ExchangeBuffers, FluidForce, SLAB_DEPTH, VelocityTable, drag_constants, project_exchange,
};
use crate::scene::{BedSource, Coupling, Resolved, Scene};
use crate::window::{self, Block, FluidSums, Stationarity};
use crate::{CouplingError, Observer, SampleView};

/// The fluid part of a simulation.
#[derive(Debug)]
pub struct FluidPart<D: DragLaw, T: TurbulenceClosure> {
    /// Drag law.
    pub law: D,
    /// The fluid column.
    pub column: Column<T>,
    /// Coupling mode.
    pub coupling: Coupling,
    /// DEM steps per fluid update.
    pub every: u32,
    /// Fluid density and viscosity (internal units).
    pub fluid: Fluid,
    /// Exchange buffers of the last update.
    pub buffers: ExchangeBuffers,
    /// The fluid velocity tabulated for the grains (refreshed at every fluid update).
    pub table: VelocityTable,
    /// DEM steps since the last fluid update.
    pub steps_since_update: u32,
}

fn add_into(sum: &mut [f64], x: &[f64]) {
    for (a, b) in sum.iter_mut().zip(x) {
        *a += b;
    }
}

impl<D: DragLaw, T: TurbulenceClosure> FluidPart<D, T> {
    /// Projects the grains' drag impulses `impulse` (accumulated over `interval`, with the
    /// fluid at `u_old`) onto the cells and advances the column by `dt` with that implicit
    /// exchange.
    #[allow(clippy::too_many_arguments)]
    fn exchange_step(
        &mut self,
        grains: &Grains,
        impulse: &[DVec2],
        u_old: &[f64],
        interval: f64,
        dt: f64,
        tau: f64,
        length: f64,
    ) -> Result<(), CouplingError> {
        project_exchange(
            grains,
            impulse,
            &self.law,
            self.fluid,
            u_old,
            self.column.grid(),
            interval,
            length,
            &mut self.buffers,
        );
        let x = Exchange {
            phi: &self.buffers.phi,
            force: &self.buffers.force,
            beta: &self.buffers.beta,
        };
        self.column.advance(dt, tau, Some(&x))?;
        self.refresh_table();
        Ok(())
    }

    /// Tabulates the current fluid velocity for the grains.
    pub fn refresh_table(&mut self) {
        self.table
            .update(self.column.grid(), self.column.velocity());
    }

    /// Adds the state after a fluid update over `interval` to the time sums `sums`; `u_old`
    /// is the velocity before a two-way update (its momentum change goes into
    /// `accel`), `None` without feedback.
    fn accumulate(&self, sums: &mut FluidSums, u_old: Option<&[f64]>, interval: f64) {
        add_into(&mut sums.tau_f, &self.column.fluid_stress());
        add_into(&mut sums.force, &self.buffers.force);
        add_into(&mut sums.phi, &self.buffers.phi);
        add_into(&mut sums.u, self.column.velocity());
        if let Some(u_old) = u_old {
            let rho_f = self.fluid.density;
            let conservative = self.column.params().form == MomentumForm::Conservative;
            let u = self.column.velocity();
            for (c, uo) in u_old.iter().enumerate() {
                let eps = (1.0 - self.buffers.phi[c]).max(MIN_FLUID_FRACTION);
                let inertia = if conservative { rho_f * eps } else { rho_f };
                sums.accel[c] += (inertia / interval + self.buffers.beta[c]) * (u[c] - uo);
            }
        }
        sums.samples += 1;
    }
}

/// Run phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Before averaging.
    SpinUp,
    /// Collecting statistics.
    Averaging,
    /// Finished.
    Done,
}

/// One error-versus-run-time record.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ErrorRecord {
    /// Simulated time (√(d/g̃)).
    pub time: f64,
    /// Averaging time so far (√(d/g̃)).
    pub averaged: f64,
    /// Wall-clock seconds since the run began (including earlier segments of a resumed run).
    pub wall: f64,
    /// Samples so far.
    pub samples: usize,
    /// Running mean of Q (ρp d √(g̃d)) and its standard error.
    pub q: (f64, f64),
    /// Running mean of τ_g(0) (ρp g̃ d) and its standard error.
    pub tau_g0: (f64, f64),
    /// Running mean of M0 (ρp d) and its standard error.
    pub m0: (f64, f64),
    /// Instantaneous Q now (ρp d √(g̃d)), also during spin-up.
    pub q_now: f64,
}

/// Statistics of a run.
#[derive(Debug, Clone)]
pub struct Stats {
    /// The averaging window in blocks of one report interval (time sums of the grains'
    /// profiles and of the fluid): see [`crate::window`].
    pub blocks: Vec<Block>,
    /// An empty profile accumulator with the run's bins (the template of new blocks).
    pub empty_profile: ProfileAccumulator,
    /// Fluid cells (0 without a fluid).
    pub fluid_cells: usize,
    /// Sample times.
    pub t: Vec<f64>,
    /// Instantaneous Q per sample.
    pub q: Vec<f64>,
    /// Instantaneous τ_g at the current bed-surface estimate.
    pub tau_g0: Vec<f64>,
    /// Instantaneous M0 above the current bed-surface estimate.
    pub m0: Vec<f64>,
    /// Grains in flight per sample (centre more than [`FLIGHT_HEIGHT`] above the bed-surface
    /// estimate).
    pub in_flight: Vec<f64>,
    /// Mean speed |v| of the mobile grains per sample (√(g̃d)): whether a bed is at rest.
    pub mean_speed: Vec<f64>,
    /// Flight statistics for the mean hop length.
    pub flight: FlightSums,
    /// Current bed-surface estimate (d).
    pub bed_surface: f64,
    /// Error-versus-run-time records.
    pub records: Vec<ErrorRecord>,
}

/// A grain counts as in flight when its centre is this far above the bed surface (d): clear
/// of the surface grains it would otherwise roll over.
pub const FLIGHT_HEIGHT: f64 = 1.0;

/// Sums behind the mean hop length: the distance flown by grains in flight (Σ v_x Δt over the
/// samples) and the number of take-offs (a grain in flight at a sample that was not at the
/// previous one). Mean hop length = distance / take-offs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FlightSums {
    /// Σ over samples and grains in flight of v_x × sample interval (d).
    pub distance: f64,
    /// Take-offs counted.
    pub takeoffs: u64,
    /// Per grain id: in flight at the last sample.
    pub flying: Vec<bool>,
}

impl Stats {
    /// Starts a new block of the averaging window at time `t`.
    pub fn start_block(&mut self, t: f64) {
        self.blocks.push(Block {
            t_start: t,
            profile: self.empty_profile.clone(),
            fluid: FluidSums::new(self.fluid_cells),
        });
    }

    /// All blocks merged (the whole window so far).
    pub fn merged_all(&self) -> Option<(ProfileAccumulator, FluidSums)> {
        window::merged(&self.blocks, 0)
    }
}

/// Schedule of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clock {
    /// Phase.
    pub phase: Phase,
    /// When averaging starts.
    pub t_average: f64,
    /// When the run ends at the latest.
    pub t_end: f64,
    /// Next statistics sample.
    pub next_sample: f64,
    /// Next report.
    pub next_report: f64,
    /// Next VTK snapshot.
    pub next_snapshot: f64,
    /// Next simulated-time checkpoint.
    pub next_checkpoint: f64,
    /// Snapshots written.
    pub snapshots: u64,
    /// Wall seconds of earlier segments (resumed runs).
    pub wall_before: f64,
}

/// Why a run stopped.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// Still running (intermediate outputs written at a checkpoint).
    Running,
    /// Averaging duration reached.
    Duration,
    /// Target error reached.
    TargetError,
    /// Wall-clock limit reached.
    WallClock,
    /// Stopped by the caller.
    Interrupted,
    /// Numerical instability (what, where, when).
    Unstable(String),
}

/// Callbacks of a running simulation (progress, outputs); all have no-op defaults.
pub trait Control {
    /// After each report interval.
    fn report(&mut self, _rec: &ErrorRecord, _phase: Phase, _t_end: f64) {}
    /// A snapshot is due at simulated time `t`.
    fn snapshot(&mut self, _index: u64, _t: f64, _grains: &Grains) -> Result<(), CouplingError> {
        Ok(())
    }
    /// Whether a checkpoint should be written now (called at fluid-update boundaries).
    fn checkpoint_due(&mut self, _wall: f64) -> bool {
        false
    }
    /// Write a checkpoint of these bytes; `report` is the run so far (for outputs).
    fn checkpoint(
        &mut self,
        _bytes: &[u8],
        _report: &crate::output::RunReport,
    ) -> Result<(), CouplingError> {
        Ok(())
    }
    /// Return true to stop the run at the next event.
    fn interrupted(&self) -> bool {
        false
    }
}

impl Control for () {}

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
        let resolved = scene.resolve()?;
        let ck = crate::checkpoint::read(bytes, &scene)?;
        let mut dem = Dem::new(contact, dem_params(&scene), ck.dem.grains.clone())?;
        dem.import_state(ck.dem.clone())?;
        if let Some(t) = threads.or_else(|| default_threads(dem.grains().len())) {
            dem = dem.with_threads(t)?;
        }
        let mut sim = Self::assemble(scene, resolved, dem, law, closure)?;
        crate::checkpoint::restore(&mut sim, ck)?;
        Ok(sim)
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
                let grid = GridSpec {
                    dz: f.grid.dz,
                    uniform_height: f.grid.uniform_height,
                    stretch: f.grid.stretch,
                    height: scene.domain.height,
                }
                .build()?;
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

    /// Advances `steps` DEM steps, updating the fluid every `fluid_every` steps.
    ///
    /// The whole stretch runs on the DEM's pool, entered once here: the DEM runs between
    /// fluid updates and the updates themselves then stay on its threads without a hand-off
    /// each (on one thread that hand-off, a wake-up of the pool's worker per fluid update,
    /// was about a tenth of a small coupled run).
    fn advance(&mut self, steps: u64) -> Result<(), CouplingError> {
        match self.dem.pool() {
            Some(pool) => pool.install(|| self.advance_here(steps)),
            None => self.advance_here(steps),
        }
    }

    fn advance_here(&mut self, mut steps: u64) -> Result<(), CouplingError> {
        let length = self.scene.domain.length;
        let tau = self.resolved.tau();
        let averaging = self.clock.phase == Phase::Averaging;
        while steps > 0 {
            match self.fluid.as_mut() {
                None => {
                    self.dem.run(steps, &Gravity::default())?;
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
                        self.dem.run(n, &ext)?;
                    }
                    f.steps_since_update += n as u32;
                    steps -= n;
                    if f.steps_since_update == f.every {
                        f.steps_since_update = 0;
                        let interval = f.every as f64 * self.dem.dt();
                        let acc = self.dem.take_external_accumulator();
                        let u_old = if f.coupling == Coupling::TwoWay {
                            let u = f.column.velocity().to_vec();
                            let g = self.dem.grains();
                            // on the run's threads (a one-thread run stays on one thread)
                            self.dem.install(|| {
                                f.exchange_step(g, &acc, &u, interval, interval, tau, length)
                            })?;
                            Some(u)
                        } else {
                            None
                        };
                        if averaging && let Some(b) = self.stats.blocks.last_mut() {
                            f.accumulate(&mut b.fluid, u_old.as_deref(), interval);
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// Takes one statistics sample of the current (complete) state.
    fn sample(&mut self) {
        let g = self.dem.grains();
        let area = self.scene.domain.length * SLAB_DEPTH;
        let has_fluid = self.fluid.is_some();
        // the drag acceleration of every grain at this instant (zero without a fluid)
        let drag: Vec<DVec2> = match &self.fluid {
            Some(f) => (0..g.len())
                .map(|i| {
                    crate::forces::drag_acceleration(
                        &f.law, &f.table, &g.ext[i], g.pos[i], g.vel[i],
                    )
                })
                .collect(),
            None => vec![DVec2::ZERO; g.len()],
        };
        let samples = (0..g.len())
            .filter(|&i| !g.is_glued(i))
            .map(|i| GrainSample {
                z: g.pos[i].y,
                mass: g.mass[i],
                vel: [g.vel[i].x, g.vel[i].y],
                acc: [drag[i].x, drag[i].y - 1.0],
            });
        if let Some(b) = self.stats.blocks.last_mut() {
            b.profile.add_sample(samples);
        }
        // instantaneous scalars about the current bed-surface estimate
        let zs = self.stats.bed_surface;
        let (mut tg, mut m0) = (0.0, 0.0);
        let mut flying = 0usize;
        let fl = &mut self.stats.flight;
        if fl.flying.is_empty() {
            let ids = g.id.iter().copied().max().map_or(0, |m| m as usize + 1);
            fl.flying = vec![false; ids];
        }
        let every = self.scene.time.sample_every;
        for i in 0..g.len() {
            if g.is_glued(i) || g.pos[i].y < zs {
                continue;
            }
            m0 += g.mass[i];
            if has_fluid {
                tg += g.mass[i] * drag[i].x;
            }
        }
        for i in 0..g.len() {
            let up = !g.is_glued(i) && g.pos[i].y > zs + FLIGHT_HEIGHT;
            let id = g.id[i] as usize;
            if up {
                flying += 1;
                fl.distance += g.vel[i].x * every;
                if !fl.flying[id] {
                    fl.takeoffs += 1;
                }
            }
            fl.flying[id] = up;
        }
        self.stats.t.push(self.dem.time());
        self.stats.q.push(self.q_now());
        self.stats.tau_g0.push(tg / area);
        self.stats.m0.push(m0 / area);
        self.stats.in_flight.push(flying as f64);
        let (n, sum) = (0..g.len())
            .filter(|&i| !g.is_glued(i))
            .fold((0usize, 0.0), |(n, s), i| (n + 1, s + g.vel[i].length()));
        self.stats
            .mean_speed
            .push(if n > 0 { sum / n as f64 } else { 0.0 });
        let view = SampleView {
            time: self.dem.time(),
            grains: self.dem.grains(),
            fluid_velocity: self.fluid.as_ref().map(|f| f.column.velocity()),
        };
        for o in &mut self.observers {
            o.on_sample(&view);
        }
    }

    /// Refreshes the bed-surface estimate from the accumulated profiles.
    fn update_bed_surface(&mut self) {
        if let Some((p, _)) = self.stats.merged_all()
            && p.samples >= 4
        {
            self.stats.bed_surface = p.profiles().bed_surface();
        }
    }

    /// The start of stationarity of Q detected over the averaging window so far, mapped onto
    /// the blocks, with the estimates over the part kept (`None` before 16 samples).
    pub fn stationarity(&self) -> Option<Stationarity> {
        let s = &self.stats;
        Stationarity::detect(&s.blocks, &s.t, &s.q, &s.tau_g0, &s.m0)
    }

    /// The first block of the averaging window that the reported averages use: the one at the
    /// detected start of stationarity, or the first when there is none yet.
    fn first_kept_block(&self) -> usize {
        self.stationarity().map_or(0, |st| st.first_block)
    }

    /// Instantaneous transport rate Σ m v_x / (L W) of the mobile grains (ρp d √(g̃d)).
    pub fn q_now(&self) -> f64 {
        let g = self.dem.grains();
        let q: f64 = (0..g.len())
            .filter(|&i| !g.is_glued(i))
            .map(|i| g.mass[i] * g.vel[i].x)
            .sum();
        q / (self.scene.domain.length * SLAB_DEPTH)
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
    /// run with [`StopReason::Unstable`] naming what, where and when; the state so far stays
    /// available for output.
    pub fn run(&mut self, ctl: &mut dyn Control) -> StopReason {
        if self.clock.phase == Phase::Done {
            // resumed from the checkpoint written when the run ended: nothing is left to do
            // (a step here would make the resumed run differ from the uninterrupted one)
            let dt = self.dem.dt();
            return if self.dem.time() >= self.clock.t_end - 0.5 * dt {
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
                ctl.snapshot(self.clock.snapshots, t, self.dem.grains())?;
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
            let at_boundary = self
                .fluid
                .as_ref()
                .is_none_or(|f| f.steps_since_update == 0);
            let ckpt_time = t >= self.clock.next_checkpoint - 0.5 * dt;
            if at_boundary && (ckpt_time || ctl.checkpoint_due(self.wall())) {
                let bytes = crate::checkpoint::write(self);
                let report = crate::output::RunReport::of(self);
                ctl.checkpoint(&bytes, &report)?;
                if ckpt_time {
                    self.clock.next_checkpoint += ckpt_every.unwrap_or(f64::INFINITY);
                }
            }
            if t >= self.clock.t_end - 0.5 * dt {
                self.clock.phase = Phase::Done;
                return Ok(StopReason::Duration);
            }
            // the target error counts only once Q is stationary, over the part kept (checked at
            // the reports, where the window gains a block)
            if let (Some(tgt), true) = (target, reported && self.stats.q.len() >= 50)
                && let Some(st) = self.stationarity()
                && st.detection.stationary
                && st.samples_kept >= 50
                && st.q.1.is_finite()
                && st.q.0 != 0.0
                && (st.q.1 / st.q.0).abs() < tgt
            {
                self.clock.phase = Phase::Done;
                return Ok(StopReason::TargetError);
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

    /// The transport quantities from the averaged profiles (internal units).
    ///
    /// Averaged over the blocks from the detected start of stationarity on.
    pub fn quantities(&self) -> Option<TransportQuantities> {
        let (acc, _) = window::merged(&self.stats.blocks, self.first_kept_block())?;
        if acc.samples == 0 {
            return None;
        }
        let p = acc.profiles();
        Some(p.quantities(p.bed_surface()))
    }

    /// Largest relative deviation of τ_f + τ_g from τ over the faces below the top,
    /// with τ_f the time-averaged fluid stress and τ_g the time-averaged grain-borne
    /// stress of the exchange (∫_z^H F dz′), over the averaging window: the steady momentum
    /// balance (None without averaged fluid updates or with one-way coupling). It mixes
    /// two things: unsteadiness (the fluid still gaining or losing momentum over the
    /// window, see [`Simulation::momentum_residual`]) and any inconsistency of the exchange.
    pub fn momentum_balance(&self) -> Option<(f64, f64)> {
        self.balance_with(false)
    }

    /// Like [`Simulation::momentum_balance`] with the fluid's own momentum change over the
    /// window added back (τ_f + τ_g + ∫_z^H ρf(1−φ)∂u/∂t dz′ − τ): what remains measures
    /// the consistency of the two-way exchange (the fluid receives exactly minus what the
    /// grains get) and the Newton linearisation of the fluid stress, not steadiness.
    pub fn momentum_residual(&self) -> Option<(f64, f64)> {
        self.balance_with(true)
    }

    fn balance_with(&self, inertia: bool) -> Option<(f64, f64)> {
        let f = self.fluid.as_ref()?;
        let (_, sums) = window::merged(&self.stats.blocks, self.first_kept_block())?;
        if sums.samples == 0 || f.coupling != Coupling::TwoWay {
            return None;
        }
        let n = f.column.grid().len();
        let w = f.column.grid().widths();
        let tau = self.resolved.tau();
        let inv = 1.0 / sums.samples as f64;
        let mut tg = 0.0;
        let mut worst: (f64, f64) = (0.0, 0.0);
        for i in (0..n).rev() {
            tg += sums.force[i] * inv * w[i];
            if inertia {
                tg += sums.accel[i] * inv * w[i];
            }
            let dev = ((sums.tau_f[i] * inv + tg) - tau).abs() / tau;
            if dev > worst.0 {
                worst = (dev, f.column.grid().faces()[i]);
            }
        }
        Some(worst)
    }
}
