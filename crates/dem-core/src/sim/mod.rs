//! The DEM simulation: the step driver. The passes live in their own modules:
//!
//! * [`pairs`]: the pair kernel (contact forces of the neighbour-list pairs, per chunk);
//! * [`grain_pass`]: per-grain force sums and the time integration;
//! * [`rebuild`]: when and how the neighbour list is rebuilt;
//! * [`state`]: the portable state, hashes and diagnostics;
//! * [`external`]: the non-contact-force interface ([`ExternalForce`]);
//! * [`stats`]: contact diagnostics over a run.

use std::sync::Arc;

use glam::DVec2;
use rayon::prelude::*;

use crate::contact::{Body, ContactModel};
use crate::neighbor::{NeighborList, wrap_x};
use crate::{DemError, Grains};

pub mod external;
mod grain_pass;
mod pairs;
pub mod params;
mod rebuild;
pub mod state;
pub mod stats;

pub use external::{
    ExternalForce, FLOW_BLOCK, Flow, FlowLanes, FlowOut, GrainRef, Gravity, LinearDamping,
};
pub use params::DemParams;
pub use state::{DemState, Diagnostics, Fnv};
pub use stats::ContactStats;

use grain_pass::{GrainChunk, PassFlags, WallState, grain_chunk};
use pairs::{Acc, ChunkScratch, PairChunk, State, pair_chunk};

/// Grains per parallel task (and per accumulation chunk: the summation order depends on it,
/// never on the thread count).
pub const GRAIN_CHUNK: usize = 512;
/// Below this many chunks a pass runs on the calling thread (results are identical either
/// way). Two chunks already pay on two threads: the default coupled scene (1 079 grains,
/// three chunks) runs 42 instead of 61 ns per grain-step (`saltus bench coupled --threads 2`;
/// it was serial with the earlier limit of 4).
const MIN_PARALLEL_CHUNKS: usize = 2;

/// The most threads a [`Dem`] runs on ([`Dem::with_threads`]): far above any core count it
/// pays on (grain chunks of 512), low enough that a typo does not build a pool of 10^5.
pub const MAX_THREADS: usize = 1024;

/// A quasi-2D DEM of spheres in the x–z plane, periodic in x, with glued bottom grains, an
/// optional flat bottom wall and a reflective top, generic over the contact model.
#[derive(Debug)]
pub struct Dem<M: ContactModel> {
    params: DemParams,
    model: M,
    grains: Grains,
    list: NeighborList<M>,
    /// Per-grain contact-force accumulators of the current step (phase 1 → phase 2).
    acc: Vec<Acc>,
    /// Per-chunk scratch buffers of the pair kernel, kept between steps (no allocation in
    /// the step loop).
    scratch: Vec<ChunkScratch>,
    wall_pair: Vec<M::Pair>,
    wall_hist: Vec<M::History>,
    /// Per grain chunk: whether its bottom-wall loop can be skipped at the next force pass
    /// ([`WallState`]); emptied (nothing known) whenever the grains or the list change.
    wall: Vec<WallState>,
    /// Never skip a wall loop ([`Dem::set_wall_loops_always`]).
    wall_always: bool,
    /// Wall loops skipped so far ([`Dem::wall_loops_skipped`]).
    wall_skips: u64,
    /// Positions at the last list build.
    x_ref: Vec<DVec2>,
    dt: f64,
    contact_time: f64,
    step: u64,
    time: f64,
    forces_valid: bool,
    max_overlap: f64,
    contacts: usize,
    stats: ContactStats,
    pool: Option<Arc<rayon::ThreadPool>>,
    /// Run the pair kernel and the grain pass in the baseline build even where the CPU has
    /// AVX2 ([`Dem::set_baseline_kernels`]).
    baseline_kernels: bool,
}

/// Runs a kernel in the build [`pulp::Arch::dispatch`] chooses for the CPU (x86-64-v3 where
/// it has it), or in the baseline build when `baseline` ([`Dem::set_baseline_kernels`]).
#[inline(always)]
fn run_kernel<Op: pulp::WithSimd>(baseline: bool, op: Op) -> Op::Output {
    if baseline {
        pulp::Simd::vectorize(pulp::Scalar::new(), op)
    } else {
        pulp::Arch::new().dispatch(op)
    }
}

/// Outcome of one pass.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PassResult {
    pub finite: bool,
    pub max_overlap: f64,
    /// Touching pairs (wall contacts excluded).
    pub contacts: usize,
    /// Mobile grains touching the bottom wall.
    pub floor_contacts: u64,
    /// Chunks whose wall loop was skipped.
    pub wall_skips: u64,
    /// Reflections at the top.
    pub top_hits: u64,
    /// Some grain moved beyond its allowance since the last list build.
    pub rebuild: bool,
}

impl PassResult {
    fn merge(a: PassResult, b: PassResult) -> PassResult {
        PassResult {
            finite: a.finite && b.finite,
            max_overlap: a.max_overlap.max(b.max_overlap),
            contacts: a.contacts + b.contacts,
            floor_contacts: a.floor_contacts + b.floor_contacts,
            wall_skips: a.wall_skips + b.wall_skips,
            top_hits: a.top_hits + b.top_hits,
            rebuild: a.rebuild || b.rebuild,
        }
    }
    pub(crate) const EMPTY: PassResult = PassResult {
        finite: true,
        max_overlap: 0.0,
        contacts: 0,
        floor_contacts: 0,
        wall_skips: 0,
        top_hits: 0,
        rebuild: false,
    };
}

impl<M: ContactModel> Dem<M> {
    /// A simulation of `grains` (positions are wrapped into [0, L)). The time step is
    /// t_c/N for the softest-to-resolve pair: two grains of the smallest diameter (or
    /// `params.dt` if given).
    pub fn new(model: M, params: DemParams, mut grains: Grains) -> Result<Self, DemError> {
        params.validate()?;
        if !grains.consistent() {
            return Err(DemError::Invalid {
                field: "grains",
                value: grains.len() as f64,
                allowed: "all grain columns must have the same length",
            });
        }
        let rmax = grains.max_radius();
        let reach = 2.0 * rmax + params.skin;
        if params.length < 3.0 * reach {
            return Err(DemError::Invalid {
                field: "length",
                value: params.length,
                allowed: "periodic length must be at least 3 x (largest diameter + skin)",
            });
        }
        for i in 0..grains.len() {
            let p = grains.pos[i];
            if !(p.is_finite()
                && grains.vel[i].is_finite()
                && grains.radius[i] > 0.0
                && grains.radius[i].is_finite())
            {
                return Err(DemError::NonFinite {
                    grain: grains.id[i],
                    step: 0,
                    what: "initial position, velocity or radius",
                });
            }
            if p.y > params.height {
                return Err(DemError::Invalid {
                    field: "height",
                    value: params.height,
                    allowed: "every grain must start below the top of the domain",
                });
            }
            grains.pos[i].x = wrap_x(p.x, params.length);
        }
        let rmin = grains.radius.iter().copied().fold(f64::INFINITY, f64::min);
        let mut contact_time = f64::INFINITY;
        if rmin.is_finite() {
            let m = std::f64::consts::FRAC_PI_6 * (2.0 * rmin).powi(3);
            let b = Body {
                radius: rmin,
                inv_mass: 1.0 / m,
            };
            contact_time = model.contact_time(&b, &b, 0.0);
        }
        let dt = params.dt.unwrap_or(contact_time / params.steps_per_contact);
        if !(dt.is_finite() && dt > 0.0) {
            return Err(DemError::Invalid {
                field: "dt",
                value: dt,
                allowed: "time step could not be derived from the contact time; give `dt`",
            });
        }
        let wall_pair = (0..grains.len())
            .map(|i| model.pair(&grains.body(i), &Body::WALL))
            .collect();
        let n = grains.len();
        let x_ref = grains.pos.clone();
        Ok(Self {
            params,
            model,
            grains,
            list: NeighborList::default(),
            acc: vec![Acc::default(); n],
            scratch: Vec::new(),
            wall_pair,
            wall_hist: vec![M::History::default(); n],
            wall: Vec::new(),
            wall_always: false,
            wall_skips: 0,
            x_ref,
            dt,
            contact_time,
            step: 0,
            time: 0.0,
            forces_valid: false,
            max_overlap: 0.0,
            contacts: 0,
            stats: ContactStats::default(),
            pool: None,
            baseline_kernels: false,
        })
    }

    /// Runs all parallel work on a dedicated pool of `threads` threads, 1 to [`MAX_THREADS`]
    /// (results are bitwise identical for any count).
    pub fn with_threads(mut self, threads: usize) -> Result<Self, DemError> {
        if !(1..=MAX_THREADS).contains(&threads) {
            // (rayon reads 0 as "one per core", and builds 10^5 threads if asked)
            return Err(DemError::Threads(format!(
                "{threads} threads asked: allowed 1 to {MAX_THREADS} (this machine has {})",
                std::thread::available_parallelism().map_or(1, |n| n.get())
            )));
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| DemError::Threads(e.to_string()))?;
        self.pool = Some(Arc::new(pool));
        Ok(self)
    }

    /// Runs the pair kernel and the grain pass in the baseline build (SSE2 on x86-64)
    /// instead of the one chosen at run time for the CPU (x86-64-v3, i.e. AVX2 with FMA,
    /// where it has them, through `pulp`). Results are bitwise the same either way (the same
    /// operations in the same order, and Rust never fuses a multiply and an add by itself);
    /// this is for checking that, and for timing the builds against each other. A
    /// velocity-dependent force's own kernels keep their own dispatch (the coupled runs'
    /// drag block kernel stays AVX2).
    pub fn set_baseline_kernels(&mut self, baseline: bool) {
        self.baseline_kernels = baseline;
    }

    /// The parameters.
    pub fn params(&self) -> &DemParams {
        &self.params
    }
    /// The contact model.
    pub fn model(&self) -> &M {
        &self.model
    }
    /// The grains (read-only; use [`Dem::grains_mut`] to modify).
    pub fn grains(&self) -> &Grains {
        &self.grains
    }
    /// Mutable grains. Forces and neighbour list are recomputed before the next step.
    pub fn grains_mut(&mut self) -> &mut Grains {
        self.forces_valid = false;
        &mut self.grains
    }
    /// For tests: run every chunk's bottom-wall loop at every force pass instead of skipping
    /// those that would do nothing (the same bits either way; `tests/wall_skip.rs`).
    #[doc(hidden)]
    pub fn set_wall_loops_always(&mut self, always: bool) {
        self.wall_always = always;
    }
    /// For tests: how many chunks' bottom-wall loops were skipped so far.
    #[doc(hidden)]
    pub fn wall_loops_skipped(&self) -> u64 {
        self.wall_skips
    }
    /// Sets every grain's external-force constants ([`Grains::ext`]) from its radius, without
    /// invalidating forces or lists (the constants are derived data: set them after building
    /// or importing a state).
    pub fn set_external_constants(&mut self, f: impl Fn(f64) -> [f64; 4]) {
        let g = &mut self.grains;
        for (e, &r) in g.ext.iter_mut().zip(&g.radius) {
            *e = f(r);
        }
    }
    /// Returns and zeroes the per-grain accumulated velocity change by the velocity-dependent
    /// non-contact force ([`Grains::external_dv_accum`]) without invalidating forces or lists.
    pub fn take_external_accumulator(&mut self) -> Vec<DVec2> {
        self.grains.take_external_accumulator()
    }

    /// Time step (√(d/g̃)).
    pub fn dt(&self) -> f64 {
        self.dt
    }
    /// Shortest binary contact time used for the time step (√(d/g̃)).
    pub fn contact_time(&self) -> f64 {
        self.contact_time
    }
    /// Steps taken.
    pub fn step_count(&self) -> u64 {
        self.step
    }
    /// Simulated time.
    pub fn time(&self) -> f64 {
        self.time
    }
    /// The neighbour list (with contact histories).
    pub fn neighbor_list(&self) -> &NeighborList<M> {
        &self.list
    }
    /// Sets step counter and time (for restarts).
    pub fn set_clock(&mut self, step: u64, time: f64) {
        self.step = step;
        self.time = time;
    }

    /// This DEM's dedicated thread pool ([`Dem::with_threads`]), if it has one: a driver that
    /// calls [`Dem::run`] often (e.g. between fluid updates) can enter it once around the
    /// whole loop; `run` and [`Dem::install`] called on its workers then start at once.
    pub fn pool(&self) -> Option<Arc<rayon::ThreadPool>> {
        self.pool.clone()
    }

    /// Runs `f` on this DEM's thread pool (see [`Dem::with_threads`]; on the caller's
    /// thread without one), so that work alongside the DEM, e.g. a fluid update, uses the
    /// run's threads and not rayon's global pool.
    pub fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        match &self.pool {
            Some(p) => p.install(f),
            None => f(),
        }
    }

    /// One pass. `FORCES`: evaluate contact forces (phase 1 over pairs, chunk-local) and sum
    /// them per grain, with the bottom wall, into force/torque; `KICK_END`: finish the
    /// current step and commit contact histories; `START_NEXT`: begin the next step.
    fn pass<E: ExternalForce, const FORCES: bool, const KICK_END: bool, const START_NEXT: bool>(
        &mut self,
        ext: &E,
    ) -> PassResult {
        let n = self.grains.len();
        let nchunks = n.div_ceil(GRAIN_CHUNK);
        // one thread (a one-thread pool, or no pool and a one-thread global pool): serial
        let min_len = if nchunks < MIN_PARALLEL_CHUNKS || rayon::current_num_threads() == 1 {
            nchunks.max(1)
        } else {
            1
        };
        let mut forces = PassResult::EMPTY;
        if FORCES {
            let dt = self.dt;
            let model = &self.model;
            let list = &mut self.list;
            let g = &self.grains;
            // pairs are sorted by first grain: split them at grain-chunk boundaries
            let bounds: Vec<usize> = (0..=nchunks)
                .map(|c| list.first[(c * GRAIN_CHUNK).min(n)] as usize)
                .collect();
            let mut hist_chunks: Vec<&mut [M::History]> = Vec::with_capacity(nchunks);
            let mut peak_chunks: Vec<&mut [f32]> = Vec::with_capacity(nchunks);
            let mut appr_chunks: Vec<&mut [f32]> = Vec::with_capacity(nchunks);
            let mut rest: &mut [M::History] = &mut list.hist;
            let mut rest_p: &mut [f32] = &mut list.peak;
            let mut rest_a: &mut [f32] = &mut list.approach;
            for c in 0..nchunks {
                let len = bounds[c + 1] - bounds[c];
                let (head, tail) = std::mem::take(&mut rest).split_at_mut(len);
                hist_chunks.push(head);
                rest = tail;
                let (head, tail) = std::mem::take(&mut rest_p).split_at_mut(len);
                peak_chunks.push(head);
                rest_p = tail;
                let (head, tail) = std::mem::take(&mut rest_a).split_at_mut(len);
                appr_chunks.push(head);
                rest_a = tail;
            }
            let cur = State {
                pos: &g.pos,
                vel: &g.vel,
                spin: &g.spin,
                radius: &g.radius,
                inv_mass: &g.inv_mass,
            };
            let (pi, jp, pair, rsum2) = (&list.pi, &list.jp, &list.pair, &list.rsum2);
            let length = self.params.length;
            let baseline = self.baseline_kernels;
            self.scratch.resize_with(nchunks, ChunkScratch::default);
            let results: Vec<PassResult> = (
                self.acc.par_chunks_mut(GRAIN_CHUNK),
                hist_chunks.into_par_iter(),
                peak_chunks.into_par_iter(),
                appr_chunks.into_par_iter(),
                self.scratch.par_iter_mut(),
            )
                .into_par_iter()
                .with_min_len(min_len)
                .enumerate()
                .map(|(c, (acc, hist, peak, approach, scr))| {
                    let (lo, hi) = (bounds[c], bounds[c + 1]);
                    let g0 = c * GRAIN_CHUNK;
                    let chunk = PairChunk {
                        base: g0,
                        pi: &pi[lo..hi],
                        jp: &jp[lo..hi],
                        pair: &pair[lo..hi],
                        rsum2: &rsum2[lo..hi],
                        hist,
                        peak,
                        approach,
                        acc,
                        length,
                        chunk: GRAIN_CHUNK,
                        chunks: nchunks,
                    };
                    if KICK_END {
                        pair_chunk::<M, true>(model, chunk, &cur, dt, scr, baseline)
                    } else {
                        pair_chunk::<M, false>(model, chunk, &cur, dt, scr, baseline)
                    }
                })
                .collect();
            for r in results {
                forces = PassResult::merge(forces, r);
            }
            if KICK_END {
                for scr in &self.scratch {
                    for e in &scr.ended {
                        self.stats.record(e);
                    }
                }
            }
        }
        let fl = PassFlags {
            dt: self.dt,
            acc: ext.body_acceleration(),
            height: self.params.height,
            bottom_wall: self.params.bottom_wall,
            baseline: self.baseline_kernels,
        };
        let model = &self.model;
        let wall_pair = &self.wall_pair;
        let scratch = &self.scratch;
        let x_ref = &self.x_ref;
        let allow2 = &self.list.allow2;
        // chunks without a state yet know nothing: their wall loops run
        if self.wall_always {
            self.wall.clear();
        }
        self.wall.resize(nchunks, WallState::UNKNOWN);
        let g = &mut self.grains;
        let (radius, inv_mass, inv_inertia, ext_c) =
            (&g.radius, &g.inv_mass, &g.inv_inertia, &g.ext);
        let moved = (
            g.pos.par_chunks_mut(GRAIN_CHUNK),
            g.vel.par_chunks_mut(GRAIN_CHUNK),
            g.vel_end.par_chunks_mut(GRAIN_CHUNK),
            g.spin.par_chunks_mut(GRAIN_CHUNK),
            g.force.par_chunks_mut(GRAIN_CHUNK),
            g.torque.par_chunks_mut(GRAIN_CHUNK),
            self.wall_hist.par_chunks_mut(GRAIN_CHUNK),
            g.external_dv_accum.par_chunks_mut(GRAIN_CHUNK),
            self.acc.par_chunks_mut(GRAIN_CHUNK),
            self.wall.par_iter_mut(),
        )
            .into_par_iter()
            .with_min_len(min_len)
            .enumerate()
            .map(
                |(c, (pos, vel, vel_end, spin, force, torque, whist, dva, acc, wall))| {
                    let base = c * GRAIN_CHUNK;
                    let end = base + pos.len();
                    let chunk = GrainChunk {
                        base,
                        chunk: GRAIN_CHUNK,
                        pos,
                        vel,
                        vel_end,
                        spin,
                        force,
                        torque,
                        whist,
                        wall,
                        dva,
                        acc,
                        x_ref: &x_ref[base..end],
                        allow2: &allow2[base..end],
                        ext: &ext_c[base..end],
                        radius: &radius[base..end],
                        inv_mass: &inv_mass[base..end],
                        inv_inertia: &inv_inertia[base..end],
                        wall_pair: &wall_pair[base..end],
                    };
                    grain_chunk::<M, E, FORCES, KICK_END, START_NEXT>(
                        model, ext, &fl, chunk, scratch,
                    )
                },
            )
            .reduce(|| PassResult::EMPTY, PassResult::merge);
        let r = PassResult {
            max_overlap: forces.max_overlap.max(moved.max_overlap),
            contacts: forces.contacts,
            ..moved
        };
        if KICK_END {
            self.stats.floor_contacts += r.floor_contacts;
        }
        self.wall_skips += r.wall_skips;
        if START_NEXT {
            self.stats.top_hits += r.top_hits;
        }
        r
    }

    /// Evaluates forces for the current state without moving anything or changing contact
    /// histories.
    fn prepare<E: ExternalForce>(&mut self, ext: &E) {
        self.rebuild();
        let r = self.pass::<E, true, false, false>(ext);
        self.max_overlap = r.max_overlap;
        self.contacts = r.contacts;
        self.forces_valid = true;
    }

    /// Rebuilds the neighbour list and evaluates contact forces for the current state, without
    /// moving grains or changing contact histories (e.g. to inspect forces).
    pub fn evaluate_forces<E: ExternalForce>(&mut self, ext: &E) {
        match self.pool.clone() {
            Some(pool) => pool.install(|| self.prepare(ext)),
            None => self.prepare(ext),
        }
    }

    /// Kernel benchmark hook: one contact-force evaluation over the current list (no rebuild,
    /// no motion, histories untouched).
    pub fn bench_force_kernel<E: ExternalForce>(&mut self, ext: &E) -> usize {
        if !self.forces_valid {
            self.evaluate_forces(ext);
        }
        let pool = self.pool.clone();
        let r = match pool {
            Some(p) => p.install(|| self.pass::<E, true, false, false>(ext)),
            None => self.pass::<E, true, false, false>(ext),
        };
        r.contacts
    }

    /// Kernel benchmark hook: one integration pass (the start of a step: flow, drift) with
    /// the stored forces.
    pub fn bench_integrate_kernel<E: ExternalForce>(&mut self, ext: &E) {
        if !self.forces_valid {
            self.evaluate_forces(ext);
        }
        let pool = self.pool.clone();
        match pool {
            Some(p) => p.install(|| self.pass::<E, false, false, true>(ext)),
            None => self.pass::<E, false, false, true>(ext),
        };
    }

    /// Advances `steps` time steps (see [`ExternalForce`] for the scheme: velocity Verlet, with
    /// the velocity-dependent force solved together with the contact forces). Stops with an
    /// error naming grain and step if a value becomes non-finite or an overlap exceeds
    /// `overlap_limit`.
    pub fn run<E: ExternalForce>(&mut self, steps: u64, ext: &E) -> Result<(), DemError> {
        if steps == 0 {
            return Ok(());
        }
        // One hop into the pool for the whole run: nested parallel loops then run on its
        // threads without a hand-off per kernel. Without a dedicated pool, `rayon::scope`
        // makes the same single hop into the global pool (it runs its body on a worker).
        match self.pool.clone() {
            Some(pool) => pool.install(|| self.run_inner(steps, ext)),
            None => rayon::scope(|_| self.run_inner(steps, ext)),
        }
    }

    fn run_inner<E: ExternalForce>(&mut self, steps: u64, ext: &E) -> Result<(), DemError> {
        if !self.forces_valid {
            self.prepare(ext);
        }
        let mut res = self.pass::<E, false, false, true>(ext);
        for s in 0..steps {
            if res.rebuild {
                self.rebuild();
            }
            let more = s + 1 < steps;
            let r = if more {
                self.pass::<E, true, true, true>(ext)
            } else {
                self.pass::<E, true, true, false>(ext)
            };
            self.max_overlap = r.max_overlap;
            self.contacts = r.contacts;
            self.step += 1;
            self.time += self.dt;
            if r.max_overlap > self.stats.run_max_overlap {
                self.stats.run_max_overlap = r.max_overlap;
                self.stats.run_max_step = self.step;
            }
            if !r.finite || !res.finite {
                self.forces_valid = false;
                return Err(self.non_finite_error());
            }
            if r.max_overlap > self.params.overlap_limit {
                return Err(DemError::Overlap {
                    overlap: r.max_overlap,
                    limit: self.params.overlap_limit,
                    step: self.step,
                });
            }
            res = r;
        }
        Ok(())
    }

    fn non_finite_error(&self) -> DemError {
        let g = &self.grains;
        for i in 0..g.len() {
            if !(g.pos[i].is_finite() && g.vel[i].is_finite() && g.spin[i].is_finite()) {
                return DemError::NonFinite {
                    grain: g.id[i],
                    step: self.step,
                    what: if g.pos[i].is_finite() {
                        "velocity"
                    } else {
                        "position"
                    },
                };
            }
        }
        DemError::NonFinite {
            grain: u32::MAX,
            step: self.step,
            what: "state",
        }
    }
}
