//! Campaign files: parsing, strictness, deterministic expansion, bad input, sizing, and the
//! campaign directory's identity.

use std::path::{Path, PathBuf};

use proptest::prelude::*;
use saltus_analysis::laws::kinematics;
use saltus_campaigns::{Campaign, CampaignError, State, expand, prepare};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("saltus-campaigns-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn parse(text: &str) -> Campaign {
    Campaign::parse(text).unwrap_or_else(|e| panic!("{e}"))
}

fn err(text: &str) -> String {
    match Campaign::parse(text).and_then(|c| expand(&c, Path::new("."))) {
        Ok(e) => panic!("expected an error, got {} runs", e.runs.len()),
        Err(e) => e.to_string(),
    }
}

const PRODUCT: &str = r#"Campaign(
    version: 1,
    name: "product",
    base: Default,
    axes: (
        ga: Log(from: 5, to: 20, count: 3),
        theta_over_threshold: List([1.5, 3]),
        seed: [1, 2],
    ),
)"#;

#[test]
fn a_product_expands_deterministically_with_the_last_axis_fastest() {
    let c = parse(PRODUCT);
    let a = expand(&c, Path::new(".")).unwrap();
    let b = expand(&c, Path::new(".")).unwrap();
    assert_eq!(a.runs.len(), 3 * 2 * 2);
    assert_eq!(a.hash, b.hash);
    let ids: Vec<_> = a.runs.iter().map(|r| r.id.clone()).collect();
    assert_eq!(ids, b.runs.iter().map(|r| r.id.clone()).collect::<Vec<_>>());
    assert_eq!(ids[0], "s2000_ga5_th1.5xt_sph24-0.5_seed1");
    assert_eq!(ids[1], "s2000_ga5_th1.5xt_sph24-0.5_seed2");
    assert_eq!(ids[2], "s2000_ga5_th3xt_sph24-0.5_seed1");
    assert_eq!(ids[4], "s2000_ga10_th1.5xt_sph24-0.5_seed1");
    assert_eq!(ids[11], "s2000_ga20_th3xt_sph24-0.5_seed2");
    // Log grid: 5, 10, 20 exactly at the ends, the geometric mean between
    assert!((a.runs[4].condition.ga - 10.0).abs() < 1e-12);
    // Theta is the multiple of the predicted threshold of the run's own condition
    for r in &a.runs {
        let c = &r.condition;
        let tt = kinematics::threshold_theta(c.s, c.ga, c.d_star_drag.unwrap());
        let m = r.point.theta_over_threshold.unwrap();
        assert!((c.theta - m * tt).abs() < 1e-15 * c.theta, "{}", r.id);
        assert_eq!(c.theta_t_predicted, Some(tt));
        assert!(r.scene.validate().is_ok());
        assert_eq!(r.scene.seed, r.point.seed.unwrap());
    }
}

/// The drag experiments: D* = √(24 s/Re_c) d⁺ and the threshold follows it.
#[test]
fn rows_times_axes_with_drag_parameters() {
    let c = parse(
        r#"Campaign(version: 1, name: "drag",
            rows: [(re_c: 6, cd_inf: 0), (re_c: 24, cd_inf: 0), (re_c: 96, cd_inf: 0)],
            axes: (theta: List([0.02, 0.05])),
            sizing: (length: Base, height: Base, bed_layers: Base))"#,
    );
    let e = expand(&c, Path::new(".")).unwrap();
    assert_eq!(e.runs.len(), 6);
    assert_eq!(e.runs[0].id, "s2000_ga10_th0.02_sph6-0_seed1");
    let d24 = e.runs[2].condition.d_star_drag.unwrap();
    assert!((e.runs[0].condition.d_star_drag.unwrap() - 2.0 * d24).abs() < 1e-12 * d24);
    assert!((e.runs[4].condition.d_star_drag.unwrap() - 0.5 * d24).abs() < 1e-12 * d24);
    // Base sizing keeps the default scene's domain
    assert_eq!(e.runs[0].scene.domain.length, 120.0);
    assert_eq!(e.runs[0].sizing.length.rule, "base");
}

#[test]
fn an_inline_base_and_contact_axes() {
    let scene = saltus_coupling::DEFAULT_SCENE
        .lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join("\n");
    // a scene file's text with `Scene(` replaced by `Inline(`
    let inline = scene.trim().replacen("Scene(", "Inline(", 1);
    let text = format!(
        "Campaign(version: 1, base: {inline}, axes: (stiffness: List([1e5, 2e5]), restitution: List([0.5])))"
    );
    let e = expand(&parse(&text), Path::new(".")).unwrap();
    assert_eq!(e.runs.len(), 2);
    assert!(
        e.runs[0].id.ends_with("_k1e5_e0.5_seed1"),
        "{}",
        e.runs[0].id
    );
    match e.runs[1].scene.contact {
        saltus_dem_core::ContactChoice::Linear(m) => {
            assert_eq!((m.stiffness, m.restitution), (Some(2e5), 0.5))
        }
        _ => panic!("linear"),
    }
}

#[test]
fn bad_input_names_the_field_and_the_value() {
    let e = err("Campaign(version: 1, axes: (ga: List([])))");
    assert!(
        e.contains("axes.ga") && e.contains("at least one value"),
        "{e}"
    );
    let e = err("Campaign(version: 1, axes: (seed: []))");
    assert!(e.contains("axes.seed"), "{e}");
    let e = err("Campaign(version: 1, axes: (ga: Log(from: 0, to: 10, count: 3)))");
    assert!(e.contains("axes.ga") && e.contains("from: 0"), "{e}");
    let e = err("Campaign(version: 1, axes: (ga: List([10, -1])))");
    assert!(e.contains("ga") && e.contains("-1"), "{e}");
    let e = err("Campaign(version: 1, axes: (restitution: List([1.5])))");
    assert!(e.contains("restitution") && e.contains("1.5"), "{e}");
    let e = err("Campaign(version: 1, rows: [(seed: 3), (seed: 3)])");
    assert!(
        e.contains("duplicate") && e.contains("rows[0]") && e.contains("rows[1]"),
        "{e}"
    );
    let e = err("Campaign(version: 1, rows: [(ga: 5)], axes: (ga: List([10])))");
    assert!(e.contains("rows[0].ga"), "{e}");
    let e =
        err("Campaign(version: 1, axes: (theta: List([0.1]), theta_over_threshold: List([2])))");
    assert!(e.contains("theta_over_threshold"), "{e}");
    let e = err(r#"Campaign(version: 1, base: File("does/not/exist.ron"))"#);
    assert!(e.contains("does/not/exist.ron"), "{e}");
    let e = err("Campaign(version: 1, axess: ())");
    assert!(e.contains("axess"), "{e}");
    let e = err("Campaign(version: 2)");
    assert!(e.contains("version 2"), "{e}");
    let e = err(
        "Campaign(version: 1, axes: (re_c: List([6])), base: Inline(version: 1, seed: 1, environment: Dimensionless(s: 2000, ga: 10, theta: 0.05), contact: Linear(stiffness: Some(5000), restitution: 0.9, friction: 0.5, tangential: ViscousCoulomb(damping_ratio: 1)), domain: (length: 30, height: 40, bed_layers: 4), time: (spin_up: 1, duration: 1)))",
    );
    assert!(e.contains("re_c") && e.contains("no flow"), "{e}");
    let e = err("Campaign(version: 1, sizing: (grains_in_flight: 0))");
    assert!(e.contains("sizing.grains_in_flight"), "{e}");
}

#[test]
fn theta_below_the_predicted_threshold_is_a_warning() {
    let e = expand(
        &parse("Campaign(version: 1, axes: (theta: List([0.002, 0.05])))"),
        Path::new("."),
    )
    .unwrap();
    assert_eq!(e.runs.len(), 2);
    assert_eq!(e.warnings.len(), 1, "{:?}", e.warnings);
    assert!(e.warnings[0].contains("below the predicted cessation threshold"));
}

/// The sizing rule on the default condition (s = 2000, Ga = 10, Θ = 0.05): L from the
/// grains in flight or the hop lengths, H = bed + 5 hop heights, bed from the impact crater.
#[test]
fn sizing_follows_the_documented_rule() {
    let e = expand(&parse("Campaign(version: 1)"), Path::new(".")).unwrap();
    let r = &e.runs[0];
    let k = r.sizing.kinematics.unwrap();
    let c = &r.condition;
    let n_len = kinematics::length_for_grains_in_flight(30.0, c.theta, k.theta_t);
    let want_l = (n_len.max(3.0 * k.hop_length).max(60.0) / 10.0).ceil() * 10.0;
    assert_eq!(r.scene.domain.length, want_l);
    let crater = (0.5 * k.impact_speed.powi(2)).cbrt();
    let want_bed = (2.0 * crater + k.transported_mass / std::f64::consts::FRAC_PI_6)
        .max(10.0)
        .ceil();
    assert_eq!(r.scene.domain.bed_layers, want_bed);
    assert_eq!(
        r.scene.domain.height,
        ((want_bed + 5.0 * k.hop_height) / 5.0).ceil() * 5.0
    );
    // Earth: ~13 layers (physics notes: >= 15 mobile layers), L of several hop lengths
    assert!((12.0..=16.0).contains(&want_bed), "{want_bed}");
    assert!(r.sizing.grains_in_flight.unwrap() >= 30.0);
    assert!(r.scene.domain.length >= 3.0 * k.hop_length);
    // a fixed size and a cap
    let e = expand(
        &parse("Campaign(version: 1, sizing: (length: Fixed(200), max_length: 500), axes: (theta_over_threshold: List([1.2])))"),
        Path::new("."),
    )
    .unwrap();
    assert_eq!(e.runs[0].scene.domain.length, 200.0);
    let e = expand(
        &parse("Campaign(version: 1, sizing: (max_length: 500), axes: (theta_over_threshold: List([1.2])))"),
        Path::new("."),
    )
    .unwrap();
    assert_eq!(e.runs[0].scene.domain.length, 500.0);
    assert_eq!(e.runs[0].sizing.length.rule, "max_length");
}

#[test]
fn a_directory_holds_one_campaign_and_nothing_is_overwritten() {
    let dir = tmp("identity");
    let text = "Campaign(version: 1, name: \"a\", axes: (seed: [1, 2]), sizing: (length: Base, height: Base, bed_layers: Base))";
    let e = expand(&parse(text), Path::new(".")).unwrap();
    let m = prepare(&dir, text, &e, false, false).unwrap();
    assert_eq!(m.runs.len(), 2);
    assert!(m.runs.iter().all(|r| r.state == State::Pending));
    let scene = dir.join("runs").join(&e.runs[0].id).join("scene.ron");
    let parsed = saltus_coupling::Scene::parse(&std::fs::read_to_string(&scene).unwrap()).unwrap();
    assert_eq!(parsed, e.runs[0].scene);
    assert!(
        std::fs::read_to_string(dir.join("manifest.csv"))
            .unwrap()
            .starts_with("id,state,")
    );
    // a run's own files are never rewritten
    std::fs::write(&scene, format!("// note\n{}", e.runs[0].scene.to_ron())).unwrap();
    prepare(&dir, text, &e, false, false).unwrap();
    assert!(
        std::fs::read_to_string(&scene)
            .unwrap()
            .starts_with("// note")
    );
    // a different campaign is refused, naming what differs
    let other = "Campaign(version: 1, name: \"b\", axes: (seed: [1, 2, 3]), sizing: (length: Base, height: Base, bed_layers: Base))";
    let e2 = expand(&parse(other), Path::new(".")).unwrap();
    let msg = prepare(&dir, other, &e2, false, false)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("different campaign") && msg.contains("seed3") && msg.contains("--extend"),
        "{msg}"
    );
    // ... unless it only adds runs and --extend says so
    let m = prepare(&dir, other, &e2, true, false).unwrap();
    assert_eq!(m.runs.len(), 3);
    let changed = "Campaign(version: 1, name: \"c\", axes: (seed: [1, 2, 3]), sizing: (length: Fixed(50), height: Base, bed_layers: Base))";
    let e3 = expand(&parse(changed), Path::new(".")).unwrap();
    let msg = prepare(&dir, changed, &e3, true, false)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("scene differs"), "{msg}");
    // a non-empty directory without a campaign
    let junk = tmp("junk");
    std::fs::write(junk.join("x"), "x").unwrap();
    assert!(matches!(
        prepare(&junk, text, &e, false, false),
        Err(CampaignError::DifferentCampaign { .. })
    ));
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&junk);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    /// The number of runs is rows x the product of the axis lengths, ids are unique, and
    /// the expansion does not depend on anything but the campaign.
    #[test]
    fn expansion_counts_and_unique_ids(n_ga in 1usize..4, n_th in 1usize..4, n_seed in 1usize..3, rows in 0usize..3) {
        let ga: Vec<String> = (0..n_ga).map(|k| format!("{}", 5 + 3 * k)).collect();
        let th: Vec<String> = (0..n_th).map(|k| format!("{}", 1.5 + k as f64)).collect();
        let seeds: Vec<String> = (0..n_seed).map(|k| format!("{}", k + 1)).collect();
        let rows_txt: Vec<String> = (0..rows).map(|k| format!("(s: {})", 1000 + 500 * k)).collect();
        let text = format!(
            "Campaign(version: 1, rows: [{}], axes: (ga: List([{}]), theta_over_threshold: List([{}]), seed: [{}]), sizing: (length: Base, height: Base, bed_layers: Base))",
            rows_txt.join(", "), ga.join(", "), th.join(", "), seeds.join(", ")
        );
        let c = Campaign::parse(&text).unwrap();
        let e = expand(&c, Path::new(".")).unwrap();
        prop_assert_eq!(e.runs.len(), rows.max(1) * n_ga * n_th * n_seed);
        let mut ids: Vec<_> = e.runs.iter().map(|r| r.id.clone()).collect();
        ids.sort();
        ids.dedup();
        prop_assert_eq!(ids.len(), e.runs.len());
        prop_assert_eq!(expand(&c, Path::new(".")).unwrap().hash, e.hash);
    }
}

/// The shipped example campaign (comments on every field) parses and expands: 3 drag laws
/// x 4 Shields numbers, each Θ a multiple of its own law's predicted threshold.
#[test]
fn the_example_campaign_expands() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../campaigns/example.ron");
    let c = Campaign::read(&path).unwrap();
    let e = expand(&c, path.parent().unwrap()).unwrap();
    assert_eq!(e.runs.len(), 12);
    assert!(e.warnings.is_empty(), "{:?}", e.warnings);
    assert_eq!(e.runs[4].id, "s2000_ga10_th1.5xt_sph6-0_seed1");
    for r in &e.runs {
        assert!(r.scene.domain.length <= 2000.0);
        let tt = r.condition.theta_t_predicted.unwrap();
        assert!((r.condition.theta / tt - r.point.theta_over_threshold.unwrap()).abs() < 1e-12);
    }
    // Theta_t grows with D* above D*_min: the Re_c = 6 law (D* x 2) has the higher threshold
    assert!(e.runs[4].condition.theta_t_predicted > e.runs[0].condition.theta_t_predicted);
}
