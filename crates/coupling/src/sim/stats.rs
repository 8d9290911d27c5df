//! Statistics sampled along a run (the averaging window's blocks, the instantaneous
//! scalars, flight sums) and the transport quantities and momentum balances drawn from them.

use saltus_analysis::stats::{GrainSample, ProfileAccumulator, TransportQuantities};
use saltus_dem_core::{ContactModel, DVec2};
use saltus_drag_laws::DragLaw;
use saltus_fluid_rans::TurbulenceClosure;

use super::{ErrorRecord, Simulation};
use crate::SampleView;
use crate::forces::SLAB_DEPTH;
use crate::scene::Coupling;
use crate::window::{self, Block, FluidSums, Stationarity};

/// Statistics of a run.
#[derive(Debug, Clone)]
pub struct Stats {
    /// The averaging window in blocks of one report interval (time sums of the grains'
    /// profiles and of the fluid): see [`crate::window`].
    pub blocks: Vec<Block>,
    /// An empty profile accumulator with the run's bins (the template of new blocks).
    pub empty_profile: ProfileAccumulator,
    /// Fluid cells (0 without a fluid).
    pub fluid_cells: usize,
    /// Sample times.
    pub t: Vec<f64>,
    /// Instantaneous Q per sample.
    pub q: Vec<f64>,
    /// Instantaneous τ_g at the current bed-surface estimate.
    pub tau_g0: Vec<f64>,
    /// Instantaneous M0 above the current bed-surface estimate.
    pub m0: Vec<f64>,
    /// Grains in flight per sample (centre more than [`FLIGHT_HEIGHT`] above the bed-surface
    /// estimate).
    pub in_flight: Vec<f64>,
    /// Mean speed |v| of the mobile grains per sample (√(g̃d)): whether a bed is at rest.
    pub mean_speed: Vec<f64>,
    /// Flight statistics for the mean hop length.
    pub flight: FlightSums,
    /// Current bed-surface estimate (d).
    pub bed_surface: f64,
    /// Error-versus-run-time records.
    pub records: Vec<ErrorRecord>,
}

/// A grain counts as in flight when its centre is this far above the bed surface (d): clear
/// of the surface grains it would otherwise roll over.
pub const FLIGHT_HEIGHT: f64 = 1.0;

/// Sums behind the mean hop length: the distance flown by grains in flight (Σ v_x Δt over the
/// samples) and the number of take-offs (a grain in flight at a sample that was not at the
/// previous one). Mean hop length = distance / take-offs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FlightSums {
    /// Σ over samples and grains in flight of v_x × sample interval (d).
    pub distance: f64,
    /// Take-offs counted.
    pub takeoffs: u64,
    /// Per grain id: in flight at the last sample.
    pub flying: Vec<bool>,
}

impl Stats {
    /// Starts a new block of the averaging window at time `t`.
    pub fn start_block(&mut self, t: f64) {
        self.blocks.push(Block {
            t_start: t,
            profile: self.empty_profile.clone(),
            fluid: FluidSums::new(self.fluid_cells),
        });
    }

    /// All blocks merged (the whole window so far).
    pub fn merged_all(&self) -> Option<(ProfileAccumulator, FluidSums)> {
        window::merged(&self.blocks, 0)
    }
}

impl<D: DragLaw, C: ContactModel + Copy, T: TurbulenceClosure> Simulation<D, C, T> {
    /// Takes one statistics sample of the current (complete) state.
    pub(super) fn sample(&mut self) {
        let g = self.dem.grains();
        let area = self.scene.domain.length * SLAB_DEPTH;
        let has_fluid = self.fluid.is_some();
        // the drag acceleration of every grain at this instant (zero without a fluid)
        let drag: Vec<DVec2> = match &self.fluid {
            Some(f) => (0..g.len())
                .map(|i| {
                    crate::forces::drag_acceleration(
                        &f.law, &f.table, &g.ext[i], g.pos[i], g.vel[i],
                    )
                })
                .collect(),
            None => vec![DVec2::ZERO; g.len()],
        };
        let samples = (0..g.len())
            .filter(|&i| !g.is_glued(i))
            .map(|i| GrainSample {
                z: g.pos[i].y,
                mass: g.mass[i],
                vel: [g.vel[i].x, g.vel[i].y],
                acc: [drag[i].x, drag[i].y - 1.0],
            });
        if let Some(b) = self.stats.blocks.last_mut() {
            b.profile.add_sample(samples);
        }
        // instantaneous scalars about the current bed-surface estimate
        let zs = self.stats.bed_surface;
        let (mut tg, mut m0) = (0.0, 0.0);
        let mut flying = 0usize;
        let fl = &mut self.stats.flight;
        if fl.flying.is_empty() {
            let ids = g.id.iter().copied().max().map_or(0, |m| m as usize + 1);
            fl.flying = vec![false; ids];
        }
        let every = self.scene.time.sample_every;
        for i in 0..g.len() {
            if g.is_glued(i) || g.pos[i].y < zs {
                continue;
            }
            m0 += g.mass[i];
            if has_fluid {
                tg += g.mass[i] * drag[i].x;
            }
        }
        for i in 0..g.len() {
            let up = !g.is_glued(i) && g.pos[i].y > zs + FLIGHT_HEIGHT;
            let id = g.id[i] as usize;
            if up {
                flying += 1;
                fl.distance += g.vel[i].x * every;
                if !fl.flying[id] {
                    fl.takeoffs += 1;
                }
            }
            fl.flying[id] = up;
        }
        self.stats.t.push(self.dem.time());
        self.stats.q.push(self.q_now());
        self.stats.tau_g0.push(tg / area);
        self.stats.m0.push(m0 / area);
        self.stats.in_flight.push(flying as f64);
        let (n, sum) = (0..g.len())
            .filter(|&i| !g.is_glued(i))
            .fold((0usize, 0.0), |(n, s), i| (n + 1, s + g.vel[i].length()));
        self.stats
            .mean_speed
            .push(if n > 0 { sum / n as f64 } else { 0.0 });
        let view = SampleView {
            time: self.dem.time(),
            grains: self.dem.grains(),
            fluid_velocity: self.fluid.as_ref().map(|f| f.column.velocity()),
        };
        for o in &mut self.observers {
            o.on_sample(&view);
        }
    }

    /// Refreshes the bed-surface estimate from the accumulated profiles.
    pub(super) fn update_bed_surface(&mut self) {
        if let Some((p, _)) = self.stats.merged_all()
            && p.samples >= 4
        {
            self.stats.bed_surface = p.profiles().bed_surface();
        }
    }

    /// The start of stationarity of Q detected over the averaging window so far, mapped onto
    /// the blocks, with the estimates over the part kept (`None` before 16 samples).
    pub fn stationarity(&self) -> Option<Stationarity> {
        let s = &self.stats;
        Stationarity::detect(&s.blocks, &s.t, &s.q, &s.tau_g0, &s.m0)
    }

    /// The first block of the averaging window that the reported averages use: the one at the
    /// detected start of stationarity, or the first when there is none yet.
    pub(super) fn first_kept_block(&self) -> usize {
        self.stationarity().map_or(0, |st| st.first_block)
    }

    /// Instantaneous transport rate Σ m v_x / (L W) of the mobile grains (ρp d √(g̃d)).
    pub fn q_now(&self) -> f64 {
        let g = self.dem.grains();
        let q: f64 = (0..g.len())
            .filter(|&i| !g.is_glued(i))
            .map(|i| g.mass[i] * g.vel[i].x)
            .sum();
        q / (self.scene.domain.length * SLAB_DEPTH)
    }

    /// The transport quantities from the averaged profiles (internal units).
    ///
    /// Averaged over the blocks from the detected start of stationarity on.
    pub fn quantities(&self) -> Option<TransportQuantities> {
        let (acc, _) = window::merged(&self.stats.blocks, self.first_kept_block())?;
        if acc.samples == 0 {
            return None;
        }
        let p = acc.profiles();
        Some(p.quantities(p.bed_surface()))
    }

    /// Largest relative deviation of τ_f + τ_g from τ over the faces below the top,
    /// with τ_f the time-averaged fluid stress and τ_g the time-averaged grain-borne
    /// stress of the exchange (∫_z^H F dz′), over the averaging window: the steady momentum
    /// balance (None without averaged fluid updates or with one-way coupling). It mixes
    /// two things: unsteadiness (the fluid still gaining or losing momentum over the
    /// window, see [`Simulation::momentum_residual`]) and any inconsistency of the exchange.
    pub fn momentum_balance(&self) -> Option<(f64, f64)> {
        self.balance_with(false)
    }

    /// Like [`Simulation::momentum_balance`] with the fluid's own momentum change over the
    /// window added back (τ_f + τ_g + ∫_z^H ρf(1−φ)∂u/∂t dz′ − τ): what remains measures
    /// the consistency of the two-way exchange (the fluid receives exactly minus what the
    /// grains get) and the Newton linearisation of the fluid stress, not steadiness.
    pub fn momentum_residual(&self) -> Option<(f64, f64)> {
        self.balance_with(true)
    }

    fn balance_with(&self, inertia: bool) -> Option<(f64, f64)> {
        let f = self.fluid.as_ref()?;
        let (_, sums) = window::merged(&self.stats.blocks, self.first_kept_block())?;
        if sums.samples == 0 || f.coupling != Coupling::TwoWay {
            return None;
        }
        let n = f.column.grid().len();
        let w = f.column.grid().widths();
        let tau = self.resolved.tau();
        let inv = 1.0 / sums.samples as f64;
        let mut tg = 0.0;
        let mut worst: (f64, f64) = (0.0, 0.0);
        for i in (0..n).rev() {
            tg += sums.force[i] * inv * w[i];
            if inertia {
                tg += sums.accel[i] * inv * w[i];
            }
            let dev = ((sums.tau_f[i] * inv + tg) - tau).abs() / tau;
            if dev > worst.0 {
                worst = (dev, f.column.grid().faces()[i]);
            }
        }
        Some(worst)
    }
}
