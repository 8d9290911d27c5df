//! The fluid part of a simulation: its column, drag law and exchange buffers, and the
//! exchange step that couples it to the grains.

use saltus_dem_core::{DVec2, Grains};
use saltus_drag_laws::{DragLaw, Fluid};
use saltus_fluid_rans::{Column, Exchange, MIN_FLUID_FRACTION, MomentumForm, TurbulenceClosure};

use crate::CouplingError;
use crate::forces::{ExchangeBuffers, VelocityTable, project_exchange};
use crate::scene::Coupling;
use crate::window::FluidSums;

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
    pub(super) fn exchange_step(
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
    pub(super) fn accumulate(&self, sums: &mut FluidSums, u_old: Option<&[f64]>, interval: f64) {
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
