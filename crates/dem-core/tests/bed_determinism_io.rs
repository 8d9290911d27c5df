//! Bed preparation, bitwise determinism across thread counts, neighbour search, files.

mod common;
use common::*;
use proptest::prelude::*;
use saltus_dem_core::bed::{self, BedSpec, Polydispersity, Uniform};
use saltus_dem_core::io::{
    BinReader, BinWriter, load_bed, read_lammps_data, read_state, save_bed, write_state,
};
use saltus_dem_core::neighbor::{ALLOWANCE_FAST, FAST_REACH, FAST_SHARE_MAX};
use saltus_dem_core::{DVec2, Dem, DemParams, Grains, Gravity, LinearSpringDashpot, Tangential};

fn spring_model() -> saltus_dem_core::contact::Linear {
    LinearSpringDashpot {
        tangential: Tangential::Spring {
            stiffness_ratio: 2.0 / 7.0,
            damping_ratio: 0.5,
        },
        ..Default::default()
    }
    .model()
    .unwrap()
}

/// A settled bed: kinetic energy decays below the threshold, the largest overlap stays below
/// 1 % of d, and the bulk areal packing fraction Σπr²/area lies between the random-loose
/// packing of frictional discs (≈ 0.76–0.80, e.g. Silbert 2010 in 3D and its 2D analogues)
/// and random close packing of polydisperse frictionless discs (≈ 0.84–0.85; O'Hern et al.
/// 2003, PRE 68, 011306, find 0.84 for bidisperse discs): we require [0.76, 0.86].
#[test]
fn settled_bed_quality() {
    for tang in [
        Tangential::ViscousCoulomb { damping_ratio: 1.0 },
        Tangential::Spring {
            stiffness_ratio: 2.0 / 7.0,
            damping_ratio: 0.5,
        },
    ] {
        let model = LinearSpringDashpot {
            tangential: tang,
            ..Default::default()
        }
        .model()
        .unwrap();
        let params = DemParams {
            length: 40.0,
            height: 30.0,
            ..Default::default()
        };
        let spec = BedSpec {
            layers: 8.0,
            seed: 11,
            ..Default::default()
        };
        let mut kes = Vec::new();
        let (dem, report) = bed::prepare(model, params, &spec, |t, ke| kes.push((t, ke))).unwrap();
        assert!(report.settled, "{report:?}");
        assert!(
            report.max_overlap < 0.01,
            "max overlap {} d",
            report.max_overlap
        );
        // KE decays: late values far below early ones
        let early = kes.iter().take(5).map(|k| k.1).fold(0.0, f64::max);
        assert!(
            report.ke_per_grain < 1e-4 * early,
            "KE did not decay: {early} -> {}",
            report.ke_per_grain
        );
        let phi = bed::areal_packing_fraction(dem.grains(), params.length, 2.0, report.top - 2.0);
        assert!(
            (0.76..=0.86).contains(&phi),
            "{tang:?}: packing fraction {phi}"
        );
        assert_eq!(report.mobile, (8.0 * 40.0f64).round() as usize);
    }
}

/// Same seed → same bed; different seed → different bed.
#[test]
fn bed_is_reproducible() {
    let params = DemParams {
        length: 20.0,
        height: 20.0,
        ..Default::default()
    };
    let spec = BedSpec {
        layers: 4.0,
        seed: 5,
        max_time: 10.0,
        ..Default::default()
    };
    let a = bed::prepare(spring_model(), params, &spec, |_, _| {})
        .unwrap()
        .0
        .state_hash();
    let b = bed::prepare(spring_model(), params, &spec, |_, _| {})
        .unwrap()
        .0
        .state_hash();
    let c = bed::prepare(
        spring_model(),
        params,
        &BedSpec { seed: 6, ..spec },
        |_, _| {},
    )
    .unwrap()
    .0
    .state_hash();
    assert_eq!(a, b);
    assert_ne!(a, c);
}

/// The seeded stream is pinned: a dependency bump that changed values would fail here.
#[test]
fn random_stream_is_pinned() {
    let mut u = Uniform::new(42);
    let first: Vec<u64> = (0..3).map(|_| (u.next_f64() * 1e9) as u64).collect();
    assert_eq!(
        first, GOLDEN_UNIFORM,
        "rand_pcg stream changed: re-mint beds and golden hashes deliberately"
    );
}
const GOLDEN_UNIFORM: [u64; 3] = [GOLDEN_U0, GOLDEN_U1, GOLDEN_U2];
const GOLDEN_U0: u64 = 226_512_517;
const GOLDEN_U1: u64 = 239_106_690;
const GOLDEN_U2: u64 = 760_833_410;

/// A falling, colliding system of ~4000 grains (8 chunks) with tangential history.
fn busy_system(threads: usize) -> Dem<saltus_dem_core::contact::Linear> {
    let length = 300.0;
    let mut rng = Uniform::new(99);
    let mut g = bed::glued_layer(length, &Polydispersity::default(), &mut rng, 0);
    let n0 = g.len();
    let nx = 230;
    for k in 0..nx * 16 {
        let (col, row) = (k % nx, k / nx);
        let d = rng.range(0.8, 1.2);
        g.push(
            (n0 + k) as u32,
            DVec2::new(
                (col as f64 + 0.5) * length / nx as f64,
                1.8 + 1.25 * row as f64,
            ),
            DVec2::new(rng.range(-1.0, 1.0), rng.range(-1.5, 0.5)),
            rng.range(-1.0, 1.0),
            d,
            false,
        );
    }
    let params = DemParams {
        length,
        height: 40.0,
        ..Default::default()
    };
    Dem::new(spring_model(), params, g)
        .unwrap()
        .with_threads(threads)
        .unwrap()
}

/// Bitwise identical results for any thread count, and against a golden hash that is
/// re-minted only on intended physics changes.
#[test]
fn identical_for_any_thread_count() {
    let mut hashes = Vec::new();
    for threads in [1, 2, 3] {
        let mut dem = busy_system(threads);
        dem.run(6000, &Gravity::default()).unwrap();
        let c = dem.diagnostics().contacts;
        assert!(c > 1000, "system must be colliding: {c} contacts");
        hashes.push(dem.state_hash());
    }
    assert_eq!(hashes[0], hashes[1], "1 vs 2 threads");
    assert_eq!(hashes[0], hashes[2], "1 vs 3 threads");
    assert_eq!(
        hashes[0], GOLDEN_STATE_HASH,
        "golden hash changed: intended physics change? re-mint GOLDEN_STATE_HASH = {:#x}",
        hashes[0]
    );
}
/// Re-mint only on an intended change of the physics or its numerics.
///
/// History: 0xc843_bf79_2dc0_8bb1 until the neighbour list was rebuilt on true displacements
/// (the two largest since the last build exceeding the skin) instead of on a bound from the
/// largest speed (issue 10). The kernels' arithmetic did not change: with the old rebuild
/// schedule restored by hand (a one-off local check during that change, not kept in the
/// suite, so it cannot be re-run from here), the restructured kernels reproduced
/// 0xc843_bf79_2dc0_8bb1 bit for bit; the new schedule rebuilds (and re-sorts) at other steps, which reorders the grains and
/// hence the summation order of their forces. Then 0xa331_4ff9_1463_41e9 until each grain got
/// its own displacement allowance (half the skin; half its gap to the nearest grain for a
/// grain without pairs), which moved the rebuilds again; the arithmetic of the kernels is
/// unchanged. Then 0x0077_1831_096a_a166 until the allowances of grains in flight and of
/// fast grains with a pair were taken from their neighbours outside the list
/// (`neighbor::allowances`): the rebuilds (and re-sorts, and the wrapping of x) moved again;
/// only `allowances` changed, not the kernels. Then 0x639c_61e5_8956_188c until a grain
/// faster than `ALLOWANCE_FAST` was listed with its neighbours up to `FAST_REACH` beyond the
/// skin (`neighbor::fast_pairs`): its allowance grew, and the rebuilds moved again. The
/// touching pairs and their order are the same whatever the list's extra pairs, and with
/// `FAST_REACH = 0.0` this test reproduced 0x639c_61e5_8956_188c bit for bit (a one-off
/// local check during that change). Then 0xdb7c_8696_5c67_255d until the wider pairs were
/// given only while the fast grains are at most `FAST_SHARE_MAX` of the mobile ones
/// (`neighbor::wide_lists`): this system's grains start at up to 1.8 √(g̃d) and its builds
/// are all above that share, so it is back to the lists, and the hash, of before the wider
/// pairs (a one-off log of its 78 builds during that change: 38–81 % of the mobile grains
/// fast; the hash alone does not show it, as it covers the state, not the list). The
/// wider pairs are checked by `neighbour_list_matches_brute_force`, its fixed cases, and the
/// allowance tests.
const GOLDEN_STATE_HASH: u64 = 0x639c_61e5_8956_188c;

/// Export → binary file → import continues bitwise identically (tangential histories and
/// neighbour lists included).
#[test]
fn export_import_continues_bitwise() {
    let mut a = busy_system(2);
    a.run(500, &Gravity::default()).unwrap();
    let mut w = BinWriter::new(b"TESTSTA\x01");
    write_state(&mut w, &a.export_state());
    let bytes = w.finish();
    a.run(700, &Gravity::default()).unwrap();
    let mut b = busy_system(1);
    let r = &mut BinReader::new(&bytes, b"TESTSTA\x01", std::path::Path::new("mem")).unwrap();
    b.import_state(read_state(r).unwrap()).unwrap();
    b.run(700, &Gravity::default()).unwrap();
    assert_eq!(a.state_hash(), b.state_hash());
    assert!(
        !a.contact_histories().is_empty(),
        "the test must carry tangential histories"
    );
    // a corrupted byte is detected
    let mut bad = bytes.clone();
    bad[100] ^= 1;
    assert!(
        BinReader::new(&bad, b"TESTSTA\x01", std::path::Path::new("mem"))
            .unwrap_err()
            .to_string()
            .contains("checksum")
    );
}

#[test]
fn bed_file_round_trip_and_lammps_reader() {
    let dir = std::env::temp_dir().join(format!("saltus-dem-io-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let dem = busy_system(1);
    let p = dir.join("bed.bin");
    save_bed(&p, dem.grains(), 300.0, 40.0).unwrap();
    let (g, l, h) = load_bed(&p).unwrap();
    assert_eq!((l, h), (300.0, 40.0));
    assert_eq!(&g, dem.grains());
    let text = "LAMMPS data file\n\n3 atoms\n2 atom types\n\n0 10 xlo xhi\n0 5 ylo yhi\n-0.5 0.5 zlo zhi\n\nAtoms # sphere\n\n1 2 1.0 1 0.5 0.5 0 0 0 0\n2 1 0.9 1 3.0 2.0 0 0 0 0\n3 1 1.1 1 9.9 1.0 0 0 0 0\n\nVelocities\n\n1 0 0 0 0 0 0\n2 0.5 -1.0 0 0 0 2.0\n3 0 0 0 0 0 0\n";
    let lp = dir.join("x.data");
    std::fs::write(&lp, text).unwrap();
    let d = read_lammps_data(&lp).unwrap();
    assert_eq!(d.grains.len(), 3);
    assert!(d.grains.is_glued(0) && !d.grains.is_glued(1));
    assert_eq!(d.grains.vel[1], DVec2::new(0.5, -1.0));
    assert_eq!(d.grains.spin[1], -2.0, "LAMMPS ω_z maps to −ω_y");
    std::fs::write(&lp, text.replace("1 0.9 1 3.0", "1 0.9 2 3.0")).unwrap();
    assert!(
        read_lammps_data(&lp)
            .unwrap_err()
            .to_string()
            .contains("density must be 1")
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// `n` grains of diameter 0.8–1.2 d at random in x ∈ [0, `length`), z ∈ [0.5, `top`), every
/// seventh glued, with velocities from `vel(rng, k)` (drawn between the diameter and the
/// position, from the same generator).
fn random_grains(
    seed: u64,
    n: usize,
    length: f64,
    top: f64,
    mut vel: impl FnMut(&mut Uniform, usize) -> DVec2,
) -> Grains {
    let mut rng = Uniform::new(seed);
    let mut g = Grains::default();
    for k in 0..n {
        let d = rng.range(0.8, 1.2);
        let v = vel(&mut rng, k);
        let p = DVec2::new(rng.range(0.0, length), rng.range(0.5, top));
        g.push(k as u32, p, v, 0.0, d, k % 7 == 0);
    }
    g
}

/// `neighbour_list_matches_brute_force` for one case: the list's (first grain, second grain,
/// shift) against the brute force's; also whether the wider pairs were in play (on, with
/// fast grains).
fn list_against_brute_force(
    seed: u64,
    n: usize,
    length: f64,
    fast_share: f64,
) -> Result<bool, TestCaseError> {
    let g = random_grains(seed, n, length, 12.0, |rng, k| {
        // a third of the fast ones just above the threshold (|v| ≤ 1 is slow)
        if k % 7 != 0 && rng.range(0.0, 1.0) < fast_share {
            let speed = if k % 3 == 0 {
                rng.range(1.0, 1.01)
            } else {
                rng.range(1.0, 30.0)
            };
            let angle = rng.range(0.0, std::f64::consts::TAU);
            DVec2::new(speed * angle.cos(), speed * angle.sin())
        } else {
            DVec2::new(rng.range(-0.7, 0.7), rng.range(-0.7, 0.7))
        }
    });
    let params = DemParams {
        length,
        height: 20.0,
        ..Default::default()
    };
    let mut dem = Dem::new(spring_model(), params, g).unwrap();
    dem.evaluate_forces(&NO_GRAVITY);
    let list = dem.neighbor_list();
    let gr = dem.grains();
    // (first grain, second grain, periodic shift of the second) in the list's index space
    let mut found: Vec<(u32, u32, i8)> = (0..list.len())
        .map(|k| (list.pi[k], list.pj[k], list.shift[k]))
        .collect();
    found.sort_unstable();
    let mut brute = Vec::new();
    let fast = |k: usize| gr.vel[k].length_squared() > ALLOWANCE_FAST * ALLOWANCE_FAST;
    // the wider pairs only while at most FAST_SHARE_MAX of the mobile grains are fast
    let nf = (0..gr.len()).filter(|&k| fast(k)).count();
    let mobile = (0..gr.len()).filter(|&k| !gr.is_glued(k)).count();
    let wide = nf as f64 <= FAST_SHARE_MAX * mobile as f64;
    for i in 0..gr.len() {
        for j in i + 1..gr.len() {
            if gr.is_glued(i) && gr.is_glued(j) {
                continue;
            }
            let mut dx = gr.pos[j].x - gr.pos[i].x;
            // the image that makes x_j + shift L − x_i the minimum one
            let shift = -(dx / length).round();
            dx += shift * length;
            let dz = gr.pos[j].y - gr.pos[i].y;
            let e = if wide {
                FAST_REACH * (fast(i) as u8 + fast(j) as u8) as f64
            } else {
                0.0
            };
            let reach = gr.radius[i] + gr.radius[j] + params.skin + e;
            if dx * dx + dz * dz < reach * reach {
                brute.push((i as u32, j as u32, shift as i8));
            }
        }
    }
    brute.sort_unstable();
    prop_assert_eq!(found, brute);
    Ok(wide && nf > 0)
}

/// The case proptest once shrank a failure to (seed 63, L = 4.2 d, the least length: the
/// wrapped-column branch), now on both sides of `FAST_SHARE_MAX` (its saved seed no longer
/// gives the same fast share), and more narrow and wide domains with few fast grains, so that
/// the wider pairs are checked on every run.
#[test]
fn neighbour_list_matches_brute_force_fixed_cases() {
    assert!(list_against_brute_force(63, 42, 4.2, 0.05).unwrap());
    assert!(!list_against_brute_force(63, 42, 4.2, 0.42).unwrap());
    let mut wide = 0;
    for seed in 0..20 {
        for length in [4.2, 5.0, 12.0] {
            wide += list_against_brute_force(seed, 120, length, 0.06).unwrap() as u32;
        }
    }
    assert!(wide >= 30, "the wider pairs on in only {wide} of 60 cases");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    /// The neighbour list holds exactly the pairs within r_i + r_j + skin (minimum image in
    /// x, with that image's shift), and with a grain faster than `ALLOWANCE_FAST` those within
    /// `FAST_REACH` more per fast grain of the pair while at most `FAST_SHARE_MAX` of the
    /// mobile grains are fast (a third of the cases or so: both sides), found by brute force, for random
    /// positions including across the periodic edge, in domains from the least length
    /// allowed, 3 (2 r_max + skin).
    #[test]
    fn neighbour_list_matches_brute_force(seed in 0u64..1000, n in 20usize..200, length in 4.2f64..40.0, fast_share in 0.0f64..0.3) {
        list_against_brute_force(seed, n, length, fast_share)?;
    }
}

/// The displacement allowances of the rebuild trigger (`neighbor::allowances`) keep the list
/// valid: for every pair left out of the list (pairs of two glued grains aside, which never
/// move), the two allowances sum to at most the pair's gap at the build, so no pair can
/// touch before one of its grains exceeds its allowance and the list is rebuilt; and no
/// allowance is below half the skin. Random beds with grains in flight and fast grains.
fn allowances_of(dem: &Dem<saltus_dem_core::contact::Linear>) -> Vec<f64> {
    dem.neighbor_list()
        .allow2
        .iter()
        .map(|a| a.sqrt())
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]
    #[test]
    fn allowances_keep_every_unlisted_pair_apart(seed in 0u64..10_000, n in 20usize..160, length in 4.2f64..40.0, top in 2.0f64..30.0, fast_share in 0.0f64..0.3) {
        // a drawn share of fast grains: below FAST_SHARE_MAX (the wider pairs on) in about a
        // third of the cases
        let g = random_grains(seed, n, length, top, |rng, _| {
            if rng.range(0.0, 1.0) < fast_share { DVec2::new(rng.range(-20.0, 20.0), rng.range(-10.0, 10.0)) } else { DVec2::new(rng.range(-0.5, 0.5), rng.range(-0.5, 0.5)) }
        });
        let params = DemParams { length, height: 40.0, ..Default::default() };
        let mut dem = Dem::new(spring_model(), params, g).unwrap();
        dem.evaluate_forces(&NO_GRAVITY);
        let list = dem.neighbor_list();
        let gr = dem.grains();
        let a = allowances_of(&dem);
        let b = 0.5 * params.skin;
        let mut listed = std::collections::HashSet::new();
        for (&i, &j) in list.pi.iter().zip(&list.pj) {
            listed.insert((i.min(j), i.max(j)));
        }
        for (i, &ai) in a.iter().enumerate() {
            prop_assert!(ai >= b * (1.0 - 1e-12), "grain {} allowance {} below b {}", i, ai, b);
        }
        // every periodic image of every pair but the one the kernels test: the stored
        // (minimum) image of a listed pair
        for i in 0..gr.len() {
            for j in i + 1..gr.len() {
                if gr.is_glued(i) && gr.is_glued(j) {
                    continue;
                }
                let is_listed = listed.contains(&(i as u32, j as u32));
                let mut dx = gr.pos[j].x - gr.pos[i].x;
                dx -= length * (dx / length).round();
                let dz = gr.pos[j].y - gr.pos[i].y;
                for image in [-1.0, 0.0, 1.0] {
                    if is_listed && image == 0.0 {
                        continue;
                    }
                    let x = dx + image * length;
                    let gap = (x * x + dz * dz).sqrt() - gr.radius[i] - gr.radius[j];
                    prop_assert!(a[i] + a[j] <= gap * (1.0 + 1e-12) + 1e-12,
                        "pair ({}, {}), image {}: allowances {} + {} exceed the gap {}", i, j, image, a[i], a[j], gap);
                }
            }
        }
    }
}

/// The allowances' two rules on hand-built cases (d = 1, skin 0.2, so b = 0.1):
/// * a grain in flight 2.5 d above a bed pair gets its gap minus b, 2.4 d (the rule before,
///   half the gap to the nearest grain, gave 1.25 d: a descending grain rebuilt the list at
///   every halving of its gap);
/// * a grain with a pair gets b when slow, and when faster than `ALLOWANCE_FAST` the bound
///   from the nearest grain outside the list. While at most `FAST_SHARE_MAX` of the mobile
///   grains are fast, a fast grain is listed with the grains within skin + `FAST_REACH`
///   (= 1.0 d) of gap: its neighbour at 0.5 d of gap is listed, and the nearest one outside
///   the list, a slow grain with a pair at 1.55 d of gap, gives 1.55 − b = 1.45 d; above
///   that share (also when glued grains would bring it below, were they counted), the
///   neighbour at 0.5 d gives 0.4 d;
/// * a listed pair's other periodic image counts as a pair left out.
#[test]
fn allowances_of_a_grain_in_flight_and_of_a_fast_grain_in_contact() {
    let by_id = |dem: &Dem<saltus_dem_core::contact::Linear>, id: u32| -> f64 {
        let gr = dem.grains();
        let k = gr.id.iter().position(|&x| x == id).unwrap();
        dem.neighbor_list().allow2[k].sqrt()
    };
    let params = DemParams {
        length: 20.0,
        height: 20.0,
        ..Default::default()
    };
    // flight: a touching bed pair (ids 0, 1) and grain 2 above grain 0 with a gap of 2.5 d
    let mut g = Grains::default();
    g.push(0, DVec2::new(5.0, 0.5), DVec2::ZERO, 0.0, 1.0, false);
    g.push(1, DVec2::new(6.0, 0.5), DVec2::ZERO, 0.0, 1.0, false);
    g.push(
        2,
        DVec2::new(5.0, 4.0),
        DVec2::new(3.0, -2.0),
        0.0,
        1.0,
        false,
    );
    let mut dem = Dem::new(spring_model(), params, g).unwrap();
    dem.evaluate_forces(&NO_GRAVITY);
    assert!((by_id(&dem, 2) - 2.4).abs() < 1e-12, "{}", by_id(&dem, 2));
    assert!((by_id(&dem, 0) - 0.1).abs() < 1e-15);
    // contact: pairs (0, 1) and (2, 3) at gaps of 0.05 d, 0.5 d between grains 1 and 2;
    // with 12 slow grains far away (1 fast grain in 16 mobile ones: the wider pairs are on),
    // and without them (1 in 4, above FAST_SHARE_MAX: grain 1's bound is then its gap of
    // 0.5 d to the unlisted grain 2, less grain 2's b)
    // (and with the 12 far grains glued: 1 fast in 4 mobile, though 1 in 16 grains)
    const { assert!(1.0 / 16.0 <= FAST_SHARE_MAX && 1.0 / 4.0 > FAST_SHARE_MAX) };
    for (v1, far, far_glued, expected, pairs) in [
        (0.5, true, false, 0.1, 2),
        (5.0, true, false, 1.45, 3),
        (5.0, false, false, 0.4, 2),
        (5.0, true, true, 0.4, 2),
    ] {
        let mut g = Grains::default();
        if far {
            // two rows 2.5 d apart, 1.5 d apart in each row: no pairs among them, none with
            // grains 0–3 (the nearest, grain 3, is 1.4 d of gap away), and 3.95 d of gap
            // from grain 1, beyond its allowance
            for k in 0..12 {
                let (x, z) = (11.0 + 1.5 * (k % 6) as f64, 0.5 + 2.5 * (k / 6) as f64);
                g.push(
                    10 + k as u32,
                    DVec2::new(x, z),
                    DVec2::ZERO,
                    0.0,
                    1.0,
                    far_glued,
                );
            }
        }
        g.push(0, DVec2::new(5.0, 0.5), DVec2::ZERO, 0.0, 1.0, false);
        g.push(
            1,
            DVec2::new(6.05, 0.5),
            DVec2::new(v1, 0.0),
            0.0,
            1.0,
            false,
        );
        g.push(2, DVec2::new(7.55, 0.5), DVec2::ZERO, 0.0, 1.0, false);
        g.push(3, DVec2::new(8.6, 0.5), DVec2::ZERO, 0.0, 1.0, false);
        let mut dem = Dem::new(spring_model(), params, g).unwrap();
        dem.evaluate_forces(&NO_GRAVITY);
        assert!(
            (by_id(&dem, 1) - expected).abs() < 1e-12,
            "speed {v1}, far grains {far} (glued {far_glued}): {}",
            by_id(&dem, 1)
        );
        assert!((by_id(&dem, 2) - 0.1).abs() < 1e-15);
        // (0, 1) and (2, 3); and (1, 2) at 0.5 d when grain 1 is fast and the wider pairs on
        assert_eq!(
            dem.neighbor_list().len(),
            pairs,
            "speed {v1}, far grains {far} (glued {far_glued})"
        );
    }
    // a narrow domain (L = 3.6 d, the least allowed: 3 × (d + skin)): two fast grains in
    // contact high above a lone grain are listed through their minimum image (gap 0); their
    // other image, 1.6 d apart, bounds them to 0.8 d each (a helper's review: with listed
    // pairs setting no bound they got 3.1 d and passed through each other's image)
    let params = DemParams {
        length: 3.6,
        height: 40.0,
        ..Default::default()
    };
    let mut g = Grains::default();
    g.push(0, DVec2::new(1.8, 0.5), DVec2::ZERO, 0.0, 1.0, false);
    g.push(
        1,
        DVec2::new(1.0, 20.0),
        DVec2::new(-5.0, 0.0),
        0.0,
        1.0,
        false,
    );
    g.push(
        2,
        DVec2::new(2.0, 20.0),
        DVec2::new(5.0, 0.0),
        0.0,
        1.0,
        false,
    );
    let mut dem = Dem::new(spring_model(), params, g).unwrap();
    dem.evaluate_forces(&NO_GRAVITY);
    assert_eq!(dem.neighbor_list().len(), 1);
    for id in [1, 2] {
        assert!(
            (by_id(&dem, id) - 0.8).abs() < 1e-12,
            "grain {id}: {}",
            by_id(&dem, id)
        );
    }
}

/// Splitting a run into segments (as observers, checkpoints, wall-clock checks and the
/// bed-preparation slices do) does not change a bit:
/// run(1000) ≡ run(400) + run(1) + run(599).
#[test]
fn segmented_runs_are_identical() {
    let mut a = busy_system(2);
    a.run(1000, &Gravity::default()).unwrap();
    let mut b = busy_system(2);
    for n in [400, 1, 599] {
        b.run(n, &Gravity::default()).unwrap();
    }
    assert_eq!(a.state_hash(), b.state_hash());
}

/// A bed preparation stopped between slices, saved (export → bytes → import into a new
/// `Dem`) and continued is bitwise the uninterrupted `prepare`.
#[test]
fn settling_resumed_from_saved_states_equals_prepare() {
    let params = DemParams {
        length: 20.0,
        height: 20.0,
        ..Default::default()
    };
    let spec = BedSpec {
        layers: 3.0,
        seed: 4,
        ke_threshold: 1e-4,
        ..Default::default()
    };
    let (full, report) = bed::prepare(spring_model(), params, &spec, |_, _| {}).unwrap();
    assert!(report.settled, "{report:?}");
    let mut s = bed::Settling::start(spring_model(), params, &spec).unwrap();
    s.set_slice(97);
    let mut slices = 0u64;
    let mut saves = 0;
    loop {
        if s.step(|_, _| {}).unwrap() {
            break;
        }
        slices += 1;
        if slices.is_multiple_of(3) {
            // save and continue from a fresh DEM, as a resumed process would
            let mut w = BinWriter::new(b"TESTBED\x01");
            write_state(&mut w, &s.dem().export_state());
            let bytes = w.finish();
            let r = &mut BinReader::new(&bytes, b"TESTBED\x01", std::path::Path::new("m")).unwrap();
            let st = read_state(r).unwrap();
            let mut dem = Dem::new(spring_model(), params, st.grains.clone()).unwrap();
            dem.import_state(st).unwrap();
            s = bed::Settling::resume(dem, &spec).unwrap();
            s.set_slice(97 + slices % 5);
            saves += 1;
        }
    }
    assert!(saves >= 3, "{saves} saves in {slices} slices");
    let (resumed, r2) = s.finish();
    assert_eq!(resumed.state_hash(), full.state_hash());
    assert_eq!(r2.steps, report.steps);
}
