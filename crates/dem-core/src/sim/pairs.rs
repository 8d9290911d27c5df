//! The pair kernel: contact forces of the neighbour-list pairs of one chunk of grains.

use glam::DVec2;

use super::PassResult;
use super::stats::Episode;
use crate::contact::ContactModel;

/// Per-grain contact-force accumulator: force and torque.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Acc {
    pub f: DVec2,
    pub tq: f64,
}

/// Reusable buffers of one pair chunk.
#[derive(Debug, Clone, Default)]
pub(crate) struct ChunkScratch<H> {
    touching: Vec<u32>,
    hist: Vec<H>,
    /// Contributions to grains of other chunks, in pair order.
    pub exports: Vec<Export>,
    /// Contact episodes that ended in this pass.
    pub ended: Vec<Episode>,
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

/// The pairs of one grain chunk (first grains in [base, base + acc.len())).
pub(crate) struct PairChunk<'a, M: ContactModel> {
    pub base: usize,
    pub pi: &'a [u32],
    pub pj: &'a [u32],
    pub shift: &'a [i8],
    pub pair: &'a [M::Pair],
    pub hist: &'a mut [M::History],
    /// Peak overlap of the pair's current contact episode (0: not in contact).
    pub peak: &'a mut [f64],
    /// Normal approach speed at the first touch of the current episode.
    pub approach: &'a mut [f64],
    pub acc: &'a mut [Acc],
    pub length: f64,
}

/// Pair forces of one chunk, summed into the chunk's accumulators; contributions to grains
/// of other chunks are exported. Returns (max overlap, contacts) and the exports.
///
/// Three flat sweeps: find the touching pairs (about half of the list with a 0.2 d skin, in
/// no predictable pattern; pairs whose contact ended are recorded as episodes), compute their
/// forces, then reset the histories of the others. Summation order is the pair order:
/// deterministic for a fixed chunk size. `COMMIT` (the end of a step) commits histories and
/// episode diagnostics; without it (a force evaluation only) nothing but the accumulators is
/// written.
#[inline(never)]
pub(crate) fn pair_chunk<M: ContactModel, const COMMIT: bool>(
    model: &M,
    c: PairChunk<'_, M>,
    cur: &State<'_>,
    dt: f64,
    scr: &mut ChunkScratch<M::History>,
) -> PassResult {
    // All per-grain slices share one length (and all per-pair ones another), so LLVM
    // checks each random index once instead of once per array.
    let ng = cur.pos.len();
    let (pos, vel, spin, radius) = (cur.pos, &cur.vel[..ng], &cur.spin[..ng], &cur.radius[..ng]);
    let np = c.pi.len();
    let (pj, shift, pair) = (&c.pj[..np], &c.shift[..np], &c.pair[..np]);
    let hist: &mut [M::History] = &mut c.hist[..np];
    let (peak, approach) = (&mut c.peak[..np], &mut c.approach[..np]);
    let touching = &mut scr.touching;
    if touching.len() < np + 1 {
        touching.resize(np + 1, 0);
    }
    scr.ended.clear();
    let mut m = 0usize;
    for (k, ((&i, &j), &shift)) in c.pi.iter().zip(pj).zip(shift).enumerate() {
        let (i, j) = (i as usize, j as usize);
        let pi = pos[i];
        let pjv = pos[j];
        let dx = pjv.x - pi.x + shift as f64 * c.length;
        let dz = pjv.y - pi.y;
        let rsum = radius[i] + radius[j];
        let touch = dx * dx + dz * dz < rsum * rsum;
        // branch-free compaction
        touching[m] = k as u32;
        m += touch as usize;
        if COMMIT && !touch && peak[k] > 0.0 {
            // a contact episode ended (rare: a predictable branch)
            scr.ended.push(Episode {
                peak: peak[k],
                approach: approach[k],
                glued: cur.inv_mass[i] == 0.0 || cur.inv_mass[j] == 0.0,
            });
            peak[k] = 0.0;
            approach[k] = 0.0;
        }
    }
    let touching = &touching[..m];
    for a in c.acc.iter_mut() {
        *a = Acc::default();
    }
    let base = c.base;
    let span = c.acc.len();
    let exports = &mut scr.exports;
    exports.clear();
    let scratch = &mut scr.hist;
    if COMMIT && scratch.len() < touching.len() {
        scratch.resize(touching.len(), M::History::default());
    }
    let mut maxd = 0.0f64;
    for (t, &k) in touching.iter().enumerate() {
        let k = k as usize;
        let (i, j) = (c.pi[k] as usize, pj[k] as usize);
        let pi = pos[i];
        let pjv = pos[j];
        let ri = radius[i];
        let rj = radius[j];
        let dx = pjv.x - pi.x + shift[k] as f64 * c.length;
        let dz = pjv.y - pi.y;
        let dist = (dx * dx + dz * dz).sqrt();
        let inv = 1.0 / dist;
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
            scratch[t] = h;
            // episode diagnostics: approach speed at first touch, then the peak overlap
            let first = peak[k] == 0.0;
            approach[k] = if first { -vn } else { approach[k] };
            peak[k] = if overlap > peak[k] { overlap } else { peak[k] };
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
            exports.push(Export {
                target: j as u32,
                f: -f,
                tq: lj * ft,
            });
        }
        maxd = maxd.max(overlap);
    }
    if COMMIT {
        for h in hist.iter_mut() {
            *h = M::History::default();
        }
        for (&k, h) in touching.iter().zip(scratch.iter()) {
            hist[k as usize] = *h;
        }
    }
    PassResult {
        max_overlap: maxd,
        contacts: m,
        ..PassResult::EMPTY
    }
}
