//! The seed's statistics of equilibrium transport, usable on any sampled grain data.
//!
//! Definitions (seed §2.1–2.2, Pähtz & Durán 2018b), in saltus internal units (d = g̃ = ρp = 1)
//! for a quasi-2D slab of length L and out-of-plane depth W (W = d = 1 in saltus):
//!
//! * mass-weighted layer average ⟨A⟩(z) = Σ m_p A_p / Σ m_p over grains with centres in
//!   (z, z + dz) and over all samples;
//! * mass concentration ρ(z) = Σ m_p/(N_samples L W dz);
//! * transport rate Q = ∫ρ⟨v_x⟩dz; grain-borne shear stress τ_g(z) = ∫_z^∞ ρ⟨a_x⟩dz′ and
//!   normal pressure p_g(z) = −∫_z^∞ ρ⟨a_z⟩dz′, with **a** the acceleration by non-contact
//!   forces (gravity, buoyancy, drag);
//! * the bed surface z = 0 where p_g d⟨v_x⟩/dz is largest;
//! * M0 = ∫_0^∞ ρdz, v̄_x = ∫_0^∞ρ⟨v_x⟩dz/M0; M_q = Q²/∫ρ⟨v_x²⟩dz, v̄_x^q = ∫ρ⟨v_x²⟩dz/Q;
//!   transport-layer thickness z̄ = ∫_0^∞ρ z dz/M0 and hop height (v_z²)‾/g̃ = ∫_0^∞ρ⟨v_z²⟩dz/M0;
//! * regime: bedload if the hop height is below d, saltation otherwise.

use serde::{Deserialize, Serialize};

/// One grain's sampled state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GrainSample {
    /// Centre height z (d).
    pub z: f64,
    /// Mass (ρp d³).
    pub mass: f64,
    /// Velocity (v_x, v_z) (√(g̃d)).
    pub vel: [f64; 2],
    /// Acceleration by non-contact forces (a_x, a_z) (g̃).
    pub acc: [f64; 2],
}

/// Mass-weighted sums per height bin, accumulated over samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProfileAccumulator {
    /// Bin width (d).
    pub dz: f64,
    /// Lowest bin edge (d).
    pub z0: f64,
    /// Slab length L × depth W (d²).
    pub area: f64,
    /// Samples accumulated.
    pub samples: u64,
    /// Σ m per bin.
    pub m: Vec<f64>,
    /// Σ m v_x.
    pub mvx: Vec<f64>,
    /// Σ m v_x².
    pub mvx2: Vec<f64>,
    /// Σ m v_z².
    pub mvz2: Vec<f64>,
    /// Σ m a_x.
    pub max: Vec<f64>,
    /// Σ m a_z.
    pub maz: Vec<f64>,
    /// Σ m z (for z̄ without bin discretisation).
    pub mz: Vec<f64>,
}

impl ProfileAccumulator {
    /// Bins of width `dz` covering [z0, z1), for a slab of `area` = L W.
    pub fn new(z0: f64, z1: f64, dz: f64, area: f64) -> Self {
        let n = ((z1 - z0) / dz).ceil().max(1.0) as usize;
        Self {
            dz,
            z0,
            area,
            samples: 0,
            m: vec![0.0; n],
            mvx: vec![0.0; n],
            mvx2: vec![0.0; n],
            mvz2: vec![0.0; n],
            max: vec![0.0; n],
            maz: vec![0.0; n],
            mz: vec![0.0; n],
        }
    }

    /// Number of bins.
    pub fn len(&self) -> usize {
        self.m.len()
    }
    /// No bins.
    pub fn is_empty(&self) -> bool {
        self.m.is_empty()
    }
    /// Centre of bin k.
    pub fn centre(&self, k: usize) -> f64 {
        self.z0 + (k as f64 + 0.5) * self.dz
    }
    /// Bin of height z (clamped).
    pub fn bin(&self, z: f64) -> usize {
        (((z - self.z0) / self.dz).floor().max(0.0) as usize).min(self.len() - 1)
    }

    /// An empty accumulator with the same bins.
    pub fn empty_like(&self) -> Self {
        let n = self.len();
        Self {
            dz: self.dz,
            z0: self.z0,
            area: self.area,
            samples: 0,
            m: vec![0.0; n],
            mvx: vec![0.0; n],
            mvx2: vec![0.0; n],
            mvz2: vec![0.0; n],
            max: vec![0.0; n],
            maz: vec![0.0; n],
            mz: vec![0.0; n],
        }
    }

    /// Adds the sums of `other` (same bins).
    pub fn add(&mut self, other: &ProfileAccumulator) {
        for (a, b) in [
            (&mut self.m, &other.m),
            (&mut self.mvx, &other.mvx),
            (&mut self.mvx2, &other.mvx2),
            (&mut self.mvz2, &other.mvz2),
            (&mut self.max, &other.max),
            (&mut self.maz, &other.maz),
            (&mut self.mz, &other.mz),
        ] {
            for (x, y) in a.iter_mut().zip(b) {
                *x += y;
            }
        }
        self.samples += other.samples;
    }

    /// The seven sum columns in a fixed order (m, m v_x, m v_x², m v_z², m a_x, m a_z, m z).
    pub fn columns(&self) -> [&Vec<f64>; 7] {
        [
            &self.m, &self.mvx, &self.mvx2, &self.mvz2, &self.max, &self.maz, &self.mz,
        ]
    }

    /// The same columns, mutable.
    pub fn columns_mut(&mut self) -> [&mut Vec<f64>; 7] {
        [
            &mut self.m,
            &mut self.mvx,
            &mut self.mvx2,
            &mut self.mvz2,
            &mut self.max,
            &mut self.maz,
            &mut self.mz,
        ]
    }

    /// Adds one sample (all grains at one instant), in the given order.
    pub fn add_sample(&mut self, grains: impl IntoIterator<Item = GrainSample>) {
        for g in grains {
            let k = self.bin(g.z);
            self.m[k] += g.mass;
            self.mvx[k] += g.mass * g.vel[0];
            self.mvx2[k] += g.mass * g.vel[0] * g.vel[0];
            self.mvz2[k] += g.mass * g.vel[1] * g.vel[1];
            self.max[k] += g.mass * g.acc[0];
            self.maz[k] += g.mass * g.acc[1];
            self.mz[k] += g.mass * g.z;
        }
        self.samples += 1;
    }

    /// The derived profiles.
    pub fn profiles(&self) -> Profiles {
        let n = self.len();
        let norm = 1.0 / (self.samples.max(1) as f64 * self.area);
        let rho: Vec<f64> = self.m.iter().map(|m| m * norm / self.dz).collect();
        let avg = |s: &[f64]| -> Vec<f64> {
            s.iter()
                .zip(&self.m)
                .map(|(a, m)| if *m > 0.0 { a / m } else { 0.0 })
                .collect()
        };
        // τ_g and p_g at bin lower edges: integrals from the top down
        let mut tau_g = vec![0.0; n + 1];
        let mut p_g = vec![0.0; n + 1];
        for k in (0..n).rev() {
            tau_g[k] = tau_g[k + 1] + self.max[k] * norm;
            p_g[k] = p_g[k + 1] - self.maz[k] * norm;
        }
        Profiles {
            z: (0..n).map(|k| self.centre(k)).collect(),
            dz: self.dz,
            rho,
            vx: avg(&self.mvx),
            vx2: avg(&self.mvx2),
            vz2: avg(&self.mvz2),
            ax: avg(&self.max),
            az: avg(&self.maz),
            // at centres: mean of the two edges
            tau_g: (0..n).map(|k| 0.5 * (tau_g[k] + tau_g[k + 1])).collect(),
            p_g: (0..n).map(|k| 0.5 * (p_g[k] + p_g[k + 1])).collect(),
            mz: self.mz.iter().map(|v| v * norm).collect(),
            m_norm: self.m.iter().map(|v| v * norm).collect(),
        }
    }
}

/// Profiles from a [`ProfileAccumulator`] (bin centres).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Profiles {
    /// Bin centres (d).
    pub z: Vec<f64>,
    /// Bin width (d).
    pub dz: f64,
    /// Mass concentration ρ (ρp).
    pub rho: Vec<f64>,
    /// ⟨v_x⟩ (√(g̃d)).
    pub vx: Vec<f64>,
    /// ⟨v_x²⟩.
    pub vx2: Vec<f64>,
    /// ⟨v_z²⟩.
    pub vz2: Vec<f64>,
    /// ⟨a_x⟩ (g̃).
    pub ax: Vec<f64>,
    /// ⟨a_z⟩ (g̃).
    pub az: Vec<f64>,
    /// τ_g(z) (ρp g̃ d).
    pub tau_g: Vec<f64>,
    /// p_g(z) (ρp g̃ d).
    pub p_g: Vec<f64>,
    /// ρ z dz per bin (internal, for z̄).
    pub mz: Vec<f64>,
    /// ρ dz per bin (internal).
    pub m_norm: Vec<f64>,
}

/// The paper's transport quantities from profiles, internal units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TransportQuantities {
    /// Bed surface elevation z_s (d, in simulation coordinates; the seed's z = 0).
    pub bed_surface: f64,
    /// Q = ∫ρ⟨v_x⟩dz (ρp d √(g̃d)).
    pub q: f64,
    /// τ_g(0) at the bed surface (ρp g̃ d).
    pub tau_g0: f64,
    /// p_g(0) at the bed surface (ρp g̃ d).
    pub p_g0: f64,
    /// M0 = ∫_0^∞ρ dz (ρp d).
    pub m0: f64,
    /// v̄_x (√(g̃d)).
    pub vx_bar: f64,
    /// M_q (ρp d).
    pub mq: f64,
    /// v̄_x^q (√(g̃d)).
    pub vxq_bar: f64,
    /// Transport-layer thickness z̄ above the bed surface (d).
    pub z_bar: f64,
    /// Hop height (v_z²)‾/g̃ (d).
    pub hop_height: f64,
}

/// Smallest concentration, relative to its maximum, at which [`Profiles::bed_surface`]
/// looks for the bed surface.
pub const BED_SURFACE_MIN_RHO: f64 = 0.01;

impl Profiles {
    /// The bed surface (seed §2.2, after Pähtz & Durán 2018): the bin centre where
    /// p_g d⟨v_x⟩/dz (central differences) is largest, among the bins whose concentration is
    /// at least [`BED_SURFACE_MIN_RHO`] (1 %) of its maximum.
    ///
    /// The concentration floor guards against sampling noise: in the dilute saltation layer a
    /// few grains per bin make ⟨v_x⟩ jump by ~u* between bins while p_g there is still a
    /// sizeable fraction of its bed value, so an unguarded maximum can land tens of d above
    /// the bed. The bed surface itself lies where the concentration drops from the bed's,
    /// far above 1 % of it.
    pub fn bed_surface(&self) -> f64 {
        let n = self.z.len();
        if n < 3 {
            return self.z.first().copied().unwrap_or(0.0);
        }
        let floor = BED_SURFACE_MIN_RHO * self.rho.iter().copied().fold(0.0, f64::max);
        let mut best = (f64::NEG_INFINITY, self.z[0]);
        for k in 1..n - 1 {
            if self.rho[k - 1] < floor || self.rho[k] < floor || self.rho[k + 1] < floor {
                continue;
            }
            let dv = (self.vx[k + 1] - self.vx[k - 1]) / (2.0 * self.dz);
            let val = self.p_g[k] * dv;
            if val > best.0 {
                best = (val, self.z[k]);
            }
        }
        best.1
    }

    /// Transport quantities for the bed surface `zs` (use [`Profiles::bed_surface`]).
    pub fn quantities(&self, zs: f64) -> TransportQuantities {
        let n = self.z.len();
        let dz = self.dz;
        let above = |k: usize| self.z[k] >= zs;
        let mut q = 0.0;
        let mut m0 = 0.0;
        let mut qa = 0.0;
        let mut qv2 = 0.0;
        let mut mz = 0.0;
        let mut mvz2 = 0.0;
        for k in 0..n {
            let r = self.rho[k] * dz;
            q += r * self.vx[k];
            qv2 += r * self.vx2[k];
            if above(k) {
                m0 += r;
                qa += r * self.vx[k];
                mz += self.mz[k] - zs * self.m_norm[k];
                mvz2 += r * self.vz2[k];
            }
        }
        let k0 = self
            .z
            .iter()
            .position(|&z| z >= zs)
            .unwrap_or(n.saturating_sub(1));
        TransportQuantities {
            bed_surface: zs,
            q,
            tau_g0: self.tau_g.get(k0).copied().unwrap_or(0.0),
            p_g0: self.p_g.get(k0).copied().unwrap_or(0.0),
            m0,
            vx_bar: if m0 > 0.0 { qa / m0 } else { 0.0 },
            mq: if qv2 > 0.0 { q * q / qv2 } else { 0.0 },
            vxq_bar: if q != 0.0 { qv2 / q } else { 0.0 },
            z_bar: if m0 > 0.0 { mz / m0 } else { 0.0 },
            hop_height: if m0 > 0.0 { mvz2 / m0 } else { 0.0 },
        }
    }
}

/// Linear interpolation of the knots (x_k, y_k) (x ascending, as many y as x) at `x`, inside
/// [x₀, x_last]: y_k + a (y_{k+1} − y_k) with a = (x − x_k)/(x_{k+1} − x_k) on the first
/// interval that holds x, and at a knot its own value, exactly. `None` outside, or with fewer
/// than two knots. (Profiles on the fluid's faces: τ_f at the bed surface.)
pub fn interpolate_within(xs: &[f64], ys: &[f64], x: f64) -> Option<f64> {
    let n = xs.len().min(ys.len());
    let k = xs[..n].windows(2).position(|w| w[0] <= x && x <= w[1])?;
    if x == xs[k] {
        return Some(ys[k]);
    }
    if x == xs[k + 1] {
        return Some(ys[k + 1]);
    }
    let a = (x - xs[k]) / (xs[k + 1] - xs[k]);
    Some(ys[k] + a * (ys[k + 1] - ys[k]))
}

/// Regime by the seed's criterion: bedload if the hop height is below d.
pub fn regime(hop_height_over_d: f64) -> &'static str {
    if hop_height_over_d < 1.0 {
        "bedload"
    } else {
        "saltation"
    }
}

/// Mean and standard error of a correlated time series by batch means: the series is cut
/// into `batches` equal contiguous batches (the first `len mod batches` samples dropped);
/// the error is the standard deviation of the batch means over √batches. Valid when a batch
/// is much longer than the correlation time; [`batch_means_converged`] checks that.
pub fn batch_means(series: &[f64], batches: usize) -> Option<(f64, f64)> {
    let b = batches.max(2);
    let len = series.len() / b;
    if len == 0 {
        return None;
    }
    let start = series.len() - len * b;
    let means: Vec<f64> = (0..b)
        .map(|i| {
            series[start + i * len..start + (i + 1) * len]
                .iter()
                .sum::<f64>()
                / len as f64
        })
        .collect();
    let mean = means.iter().sum::<f64>() / b as f64;
    let var = means.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / (b - 1) as f64;
    Some((mean, (var / b as f64).sqrt()))
}

/// The batch-means error with the batch length chosen by blocking (Flyvbjerg & Petersen
/// 1989): the error estimate is computed for 2^k-fold blocked data, k = 0, 1, …, and the
/// estimate at the first plateau (two successive estimates within their own uncertainty) is
/// returned with the number of independent blocks. Falls back to 8 batches for short series.
pub fn batch_means_converged(series: &[f64]) -> Option<(f64, f64)> {
    let n = series.len();
    if n < 16 {
        return batch_means(series, 4.min(n.max(2)));
    }
    let mean = series.iter().sum::<f64>() / n as f64;
    let mut data: Vec<f64> = series.to_vec();
    let mut estimates: Vec<(f64, f64)> = Vec::new(); // (error, its uncertainty)
    while data.len() >= 8 {
        let m = data.len() as f64;
        let var = data.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (m - 1.0);
        let err = (var / m).sqrt();
        estimates.push((err, err / (2.0 * (m - 1.0)).sqrt()));
        data = data.chunks_exact(2).map(|c| 0.5 * (c[0] + c[1])).collect();
    }
    for w in estimates.windows(2) {
        if w[1].0 <= w[0].0 + w[0].1 && w[1].0 >= w[0].0 - w[0].1 && w[0].0 > 0.0 {
            return Some((mean, w[1].0.max(w[0].0)));
        }
    }
    // no plateau: the largest estimate (most conservative)
    let err = estimates.iter().map(|e| e.0).fold(0.0, f64::max);
    Some((mean, err))
}
