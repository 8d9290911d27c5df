//! The cost of the flow: a coupled scene stepped with its fluid and, from the same state,
//! as a DEM with gravity only (same grains, contacts, contact model and time step), in
//! interleaved rounds. `saltus bench coupled` prints the ratio.

use std::path::Path;
use std::time::Instant;

use saltus_dem_core::{ContactModel, Dem, Gravity};
use saltus_drag_laws::DragLaw;
use saltus_fluid_rans::TurbulenceClosure;

use crate::dispatch_impl::{Visit, dispatch};
use crate::sim::{Simulation, dem_params};
use crate::{CouplingError, Scene};

/// Timings of [`coupled_cost`].
#[derive(Debug, Clone, PartialEq)]
pub struct CostTimings {
    /// Grains (mobile and glued).
    pub grains: usize,
    /// Steps per timed run.
    pub steps: u64,
    /// DEM time step (√(d/g̃)).
    pub dt: f64,
    /// Wall seconds of each round of the coupled run.
    pub coupled: Vec<f64>,
    /// Wall seconds of each round of the DEM-only run from the same state.
    pub dem_only: Vec<f64>,
    /// Neighbour-list builds per step in the coupled and in the DEM-only runs (last round).
    pub builds_per_step: (f64, f64),
    /// Grains in flight at the start of the timed runs (saltating: more than 1 d above the
    /// bed top).
    pub in_flight: usize,
}

struct Timing<'a> {
    scene: &'a Scene,
    base: &'a Path,
    threads: Option<usize>,
    warmup: f64,
    steps: u64,
    rounds: usize,
}

impl Visit for Timing<'_> {
    type Out = Result<CostTimings, CouplingError>;
    fn visit<D, C, T>(self, drag: D, contact: C, closure: T) -> Self::Out
    where
        D: DragLaw + 'static,
        C: ContactModel + Copy + 'static,
        T: TurbulenceClosure + 'static,
    {
        let mut sim: Simulation<D, C, T> = Simulation::new(
            self.scene.clone(),
            drag,
            contact,
            closure,
            self.base,
            self.threads,
            |_, _| {},
        )?;
        // spin up to a transporting state
        let warm = (self.warmup / sim.dem.dt()).ceil() as u64;
        sim.step(warm.max(1))?;
        // the fluid-update cadence restarts at a boundary so every round does the same work
        let every = sim.fluid.as_ref().map_or(1, |f| f.every as u64);
        let left = sim
            .fluid
            .as_ref()
            .map_or(0, |f| (f.every - f.steps_since_update) as u64 % every);
        sim.step(left)?;
        if sim.fluid.is_none() {
            return Err(CouplingError::Invalid {
                field: "flow",
                value: 0.0,
                allowed: "bench coupled needs a scene with a flow",
            });
        }
        let bytes = crate::checkpoint::write(&sim);
        let state = sim.dem.export_state();
        let g = sim.dem.grains();
        let bed_top = sim.stats.bed_surface;
        let in_flight = (0..g.len())
            .filter(|&i| !g.is_glued(i) && g.pos[i].y > bed_top + 1.0)
            .count();
        let contact = *sim.dem.model();
        let mut coupled = Vec::new();
        let mut dem_only = Vec::new();
        let mut builds = (0.0, 0.0);
        for _ in 0..self.rounds.max(1) {
            // back to the spun-up state, bitwise
            let ck = crate::checkpoint::read(&bytes, &sim.scene)?;
            sim.dem.import_state(ck.dem.clone())?;
            if let Some(f) = &sim.fluid {
                let (law, fl) = (&f.law, f.fluid);
                sim.dem
                    .set_external_constants(|r| crate::forces::drag_constants(law, fl, r));
            }
            crate::checkpoint::restore(&mut sim, ck)?;
            let b0 = sim.dem.diagnostics().list_builds;
            let t0 = Instant::now();
            sim.step(self.steps)?;
            coupled.push(t0.elapsed().as_secs_f64());
            builds.0 = (sim.dem.diagnostics().list_builds - b0) as f64 / self.steps as f64;
            let mut d = Dem::new(contact, dem_params(self.scene), state.grains.clone())?;
            d.import_state(state.clone())?;
            if let Some(t) = self
                .threads
                .or(crate::sim::default_threads(state.grains.len()))
            {
                d = d.with_threads(t)?;
            }
            let b0 = d.diagnostics().list_builds;
            let t0 = Instant::now();
            d.run(self.steps, &Gravity::default())?;
            dem_only.push(t0.elapsed().as_secs_f64());
            builds.1 = (d.diagnostics().list_builds - b0) as f64 / self.steps as f64;
        }
        Ok(CostTimings {
            grains: state.grains.len(),
            steps: self.steps,
            dt: sim.dem.dt(),
            coupled,
            dem_only,
            builds_per_step: builds,
            in_flight,
        })
    }
}

/// Builds `scene`, spins it up for `warmup` √(d/g̃), then times `steps` steps coupled and,
/// from the same state, `steps` steps of the DEM alone (gravity only), `rounds` times
/// interleaved, on `threads` threads (`None`: the default for the size).
pub fn coupled_cost(
    scene: &Scene,
    base: &Path,
    threads: Option<usize>,
    warmup: f64,
    steps: u64,
    rounds: usize,
) -> Result<CostTimings, CouplingError> {
    dispatch(
        scene,
        Timing {
            scene,
            base,
            threads,
            warmup,
            steps,
            rounds,
        },
    )?
}
