//! Verlet neighbour list with a skin, built from a cell list, periodic in x.
//!
//! Each pair (i, j), i < j, within r_i + r_j + skin is stored once, sorted by (i, j), with
//! the x-shift (0 or ±L) that makes x_j + shift − x_i the minimum image at build time
//! (pairs of two glued grains are left out); a pair with a grain faster than
//! [`ALLOWANCE_FAST`] is listed up to [`FAST_REACH`] farther, 2 [`FAST_REACH`] if both are
//! fast, while the fast grains are at most [`FAST_SHARE_MAX`] of the mobile ones
//! (`fast_pairs`, [`wide_lists`]). Positions are wrapped into [0, L) only at
//! builds, so the shifts stay valid until the next build, which happens as soon as any
//! grain has moved more than its allowance (`allowances`).
//!
//! Everything here is deterministic: pair order depends only on positions, never on thread
//! timing, so forces summed in pair order are bitwise reproducible.

use glam::DVec2;
use rayon::prelude::*;

use crate::Grains;
use crate::contact::ContactModel;

/// Grains per parallel task when building lists.
const BUILD_CHUNK: usize = 1024;

/// The neighbour list with per-pair model constants and contact history.
#[derive(Debug, Clone)]
pub struct NeighborList<M: ContactModel> {
    /// First grain of each pair.
    pub pi: Vec<u32>,
    /// Second grain of each pair (pi < pj).
    pub pj: Vec<u32>,
    /// Periodic image of each pair: x_j + shift·L − x_i is the minimum image (shift ∈ {−1, 0, 1}).
    pub shift: Vec<i8>,
    /// Pair constants of the contact model.
    pub pair: Vec<M::Pair>,
    /// Contact history.
    pub hist: Vec<M::History>,
    /// Peak overlap of each pair's current contact episode (0 when not in contact):
    /// diagnostics, carried like the history.
    pub peak: Vec<f32>,
    /// Normal approach speed at the first touch of each pair's current episode.
    pub approach: Vec<f32>,
    /// The second grain with its shift packed into one word (derived in [`finalize`]):
    /// bits 0–29 the index, bits 30–31 the shift code (0: none, 1: +L, 2: −L). The kernels
    /// stream 4 bytes per pair instead of 9.
    pub jp: Vec<u32>,
    /// Per pair: the square of the sum of the two radii, (r_i + r_j)² (derived in
    /// [`finalize`]): the sweep's touch test reads it in pair order instead of the two radii
    /// at random.
    pub rsum2: Vec<f64>,
    /// CSR over the first grain: pairs of grain i as first are `first[i]..first[i+1]`.
    pub first: Vec<u32>,
    /// Per grain (in the order of the build): the square of how far it may move from its
    /// position at the build before the list must be rebuilt (see `allowances` in this module).
    pub allow2: Vec<f64>,
    /// Number of builds so far.
    pub builds: u64,
}

impl<M: ContactModel> Default for NeighborList<M> {
    fn default() -> Self {
        Self {
            pi: Vec::new(),
            pj: Vec::new(),
            shift: Vec::new(),
            pair: Vec::new(),
            hist: Vec::new(),
            peak: Vec::new(),
            approach: Vec::new(),
            jp: Vec::new(),
            rsum2: Vec::new(),
            first: vec![0],
            allow2: Vec::new(),
            builds: 0,
        }
    }
}

impl<M: ContactModel> NeighborList<M> {
    /// Number of pairs.
    pub fn len(&self) -> usize {
        self.pj.len()
    }
    /// No pairs.
    pub fn is_empty(&self) -> bool {
        self.pj.is_empty()
    }
}

/// Geometry needed to build lists.
#[derive(Debug, Clone, Copy)]
pub struct ListGeometry {
    /// Periodic length in x.
    pub length: f64,
    /// Verlet skin.
    pub skin: f64,
    /// Largest radius.
    pub max_radius: f64,
}

/// Largest number of grains the packed pair format holds (2³⁰).
pub const MAX_GRAINS: usize = 1 << 30;

/// Packs a second grain and its shift (see [`NeighborList::jp`]).
#[inline]
pub fn pack_j(j: u32, shift: i8) -> u32 {
    let code = match shift {
        1 => 1u32,
        -1 => 2,
        _ => 0,
    };
    j | (code << 30)
}

/// The index of a packed second grain.
#[inline(always)]
pub fn packed_index(p: u32) -> usize {
    (p & (MAX_GRAINS as u32 - 1)) as usize
}

/// The shift code of a packed second grain (index into [0, L, −L]).
#[inline(always)]
pub fn packed_shift(p: u32) -> usize {
    (p >> 30) as usize
}

/// Wraps x into [0, L).
#[inline]
pub fn wrap_x(x: f64, length: f64) -> f64 {
    let w = x.rem_euclid(length);
    if w >= length { 0.0 } else { w }
}

/// The offset from `a` to the minimum image of `b` in x, and that image's shift: b.x +
/// shift·L − a.x with shift ∈ {−1, 0, 1} (−1 beyond +L/2, +1 below −L/2). The one rule of
/// the list's images: [`build`]'s skin test, `fast_pairs`' wider test and `allowances`'
/// gaps all take it from here, so that they decide on the same bits (no pair is listed by
/// both tests, and every stored shift is the one the allowances assumed). `build`'s
/// candidate loop, the hot one, runs the same operations as before the helper (in
/// `allowances` the offset now takes a conversion and a product where it took a branch: the
/// same bits, as the gap reads only |d|).
#[inline(always)]
fn min_image(a: DVec2, b: DVec2, length: f64) -> (DVec2, i8) {
    let half = 0.5 * length;
    let mut d = b - a;
    let shift: i8 = if d.x > half {
        -1
    } else if d.x < -half {
        1
    } else {
        0
    };
    d.x += shift as f64 * length;
    (d, shift)
}

/// A cell list over the current positions.
struct Cells {
    ncx: usize,
    ncz: usize,
    z0: f64,
    size_x: f64,
    size_z: f64,
    start: Vec<u32>,
    items: Vec<u32>,
}

impl Cells {
    fn build(pos: &[DVec2], geo: &ListGeometry) -> Cells {
        let reach = 2.0 * geo.max_radius + geo.skin;
        let ncx = ((geo.length / reach).floor() as usize).max(1);
        let size_x = geo.length / ncx as f64;
        let (zmin, zmax) = pos
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                (a.min(p.y), b.max(p.y))
            });
        let (zmin, zmax) = if pos.is_empty() {
            (0.0, 1.0)
        } else {
            (zmin, zmax)
        };
        let size_z = reach;
        let ncz = (((zmax - zmin) / size_z).floor() as usize + 1).max(1);
        let mut counts = vec![0u32; ncx * ncz + 1];
        let cell_of = |p: &DVec2| -> usize {
            let cx = ((p.x / size_x) as usize).min(ncx - 1);
            let cz = (((p.y - zmin) / size_z) as usize).min(ncz - 1);
            cx * ncz + cz
        };
        for p in pos {
            counts[cell_of(p) + 1] += 1;
        }
        for c in 1..counts.len() {
            counts[c] += counts[c - 1];
        }
        let mut fill = counts.clone();
        let mut items = vec![0u32; pos.len()];
        for (i, p) in pos.iter().enumerate() {
            let c = cell_of(p);
            items[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        Cells {
            ncx,
            ncz,
            z0: zmin,
            size_x,
            size_z,
            start: counts,
            items,
        }
    }

    #[inline]
    fn coords(&self, p: DVec2) -> (usize, usize) {
        (
            ((p.x / self.size_x) as usize).min(self.ncx - 1),
            (((p.y - self.z0) / self.size_z) as usize).min(self.ncz - 1),
        )
    }
}

/// Spatial order of the grains: by x cell, then z cell, then current index. Returns the
/// permutation `order` (new index k holds old index `order[k]`).
pub fn spatial_order(pos: &[DVec2], geo: &ListGeometry) -> Vec<usize> {
    let cells = Cells::build(pos, geo);
    let mut keyed: Vec<(usize, usize)> = pos
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let (cx, cz) = cells.coords(*p);
            (cx * cells.ncz + cz, i)
        })
        .collect();
    keyed.sort_unstable();
    keyed.into_iter().map(|(_, i)| i).collect()
}

/// Builds the list for the current (wrapped) positions, carrying over the history of pairs
/// that existed in `old` (given in the same index space).
pub fn build<M: ContactModel>(
    model: &M,
    grains: &Grains,
    geo: &ListGeometry,
    old: Option<&NeighborList<M>>,
) -> NeighborList<M> {
    let n = grains.len();
    let cells = Cells::build(&grains.pos, geo);
    let cut_extra = geo.skin;
    let length = geo.length;
    let ncx = cells.ncx;
    // x-cell offsets of the stencil, deduplicated for tiny domains (ncx < 3)
    let mut dxs: Vec<isize> = vec![-1, 0, 1];
    if ncx < 3 {
        dxs = (0..ncx as isize).collect();
    }
    let (pos, radius, inv_mass) = (&grains.pos[..n], &grains.radius[..n], &grains.inv_mass[..n]);
    // the pairs of a fast grain beyond the skin (see `FAST_REACH`), sorted by (i, j)
    let fast2 = ALLOWANCE_FAST * ALLOWANCE_FAST;
    let fast: Vec<bool> = grains.vel[..n]
        .iter()
        .map(|v| v.length_squared() > fast2)
        .collect();
    let extra = if wide_lists(&fast, n - grains.glued_count()) {
        fast_pairs(grains, &fast, &cells, geo)
    } else {
        Vec::new()
    };
    let chunks: Vec<Vec<(u32, u32, i8)>> = (0..n)
        .into_par_iter()
        .chunks(BUILD_CHUNK)
        .map(|idx| {
            let mut out: Vec<(u32, u32, i8)> = Vec::with_capacity(idx.len() * 4);
            // the candidates of one grain, the kept ones compacted to the front
            let mut row: Vec<(u32, i8)> = Vec::with_capacity(64);
            // this chunk's fast pairs (its grains are ascending and contiguous)
            let mut e =
                extra.partition_point(|p| (p.0 as usize) < idx.first().copied().unwrap_or(0));
            for i in idx {
                let pi = pos[i];
                let ri = radius[i];
                let glued_i = inv_mass[i] == 0.0;
                let (cx, cz) = cells.coords(pi);
                // the three z cells around cz of one x column are adjacent in `items`
                // (cell index cx·ncz + cz): one contiguous run of candidates per column
                let (z_lo, z_hi) = (cz.saturating_sub(1), (cz + 1).min(cells.ncz - 1));
                let mut m = 0usize;
                for &dx in &dxs {
                    let cxx = if ncx < 3 {
                        dx as usize
                    } else {
                        (cx as isize + dx).rem_euclid(ncx as isize) as usize
                    };
                    let a = cells.start[cxx * cells.ncz + z_lo] as usize;
                    let b = cells.start[cxx * cells.ncz + z_hi + 1] as usize;
                    let cand = &cells.items[a..b];
                    if row.len() < m + cand.len() {
                        row.resize(m + cand.len(), (0, 0));
                    }
                    // the reach test keeps about half the candidates in no predictable
                    // pattern, so it is branch-free: every candidate is written and the kept
                    // ones advance the count. (j ≤ i is a branch: a spatially sorted bed
                    // gives it long runs, and skipping those halves the work.)
                    let slots = &mut row[m..m + cand.len()];
                    let mut kept = 0usize;
                    for (k, &j) in cand.iter().enumerate() {
                        let ju = j as usize;
                        if ju <= i {
                            continue;
                        }
                        let (d, shift) = min_image(pi, pos[ju], length);
                        let reach = ri + radius[ju] + cut_extra;
                        let keep = !(glued_i & (inv_mass[ju] == 0.0))
                            & (d.length_squared() < reach * reach);
                        slots[kept.min(k)] = (j, shift);
                        kept += keep as usize;
                    }
                    m += kept;
                }
                while e < extra.len() && extra[e].0 as usize == i {
                    if row.len() <= m {
                        row.resize(m + 1, (0, 0));
                    }
                    row[m] = (extra[e].1, extra[e].2);
                    m += 1;
                    e += 1;
                }
                let row = &mut row[..m];
                row.sort_unstable_by_key(|a| a.0);
                out.extend(row.iter().map(|&(j, s)| (i as u32, j, s)));
            }
            out
        })
        .collect();
    let total: usize = chunks.iter().map(Vec::len).sum();
    let mut list = NeighborList::<M> {
        pi: Vec::with_capacity(total),
        pj: Vec::with_capacity(total),
        shift: Vec::with_capacity(total),
        pair: Vec::with_capacity(total),
        hist: Vec::with_capacity(total),
        peak: Vec::with_capacity(total),
        approach: Vec::with_capacity(total),
        jp: Vec::new(),
        rsum2: Vec::new(),
        first: vec![0; n + 1],
        allow2: Vec::new(),
        builds: old.map_or(0, |o| o.builds) + 1,
    };
    for c in chunks {
        for (i, j, s) in c {
            list.pi.push(i);
            list.pj.push(j);
            list.shift.push(s);
        }
    }
    // history and episode diagnostics: merge-join with the old list (both sorted by (i, j))
    list.hist = vec![M::History::default(); total];
    list.peak = vec![0.0; total];
    list.approach = vec![0.0; total];
    if let Some(o) = old {
        let mut a = 0usize;
        for k in 0..total {
            let key = (list.pi[k], list.pj[k]);
            while a < o.len() && (o.pi[a], o.pj[a]) < key {
                a += 1;
            }
            if a < o.len() && (o.pi[a], o.pj[a]) == key {
                list.hist[k] = o.hist[a];
                list.peak[k] = o.peak[a];
                list.approach[k] = o.approach[a];
            }
        }
    }
    finalize(&mut list, model, grains);
    list.allow2 = allowances(&list, grains, &fast, &cells, geo);
    list
}

/// The pairs of the fast grains (`fast`: faster than [`ALLOWANCE_FAST`] at the build) beyond
/// the skin: every (i, j), i < j, with i or j fast, that the skin leaves out (gap ≥ skin) but
/// whose gap is below skin + e_i + e_j, with e = [`FAST_REACH`] for a fast grain and 0
/// otherwise; minimum image in x, as in [`build`], with the same expressions so that no
/// pair is both (the skin's test and this one are decided on the same bits). Sorted by (i, j).
fn fast_pairs(
    grains: &Grains,
    fast: &[bool],
    cells: &Cells,
    geo: &ListGeometry,
) -> Vec<(u32, u32, i8)> {
    let n = grains.len();
    let (pos, radius, inv_mass) = (&grains.pos[..n], &grains.radius[..n], &grains.inv_mass[..n]);
    let length = geo.length;
    // cell rings that hold every grain within the widest reach, 2 r_max + skin + 2 e
    let widest = 2.0 * geo.max_radius + geo.skin + 2.0 * FAST_REACH;
    let rings = (widest / cells.size_x.min(cells.size_z)).ceil() as isize;
    let ncx = cells.ncx as isize;
    let columns: Vec<isize> = if 2 * rings + 1 >= ncx {
        (0..ncx).collect()
    } else {
        (-rings..=rings).collect()
    };
    let fast_grains: Vec<usize> = (0..n).filter(|&i| fast[i]).collect();
    let mut out: Vec<(u32, u32, i8)> = fast_grains
        .par_iter()
        .flat_map_iter(|&f| {
            let (cx, cz) = cells.coords(pos[f]);
            let z_lo = (cz as isize - rings).max(0) as usize;
            let z_hi = (cz + rings as usize).min(cells.ncz - 1);
            let mut found = Vec::new();
            for &dx in &columns {
                // every column once: all of them in a narrow domain, else the 2 rings + 1
                // around cx
                let cxx = if 2 * rings + 1 >= ncx {
                    dx as usize
                } else {
                    (cx as isize + dx).rem_euclid(ncx) as usize
                };
                let a = cells.start[cxx * cells.ncz + z_lo] as usize;
                let b = cells.start[cxx * cells.ncz + z_hi + 1] as usize;
                for &g in &cells.items[a..b] {
                    let g = g as usize;
                    // a pair of two fast grains is found from its first grain
                    if g == f || (fast[g] && g < f) {
                        continue;
                    }
                    let (lo, hi) = if f < g { (f, g) } else { (g, f) };
                    // `build`'s expressions, on the pair's first grain
                    let (d, shift) = min_image(pos[lo], pos[hi], length);
                    let reach = radius[lo] + radius[hi] + geo.skin;
                    let d2 = d.length_squared();
                    let glued = (inv_mass[lo] == 0.0) & (inv_mass[hi] == 0.0);
                    if glued || d2 < reach * reach {
                        continue;
                    }
                    let e = if fast[g] {
                        2.0 * FAST_REACH
                    } else {
                        FAST_REACH
                    };
                    let wide = reach + e;
                    if d2 < wide * wide {
                        found.push((lo as u32, hi as u32, shift));
                    }
                }
            }
            found
        })
        .collect();
    out.sort_unstable_by_key(|p| (p.0, p.1));
    out
}

/// Whether the fast grains (`fast`; glued grains, at rest, are never fast) get their wider
/// pairs at this build: only while they are at most [`FAST_SHARE_MAX`] of the `mobile`
/// grains.
pub fn wide_lists(fast: &[bool], mobile: usize) -> bool {
    let nf = fast.iter().filter(|&&f| f).count();
    nf as f64 <= FAST_SHARE_MAX * mobile as f64
}

/// The largest share of fast grains (faster than [`ALLOWANCE_FAST`]) among the mobile ones
/// at a build for which they are given [`FAST_REACH`]'s wider pairs. A cost setting, not
/// physics. The wider pairs pay where fast grains are few and each forces rebuilds
/// (saltation). Where many are fast, every step pays for their extra pairs. Measured at
/// builds: the paper-scale scene at δ = 5 % d in saltation 0.5–1.2 % fast (extra pairs
/// 0.35 % of the list); the default scene (Θ = 0.05) median 5 %, 90th percentile 8 %,
/// largest 21 %; a settling bed up to 85 % (extra pairs up to 88 % of the list); the
/// criterion benches' bed 88 %, where the wider pairs made the contact-force pass 2.6–3.1×
/// and a build 2.7–4.8× as costly (docs/performance.md).
pub const FAST_SHARE_MAX: f64 = 0.1;

/// How far beyond the skin (d) a grain faster than [`ALLOWANCE_FAST`] at a build is listed
/// with its neighbours: a pair with a fast grain is listed up to a gap of skin + FAST_REACH
/// (skin + 2 FAST_REACH if both are fast). A cost setting, not physics (the list holds every
/// pair within the skin whatever its value; the contacts found are the same): it widens the
/// gaps a fast grain's allowance is taken from (`allowances`): against a slow grain with a
/// pair, from ≥ skin to ≥ skin + FAST_REACH (in a narrow domain a listed pair's other image
/// can be nearer). The fast grains are few in saltation (those in flight and the impacting
/// and ejected ones); where many grains are fast (a dense collisional layer, a settling
/// bed) the list would grow by their extra pairs, several per fast grain, so above
/// [`FAST_SHARE_MAX`] of the mobile grains no grain gets them ([`wide_lists`]).
pub const FAST_REACH: f64 = 0.8;

/// How far each grain may move before the list must be rebuilt.
///
/// Every pair left out of the list had a gap (distance minus radii) of at least the skin at
/// the build (pairs of two glued grains aside: those never move). The list stays valid while
/// every grain keeps its displacement d_i ≤ a_i, if a_i + a_j ≤ gap_ij for every pair
/// (i, j) left out: two such grains can then touch only after d_i + d_j ≥ gap_ij.
///
/// The grains fall in two classes at the build. A grain with a pair (any listed pair, a fast
/// grain's extra ones of [`fast_pairs`] included) and slower than [`ALLOWANCE_FAST`] (the
/// bed) gets a = b = skin/2: pairs of two such grains are safe, their gap being at least 2b
/// (the skin's test lists every closer pair). Every other grain (a saltating grain in
/// flight, a fast grain in or near a contact) gets an allowance that keeps safe every pair
/// it is left out of:
/// a_i = min over those j of (gap_ij − b) for j of the first class (whose allowance is b)
/// and gap_ij/2 for j of the second (each of the two takes at most half). A pair in the list
/// is tested by the kernels through its stored image only, so for it the other periodic
/// image counts as a pair left out (it matters only in narrow domains: that image is at
/// least L/2 away, so at the smallest length allowed, 3(2r_max + skin), its gap is at least
/// r_max + 1.5 skin ≥ 2b). The
/// grains j are searched over a few cells around i (at most [`ALLOWANCE_RINGS`] rings); one
/// not seen is farther than the searched distance s ≥ 2b, so s/2 bounds it (s/2 ≤ s − b).
/// Every term is then at least b (every gap of a pair left out is at least 2b), except
/// against a glued grain for a glued one, which never moves: the result is floored at b.
///
/// What triggers the rebuilds in saltation (the paper-scale scene at k = 4.28·10⁴,
/// `saltus bench coupled`, every trigger of 1 227 rebuilds logged): three quarters were
/// grains with a pair moving at 7–24 √(g̃d) at the bed surface, each exhausting b = 0.1 d in
/// a dozen steps, though its nearest grain outside the list was often much farther; the
/// rest were grains in flight, which with half the gap to any grain (the rule before) forced
/// a rebuild at every halving of their gap while descending onto the bed. With this rule,
/// 32 rebuilds per 1 000 steps remained (from 59), nearly all from fast grains at the bed
/// surface whose nearest grain outside the list was just beyond the skin; listing a fast
/// grain's neighbours up to [`FAST_REACH`] farther (`fast_pairs`) left 10.
fn allowances<M: ContactModel>(
    list: &NeighborList<M>,
    grains: &Grains,
    fast: &[bool],
    cells: &Cells,
    geo: &ListGeometry,
) -> Vec<f64> {
    let n = grains.len();
    let base = 0.5 * geo.skin;
    let mut paired = vec![false; n];
    for (&i, &j) in list.pi.iter().zip(&list.pj) {
        paired[i as usize] = true;
        paired[j as usize] = true;
    }
    // the first class: allowance b (`fast`: `build`'s classification, the one that decided
    // the wider pairs, where they were given)
    let slow: Vec<bool> = (0..n).map(|i| paired[i] && !fast[i]).collect();
    // (i, j) in the list (each pair is listed once, under its smaller index, in increasing
    // order of the larger: `build`)
    let listed = |i: usize, j: usize| -> bool {
        let (lo, hi) = if i < j { (i, j) } else { (j, i) };
        let row = &list.pj[list.first[lo] as usize..list.first[lo + 1] as usize];
        row.binary_search(&(hi as u32)).is_ok()
    };
    (0..n)
        .map(|i| {
            if slow[i] {
                return base * base;
            }
            let pi = grains.pos[i];
            let ri = grains.radius[i];
            let (cx, cz) = cells.coords(pi);
            // the tightest bound from the grains seen so far, and from those not yet seen
            let mut a = f64::INFINITY;
            let mut unseen = 0.0f64;
            for ring in 1..=ALLOWANCE_RINGS as isize {
                // cells at Chebyshev distance `ring` in (x, z)
                for dx in -ring..=ring {
                    for dz in -ring..=ring {
                        if dx.abs() != ring && dz.abs() != ring && ring > 1 {
                            continue;
                        }
                        let czz = cz as isize + dz;
                        if czz < 0 || czz >= cells.ncz as isize {
                            continue;
                        }
                        let cxx = (cx as isize + dx).rem_euclid(cells.ncx as isize) as usize;
                        let c = cxx * cells.ncz + czz as usize;
                        for &j in &cells.items[cells.start[c] as usize..cells.start[c + 1] as usize]
                        {
                            let j = j as usize;
                            if j == i {
                                continue;
                            }
                            let (mut d, _) = min_image(pi, grains.pos[j], geo.length);
                            // a listed pair: its other image (the stored one, the minimum
                            // image, is the kernels')
                            if paired[i] && paired[j] && listed(i, j) {
                                d.x -= geo.length.copysign(d.x);
                            }
                            let gap = d.length() - ri - grains.radius[j];
                            let bound = if slow[j] { gap - base } else { 0.5 * gap };
                            a = a.min(bound);
                        }
                    }
                }
                // every grain within `ring` cell sizes of this one has been seen
                let searched = ring as f64 * cells.size_x.min(cells.size_z) - ri - geo.max_radius;
                // (searched ≥ 2b: a cell is at least 2r_max + skin wide)
                unseen = 0.5 * searched;
                if a <= unseen || (2 * ring + 1) as usize >= cells.ncx.max(cells.ncz) {
                    break;
                }
            }
            let a = a.min(unseen).max(base);
            a * a
        })
        .collect()
}

/// Speed (√(g̃d)) above which a grain with a pair gets its allowance from its neighbours
/// instead of b = skin/2 (`allowances`). A cost setting, not physics (any value keeps the
/// list valid): a grain that stays below it uses up b in at least b/(ALLOWANCE_FAST·dt)
/// steps (over 250 at the paper scale's dt); the triggering grains in saltation move at
/// 7–24.
pub const ALLOWANCE_FAST: f64 = 1.0;

/// Cell rings searched around a grain that takes its allowance from its neighbours.
pub const ALLOWANCE_RINGS: usize = 6;

/// Computes the derived parts of a list from its pairs: the packed second grains (`jp`), the
/// pair constants of the model, the squared radius sums (`rsum2`) and the CSR offsets over
/// first grains. Deterministic, so a list restored from a checkpoint
/// (pairs, shifts, histories) is identical to the one saved.
pub fn finalize<M: ContactModel>(list: &mut NeighborList<M>, model: &M, grains: &Grains) {
    let n = grains.len();
    list.peak.resize(list.pi.len(), 0.0);
    list.approach.resize(list.pi.len(), 0.0);
    list.jp = list
        .pj
        .iter()
        .zip(&list.shift)
        .map(|(&j, &s)| pack_j(j, s))
        .collect();
    list.pair = list
        .pi
        .par_iter()
        .zip(list.pj.par_iter())
        .map(|(&i, &j)| model.pair(&grains.body(i as usize), &grains.body(j as usize)))
        .collect();
    list.rsum2 = list
        .pi
        .iter()
        .zip(&list.pj)
        .map(|(&i, &j)| {
            let rsum = grains.radius[i as usize] + grains.radius[j as usize];
            rsum * rsum
        })
        .collect();
    list.first = vec![0; n + 1];
    for &i in &list.pi {
        list.first[i as usize + 1] += 1;
    }
    for g in 0..n {
        list.first[g + 1] += list.first[g];
    }
}

/// Re-expresses a list's histories in a new index space after a permutation
/// (`new_of_old[i]` is the new index of old grain i), sorted by (i, j), so it can serve as
/// the `old` argument of [`build`]. Pair constants and CSR are not carried.
pub fn remap_history<M: ContactModel>(
    old: &NeighborList<M>,
    new_of_old: &[usize],
) -> NeighborList<M> {
    let mut rows: Vec<(u32, u32, M::History, f32, f32)> = (0..old.len())
        .filter(|&k| old.hist[k] != M::History::default() || old.peak[k] != 0.0)
        .map(|k| {
            let a = new_of_old[old.pi[k] as usize] as u32;
            let b = new_of_old[old.pj[k] as usize] as u32;
            (
                a.min(b),
                a.max(b),
                old.hist[k],
                old.peak[k],
                old.approach[k],
            )
        })
        .collect();
    rows.sort_unstable_by_key(|r| (r.0, r.1));
    NeighborList::<M> {
        pi: rows.iter().map(|r| r.0).collect(),
        pj: rows.iter().map(|r| r.1).collect(),
        hist: rows.iter().map(|r| r.2).collect(),
        peak: rows.iter().map(|r| r.3).collect(),
        approach: rows.iter().map(|r| r.4).collect(),
        builds: old.builds,
        ..Default::default()
    }
}
