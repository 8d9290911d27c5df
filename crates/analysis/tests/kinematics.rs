//! Predicted kinematics of a condition against the physics notes (§5.2, §6.4, §7.4) and
//! against exact ballistic results.

use proptest::prelude::*;
use saltus_analysis::laws::kinematics::{
    self, BED_FRICTION, Kinematics, expected_impact_speed, grains_in_flight, hop_height,
    launch_speed, length_for_grains_in_flight, threshold_theta,
};

fn d_star(s: f64, ga: f64) -> f64 {
    s.powf(1.0 / 6.0) * ga.powf(2.0 / 3.0)
}

/// A ballistic hop launched at w: the time average of v_z² is w²/3 (so w = √(3h)), it lasts
/// 2w and peaks at w²/2 (numerical quadrature of v_z = w − t).
#[test]
fn ballistic_hop_has_the_stated_mean_vz2_time_and_apex() {
    for h in [0.3, 1.0, 20.0, 426.0] {
        let w = launch_speed(h);
        let t_hop = kinematics::hop_time(h);
        let n = 100_000;
        let mean_vz2: f64 = (0..n)
            .map(|k| {
                let t = (k as f64 + 0.5) / n as f64 * t_hop;
                (w - t).powi(2)
            })
            .sum::<f64>()
            / n as f64;
        assert!((mean_vz2 - h).abs() < 1e-6 * h, "h = {h}: {mean_vz2}");
        assert!((t_hop - 2.0 * w).abs() < 1e-12);
        assert!((kinematics::peak_height(h) - w * w / 2.0).abs() < 1e-9 * h);
    }
}

/// Threshold and hop height against the seed-law table of physics notes §6.4
/// (Θt and hop/d columns, rounded there to 2–3 digits).
#[test]
fn threshold_and_hop_height_match_the_seed_law_table() {
    for (s, ga, theta_t, hop) in [
        (100.0, 20.0, 0.0124, 4.9),
        (2000.0, 10.0, 0.0033, 20.0),
        (2000.0, 5.0, 0.0079, 13.0),
        (5e4, 2.0, 0.0020, 58.0),
        (2.5e5, 1.0, 0.0013, 107.0),
        (1e7, 0.2, 0.0005, 426.0),
    ] {
        let ds = d_star(s, ga);
        let t = threshold_theta(s, ga, ds);
        let h = hop_height(s, ga, ds);
        assert!(
            (t / theta_t - 1.0).abs() < 0.1,
            "s {s} Ga {ga}: Theta_t {t}"
        );
        assert!((h / hop - 1.0).abs() < 0.05, "s {s} Ga {ga}: hop {h}");
    }
}

/// Impact speeds at the threshold against the reconstructed periodic orbits of physics
/// notes §6.4 (Earth 21–28, s = 5e4 57–76, Mars 89–117 √(g̃d)); at s = 1e7 (orbits 235–274)
/// the prediction is high, never low.
#[test]
fn impact_speed_lies_in_the_reconstructed_ranges() {
    for (s, ga, lo, hi) in [
        (2000.0, 10.0, 21.0, 28.0),
        (5e4, 2.0, 57.0, 76.0),
        (5e4, 10.0, 57.0, 76.0),
        (2.5e5, 1.0, 89.0, 117.0),
    ] {
        let ds = d_star(s, ga);
        let v = expected_impact_speed(s, ga, threshold_theta(s, ga, ds), ds);
        assert!(v >= lo && v <= hi, "s {s} Ga {ga}: {v} not in [{lo}, {hi}]");
    }
    let ds = d_star(1e7, 0.2);
    let v = expected_impact_speed(1e7, 0.2, threshold_theta(1e7, 0.2, ds), ds);
    assert!(v > 274.0 && v < 1.6 * 274.0, "Pluto: {v}");
}

/// Grains in flight: physics notes §7.4, (Θ − Θt)/μ (L/d) 6/π ≈ 3000 (Θ − Θt) at L = 1000 d
/// with μ = 0.63 (here μ_b = 0.6).
#[test]
fn grains_in_flight_follow_the_transported_mass() {
    let n = grains_in_flight(0.0133, 0.0033, 1000.0);
    let want = 0.01 / BED_FRICTION * 1000.0 * 6.0 / std::f64::consts::PI;
    assert!((n - want).abs() < 1e-9 * want);
    assert!((n / 30.3 - 0.63 / BED_FRICTION).abs() < 0.01, "{n}");
    assert_eq!(grains_in_flight(0.003, 0.0033, 1000.0), 0.0);
    assert!(length_for_grains_in_flight(30.0, 0.003, 0.0033).is_infinite());
}

proptest! {
    /// The length for n grains in flight holds n grains in flight; speeds grow with Θ.
    #[test]
    fn length_and_speed_are_consistent(s in 2.0f64..1e7, ga in 0.1f64..100.0,
                                       mult in 1.05f64..10.0, n in 1.0f64..1000.0) {
        let ds = d_star(s, ga);
        let tt = threshold_theta(s, ga, ds);
        let theta = mult * tt;
        let l = length_for_grains_in_flight(n, theta, tt);
        prop_assert!((grains_in_flight(theta, tt, l) / n - 1.0).abs() < 1e-9);
        let k0 = Kinematics::of(s, ga, tt, ds);
        let k1 = Kinematics::of(s, ga, theta, ds);
        prop_assert!(k1.impact_speed > k0.impact_speed);
        prop_assert!(k1.hop_length > k0.hop_length);
        prop_assert!(k0.impact_speed >= k0.launch_speed);
        prop_assert!((k1.hop_length - k1.grain_speed * k1.hop_time).abs() < 1e-9 * k1.hop_length);
    }
}
