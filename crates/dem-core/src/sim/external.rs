//! Non-contact forces on grains: a constant body acceleration plus an optional
//! velocity-dependent part (drag) that the integrator solves together with the other forces.

use glam::DVec2;

/// What a non-contact force needs to know about a grain.
#[derive(Debug, Clone, Copy, Default)]
pub struct GrainRef {
    /// Index in the columns (changes when grains are re-sorted).
    pub index: usize,
    /// Position (x, z) at the start of the step.
    pub pos: DVec2,
    /// Velocity at the start of the step.
    pub vel: DVec2,
    /// Radius.
    pub radius: f64,
    /// The grain's constants owned by the external force ([`crate::Grains::ext`]), e.g. the
    /// drag law's per-grain coefficients.
    pub ext: [f64; 4],
}

/// The velocity-dependent force's share of one step (see [`ExternalForce::flow`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Flow {
    /// v(dt) − v(0) − a dt: the velocity change due to the velocity-dependent force over the
    /// step, with a the constant acceleration by all other forces.
    pub dv: DVec2,
    /// (1/dt)∫v dt − v(0) − a dt/2: its share of the step-averaged velocity.
    pub dv_mean: DVec2,
}

/// Non-contact forces on grains: a constant body acceleration (gravity with buoyancy) and,
/// when [`ExternalForce::DRAG`] is set, a velocity-dependent force (e.g. fluid drag) that the
/// integrator solves **together with** the contact forces of the step.
///
/// The step then reads (x, v, a_c at the step's start; a_c = contacts/m + body acceleration):
///
/// * `flow` integrates dv/dt = a_c + f(v) over dt with a_c held constant and returns the
///   drag's shares of v(dt) and of the mean velocity v̄;
/// * x ← x + v̄ dt;
/// * contact forces at the new positions (with v̄ in the dashpots);
/// * v ← v(dt) + (a_c,new − a_c) dt/2 (the trapezoidal correction for the change of the
///   contact force over the step).
///
/// Without a velocity-dependent force this is exactly velocity Verlet; with it, a grain held
/// by a *constant* contact force receives exactly the drag impulse F dt per step, and a
/// settling grain follows the law's own solution to the accuracy stated in
/// `saltus_drag_laws::integrate`.
///
/// The correction weights the change of the contact force by ½, as velocity Verlet does,
/// not by the drag-relaxed weight φ₂(−x) = ∫₀¹ e^{−x(1−θ)} θ dθ that a force varying linearly
/// over the step would get inside the exponential step. The two agree to O(x) (x = dt/τ_p: ~10⁻⁵ in saltation,
/// where a contact's force changes over ~20 steps), so the extra error is O(x dt Δa_c), the
/// same order as Verlet's own; for x ≳ 1 a contact whose force changes within one step is
/// integrated only to first order in that change. The drag impulse handed to the fluid is
/// the exponential step's, so the exchange stays exact either way.
pub trait ExternalForce: Sync {
    /// Whether [`ExternalForce::flow`] is called (skip it when false: plain velocity Verlet).
    const DRAG: bool;
    /// Whether the velocity change by the velocity-dependent force is accumulated per grain
    /// in [`crate::Grains::external_dv_accum`] (e.g. for the fluid's momentum exchange).
    const RECORD: bool;
    /// The constant body acceleration (e.g. (0, −g̃)).
    fn body_acceleration(&self) -> DVec2;
    /// The velocity-dependent force's share of a step of length `dt` for a grain at the
    /// step's start, under the constant acceleration `a_other` by all other forces. Must be
    /// stable for any `dt`.
    fn flow(&self, grain: GrainRef, a_other: DVec2, dt: f64) -> Flow;

    /// [`ExternalForce::flow`] for a block of grains, as columns: lane k of `lanes` is the
    /// k-th grain of the block (k < `n` ≤ [`FLOW_BLOCK`]; glued grains included, flagged in
    /// [`FlowLanes::mobile`]), and `out` lane k receives its flow. Lanes of glued grains may
    /// be left as they are or filled with anything: the grain pass never reads them. An
    /// implementation may evaluate the block in lanes (SIMD) but must return **bitwise**
    /// what `flow` returns for each mobile grain ([`FlowLanes::grain`]), so that a run does not
    /// depend on how grains fall into blocks. The default calls `flow` per mobile grain.
    #[inline]
    fn flow_lanes(&self, lanes: &FlowLanes, n: usize, dt: f64, out: &mut FlowOut) {
        for k in 0..n.min(FLOW_BLOCK) {
            if lanes.mobile[k] {
                out.set(k, self.flow(lanes.grain(k), lanes.a_other(k), dt));
            }
        }
    }
}

/// Most grains per call of [`ExternalForce::flow_lanes`] from the grain pass.
pub const FLOW_BLOCK: usize = 64;

/// The grains of one block of the grain pass, as columns (one lane per grain, so that an
/// [`ExternalForce::flow_lanes`] can hand the columns as they are to a kernel that runs the
/// lanes in SIMD registers): what a [`GrainRef`] holds, plus the acceleration by all other
/// forces.
#[derive(Debug, Clone, Copy)]
pub struct FlowLanes {
    /// Column index of lane 0 ([`GrainRef::index`] of lane k is `first + k`).
    pub first: usize,
    /// Position at the step start, x.
    pub x: [f64; FLOW_BLOCK],
    /// Position at the step start, z.
    pub z: [f64; FLOW_BLOCK],
    /// Velocity at the step start, x.
    pub vx: [f64; FLOW_BLOCK],
    /// Velocity at the step start, z.
    pub vz: [f64; FLOW_BLOCK],
    /// Acceleration by all other forces (constant over the step), x.
    pub ax: [f64; FLOW_BLOCK],
    /// Acceleration by all other forces, z.
    pub az: [f64; FLOW_BLOCK],
    /// Radius.
    pub radius: [f64; FLOW_BLOCK],
    /// The grains' external-force constants by constant: `ext[j][k]` is
    /// [`GrainRef::ext`]`[j]` of lane k.
    pub ext: [[f64; FLOW_BLOCK]; 4],
    /// Whether the grain is mobile (glued grains feel no flow).
    pub mobile: [bool; FLOW_BLOCK],
}

impl Default for FlowLanes {
    fn default() -> Self {
        Self {
            first: 0,
            x: [0.0; FLOW_BLOCK],
            z: [0.0; FLOW_BLOCK],
            vx: [0.0; FLOW_BLOCK],
            vz: [0.0; FLOW_BLOCK],
            ax: [0.0; FLOW_BLOCK],
            az: [0.0; FLOW_BLOCK],
            radius: [0.0; FLOW_BLOCK],
            ext: [[0.0; FLOW_BLOCK]; 4],
            mobile: [false; FLOW_BLOCK],
        }
    }
}

impl FlowLanes {
    /// Lane `k` as a [`GrainRef`] (what [`ExternalForce::flow`] takes).
    #[inline(always)]
    pub fn grain(&self, k: usize) -> GrainRef {
        GrainRef {
            index: self.first + k,
            pos: DVec2::new(self.x[k], self.z[k]),
            vel: DVec2::new(self.vx[k], self.vz[k]),
            radius: self.radius[k],
            ext: [
                self.ext[0][k],
                self.ext[1][k],
                self.ext[2][k],
                self.ext[3][k],
            ],
        }
    }

    /// The acceleration by all other forces of lane `k`.
    #[inline(always)]
    pub fn a_other(&self, k: usize) -> DVec2 {
        DVec2::new(self.ax[k], self.az[k])
    }

    /// Sets lane `k` to grain `g` (called by the grain pass). A lane's index is not stored
    /// but derived, `first + k`: `g.index` must be that.
    #[inline(always)]
    pub fn set(&mut self, k: usize, g: GrainRef, a_other: DVec2, mobile: bool) {
        debug_assert_eq!(
            g.index,
            self.first + k,
            "lane {k} of a block from {}",
            self.first
        );
        self.x[k] = g.pos.x;
        self.z[k] = g.pos.y;
        self.vx[k] = g.vel.x;
        self.vz[k] = g.vel.y;
        self.ax[k] = a_other.x;
        self.az[k] = a_other.y;
        self.radius[k] = g.radius;
        for (col, &e) in self.ext.iter_mut().zip(&g.ext) {
            col[k] = e;
        }
        self.mobile[k] = mobile;
    }
}

/// The flows of one block ([`ExternalForce::flow_lanes`]), as columns.
#[derive(Debug, Clone, Copy)]
pub struct FlowOut {
    /// [`Flow::dv`], x.
    pub dv_x: [f64; FLOW_BLOCK],
    /// [`Flow::dv`], z.
    pub dv_z: [f64; FLOW_BLOCK],
    /// [`Flow::dv_mean`], x.
    pub mean_x: [f64; FLOW_BLOCK],
    /// [`Flow::dv_mean`], z.
    pub mean_z: [f64; FLOW_BLOCK],
}

impl Default for FlowOut {
    fn default() -> Self {
        Self {
            dv_x: [0.0; FLOW_BLOCK],
            dv_z: [0.0; FLOW_BLOCK],
            mean_x: [0.0; FLOW_BLOCK],
            mean_z: [0.0; FLOW_BLOCK],
        }
    }
}

impl FlowOut {
    /// Sets lane `k`.
    #[inline(always)]
    pub fn set(&mut self, k: usize, f: Flow) {
        self.dv_x[k] = f.dv.x;
        self.dv_z[k] = f.dv.y;
        self.mean_x[k] = f.dv_mean.x;
        self.mean_z[k] = f.dv_mean.y;
    }

    /// Lane `k`.
    #[inline(always)]
    pub fn get(&self, k: usize) -> Flow {
        Flow {
            dv: DVec2::new(self.dv_x[k], self.dv_z[k]),
            dv_mean: DVec2::new(self.mean_x[k], self.mean_z[k]),
        }
    }
}

/// Gravity only (buoyancy-reduced, internal units: |g̃| = 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gravity(pub DVec2);

impl Default for Gravity {
    fn default() -> Self {
        Gravity(DVec2::new(0.0, -1.0))
    }
}

impl ExternalForce for Gravity {
    const DRAG: bool = false;
    const RECORD: bool = false;
    #[inline]
    fn body_acceleration(&self) -> DVec2 {
        self.0
    }
    #[inline]
    fn flow(&self, _grain: GrainRef, _a: DVec2, _dt: f64) -> Flow {
        Flow::default()
    }
}

/// A linear, isotropic damping dv/dt = a − γ v toward rest (γ in 1/time), solved exactly
/// with a constant: dv = (a/γ − v)(1 − e^{−γdt}) − a dt and the matching mean. A numerical aid
/// for settling beds ([`crate::bed::BedSpec::damping`]), also a small worked example of
/// [`ExternalForce`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearDamping {
    /// Body acceleration.
    pub g: DVec2,
    /// Damping rate γ ≥ 0.
    pub rate: f64,
}

impl ExternalForce for LinearDamping {
    const DRAG: bool = true;
    const RECORD: bool = false;
    fn body_acceleration(&self) -> DVec2 {
        self.g
    }
    fn flow(&self, g: GrainRef, a: DVec2, dt: f64) -> Flow {
        let x = self.rate * dt;
        if x == 0.0 {
            return Flow::default();
        }
        // φ₁(−x) = (1 − e^{−x})/x, φ₂(−x) = (e^{−x} − 1 + x)/x²
        let em1 = (-x).exp_m1();
        let phi1 = -em1 / x;
        let phi2 = if x < 1e-4 {
            0.5 - x / 6.0 + x * x / 24.0
        } else {
            (em1 + x) / (x * x)
        };
        // relative velocity to rest: y = −v; F = −a − γ y = −a + γ v
        Flow {
            dv: dt * ((phi1 - 1.0) * a - phi1 * self.rate * g.vel),
            dv_mean: dt * ((phi2 - 0.5) * a - phi2 * self.rate * g.vel),
        }
    }
}
