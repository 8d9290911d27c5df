//! The drag integrated together with the other forces (`saltus_drag_laws::integrate`):
//! settling from rest against the closed-form solution of dw/dt = g̃ − a(w), the exact
//! equilibrium of a held grain, exactness for Stokes drag, agreement with the exact pure
//! relaxation, and the exchanged impulse. Issue 9 §1: each for dt/τ_p ∈ {0.01, 0.1, 1, 10} and
//! each drag law.
//!
//! Reference for settling: separating variables, t(w) = ∫₀^w dw′/(g̃ − a(w′)) (a = |F|/m), and
//! z(w) = ∫₀^w w′ dw′/(g̃ − a(w′)). With w = w_s(1 − e^{−σ}) both integrands are smooth in σ
//! (the logarithmic divergence at the terminal speed w_s is absorbed), so Gauss–Legendre
//! quadrature gives t(σ) and z(σ) to ~10⁻¹⁴; w at a given time follows by Newton in σ.

use glam::DVec2;
use proptest::prelude::*;
use saltus_drag_laws::{DragLaw, Fluid, Grain, PaperForm, Spherical, StokesOnly, drag_step};

mod common;
use common::laws;

/// Internal units d = ρp = g̃ = 1: ρf = 1/s, ν = √s/Ga.
fn fluid(s: f64, ga: f64) -> Fluid {
    Fluid {
        density: 1.0 / s,
        viscosity: s.sqrt() / ga,
    }
}

const GRAIN: Grain = Grain {
    diameter: 1.0,
    density: 1.0,
};

fn accel<L: DragLaw>(law: &L, f: Fluid, w: f64) -> f64 {
    law.force_magnitude(w, f, GRAIN.diameter) / GRAIN.mass()
}

use saltus_drag_laws::integrate::GAUSS_LEGENDRE_16 as GL;

fn gauss(f: &dyn Fn(f64) -> f64, a: f64, b: f64) -> f64 {
    let (m, h) = (0.5 * (a + b), 0.5 * (b - a));
    GL.iter()
        .map(|&(x, w)| w * (f(m - h * x) + f(m + h * x)))
        .sum::<f64>()
        * h
}

/// Settling from rest: (w(t), z(t)) of the exact solution, z the distance fallen, from a
/// table of t(σ), z(σ) at σ = 0, 0.02, 0.04, … built by 16-point Gauss–Legendre per interval
/// (truncation ≪ 10⁻¹³ on these smooth integrands), inverted by Newton within an interval.
struct Settling<'a, L: DragLaw> {
    law: &'a L,
    f: Fluid,
    ws: f64,
    table: Vec<(f64, f64, f64)>,
}

const DSIGMA: f64 = 0.02;

impl<'a, L: DragLaw> Settling<'a, L> {
    fn new(law: &'a L, f: Fluid, ws: f64) -> Self {
        let mut s = Settling {
            law,
            f,
            ws,
            table: vec![(0.0, 0.0, 0.0)],
        };
        for i in 0..2000 {
            let (a, b) = (i as f64 * DSIGMA, (i + 1) as f64 * DSIGMA);
            let (_, t, z) = s.table[i];
            let dt = gauss(&|x| s.dt_dsigma(x), a, b);
            let dz = gauss(&|x| s.w(x) * s.dt_dsigma(x), a, b);
            s.table.push((b, t + dt, z + dz));
        }
        s
    }
    fn w(&self, sg: f64) -> f64 {
        self.ws * (-(-sg).exp_m1())
    }
    fn dt_dsigma(&self, sg: f64) -> f64 {
        self.ws * (-sg).exp() / (1.0 - accel(self.law, self.f, self.w(sg)))
    }
    /// (w, z) at time t.
    fn solve(&self, t: f64) -> (f64, f64) {
        let i = self.table.partition_point(|r| r.1 <= t).saturating_sub(1);
        if i + 1 >= self.table.len() {
            // σ = 40: w = w_s to 4e-18 relative; from here the grain falls at w_s
            let (_, t_end, z_end) = self.table[i];
            return (self.ws, z_end + self.ws * (t - t_end));
        }
        let (s0, t0, z0) = self.table[i];
        let mut sg = s0 + DSIGMA * (t - t0) / (self.table[i + 1].1 - t0);
        for _ in 0..30 {
            let ti = t0 + gauss(&|x| self.dt_dsigma(x), s0, sg);
            let step = (t - ti) / self.dt_dsigma(sg);
            sg += step;
            if step.abs() < 1e-15 {
                break;
            }
        }
        let z = z0 + gauss(&|x| self.w(x) * self.dt_dsigma(x), s0, sg);
        (self.w(sg), z)
    }
}

/// Settling from rest under g̃ = 1 with dt = x τ_p, τ_p = w_s/g̃ the response time at the
/// terminal speed: velocity and distance fallen at every step over the first 10 τ_p (at least
/// 6 steps) within 1e-7 of the exact solution, relative to the exact value at that time, and
/// the terminal speed after 40 τ_p within 1e-9 of the law's closed form.
fn check_settling(s: f64, ga: f64) {
    // the issue asks for 1e-3; the adaptive path (tolerance 1e-8) measures <= 4e-9 here, so
    // the bound is set at 1e-7 to catch a regression long before it reaches the physics
    check_settling_at(s, ga, &[0.01, 0.1, 1.0, 10.0], 1e-7);
}

/// [`check_settling`] at the given dt/τ_p with the given tolerance on w(t) and z(t).
fn check_settling_at(s: f64, ga: f64, xs: &[f64], tol: f64) {
    let f = fluid(s, ga);
    for (name, law) in laws() {
        let ws = law.settling_velocity(f, GRAIN, 1.0);
        let exact = Settling::new(&law, f, ws);
        let c = law.grain_constants(f, GRAIN);
        let tau = ws; // w_s/g̃
        for &x in xs {
            let dt = x * tau;
            let steps = ((10.0 / x).ceil() as usize).max(6);
            let (mut v, mut z) = (DVec2::ZERO, 0.0);
            let a = DVec2::new(0.0, -1.0);
            let mut worst = (0.0f64, 0.0f64);
            for k in 1..=steps {
                let y0 = -v; // fluid at rest
                let st = drag_step(&law, &c, y0, a, dt);
                let v_mean = v + 0.5 * dt * a + st.dv_mean;
                v += dt * a + st.dv;
                z += -v_mean.y * dt;
                // check a spread of times (every step early on, then every few)
                if k <= 20 || k % (steps / 20).max(1) == 0 || k == steps {
                    let (w_ex, z_ex) = exact.solve(k as f64 * dt);
                    let ew = (-v.y - w_ex).abs() / w_ex;
                    let ez = (z - z_ex).abs() / z_ex;
                    worst = (worst.0.max(ew), worst.1.max(ez));
                    assert!(v.x == 0.0, "{name}: settling stays vertical");
                }
            }
            assert!(
                worst.0 < tol && worst.1 < tol,
                "{name}, s = {s}, Ga = {ga}, dt/tau_p = {x}: worst relative error of w {:.2e}, of z {:.2e}",
                worst.0,
                worst.1
            );
            // terminal speed
            for _ in 0..((40.0 / x).ceil() as usize) {
                let st = drag_step(&law, &c, -v, a, dt);
                v += dt * a + st.dv;
            }
            let et = (-v.y - ws).abs() / ws;
            assert!(
                et < 1e-9,
                "{name}, dt/tau_p = {x}: terminal speed off by {et:.2e}"
            );
            eprintln!(
                "settling {name:24} s = {s:<5} Ga = {ga:<4} dt/tau_p = {x:<5}: max rel. error w {:.1e}, z {:.1e}, terminal {et:.1e}",
                worst.0, worst.1
            );
        }
    }
}

/// Viscous condition (Re_p ≪ 1 at the terminal speed: all laws nearly Stokes).
#[test]
fn settling_from_rest_viscous() {
    check_settling(2.65, 0.1);
}

/// Inertial condition (Re_p ≈ 10 for the standard law: strongly nonlinear drag), where a
/// scheme linearised only at the step's start would fail at dt/τ_p ≥ 0.1.
#[test]
fn settling_from_rest_nonlinear() {
    check_settling(2.65, 20.0);
    check_settling(2000.0, 10.0);
}

/// The fast path (x = dt·max(λ∥, λ⊥) < `FAST_PATH_X`: one evaluation of the law per step,
/// the φ functions by their series): settling from rest at dt/τ_p = 10⁻⁴ (every step on the
/// fast path, 10⁵ steps to 10 τ_p) follows the exact solution within 10⁻⁶ relative (measured:
/// 1.3–2.0·10⁻⁷ for the standard and Knudsen laws, whose a(w) grows as √w from rest, and
/// ~10⁻¹⁴ for the laws linear at these speeds).
#[test]
fn settling_from_rest_on_the_fast_path() {
    check_settling_at(2.65, 20.0, &[1e-4], 1e-6);
    check_settling_at(2000.0, 10.0, &[1e-4], 1e-6);
}

/// The fast path against a fine reference (the same step in 1000 substeps, each far below the
/// fast-path x), at the largest dt that still takes the fast path (x = 0.9 · `FAST_PATH_X`).
/// Measured (this test's output) and asserted:
/// * in flight (a = gravity): the drag change within 10⁻⁷ of the step's drag impulse (4.8e-8
///   for the standard law, 5.7e-8 for the Knudsen law; round-off for the laws linear in w at
///   these speeds). The error is second order in x: at the x ≈ 10⁻⁵ of a saltation run it is
///   ~10⁻¹² of the drag impulse;
/// * under a contact force of ~360 g̃: the one linearisation per step misses the curvature of
///   a(w) — up to 0.5 % of the drag impulse from w = 10, and 18–30 % when the relative velocity
///   starts at 0, where a(w) of the standard and Knudsen laws grows as √w — but the drag
///   impulse is then ~x/2 of the contact's, so the velocity error stays within 10⁻⁴ of the
///   step's velocity change |a| dt (measured ≤ 4.4·10⁻⁵). The exchange stays exact: the fluid
///   receives minus whatever the grain got.
#[test]
fn fast_path_against_a_fine_reference() {
    use saltus_drag_laws::integrate::FAST_PATH_X;
    for (name, law) in laws() {
        let f = fluid(2000.0, 10.0);
        let c = law.grain_constants(f, GRAIN);
        let ws = law.settling_velocity(f, GRAIN, 1.0);
        for (w0, a) in [
            (10.0, DVec2::new(0.0, -1.0)),
            (2.0, DVec2::new(0.0, -1.0)),
            (1.0, DVec2::new(-360.0, 120.0)),
            (0.0, DVec2::new(0.0, 360.0)),
        ] {
            let w0 = w0 * ws.min(10.0);
            let y0 = DVec2::new(w0, 0.0);
            let r = law.rates(w0, &c);
            // the largest dt that still takes the fast path at this speed
            let dt = (0.9 * FAST_PATH_X / r.slope.max(r.phi).max(1e-300)).min(1e-2);
            let st = drag_step(&law, &c, y0, a, dt);
            let n = 1000;
            let h = dt / n as f64;
            let (mut y, mut dv_ref) = (y0, DVec2::ZERO);
            for _ in 0..n {
                let sub = drag_step(&law, &c, y, a, h);
                dv_ref += sub.dv;
                y -= a * h + sub.dv;
            }
            let impulse = dv_ref.length();
            let kick = (a * dt).length();
            let err = (st.dv - dv_ref).length();
            eprintln!(
                "fast path {name:24} w0 = {w0:<8.3} |a| = {:<4.0}: error {:.1e} of the drag impulse, {:.1e} of |a| dt",
                a.length(),
                err / impulse.max(1e-300),
                err / kick
            );
            let bound = if a.length() <= 1.0 {
                1e-7 * impulse
            } else {
                1e-4 * kick
            };
            assert!(
                err <= bound,
                "{name}, w0 = {w0}, a = {a}: fast-path drag change off by {err:.2e} (drag impulse {impulse:.2e}, |a| dt {kick:.2e})"
            );
        }
    }
}

/// Stokes drag is linear: the step is exact for any dt and any constant other force
/// (the closed form v(t) = v∞ + (v0 − v∞)e^{−t/τ}, v∞ = u + aτ).
#[test]
fn stokes_drag_is_exact_for_any_step() {
    let law = StokesOnly::default();
    let f = fluid(2.65, 0.1);
    let c = law.grain_constants(f, GRAIN);
    let tau = 1.0 / c.0[0];
    for x in [1e-4, 0.01, 0.1, 1.0, 10.0, 100.0] {
        let dt = x * tau;
        let u = DVec2::new(0.7, 0.0);
        let v0 = DVec2::new(-0.3, 0.4);
        let a = DVec2::new(0.2, -1.0);
        let st = drag_step(&law, &c, u - v0, a, dt);
        let vinf = u + a * tau;
        let exact = vinf + (v0 - vinf) * (-x).exp();
        let got = v0 + a * dt + st.dv;
        assert!(
            (got - exact).length() < 1e-13 * vinf.length(),
            "x = {x}: {got} vs {exact}"
        );
        // mean: v∞ + (v0 − v∞)(1 − e^{−x})/x
        let mean_exact = vinf + (v0 - vinf) * (-(-x).exp_m1() / x);
        let mean = v0 + 0.5 * dt * a + st.dv_mean;
        assert!(
            (mean - mean_exact).length() < 1e-13 * vinf.length(),
            "x = {x}: mean"
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    /// A grain held against the drag (a contact or a constraint supplies a = −A(u − v)) does
    /// not move, and its drag impulse per step is exactly F dt, for any dt/τ_p (the old
    /// kick–relax–drift splitting gave (1 − e^{−x})/x of it).
    #[test]
    fn held_grain_receives_exactly_f_dt(
        ls in 0.3f64..7.0, lga in -1.0f64..2.0, lx in -2.0f64..1.0,
        ux in -50.0f64..50.0, uz in -5.0f64..5.0, which in 0usize..5,
    ) {
        let f = fluid(10f64.powf(ls), 10f64.powf(lga));
        let (_, law) = laws()[which];
        let c = law.grain_constants(f, GRAIN);
        let y = DVec2::new(ux, uz);
        let drag = law.force(y, f, 1.0) / GRAIN.mass();
        let tau = law.response_time(y.length(), f, GRAIN);
        let dt = 10f64.powf(lx) * tau;
        let st = drag_step(&law, &c, y, -drag, dt);
        prop_assert!((st.dv - drag * dt).length() <= 1e-12 * (drag * dt).length() + 1e-300);
        prop_assert!((st.dv_mean - 0.5 * drag * dt).length() <= 1e-12 * (drag * dt).length() + 1e-300);
    }

    /// Without other forces the step is the drag's own relaxation, which the laws know exactly
    /// (`DragLaw::relax`): they agree to 1e-7 relative of the relative speed, for any dt.
    #[test]
    fn free_relaxation_agrees_with_the_exact_solution(
        ls in 0.3f64..7.0, lga in -1.0f64..2.0, lx in -4.0f64..1.5,
        ux in -50.0f64..50.0, uz in -5.0f64..5.0, which in 0usize..5,
    ) {
        let f = fluid(10f64.powf(ls), 10f64.powf(lga));
        let (_, law) = laws()[which];
        let c = law.grain_constants(f, GRAIN);
        let y = DVec2::new(ux, uz);
        prop_assume!(y.length() > 1e-6);
        let tau = law.response_time(y.length(), f, GRAIN);
        let dt = 10f64.powf(lx) * tau;
        let st = drag_step(&law, &c, y, DVec2::ZERO, dt);
        let y1 = y - st.dv; // u fixed: Δy = −Δv
        let exact = law.relax(y, f, GRAIN, dt);
        prop_assert!((y1 - exact).length() <= 1e-7 * y.length(), "{} vs {}", y1, exact);
    }

    /// The drag rates of the seed's laws from their per-grain constants equal the force law:
    /// φ = |F|/(m w) and λ∥ = d|F|/dw / m.
    #[test]
    fn rates_match_the_force_law(
        ls in 0.3f64..7.0, lga in -1.0f64..2.0, lw in -6.0f64..3.0, dp in 0.8f64..1.2, which in 0usize..5,
    ) {
        let f = fluid(10f64.powf(ls), 10f64.powf(lga));
        let (_, law) = laws()[which];
        let g = Grain { diameter: dp, density: 1.0 };
        let w = 10f64.powf(lw);
        let r = law.rates(w, &law.grain_constants(f, g));
        let phi = law.force_magnitude(w, f, dp) / (w * g.mass());
        let slope = law.force_derivative(w, f, dp) / g.mass();
        prop_assert!((r.phi - phi).abs() <= 1e-12 * phi);
        prop_assert!((r.slope - slope).abs() <= 1e-12 * slope);
    }
}

/// A user law without per-grain constants (the default `rates`, from the force law) integrates
/// like the seed's law it reproduces.
#[test]
fn default_rates_of_a_plain_law_agree() {
    #[derive(Debug)]
    struct Plain(PaperForm);
    impl DragLaw for Plain {
        fn name(&self) -> &'static str {
            "plain"
        }
        fn drag_coefficient(&self, re_p: f64, _d: f64) -> f64 {
            self.0.cd(re_p)
        }
    }
    let f = fluid(2000.0, 10.0);
    let law = Spherical::default().form();
    let plain = Plain(law);
    let (c1, c2) = (
        law.grain_constants(f, GRAIN),
        plain.grain_constants(f, GRAIN),
    );
    for w in [1e-4, 0.1, 3.0, 30.0] {
        let (a, b) = (law.rates(w, &c1), plain.rates(w, &c2));
        assert!((a.phi - b.phi).abs() < 1e-12 * a.phi, "phi at {w}");
        assert!((a.slope - b.slope).abs() < 1e-5 * a.slope, "slope at {w}");
    }
    let y = DVec2::new(12.0, -1.0);
    let a = DVec2::new(0.0, -1.0);
    let dt = 1e-3;
    let (s1, s2) = (
        drag_step(&law, &c1, y, a, dt),
        drag_step(&plain, &c2, y, a, dt),
    );
    assert!((s1.dv - s2.dv).length() < 1e-6 * s1.dv.length());
}

// ---- the block kernel in lanes, baseline against AVX2 -----------------------------------

use saltus_drag_laws::integrate::{
    BLOCK, FastLanes, LaneSteps, Lanes, drag_step_in_profile, drag_steps_fast_dispatch,
};

/// The block kernel's results on every lane (all four components and the fast flag) as
/// bits, NaN as one value (its sign and payload are free).
fn lane_bits(s: &LaneSteps, n: usize) -> Vec<[u64; 5]> {
    let b = |x: f64| if x.is_nan() { u64::MAX } else { x.to_bits() };
    (0..n)
        .map(|k| {
            [
                b(s.dv_x[k]),
                b(s.dv_z[k]),
                b(s.mean_x[k]),
                b(s.mean_z[k]),
                s.fast[k] as u64,
            ]
        })
        .collect()
}

/// One block on the baseline build (`pulp::Scalar`), on AVX2 (`pulp::x86::V3`, where this
/// CPU has it) and through the run-time dispatch; returns the baseline result and whether
/// the AVX2 build was compared.
fn three_ways(law: &PaperForm, lanes: &Lanes, n: usize, dt: f64) -> (LaneSteps, bool) {
    let mut base = LaneSteps::default();
    pulp::Simd::vectorize(
        pulp::Scalar::new(),
        FastLanes {
            law,
            lanes: lanes.refs(),
            n,
            dt,
            out: base.refs_mut(),
        },
    );
    let mut disp = LaneSteps::default();
    drag_steps_fast_dispatch(law, lanes.refs(), n, dt, disp.refs_mut());
    assert_eq!(
        lane_bits(&base, n),
        lane_bits(&disp, n),
        "dispatched vs baseline"
    );
    #[cfg(target_arch = "x86_64")]
    if let Some(v3) = pulp::x86::V3::try_new() {
        let mut wide = LaneSteps::default();
        pulp::Simd::vectorize(
            v3,
            FastLanes {
                law,
                lanes: lanes.refs(),
                n,
                dt,
                out: wide.refs_mut(),
            },
        );
        assert_eq!(lane_bits(&base, n), lane_bits(&wide, n), "AVX2 vs baseline");
        return (base, true);
    }
    (base, false)
}

/// Grains of a saltation layer in a block: the fast path on every lane, and each lane's step
/// bitwise the per-grain `drag_step_in_profile` (the grain pass's contract), on the baseline
/// build and on AVX2 (a kernel that silently gave up on every lane, or an AVX2 build that
/// rounded differently, fails here).
#[test]
fn block_kernel_is_bitwise_the_per_grain_step_on_every_instruction_set() {
    let f = fluid(2000.0, 10.0);
    let mut compared_wide = false;
    for (name, law) in laws() {
        let mut lanes = Lanes::default();
        let mut consts = Vec::new();
        for k in 0..BLOCK {
            let t = k as f64 / BLOCK as f64;
            let c = law.grain_constants(
                f,
                Grain {
                    diameter: 0.8 + 0.4 * t,
                    density: 1.0,
                },
            );
            let v = DVec2::new(12.0 * t * t, 3.0 * (t - 0.5));
            let a = DVec2::new(0.0, -1.0 + (k % 5) as f64);
            // one lane at rest relative to the fluid (y₀ = 0: the isotropic branch)
            let u = if k == 7 { v.x } else { 9.0 * t };
            let v = if k == 7 { DVec2::new(v.x, 0.0) } else { v };
            lanes.set(k, v, a, u, &c);
            consts.push((c, v, a, u));
        }
        let dt = 1.28e-4;
        let (base, wide) = three_ways(&law, &lanes, BLOCK, dt);
        compared_wide |= wide;
        for (k, (c, v, a, u)) in consts.iter().enumerate() {
            assert!(
                base.fast[k],
                "{name}: lane {k} left the fast path at dt = {dt}"
            );
            let one = drag_step_in_profile(&law, c, *v, *a, dt, *u, |_| *u);
            let st = base.get(k);
            assert_eq!(
                [st.dv.x, st.dv.y, st.dv_mean.x, st.dv_mean.y].map(f64::to_bits),
                [one.dv.x, one.dv.y, one.dv_mean.x, one.dv_mean.y].map(f64::to_bits),
                "{name}: lane {k}"
            );
        }
    }
    if !compared_wide {
        eprintln!("note: this CPU has no AVX2 (pulp x86-v3): only the baseline build compared");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]
    /// Any finite block (every law, 1–BLOCK lanes, velocities and accelerations far beyond
    /// saltation, steps from 10⁻⁷ to 1, fast and stiff lanes mixed): the AVX2 build and the
    /// dispatch return bitwise the baseline build's results on every lane.
    #[test]
    fn block_kernel_bits_do_not_depend_on_the_instruction_set(
        grains in proptest::collection::vec(
            (-50.0f64..50.0, -50.0f64..50.0, -20.0f64..20.0, -20.0f64..20.0, -50.0f64..50.0, 0.7f64..1.3),
            1..=BLOCK,
        ),
        law_k in 0usize..5,
        dt_exp in -7.0f64..0.0,
        s_exp in 0.4f64..7.0,
    ) {
        let (_, law) = laws().swap_remove(law_k);
        let f = fluid(10f64.powf(s_exp), 10.0);
        let mut lanes = Lanes::default();
        for (k, &(vx, vz, ax, az, u, d)) in grains.iter().enumerate() {
            let c = law.grain_constants(f, Grain { diameter: d, density: 1.0 });
            lanes.set(k, DVec2::new(vx, vz), DVec2::new(ax, az), u, &c);
        }
        three_ways(&law, &lanes, grains.len(), 10f64.powf(dt_exp));
    }
}
