//! The grain pass skips a chunk's bottom-wall loop where that loop would do nothing (no
//! mobile grain touching the wall, no wall history left to reset): the same bits as running
//! it at every force pass (issue 10).
//!
//! The scene is a dilute cloud of mobile grains over a bare wall (no glued layer), so that
//! grains land, bounce and leave the wall and every chunk switches between skipping and
//! running its loop; the tangential spring keeps wall histories that must be reset when a
//! grain leaves. Runs are cut into segments of different lengths (each `run` starts and ends
//! with the passes that do not both compute forces and start a step), and the state is moved
//! by hand (`grains_mut`) and exported and imported in the middle, under gravity alone and
//! with a velocity-dependent force (the drag path's blocks).

use proptest::prelude::*;
use saltus_dem_core::{
    DVec2, Dem, DemParams, ExternalForce, Grains, Gravity, LinearDamping, LinearSpringDashpot,
    Tangential,
};

fn model() -> saltus_dem_core::contact::Linear {
    LinearSpringDashpot {
        stiffness: Some(1e4),
        restitution: 0.9,
        friction: 0.5,
        tangential: Tangential::Spring {
            stiffness_ratio: 2.0 / 7.0,
            damping_ratio: 0.5,
        },
    }
    .model()
    .unwrap()
}

/// `n` grains on a loose lattice from z = 0.6 d up, with pseudo-random sizes and velocities
/// from `seed` (a 64-bit LCG: the test needs variety, not statistics).
fn cloud(
    seed: u64,
    n: usize,
    length: f64,
    threads: usize,
) -> Dem<saltus_dem_core::contact::Linear> {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut uniform = |lo: f64, hi: f64| {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((s >> 11) as f64 / (1u64 << 53) as f64)
    };
    let mut g = Grains::default();
    let nx = (length / 3.0) as usize;
    for k in 0..n {
        let (col, row) = (k % nx, k / nx);
        let d = uniform(0.8, 1.2);
        g.push(
            k as u32,
            DVec2::new(
                (col as f64 + 0.5) * length / nx as f64,
                0.6 + 2.0 * row as f64 + uniform(0.0, 0.5),
            ),
            DVec2::new(uniform(-1.0, 1.0), uniform(-2.0, 1.0)),
            uniform(-1.0, 1.0),
            d,
            false,
        );
    }
    let params = DemParams {
        length,
        height: 2.0 * (n / nx) as f64 + 6.0,
        bottom_wall: true,
        ..Default::default()
    };
    Dem::new(model(), params, g)
        .unwrap()
        .with_threads(threads)
        .unwrap()
}

/// Runs `dem` through `segments` (steps per `run` call), nudging grain `nudge` onto the
/// wall after the second segment and exporting and re-importing the state after the third;
/// returns the state hash and floor-contact count after each segment, then a hash of the
/// forces of two force-only evaluations.
fn history<E: ExternalForce>(
    dem: &mut Dem<saltus_dem_core::contact::Linear>,
    ext: &E,
    segments: &[u64],
    nudge: usize,
) -> Vec<(u64, u64)> {
    let mut out = Vec::new();
    for (k, &steps) in segments.iter().enumerate() {
        dem.run(steps, ext).unwrap();
        out.push((dem.state_hash(), dem.contact_stats().floor_contacts));
        if k == 1 {
            // a grain put just below its radius, at a free spot on the wall: a wall contact
            // that no earlier pass predicted
            let g = dem.grains_mut();
            let (n, length) = (g.len(), 120.0);
            let i = nudge % n;
            let free = (0..480).map(|q| 0.25 * q as f64).find(|&x| {
                (0..n).all(|j| {
                    let dx = (g.pos[j].x - x).rem_euclid(length);
                    j == i || g.pos[j].y > 2.5 || dx.min(length - dx) > 1.25
                })
            });
            let x = free.expect("a free spot on the wall");
            g.pos[i] = DVec2::new(x, 0.98 * g.radius[i]);
            g.vel[i] = DVec2::ZERO;
        }
        if k == 2 {
            let st = dem.export_state();
            dem.import_state(st).unwrap();
        }
    }
    // force evaluations without motion (the passes that neither start nor end a step) right
    // after the last step's end, whose wall state they inherit, and then after each other
    for _ in 0..2 {
        dem.bench_force_kernel(ext);
        let g = dem.grains();
        let bits = g.force.iter().zip(&g.torque).fold(0u64, |h, (f, t)| {
            (h ^ f.x.to_bits() ^ f.y.to_bits().rotate_left(21) ^ t.to_bits().rotate_left(42))
                .wrapping_mul(0x100_0000_01b3)
        });
        out.push((bits, g.len() as u64));
    }
    out
}

/// The cloud run with the wall loops skipped where idle and with them forced on, under `ext`.
fn compare<E: ExternalForce>(
    ext: &E,
    seed: u64,
    threads: usize,
    first: u64,
    nudge: usize,
) -> Result<(), TestCaseError> {
    // 1 200 grains: three chunks of the grain pass
    let (n, length) = (1200, 120.0);
    let segments = [first, 1, 700, 2, 900];
    let mut skipping = cloud(seed, n, length, threads);
    let mut always = cloud(seed, n, length, threads);
    always.set_wall_loops_always(true);
    let a = history(&mut skipping, ext, &segments, nudge);
    let b = history(&mut always, ext, &segments, nudge);
    prop_assert_eq!(
        &a,
        &b,
        "hash and floor contacts after each segment, then the force-only passes' forces"
    );
    // the run exercised both sides: wall contacts, and loops skipped between them
    let floor = a[segments.len() - 1].1;
    prop_assert!(floor > 0, "no wall contact in the run");
    prop_assert!(
        skipping.wall_loops_skipped() > 0,
        "no wall loop was skipped"
    );
    prop_assert_eq!(always.wall_loops_skipped(), 0);
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(16))]
    /// Under gravity alone (velocity Verlet) and with a velocity-dependent force (the drag
    /// path's blocks: `LinearDamping`, solved exactly over each step like the fluid drag).
    #[test]
    fn skipping_idle_wall_loops_keeps_the_bits(
        seed in 0u64..1_000_000,
        threads in 1usize..=2,
        first in 1u64..400,
        nudge in 0usize..2000,
        damped in any::<bool>(),
    ) {
        if damped {
            let ext = LinearDamping {
                g: DVec2::new(0.0, -1.0),
                rate: 2.0,
            };
            compare(&ext, seed, threads, first, nudge)?;
        } else {
            compare(&Gravity::default(), seed, threads, first, nudge)?;
        }
    }
}

/// Over a glued layer no mobile grain reaches the wall: after the first force pass of each
/// list build every chunk skips its loop (the case the skip is for).
#[test]
fn a_bed_on_glued_grains_skips_its_wall_loops() {
    let mut g = Grains::default();
    let length = 60.0;
    for k in 0..60 {
        g.push(
            k,
            DVec2::new(k as f64 + 0.5, 0.5),
            DVec2::ZERO,
            0.0,
            1.0,
            true,
        );
    }
    for k in 0..600 {
        let (col, row) = (k % 50, k / 50);
        g.push(
            60 + k as u32,
            DVec2::new(
                1.2 * col as f64 + 0.6 + 0.3 * (row % 2) as f64,
                1.7 + 1.2 * row as f64,
            ),
            DVec2::ZERO,
            0.0,
            0.9 + 0.2 * ((k * 7) % 11) as f64 / 10.0,
            false,
        );
    }
    let params = DemParams {
        length,
        height: 30.0,
        ..Default::default()
    };
    let mut dem = Dem::new(model(), params, g).unwrap();
    let steps = 2000;
    dem.run(steps, &Gravity::default()).unwrap();
    assert_eq!(dem.contact_stats().floor_contacts, 0);
    // two chunks, one force pass per step; at most the passes right after a build run
    let builds = dem.neighbor_list().builds;
    let skipped = dem.wall_loops_skipped();
    assert!(
        skipped >= 2 * (steps - builds - 1),
        "{skipped} wall loops skipped in {steps} steps with {builds} list builds"
    );
    // force-only evaluations right after a step's end skip too (the kernel benchmark's way)
    dem.bench_force_kernel(&Gravity::default());
    assert_eq!(
        dem.wall_loops_skipped(),
        skipped + 2,
        "both chunks skip a force-only pass"
    );
}

/// A grain that lands on the wall in a pass that moves it without computing forces, then
/// force-only evaluations at that position: the second must not skip the wall loop on the
/// strength of the first (which found the contact but wrote no history).
#[test]
fn force_only_passes_after_a_landing_see_the_wall() {
    let build = |always: bool| {
        let mut g = Grains::default();
        g.push(0, DVec2::new(5.0, 3.0), DVec2::ZERO, 0.0, 1.0, false);
        let params = DemParams {
            length: 20.0,
            height: 10.0,
            ..Default::default()
        };
        let mut dem = Dem::new(model(), params, g).unwrap();
        dem.set_wall_loops_always(always);
        // two steps of the descent to z = r + v dt/2, the next drift to r − v dt/2
        let (v, dt) = (0.5, dem.dt());
        let g = dem.grains_mut();
        g.pos[0].y = g.radius[0] + 2.5 * v * dt;
        g.vel[0] = DVec2::new(0.0, -v);
        let none = Gravity(DVec2::ZERO);
        dem.run(2, &none).unwrap();
        assert_eq!(
            dem.contact_stats().floor_contacts,
            0,
            "touched a step early"
        );
        dem.bench_integrate_kernel(&none);
        assert!(
            dem.grains().pos[0].y < dem.grains().radius[0],
            "did not land"
        );
        dem.bench_force_kernel(&none);
        dem.bench_force_kernel(&none);
        (dem.grains().force[0], dem.wall_loops_skipped())
    };
    let (f_skip, skipped) = build(false);
    let (f_always, _) = build(true);
    assert!(f_always.y > 0.0, "the wall pushes the grain up: {f_always}");
    assert_eq!(
        f_skip.to_array().map(f64::to_bits),
        f_always.to_array().map(f64::to_bits)
    );
    // the second step's end pass, on the way down, skipped its loop
    assert!(skipped >= 1, "{skipped} wall loops skipped");
}
