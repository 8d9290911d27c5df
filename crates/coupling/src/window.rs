//! The averaging window in blocks, so that the part before stationarity can be left out.
//!
//! Every time average of a run (the grains' layer sums and the fluid's stresses, exchange,
//! φ, u and momentum change) is kept per **block** of one report interval. Once the start of
//! stationarity of Q is detected ([`saltus_analysis::equilibrium`]), the reported averages
//! are the sums of the blocks that start at or after it: averaging only after it, without
//! re-running anything.

use saltus_analysis::equilibrium::{self, Equilibration};
use saltus_analysis::stats::{ProfileAccumulator, batch_means_converged};
use serde::Serialize;

/// Time sums of the fluid over fluid updates (one entry per cell; the update intervals are
/// all equal, so a plain sum over updates is the time average).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FluidSums {
    /// Σ fluid shear stress at the faces below the top.
    pub tau_f: Vec<f64>,
    /// Σ exchange force per cell (what the grains received).
    pub force: Vec<f64>,
    /// Σ φ per cell.
    pub phi: Vec<f64>,
    /// Σ u per cell.
    pub u: Vec<f64>,
    /// Σ of the fluid's momentum change per unit volume and time in each cell,
    /// [ρf(1 − φ) + β T](u_new − u_old)/T (T the update interval): what the fluid kept of τ
    /// rather than passing on to the grains or the wall. Zero on average in steady state.
    pub accel: Vec<f64>,
    /// Updates summed.
    pub samples: u64,
}

impl FluidSums {
    /// Zero sums for `n` cells.
    pub fn new(n: usize) -> Self {
        Self {
            tau_f: vec![0.0; n],
            force: vec![0.0; n],
            phi: vec![0.0; n],
            u: vec![0.0; n],
            accel: vec![0.0; n],
            samples: 0,
        }
    }

    /// Adds `other` (same number of cells).
    pub fn add(&mut self, other: &FluidSums) {
        for (a, b) in [
            (&mut self.tau_f, &other.tau_f),
            (&mut self.force, &other.force),
            (&mut self.phi, &other.phi),
            (&mut self.u, &other.u),
            (&mut self.accel, &other.accel),
        ] {
            for (x, y) in a.iter_mut().zip(b) {
                *x += y;
            }
        }
        self.samples += other.samples;
    }

    /// The five columns in a fixed order (checkpoints).
    pub fn columns(&self) -> [&Vec<f64>; 5] {
        [&self.tau_f, &self.force, &self.phi, &self.u, &self.accel]
    }
}

/// One block of the averaging window.
#[derive(Debug, Clone, PartialEq)]
pub struct Block {
    /// Simulated time at which the block starts (√(d/g̃)).
    pub t_start: f64,
    /// The grains' layer sums.
    pub profile: ProfileAccumulator,
    /// The fluid's sums (no cells without a fluid).
    pub fluid: FluidSums,
}

/// What the run reports about stationarity (see [`saltus_analysis::equilibrium`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stationarity {
    /// The detection on the Q series of the whole averaging window.
    pub detection: Equilibration,
    /// Simulated time of the detected start (√(d/g̃)).
    pub t_detected: f64,
    /// Start of the first block kept (the detected start rounded up to a block boundary).
    pub t_kept: f64,
    /// Index of the first block kept.
    pub first_block: usize,
    /// Samples kept.
    pub samples_kept: usize,
    /// Batch-means mean and standard error of Q over the kept samples.
    pub q: (f64, f64),
    /// The same for τ_g(0).
    pub tau_g0: (f64, f64),
    /// The same for M0.
    pub m0: (f64, f64),
}

impl Stationarity {
    /// Detects stationarity on the sampled series `t`, `q`, `tau_g0`, `m0` and maps its start
    /// onto the blocks (`None` before there are enough samples).
    pub fn detect(
        blocks: &[Block],
        t: &[f64],
        q: &[f64],
        tau_g0: &[f64],
        m0: &[f64],
    ) -> Option<Self> {
        let det = equilibrium::detect(q)?;
        let t_detected = t[det.start];
        // the first block with samples starting at or after the detected start (else the last
        // block with samples)
        let filled = |b: &Block| b.profile.samples > 0;
        let first_block = blocks
            .iter()
            .position(|b| b.t_start >= t_detected - 1e-9 && filled(b))
            .or_else(|| blocks.iter().rposition(filled))
            .unwrap_or(0);
        let t_kept = blocks.get(first_block).map_or(t_detected, |b| b.t_start);
        // a sample taken at a report time belongs to the block that ends there: count the
        // kept samples from the blocks themselves (one per sample), not from the times
        let kept: u64 = blocks[first_block.min(blocks.len())..]
            .iter()
            .map(|b| b.profile.samples)
            .sum();
        let k = t.len().saturating_sub(kept as usize);
        let est = |v: &[f64]| batch_means_converged(&v[k..]).unwrap_or((f64::NAN, f64::NAN));
        Some(Self {
            t_detected,
            t_kept,
            first_block,
            samples_kept: t.len() - k,
            q: est(q),
            tau_g0: est(tau_g0),
            m0: est(m0),
            detection: det,
        })
    }
}

/// Merges the blocks from `first` on.
pub fn merged(blocks: &[Block], first: usize) -> Option<(ProfileAccumulator, FluidSums)> {
    let mut it = blocks.iter().skip(first);
    let b0 = it.next()?;
    let mut p = b0.profile.clone();
    let mut f = b0.fluid.clone();
    for b in it {
        p.add(&b.profile);
        f.add(&b.fluid);
    }
    Some((p, f))
}
