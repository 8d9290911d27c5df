//! Properties of every contact model (issue 3): no force without overlap, repulsive normal
//! force, Coulomb bound, equal and opposite forces with consistent torques, dissipation ≥ 0.

mod common;
use common::*;
use proptest::prelude::*;
use saltus_dem_core::contact::{Body, ContactModel};
use saltus_dem_core::{
    DVec2, Dem, DemParams, Grains, HertzMindlin, LinearSpringDashpot, Tangential,
};

fn linear(e: f64, mu: f64, spring: bool) -> saltus_dem_core::contact::Linear {
    LinearSpringDashpot {
        stiffness: Some(1e4),
        restitution: e,
        friction: mu,
        tangential: if spring {
            Tangential::Spring {
                stiffness_ratio: 2.0 / 7.0,
                damping_ratio: 0.5,
            }
        } else {
            Tangential::ViscousCoulomb { damping_ratio: 1.0 }
        },
    }
    .model()
    .unwrap()
}

fn hertz(e: f64, mu: f64) -> saltus_dem_core::contact::Hertz {
    HertzMindlin {
        young: Some(1e5),
        restitution: e,
        friction: mu,
        ..Default::default()
    }
    .model()
    .unwrap()
}

fn body(d: f64) -> Body {
    Body {
        radius: 0.5 * d,
        inv_mass: 1.0 / (std::f64::consts::FRAC_PI_6 * d * d * d),
    }
}

/// Normal force ≥ 0 and |F_t| ≤ μ F_n for any overlap, velocities and history.
fn check_bounds<M: ContactModel<History = f64>>(
    m: &M,
    mu: f64,
    d1: f64,
    d2: f64,
    overlap: f64,
    vn: f64,
    vt: f64,
    h0: f64,
) -> Result<(), TestCaseError> {
    let p = m.pair(&body(d1), &body(d2));
    let mut h = h0;
    let (fnm, ft) = m.force(&p, overlap, vn, vt, &mut h, 1e-4);
    prop_assert!(fnm >= 0.0, "attractive normal force {}", fnm);
    prop_assert!(
        ft.abs() <= mu * fnm * (1.0 + 1e-12) + 1e-300,
        "|ft| {} > mu fn {}",
        ft.abs(),
        mu * fnm
    );
    prop_assert!(h.is_finite());
    Ok(())
}

/// Two grains at a random relative position and velocity: after one force evaluation the
/// forces are exactly opposite, the torques are l_i F_t and l_j F_t (lever arms to the
/// mid-overlap contact point), and the total angular momentum change Σ (x × F + τ) vanishes
/// to rounding; with no overlap there is no force.
fn check_pair<M: ContactModel + Copy>(
    m: M,
    d1: f64,
    d2: f64,
    gap: f64,
    angle: f64,
    v: [f64; 4],
    w: [f64; 2],
) -> Result<(), TestCaseError> {
    let n = DVec2::new(angle.cos(), angle.sin());
    let dist = 0.5 * (d1 + d2) + gap;
    let mut g = Grains::default();
    let x0 = DVec2::new(10.0, 10.0);
    g.push(0, x0, DVec2::new(v[0], v[1]), w[0], d1, false);
    g.push(1, x0 + n * dist, DVec2::new(v[2], v[3]), w[1], d2, false);
    let params = DemParams {
        length: 40.0,
        height: 30.0,
        bottom_wall: false,
        ..Default::default()
    };
    let mut dem = Dem::new(m, params, g).unwrap();
    dem.evaluate_forces(&NO_GRAVITY);
    let gr = dem.grains();
    let (f0, f1) = (gr.force[0], gr.force[1]);
    if gap >= 0.0 {
        prop_assert!(
            f0 == DVec2::ZERO && f1 == DVec2::ZERO && gr.torque[0] == 0.0 && gr.torque[1] == 0.0,
            "force without overlap"
        );
        return Ok(());
    }
    prop_assert!(f0 == -f1, "forces not exactly opposite: {:?} {:?}", f0, f1);
    let (t0, t1) = (gr.torque[0], gr.torque[1]);
    let overlap = -gap;
    let (l0, l1) = (gr.radius[0] - 0.5 * overlap, gr.radius[1] - 0.5 * overlap);
    prop_assert!(
        (t0 * l1 - t1 * l0).abs() <= 1e-12 * (t0.abs() + t1.abs()) * (d1 + d2),
        "torques not l_i F_t"
    );
    // angular momentum about the origin: τ_y = z F_x − x F_z per grain plus spin torques
    let lz = |x: DVec2, f: DVec2| x.y * f.x - x.x * f.y;
    let total = lz(gr.pos[0], f0) + lz(gr.pos[1], f1) + t0 + t1;
    let scale = (f0.length() * 30.0 + t0.abs() + t1.abs()).max(1e-300);
    prop_assert!(
        total.abs() <= 1e-10 * scale,
        "angular momentum not conserved: {} (scale {})",
        total,
        scale
    );
    Ok(())
}

/// A full binary collision never creates kinetic energy (translational + rotational).
fn check_dissipation<M: ContactModel + Copy>(
    m: M,
    d1: f64,
    d2: f64,
    v: f64,
    b: f64,
    w: [f64; 2],
) -> Result<(), TestCaseError> {
    let mut g = Grains::default();
    let x0 = DVec2::new(10.0, 10.0);
    // impact parameter b (fraction of the contact distance) gives an oblique collision
    let off = b * 0.5 * (d1 + d2);
    g.push(0, x0, DVec2::new(0.5 * v, 0.0), w[0], d1, false);
    g.push(
        1,
        x0 + DVec2::new(0.5 * (d1 + d2) + 0.02, off),
        DVec2::new(-0.5 * v, 0.0),
        w[1],
        d2,
        false,
    );
    let params = DemParams {
        length: 40.0,
        height: 30.0,
        bottom_wall: false,
        ..Default::default()
    };
    let mut dem = Dem::new(m, params, g).unwrap();
    let ke = |d: &Dem<M>| {
        let x = d.diagnostics();
        x.kinetic_translational + x.kinetic_rotational
    };
    let e0 = ke(&dem);
    let mut touched = false;
    for _ in 0..200_000 {
        dem.run(1, &NO_GRAVITY).unwrap();
        let c = dem.diagnostics().contacts;
        if c > 0 {
            touched = true;
        } else if touched {
            break;
        }
    }
    prop_assume!(touched);
    prop_assert!(
        ke(&dem) <= e0 * (1.0 + 1e-9),
        "energy created: {} -> {}",
        e0,
        ke(&dem)
    );
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn force_bounds(e in 0.05f64..1.0, mu in 0.0f64..1.5, d1 in 0.8f64..1.2, d2 in 0.8f64..1.2, overlap in 1e-6f64..0.1, vn in -20.0f64..20.0, vt in -20.0f64..20.0, h0 in -0.05f64..0.05) {
        check_bounds(&linear(e, mu, true), mu, d1, d2, overlap, vn, vt, h0)?;
        check_bounds(&linear(e, mu, false), mu, d1, d2, overlap, vn, vt, h0)?;
        check_bounds(&hertz(e, mu), mu, d1, d2, overlap, vn, vt, h0)?;
    }

    #[test]
    fn pair_forces_opposite(d1 in 0.8f64..1.2, d2 in 0.8f64..1.2, gap in -0.05f64..0.05, angle in 0.0f64..std::f64::consts::TAU,
                            v in proptest::array::uniform4(-5.0f64..5.0), w in proptest::array::uniform2(-20.0f64..20.0)) {
        check_pair(linear(0.9, 0.5, true), d1, d2, gap, angle, v, w)?;
        check_pair(linear(0.9, 0.5, false), d1, d2, gap, angle, v, w)?;
        check_pair(hertz(0.9, 0.5), d1, d2, gap, angle, v, w)?;
    }

    #[test]
    fn collisions_dissipate(e in 0.3f64..1.0, mu in 0.0f64..1.0, d1 in 0.8f64..1.2, d2 in 0.8f64..1.2, v in 0.05f64..5.0, b in -0.9f64..0.9, w in proptest::array::uniform2(-5.0f64..5.0)) {
        check_dissipation(linear(e, mu, true), d1, d2, v, b, w)?;
        check_dissipation(linear(e, mu, false), d1, d2, v, b, w)?;
        check_dissipation(hertz(e, mu), d1, d2, v, b, w)?;
    }
}
