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

/// `saltus analyze DIR --window T0:T1` re-averages each run's Q over the common window from
/// its timeseries.csv: run `a` (Q = t − 100 at t = 100, 100.5, ...) averages the 32 samples
/// Q = 10 ... 25.5 of the window 110:125.5 to 17.75 exactly (and of 10:25.5 counted from
/// its start of averaging); run `b`, whose series ends at t = 112, is left out with a
/// message naming it; the records go to the window's own
/// directory and DIR/records.json is not written. A window whose edges fall between samples
/// (110.3:125.7) tells its edges from its first and last samples in runs.csv. Bad windows
/// and a records file are refused.
#[test]
fn analyze_re_averages_runs_over_a_common_window() {
    let dir = std::env::temp_dir().join(format!("saltus-analyze-window-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let header =
        "t [sqrt(d/g~)],Q [rho_p d sqrt(g~ d)],Q+ [rho_p nu],tau_g0 [rho_p g~ d],M0 [rho_p d]\n";
    for (id, n) in [("a", 200), ("b", 25)] {
        let run = dir.join("runs").join(id);
        std::fs::create_dir_all(&run).unwrap();
        let summary = serde_json::json!({
            "status": "finished",
            "condition": {"s": {"value": 2000.0}, "Ga": {"value": 10.0}, "Theta": {"value": 0.02}},
            "results": {"Q": {"value": 1.0, "error": 0.1}, "hop_height": {"value": 3.0}},
        });
        std::fs::write(run.join("summary.json"), summary.to_string()).unwrap();
        let mut ts = String::from(header);
        for k in 0..n {
            let t = 100.0 + 0.5 * k as f64;
            ts += &format!("{t},{},0,0.01,1\n", t - 100.0);
        }
        std::fs::write(run.join("timeseries.csv"), ts).unwrap();
    }
    let d = dir.to_str().unwrap();
    let (code, o, e) = saltus(&["analyze", d, "--window", "110:125.5", "--no-figures"]);
    assert_eq!(code, 0, "{o}{e}");
    assert!(e.contains("runs/b/timeseries.csv: left out"), "{e}");
    assert!(
        e.contains("covers t = 100-112, not the whole window"),
        "{e}"
    );
    let out = dir.join("analysis-window-110-125.5");
    let rec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("records.json")).unwrap()).unwrap();
    let runs = rec["records"].as_array().unwrap();
    assert_eq!(runs.len(), 1, "{rec}");
    assert_eq!(runs[0]["id"], "a");
    assert_eq!(runs[0]["q"]["value"].as_f64(), Some(17.75));
    assert_eq!(
        runs[0]["window"],
        serde_json::json!({"t0": 110.0, "t1": 125.5, "origin": 0.0, "from_start": false})
    );
    // runs.csv names the window on the run's line (the last two columns, simulated times)
    let csv = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    let mut lines = csv.lines();
    assert!(
        lines
            .next()
            .unwrap()
            .ends_with(",window_from [sqrt(d/g~)],window_to [sqrt(d/g~)]"),
        "{csv}"
    );
    assert!(lines.next().unwrap().ends_with(",110,125.5"), "{csv}");
    // edges between samples: the window's columns give the edges asked for, t_stationary and
    // averaged_kept its first sample (110.5) and the span to its last (125.5), Q the mean of
    // Q = 10.5 ... 25.5; the hop height stays the run's own
    let (code, o, e) = saltus(&["analyze", d, "--window", "110.3:125.7", "--no-figures"]);
    assert_eq!(code, 0, "{o}{e}");
    let csv = std::fs::read_to_string(dir.join("analysis-window-110.3-125.7/runs.csv")).unwrap();
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let row: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| row[head.iter().position(|h| h.starts_with(name)).unwrap()];
    assert_eq!(
        [
            col("window_from"),
            col("window_to"),
            col("t_stationary"),
            col("averaged_kept"),
            col("Q ["),
            col("hop_height")
        ],
        ["110.3", "125.7", "110.5", "15", "18", "3"],
        "{csv}"
    );
    assert!(!dir.join("records.json").exists());
    for (w, says) in [
        ("125:110", "must be below"),
        ("110", "expected T0:T1"),
        ("x:3", "not a finite time"),
    ] {
        let (code, o, e) = saltus(&["analyze", d, "--window", w, "--no-figures"]);
        assert_ne!(code, 0, "{o}{e}");
        assert!(e.contains("--window") && e.contains(says), "{w}: {e}");
    }
    let (code, _, e) = saltus(&["analyze", d, "--window", "1:2", "--no-figures"]);
    assert_ne!(code, 0);
    assert!(e.contains("no run covers the window 1:2"), "{e}");
    // counted from each run's start of averaging (t = 100 here): the same samples, its own
    // directory
    let (code, o, e) = saltus(&[
        "analyze",
        d,
        "--window",
        "10:25.5",
        "--from-start",
        "--no-figures",
    ]);
    assert_eq!(code, 0, "{o}{e}");
    let rel: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("analysis-window-from-start-10-25.5/records.json"))
            .unwrap(),
    )
    .unwrap();
    assert_eq!(rel["records"][0]["q"]["value"].as_f64(), Some(17.75));
    assert_eq!(rel["records"][0]["window"]["origin"].as_f64(), Some(100.0));
    // counted from the start of averaging, runs.csv gives the window in simulated time
    let csv =
        std::fs::read_to_string(dir.join("analysis-window-from-start-10-25.5/runs.csv")).unwrap();
    let row = csv.lines().nth(1).unwrap();
    assert!(row.ends_with(",110,125.5"), "{csv}");
    let recs = out.join("records.json");
    let (code, _, e) = saltus(&["analyze", recs.to_str().unwrap(), "--window", "110:125.5"]);
    assert_ne!(code, 0);
    assert!(e.contains("needs a campaign directory"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
