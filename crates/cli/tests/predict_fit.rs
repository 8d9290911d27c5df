//! `saltus predict` and `saltus fit` end to end.

mod common;

use common::saltus;
use saltus_analysis::laws;
use saltus_units::Planet;

/// Every leaf number in the JSON is an object {value, unit}.
fn check_units(v: &serde_json::Value, path: &str) {
    match v {
        serde_json::Value::Object(m) if m.contains_key("value") => {
            assert!(
                m.get("unit").is_some_and(|u| u.is_string()),
                "{path} has no unit"
            );
        }
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                if k != "warnings" {
                    check_units(x, &format!("{path}.{k}"));
                }
            }
        }
        serde_json::Value::Array(a) => a
            .iter()
            .enumerate()
            .for_each(|(i, x)| check_units(x, &format!("{path}[{i}]"))),
        serde_json::Value::Number(_) => panic!("{path} is a bare number without unit"),
        _ => {}
    }
}

#[test]
fn predict_json_matches_library_and_has_units() {
    for (planet, d, ustar) in [
        ("earth", 250e-6, 0.4),
        ("mars", 100e-6, 0.6),
        ("pluto", 200e-6, 1.2),
    ] {
        let (code, out, err) = saltus(&[
            "predict",
            "--planet",
            planet,
            "--d",
            &d.to_string(),
            "--ustar",
            &ustar.to_string(),
            "--json",
        ]);
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        check_units(&v, planet);
        let env = Planet::from_name(planet).unwrap().environment(d).unwrap();
        let p = laws::predict(&env.control(), Some(&env), Some(env.theta(ustar)));
        let got = v["thresholds"][0]["ustar_t_general"]["value"]
            .as_f64()
            .unwrap();
        assert_eq!(got, p.thresholds[0].ustar_t_general_m_s.unwrap());
        assert_eq!(v["thresholds"][0]["ustar_t_general"]["unit"], "m/s");
        let q = v["rates"][0]["q_general"]["value"].as_f64().unwrap();
        assert_eq!(q, p.rates[0].q_general_kg_m_s.unwrap());
        assert_eq!(v["rates"][0]["q_general"]["unit"], "kg/(m s)");
    }
}

#[test]
fn predict_text_output() {
    let (code, out, _) = saltus(&[
        "predict", "--planet", "mars", "--d", "100e-6", "--ustar", "0.6",
    ]);
    assert_eq!(code, 0);
    for needle in [
        "s           =",
        "Ga          =",
        "D*          =",
        "Kn",
        "f_Kn",
        "d+",
        "regime: saltation",
        "transport rate",
        "kg/m/s",
    ] {
        assert!(out.contains(needle), "missing '{needle}' in\n{out}");
    }
    let (code, out, _) = saltus(&["predict", "--s", "2.65", "--ga", "0.5", "--theta", "0.5"]);
    assert_eq!(code, 0);
    assert!(out.contains("viscous_bedload"), "{out}");
}

#[test]
fn bad_input_gives_one_line_error() {
    let cases: [(&[&str], &str); 9] = [
        (
            &["predict", "--planet", "vulcan"],
            "unknown planet 'vulcan'",
        ),
        (&["predict", "--d", "0"], "invalid --d = 0"),
        (&["predict", "--d", "-1e-4"], "invalid --d = -0.0001"),
        (&["predict", "--rho-p", "-5"], "invalid rho_p = -5"),
        (&["predict", "--nu", "NaN"], "invalid nu = NaN"),
        (&["predict", "--rho-f", "5000"], "invalid rho_f = 5000"),
        (&["predict", "--s", "0.5", "--ga", "3"], "invalid s = 0.5"),
        (&["predict", "--d", "1e-4:1e-3"], "FROM:TO:N"),
        (
            &["fit", "/nonexistent/data.csv"],
            "reading /nonexistent/data.csv",
        ),
    ];
    for (args, msg) in cases {
        let (code, out, err) = saltus(args);
        assert_ne!(code, 0, "{args:?} succeeded");
        assert!(err.contains(msg), "{args:?}: stderr '{err}' lacks '{msg}'");
        assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
        assert!(out.is_empty(), "{args:?} printed to stdout");
    }
}

#[test]
fn fit_and_sweep_plot() {
    let dir = std::env::temp_dir().join(format!("saltus-cli-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // synthetic data with u*t = 0.13 m/s, c1 = 0.011, c2 = 0.05 (exact)
    let mut csv = String::from("# u* [m/s], Q [kg/m/s]\nustar,Q\n");
    for i in 0..10 {
        let u = 0.2 + 0.05 * i as f64;
        let dd = u * u - 0.13f64 * 0.13;
        csv += &format!("{u},{}\n", 0.011 * dd + 0.05 * dd * dd);
    }
    let path = dir.join("q.csv");
    std::fs::write(&path, csv).unwrap();
    let (code, out, err) = saltus(&["fit", path.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!((v["ustar_t"]["value"].as_f64().unwrap() - 0.13).abs() < 1e-8);
    assert_eq!(v["ustar_t"]["unit"], "m/s");
    std::fs::write(&path, "ustar,Q\n0.2,0.001\n0.3,oops\n").unwrap();
    let (code, _, err) = saltus(&["fit", path.to_str().unwrap()]);
    assert_ne!(code, 0);
    assert!(err.contains("line 3") && err.contains("oops"), "{err}");
    let png = dir.join("ut.png");
    let (code, out, err) = saltus(&[
        "predict",
        "--planet",
        "earth,mars",
        "--d",
        "50e-6:2e-3:8",
        "--plot",
        png.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(out.lines().count(), 1 + 16, "{out}");
    let bytes = std::fs::read(&png).unwrap();
    assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.len() > 10_000);
    std::fs::remove_dir_all(&dir).ok();
}
