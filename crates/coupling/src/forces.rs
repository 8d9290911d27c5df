//! Fluid forces on grains and the grain → fluid momentum exchange.

use saltus_dem_core::{DVec2, ExternalForce, GrainRef, Grains};
use saltus_drag_laws::{DragLaw, Fluid, Grain};
use saltus_fluid_rans::Grid;

/// Out-of-plane depth W of the quasi-2D slab used for concentrations and stresses: one
/// median diameter, the same in the fluid exchange and in the statistics, so that the
/// steady momentum balance τ_f + τ_g = τ closes between them.
pub const SLAB_DEPTH: f64 = 1.0;

/// Gravity with buoyancy plus drag from the fluid velocity interpolated at the grain,
/// applied with the drag law's unconditionally stable velocity update. Grain density 1,
/// body acceleration (0, −1) (internal units: g̃ = 1).
pub struct FluidForce<'a, D: DragLaw> {
    /// The drag law.
    pub law: &'a D,
    /// Fluid density and viscosity.
    pub fluid: Fluid,
    /// Fluid velocity at the cell centres.
    pub u: &'a [f64],
    /// The fluid grid.
    pub grid: &'a Grid,
}

impl<D: DragLaw> ExternalForce for FluidForce<'_, D> {
    const RELAX: bool = true;
    const RECORD: bool = true;

    #[inline]
    fn body_acceleration(&self) -> DVec2 {
        DVec2::new(0.0, -1.0)
    }

    #[inline]
    fn relax(&self, g: GrainRef, dt: f64) -> DVec2 {
        let uf = self.grid.interpolate(self.u, g.pos.y);
        let ur = glam::DVec2::new(uf - g.vel.x, -g.vel.y);
        let grain = Grain {
            diameter: 2.0 * g.radius,
            density: 1.0,
        };
        let ur1 = self.law.relax(ur, self.fluid, grain, dt);
        DVec2::new(uf - ur1.x, -ur1.y)
    }
}

/// Volume of the part of a sphere of radius `r` centred at `zc` between heights `a` < `b`:
/// π[R²(x₁−x₀) − (x₁³−x₀³)/3] with x clipped to [−R, R].
#[inline]
pub fn slice_volume(r: f64, zc: f64, a: f64, b: f64) -> f64 {
    let x0 = (a - zc).clamp(-r, r);
    let x1 = (b - zc).clamp(-r, r);
    std::f64::consts::PI * (r * r * (x1 - x0) - (x1 * x1 * x1 - x0 * x0 * x0) / 3.0)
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
    let faces = grid.faces();
    let widths = grid.widths();
    let area = length * SLAB_DEPTH;
    let ng = grains.len();
    let partial: Vec<[Vec<f64>; 3]> = (0..ng.div_ceil(PROJECT_CHUNK))
        .into_par_iter()
        .map(|chunk| {
            let mut phi = vec![0.0; n];
            let mut force = vec![0.0; n];
            let mut beta = vec![0.0; n];
            for i in chunk * PROJECT_CHUNK..((chunk + 1) * PROJECT_CHUNK).min(ng) {
                let r = grains.radius[i];
                let z = grains.pos[i].y;
                let m = grains.mass[i];
                let vp = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
                let d = 2.0 * r;
                let uf = grid.interpolate(u, z);
                let (fx, b) = if grains.inv_mass[i] > 0.0 {
                    let fx = m * dv_accum[i].x / interval;
                    let v = grains.vel[i];
                    let w = DVec2::new(uf - v.x, -v.y).length();
                    let fprime = law.force_derivative(w, fluid, d);
                    let b = if fprime > 0.0 {
                        m * (-(-interval * fprime / m).exp_m1()) / interval
                    } else {
                        0.0
                    };
                    (fx, b)
                } else {
                    let w = uf.abs();
                    (
                        law.force_magnitude(w, fluid, d) * uf.signum(),
                        law.force_derivative(w, fluid, d),
                    )
                };
                let lo = grid.cell_of(z - r);
                let hi = grid.cell_of(z + r).min(n - 1);
                for c in lo..=hi {
                    let v = slice_volume(r, z, faces[c], faces[c + 1]);
                    if v <= 0.0 {
                        continue;
                    }
                    let inv_vol = 1.0 / (area * widths[c]);
                    phi[c] += v * inv_vol;
                    let w = v / vp * inv_vol;
                    force[c] += fx * w;
                    beta[c] += b * w;
                }
            }
            [phi, force, beta]
        })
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
