//! Validation runs (long; not in CI): the transport rate Q⁺ and the regime for a few Shields
//! numbers, next to the seed's laws (Q) and (Qgeneral) with the simulation threshold fit
//! (16, 1.6).
//!
//! * `aeolian`: terrestrial aeolian saltation, the default scene (s = 2000, Ga = 10;
//!   8 layers), Θ = 0.025, 0.035, 0.05 (7.5 to 15 Θt), with the periodic length scaled as
//!   L = 120 d (0.05 − Θt)/(Θ − Θt) so that ~20 grains are in flight at every Θ (fewer and
//!   transport dies out in a finite domain: at Θ = 0.01 in L = 120 d, ~2 grains in flight,
//!   it stopped during the spin-up; physics.md §7.4).
//! * `subaqueous`: subaqueous bedload, `scenes/subaqueous_bedload.ron` (s = 2.65, Ga = 20;
//!   L = 100 d, 10 layers), Θ = 0.08, 0.12, 0.2, with a spin-up of 200 and an averaging
//!   window of 600 √(d/g̃) (the scene's 50 + 150 leave the flow still adjusting: at
//!   Θ = 0.12 Q⁺ came out 30 % high and τ_f + τ_g = τ missed by 6 %).
//!
//! Run: `cargo run --release --example validate_q -- [aeolian|subaqueous|all] [OUT_DIR]`
//! (about 40 minutes for `aeolian`, 7 for `subaqueous` on one core). Writes
//! `OUT_DIR/q_<case>.csv` (units in the header) and `OUT_DIR/q_<case>.png`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use saltus::analysis::laws;
use saltus::analysis::plot::{Figure, Series};
use saltus::coupling::{EnvironmentSpec, Scene, build};
use saltus::units::internal::PlusConversion;

struct Case {
    name: &'static str,
    scene: Scene,
    thetas: &'static [f64],
}

fn cases(which: &str) -> Vec<Case> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let sub = std::fs::read_to_string(root.join("scenes/subaqueous_bedload.ron"))
        .expect("scenes/subaqueous_bedload.ron");
    let mut aeolian = Scene::default_scene();
    aeolian.time.max_wall_seconds = None;
    let all = [
        Case {
            name: "aeolian",
            scene: aeolian,
            thetas: &[0.025, 0.035, 0.05],
        },
        Case {
            name: "subaqueous",
            scene: {
                let mut s = Scene::parse(&sub).expect("valid scene");
                s.time.spin_up = 200.0;
                s.time.duration = 600.0;
                s
            },
            thetas: &[0.08, 0.12, 0.2],
        },
    ];
    all.into_iter()
        .filter(|c| which == "all" || which == c.name)
        .collect()
}

fn with_theta(s: &Scene, theta: f64, scale_length: bool) -> Scene {
    let mut s = s.clone();
    if let EnvironmentSpec::Dimensionless { theta: t, .. } = &mut s.environment {
        *t = theta;
    }
    if scale_length {
        // Θt = 0.0033 from (Utgeneral) for s = 2000, Ga = 10
        s.domain.length = (120.0 * (0.05 - 0.0033) / (theta - 0.0033))
            .max(120.0)
            .round();
    }
    s.name = format!("{} at Theta = {theta}", s.name);
    s
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let which = args.first().map_or("all", String::as_str);
    let out = PathBuf::from(args.get(1).map_or("validation", String::as_str));
    std::fs::create_dir_all(&out)?;
    let list = cases(which);
    if list.is_empty() {
        return Err(format!("unknown case {which}: give aeolian, subaqueous or all").into());
    }
    for case in list {
        let mut csv = String::from(
            "Theta [1],L [d],Q+ [rho_p nu],Q+_err [rho_p nu],Q+ eq. (Q) [rho_p nu],Q+ eq. (Qgeneral) [rho_p nu],Theta_t (Utgeneral) [1],hop height [d],regime,momentum residual [1],momentum balance [1],simulated [sqrt(d/g~)],wall [s]\n",
        );
        let mut sim_pts = Vec::new();
        for &theta in case.thetas {
            let scene = with_theta(&case.scene, theta, case.name == "aeolian");
            let res = scene.resolve()?;
            let length = scene.domain.length;
            let t0 = Instant::now();
            let mut sim = build(scene, Path::new("."), None, |_, _| {})?;
            let stop = sim.run(&mut ());
            let r = sim.report();
            let plus = PlusConversion::new(&res.control);
            let pred = laws::predict(&res.control, None, Some(theta));
            let q = r.quantities.ok_or("no samples")?;
            let (qp, qe) = (plus.mass_flux(q.q), plus.mass_flux(r.last.q.1));
            let rate = &pred.rates[0];
            println!(
                "{} Theta = {theta}, L = {length} d: {stop:?}, Q+ = {qp:.4} +- {qe:.4} (seed (Q) {:.4}, (Qgeneral) {:.4}), hop {:.2} d -> {}, {:.0} s",
                case.name,
                rate.q_plus_saltation,
                rate.q_plus_general,
                q.hop_height,
                saltus::analysis::stats::regime(q.hop_height),
                t0.elapsed().as_secs_f64()
            );
            let _ = writeln!(
                csv,
                "{theta},{length},{qp},{qe},{},{},{},{},{},{},{},{},{}",
                rate.q_plus_saltation,
                rate.q_plus_general,
                pred.thresholds[0].theta_t_general,
                q.hop_height,
                saltus::analysis::stats::regime(q.hop_height),
                r.residual.map_or(f64::NAN, |x| x.0),
                r.balance.map_or(f64::NAN, |x| x.0),
                r.time - r.t_average,
                r.wall
            );
            sim_pts.push((theta, qp, qe));
        }
        std::fs::write(out.join(format!("q_{}.csv", case.name)), &csv)?;
        // the laws on a fine grid over the same range
        let res = case.scene.resolve()?;
        let (lo, hi) = (
            case.thetas[0] * 0.7,
            case.thetas[case.thetas.len() - 1] * 1.3,
        );
        let grid: Vec<f64> = (0..=60)
            .map(|k| lo * (hi / lo).powf(k as f64 / 60.0))
            .collect();
        let law = |general: bool| -> Vec<(f64, f64)> {
            grid.iter()
                .map(|&t| {
                    let p = laws::predict(&res.control, None, Some(t));
                    let r = &p.rates[0];
                    (
                        t,
                        if general {
                            r.q_plus_general
                        } else {
                            r.q_plus_saltation
                        },
                    )
                })
                .filter(|(_, q)| q.is_finite() && *q > 0.0)
                .collect()
        };
        let mut fig = Figure {
            title: format!(
                "{}: Q+ versus Theta (s = {}, Ga = {})",
                case.name, res.control.s, res.control.ga
            ),
            x_label: "Theta [1]".into(),
            y_label: "Q+ = Q/(rho_p nu) [1]".into(),
            // linear in Θ: Q⁺ grows like Θ − Θt, and a narrow Θ range gets tick labels
            log_x: false,
            log_y: true,
            series: vec![
                Series {
                    label: "saltus (bars: batch-means error)".into(),
                    points: sim_pts.iter().map(|p| (p.0, p.1)).collect(),
                    dashed: false,
                    markers: true,
                    color: Some(0),
                    y_errors: Vec::new(),
                },
                Series {
                    label: "seed (Q), (16, 1.6)".into(),
                    points: law(false),
                    dashed: true,
                    markers: false,
                    color: Some(1),
                    y_errors: Vec::new(),
                },
                Series {
                    label: "seed (Qgeneral), (16, 1.6)".into(),
                    points: law(true),
                    dashed: false,
                    markers: false,
                    color: Some(2),
                    y_errors: Vec::new(),
                },
            ],
            bands: Vec::new(),
        };
        fig.series.extend(
            sim_pts
                .iter()
                .filter(|p| p.1 > p.2)
                .map(|&(t, q, e)| Series {
                    label: String::new(),
                    points: vec![(t, q - e), (t, q + e)],
                    dashed: false,
                    markers: false,
                    color: Some(0),
                    y_errors: Vec::new(),
                }),
        );
        fig.save_png(&out.join(format!("q_{}.png", case.name)), (800, 560))?;
        println!(
            "wrote {}",
            out.join(format!("q_{}.csv", case.name)).display()
        );
    }
    Ok(())
}
