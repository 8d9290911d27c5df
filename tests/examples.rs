//! The library-use examples in `examples/` run and do what they say.

#[path = "../examples/custom_drag.rs"]
mod custom_drag;
#[path = "../examples/observer.rs"]
mod observer;

use std::path::Path;

use saltus::coupling::StopReason;
use saltus::drag::{DragLaw, Grain, Spherical};

#[test]
fn custom_drag_law_runs_in_a_coupled_simulation() {
    let o = custom_drag::run().unwrap();
    assert_eq!(o.stop, StopReason::Duration);
    assert!(o.samples >= 10);
    assert!(
        o.q.is_finite() && o.q > 0.0,
        "grains are transported: Q = {}",
        o.q
    );
    // the law was really used: the same scene with the scene's own drag law ends elsewhere
    let mut default_law =
        saltus::coupling::build(custom_drag::small_scene(), Path::new("."), None, |_, _| {})
            .unwrap();
    assert_eq!(default_law.run(&mut ()), StopReason::Duration);
    assert_ne!(default_law.state_hash(), o.state_hash);
    // and its settling velocity differs from the default law's
    let (fluid, grain) = (
        o.fluid,
        Grain {
            diameter: 1.0,
            density: 1.0,
        },
    );
    let v_default = Spherical::default().settling_velocity(fluid, grain, 1.0);
    assert!(
        (o.settling / v_default - 1.0).abs() > 0.05,
        "{} vs {v_default}",
        o.settling
    );
    // and it balances the weight exactly
    let f = custom_drag::SchillerNaumann.force_magnitude(o.settling, fluid, 1.0);
    assert!((f / grain.mass() - 1.0).abs() < 1e-12);
}

#[test]
fn observer_sees_every_sample() {
    let (stop, f) = observer::run().unwrap();
    assert_eq!(stop, StopReason::Duration);
    // 4 √(d/g̃) of averaging sampled every 0.25
    assert!(f.t.len() >= 16, "{} samples", f.t.len());
    assert!(f.t.windows(2).all(|w| w[1] > w[0]));
    // launched grains fly above the bed
    assert!(f.highest.iter().all(|h| *h > f.bed_top));
    assert!(f.in_flight.iter().any(|&n| n > 0));
}
