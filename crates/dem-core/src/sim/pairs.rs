//! The pair kernel: contact forces of the neighbour-list pairs of one chunk of grains.

use glam::DVec2;

use super::PassResult;
use super::stats::Episode;
use crate::contact::ContactModel;
use crate::neighbor::{packed_index, packed_shift};

/// Per-grain contact-force accumulator: force and torque.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Acc {
    pub f: DVec2,
    pub tq: f64,
}

/// Reusable buffers of one pair chunk.
#[derive(Debug, Clone, Default)]
pub(crate) struct ChunkScratch {
    /// The touching pairs of this pass, ascending (the front of the buffer, written by the
    /// sweep).
    touching: Vec<Touch>,
    /// Per touching pair of this pass: its distance and the distance's inverse.
    dist: Vec<[f64; 2]>,
    /// The touching pairs of the last committed pass (chunk-local indices, ascending); `None`
    /// after a list rebuild or an import, when it is recovered from the episode peaks.
    prev: Option<Vec<u32>>,
    /// Per pair of the chunk: the last committed pass (`epoch`) at which it touched.
    seen: Vec<u32>,
    /// Committed passes of this chunk, from 1 (skipping 0 when it wraps). Only the last
    /// pass's touching set is checked against it, whose stamps are all `epoch − 1` or older
    /// than the pass itself, and the stamps are cleared whenever that set is recovered from
    /// the peaks instead ([`ChunkScratch::forget_touching`]): a wrap cannot fake a touch.
    epoch: u32,
    /// Contributions to grains of other chunks, in pair order, bucketed by the target's chunk
    /// (pairs have i < j, so only later chunks receive any).
    pub exports: Vec<Vec<Export>>,
    /// Contact episodes that ended in this pass.
    pub ended: Vec<Episode>,
}

impl ChunkScratch {
    /// Drops the last touching set (after the list's indices changed) and the stamps of the
    /// old indices (so that no stale stamp can match a later epoch, even after a wrap).
    pub(crate) fn forget_touching(&mut self) {
        self.prev = None;
        self.seen.clear();
    }
}

/// A touching pair as the sweep found it: what the force loop needs without going back to
/// the list (index, both grains and the separation x_j − x_i with the periodic shift).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Touch {
    /// Chunk-local pair index.
    k: u32,
    i: u32,
    j: u32,
    d: DVec2,
}

/// A contribution to a grain of another chunk.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Export {
    pub target: u32,
    pub f: DVec2,
    pub tq: f64,
}

/// The current state, read by the pair kernel.
pub(crate) struct State<'a> {
    pub pos: &'a [DVec2],
    pub vel: &'a [DVec2],
    pub spin: &'a [f64],
    pub radius: &'a [f64],
    pub inv_mass: &'a [f64],
}

/// The pairs of one grain chunk (first grains in [base, base + acc.len())); every per-pair
/// slice covers exactly the chunk's pairs, `first` its grains' CSR offsets (global).
pub(crate) struct PairChunk<'a, M: ContactModel> {
    pub base: usize,
    pub pi: &'a [u32],
    /// Packed second grains (index and shift code).
    pub jp: &'a [u32],
    pub pair: &'a [M::Pair],
    /// (r_i + r_j)² of each pair.
    pub rsum2: &'a [f64],
    pub hist: &'a mut [M::History],
    /// Peak overlap of the pair's current contact episode (0: not in contact).
    pub peak: &'a mut [f32],
    /// Normal approach speed at the first touch of the current episode.
    pub approach: &'a mut [f32],
    pub acc: &'a mut [Acc],
    /// Periodic length.
    pub length: f64,
    /// Grains per chunk (to bucket the exports by target chunk).
    pub chunk: usize,
    /// Number of chunks.
    pub chunks: usize,
}

/// The sweep: one flat, branch-free loop over a chunk's pairs (rows of ~3 pairs would cost a
/// mispredicted loop exit per grain) that writes the touching pairs (index, both grains and the
/// separation x_j − x_i with the periodic shift) to the front of `touching` (at least as long
/// as the pairs); returns how many touch.
///
/// A function of its own so that its few pointers stay in registers (inside the pair kernel
/// they were spilled and reloaded every iteration).
#[inline(never)]
fn sweep(g: Geometry<'_>, touching: &mut [Touch]) -> usize {
    let Geometry {
        pi,
        jp,
        rsum2,
        pos,
        shifts,
    } = g;
    // (one length for all per-pair slices; the min only spares the loop its bounds checks)
    debug_assert!(jp.len() == pi.len() && rsum2.len() == pi.len());
    let np = pi.len().min(jp.len()).min(rsum2.len());
    // the writes at m <= k < np then need no bounds check
    let touching = &mut touching[..np];
    let mut m = 0usize;
    for k in 0..np {
        let (i, p) = (pi[k] as usize, jp[k]);
        let j = packed_index(p);
        let pi = pos[i];
        let pjv = pos[j];
        let dx = pjv.x - pi.x + shifts[packed_shift(p) & 3];
        let dz = pjv.y - pi.y;
        touching[m.min(k)] = Touch {
            k: k as u32,
            i: i as u32,
            j: j as u32,
            d: DVec2::new(dx, dz),
        };
        // (r_i + r_j)², squared at the list's build: the same value as squaring the sum here
        m += (dx * dx + dz * dz < rsum2[k]) as usize;
    }
    m
}

/// What the sweep reads: a chunk's pairs (first grains, packed second grains, squared radius
/// sums) and the grains' positions.
#[derive(Clone, Copy)]
struct Geometry<'a> {
    pi: &'a [u32],
    jp: &'a [u32],
    rsum2: &'a [f64],
    pos: &'a [DVec2],
    shifts: [f64; 4],
}

/// Pair forces of one chunk, summed into the chunk's accumulators; contributions to grains
/// of other chunks are exported. Returns (max overlap, contacts) and the exports.
///
/// Three flat loops: a branch-free sweep over the chunk's pairs finds the touching ones (about
/// half of the list with a 0.2 d skin, in no predictable pattern), a short loop computes
/// their distances and inverses (the head of each contact's dependency chain, overlapped
/// across contacts there), then their forces are computed and their new histories and
/// episode peaks written in place. Pairs that touched
/// at the last committed pass but no longer do are those of the last touching set without
/// this pass's stamp (`ChunkScratch::seen`): their histories are reset and their contact
/// episodes recorded, so that no pass over the whole list's histories is needed. Summation
/// order is the pair order: deterministic for a fixed chunk size. `COMMIT` (the end of a
/// step) commits histories and episode diagnostics; without it (a force evaluation only)
/// nothing but the accumulators is written.
///
/// Compiled for the instruction set chosen at run time (AVX2 with FMA where the CPU has them,
/// through `pulp`; the baseline build when `baseline`): the same operations in the same order
/// and no fused multiply-adds in either, so the same bits (`tests/baseline_kernels.rs`). The
/// sweep stays a baseline function of its own (its loop is not vectorised either way).
#[inline(never)]
pub(crate) fn pair_chunk<M: ContactModel, const COMMIT: bool>(
    model: &M,
    c: PairChunk<'_, M>,
    cur: &State<'_>,
    dt: f64,
    scr: &mut ChunkScratch,
    baseline: bool,
) -> PassResult {
    struct Op<'a, 'b, M: ContactModel, const COMMIT: bool> {
        model: &'a M,
        c: PairChunk<'b, M>,
        cur: &'a State<'a>,
        dt: f64,
        scr: &'a mut ChunkScratch,
    }
    impl<M: ContactModel, const COMMIT: bool> pulp::WithSimd for Op<'_, '_, M, COMMIT> {
        type Output = PassResult;
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _s: S) -> PassResult {
            pair_chunk_body::<M, COMMIT>(self.model, self.c, self.cur, self.dt, self.scr)
        }
    }
    let op = Op::<M, COMMIT> {
        model,
        c,
        cur,
        dt,
        scr,
    };
    super::run_kernel(baseline, op)
}

#[inline(always)]
fn pair_chunk_body<M: ContactModel, const COMMIT: bool>(
    model: &M,
    c: PairChunk<'_, M>,
    cur: &State<'_>,
    dt: f64,
    scr: &mut ChunkScratch,
) -> PassResult {
    // All per-grain slices share one length (and all per-pair ones another), so LLVM
    // checks each random index once instead of once per array.
    let ng = cur.pos.len();
    let (pos, vel, spin, radius) = (cur.pos, &cur.vel[..ng], &cur.spin[..ng], &cur.radius[..ng]);
    let np = c.jp.len();
    let (jp, pair) = (c.jp, &c.pair[..np]);
    let hist: &mut [M::History] = &mut c.hist[..np];
    let (peak, approach) = (&mut c.peak[..np], &mut c.approach[..np]);
    let span = c.acc.len();
    let base = c.base;
    // shift codes are 0..=2 (packed_shift); a fourth entry makes every code in bounds
    // without a check in the loop
    let shifts = [0.0, c.length, -c.length, 0.0];
    // the sweep's touching pairs with their grains and separations, for the force loop (no
    // second gather of the two positions and the shift)
    if scr.touching.len() < np {
        scr.touching.resize(np, Touch::default());
    }
    scr.ended.clear();
    let pi_all = &c.pi[..np];
    // 1. sweep
    let geometry = Geometry {
        pi: pi_all,
        jp,
        rsum2: &c.rsum2[..np],
        pos,
        shifts,
    };
    let m = sweep(geometry, &mut scr.touching);
    let touching = &scr.touching[..m];
    // 2. the distances of the touching pairs and their inverses, in a loop of their own: the
    // square root and the division head each contact's dependency chain, and in the force
    // loop, at ~150 instructions per contact, the core's window holds fewer than two
    // contacts; here it holds many, so their latencies overlap
    if scr.dist.len() < m {
        scr.dist.resize(m, [0.0; 2]);
    }
    let dist_inv = &mut scr.dist[..m];
    for (t, di) in touching.iter().zip(dist_inv.iter_mut()) {
        let dist = (t.d.x * t.d.x + t.d.y * t.d.y).sqrt();
        *di = [dist, 1.0 / dist];
    }
    let dist_inv = &scr.dist[..m];
    // 3. forces, in pair order
    for a in c.acc.iter_mut() {
        *a = Acc::default();
    }
    let exports = &mut scr.exports;
    exports.resize_with(c.chunks, Vec::new);
    for e in exports.iter_mut() {
        e.clear();
    }
    if COMMIT {
        scr.epoch = scr.epoch.wrapping_add(1).max(1);
        if scr.seen.len() < np {
            scr.seen.resize(np, 0);
        }
    }
    let epoch = scr.epoch;
    let seen = &mut scr.seen[..if COMMIT { np } else { 0 }];
    let mut maxd = 0.0f64;
    for (t, &[dist, inv]) in touching.iter().zip(dist_inv) {
        let (k, i, j) = (t.k as usize, t.i as usize, t.j as usize);
        let ri = radius[i];
        let rj = radius[j];
        let (dx, dz) = (t.d.x, t.d.y);
        let (nx, nz) = (dx * inv, dz * inv);
        let overlap = ri + rj - dist;
        // lever arms to the contact point in the middle of the overlap (l_i + l_j = dist):
        // torques then conserve angular momentum exactly
        let li = ri - 0.5 * overlap;
        let lj = rj - 0.5 * overlap;
        let vi = vel[i];
        let vj = vel[j];
        let (vrx, vrz) = (vj.x - vi.x, vj.y - vi.y);
        let vn = vrx * nx + vrz * nz;
        let vt = (vrx * nz - vrz * nx) - (spin[i] * li + spin[j] * lj);
        let mut h = hist[k];
        let (fnm, ft) = model.force(&pair[k], overlap, vn, vt, &mut h, dt);
        if COMMIT {
            hist[k] = h;
            seen[k] = epoch;
            // episode diagnostics: approach speed at first touch, then the peak overlap
            // (a touching pair's peak is never 0, even where the overlap rounds to 0: after a
            // rebuild an open episode is recognised by peak > 0)
            let (pk, ov) = (peak[k], (overlap as f32).max(f32::MIN_POSITIVE));
            // (a branch: first touches are rare, so it is predicted, and no store otherwise)
            if pk == 0.0 {
                approach[k] = -vn as f32;
            }
            peak[k] = if ov > pk { ov } else { pk };
        }
        // force on i: ft t − fn n with t = (n_z, −n_x); j gets the opposite
        let f = DVec2::new(ft * nz - fnm * nx, -ft * nx - fnm * nz);
        let ai = &mut c.acc[i - base];
        ai.f += f;
        ai.tq += li * ft;
        let local_j = j.wrapping_sub(base);
        if local_j < span {
            let aj = &mut c.acc[local_j];
            aj.f -= f;
            aj.tq += lj * ft;
        } else {
            exports[(j / c.chunk).min(c.chunks - 1)].push(Export {
                target: j as u32,
                f: -f,
                tq: lj * ft,
            });
        }
        maxd = if overlap > maxd { overlap } else { maxd };
    }
    if COMMIT {
        // pairs that touched at the last commit and no longer do: reset their histories and
        // record their episodes (after a rebuild the last touching set is the pairs with an
        // open episode, peak > 0)
        let prev = scr
            .prev
            .take()
            .unwrap_or_else(|| (0..np as u32).filter(|&k| peak[k as usize] > 0.0).collect());
        // (a pair of `prev` that touched in this pass was stamped with this epoch)
        for &k in &prev {
            if seen[k as usize] == epoch {
                continue;
            }
            let ku = k as usize;
            hist[ku] = M::History::default();
            scr.ended.push(Episode {
                peak: peak[ku] as f64,
                approach: approach[ku] as f64,
                glued: cur.inv_mass[c.pi[ku] as usize] == 0.0
                    || cur.inv_mass[packed_index(jp[ku])] == 0.0,
            });
            peak[ku] = 0.0;
            approach[ku] = 0.0;
        }
        // the new touching set, in the old one's buffer
        let mut next = prev;
        next.clear();
        next.extend(touching.iter().map(|t| t.k));
        scr.prev = Some(next);
    }
    PassResult {
        max_overlap: maxd,
        contacts: m,
        ..PassResult::EMPTY
    }
}
