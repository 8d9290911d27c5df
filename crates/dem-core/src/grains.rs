//! Grain state in columns (structure of arrays).

use glam::DVec2;

use crate::contact::Body;

/// Grain state, one entry per grain in every column. Positions are (x, z) with z vertical;
/// `spin` is the angular velocity about y (right-handed x, y, z). Masses and moments of
/// inertia are those of spheres of density 1 (internal units: ρp = d = 1).
///
/// Glued grains have `inv_mass = inv_inertia = 0`: they never move but take part in
/// contacts. Use [`Grains::push`] to keep the columns consistent.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Grains {
    /// Stable identifier (kept through spatial re-sorting).
    pub id: Vec<u32>,
    /// Position (x, z).
    pub pos: Vec<DVec2>,
    /// Velocity (v_x, v_z) at the end of the last step (during a run the integrator keeps the
    /// velocity its dashpots see here: v(n+½), or the step average with a velocity-dependent
    /// force).
    pub vel: Vec<DVec2>,
    /// With a velocity-dependent force: the velocity at the end of the current step before
    /// the trapezoidal correction (integrator scratch, not part of the state).
    pub vel_end: Vec<DVec2>,
    /// Angular velocity ω_y.
    pub spin: Vec<f64>,
    /// Radius.
    pub radius: Vec<f64>,
    /// Mass (π/6) d³ (also for glued grains).
    pub mass: Vec<f64>,
    /// 1/mass, 0 for glued grains.
    pub inv_mass: Vec<f64>,
    /// 1/(2/5 m r²), 0 for glued grains.
    pub inv_inertia: Vec<f64>,
    /// Contact force of the last force evaluation.
    pub force: Vec<DVec2>,
    /// Contact torque about y of the last force evaluation.
    pub torque: Vec<f64>,
    /// Constants of the external force for this grain (e.g. its drag coefficients: see
    /// [`crate::Dem::set_external_constants`]); opaque to the DEM, carried through re-sorting.
    pub ext: Vec<[f64; 4]>,
    /// Velocity change by non-contact forces accumulated since the last
    /// [`Grains::take_external_accumulator`] (only when recorded).
    pub external_dv_accum: Vec<DVec2>,
}

impl Grains {
    /// Number of grains.
    pub fn len(&self) -> usize {
        self.pos.len()
    }
    /// True if there are no grains.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Adds a grain of diameter `diameter`; `glued` grains are immobile.
    pub fn push(&mut self, id: u32, pos: DVec2, vel: DVec2, spin: f64, diameter: f64, glued: bool) {
        let r = 0.5 * diameter;
        let m = std::f64::consts::FRAC_PI_6 * diameter.powi(3);
        self.id.push(id);
        self.pos.push(pos);
        self.vel.push(if glued { DVec2::ZERO } else { vel });
        self.vel_end.push(DVec2::ZERO);
        self.ext.push([0.0; 4]);
        self.spin.push(if glued { 0.0 } else { spin });
        self.radius.push(r);
        self.mass.push(m);
        self.inv_mass.push(if glued { 0.0 } else { 1.0 / m });
        self.inv_inertia
            .push(if glued { 0.0 } else { 1.0 / (0.4 * m * r * r) });
        self.force.push(DVec2::ZERO);
        self.torque.push(0.0);
        self.external_dv_accum.push(DVec2::ZERO);
    }

    /// Whether grain `i` is glued (immobile).
    #[inline]
    pub fn is_glued(&self, i: usize) -> bool {
        self.inv_mass[i] == 0.0
    }

    /// The contact-model view of grain `i`.
    #[inline]
    pub fn body(&self, i: usize) -> Body {
        Body {
            radius: self.radius[i],
            inv_mass: self.inv_mass[i],
        }
    }

    /// Largest radius (0 without grains).
    pub fn max_radius(&self) -> f64 {
        self.radius.iter().copied().fold(0.0, f64::max)
    }

    /// Number of glued grains.
    pub fn glued_count(&self) -> usize {
        self.inv_mass.iter().filter(|&&m| m == 0.0).count()
    }

    /// Returns and zeroes the accumulated non-contact velocity changes.
    pub fn take_external_accumulator(&mut self) -> Vec<DVec2> {
        let n = self.len();
        std::mem::replace(&mut self.external_dv_accum, vec![DVec2::ZERO; n])
    }

    /// Reorders every column by `order` (new index k takes old index `order[k]`).
    pub(crate) fn permute(&mut self, order: &[usize]) {
        fn apply<T: Copy>(v: &mut Vec<T>, order: &[usize]) {
            let old = std::mem::take(v);
            *v = order.iter().map(|&k| old[k]).collect();
        }
        apply(&mut self.id, order);
        apply(&mut self.pos, order);
        apply(&mut self.vel, order);
        apply(&mut self.vel_end, order);
        apply(&mut self.ext, order);
        apply(&mut self.spin, order);
        apply(&mut self.radius, order);
        apply(&mut self.mass, order);
        apply(&mut self.inv_mass, order);
        apply(&mut self.inv_inertia, order);
        apply(&mut self.force, order);
        apply(&mut self.torque, order);
        apply(&mut self.external_dv_accum, order);
    }

    /// Checks that every column has the same length.
    pub fn consistent(&self) -> bool {
        let n = self.len();
        [
            self.id.len(),
            self.vel.len(),
            self.vel_end.len(),
            self.ext.len(),
            self.spin.len(),
            self.radius.len(),
            self.mass.len(),
            self.inv_mass.len(),
            self.inv_inertia.len(),
            self.force.len(),
            self.torque.len(),
            self.external_dv_accum.len(),
        ]
        .iter()
        .all(|&l| l == n)
    }
}
