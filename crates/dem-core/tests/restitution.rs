//! Binary normal collisions: the measured restitution equals the configured e within 1 %
//! for impact speeds over three decades, for equal and unequal grains and grain–wall
//! impacts, for the linear and Hertz models (issue 3).
//!
//! Time resolution: the dashpot force jumps to c_n v at first touch, so the partial first
//! step carries an impulse error of order 2ζ·π/N (N steps per contact): 0.4 % for e = 0.9
//! (ζ = 0.034) at the default N = 50, but ~3 % for e = 0.5 (ζ = 0.22). Strongly damped
//! cases are therefore tested at N = 200 (e = 0.5) and N = 1000 (e = 0.1, overdamped,
//! ζ = 1.24), as `DemParams::steps_per_contact` advises. Reference: the definition
//! e = −v_n,after/v_n,before; both models compute their damping from e exactly
//! (restitution.rs: Schwager & Pöschel 2007 for the clipped linear dashpot; the Tsuji-form
//! Hertz collision solved in its dimensionless form).

mod common;
use common::*;
use saltus_dem_core::contact::restitution::{
    hertz_collision, hertz_damping_coefficient, linear_damping_ratio, linear_restitution,
};
use saltus_dem_core::{
    ContactModel, DVec2, Dem, DemParams, Grains, Gravity, HertzMindlin, LinearSpringDashpot,
    Tangential,
};

fn measure_pair<M: ContactModel>(model: M, d1: f64, d2: f64, v: f64, n: f64) -> f64 {
    let mut dem = pair_dem(model, d1, d2, v, n);
    let max = (10.0 * (d1 + d2) / v / dem.dt()) as u64 + 200_000;
    run_until_separated(&mut dem, max);
    let g = dem.grains();
    let rel = g.vel[1].x - g.vel[0].x;
    rel / v
}

fn measure_wall<M: ContactModel>(model: M, d: f64, v: f64, n: f64) -> f64 {
    let mut g = Grains::default();
    g.push(
        0,
        DVec2::new(10.0, 0.5 * d + 1e-3),
        DVec2::new(0.0, -v),
        0.0,
        d,
        false,
    );
    let params = DemParams {
        length: 40.0,
        height: 20.0,
        steps_per_contact: n,
        ..Default::default()
    };
    let mut dem = Dem::new(model, params, g).unwrap();
    let max = (1.0 / v / dem.dt()) as u64 + 200_000;
    let mut touched = false;
    for _ in 0..max {
        dem.run(1, &NO_GRAVITY).unwrap();
        let z = dem.grains().pos[0].y;
        if z < 0.5 * d {
            touched = true;
        } else if touched {
            return dem.grains().vel[0].y / v;
        }
    }
    panic!("no rebound");
}

fn measure_glued<M: ContactModel>(model: M, d: f64, dg: f64, v: f64, n: f64) -> f64 {
    let mut g = Grains::default();
    g.push(0, DVec2::new(10.0, 0.5 * dg), DVec2::ZERO, 0.0, dg, true);
    g.push(
        1,
        DVec2::new(10.0, dg + 0.5 * d + 1e-3),
        DVec2::new(0.0, -v),
        0.0,
        d,
        false,
    );
    let params = DemParams {
        length: 40.0,
        height: 20.0,
        steps_per_contact: n,
        ..Default::default()
    };
    let mut dem = Dem::new(model, params, g).unwrap();
    let max = (1.0 / v / dem.dt()) as u64 + 200_000;
    run_until_separated(&mut dem, max);
    dem.grains().vel[1].y / v
}

const SPEEDS: [f64; 4] = [0.01, 0.1, 1.0, 10.0];

/// Checks e within 1 % over [`SPEEDS`] for equal and unequal pairs, a grain on the bottom
/// wall (diameter `wall_d`) and, with `glued`, a grain on a glued grain.
fn assert_restitution<M: ContactModel + Copy>(
    label: &str,
    model: M,
    e: f64,
    n: f64,
    wall_d: f64,
    glued: bool,
) {
    let check = |what: &str, m: f64, v: f64| {
        assert!(
            (m / e - 1.0).abs() < 0.01,
            "{label} {what}, e = {e}, v = {v}: measured {m}"
        );
    };
    for v in SPEEDS {
        for (d1, d2) in [(1.0, 1.0), (0.8, 1.2)] {
            check(
                &format!("pair {d1}/{d2}"),
                measure_pair(model, d1, d2, v, n),
                v,
            );
        }
        check("wall", measure_wall(model, wall_d, v, n), v);
        if glued {
            check("glued", measure_glued(model, 0.9, 1.2, v, n), v);
        }
    }
}

#[test]
fn linear_restitution_is_exact() {
    for (e, n) in [(0.9, 50.0), (0.5, 200.0), (0.1, 1000.0)] {
        for tang in [
            Tangential::ViscousCoulomb { damping_ratio: 1.0 },
            Tangential::Spring {
                stiffness_ratio: 2.0 / 7.0,
                damping_ratio: 0.5,
            },
        ] {
            let model = LinearSpringDashpot {
                restitution: e,
                tangential: tang,
                stiffness: Some(1e5),
                ..Default::default()
            }
            .model()
            .unwrap();
            assert_restitution(&format!("linear {tang:?}"), model, e, n, 1.1, true);
        }
    }
}

#[test]
fn hertz_restitution_is_exact() {
    for (e, n) in [(0.9, 50.0), (0.5, 200.0)] {
        let model = HertzMindlin {
            restitution: e,
            young: Some(1e6),
            reference_speed: 10.0,
            ..Default::default()
        }
        .model()
        .unwrap();
        assert_restitution("Hertz", model, e, n, 1.0, true);
    }
}

/// The inversions are exact, e(ζ(e)) = e, and the clipping matters: the classical
/// (unclipped) damping ratio ζ = −ln e/√(π² + ln²e) would give e = 0.55 instead of 0.5 once
/// the force is clipped at zero, and e < e⁻² ≈ 0.135 needs an overdamped ζ > 1, where the
/// classical formula has no solution.
#[test]
fn restitution_relations() {
    for e in [0.99, 0.9, 0.5, 0.2, 0.135, 0.1, 0.01] {
        let z = linear_damping_ratio(e);
        assert!((linear_restitution(z) - e).abs() < 1e-12, "e = {e}");
        let a = hertz_damping_coefficient(e);
        assert!((hertz_collision(a).0 - e).abs() < 1e-6, "Hertz e = {e}");
    }
    let classical = -(0.5f64).ln() / (std::f64::consts::PI.powi(2) + (0.5f64).ln().powi(2)).sqrt();
    assert!(
        (linear_restitution(classical) - 0.55).abs() < 0.005,
        "{}",
        linear_restitution(classical)
    );
    assert!(linear_damping_ratio(0.1) > 1.0);
    // Undamped Hertz collision duration in t0 = δ0/v0 units: 2∫dy/√(1 − 4/5 y^{5/2}) = 3.2181
    assert!(
        (hertz_collision(0.0).1 - 3.2181).abs() < 1e-3,
        "{}",
        hertz_collision(0.0).1
    );
    assert!((hertz_collision(0.0).0 - 1.0).abs() < 1e-6);
    let _ = Gravity::default();
}

/// A contact episode open when the diagnostics are reset is not counted as an impact when it
/// ends (its approach speed belonged to the time before the reset), while the same collision
/// without a reset is one impact at its approach speed.
#[test]
fn an_episode_open_at_a_reset_is_not_an_impact() {
    let model = || {
        LinearSpringDashpot {
            restitution: 0.9,
            stiffness: Some(1e5),
            ..Default::default()
        }
        .model()
        .unwrap()
    };
    let v = 2.0;
    for reset in [false, true] {
        let mut dem = pair_dem(model(), 1.0, 1.0, v, 50.0);
        // step into the contact, then (maybe) reset in the middle of it
        let mut steps = 0;
        while dem.diagnostics().contacts == 0 {
            dem.run(1, &NO_GRAVITY).unwrap();
            steps += 1;
            assert!(steps < 100_000, "no contact");
        }
        dem.run(5, &NO_GRAVITY).unwrap();
        if reset {
            dem.reset_contact_stats();
        }
        run_until_separated(&mut dem, 1_000_000);
        let s = dem.contact_stats();
        if reset {
            assert_eq!(s.impacts, 0, "{s:?}");
        } else {
            assert_eq!(s.impacts, 1, "{s:?}");
            assert!((s.max_impact_speed - v).abs() < 0.05 * v, "{s:?}");
        }
    }
}
