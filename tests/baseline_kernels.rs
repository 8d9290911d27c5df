//! The pair kernel and the grain pass are compiled for the instruction set chosen at run
//! time (`pulp`: x86-64-v3, i.e. AVX2 with FMA, where the CPU has it) and give bitwise what
//! the baseline build gives: the same operations in the same order, no fused multiply-adds.
//! Checked on a bed with the fluid's drag (`FluidForce`, the coupled runs' force: the grain
//! pass's block hand-over, the drag kernel, the recorded drag impulses), with gravity only
//! (the plain velocity-Verlet path), and on grains falling onto the bare bottom wall, with
//! gravity and with a velocity-dependent force (the wall contact on both grain-pass paths),
//! by the state hash (positions, velocities, spins, contact histories), the force columns
//! and the recorded impulses. The beds span two grain chunks, so pairs across the chunk
//! boundary (exports and imports) are compared too. (`set_baseline_kernels` covers the DEM's
//! kernels only: the drag's block kernel is AVX2 in both runs; drag-laws' `block_kernel_*`
//! tests compare its builds.)
//!
//! On a CPU without AVX2 (or off x86-64) both runs use the baseline build, so the test
//! cannot tell them apart; it prints that (`cargo test -- --nocapture` shows it).

use saltus::coupling::forces::{FluidForce, drag_constants};
use saltus::dem::bed::{Polydispersity, Uniform, glued_layer};
use saltus::dem::contact::Linear;
use saltus::dem::{
    DVec2, Dem, DemParams, ExternalForce, Gravity, LinearDamping, LinearSpringDashpot,
};
use saltus::drag::Spherical;

#[path = "support/wind.rs"]
mod wind;

/// A bed of `layers` loose layers over a glued layer (`glued`), or with no glued layer on
/// the bare wall; grains with random velocities up to `speed`.
fn bed(length: f64, layers: usize, glued: bool, speed: f64) -> Dem<Linear> {
    let poly = Polydispersity::default();
    let mut rng = Uniform::new(7);
    let mut g = if glued {
        glued_layer(length, &poly, &mut rng, 0)
    } else {
        saltus::dem::Grains::default()
    };
    let n0 = g.len();
    let nx = length as usize;
    for k in 0..nx * layers {
        let (col, row) = (k % nx, k / nx);
        let x = (col as f64 + 0.5 + 0.5 * (row % 2) as f64) % length;
        let z = if glued { 1.45 } else { 0.7 } + 0.9 * row as f64;
        g.push(
            (n0 + k) as u32,
            DVec2::new(x, z),
            DVec2::new(rng.range(-speed, speed), rng.range(-speed, speed)),
            rng.range(-1.0, 1.0),
            rng.range(0.8, 1.2),
            false,
        );
    }
    let model = LinearSpringDashpot {
        stiffness: Some(2e4),
        ..Default::default()
    }
    .model()
    .expect("model");
    let params = DemParams {
        length,
        height: 40.0,
        dt: Some(2e-4),
        ..Default::default()
    };
    Dem::new(model, params, g).expect("bed")
}

/// Runs `steps` steps of `dem` with `force` in the baseline build and in the dispatched one
/// and asserts bitwise-equal states; returns the dispatched run (so the caller can check that
/// the case exercised what it is meant to).
fn same_bits<E: ExternalForce>(
    make: impl Fn() -> Dem<Linear>,
    force: &E,
    steps: u64,
) -> Dem<Linear> {
    let mut base = make();
    base.set_baseline_kernels(true);
    let mut disp = make();
    base.run(steps, force).expect("baseline run");
    disp.run(steps, force).expect("dispatched run");
    assert!(
        disp.grains().len() > saltus::dem::GRAIN_CHUNK,
        "the bed spans two grain chunks"
    );
    // the velocity changes by the velocity-dependent force (what the fluid receives)
    let (ab, ad) = (
        base.take_external_accumulator(),
        disp.take_external_accumulator(),
    );
    assert_eq!(ab.len(), ad.len());
    for i in 0..ab.len() {
        assert_eq!(
            ab[i].to_array().map(f64::to_bits),
            ad[i].to_array().map(f64::to_bits),
            "recorded impulse of grain {i}"
        );
    }
    assert_eq!(
        base.state_hash(),
        disp.state_hash(),
        "baseline and dispatched grain passes differ"
    );
    let (gb, gd) = (base.grains(), disp.grains());
    for i in 0..gb.len() {
        assert_eq!(
            gb.force[i].to_array().map(f64::to_bits),
            gd.force[i].to_array().map(f64::to_bits),
            "force of grain {i}"
        );
        assert_eq!(
            gb.torque[i].to_bits(),
            gd.torque[i].to_bits(),
            "torque of grain {i}"
        );
    }
    disp
}

/// Pair contacts at the end of the run, and wall contacts over it.
fn contacts(d: &Dem<Linear>) -> (usize, u64) {
    (d.diagnostics().contacts, d.contact_stats().floor_contacts)
}

#[test]
fn dispatched_kernels_are_bitwise_baseline() {
    #[cfg(target_arch = "x86_64")]
    let avx2 = pulp::x86::V3::try_new().is_some();
    #[cfg(not(target_arch = "x86_64"))]
    let avx2 = false;
    if !avx2 {
        eprintln!("no AVX2 on this CPU: both runs use the baseline build");
    }
    // the fluid's drag: a log-law wind from z = 6 over the bed, s = 2000, Ga = 10
    let table = wind::log_law(6.0);
    let law = Spherical::default();
    let fluid = wind::fluid();
    let wind = FluidForce {
        law: &law,
        table: &table,
    };
    let windy_bed = || {
        let mut dem = bed(90.0, 6, true, 3.0);
        dem.set_external_constants(|r| drag_constants(&law, fluid, r));
        dem
    };
    let (pairs, _) = contacts(&same_bits(windy_bed, &wind, 400));
    assert!(pairs > 100, "the bed has contacts ({pairs})");
    // gravity only
    let (pairs, _) = contacts(&same_bits(
        || bed(90.0, 6, true, 3.0),
        &Gravity::default(),
        400,
    ));
    assert!(pairs > 100, "the bed has contacts ({pairs})");
    // grains falling onto the bare wall (no glued layer), with gravity only (the plain
    // path) and with a velocity-dependent force (the block path, whose wall contacts are
    // summed in a loop of their own): the wall holds them up on both
    let damping = LinearDamping {
        g: DVec2::new(0.0, -1.0),
        rate: 0.5,
    };
    for d in [
        same_bits(|| bed(90.0, 6, false, 1.0), &Gravity::default(), 1500),
        same_bits(|| bed(90.0, 6, false, 1.0), &damping, 1500),
    ] {
        let (_, floor) = contacts(&d);
        assert!(
            floor > 1000,
            "grains touched the bottom wall ({floor} wall contacts)"
        );
        let g = d.grains();
        let lowest = (0..g.len())
            .map(|i| g.pos[i].y - g.radius[i])
            .fold(f64::INFINITY, f64::min);
        assert!(lowest > -0.02, "a grain sank {lowest} d into the wall");
    }
}
