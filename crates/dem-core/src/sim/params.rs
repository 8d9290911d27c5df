//! Domain and numerical parameters of the DEM.

use serde::{Deserialize, Serialize};

use crate::DemError;

/// Domain and numerical parameters, lengths in d, times in √(d/g̃).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DemParams {
    /// Periodic length L of the domain in x (d). Default 100.
    pub length: f64,
    /// Height H of the reflective top (d). Default 100.
    pub height: f64,
    /// Time step as a fraction of the shortest binary contact time: dt = t_c/N (N ≥ 10,
    /// default 50; the time step is reported by [`crate::Dem::dt`]). The dashpot force jumps to
    /// c_n v at first touch, which costs an impulse error ~2ζπ/N: 0.4 % at e = 0.9 with
    /// N = 50; use N ≥ 200 for e ≈ 0.5 and N ≥ 1000 for e ≈ 0.1 if e must hold to 1 %.
    pub steps_per_contact: f64,
    /// Explicit time step (√(d/g̃)), overriding `steps_per_contact`.
    pub dt: Option<f64>,
    /// Verlet skin (d). Default 0.2.
    pub skin: f64,
    /// Re-sort the grains spatially every this many neighbour-list builds (0: never).
    pub sort_every: u64,
    /// A flat frictional wall at z = 0 under the glued layer (safety net). Default on.
    pub bottom_wall: bool,
    /// Largest overlap (relative to d) tolerated; beyond it the run stops as unstable.
    /// Default 0.5.
    pub overlap_limit: f64,
}

impl Default for DemParams {
    fn default() -> Self {
        Self {
            length: 100.0,
            height: 100.0,
            steps_per_contact: 50.0,
            dt: None,
            skin: 0.2,
            sort_every: 10,
            bottom_wall: true,
            overlap_limit: 0.5,
        }
    }
}

impl DemParams {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), DemError> {
        let bad = |field, value, allowed| {
            Err(DemError::Invalid {
                field,
                value,
                allowed,
            })
        };
        if !(self.length.is_finite() && self.length > 0.0) {
            return bad("length", self.length, "must be a finite number > 0 (d)");
        }
        if !(self.height.is_finite() && self.height > 0.0) {
            return bad("height", self.height, "must be a finite number > 0 (d)");
        }
        if !(self.steps_per_contact.is_finite() && self.steps_per_contact >= 10.0) {
            return bad(
                "steps_per_contact",
                self.steps_per_contact,
                "must be >= 10 (dt = t_c/N)",
            );
        }
        if let Some(dt) = self.dt
            && !(dt.is_finite() && dt > 0.0)
        {
            return bad("dt", dt, "must be a finite number > 0");
        }
        if !(self.skin.is_finite() && self.skin > 0.0) {
            return bad("skin", self.skin, "must be a finite number > 0 (d)");
        }
        if !(self.overlap_limit.is_finite() && self.overlap_limit > 0.0) {
            return bad(
                "overlap_limit",
                self.overlap_limit,
                "must be a finite number > 0 (d)",
            );
        }
        Ok(())
    }
}
