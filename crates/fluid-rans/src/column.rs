//! The 1D horizontally averaged momentum balance and its implicit solver.

use serde::{Deserialize, Serialize};

use crate::{FluidError, Grid, TurbulenceClosure};

/// Which form of the horizontally averaged momentum equation to solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum MomentumForm {
    /// ρf(1−φ) ∂u/∂t = ∂τ_f/∂z − F_x (default). Its steady state is exactly
    /// τ_f(z) + τ_g(z) = τ with τ_g(z) = ∫_z^H F_x dz′, the seed's stress partition.
    #[default]
    Conservative,
    /// ρf ∂u/∂t = ∂τ_f/∂z − F_x/(1−φ): the form of Durán et al. (2012) as reimplemented by
    /// Campmans & Wijnberg (physics.md §2.2). Identical above the bed (φ → 0); inside the
    /// bed its grain-borne stress is ∫F_x/(1−φ).
    DuranS1,
}

/// Fluid constants of the column (saltus internal units: ρf = 1/s, ν = √s/Ga).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ColumnParams {
    /// Fluid density ρf.
    pub rho_f: f64,
    /// Kinematic viscosity ν.
    pub nu: f64,
    /// Form of the momentum equation.
    pub form: MomentumForm,
}

/// Momentum exchange with a dispersed phase, per cell.
///
/// The source in cell i is −F_i − β_i (u_i^{new} − u_i^{old}) per unit total volume: F_i is
/// the drag the grains received (so the fluid gets exactly −F_i), and β_i ≥ 0 = ∂F_i/∂u_i is
/// the linearised drag coefficient that makes the exchange implicit (unconditionally
/// stable). The β-term vanishes in a steady state, so steady balances are exact.
#[derive(Debug, Clone, Copy)]
pub struct Exchange<'a> {
    /// Solid volume fraction φ per cell (0 ≤ φ < 1).
    pub phi: &'a [f64],
    /// Drag force on grains per unit total volume, F_i (momentum source −F_i for the fluid).
    pub force: &'a [f64],
    /// Implicit coefficient β_i ≥ 0.
    pub beta: &'a [f64],
}

/// Report of [`Column::solve_steady`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SteadyReport {
    /// Pseudo-time iterations used.
    pub iterations: usize,
    /// Largest relative velocity change in the last iteration.
    pub residual: f64,
}

/// Smallest fluid fraction 1−φ used when dividing by it (close packing is ~0.36).
pub const MIN_FLUID_FRACTION: f64 = 0.2;

/// A 1D fluid column driven by a shear stress at its top, with u = 0 at the bottom wall.
///
/// Unknowns are cell-centred velocities. The time step is backward Euler with the mixing
/// length frozen at the old velocity and the turbulent stress ρf l²|u′|u′ Newton-linearised
/// about the old shear rate (effective diffusivity ν + 2l²|u′| ≥ ν), so every step is one
/// diagonally dominant tridiagonal solve: stable for any dt and any β ≥ 0.
#[derive(Debug, Clone)]
pub struct Column<C: TurbulenceClosure> {
    closure: C,
    grid: Grid,
    params: ColumnParams,
    u: Vec<f64>,
    l: Vec<f64>,
    zeros: Vec<f64>,
    // scratch
    lower: Vec<f64>,
    diag: Vec<f64>,
    upper: Vec<f64>,
    rhs: Vec<f64>,
}

impl<C: TurbulenceClosure> Column<C> {
    /// A column at rest.
    pub fn new(closure: C, grid: Grid, params: ColumnParams) -> Result<Self, FluidError> {
        let bad = |field, value, allowed| {
            Err(FluidError::Invalid {
                field,
                value,
                allowed,
            })
        };
        if !(params.rho_f.is_finite() && params.rho_f > 0.0) {
            return bad("rho_f", params.rho_f, "must be a finite number > 0");
        }
        if !(params.nu.is_finite() && params.nu > 0.0) {
            return bad("nu", params.nu, "must be a finite number > 0");
        }
        let n = grid.len();
        Ok(Self {
            closure,
            grid,
            params,
            u: vec![0.0; n],
            l: vec![0.0; n + 1],
            zeros: vec![0.0; n],
            lower: vec![0.0; n],
            diag: vec![0.0; n],
            upper: vec![0.0; n],
            rhs: vec![0.0; n],
        })
    }

    /// The grid.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }
    /// The fluid constants.
    pub fn params(&self) -> &ColumnParams {
        &self.params
    }
    /// The closure.
    pub fn closure(&self) -> &C {
        &self.closure
    }
    /// Cell-centred velocity.
    pub fn velocity(&self) -> &[f64] {
        &self.u
    }
    /// Mixing length at the faces, as of the last step.
    pub fn mixing_length(&self) -> &[f64] {
        &self.l
    }
    /// Replaces the velocity profile (e.g. from a checkpoint).
    pub fn set_velocity(&mut self, u: &[f64]) -> Result<(), FluidError> {
        if u.len() != self.u.len() {
            return Err(FluidError::Invalid {
                field: "velocity",
                value: u.len() as f64,
                allowed: "length must equal the number of cells",
            });
        }
        self.u.copy_from_slice(u);
        self.update_mixing_length(None);
        Ok(())
    }
    /// Replaces the mixing length at the faces as of the last step (from a checkpoint, so
    /// that a restored column reports what the saved one did; every step recomputes it).
    pub fn set_mixing_length(&mut self, l: &[f64]) -> Result<(), FluidError> {
        if l.len() != self.l.len() {
            return Err(FluidError::Invalid {
                field: "mixing_length",
                value: l.len() as f64,
                allowed: "length must equal the number of faces",
            });
        }
        self.l.copy_from_slice(l);
        Ok(())
    }
    /// Velocity at height z (linear between centres, 0 at the wall).
    #[inline]
    pub fn velocity_at(&self, z: f64) -> f64 {
        self.grid.interpolate(&self.u, z)
    }

    fn update_mixing_length(&mut self, phi: Option<&[f64]>) {
        let phi = phi.unwrap_or(&self.zeros);
        self.closure
            .mixing_length(&self.grid, &self.u, phi, self.params.nu, &mut self.l);
    }

    /// Shear rate at each face (n + 1; the top face copies the one below).
    pub fn shear_rate(&self) -> Vec<f64> {
        let n = self.u.len();
        let h = self.grid.spacing();
        let mut g = vec![0.0; n + 1];
        g[0] = self.u[0] / h[0];
        for i in 1..n {
            g[i] = (self.u[i] - self.u[i - 1]) / h[i];
        }
        g[n] = g[n - 1];
        g
    }

    /// Fluid shear stress τ_f = ρf (ν + l²|u′|) u′ at the faces below the top (n values,
    /// face 0 = wall); the top face carries the imposed stress.
    pub fn fluid_stress(&self) -> Vec<f64> {
        let g = self.shear_rate();
        let n = self.u.len();
        (0..n)
            .map(|i| {
                self.params.rho_f * (self.params.nu + self.l[i] * self.l[i] * g[i].abs()) * g[i]
            })
            .collect()
    }

    /// One implicit step of length `dt` (any value > 0; `f64::INFINITY` gives one Newton
    /// iteration of the steady problem) with shear stress `tau_top` at the top face.
    pub fn advance(
        &mut self,
        dt: f64,
        tau_top: f64,
        exchange: Option<&Exchange<'_>>,
    ) -> Result<(), FluidError> {
        let n = self.u.len();
        if let Some(x) = exchange
            && (x.phi.len() != n || x.force.len() != n || x.beta.len() != n)
        {
            return Err(FluidError::Invalid {
                field: "exchange",
                value: x.phi.len() as f64,
                allowed: "phi, force and beta must have one entry per cell",
            });
        }
        if !(dt > 0.0) || !tau_top.is_finite() {
            return Err(FluidError::Invalid {
                field: if dt > 0.0 { "tau_top" } else { "dt" },
                value: if dt > 0.0 { tau_top } else { dt },
                allowed: "dt must be > 0 and tau_top finite",
            });
        }
        self.update_mixing_length(exchange.map(|x| x.phi));
        let rho = self.params.rho_f;
        let nu = self.params.nu;
        let dz = self.grid.widths();
        let h = self.grid.spacing();
        let inv_dt = if dt.is_finite() { 1.0 / dt } else { 0.0 };
        // Face coefficients: tau_i ≈ D_i (u_i − u_{i−1})/h_i + E_i.
        let g = self.shear_rate();
        let face = |i: usize| {
            let l2g = self.l[i] * self.l[i] * g[i].abs();
            (rho * (nu + 2.0 * l2g) / h[i], -rho * l2g * g[i])
        };
        let (mut d_lo, mut e_lo) = face(0);
        for i in 0..n {
            let (d_hi, e_hi) = if i + 1 < n {
                face(i + 1)
            } else {
                (0.0, tau_top)
            };
            let (eps, f, b) = match exchange {
                Some(x) => (
                    (1.0 - x.phi[i]).max(MIN_FLUID_FRACTION),
                    x.force[i],
                    x.beta[i],
                ),
                None => (1.0, 0.0, 0.0),
            };
            let (mass, src_scale) = match self.params.form {
                MomentumForm::Conservative => (rho * eps * dz[i], dz[i]),
                MomentumForm::DuranS1 => (rho * dz[i], dz[i] / eps),
            };
            self.lower[i] = if i > 0 { -d_lo } else { 0.0 };
            self.upper[i] = -d_hi;
            self.diag[i] = mass * inv_dt + d_hi + d_lo + src_scale * b;
            self.rhs[i] = mass * inv_dt * self.u[i] + e_hi - e_lo - src_scale * (f - b * self.u[i]);
            d_lo = d_hi;
            e_lo = e_hi;
        }
        thomas(&self.lower, &mut self.diag, &self.upper, &mut self.rhs);
        if let Some(i) = self.rhs.iter().position(|v| !v.is_finite()) {
            return Err(FluidError::NonFinite {
                cell: i,
                z: self.grid.centres()[i],
            });
        }
        self.u.copy_from_slice(&self.rhs);
        Ok(())
    }

    /// Drives the column to its steady state by implicit pseudo-time steps of growing length
    /// (the last ones are Newton iterations, dt = ∞), until the largest relative velocity
    /// change is below `tol`.
    pub fn solve_steady(
        &mut self,
        tau_top: f64,
        exchange: Option<&Exchange<'_>>,
        tol: f64,
        max_iterations: usize,
    ) -> Result<SteadyReport, FluidError> {
        // Pseudo-time steps grow from the viscous time of the first cell to the viscous time
        // of the whole column, then become Newton iterations (dt = ∞).
        let h0 = self.grid.spacing()[0];
        let mut dt = h0 * h0 / self.params.nu;
        let t_max = self.grid.height().powi(2) / self.params.nu;
        let mut prev = self.u.clone();
        let mut residual = f64::INFINITY;
        for it in 1..=max_iterations {
            let newton = dt > t_max;
            self.advance(if newton { f64::INFINITY } else { dt }, tau_top, exchange)?;
            let umax = self
                .u
                .iter()
                .fold(0.0f64, |a, &b| a.max(b.abs()))
                .max(1e-300);
            residual = self
                .u
                .iter()
                .zip(&prev)
                .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()))
                / umax;
            if residual < tol && newton {
                self.update_mixing_length(exchange.map(|x| x.phi));
                return Ok(SteadyReport {
                    iterations: it,
                    residual,
                });
            }
            prev.copy_from_slice(&self.u);
            dt *= 2.0;
        }
        Err(FluidError::NotConverged {
            iterations: max_iterations,
            residual,
        })
    }
}

/// Thomas algorithm for a diagonally dominant tridiagonal system; the solution replaces
/// `rhs`, `diag` is overwritten.
pub(crate) fn thomas(lower: &[f64], diag: &mut [f64], upper: &[f64], rhs: &mut [f64]) {
    let n = diag.len();
    for i in 1..n {
        let w = lower[i] / diag[i - 1];
        diag[i] -= w * upper[i - 1];
        rhs[i] -= w * rhs[i - 1];
    }
    rhs[n - 1] /= diag[n - 1];
    for i in (0..n - 1).rev() {
        rhs[i] = (rhs[i] - upper[i] * rhs[i + 1]) / diag[i];
    }
}
