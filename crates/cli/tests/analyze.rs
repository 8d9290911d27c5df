//! `saltus analyze` on committed records reproduces the committed tables exactly, and the
//! tables hold the thresholds the synthetic records were made from
//! (tests/data/campaign/generate_records.py).

mod common;

use std::path::{Path, PathBuf};

use common::saltus;

fn data() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/campaign")
}

/// Runs `saltus analyze RECORDS --no-figures` into a scratch directory and requires the
/// tables to equal the committed ones in `dir/analysis` byte for byte.
fn reanalysis_matches(dir: &Path, scratch: &str) {
    let out = std::env::temp_dir().join(format!("saltus-analyze-{scratch}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let records = dir.join("records.json");
    let (code, o, e) = saltus(&[
        "analyze",
        records.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--no-figures",
    ]);
    assert_eq!(code, 0, "{o}{e}");
    for f in ["thresholds.csv", "thresholds.json", "runs.csv", "runs.json"] {
        let want = std::fs::read_to_string(dir.join("analysis").join(f)).unwrap();
        let got = std::fs::read_to_string(out.join(f)).unwrap();
        assert!(
            got == want,
            "{} differs from the committed table:\n{got}",
            dir.join("analysis").join(f).display()
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// The shipped campaign's committed records (`docs/paper_subset/records.json`, exported from
/// the run summaries of `campaigns/paper_subset.ron`) reproduce its committed tables exactly
/// (docs/paper_subset.md).
#[test]
fn analyze_reproduces_the_paper_subset_tables() {
    reanalysis_matches(
        &PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../docs/paper_subset"),
        "paper",
    );
}

#[test]
fn analyze_reproduces_the_committed_tables() {
    reanalysis_matches(&data(), "golden");
}

/// The committed tables against the generating values: Θt = 0.0036 (s = 2000, Ga = 10,
/// Re_c = 24), 0.0052 (Re_c = 6, C_d∞ = 0), 0.08 (s = 2.65, Ga = 20, bedload).
#[test]
fn the_committed_tables_hold_the_generating_thresholds() {
    let t: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(data().join("analysis/thresholds.json")).unwrap(),
    )
    .unwrap();
    let conds = t["conditions"].as_array().unwrap();
    assert_eq!(conds.len(), 3);
    for (c, truth, regime, used) in [
        (&conds[0], 0.08, "bedload", 4),
        (&conds[1], 0.0036, "saltation", 5),
        (&conds[2], 0.0052, "saltation", 4),
    ] {
        let fit = &c["tau_fit_slope_1"]["Theta_t"];
        let (v, e) = (
            fit["value"].as_f64().unwrap(),
            fit["error"].as_f64().unwrap(),
        );
        assert!(
            (v - truth).abs() < 3.0 * e,
            "{}: {v} +- {e} vs {truth}",
            c["condition"]
        );
        assert_eq!(c["regime"], regime);
        assert_eq!(c["used"], used);
        assert_eq!(c["disagree"], false);
    }
    // the drag experiment's D* is twice the standard one (Re_c = 6 instead of 24)
    let d = |c: &serde_json::Value| c["D_star"]["value"].as_f64().unwrap();
    assert!((d(&conds[2]) - 2.0 * d(&conds[1])).abs() < 1e-9);
    let runs = std::fs::read_to_string(data().join("analysis/runs.csv")).unwrap();
    let line = |id: &str| {
        runs.lines()
            .find(|l| l.starts_with(id))
            .unwrap()
            .to_string()
    };
    assert!(line("A_th0.0038_ceased").contains("transport ceased"));
    assert!(line("A_th0.05_unstable").contains("status unstable"));
    assert!(line("B_th0.05_not_stationary").contains("never stationary"));
}
