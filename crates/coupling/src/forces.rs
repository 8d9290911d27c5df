//! Fluid forces on grains and the grain → fluid momentum exchange.

use saltus_dem_core::{
    DVec2, ExternalForce, FLOW_BLOCK, Flow, FlowLanes, FlowOut, GrainRef, Grains,
};
use saltus_drag_laws::integrate::{BLOCK, LaneOut, LaneRefs, drag_steps_fast_dispatch};
use saltus_drag_laws::{DragLaw, Fluid, Grain, GrainConstants, drag_step_in_profile};
use saltus_fluid_rans::Grid;

/// Out-of-plane depth W of the quasi-2D slab used for concentrations and stresses: one
/// median diameter, the same in the fluid exchange and in the statistics, so that the
/// steady momentum balance τ_f + τ_g = τ closes between them.
pub const SLAB_DEPTH: f64 = 1.0;

/// The fluid velocity at the grains, tabulated once per fluid update: piecewise linear
/// between the cell centres (u = 0 at the wall, constant above the last centre), with each
/// interval's slope precomputed and a uniform bucket index to find the interval without a
/// search or a division. It reproduces [`Grid::interpolate`] to round-off.
#[derive(Debug, Clone, Default)]
pub struct VelocityTable {
    /// Interval start heights: 0, then the cell centres.
    z: Vec<f64>,
    /// Per interval: its start height, the velocity there and its slope, side by side (one
    /// bounds check and one cache line per look-up instead of three).
    rows: Vec<[f64; 3]>,
    /// First interval of each bucket.
    bucket: Vec<u32>,
    inv_bucket: f64,
    top: f64,
    u_top: f64,
    /// 1/dz of the uniform cells.
    inv_dz: f64,
    /// Below this height the interval is found directly: index ⌊z/dz + ½⌋ (the centres of
    /// the uniform cells are at (k + ½)dz), no search and no data-dependent branch.
    fast_top: f64,
}

/// At most this many buckets (the bucket width is the smallest cell unless the column is
/// taller than this many of them).
const MAX_BUCKETS: usize = 1 << 14;

impl VelocityTable {
    /// Builds the table for velocity `u` at the centres of `grid`.
    pub fn new(grid: &Grid, u: &[f64]) -> Self {
        let mut t = Self::default();
        t.update(grid, u);
        t
    }

    /// Rebuilds the table in place for a new velocity profile (no allocation after the first).
    pub fn update(&mut self, grid: &Grid, u: &[f64]) {
        let c = grid.centres();
        let n = c.len();
        self.z.clear();
        self.rows.clear();
        self.z.push(0.0);
        self.z.extend_from_slice(c);
        for k in 0..n {
            // velocity at the interval's start and end: 0 at z = 0, then the centres'
            let (u0, u1) = (if k == 0 { 0.0 } else { u[k - 1] }, u[k]);
            let (z0, z1) = (self.z[k], self.z[k + 1]);
            self.rows.push([z0, u0, (u1 - u0) / (z1 - z0)]);
        }
        self.top = c[n - 1];
        self.u_top = u[n - 1];
        let (dz, nu) = grid.uniform();
        self.inv_dz = 1.0 / dz;
        // the last uniform centre (at most the top centre)
        self.fast_top = if nu > 0 { c[nu.min(n) - 1] } else { 0.0 };
        if self.bucket.is_empty() || self.inv_bucket == 0.0 {
            let min_w = grid.widths().iter().copied().fold(f64::INFINITY, f64::min);
            let nb = ((self.top / min_w).ceil() as usize + 1).clamp(1, MAX_BUCKETS);
            self.inv_bucket = nb as f64 / self.top;
            self.bucket = (0..=nb)
                .map(|b| {
                    let zb = b as f64 / self.inv_bucket;
                    (self.z.partition_point(|&z| z <= zb).saturating_sub(1)).min(n - 1) as u32
                })
                .collect();
        }
    }

    /// The velocity at height `z`.
    #[inline(always)]
    pub fn at(&self, z: f64) -> f64 {
        if z < self.fast_top {
            // uniform cells: the interval directly (z ≤ 0 maps to interval 0 at z = 0, u = 0)
            let zc = if z > 0.0 { z } else { 0.0 };
            // (clamped: z a few ulps below the last uniform centre can round one past it;
            // through u32, whose saturating cast takes half the instructions of usize's and
            // gives the same index after the clamp: a table has fewer than 2³² intervals)
            let k = (((zc * self.inv_dz + 0.5) as u32) as usize).min(self.rows.len() - 1);
            let [zk, uk, slope] = self.rows[k];
            return uk + slope * (zc - zk);
        }
        self.at_above(z)
    }

    /// The velocity above the uniform cells (a bucket index and a short search).
    #[inline(never)]
    fn at_above(&self, z: f64) -> f64 {
        if z >= self.top {
            return self.u_top;
        }
        let b = ((z * self.inv_bucket) as usize).min(self.bucket.len() - 1);
        let mut k = self.bucket[b] as usize;
        while z >= self.z[k + 1] {
            k += 1;
        }
        let [zk, uk, slope] = self.rows[k];
        uk + slope * (z - zk)
    }
}

/// Gravity with buoyancy plus drag from the fluid velocity at the grain, integrated together
/// with the grain's other forces over each step (`saltus_drag_laws::integrate`): exact for
/// Stokes drag and for a held grain at any dt/τ_p, otherwise accurate to the path taken (see
/// that module's documentation for the measured errors). Grain density 1, body acceleration
/// (0, −1) (internal units: g̃ = 1). The fluid velocity is taken at the grain's predicted
/// mid-step height z + v_z dt/2 and held over the step (second order for a grain crossing a
/// shear flow); when the step is stiff (dt/τ_p ≳ 10⁻³) the adaptive path follows the grain
/// through the profile. The per-grain drag constants are in
/// [`saltus_dem_core::Grains::ext`].
pub struct FluidForce<'a, D: DragLaw> {
    /// The drag law.
    pub law: &'a D,
    /// The fluid velocity.
    pub table: &'a VelocityTable,
}

impl<D: DragLaw> ExternalForce for FluidForce<'_, D> {
    const DRAG: bool = true;
    const RECORD: bool = true;

    #[inline]
    fn body_acceleration(&self) -> DVec2 {
        DVec2::new(0.0, -1.0)
    }

    #[inline(always)]
    fn flow(&self, g: GrainRef, a: DVec2, dt: f64) -> Flow {
        let z0 = g.pos.y;
        let u_mid = self.table.at(z0 + 0.5 * dt * g.vel.y);
        let s = drag_step_in_profile(
            self.law,
            &GrainConstants(g.ext),
            g.vel,
            a,
            dt,
            u_mid,
            |zeta| self.table.at(z0 + zeta),
        );
        Flow {
            dv: s.dv,
            dv_mean: s.dv_mean,
        }
    }

    /// The block in lanes ([`drag_steps_fast_dispatch`]: AVX2 where the CPU has it): the
    /// fluid velocities looked up per grain, then the fast path of all lanes at once, reading
    /// the grain pass's columns and writing `out`'s in place; a mobile grain whose step is stiff
    /// (x ≥ `FAST_PATH_X`) is redone by [`FluidForce::flow`]. Bitwise what `flow` gives for
    /// finite results. Glued lanes run through the kernel too (cheaper than compacting the
    /// block; their results are not read).
    // inlined into the grain pass, which is compiled for AVX2 where the CPU has it
    #[inline(always)]
    fn flow_lanes(&self, g: &FlowLanes, n: usize, dt: f64, out: &mut FlowOut) {
        let n = n.min(BLOCK);
        let mut u_mid = [0.0; BLOCK];
        for k in 0..n {
            u_mid[k] = self.table.at(g.z[k] + 0.5 * dt * g.vz[k]);
        }
        let mut fast = [false; BLOCK];
        // the grain pass's columns and the results' columns, borrowed (no copy)
        let lanes = LaneRefs {
            vx: &g.vx,
            vz: &g.vz,
            ax: &g.ax,
            az: &g.az,
            u_mid: &u_mid,
            c: &g.ext,
        };
        let steps = LaneOut {
            dv_x: &mut out.dv_x,
            dv_z: &mut out.dv_z,
            mean_x: &mut out.mean_x,
            mean_z: &mut out.mean_z,
            fast: &mut fast,
        };
        drag_steps_fast_dispatch(self.law, lanes, n, dt, steps);
        // the mobile lanes off the fast path (none in saltation): one test per block, not a
        // branch per lane (glued lanes, interleaved, made that one mispredict)
        let slow = g.mobile[..n]
            .iter()
            .zip(&fast[..n])
            .fold(false, |s, (&m, &f)| s | (m & !f));
        if slow {
            for k in 0..n {
                if g.mobile[k] & !fast[k] {
                    out.set(k, self.flow(g.grain(k), g.a_other(k), dt));
                }
            }
        }
    }
}

// the grain pass's blocks fill the kernel's lanes one to one
const _: () = assert!(BLOCK == FLOW_BLOCK);

/// The drag acceleration of a grain at this instant: A(u(z) − v) with the fluid velocity of
/// `table` at the grain's centre (for statistics: the seed's a, the acceleration by non-contact
/// forces, is gravity with buoyancy plus this).
#[inline]
pub fn drag_acceleration<D: DragLaw>(
    law: &D,
    table: &VelocityTable,
    ext: &[f64; 4],
    pos: DVec2,
    vel: DVec2,
) -> DVec2 {
    let y = DVec2::new(table.at(pos.y) - vel.x, -vel.y);
    y * law.rates(y.length(), &GrainConstants(*ext)).phi
}

/// The per-grain drag constants of `law` for a grain of radius `r` (density 1) in `fluid`, as
/// stored in [`saltus_dem_core::Grains::ext`].
pub fn drag_constants<D: DragLaw>(law: &D, fluid: Fluid, r: f64) -> [f64; 4] {
    law.grain_constants(
        fluid,
        Grain {
            diameter: 2.0 * r,
            density: 1.0,
        },
    )
    .0
}

/// Volume of the part of a sphere of radius `r` below height `x` relative to its centre,
/// up to a constant: π(R²x − x³/3) with x clipped to [−R, R] (the volume between two
/// heights is the difference of two of these).
#[inline(always)]
fn cap_volume(r: f64, x: f64) -> f64 {
    let x = x.clamp(-r, r);
    std::f64::consts::PI * (r * r * x - x * x * x / 3.0)
}

/// Per-cell exchange buffers, reused between fluid updates.
#[derive(Debug, Clone, Default)]
pub struct ExchangeBuffers {
    /// Solid volume fraction φ.
    pub phi: Vec<f64>,
    /// Drag force on grains per unit volume F_x (the fluid gets −F_x).
    pub force: Vec<f64>,
    /// Implicit exchange coefficient β = ∂F_x/∂u.
    pub beta: Vec<f64>,
}

impl ExchangeBuffers {
    /// Zeroed buffers for `n` cells.
    pub fn new(n: usize) -> Self {
        Self {
            phi: vec![0.0; n],
            force: vec![0.0; n],
            beta: vec![0.0; n],
        }
    }
}

/// Grains per parallel task of the projection; chunk sums are added in chunk order, so the
/// result does not depend on the thread count.
const PROJECT_CHUNK: usize = 1024;

/// Projects grain volumes, the drag force they received over the last fluid interval of
/// duration `interval` and its sensitivity onto the fluid cells, using exact sphere-slice
/// volumes (a grain's force is spread over the cells it overlaps in proportion to volume).
///
/// * Mobile grains: F_p = m Δv_drag/T from the accumulated drag velocity change (exactly
///   what the grains received); β_p = m (1 − e^{−T/τ_p})/T with τ_p = m/f′(|u_r|), the
///   exact sensitivity of the interval-averaged force for linear drag (→ f′ for slow
///   response, → m/T when the grain follows the fluid within the interval).
/// * Glued grains: they never move and feel the drag f(u(z)) of the current fluid, β = f′.
///
/// Parallel over fixed chunks of grains with per-chunk cell sums added in chunk order:
/// deterministic for any thread count.
pub fn project_exchange<D: DragLaw>(
    grains: &Grains,
    dv_accum: &[DVec2],
    law: &D,
    fluid: Fluid,
    u: &[f64],
    grid: &Grid,
    interval: f64,
    length: f64,
    out: &mut ExchangeBuffers,
) {
    use rayon::prelude::*;
    let n = grid.len();
    let widths = grid.widths();
    let area = length * SLAB_DEPTH;
    let ng = grains.len();
    // 1/(cell volume) per cell, once per update
    let inv_vol: Vec<f64> = widths.iter().map(|w| 1.0 / (area * w)).collect();
    let chunk_sums = |chunk: usize| {
        let grains_in = chunk * PROJECT_CHUNK..((chunk + 1) * PROJECT_CHUNK).min(ng);
        pulp::Arch::new().dispatch(ProjectChunk {
            grains,
            dv_accum,
            law,
            fluid,
            u,
            grid,
            interval,
            inv_vol: &inv_vol,
            range: grains_in,
        })
    };
    // chunk sums in chunk order (any thread count); the simulation calls this on the run's
    // own pool (`Dem::install`), so a one-thread run stays on its one thread
    let partial: Vec<[Vec<f64>; 3]> = (0..ng.div_ceil(PROJECT_CHUNK))
        .into_par_iter()
        .map(chunk_sums)
        .collect();
    out.phi.iter_mut().for_each(|v| *v = 0.0);
    out.force.iter_mut().for_each(|v| *v = 0.0);
    out.beta.iter_mut().for_each(|v| *v = 0.0);
    for [phi, force, beta] in &partial {
        for c in 0..n {
            out.phi[c] += phi[c];
            out.force[c] += force[c];
            out.beta[c] += beta[c];
        }
    }
}

/// Grain `i`'s drag force on the fluid's cells and its exchange coefficient β, [F_x, β], as
/// [`project_exchange`] describes them (mobile grains: from the accumulated drag impulse;
/// glued grains: from the current fluid).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn grain_exchange<D: DragLaw>(
    grains: &Grains,
    dv_accum: &[DVec2],
    law: &D,
    fluid: Fluid,
    u: &[f64],
    grid: &Grid,
    interval: f64,
    i: usize,
) -> [f64; 2] {
    let r = grains.radius[i];
    let z = grains.pos[i].y;
    let m = grains.mass[i];
    let d = 2.0 * r;
    let uf = grid.interpolate(u, z);
    if grains.inv_mass[i] > 0.0 {
        let fx = m * dv_accum[i].x / interval;
        let v = grains.vel[i];
        let w = DVec2::new(uf - v.x, -v.y).length();
        let fprime = law.force_derivative(w, fluid, d);
        let b = if fprime > 0.0 {
            m * (-(-interval * fprime / m).exp_m1()) / interval
        } else {
            0.0
        };
        [fx, b]
    } else {
        let w = uf.abs();
        [
            law.force_magnitude(w, fluid, d) * uf.signum(),
            law.force_derivative(w, fluid, d),
        ]
    }
}

/// One chunk of [`project_exchange`]'s grains: their per-cell sums [φ, F_x, β], in grain
/// order. Compiled for AVX2 where the CPU has it (`pulp`), in two loops over the grains: the
/// grains' forces and exchange coefficients first (independent chains of divisions, square
/// roots and an exponential, overlapped across grains there), then each grain's cells, with
/// its cap volumes (one division each, ~20 faces per grain at dz = 0.05 d) in a loop of
/// their own, four lanes to a vector division, and the sums over zipped slices. Against the
/// one loop of scalar code before, 0.83× the time (`cargo bench --bench exchange_kernels`,
/// side by side: docs/performance.md). The same operations in the same order in every
/// build and no fused multiply-adds: the same bits
/// (`projection_is_bitwise_the_one_loop_reference_on_every_instruction_set`).
struct ProjectChunk<'a, D: DragLaw> {
    grains: &'a Grains,
    dv_accum: &'a [DVec2],
    law: &'a D,
    fluid: Fluid,
    u: &'a [f64],
    grid: &'a Grid,
    interval: f64,
    inv_vol: &'a [f64],
    range: std::ops::Range<usize>,
}

impl<D: DragLaw> pulp::WithSimd for ProjectChunk<'_, D> {
    type Output = [Vec<f64>; 3];
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> [Vec<f64>; 3] {
        let ProjectChunk {
            grains,
            dv_accum,
            law,
            fluid,
            u,
            grid,
            interval,
            inv_vol,
            range,
        } = self;
        let n = grid.len();
        let faces = grid.faces();
        let mut phi = vec![0.0; n];
        let mut force = vec![0.0; n];
        let mut beta = vec![0.0; n];
        // 1. per grain, its force and exchange coefficient, in a loop of its own: each is a
        // chain of divisions, square roots and an exponential, and next to the grain's
        // loop over its ~20 cells the core could not run the next grain's chain meanwhile
        let exchange: Vec<[f64; 2]> = range
            .clone()
            .map(|i| grain_exchange(grains, dv_accum, law, fluid, u, grid, interval, i))
            .collect();
        // 2. per grain, its share of each cell it overlaps, summed in grain order
        // (the cap volumes below the faces of one grain's cells)
        let mut ups: Vec<f64> = Vec::new();
        for (i, &[fx, b]) in range.zip(&exchange) {
            let r = grains.radius[i];
            let z = grains.pos[i].y;
            let vp = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
            let inv_vp = 1.0 / vp;
            // (lo ≤ hi: `cell_of` is monotonic and at most the last cell)
            let lo = grid.cell_of(z - r);
            let hi = grid.cell_of(z + r).min(n - 1);
            // the slice volumes as differences of the cap volume F(face) below each face
            // (each face evaluated once)
            let below0 = cap_volume(r, faces[lo] - z);
            ups.clear();
            ups.resize(hi + 1 - lo, 0.0);
            for (up, &f) in ups.iter_mut().zip(&faces[lo + 1..=hi + 1]) {
                *up = cap_volume(r, f - z);
            }
            // the force is spread over the part of the grain inside the column (a grain
            // cut by the floor gives all of it to the cells it overlaps: the fluid gets
            // exactly minus what the grain received)
            let inside = ups[hi - lo] - below0;
            let inv_in = if inside > 0.0 { 1.0 / inside } else { inv_vp };
            let mut below = below0;
            // the cells lo..=hi as zipped slices (no bounds checks, no inclusive range)
            let cells = lo..hi + 1;
            let sums = phi[cells.clone()]
                .iter_mut()
                .zip(&mut force[cells.clone()])
                .zip(&mut beta[cells.clone()])
                .zip(&inv_vol[cells])
                .zip(&ups);
            for ((((ph, fc), bt), &iv), &up) in sums {
                let v = up - below;
                below = up;
                if v <= 0.0 {
                    continue;
                }
                *ph += v * iv;
                let w = v * inv_in * iv;
                *fc += fx * w;
                *bt += b * w;
            }
        }
        [phi, force, beta]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use saltus_drag_laws::Spherical;
    use saltus_fluid_rans::GridSpec;

    /// A column with uniform cells to z = 5 and stretched cells to z = 12.
    fn test_grid() -> Grid {
        GridSpec {
            dz: 0.05,
            uniform_height: 5.0,
            stretch: 1.1,
            height: 12.0,
        }
        .build()
        .unwrap()
    }

    fn block_matches_single<D: DragLaw>(
        law: &D,
        cases: &[(f64, f64, f64, f64, f64, f64, f64)],
        dt: f64,
    ) {
        let grid = test_grid();
        let u: Vec<f64> = grid.centres().iter().map(|z| 3.0 * z.ln_1p()).collect();
        let table = VelocityTable::new(&grid, &u);
        let fluid = Fluid {
            density: 1.0 / 2000.0,
            viscosity: 2000f64.sqrt() / 10.0,
        };
        let force = FluidForce { law, table: &table };
        let grains: Vec<GrainRef> = cases
            .iter()
            .enumerate()
            .map(|(k, &(z, vx, vz, d, ..))| GrainRef {
                index: k,
                pos: DVec2::new(0.0, z),
                vel: DVec2::new(vx, vz),
                radius: 0.5 * d,
                ext: drag_constants(law, fluid, 0.5 * d),
            })
            .collect();
        let acc: Vec<DVec2> = cases.iter().map(|c| DVec2::new(c.4, c.5)).collect();
        // some lanes glued (their results are not read), in blocks as the grain pass makes them
        let mobile: Vec<bool> = cases.iter().map(|c| c.6 < 0.9).collect();
        let mut out = vec![Flow::default(); grains.len()];
        for lo in (0..grains.len()).step_by(FLOW_BLOCK) {
            let m = FLOW_BLOCK.min(grains.len() - lo);
            let mut lanes = FlowLanes {
                first: lo,
                ..Default::default()
            };
            for k in 0..m {
                lanes.set(k, grains[lo + k], acc[lo + k], mobile[lo + k]);
            }
            let mut flows = FlowOut::default();
            force.flow_lanes(&lanes, m, dt, &mut flows);
            for k in 0..m {
                out[lo + k] = flows.get(k);
            }
        }
        for k in (0..grains.len()).filter(|&k| mobile[k]) {
            let one = force.flow(grains[k], acc[k], dt);
            let bits = |f: &Flow| [f.dv.x, f.dv.y, f.dv_mean.x, f.dv_mean.y].map(f64::to_bits);
            assert_eq!(
                bits(&out[k]),
                bits(&one),
                "grain {k} of {}: {:?}",
                grains.len(),
                cases[k]
            );
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        /// The block evaluation in lanes returns bitwise what the per-grain `flow` returns,
        /// for every law, block length (across the lane width), height (inside the uniform
        /// cells, in the stretched part, above the top), velocity (at rest relative to the
        /// fluid included) and step (fast path and stiff adaptive path mixed in one block),
        /// every mobile lane compared, with glued lanes interleaved as the grain pass hands
        /// them over (their lanes are not read, so not compared).
        #[test]
        fn flow_lanes_is_bitwise_flow(
            cases in proptest::collection::vec(
                (-0.5f64..13.0, -5.0f64..15.0, -5.0f64..5.0, 0.8f64..1.2, -400.0f64..400.0, -400.0f64..400.0, 0.0f64..1.0),
                1..80,
            ),
            dt_exp in -6.0f64..0.0,
        ) {
            let dt = 10f64.powf(dt_exp);
            // some grains exactly at rest relative to the fluid (w² = 0)
            let cases: Vec<_> = cases.iter().map(|&c| if c.6 < 0.1 { (0.0, 0.0, 0.0, c.3, c.4, c.5, c.6) } else { c }).collect();
            block_matches_single(&Spherical::default(), &cases, dt);
            block_matches_single(&Spherical { re_c: 6.0, cd_inf: 0.0 }, &cases, dt);
            block_matches_single(&saltus_drag_laws::StokesOnly::default(), &cases, dt);
            block_matches_single(
                &saltus_drag_laws::RarefiedKnudsen { knudsen: Some(0.3), median_diameter: 1.0, cd_inf: 0.5 },
                &cases,
                dt,
            );
        }
    }

    /// The projection hands the fluid exactly what the grains received: Σ_c F_c V_c T equals
    /// Σ_p m_p Δv_p over the mobile grains (to round-off), for grains anywhere in the column,
    /// across cell faces, in the stretched part of the grid, cut by the floor, and reaching
    /// above the top. This is the exchange itself; the raw balance τ_f + τ_g = τ checks the
    /// time averages built on it.
    #[test]
    fn projection_gives_the_fluid_exactly_the_grains_momentum() {
        let grid = test_grid();
        let top = grid.height();
        let mut g = Grains::default();
        let mut dv = Vec::new();
        // heights: cut by the floor, inside the uniform part, on a face, in the stretched
        // part, sticking out of the top
        for (k, &z) in [0.2, 1.37, 2.5, 4.98, 7.3, top - 0.1].iter().enumerate() {
            let d = 0.8 + 0.07 * k as f64;
            g.push(
                k as u32,
                DVec2::new(k as f64, z),
                DVec2::new(0.3, -0.1),
                0.0,
                d,
                false,
            );
            dv.push(DVec2::new(1e-3 * (k as f64 + 1.0), 2e-4));
        }
        let u: Vec<f64> = grid.centres().iter().map(|z| 0.5 * z).collect();
        let law = Spherical::default();
        let fluid = Fluid {
            density: 1.0 / 2000.0,
            viscosity: 2000f64.sqrt() / 10.0,
        };
        let (interval, length) = (0.01, 40.0);
        let mut out = ExchangeBuffers::new(grid.len());
        project_exchange(&g, &dv, &law, fluid, &u, &grid, interval, length, &mut out);
        let area = length * SLAB_DEPTH;
        let fluid_gets: f64 = -(0..grid.len())
            .map(|c| out.force[c] * area * grid.widths()[c] * interval)
            .sum::<f64>();
        let grains_got: f64 = (0..g.len()).map(|i| g.mass[i] * dv[i].x).sum();
        assert!(
            (fluid_gets + grains_got).abs() <= 1e-13 * grains_got.abs(),
            "fluid gets {fluid_gets:e}, grains got {grains_got:e}"
        );
    }

    /// The projection's chunk as one scalar loop over the grains, each grain's cap volumes
    /// computed inside its cell loop: the loops before the kernel was split and compiled for
    /// AVX2 (0a54966, edd0437), kept as the reference the kernel must match bit for bit (the
    /// per-grain force and coefficient, unchanged by that split, come from the same
    /// `grain_exchange`).
    #[allow(clippy::too_many_arguments)]
    fn one_loop_reference<D: DragLaw>(
        grains: &Grains,
        dv_accum: &[DVec2],
        law: &D,
        fluid: Fluid,
        u: &[f64],
        grid: &Grid,
        interval: f64,
        inv_vol: &[f64],
    ) -> [Vec<f64>; 3] {
        let n = grid.len();
        let faces = grid.faces();
        let mut phi = vec![0.0; n];
        let mut force = vec![0.0; n];
        let mut beta = vec![0.0; n];
        for i in 0..grains.len() {
            let r = grains.radius[i];
            let z = grains.pos[i].y;
            let vp = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
            let inv_vp = 1.0 / vp;
            let [fx, b] = grain_exchange(grains, dv_accum, law, fluid, u, grid, interval, i);
            let lo = grid.cell_of(z - r);
            let hi = grid.cell_of(z + r).min(n - 1);
            let mut below = cap_volume(r, faces[lo] - z);
            let inside = cap_volume(r, faces[hi + 1] - z) - below;
            let inv_in = if inside > 0.0 { 1.0 / inside } else { inv_vp };
            for c in lo..=hi {
                let up = cap_volume(r, faces[c + 1] - z);
                let v = up - below;
                below = up;
                if v <= 0.0 {
                    continue;
                }
                phi[c] += v * inv_vol[c];
                let w = v * inv_in * inv_vol[c];
                force[c] += fx * w;
                beta[c] += b * w;
            }
        }
        [phi, force, beta]
    }

    /// The projection's chunk gives bitwise the one-loop reference's sums, in the baseline
    /// build, in the one chosen at run time (AVX2 where the CPU has it) and with AVX2 forced
    /// where available: the same operations in the same order, exactly rounded in any
    /// register width. (The reference calls the same helpers, `cap_volume`, the grid's and
    /// the law's methods: what it checks is the kernel's loops and their order.)
    #[test]
    fn projection_is_bitwise_the_one_loop_reference_on_every_instruction_set() {
        let grid = test_grid();
        let top = grid.height();
        let mut g = Grains::default();
        let mut dv = Vec::new();
        // mobile and glued grains across faces and in the stretched part, several per cell
        // (the sums' order matters), then a mobile grain cut by the floor, one partly and
        // one wholly above the top (none of it inside: the grain's whole volume divides)
        let heights = (0..40)
            .map(|k| 0.13 + 0.31 * k as f64)
            .chain([0.2, top - 0.1, top + 2.0]);
        for (k, z) in heights.enumerate() {
            let d = 0.8 + 0.01 * k as f64;
            g.push(
                k as u32,
                DVec2::new(k as f64, z),
                DVec2::new(0.3 - 0.02 * k as f64, -0.1),
                0.0,
                d,
                k < 40 && k % 5 == 0,
            );
            dv.push(DVec2::new(1e-3 * (k as f64 + 1.0), 2e-4));
        }
        let u: Vec<f64> = grid.centres().iter().map(|z| 0.5 * z).collect();
        let law = Spherical::default();
        let fluid = Fluid {
            density: 1.0 / 2000.0,
            viscosity: 2000f64.sqrt() / 10.0,
        };
        let inv_vol: Vec<f64> = grid.widths().iter().map(|w| 1.0 / (40.0 * w)).collect();
        let op = || ProjectChunk {
            grains: &g,
            dv_accum: &dv,
            law: &law,
            fluid,
            u: &u,
            grid: &grid,
            interval: 0.01,
            inv_vol: &inv_vol,
            range: 0..g.len(),
        };
        let bits = |s: &[Vec<f64>; 3]| -> Vec<u64> {
            s.iter()
                .flat_map(|c| c.iter().map(|v| v.to_bits()))
                .collect()
        };
        let reference = one_loop_reference(&g, &dv, &law, fluid, &u, &grid, 0.01, &inv_vol);
        // every column reached
        for (name, col) in ["phi", "force", "beta"].iter().zip(&reference) {
            assert!(col.iter().any(|&v| v != 0.0), "{name}: no cell reached");
        }
        let reference = bits(&reference);
        assert_eq!(
            bits(&pulp::Simd::vectorize(pulp::Scalar::new(), op())),
            reference,
            "baseline build"
        );
        assert_eq!(
            bits(&pulp::Arch::new().dispatch(op())),
            reference,
            "dispatched build"
        );
        #[cfg(target_arch = "x86_64")]
        match pulp::x86::V3::try_new() {
            Some(v3) => assert_eq!(
                bits(&pulp::Simd::vectorize(v3, op())),
                reference,
                "AVX2 build"
            ),
            None => eprintln!("no AVX2 on this CPU: the AVX2 build was not compared"),
        }
    }
}
