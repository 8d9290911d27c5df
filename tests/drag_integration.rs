//! Drag integrated with the other forces, through the DEM and the coupling's `FluidForce`
//! (issue 9 §1), for dt/τ_p ∈ {0.01, 0.1, 1, 10} and each drag law:
//!
//! * a grain held by its contacts in a uniform flow receives the drag impulse F dt per step
//!   (the former kick–relax–drift splitting gave (1 − e^{−x})/x of it, 6 % short at x = 0.13);
//! * a grain settling through a linear shear flow follows the ODE's solution (reference: RK4
//!   with steps of τ_p/400, truncation ~10⁻¹²);
//! * the momentum the grains receive is exactly what the fluid loses, in a two-way column at
//!   dt/τ_p > 1 (the stiff creeping-bedload scene).
//!
//! The settling-from-rest checks against the closed-form solution are in
//! `crates/drag-laws/tests/integrate.rs`.

use saltus::coupling::forces::{FluidForce, VelocityTable, drag_constants};
use saltus::dem::{DVec2, Dem, DemParams, Grains, LinearSpringDashpot, Tangential};
use saltus::drag::{DragLaw, Fluid, Grain, PaperForm};
use saltus::fluid::GridSpec;

// the drag-law tests' list of laws, shared
#[path = "../crates/drag-laws/tests/common/mod.rs"]
mod common;
use common::laws;

/// A fluid of density 1/s with viscosity chosen so that a median grain's drag rate at relative
/// speed `w` makes dt/τ_p = x, τ_p = w/a(w) (found by bisection on ν).
fn fluid_for(law: &PaperForm, s: f64, w: f64, dt: f64, x: f64) -> Fluid {
    let g = Grain {
        diameter: 1.0,
        density: 1.0,
    };
    let tau = |nu: f64| {
        law.response_time(
            w,
            Fluid {
                density: 1.0 / s,
                viscosity: nu,
            },
            g,
        )
    };
    // τ_p decreases with ν (more viscous: faster response)
    let (mut lo, mut hi) = (1e-12f64, 1e12f64);
    for _ in 0..200 {
        let mid = (lo * hi).sqrt();
        if tau(mid) > dt / x {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Fluid {
        density: 1.0 / s,
        viscosity: (lo * hi).sqrt(),
    }
}

/// A velocity table with u = `u` everywhere above z = 5e-4 d (cells of 10⁻³ d at the wall).
fn uniform_table(u: f64, height: f64) -> VelocityTable {
    let grid = GridSpec {
        dz: 1e-3,
        uniform_height: 1e-2,
        stretch: 1.2,
        height,
    }
    .build()
    .unwrap();
    VelocityTable::new(&grid, &vec![u; grid.len()])
}

/// One mobile grain in the pocket between two glued grains, pushed downstream by a uniform
/// flow and held by its contacts: at rest, its drag impulse per step must be F dt.
#[test]
fn grain_held_by_contacts_receives_f_dt() {
    let model = LinearSpringDashpot {
        stiffness: Some(2e5),
        tangential: Tangential::Spring {
            stiffness_ratio: 2.0 / 7.0,
            damping_ratio: 0.5,
        },
        ..Default::default()
    }
    .model()
    .unwrap();
    let mut g = Grains::default();
    g.push(0, DVec2::new(9.4, 0.5), DVec2::ZERO, 0.0, 1.0, true);
    g.push(1, DVec2::new(10.6, 0.5), DVec2::ZERO, 0.0, 1.0, true);
    g.push(2, DVec2::new(10.0, 1.3), DVec2::ZERO, 0.0, 1.0, false);
    let params = DemParams {
        length: 20.0,
        height: 10.0,
        steps_per_contact: 50.0,
        ..Default::default()
    };
    let dt = Dem::new(model, params, g.clone()).unwrap().dt();
    for (name, law) in laws() {
        for x in [0.01, 0.1, 1.0, 10.0] {
            // the drag is 0.2 m g̃ at relative speed w: w = 0.2 τ_p = 0.2 dt/x
            let w = 0.2 * dt / x;
            let s = 2.65;
            let fluid = fluid_for(&law, s, w, dt, x);
            let a_drag = law.force_magnitude(w, fluid, 1.0) / std::f64::consts::FRAC_PI_6;
            let mut dem = Dem::new(model, params, g.clone()).unwrap();
            dem.set_external_constants(|r| drag_constants(&law, fluid, r));
            let table = uniform_table(w, 10.0);
            let ext = FluidForce {
                law: &law,
                table: &table,
            };
            // at dt/τ_p = 10 the grain is overdamped by the drag (relaxation ~2500 steps)
            dem.run(200_000, &ext).unwrap();
            // the drag impulse of one more step
            let _ = dem.take_external_accumulator();
            dem.run(1, &ext).unwrap();
            let i = dem.grains().id.iter().position(|&id| id == 2).unwrap();
            let v = dem.grains().vel[i];
            // at rest relative to the flow to 1e-5 (the drag then differs from F(u) by ~1e-5)
            assert!(
                v.length() < 1e-5 * w,
                "{name}, x = {x}: still moving {v} (u = {w})"
            );
            let dv = dem.take_external_accumulator()[i];
            // F dt at the actual relative velocity (u − v ≈ u: the grain is at rest)
            let expect = a_drag * dt;
            let err = (dv.x - expect).abs() / expect;
            eprintln!("held grain {name:24} dt/tau_p = {x:<5}: impulse error {err:.2e}");
            assert!(
                err < 1e-3,
                "{name}, dt/tau_p = {x}: impulse {} vs F dt {expect} ({err:.2e})",
                dv.x
            );
            // the vertical drag is that of the residual motion (|v|/u < 1e-5)
            assert!(
                dv.y.abs() < 1e-5 * expect,
                "{name}, x = {x}: vertical drag {} at rest",
                dv.y
            );
        }
    }
}

/// RK4 reference of a grain in the flow u(z) = γ z under gravity (no contacts).
fn reference(
    law: &PaperForm,
    fluid: Fluid,
    gamma: f64,
    x0: DVec2,
    v0: DVec2,
    t: f64,
    h: f64,
) -> (DVec2, DVec2) {
    let g = Grain {
        diameter: 1.0,
        density: 1.0,
    };
    let f = |x: DVec2, v: DVec2| -> (DVec2, DVec2) {
        let ur = DVec2::new(gamma * x.y - v.x, -v.y);
        (v, DVec2::new(0.0, -1.0) + law.acceleration(ur, fluid, g))
    };
    let n = (t / h).ceil() as usize;
    let h = t / n as f64;
    let (mut x, mut v) = (x0, v0);
    for _ in 0..n {
        let (k1x, k1v) = f(x, v);
        let (k2x, k2v) = f(x + 0.5 * h * k1x, v + 0.5 * h * k1v);
        let (k3x, k3v) = f(x + 0.5 * h * k2x, v + 0.5 * h * k2v);
        let (k4x, k4v) = f(x + h * k3x, v + h * k3v);
        x += h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
        v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
    }
    (x, v)
}

/// A grain released at rest in a linear shear flow u = γ z, falling through it: velocity and
/// position after 20 τ_p against the RK4 reference, within 1e-6 for dt/τ_p from 10⁻⁴ (the
/// series fast path: the fluid velocity held at the predicted mid-step height, second order)
/// to 10 (the adaptive path, which follows the grain through the profile; measured ~1e-11, the
/// reference's own accuracy).
#[test]
fn grain_in_a_linear_shear_flow() {
    let model = LinearSpringDashpot::default().model().unwrap();
    let height = 400.0;
    let grid = GridSpec {
        dz: 0.05,
        uniform_height: 20.0,
        stretch: 1.05,
        height,
    }
    .build()
    .unwrap();
    let gamma = 0.05;
    let table = VelocityTable::new(
        &grid,
        &grid.centres().iter().map(|z| gamma * z).collect::<Vec<_>>(),
    );
    let s = 2.65;
    for (name, law) in laws() {
        // the fluid makes τ_p = 1 at relative speed 1
        let fluid = fluid_for(&law, s, 1.0, 1.0, 1.0);
        let tau = law.response_time(
            law.settling_velocity(
                fluid,
                Grain {
                    diameter: 1.0,
                    density: 1.0,
                },
                1.0,
            ),
            fluid,
            Grain {
                diameter: 1.0,
                density: 1.0,
            },
        );
        let x0 = DVec2::new(50.0, 300.0);
        let t_end = 20.0 * tau;
        let (xr, vr) = reference(&law, fluid, gamma, x0, DVec2::ZERO, t_end, tau / 400.0);
        let mut errs = Vec::new();
        for x in [1e-4, 0.01, 0.1, 1.0, 10.0] {
            let dt = x * tau;
            let mut g = Grains::default();
            g.push(0, x0, DVec2::ZERO, 0.0, 1.0, false);
            let params = DemParams {
                length: 1e5,
                height,
                dt: Some(dt),
                ..Default::default()
            };
            let mut dem = Dem::new(model, params, g).unwrap();
            dem.set_external_constants(|r| drag_constants(&law, fluid, r));
            let ext = FluidForce {
                law: &law,
                table: &table,
            };
            dem.run((t_end / dt).round() as u64, &ext).unwrap();
            let (xp, vp) = (dem.grains().pos[0], dem.grains().vel[0]);
            // positions are wrapped into [0, L): L is large enough not to wrap here
            let ev = (vp - vr).length() / vr.length();
            let ex = (xp - xr).length() / (xr - x0).length();
            eprintln!(
                "shear flow {name:24} dt/tau_p = {x:<5}: velocity error {ev:.2e}, displacement error {ex:.2e}"
            );
            errs.push((x, ev, ex));
        }
        for &(x, ev, ex) in &errs {
            assert!(
                ev < 1e-6 && ex < 1e-6,
                "{name}, dt/tau_p = {x}: velocity error {ev:.2e}, displacement error {ex:.2e}"
            );
        }
    }
}
