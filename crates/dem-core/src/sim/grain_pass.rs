//! The grain pass: per-grain force sums (with the imports from other chunks and the bottom
//! wall), the end of one step and the start of the next.

use std::hint::select_unpredictable;

use glam::DVec2;

use super::PassResult;
use super::external::{ExternalForce, FLOW_BLOCK, Flow, FlowLanes, FlowOut, GrainRef};
use super::pairs::{Acc, ChunkScratch};
use crate::contact::ContactModel;

/// Constants of a pass.
pub(crate) struct PassFlags {
    pub dt: f64,
    pub acc: DVec2,
    pub height: f64,
    pub bottom_wall: bool,
    /// Run in the baseline build ([`crate::Dem::set_baseline_kernels`]).
    pub baseline: bool,
}

/// What a chunk's grain pass knows of its bottom-wall contacts for the next force pass.
///
/// The wall loop ([`wall_into_acc`] over the chunk) does nothing for a grain that does not
/// touch the wall and whose wall history is the default. A chunk may skip the whole loop when
/// that holds for all its grains: no mobile grain touches at the positions the next force
/// pass reads (tested, where a pass moves the grains, with the wall loop's own expression,
/// [`touches_wall`], on the positions it stores), and no wall history can be other than the
/// default (none was written since they were last all reset). The same bits as running the
/// loop; chunks away from the wall no longer pay for it (three columns read for every grain
/// to find the rare wall contact: 6 % of the DEM-only step of the default scene).
#[derive(Debug, Clone, Copy)]
pub(crate) struct WallState {
    /// Some wall history of the chunk may differ from the default.
    hist: bool,
    /// The wall loop of the next force pass is a no-op: skip it.
    skip: bool,
}

impl WallState {
    /// Nothing known (a new chunk, after a list build, a permutation or an imported state).
    pub const UNKNOWN: WallState = WallState {
        hist: true,
        skip: false,
    };
}

/// Whether a grain at height `z` with radius `r` and inverse mass `im` touches the bottom
/// wall (`bottom_wall` on): the one test of [`wall_into_acc`] and of the drift's look-ahead.
///
/// One predictable branch on "mobile and below r" (glued grains are interleaved, so a test of
/// either alone mispredicts; LLVM split the non-short-circuit `(z < r) & (m⁻¹ > 0)` into two
/// branches in the AVX2 build): (r − z)·m⁻¹ > 0 is (z < r) ∧ (m⁻¹ > 0) whenever m⁻¹ ≥ 0 (the
/// grains' columns hold 1/m or 0) and the product does not underflow to 0, i.e. for m⁻¹ = 0
/// or (r − z)·m⁻¹ above ~5·10⁻³²⁴: with r − z ≥ 2⁻⁵⁴ r (the subtraction of two nearby doubles
/// is exact) and r·m⁻¹ = 3/(π d²) (density 1), that fails only for grains larger than ~10¹⁵³
/// d; NaN and ±∞ give the old answers.
#[inline(always)]
fn touches_wall(bottom_wall: bool, r: f64, z: f64, im: f64) -> bool {
    bottom_wall & ((r - z) * im > 0.0)
}

/// One chunk of grains (all slices start at grain `base`).
pub(crate) struct GrainChunk<'a, M: ContactModel> {
    pub base: usize,
    /// Grains per chunk.
    pub chunk: usize,
    pub pos: &'a mut [DVec2],
    pub vel: &'a mut [DVec2],
    pub vel_end: &'a mut [DVec2],
    pub spin: &'a mut [f64],
    pub force: &'a mut [DVec2],
    pub torque: &'a mut [f64],
    pub whist: &'a mut [M::History],
    pub wall: &'a mut WallState,
    pub dva: &'a mut [DVec2],
    pub acc: &'a mut [Acc],
    pub x_ref: &'a [DVec2],
    /// Squared displacement allowance of each grain since the last build.
    pub allow2: &'a [f64],
    pub ext: &'a [[f64; 4]],
    pub radius: &'a [f64],
    pub inv_mass: &'a [f64],
    pub inv_inertia: &'a [f64],
    pub wall_pair: &'a [M::Pair],
}

/// Force sums and integration of one chunk of grains.
///
/// `FORCES`: sum the pair forces of this chunk, the imports and the bottom wall; `KICK_END`:
/// finish the current step; `START_NEXT`: begin the next one. Without a velocity-dependent
/// force (`E::DRAG` false) this is velocity Verlet (half kicks around the drift; `vel` holds
/// v(n+½) between passes). With it, `START_NEXT` integrates the drag together with the
/// step-start acceleration a_n ([`ExternalForce::flow`]), drifts with the step-averaged
/// velocity (kept in `vel` for the dashpots) and keeps v(dt) in `vel_end`; `KICK_END` then adds
/// the trapezoidal correction (a_{n+1} − a_n) dt/2 (the contact force of the step start is
/// kept in `force`). Spin is always integrated by half kicks (no drag torque).
#[inline(never)]
pub(crate) fn grain_chunk<
    M: ContactModel,
    E: ExternalForce,
    const FORCES: bool,
    const KICK_END: bool,
    const START_NEXT: bool,
>(
    model: &M,
    ext: &E,
    fl: &PassFlags,
    c: GrainChunk<'_, M>,
    scratch: &[ChunkScratch],
) -> PassResult {
    let op = ChunkOp::<M, E, FORCES, KICK_END, START_NEXT> {
        model,
        ext,
        fl,
        c,
        scratch,
    };
    super::run_kernel(fl.baseline, op)
}

/// [`grain_chunk`] as a [`pulp::WithSimd`] operation, compiled for the instruction set that
/// [`pulp::Arch::dispatch`] chooses at run time (x86-64-v3: AVX2, FMA, BMI1/2 and the rest,
/// where the CPU has them, else the baseline build), so that no `target-cpu` is needed.
/// Same operations in the same order in every build, and Rust never fuses a multiply and an
/// add by itself: the same bits (`tests/baseline_kernels.rs`). In the AVX2 build LLVM turns
/// more of the pass into vector and VEX three-operand code (docs/performance.md, for the
/// instruction counts).
struct ChunkOp<
    'a,
    'b,
    M: ContactModel,
    E: ExternalForce,
    const FORCES: bool,
    const KICK_END: bool,
    const START_NEXT: bool,
> {
    model: &'a M,
    ext: &'a E,
    fl: &'a PassFlags,
    c: GrainChunk<'b, M>,
    scratch: &'a [ChunkScratch],
}

impl<
    M: ContactModel,
    E: ExternalForce,
    const FORCES: bool,
    const KICK_END: bool,
    const START_NEXT: bool,
> pulp::WithSimd for ChunkOp<'_, '_, M, E, FORCES, KICK_END, START_NEXT>
{
    type Output = PassResult;
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> PassResult {
        grain_chunk_body::<M, E, FORCES, KICK_END, START_NEXT>(
            self.model,
            self.ext,
            self.fl,
            self.c,
            self.scratch,
        )
    }
}

#[inline(always)]
fn grain_chunk_body<
    M: ContactModel,
    E: ExternalForce,
    const FORCES: bool,
    const KICK_END: bool,
    const START_NEXT: bool,
>(
    model: &M,
    ext: &E,
    fl: &PassFlags,
    mut c: GrainChunk<'_, M>,
    scratch: &[ChunkScratch],
) -> PassResult {
    let dt = fl.dt;
    let mut res = PassResult::EMPTY;
    if FORCES {
        // contributions from pairs owned by other chunks, in fixed source-chunk order
        let me = c.base / c.chunk;
        for src in scratch {
            if let Some(list) = src.exports.get(me) {
                for e in list {
                    let a = &mut c.acc[e.target as usize - c.base];
                    a.f += e.f;
                    a.tq += e.tq;
                }
            }
        }
    }
    let mut t = Tally::default();
    let n = c.pos.len();
    res.wall_skips = (FORCES & c.wall.skip) as u64;
    if FORCES && !c.wall.skip {
        // the bottom wall's contacts first, in a loop of their own over the chunk (rare, so
        // its one branch is predicted), added to the accumulators before any force sum reads
        // them: the loops of force sums and kicks below then run without a branch. A grain's
        // wall contact reads only its own position, velocity, spin and wall history, which
        // no force sum writes (its drift does, after), so it sees what it saw before. Skipped
        // where it would do nothing ([`WallState`]).
        for o in 0..n {
            wall_into_acc::<M, KICK_END>(model, fl, &mut c, o, &mut t);
        }
    }
    if E::DRAG && START_NEXT {
        // In blocks: the per-grain force sums and kicks, written as columns, then the drag of
        // the whole block in one tight loop over the columns (no dependency between grains:
        // the core overlaps several grains' square roots and divisions instead of waiting on
        // each, and the columns go to SIMD lanes without a transposition), then the drifts.
        // Per grain the same operations as one grain at a time: `ExternalForce::flow_lanes`
        // must return bitwise what `flow` does (tests/flow_block.rs, and coupling's
        // `flow_lanes_is_bitwise_flow`).
        let mut lanes = FlowLanes::default();
        let mut spin = [0.0; FLOW_BLOCK];
        let mut flows = FlowOut::default();
        let mut lo = 0;
        while lo < n {
            let m = FLOW_BLOCK.min(n - lo);
            lanes.first = c.base + lo;
            for k in 0..m {
                let o = lo + k;
                let g = forces_and_kicks::<M, E, FORCES, KICK_END, START_NEXT>(fl, &mut c, o);
                let grain = GrainRef {
                    index: c.base + o,
                    pos: g.p,
                    vel: g.v,
                    radius: c.radius[o],
                    ext: c.ext[o],
                };
                lanes.set(k, grain, g.a, g.im > 0.0);
                spin[k] = g.w;
            }
            ext.flow_lanes(&lanes, m, dt, &mut flows);
            for k in 0..m {
                let g = Kicked {
                    p: DVec2::new(lanes.x[k], lanes.z[k]),
                    v: DVec2::new(lanes.vx[k], lanes.vz[k]),
                    w: spin[k],
                    a: lanes.a_other(k),
                    im: c.inv_mass[lo + k],
                };
                // glued lanes' flows are whatever the force left there: not read (`drift`
                // adds the flow to mobile grains only)
                drift::<M, E, START_NEXT>(fl, &mut c, lo + k, g, flows.get(k), &mut t);
            }
            lo += m;
        }
    } else {
        for o in 0..n {
            let g = forces_and_kicks::<M, E, FORCES, KICK_END, START_NEXT>(fl, &mut c, o);
            drift::<M, E, START_NEXT>(fl, &mut c, o, g, Flow::default(), &mut t);
        }
    }
    let Tally {
        bad,
        maxd,
        floor,
        top_hits,
        moved_out,
        wall_touch,
        wall_next,
    } = t;
    // what the next force pass's wall loop will find (WallState)
    if FORCES && KICK_END {
        // the loop wrote the touching grains' histories and reset all others (or, skipped,
        // left them all at the default)
        c.wall.hist = wall_touch;
    }
    let touch_next = if START_NEXT {
        // the positions this pass stored
        wall_next
    } else {
        // the grains did not move: what the loop found (nothing, where it was skipped), or,
        // without a force pass (never: every pass computes forces or starts a step), unknown
        !FORCES | wall_touch
    };
    c.wall.skip = !c.wall.hist & !touch_next;
    res.finite = !bad;
    res.max_overlap = maxd;
    res.floor_contacts = floor;
    res.top_hits = top_hits;
    res.rebuild = moved_out;
    res
}

/// Per-chunk counts and flags of a grain pass.
#[derive(Default)]
struct Tally {
    bad: bool,
    maxd: f64,
    floor: u64,
    top_hits: u64,
    moved_out: bool,
    /// Some grain touched the bottom wall in this pass's wall loop.
    wall_touch: bool,
    /// Some grain touches the bottom wall at the positions this pass stored.
    wall_next: bool,
}

/// A grain after its force sum and kicks, before its drift.
#[derive(Clone, Copy)]
struct Kicked {
    /// Position at the step start.
    p: DVec2,
    /// Velocity after the kicks (the step-start velocity when a step starts).
    v: DVec2,
    /// Spin after the kicks.
    w: f64,
    /// Acceleration by all non-drag forces (zero for glued grains).
    a: DVec2,
    /// Inverse mass (0 for glued grains).
    im: f64,
}

/// Force sum of grain `o` (with the imports and the bottom wall, [`wall_into_acc`], already in
/// `acc`), the end of its current step (`KICK_END`) and the spin half kick of the next
/// (`START_NEXT`).
#[inline(always)]
fn forces_and_kicks<
    M: ContactModel,
    E: ExternalForce,
    const FORCES: bool,
    const KICK_END: bool,
    const START_NEXT: bool,
>(
    fl: &PassFlags,
    c: &mut GrainChunk<'_, M>,
    o: usize,
) -> Kicked {
    let h = 0.5 * fl.dt;
    let p = c.pos[o];
    let im = c.inv_mass[o];
    // glued grains (inverse mass 0) are masked instead of skipped: no branch
    // (`select_unpredictable`: LLVM turned `(im > 0.0) as u8 as f64` into a branch, which
    // mispredicted at about every glued grain)
    let mobile = select_unpredictable(im > 0.0, 1.0, 0.0);
    // the contact force of the step start (kept from the last pass): needed by the drag
    // path's correction, and by any pass that does not compute forces itself
    let f_old = if E::DRAG || !FORCES {
        c.force[o]
    } else {
        DVec2::ZERO
    };
    let (mut fo, mut to) = if FORCES {
        (DVec2::ZERO, 0.0)
    } else {
        (f_old, c.torque[o])
    };
    if FORCES {
        let a = c.acc[o];
        let f = a.f;
        let tq = a.tq;
        fo = f;
        to = tq;
        // the drag path needs the step-start force at the next pass; the plain path only
        // when no step starts here (a fused step uses it right away)
        if E::DRAG || !START_NEXT {
            c.force[o] = f;
            c.torque[o] = tq;
        }
    }
    let a = (fo * im + fl.acc) * mobile;
    let alpha = to * c.inv_inertia[o];
    let mut v = c.vel[o];
    let mut w = c.spin[o];
    if KICK_END {
        if E::DRAG {
            // v(n+1) = v(dt) + (a_{n+1} − a_n) dt/2 (gravity cancels)
            v = c.vel_end[o] + (fo - f_old) * (im * h) * mobile;
        } else {
            v += a * h;
        }
        w += alpha * h;
    }
    if START_NEXT {
        w += alpha * h;
    }
    Kicked { p, v, w, a, im }
}

/// The bottom wall's contact force on grain `o` added to its accumulator (before its force
/// sum reads it: the same sums, `a.f + wall`, as when the wall was added inside the sum), or
/// the wall history reset when the grain does not touch (`KICK_END`).
#[inline(always)]
fn wall_into_acc<M: ContactModel, const KICK_END: bool>(
    model: &M,
    fl: &PassFlags,
    c: &mut GrainChunk<'_, M>,
    o: usize,
    t: &mut Tally,
) {
    let r = c.radius[o];
    let p = c.pos[o];
    let im = c.inv_mass[o];
    if touches_wall(fl.bottom_wall, r, p.y, im) {
        t.wall_touch = true;
        let overlap = r - p.y;
        // n = (0, −1) towards the wall, t = (−1, 0); the wall is at rest; the contact point
        // is on the wall, at lever arm z from the centre
        let vn = c.vel[o].y;
        let vt = c.vel[o].x - c.spin[o] * p.y;
        let mut wh = c.whist[o];
        let (fnm, ft) = model.force(&c.wall_pair[o], overlap, vn, vt, &mut wh, fl.dt);
        if KICK_END {
            c.whist[o] = wh;
            t.floor += 1;
        }
        let a = &mut c.acc[o];
        a.f += DVec2::new(-ft, fnm);
        a.tq += p.y * ft;
        t.maxd = t.maxd.max(overlap);
    } else if KICK_END && c.whist[o] != M::History::default() {
        c.whist[o] = M::History::default();
    }
}

/// The drift of grain `o` (`START_NEXT`; with `flow`, the drag's share of the step, when
/// `E::DRAG`), the top reflection and the list-validity check; stores the grain's state.
#[inline(always)]
fn drift<M: ContactModel, E: ExternalForce, const START_NEXT: bool>(
    fl: &PassFlags,
    c: &mut GrainChunk<'_, M>,
    o: usize,
    g: Kicked,
    flow: Flow,
    t: &mut Tally,
) {
    let h = 0.5 * fl.dt;
    let dt = fl.dt;
    let Kicked { p, mut v, w, a, im } = g;
    let r = c.radius[o];
    let mut x = p;
    if START_NEXT {
        if E::DRAG {
            // the flow of mobile grains only (a glued lane's flow is not read: it may hold
            // anything); selects, not a branch, since glued grains are interleaved with
            // mobile ones (a branch here mispredicted at about every glued grain)
            let mobile = im > 0.0;
            let v_free = v + a * dt;
            let mut v_end = select_unpredictable(mobile, v_free + flow.dv, v_free);
            let v_half = v + a * h;
            let mut v_mean = select_unpredictable(mobile, v_half + flow.dv_mean, v_half);
            if E::RECORD {
                let acc = c.dva[o];
                c.dva[o] = select_unpredictable(mobile, acc + flow.dv, acc);
            }
            x = p + v_mean * dt;
            let top = fl.height - r;
            if x.y > top {
                x.y = 2.0 * top - x.y;
                v_mean.y = -v_mean.y.abs();
                v_end.y = -v_end.y.abs();
                t.top_hits += 1;
            }
            c.vel_end[o] = v_end;
            v = v_mean;
        } else {
            v += a * h;
            x = p + v * dt;
            let top = fl.height - r;
            if x.y > top {
                x.y = 2.0 * top - x.y;
                v.y = -v.y.abs();
                t.top_hits += 1;
            }
        }
        // the list stays valid while every grain stays within its allowance
        t.moved_out |= (x - c.x_ref[o]).length_squared() > c.allow2[o];
        // the next force pass's wall test, on the position stored below
        t.wall_next |= touches_wall(fl.bottom_wall, r, x.y, im);
    }
    // NaN and ±∞ propagate through this per-grain sum; the flags are OR-ed as integers
    // so no floating-point dependency chain runs across grains
    let sum = (v.x + v.y) + (w + x.x) + x.y;
    t.bad |= !sum.is_finite();
    c.pos[o] = x;
    c.vel[o] = v;
    c.spin[o] = w;
}
