//! Drag integrated **together with the other forces** over a time step.
//!
//! Over one DEM step a grain obeys
//!
//! dv/dt = a + A(u − v),
//!
//! with `a` the acceleration by every other force (contacts, gravity with buoyancy) held
//! constant over the step, `u` the fluid velocity at the grain held fixed, and
//! A(y) = y φ(|y|) the drag acceleration at the relative velocity y = u − v (φ(w) = a(w)/w, with
//! a(w) = |F|/m the drag acceleration magnitude). Writing the relative velocity
//! y(t) = u − v(t), the step solves
//!
//! dy/dt = −a − A(y).
//!
//! [`drag_step`] returns the drag's share of the velocity change, v(dt) − v(0) − a dt, and of
//! the step-averaged velocity, (1/dt)∫v dt − v(0) − a dt/2: a DEM integrator adds `a dt` and
//! `a dt/2` itself and drifts with the averaged velocity.
//!
//! **Method.** One exponential Rosenbrock–Euler step (Hochbruck, Ostermann & Schweitzer 2009)
//! linearised at the step's start: with J = ∂A/∂y = φ I + φ′ w n nᵀ (n = y/|y|), the drag
//! relaxes the component of F = −a − A(y₀) along n at the rate λ∥ = da/dw and the
//! perpendicular one at λ⊥ = φ, so that
//!
//! y(t) ≈ y₀ + t [φ₁(−λ∥t) F∥ + φ₁(−λ⊥t) F⊥],  φ₁(z) = (eᶻ − 1)/z,
//!
//! and the mean over the step uses φ₂(z) = (eᶻ − 1 − z)/z². This is
//!
//! * **exact for linear (Stokes) drag** for any dt/τ_p, with any constant `a`;
//! * **exact at equilibrium**: if `a` balances the drag (a held grain, a grain at its
//!   terminal velocity) nothing changes and the drag impulse is exactly F dt;
//! * second order in the nonlinearity of a(w) otherwise (one linearisation per step).
//!
//! It is *not* exact for nonlinear drag away from equilibrium: there the accuracy is that of
//! the path taken.
//!
//! **Fast path.** When x = dt max(λ∥, λ⊥) is below [`FAST_PATH_X`] (every grain of a
//! saltation run: x ~ 10⁻⁵) the φ functions are evaluated by their series (truncation
//! < 10⁻¹⁸ relative) and the step is one evaluation of the law. Its error is the ERE's own,
//! measured against a 1000-substep reference at x = 0.9·10⁻³ (`tests/integrate.rs`,
//! `fast_path_against_a_fine_reference`): in flight ~5·10⁻⁸ of the step's drag impulse,
//! falling as x² (~10⁻¹² at x = 10⁻⁵); under a contact force of ~360 g̃ up to 0.5 % of the drag
//! impulse, and 18–30 % when the relative velocity starts at 0 (a(w) of the standard and
//! Knudsen laws grows as √w there), which is ≤ 4.4·10⁻⁵ of the step's velocity change |a| dt;
//! settling from rest at dt/τ_p = 10⁻⁴ stays within 2·10⁻⁷ of the exact solution. Laws
//! linear in w (Stokes, and the C_d∞ = 0 laws at these speeds) are exact to round-off.
//!
//! **Adaptive path.** Above it (stiff, viscous conditions), the step is cut adaptively: each
//! piece is checked against two half pieces (step doubling), accepted when their difference
//! is below [`ADAPTIVE_TOLERANCE`] relative to |y| + |a| h, and improved by Richardson
//! extrapolation (third order). Against the Gauss–Legendre quadrature of the exact settling
//! solution from rest, it stays within 4·10⁻⁹ relative (velocity) for dt/τ_p = 0.01…10 and
//! every law (`tests/integrate.rs`, `settling_from_rest_*`).

use glam::DVec2;

use crate::DragLaw;

/// Below this x = dt · max(λ∥, λ⊥) a step uses the series of the φ functions in one
/// evaluation of the law (the accuracy of that one ERE step is in the module documentation).
pub const FAST_PATH_X: f64 = 1e-3;

/// Local tolerance of the adaptive path, relative to |y| + |a| h.
pub const ADAPTIVE_TOLERANCE: f64 = 1e-8;

/// Constants of a drag law for one grain in one fluid, computed once per grain by
/// [`DragLaw::grain_constants`] so that [`DragLaw::rates`] needs no divisions, square roots of
/// constants or exponentials per step. Their meaning belongs to the law.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GrainConstants(pub [f64; 4]);

/// Drag rates at a relative speed w: the drag acceleration per unit relative speed
/// φ = a(w)/w (the rate across the relative velocity) and the slope λ = da/dw (the rate along
/// it), both ≥ 0, in 1/time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DragRates {
    /// φ = a(w)/w.
    pub phi: f64,
    /// λ∥ = da/dw.
    pub slope: f64,
}

/// The drag's share of one step (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DragStep {
    /// v(dt) − v(0) − a dt: the velocity change by drag over the step (the grain's drag
    /// impulse per unit mass; the fluid receives exactly minus this momentum).
    pub dv: DVec2,
    /// (1/dt)∫₀^dt v dt′ − v(0) − a dt/2: the drag's share of the step-averaged velocity.
    pub dv_mean: DVec2,
}

/// e₁(x) = φ₁(−x) − 1 and e₂(x) = φ₂(−x) − ½ by their series, five terms each (for
/// x < [`FAST_PATH_X`] the truncation is below x⁵/2520 < 10⁻¹⁸ relative), evaluated in
/// Estrin's form (x, x², x⁴ independently, then short products) to keep the dependency chain
/// of a grain's step short.
#[inline(always)]
fn e12_series(x: f64) -> (f64, f64) {
    let x2 = x * x;
    let x4 = x2 * x2;
    // e₁ = −x/2 + x²/6 − x³/24 + x⁴/120 − x⁵/720
    let e1 = x * (-0.5 + x * (1.0 / 6.0)) + x2 * x * (-1.0 / 24.0 + x * (1.0 / 120.0))
        - x4 * x * (1.0 / 720.0);
    // e₂ = −x/6 + x²/24 − x³/120 + x⁴/720 − x⁵/5040
    let e2 = x * (-1.0 / 6.0 + x * (1.0 / 24.0)) + x2 * x * (-1.0 / 120.0 + x * (1.0 / 720.0))
        - x4 * x * (1.0 / 5040.0);
    (e1, e2)
}

/// e₁(x), e₂(x) for any x ≥ 0, accurate to a few ulps: the alternating series below x = 1
/// (terms fall as x^k/(k+2)!: 18 terms leave < 10⁻¹⁷ relative, and no cancellation between
/// e^{−x} − 1 and x), closed forms above (where |e^{−x} − 1| < 1 ≤ x bounds the cancellation
/// in e^{−x} − 1 + x to a few ulps).
fn e12(x: f64) -> (f64, f64) {
    if x < 1.0 {
        let mut e1 = 0.0;
        let mut e2 = 0.0;
        // Σ_{k≥1} (−x)^k/(k+1)!  and  Σ_{k≥1} (−x)^k/(k+2)!
        let mut p = 1.0;
        let mut f1 = 1.0; // (k+1)!
        let mut f2 = 2.0; // (k+2)!
        for k in 1..=18 {
            p *= -x;
            f1 *= (k + 1) as f64;
            f2 *= (k + 2) as f64;
            e1 += p / f1;
            e2 += p / f2;
        }
        (e1, e2)
    } else {
        let em1 = (-x).exp_m1(); // e^{−x} − 1
        let phi1 = -em1 / x;
        let phi2 = (em1 + x) / (x * x);
        (phi1 - 1.0, phi2 - 0.5)
    }
}

/// One exponential Rosenbrock–Euler step with the given φ-function values.
#[inline(always)]
fn ere(
    y0: DVec2,
    w2: f64,
    a: DVec2,
    r: DragRates,
    t: f64,
    par: (f64, f64),
    perp: (f64, f64),
) -> DragStep {
    ere_finish(y0, w2, a, r, t, par, perp, ere_ratio(y0, w2, a, r))
}

/// The first half of [`ere`]: F·y₀/|y₀|² with F = −a − A(y₀), the length of F's component
/// along y₀ in units of y₀ (its one division). Apart so that the block kernel can run it
/// over all lanes in a loop of its own ([`drag_steps_fast`]).
#[inline(always)]
fn ere_ratio(y0: DVec2, w2: f64, a: DVec2, r: DragRates) -> f64 {
    let f = -a - r.phi * y0;
    f.dot(y0) / w2
}

/// The rest of [`ere`], from `q` = [`ere_ratio`].
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn ere_finish(
    y0: DVec2,
    w2: f64,
    a: DVec2,
    r: DragRates,
    t: f64,
    par: (f64, f64),
    perp: (f64, f64),
    q: f64,
) -> DragStep {
    // component of F along y₀ (none when y₀ = 0: the Jacobian is then isotropic, φ I);
    // selected after the division rather than branched around it, so that a block of
    // grains runs without a branch ([`drag_steps_fast`])
    let proj = y0 * q;
    let f_par = DVec2::select(glam::BVec2::splat(w2 > 0.0), proj, DVec2::ZERO);
    let py = r.phi * y0;
    let (e1p, e2p) = par;
    let (e1o, e2o) = perp;
    DragStep {
        dv: t * (e1o * a + (1.0 + e1o) * py - (e1p - e1o) * f_par),
        dv_mean: t * (e2o * a + (0.5 + e2o) * py - (e2p - e2o) * f_par),
    }
}

/// The drag's share of one step of dv/dt = a + A(u − v) in a uniform fluid, from relative
/// velocity `y0` = u − v(0) with constant `a`, over `dt` (see the module documentation), for
/// a grain with constants `c` of `law`.
#[inline(always)]
pub fn drag_step<L: DragLaw + ?Sized>(
    law: &L,
    c: &GrainConstants,
    y0: DVec2,
    a: DVec2,
    dt: f64,
) -> DragStep {
    drag_step_in_profile(law, c, -y0, a, dt, 0.0, |_| 0.0)
}

/// The drag's share of one step for a grain with velocity `v0` at height z₀ in a fluid whose
/// velocity varies with height: `u_mid` is the fluid velocity at the predicted mid-step
/// height z₀ + v_z dt/2 and `profile(ζ)` the fluid velocity at z₀ + ζ.
///
/// The fast path holds `u_mid` over the step (second order in dt for a grain crossing a shear
/// flow). The adaptive path follows the grain through the profile: every piece takes the fluid
/// velocity at its own predicted mid-height, and the step-doubling error estimate and
/// extrapolation then account for the shear too, so that a grain falling through a shear flow
/// at dt/τ_p ≫ 1 keeps its lag behind the fluid.
#[inline(always)]
pub fn drag_step_in_profile<L: DragLaw + ?Sized, P: Fn(f64) -> f64>(
    law: &L,
    c: &GrainConstants,
    v0: DVec2,
    a: DVec2,
    dt: f64,
    u_mid: f64,
    profile: P,
) -> DragStep {
    let y0 = DVec2::new(u_mid - v0.x, -v0.y);
    let w2 = y0.length_squared();
    let r = law.rates(w2.sqrt(), c);
    let xp = r.slope * dt;
    let xo = r.phi * dt;
    if xp.max(xo) < FAST_PATH_X {
        ere(y0, w2, a, r, dt, e12_series(xp), e12_series(xo))
    } else {
        adaptive(law, c, v0, a, dt, &profile)
    }
}

/// Grains per block of [`drag_steps_fast`].
pub const BLOCK: usize = 64;

/// The inputs of [`drag_steps_fast`], one lane per grain, as columns (so that the lanes'
/// arithmetic can run in SIMD registers: every field is a contiguous column, the grain
/// constants too).
#[derive(Debug, Clone, Copy)]
pub struct Lanes {
    /// Grain velocity v(0), x and z components.
    pub vx: [f64; BLOCK],
    /// See `vx`.
    pub vz: [f64; BLOCK],
    /// Acceleration by all other forces, x and z components.
    pub ax: [f64; BLOCK],
    /// See `ax`.
    pub az: [f64; BLOCK],
    /// Fluid velocity at the predicted mid-step height.
    pub u_mid: [f64; BLOCK],
    /// The grains' constants of the law, by constant: `c[j][k]` is `GrainConstants.0[j]` of
    /// lane k.
    pub c: [[f64; BLOCK]; 4],
}

impl Default for Lanes {
    fn default() -> Self {
        Self {
            vx: [0.0; BLOCK],
            vz: [0.0; BLOCK],
            ax: [0.0; BLOCK],
            az: [0.0; BLOCK],
            u_mid: [0.0; BLOCK],
            c: [[0.0; BLOCK]; 4],
        }
    }
}

impl Lanes {
    /// Sets lane `k` to a grain with velocity `v`, acceleration by other forces `a`, fluid
    /// velocity `u_mid` at its predicted mid-step height and constants `c`.
    #[inline(always)]
    pub fn set(&mut self, k: usize, v: DVec2, a: DVec2, u_mid: f64, c: &GrainConstants) {
        self.vx[k] = v.x;
        self.vz[k] = v.y;
        self.ax[k] = a.x;
        self.az[k] = a.y;
        self.u_mid[k] = u_mid;
        for (col, &cj) in self.c.iter_mut().zip(&c.0) {
            col[k] = cj;
        }
    }
}

/// The outputs of [`drag_steps_fast`], as columns: lane k holds the [`DragStep`] of grain k
/// where `fast[k]` is set.
#[derive(Debug, Clone, Copy)]
pub struct LaneSteps {
    /// [`DragStep::dv`], x and z components.
    pub dv_x: [f64; BLOCK],
    /// See `dv_x`.
    pub dv_z: [f64; BLOCK],
    /// [`DragStep::dv_mean`], x and z components.
    pub mean_x: [f64; BLOCK],
    /// See `mean_x`.
    pub mean_z: [f64; BLOCK],
    /// Whether the lane took the fast path (x < [`FAST_PATH_X`]); where not, its step is
    /// meaningless and the grain needs [`drag_step_in_profile`].
    pub fast: [bool; BLOCK],
}

impl Default for LaneSteps {
    fn default() -> Self {
        Self {
            dv_x: [0.0; BLOCK],
            dv_z: [0.0; BLOCK],
            mean_x: [0.0; BLOCK],
            mean_z: [0.0; BLOCK],
            fast: [false; BLOCK],
        }
    }
}

impl LaneSteps {
    /// The step of lane `k` (meaningful where `fast[k]`).
    #[inline(always)]
    pub fn get(&self, k: usize) -> DragStep {
        DragStep {
            dv: DVec2::new(self.dv_x[k], self.dv_z[k]),
            dv_mean: DVec2::new(self.mean_x[k], self.mean_z[k]),
        }
    }
}

/// The inputs of [`drag_steps_fast`]: the columns of [`Lanes`], borrowed (so that a caller
/// holding its grains as columns already hands them over without a copy).
#[derive(Debug, Clone, Copy)]
pub struct LaneRefs<'a> {
    /// Grain velocity v(0), x.
    pub vx: &'a [f64; BLOCK],
    /// Grain velocity v(0), z.
    pub vz: &'a [f64; BLOCK],
    /// Acceleration by all other forces, x.
    pub ax: &'a [f64; BLOCK],
    /// Acceleration by all other forces, z.
    pub az: &'a [f64; BLOCK],
    /// Fluid velocity at the predicted mid-step height.
    pub u_mid: &'a [f64; BLOCK],
    /// The grains' constants of the law, by constant (as [`Lanes::c`]).
    pub c: &'a [[f64; BLOCK]; 4],
}

/// The outputs of [`drag_steps_fast`]: the columns of [`LaneSteps`], borrowed.
#[derive(Debug)]
pub struct LaneOut<'a> {
    /// [`DragStep::dv`], x.
    pub dv_x: &'a mut [f64; BLOCK],
    /// [`DragStep::dv`], z.
    pub dv_z: &'a mut [f64; BLOCK],
    /// [`DragStep::dv_mean`], x.
    pub mean_x: &'a mut [f64; BLOCK],
    /// [`DragStep::dv_mean`], z.
    pub mean_z: &'a mut [f64; BLOCK],
    /// Whether the lane took the fast path (as [`LaneSteps::fast`]).
    pub fast: &'a mut [bool; BLOCK],
}

impl Lanes {
    /// The columns, borrowed.
    #[inline(always)]
    pub fn refs(&self) -> LaneRefs<'_> {
        LaneRefs {
            vx: &self.vx,
            vz: &self.vz,
            ax: &self.ax,
            az: &self.az,
            u_mid: &self.u_mid,
            c: &self.c,
        }
    }
}

impl LaneSteps {
    /// The columns, borrowed for writing.
    #[inline(always)]
    pub fn refs_mut(&mut self) -> LaneOut<'_> {
        LaneOut {
            dv_x: &mut self.dv_x,
            dv_z: &mut self.dv_z,
            mean_x: &mut self.mean_x,
            mean_z: &mut self.mean_z,
            fast: &mut self.fast,
        }
    }
}

/// The fast path of [`drag_step_in_profile`] for the first `n` lanes of a block, evaluated
/// lane-parallel with the same operations in the same order, so that a lane's result is
/// bitwise the one [`drag_step_in_profile`] returns **where `out.fast[k]` is set**. Where it
/// is not (x ≥ [`FAST_PATH_X`]), the lane's step is meaningless and the caller must take the
/// adaptive path ([`drag_step_in_profile`]) for that grain.
///
/// Branch-free over the lanes for laws whose [`DragLaw::rates`] is (the seed's laws: one
/// square root), so the compiler can vectorise it; any law gives correct results. See
/// [`drag_steps_fast_dispatch`] for the same compiled for the CPU's SIMD width.
///
/// Takes borrowed columns ([`Lanes::refs`], [`LaneSteps::refs_mut`], or a caller's own
/// columns, e.g. the grain pass's block, without a copy).
#[inline(always)]
pub fn drag_steps_fast<L: DragLaw + ?Sized>(
    law: &L,
    lanes: LaneRefs<'_>,
    n: usize,
    dt: f64,
    out: LaneOut<'_>,
) {
    // a full block (all but a chunk's last) with a trip count known at compile time: loops
    // without an epilogue whose exits the core predicts
    if n >= BLOCK {
        fast_lanes(law, lanes, BLOCK, dt, out)
    } else {
        fast_lanes(law, lanes, n, dt, out)
    }
}

/// [`drag_steps_fast`]'s loops over the first `n` ≤ [`BLOCK`] lanes.
#[inline(always)]
fn fast_lanes<L: DragLaw + ?Sized>(
    law: &L,
    lanes: LaneRefs<'_>,
    n: usize,
    dt: f64,
    out: LaneOut<'_>,
) {
    let n = n.min(BLOCK);
    // Three loops over the lanes, each lane through the same operations as
    // `drag_step_in_profile`'s fast path. One loop holding a lane's whole step was bound by
    // its dependency chain (two square roots, then the division, then the step: ~100
    // cycles for ~170 instructions per 4 lanes, fewer than two iterations in the core's
    // window); split at the square roots and at the division, each short loop has many
    // iterations in flight and runs at the units' throughput. The output columns carry the
    // intermediate values between the loops (loops 1 and 2 write a lane's intermediates
    // before loop 3 reads them, and loop 3 reads lane k before it overwrites it with the
    // results): no scratch to zero per block.
    let y0_of = |k: usize| DVec2::new(lanes.u_mid[k] - lanes.vx[k], -lanes.vz[k]);
    let a_of = |k: usize| DVec2::new(lanes.ax[k], lanes.az[k]);
    let LaneOut {
        dv_x: w2s,
        dv_z: phis,
        mean_x: slopes,
        mean_z: qs,
        fast,
    } = out;
    // 1. the relative speed and the law's rates (its square roots)
    for k in 0..n {
        // y₀ = (u_mid − v_x, −v_z), as in `drag_step_in_profile`
        let w2 = y0_of(k).length_squared();
        let c = GrainConstants([lanes.c[0][k], lanes.c[1][k], lanes.c[2][k], lanes.c[3][k]]);
        let r = law.rates(w2.sqrt(), &c);
        w2s[k] = w2;
        phis[k] = r.phi;
        slopes[k] = r.slope;
    }
    // 2. the division of the ERE step
    for k in 0..n {
        let r = DragRates {
            phi: phis[k],
            slope: slopes[k],
        };
        qs[k] = ere_ratio(y0_of(k), w2s[k], a_of(k), r);
    }
    // 3. the series and the step, written over the intermediate columns
    for k in 0..n {
        let (w2, r, q) = (
            w2s[k],
            DragRates {
                phi: phis[k],
                slope: slopes[k],
            },
            qs[k],
        );
        let xp = r.slope * dt;
        let xo = r.phi * dt;
        fast[k] = xp.max(xo) < FAST_PATH_X;
        let st = ere_finish(
            y0_of(k),
            w2,
            a_of(k),
            r,
            dt,
            e12_series(xp),
            e12_series(xo),
            q,
        );
        w2s[k] = st.dv.x;
        phis[k] = st.dv.y;
        slopes[k] = st.dv_mean.x;
        qs[k] = st.dv_mean.y;
    }
}

/// [`drag_steps_fast`] compiled for AVX2 (pulp's `x86-v3` level: AVX2 with FMA) where the
/// CPU has it, else the baseline build, chosen at run time by [`pulp::Arch::dispatch`], so
/// no `target-cpu` is needed. (AVX-512, pulp's `x86-v4`, is left out: it needs Rust 1.89,
/// above the workspace's 1.88, for another ~11 % on this kernel.) The bits of every finite
/// result are those of [`drag_steps_fast`] in the baseline build and of
/// [`drag_step_in_profile`]: the lanes run the same operations in the same order, IEEE
/// addition, multiplication, division and square root are exactly rounded in any register
/// width, the rounding mode and denormal flags are left alone, and Rust never fuses a
/// multiply and an add by itself (FMA is available to the compiler here but not used
/// without an explicit `mul_add`). A NaN's sign and payload may differ. Checked by the
/// drag-laws tests `block_kernel_*` (baseline, AVX2 and dispatch compared lane by lane).
///
/// The detection is cached by pulp (a static read per call, against some 300 ns for a
/// full block).
#[inline]
pub fn drag_steps_fast_dispatch<L: DragLaw + ?Sized>(
    law: &L,
    lanes: LaneRefs<'_>,
    n: usize,
    dt: f64,
    out: LaneOut<'_>,
) {
    pulp::Arch::new().dispatch(FastLanes {
        law,
        lanes,
        n,
        dt,
        out,
    })
}

/// [`drag_steps_fast`] as a [`pulp::WithSimd`] operation, to be compiled for a chosen
/// instruction set: [`drag_steps_fast_dispatch`] runs it through [`pulp::Arch::dispatch`];
/// `pulp::Simd::vectorize(pulp::Scalar::new(), ..)` gives the baseline build (the tests
/// compare the two bitwise).
pub struct FastLanes<'a, L: ?Sized> {
    /// The drag law.
    pub law: &'a L,
    /// The block's inputs.
    pub lanes: LaneRefs<'a>,
    /// Lanes in use.
    pub n: usize,
    /// The step (√(d/g̃)).
    pub dt: f64,
    /// The block's results.
    pub out: LaneOut<'a>,
}

impl<L: DragLaw + ?Sized> pulp::WithSimd for FastLanes<'_, L> {
    type Output = ();
    // inlined into pulp's per-instruction-set entry points (a closure is not: its
    // `call_once` shim stays a baseline-compiled function)
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        drag_steps_fast(self.law, self.lanes, self.n, self.dt, self.out)
    }
}

/// One ERE step with exact φ functions (any x).
fn ere_exact<L: DragLaw + ?Sized>(
    law: &L,
    c: &GrainConstants,
    y0: DVec2,
    a: DVec2,
    t: f64,
) -> DragStep {
    let w2 = y0.length_squared();
    let r = law.rates(w2.sqrt(), c);
    ere(y0, w2, a, r, t, e12(r.slope * t), e12(r.phi * t))
}

/// The adaptive path: step doubling with Richardson extrapolation (see the module docs), on
/// the grain's velocity v and height offset ζ, the fluid velocity taken from `profile(ζ)`.
#[cold]
#[inline(never)]
fn adaptive<L: DragLaw + ?Sized>(
    law: &L,
    c: &GrainConstants,
    v0: DVec2,
    a: DVec2,
    t: f64,
    profile: &dyn Fn(f64) -> f64,
) -> DragStep {
    const MAX_PIECES: usize = 100_000;
    // relative velocity with the fluid velocity at the piece's predicted mid-height
    // ζ + v_z h/2 (second order in the piece length, as the fast path)
    let rel = |v: DVec2, zeta: f64, h: f64| DVec2::new(profile(zeta + 0.5 * h * v.y) - v.x, -v.y);
    let mut done = 0.0;
    let mut h = t;
    let mut v = v0;
    let mut zeta = 0.0;
    let mut dv = DVec2::ZERO; // drag share of v − v(0) so far
    let mut mean = DVec2::ZERO; // Σ h_k (dv before piece k + the piece's own mean share)
    let mut pieces = 0;
    while done < t {
        h = h.min(t - done);
        let y = rel(v, zeta, h);
        let full = ere_exact(law, c, y, a, h);
        let first = ere_exact(law, c, rel(v, zeta, 0.5 * h), a, 0.5 * h);
        let v_mid = v + a * (0.5 * h) + first.dv;
        let zeta_mid = zeta + 0.5 * h * (v + a * (0.25 * h) + first.dv_mean).y;
        let second = ere_exact(law, c, rel(v_mid, zeta_mid, 0.5 * h), a, 0.5 * h);
        let dv2 = first.dv + second.dv;
        let mean2 = 0.5 * (first.dv_mean + first.dv + second.dv_mean);
        let err = (dv2 - full.dv).length() / 3.0;
        let scale = y.length() + a.length() * h + f64::MIN_POSITIVE;
        pieces += 1;
        let out_of_pieces = pieces >= MAX_PIECES;
        if err <= ADAPTIVE_TOLERANCE * scale || out_of_pieces || h <= t * 1e-12 {
            let dv_piece = dv2 + (dv2 - full.dv) / 3.0;
            let mean_piece = mean2 + (mean2 - full.dv_mean) / 3.0;
            mean += h * (dv + mean_piece);
            zeta += h * (v + a * (0.5 * h) + mean_piece).y;
            v += a * h + dv_piece;
            dv += dv_piece;
            done += h;
            let grow = if err > 0.0 {
                0.9 * (ADAPTIVE_TOLERANCE * scale / err).cbrt()
            } else {
                4.0
            };
            h *= grow.clamp(0.2, 4.0);
            if out_of_pieces {
                // finish in one piece (ERE is stable for any step)
                let rest = t - done;
                if rest > 0.0 {
                    let p = ere_exact(law, c, rel(v, zeta, rest), a, rest);
                    mean += rest * (dv + p.dv_mean);
                    dv += p.dv;
                }
                break;
            }
        } else {
            h *= (0.9 * (ADAPTIVE_TOLERANCE * scale / err).cbrt()).clamp(0.1, 0.9);
        }
    }
    DragStep {
        dv,
        dv_mean: mean / t,
    }
}

/// Nodes (positive half) and weights of 16-point Gauss–Legendre quadrature on [−1, 1], for
/// the reference solutions of this crate's tests.
#[doc(hidden)]
pub const GAUSS_LEGENDRE_16: [(f64, f64); 8] = [
    (0.0950125098376374, 0.1894506104550685),
    (0.2816035507792589, 0.1826034150449236),
    (0.4580167776572274, 0.1691565193950025),
    (0.6178762444026438, 0.1495959888165767),
    (0.7554044083550030, 0.1246289712555339),
    (0.8656312023878318, 0.0951585116824928),
    (0.9445750230732326, 0.0622535239386479),
    (0.9894009349916499, 0.0271524594117541),
];

#[cfg(test)]
mod tests {
    use super::*;

    /// e₁ = φ₁(−x) − 1 = ∫₀¹ (e^{−x(1−θ)} − 1) dθ and e₂ = φ₂(−x) − ½ = ∫₀¹ (e^{−x(1−θ)} − 1) θ dθ
    /// by composite 16-point Gauss–Legendre quadrature (64 panels: exact to round-off for
    /// these entire integrands), with `exp_m1` inside: a reference free of the cancellation
    /// that the closed forms suffer at small x.
    fn e12_by_quadrature(x: f64) -> (f64, f64) {
        use super::GAUSS_LEGENDRE_16 as GL;
        let panels = 64;
        let h = 0.5 / panels as f64;
        let (mut p1, mut p2) = (0.0, 0.0);
        for i in 0..panels {
            let m = (2 * i + 1) as f64 * h;
            for &(g, w) in &GL {
                for th in [m - h * g, m + h * g] {
                    let e = (-x * (1.0 - th)).exp_m1();
                    p1 += w * h * e;
                    p2 += w * h * e * th;
                }
            }
        }
        (p1, p2)
    }

    /// e₁, e₂ (φ₁ − 1, φ₂ − ½) against the quadrature across the series/closed-form switch
    /// at x = 1, and the fast path's five-term series against them below `FAST_PATH_X`.
    #[test]
    fn phi_functions_match_their_integrals() {
        for x in [
            1e-6, 1e-4, 9e-4, 0.01, 0.049, 0.051, 0.3, 0.5, 0.999, 1.001, 3.0, 40.0,
        ] {
            let (e1, e2) = e12(x);
            let (q1, q2) = e12_by_quadrature(x);
            // relative to e₁, e₂ themselves (≈ −x/2, −x/6 at small x)
            assert!(
                (e1 - q1).abs() <= 1e-14 * e1.abs(),
                "x = {x}: e1 {e1:e} vs {q1:e}"
            );
            assert!(
                (e2 - q2).abs() <= 1e-14 * e2.abs(),
                "x = {x}: e2 {e2:e} vs {q2:e}"
            );
            if x < FAST_PATH_X {
                let (s1, s2) = e12_series(x);
                assert!((s1 - e1).abs() <= 4.0 * f64::EPSILON * e1.abs());
                assert!((s2 - e2).abs() <= 4.0 * f64::EPSILON * e2.abs());
            }
        }
    }
}
