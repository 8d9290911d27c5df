//! Bed preparation: a glued random-rough bottom layer and mobile grains rained onto it and
//! settled under gravity, reproducible from a seed.

use glam::DVec2;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};

use crate::contact::ContactModel;
use crate::{Dem, DemError, DemParams, Grains, Gravity, LinearDamping};

/// Grain-size distribution: diameters uniform in [min, max] (in units of the median d; the
/// default [0.8, 1.2] is symmetric so its median is 1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Polydispersity {
    /// Smallest diameter (d).
    pub min: f64,
    /// Largest diameter (d).
    pub max: f64,
}

impl Default for Polydispersity {
    fn default() -> Self {
        Self { min: 0.8, max: 1.2 }
    }
}

impl Polydispersity {
    /// Checks 0 < min ≤ max and that the median is 1 (min + max = 2).
    pub fn validate(&self) -> Result<(), DemError> {
        if !(self.min.is_finite() && self.min > 0.0 && self.max.is_finite() && self.max >= self.min)
        {
            return Err(DemError::Invalid {
                field: "polydispersity.min",
                value: self.min,
                allowed: "need 0 < min <= max",
            });
        }
        if ((self.min + self.max) - 2.0).abs() > 1e-9 {
            return Err(DemError::Invalid {
                field: "polydispersity.max",
                value: self.max,
                allowed: "min + max must equal 2: the median diameter is the length unit d",
            });
        }
        Ok(())
    }
    /// Mean diameter.
    pub fn mean(&self) -> f64 {
        0.5 * (self.min + self.max)
    }
}

/// Uniform deviates in [0, 1) from a seeded PCG-64 stream, built directly on `next_u64`
/// so that beds do not depend on `rand`'s distribution code (pinned by a golden test).
pub struct Uniform(Pcg64);

impl Uniform {
    /// A stream for `seed`.
    pub fn new(seed: u64) -> Self {
        Uniform(Pcg64::seed_from_u64(seed))
    }
    /// Next deviate in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.0.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
    /// Next deviate in [a, b).
    pub fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next_f64()
    }
}

/// What to build.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BedSpec {
    /// Mobile grains per unit length and per layer: the bed holds `layers × L/d̄` mobile
    /// grains (about 0.87 d of depth per layer once packed). Default 10.
    pub layers: f64,
    /// Grain sizes.
    pub polydispersity: Polydispersity,
    /// Random seed (positions, diameters, initial velocities).
    pub seed: u64,
    /// Settled when the mean kinetic energy per mobile grain falls below this (units
    /// ρp d³ g̃ d). Default 1e-7.
    pub ke_threshold: f64,
    /// Give up after this simulated time (√(d/g̃)). Default 400.
    pub max_time: f64,
    /// Viscous damping rate γ (1/√(d/g̃)) applied to every grain while the bed settles
    /// (v ← v e^{−γ dt}, exact): a numerical aid, as LAMMPS' `fix viscous`, that shortens
    /// the rebounds of fast-falling grains; never applied during runs. Default 0 (off):
    /// on the beds tested it slowed settling more (grains fall at g/γ) than it helped.
    pub damping: f64,
}

impl Default for BedSpec {
    fn default() -> Self {
        Self {
            layers: 10.0,
            polydispersity: Polydispersity::default(),
            seed: 1,
            ke_threshold: 1e-7,
            max_time: 400.0,
            damping: 0.0,
        }
    }
}

/// What preparation produced.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BedReport {
    /// Glued grains.
    pub glued: usize,
    /// Mobile grains.
    pub mobile: usize,
    /// Steps of settling.
    pub steps: u64,
    /// Simulated settling time (√(d/g̃)).
    pub time: f64,
    /// Final mean kinetic energy per mobile grain.
    pub ke_per_grain: f64,
    /// Largest overlap at the end (d).
    pub max_overlap: f64,
    /// Height of the highest grain top (d).
    pub top: f64,
    /// Whether the kinetic-energy threshold was reached.
    pub settled: bool,
}

/// A glued layer resting on the bottom wall (z = r): a closed periodic chain of touching
/// grains with random diameters, the gaps spread evenly so that the chain closes exactly.
/// Its surface is random-rough through the diameter variation.
pub fn glued_layer(length: f64, poly: &Polydispersity, rng: &mut Uniform, first_id: u32) -> Grains {
    let mut d: Vec<f64> = vec![rng.range(poly.min, poly.max)];
    // sum of centre spacings between consecutive grains so far (the chain is not closed yet)
    let mut open = 0.0;
    loop {
        let di = rng.range(poly.min, poly.max);
        let last = d[d.len() - 1];
        let closed = open + 0.5 * (last + di) + 0.5 * (di + d[0]);
        if closed > length {
            break;
        }
        open += 0.5 * (last + di);
        d.push(di);
    }
    let n = d.len();
    let spacing: Vec<f64> = (0..n).map(|k| 0.5 * (d[k] + d[(k + 1) % n])).collect();
    let total: f64 = spacing.iter().sum();
    let gap = (length - total) / n as f64;
    let mut g = Grains::default();
    let mut x = 0.5 * d[0];
    for k in 0..n {
        g.push(
            first_id + k as u32,
            DVec2::new(x, 0.5 * d[k]),
            DVec2::ZERO,
            0.0,
            d[k],
            true,
        );
        x += spacing[k] + gap;
    }
    g
}

/// Spacing of the loose grid the mobile grains are released from (1.1 d_max), its number
/// of columns in a domain of length `length`, and the height of its lowest row.
fn loose_grid(length: f64, poly: &Polydispersity) -> (f64, usize, f64) {
    let s = 1.1 * poly.max;
    let nx = ((length / s).floor() as usize).max(1);
    (s, nx, poly.max + 0.5 * s)
}

/// Number of mobile grains of a bed of `layers` layers over `length` (d): layers × L/d̄.
pub fn mobile_grains(length: f64, layers: f64, poly: &Polydispersity) -> usize {
    (layers * length / poly.mean()).round() as usize
}

/// Height (d) that the top of the loose grid of [`prepare`] reaches at most (the grains'
/// tops at the largest diameter): the domain must be taller than this.
pub fn loose_grid_top(length: f64, layers: f64, poly: &Polydispersity) -> f64 {
    let (s, nx, z0) = loose_grid(length, poly);
    let rows = mobile_grains(length, layers, poly).div_ceil(nx).max(1);
    z0 + (rows - 1) as f64 * s + 0.5 * poly.max
}

/// Grain-steps per settling slice: [`Settling::step`] returns to its caller after about
/// this much work (a fraction of a second), so that a bed preparation can be stopped and
/// checkpointed at any time scale. The slice length depends only on the grain count, never
/// on the clock: results do not depend on when a caller stops.
const SLICE_WORK: u64 = 2_000_000;

/// A bed being prepared: [`prepare`] cut into slices, so that a caller can stop between
/// slices (a wall-clock limit, a signal), save the DEM state ([`Dem::export_state`]) and
/// continue later ([`Settling::resume`] with the imported [`Dem`]) bitwise identically to an
/// uninterrupted preparation.
///
/// The settling runs in units of `⌈1/dt⌉` steps (about 1 √(d/g̃)); after each unit the
/// kinetic energy is checked against the threshold and `progress` is called. Each unit is
/// run in slices of at most `SLICE_WORK / grains` steps. The state is the DEM alone: its
/// step counter says where in the schedule the preparation is.
#[derive(Debug)]
pub struct Settling<M: ContactModel> {
    dem: Dem<M>,
    spec: BedSpec,
    /// Steps per settling unit.
    chunk: u64,
    /// Steps per slice.
    slice: u64,
    settled: bool,
    done: bool,
}

impl<M: ContactModel> Settling<M> {
    /// Builds the loose bed of `spec` (a glued layer, then `layers × L/d̄` mobile grains on a
    /// loose grid just above it, spacing 1.1 d_max, random horizontal jitter and velocities
    /// up to 0.1 √(g̃d)), ready to settle.
    pub fn start(model: M, params: DemParams, spec: &BedSpec) -> Result<Self, DemError> {
        spec.polydispersity.validate()?;
        if !(spec.layers.is_finite() && spec.layers > 0.0) {
            return Err(DemError::Invalid {
                field: "layers",
                value: spec.layers,
                allowed: "must be a finite number > 0",
            });
        }
        let poly = spec.polydispersity;
        let mut rng = Uniform::new(spec.seed);
        let mut grains = glued_layer(params.length, &poly, &mut rng, 0);
        let glued = grains.len();
        let mobile = mobile_grains(params.length, spec.layers, &poly);
        let (s, nx, z0) = loose_grid(params.length, &poly);
        let sx = params.length / nx as f64;
        for k in 0..mobile {
            let (col, row) = (k % nx, k / nx);
            let d = rng.range(poly.min, poly.max);
            let x = (col as f64 + 0.5) * sx + rng.range(-0.05, 0.05) * sx;
            let z = z0 + row as f64 * s;
            let v = DVec2::new(rng.range(-0.1, 0.1), rng.range(-0.1, 0.0));
            grains.push((glued + k) as u32, DVec2::new(x, z), v, 0.0, d, false);
        }
        let top = grains
            .pos
            .iter()
            .zip(&grains.radius)
            .map(|(p, r)| p.y + r)
            .fold(0.0, f64::max);
        if top >= params.height {
            return Err(DemError::Invalid {
                field: "height",
                value: params.height,
                allowed: "domain too low for the bed's initial loose grid; raise height",
            });
        }
        Self::resume(Dem::new(model, params, grains)?, spec)
    }

    /// Continues a preparation from its DEM (fresh from [`Settling::start`], or rebuilt from
    /// a saved state with [`Dem::import_state`]) with the same `spec`.
    pub fn resume(dem: Dem<M>, spec: &BedSpec) -> Result<Self, DemError> {
        let chunk = (1.0 / dem.dt()).ceil().max(1.0) as u64;
        let n = dem.grains().len().max(1) as u64;
        let slice = (SLICE_WORK / n).clamp(1, chunk);
        Ok(Self {
            dem,
            spec: *spec,
            chunk,
            slice,
            settled: false,
            done: false,
        })
    }

    /// Runs the preparation on a dedicated pool of `threads` threads (the result is the
    /// same for any count).
    pub fn with_threads(mut self, threads: usize) -> Result<Self, DemError> {
        self.dem = self.dem.with_threads(threads)?;
        Ok(self)
    }

    /// Sets the slice length in steps (≥ 1; default about `SLICE_WORK / grains`, at most
    /// one settling unit). The result does not depend on it, only how often
    /// [`Settling::step`] returns.
    pub fn set_slice(&mut self, steps: u64) {
        self.slice = steps.clamp(1, self.chunk);
    }

    /// The DEM (to save its state between slices).
    pub fn dem(&self) -> &Dem<M> {
        &self.dem
    }

    /// Whether the preparation has finished (settled or out of time).
    pub fn is_done(&self) -> bool {
        self.done
    }

    fn mobile(&self) -> usize {
        let g = self.dem.grains();
        g.len() - g.glued_count()
    }

    fn ke(&self) -> f64 {
        let d = self.dem.diagnostics();
        (d.kinetic_translational + d.kinetic_rotational) / self.mobile().max(1) as f64
    }

    /// Runs one slice; at the end of a settling unit checks the kinetic energy and calls
    /// `progress(time, ke)`. Returns whether the preparation is finished.
    pub fn step(&mut self, mut progress: impl FnMut(f64, f64)) -> Result<bool, DemError> {
        if self.done {
            return Ok(true);
        }
        let into = self.dem.step_count() % self.chunk;
        if into == 0 && self.dem.time() >= self.spec.max_time {
            self.done = true;
            return Ok(true);
        }
        let damped = LinearDamping {
            g: Gravity::default().0,
            rate: self.spec.damping.max(0.0),
        };
        let n = self.slice.min(self.chunk - into);
        if damped.rate > 0.0 {
            self.dem.run(n, &damped)?;
        } else {
            self.dem.run(n, &Gravity::default())?;
        }
        if self.dem.step_count().is_multiple_of(self.chunk) {
            let ke = self.ke();
            progress(self.dem.time(), ke);
            if ke < self.spec.ke_threshold {
                self.settled = true;
                self.done = true;
            }
        }
        Ok(self.done)
    }

    /// The bed and what the preparation produced.
    pub fn finish(self) -> (Dem<M>, BedReport) {
        let ke = self.ke();
        let g = self.dem.grains();
        let top = g
            .pos
            .iter()
            .zip(&g.radius)
            .map(|(p, r)| p.y + r)
            .fold(0.0, f64::max);
        let report = BedReport {
            glued: g.glued_count(),
            mobile: self.mobile(),
            steps: self.dem.step_count(),
            time: self.dem.time(),
            ke_per_grain: ke,
            max_overlap: self.dem.diagnostics().max_overlap,
            top,
            settled: self.settled,
        };
        (self.dem, report)
    }
}

/// Builds a bed: a glued layer, then `layers × L/d̄` mobile grains released from a loose
/// grid just above it (spacing 1.1 d_max, random horizontal jitter and velocities up to
/// 0.1 √(g̃d)) and settled under gravity (0, −1) until the kinetic energy per mobile grain
/// falls below `ke_threshold`. `progress(time, ke)` is called after every 1 √(d/g̃).
/// The same as [`Settling`] run to the end.
pub fn prepare<M: ContactModel>(
    model: M,
    params: DemParams,
    spec: &BedSpec,
    mut progress: impl FnMut(f64, f64),
) -> Result<(Dem<M>, BedReport), DemError> {
    let mut s = Settling::start(model, params, spec)?;
    while !s.step(&mut progress)? {}
    Ok(s.finish())
}

/// Areal packing fraction Σ π r² / (L Δz) of grains whose centres lie in [z_lo, z_hi),
/// counting each grain's full disc (unbiased when the slab is many diameters thick).
pub fn areal_packing_fraction(grains: &Grains, length: f64, z_lo: f64, z_hi: f64) -> f64 {
    let area: f64 = grains
        .pos
        .iter()
        .zip(&grains.radius)
        .filter(|(p, _)| p.y >= z_lo && p.y < z_hi)
        .map(|(_, r)| std::f64::consts::PI * r * r)
        .sum();
    area / (length * (z_hi - z_lo))
}
