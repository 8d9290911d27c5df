//! The complete DEM state in portable form, state hashes and diagnostics.

use glam::DVec2;
use serde::Serialize;

use super::Dem;
use super::stats::ContactStats;
use crate::DemError;
use crate::Grains;
use crate::contact::{Body, ContactModel, HistoryState};
use crate::neighbor::{self, NeighborList};

/// A complete DEM state in portable form (see [`Dem::export_state`]).
#[derive(Debug, Clone, PartialEq)]
pub struct DemState {
    /// Grains in their current order, with forces and torques.
    pub grains: Grains,
    /// First grain of each neighbour pair.
    pub pi: Vec<u32>,
    /// Second grain of each neighbour pair.
    pub pj: Vec<u32>,
    /// Periodic shifts (multiples of L).
    pub shift: Vec<i8>,
    /// Flattened contact histories (`History::LEN` values per pair).
    pub history: Vec<f64>,
    /// Flattened wall-contact histories (per grain).
    pub wall_history: Vec<f64>,
    /// Positions at the last neighbour-list build (the rebuild trigger).
    pub x_ref: Vec<DVec2>,
    /// Squared displacement allowances of the grains since that build.
    pub allow2: Vec<f64>,
    /// Peak overlap of each pair's current contact episode (diagnostics).
    pub peak: Vec<f64>,
    /// Approach speed at the first touch of each pair's current episode (diagnostics).
    pub approach: Vec<f64>,
    /// Contact diagnostics so far.
    pub contact_stats: ContactStats,
    /// List builds so far.
    pub builds: u64,
    /// Steps taken.
    pub step: u64,
    /// Simulated time.
    pub time: f64,
    /// Largest overlap of the last force evaluation.
    pub max_overlap: f64,
    /// Contacts of the last force evaluation.
    pub contacts: usize,
    /// Whether the stored forces belong to the stored state.
    pub forces_valid: bool,
}

/// FNV-1a (64 bit).
#[derive(Debug, Clone, Copy)]
pub struct Fnv(pub u64);

impl Default for Fnv {
    fn default() -> Self {
        Self::new()
    }
}

impl Fnv {
    /// The offset basis.
    pub fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    /// Hashes 8 bytes.
    pub fn u64(&mut self, v: u64) {
        for b in v.to_le_bytes() {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
}

/// Diagnostics of the current state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Diagnostics {
    /// Steps taken.
    pub step: u64,
    /// Simulated time (√(d/g̃)).
    pub time: f64,
    /// Translational kinetic energy (m g̃ d units with m = ρp d³).
    pub kinetic_translational: f64,
    /// Rotational kinetic energy.
    pub kinetic_rotational: f64,
    /// Elastic energy stored in contacts (models that define it).
    pub elastic: f64,
    /// Largest overlap in the last force evaluation (d). See [`Dem::contact_stats`] for the
    /// run maximum and the distribution at impacts.
    pub max_overlap: f64,
    /// Grain pairs in contact (wall contacts excluded).
    pub contacts: usize,
    /// Pairs in the neighbour list.
    pub neighbor_pairs: usize,
    /// Neighbour-list builds so far.
    pub list_builds: u64,
}

impl<M: ContactModel> Dem<M> {
    /// Diagnostics of the current state (energies summed in fixed chunks, deterministic).
    pub fn diagnostics(&self) -> Diagnostics {
        let g = &self.grains;
        let idx: Vec<usize> = (0..g.len()).collect();
        let (kt, kr) = idx
            .chunks(4096)
            .map(|c| {
                c.iter().fold((0.0, 0.0), |(a, b), &i| {
                    if g.inv_mass[i] == 0.0 {
                        return (a, b);
                    }
                    let inertia = 0.4 * g.mass[i] * g.radius[i] * g.radius[i];
                    (
                        a + 0.5 * g.mass[i] * g.vel[i].length_squared(),
                        b + 0.5 * inertia * g.spin[i] * g.spin[i],
                    )
                })
            })
            .fold((0.0, 0.0), |(a, b), (c, d)| (a + c, b + d));
        let mut elastic = 0.0;
        let mut contacts = 0usize;
        for k in 0..self.list.len() {
            let (i, j) = (self.list.pi[k] as usize, self.list.pj[k] as usize);
            let mut d = g.pos[j] - g.pos[i];
            d.x += self.list.shift[k] as f64 * self.params.length;
            let overlap = g.radius[i] + g.radius[j] - d.length();
            if overlap > 0.0 {
                elastic +=
                    self.model
                        .elastic_energy(&self.list.pair[k], overlap, &self.list.hist[k]);
                contacts += 1;
            }
        }
        Diagnostics {
            step: self.step,
            time: self.time,
            kinetic_translational: kt,
            kinetic_rotational: kr,
            elastic,
            max_overlap: self.max_overlap,
            contacts,
            neighbor_pairs: self.list.len(),
            list_builds: self.list.builds,
        }
    }

    /// Contact diagnostics accumulated since the simulation began (run maximum of the overlap,
    /// impact peak overlaps, glued-layer impacts, floor contacts, top hits).
    pub fn contact_stats(&self) -> &ContactStats {
        &self.stats
    }

    /// Starts the contact diagnostics afresh (e.g. once a bed has been prepared, so that a
    /// run's maximum overlap and glued-layer impacts are the run's, not the settling's).
    /// Diagnostics only: the dynamics do not read them.
    ///
    /// Contact episodes open at the reset stay open (their pairs still touch) but lose their
    /// approach speed and peak, so that when they end they are not counted as impacts with
    /// the settling's numbers (a grain launched off the grain it landed on while the bed
    /// settled would otherwise be one).
    pub fn reset_contact_stats(&mut self) {
        self.stats = ContactStats::default();
        for (p, a) in self.list.peak.iter_mut().zip(self.list.approach.iter_mut()) {
            if *p > 0.0 {
                *p = f32::MIN_POSITIVE;
                *a = 0.0;
            }
        }
    }

    /// Gravitational potential energy Σ m |g| z for a body acceleration `g` (internal units).
    pub fn potential_energy(&self, g: DVec2) -> f64 {
        let gr = &self.grains;
        (0..gr.len())
            .filter(|&i| gr.inv_mass[i] > 0.0)
            .map(|i| -gr.mass[i] * g.dot(gr.pos[i]))
            .sum()
    }

    /// FNV-1a hash of every grain's id, position, velocity and spin bits, in id order, and of
    /// the contact histories keyed by grain ids: equal hashes mean bitwise-equal states.
    pub fn state_hash(&self) -> u64 {
        let g = &self.grains;
        let mut h = Fnv::new();
        let mut order: Vec<usize> = (0..g.len()).collect();
        order.sort_unstable_by_key(|&i| g.id[i]);
        for &i in &order {
            h.u64(g.id[i] as u64);
            for v in [g.pos[i].x, g.pos[i].y, g.vel[i].x, g.vel[i].y, g.spin[i]] {
                h.u64(v.to_bits());
            }
        }
        for (a, b, vals) in self.contact_histories() {
            h.u64(a as u64);
            h.u64(b as u64);
            for v in vals {
                h.u64(v.to_bits());
            }
        }
        h.0
    }

    /// Non-default contact histories as (id_a, id_b, values) with id_a < id_b, sorted; wall
    /// contacts use id_b = u32::MAX.
    pub fn contact_histories(&self) -> Vec<(u32, u32, Vec<f64>)> {
        let g = &self.grains;
        let mut out = Vec::new();
        for k in 0..self.list.len() {
            if self.list.hist[k] != M::History::default() {
                let a = g.id[self.list.pi[k] as usize];
                let b = g.id[self.list.pj[k] as usize];
                let mut vals = Vec::with_capacity(M::History::LEN);
                self.list.hist[k].write(&mut vals);
                out.push((a.min(b), a.max(b), vals));
            }
        }
        for i in 0..g.len() {
            if self.wall_hist[i] != M::History::default() {
                let mut vals = Vec::new();
                self.wall_hist[i].write(&mut vals);
                out.push((g.id[i], u32::MAX, vals));
            }
        }
        out.sort_by_key(|x| (x.0, x.1));
        out
    }

    /// The complete state (grains, neighbour list with shifts and histories, wall histories,
    /// rebuild reference positions, diagnostics, clock), from which [`Dem::import_state`]
    /// continues bitwise identically.
    pub fn export_state(&self) -> DemState {
        let mut hist = Vec::with_capacity(self.list.len() * M::History::LEN);
        for h in &self.list.hist {
            h.write(&mut hist);
        }
        let mut wall = Vec::with_capacity(self.grains.len() * M::History::LEN);
        for h in &self.wall_hist {
            h.write(&mut wall);
        }
        DemState {
            grains: self.grains.clone(),
            pi: self.list.pi.clone(),
            pj: self.list.pj.clone(),
            shift: self.list.shift.clone(),
            history: hist,
            wall_history: wall,
            x_ref: self.x_ref.clone(),
            allow2: self.list.allow2.clone(),
            peak: self.list.peak.iter().map(|&v| v as f64).collect(),
            approach: self.list.approach.iter().map(|&v| v as f64).collect(),
            contact_stats: self.stats.clone(),
            builds: self.list.builds,
            step: self.step,
            time: self.time,
            max_overlap: self.max_overlap,
            contacts: self.contacts,
            forces_valid: self.forces_valid,
        }
    }

    /// Replaces the state by one from [`Dem::export_state`] (same model and parameters). The
    /// grains' external-force constants ([`Grains::ext`]) are derived data, not part of the
    /// state: set them again with [`Dem::set_external_constants`].
    pub fn import_state(&mut self, st: DemState) -> Result<(), DemError> {
        let n = st.grains.len();
        let np = st.pi.len();
        let hl = M::History::LEN;
        if !st.grains.consistent()
            || st.pj.len() != np
            || st.pi.windows(2).any(|w| w[1] < w[0])
            || st.shift.len() != np
            || st.history.len() != np * hl
            || st.wall_history.len() != n * hl
            || st.x_ref.len() != n
            || st.allow2.len() != n
            || st.peak.len() != np
            || st.approach.len() != np
            || st.pi.iter().chain(&st.pj).any(|&k| k as usize >= n)
        {
            return Err(DemError::Invalid {
                field: "state",
                value: n as f64,
                allowed: "inconsistent saved DEM state (wrong contact model or corrupted file)",
            });
        }
        let read = |v: &[f64], k: usize| M::History::read(&v[k * hl..(k + 1) * hl]);
        self.wall_pair = (0..n)
            .map(|i| self.model.pair(&st.grains.body(i), &Body::WALL))
            .collect();
        self.wall_hist = (0..n).map(|i| read(&st.wall_history, i)).collect();
        let mut list = NeighborList::<M> {
            hist: (0..np).map(|k| read(&st.history, k)).collect(),
            pi: st.pi,
            pj: st.pj,
            shift: st.shift,
            allow2: st.allow2,
            peak: st.peak.iter().map(|&v| v as f32).collect(),
            approach: st.approach.iter().map(|&v| v as f32).collect(),
            builds: st.builds,
            ..Default::default()
        };
        neighbor::finalize(&mut list, &self.model, &st.grains);
        self.list = list;
        self.forget_touching();
        self.grains = st.grains;
        self.acc = vec![Default::default(); n];
        self.x_ref = st.x_ref;
        self.stats = st.contact_stats;
        self.step = st.step;
        self.time = st.time;
        self.max_overlap = st.max_overlap;
        self.contacts = st.contacts;
        self.forces_valid = st.forces_valid;
        Ok(())
    }
}
