//! Single-grain mechanics against analytic results (issue 3).

mod common;
use common::*;
use saltus_dem_core::{
    ContactModel, DVec2, Dem, DemParams, Grains, Gravity, LinearSpringDashpot, Tangential,
};

fn wall_impact<M: ContactModel>(model: M, vx: f64, vz: f64) -> (f64, f64, f64) {
    let d = 1.0;
    let mut g = Grains::default();
    g.push(
        0,
        DVec2::new(10.0, 0.5 * d + 1e-4),
        DVec2::new(vx, -vz),
        0.0,
        d,
        false,
    );
    let params = DemParams {
        length: 40.0,
        height: 20.0,
        ..Default::default()
    };
    let mut dem = Dem::new(model, params, g).unwrap();
    let mut touched = false;
    for _ in 0..1_000_000 {
        dem.run(1, &NO_GRAVITY).unwrap();
        let z = dem.grains().pos[0].y;
        if z < 0.5 * d {
            touched = true;
        } else if touched {
            let gr = dem.grains();
            return (gr.vel[0].x, gr.vel[0].y, gr.spin[0] * 0.5 * d);
        }
    }
    panic!("no rebound");
}

/// Oblique impact of a sphere on a flat wall (Chung & Ooi 2011, tests 6–7; Walton's
/// rigid-body analysis). With normal impulse J_n = m(1+e)v_n and Coulomb friction:
/// * gross sliding throughout when the incident slip v_t > (7/2)μ(1+e)v_n: then
///   v_t' = v_t − μ(1+e)v_n and ω'r = (5/2)μ(1+e)v_n exactly (both tangential laws);
/// * otherwise the contact sticks: with the tangential spring k_t/k_n = 2/7 the tangential
///   and normal oscillations have the same frequency and the contact-point slip reverses
///   (Maw, Barber & Fawcett 1976: tangential restitution → −1 without damping); with
///   viscous friction the slip is reduced but does not reverse.
///
/// The Coulomb result needs friction at the Coulomb cap: with the viscous–Coulomb law that
/// means ν_t|v_t| > μF_n. With ν_t = c_n (damping ratio 1) and e = 0.9 the viscous force is
/// ~0.07√(k m)|v_t|, below μF_n at these speeds, so friction is mostly viscous and Walton's
/// result does not apply; the sliding check uses ν_t = 100 c_n. The rigid-body result is the
/// stiff-contact limit: lever arms shrink by δ/2, so we use k_n = 10⁶ m g̃/d, which keeps
/// δ_max ≤ 1 % d at v_n = 3.
#[test]
fn oblique_impact_on_wall() {
    let (e, mu) = (0.9, 0.5);
    let spring = Tangential::Spring {
        stiffness_ratio: 2.0 / 7.0,
        damping_ratio: 0.5,
    };
    for tang in [
        Tangential::ViscousCoulomb {
            damping_ratio: 100.0,
        },
        spring,
    ] {
        let model = LinearSpringDashpot {
            stiffness: Some(1e6),
            restitution: e,
            friction: mu,
            tangential: tang,
        }
        .model()
        .unwrap();
        for (vz, ratio) in [(1.0, 4.0), (1.0, 6.0), (0.1, 5.0), (3.0, 8.0)] {
            let vx = ratio * mu * (1.0 + e) * vz;
            let (vx1, vz1, wr) = wall_impact(model, vx, vz);
            assert!(
                (vz1 / (e * vz) - 1.0).abs() < 0.01,
                "{tang:?}: normal rebound {vz1}"
            );
            let expect_vx = vx - mu * (1.0 + e) * vz;
            let expect_wr = 2.5 * mu * (1.0 + e) * vz;
            assert!(
                (vx1 - expect_vx).abs() < 0.01 * vx,
                "{tang:?} ratio {ratio}: vx' = {vx1}, expected {expect_vx}"
            );
            assert!(
                (wr - expect_wr).abs() < 0.01 * expect_wr,
                "{tang:?}: ωr = {wr}, expected {expect_wr}"
            );
        }
    }
    for tang in [Tangential::ViscousCoulomb { damping_ratio: 1.0 }, spring] {
        let model = LinearSpringDashpot {
            stiffness: Some(1e5),
            restitution: e,
            friction: mu,
            tangential: tang,
        }
        .model()
        .unwrap();
        // sticking regime: incident slip well below the gross-sliding limit
        let vz = 1.0;
        let vx = 0.5 * mu * (1.0 + e) * vz;
        let (vx1, _, wr) = wall_impact(model, vx, vz);
        let slip1 = vx1 - wr;
        match tang {
            Tangential::Spring { .. } => assert!(
                slip1 < -0.7 * vx && slip1 > -vx,
                "spring: slip {vx} -> {slip1} should reverse (Maw)"
            ),
            Tangential::ViscousCoulomb { .. } => assert!(
                slip1 > 0.0 && slip1 < vx,
                "viscous: slip {vx} -> {slip1} should shrink"
            ),
        }
    }
}

/// With e = 1 and μc = 0 the total energy (kinetic + gravitational + elastic) of a gas of
/// grains bouncing on a glued bed under gravity is conserved over 10⁵ steps. Velocity
/// Verlet's energy error is bounded, O((ω₀dt)²) ≈ 4×10⁻³ of the elastic energy in contacts
/// at N = 50; as a fraction of the total energy we require < 10⁻³ and no drift.
#[test]
fn energy_conservation_without_dissipation() {
    let model = LinearSpringDashpot {
        stiffness: Some(1e4),
        restitution: 1.0,
        friction: 0.0,
        tangential: Tangential::Spring {
            stiffness_ratio: 2.0 / 7.0,
            damping_ratio: 0.0,
        },
    }
    .model()
    .unwrap();
    let mut rng = saltus_dem_core::bed::Uniform::new(3);
    let length = 30.0;
    let mut g = saltus_dem_core::bed::glued_layer(length, &Default::default(), &mut rng, 0);
    let n0 = g.len();
    for k in 0..120 {
        let (col, row) = (k % 20, k / 20);
        let d = rng.range(0.8, 1.2);
        g.push(
            (n0 + k) as u32,
            DVec2::new(0.75 + 1.5 * col as f64, 2.0 + 1.5 * row as f64),
            DVec2::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0)),
            0.0,
            d,
            false,
        );
    }
    let params = DemParams {
        length,
        height: 25.0,
        ..Default::default()
    };
    let mut dem = Dem::new(model, params, g).unwrap();
    let grav = Gravity::default();
    let energy = |dem: &Dem<_>| {
        let d = dem.diagnostics();
        d.kinetic_translational + d.kinetic_rotational + d.elastic + dem.potential_energy(grav.0)
    };
    dem.run(1, &grav).unwrap();
    let e0 = energy(&dem);
    let mut worst: f64 = 0.0;
    let mut contacts_seen = 0;
    for _ in 0..100 {
        dem.run(1000, &grav).unwrap();
        worst = worst.max((energy(&dem) - e0).abs() / e0);
        contacts_seen += dem.diagnostics().contacts;
    }
    assert!(dem.step_count() >= 100_000);
    assert!(contacts_seen > 100, "the test must involve collisions");
    eprintln!(
        "energy conservation: worst relative error {worst:e} over {} steps",
        dem.step_count()
    );
    assert!(worst < 1e-3, "relative energy error {worst:e}");
}

fn on_incline(theta_deg: f64, rotating: bool) -> (f64, f64) {
    let mu = 0.5;
    let th = theta_deg.to_radians();
    let model = LinearSpringDashpot {
        stiffness: Some(1e5),
        restitution: 0.5,
        friction: mu,
        tangential: Tangential::Spring {
            stiffness_ratio: 2.0 / 7.0,
            damping_ratio: 0.5,
        },
    }
    .model()
    .unwrap();
    let mut g = Grains::default();
    g.push(0, DVec2::new(10.0, 0.5), DVec2::ZERO, 0.0, 1.0, false);
    if !rotating {
        g.inv_inertia[0] = 0.0;
    }
    let params = DemParams {
        length: 40.0,
        height: 10.0,
        ..Default::default()
    };
    let mut dem = Dem::new(model, params, g).unwrap();
    let grav = Gravity(DVec2::new(th.sin(), -th.cos()));
    let t = 2.0;
    let steps = (t / dem.dt()).round() as u64;
    dem.run(steps, &grav).unwrap();
    let v = dem.grains().vel[0].x;
    let slip = v - dem.grains().spin[0] * 0.5;
    (v / dem.time(), slip)
}

/// A grain on a plane tilted by θ (gravity rotated; the plane is the flat bottom wall), with
/// the Cundall–Strack tangential spring and μc = 0.5:
/// * not rotating (a block): sticks for tan θ < μc, slides with a = g(sin θ − μc cos θ) above;
/// * a free sphere: rolls without slip for tan θ < (7/2)μc with a = (5/7) g sin θ, slides
///   with a = g(sin θ − μc cos θ) above.
#[test]
fn stick_and_slide_on_incline() {
    let mu: f64 = 0.5;
    let critical = mu.atan().to_degrees(); // 26.57°
    let (a, _) = on_incline(critical - 5.0, false);
    assert!(a.abs() < 1e-3, "block below atan(μ) must stick: a = {a}");
    for th in [critical + 5.0, critical + 20.0] {
        let (a, _) = on_incline(th, false);
        let r = th.to_radians();
        let expect = r.sin() - mu * r.cos();
        assert!(
            (a / expect - 1.0).abs() < 0.02,
            "block at {th}°: a = {a}, expected {expect}"
        );
    }
    let rolling_limit = (3.5 * mu).atan().to_degrees(); // 60.26°
    let (a, slip) = on_incline(45.0, true);
    let expect = 5.0 / 7.0 * 45f64.to_radians().sin();
    assert!(
        (a / expect - 1.0).abs() < 0.02,
        "sphere rolls at 45°: a = {a}, expected {expect}"
    );
    assert!(
        slip.abs() < 1e-2 * a * 2.0,
        "rolling without slip: slip {slip}"
    );
    let th = rolling_limit + 8.0;
    let (a, slip) = on_incline(th, true);
    let r = th.to_radians();
    let expect = r.sin() - mu * r.cos();
    assert!(
        (a / expect - 1.0).abs() < 0.02,
        "sphere slides at {th}°: a = {a}, expected {expect}"
    );
    assert!(slip > 0.1, "sliding sphere must slip: {slip}");
}
