//! `saltus sweep` and `saltus analyze` end to end on campaigns of tiny scenes: a campaign
//! runs and is analysed; re-running never redoes a finished run; bad campaigns fail before
//! any run starts; failed and unstable runs do not stop the others; an interrupted and a
//! killed campaign resume from their checkpoints without redoing finished runs.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::saltus;
use saltus_coupling::Scene;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("saltus-sweep-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The default scene in a 30 d box, 1 + `duration` sqrt(d/g~), no plots, checkpoints every
/// simulated time unit.
fn tiny_scene(duration: f64) -> Scene {
    let mut s = Scene::default_scene();
    s.domain.length = 30.0;
    s.domain.height = 40.0;
    s.domain.bed_layers = 4.0;
    s.time.spin_up = 1.0;
    s.time.duration = duration;
    s.time.max_wall_seconds = None;
    s.outputs.report_every = 0.5;
    s.outputs.plots = false;
    s.outputs.checkpoint_every_time = Some(1.0);
    s
}

/// A campaign over Θ of the tiny scene (its own domain, not the sizing rule).
fn write_campaign(dir: &Path, duration: f64, axes: &str) -> PathBuf {
    std::fs::write(dir.join("base.ron"), tiny_scene(duration).to_ron()).unwrap();
    let p = dir.join("campaign.ron");
    std::fs::write(
        &p,
        format!(
            "Campaign(version: 1, name: \"tiny\", base: File(\"base.ron\"), axes: ({axes}),\n  sizing: (length: Base, height: Base, bed_layers: Base))\n"
        ),
    )
    .unwrap();
    p
}

fn manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap()
}

fn states(dir: &Path) -> Vec<(String, String)> {
    manifest(dir)["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["id"].as_str().unwrap().to_string(),
                r["state"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn a_tiny_campaign_runs_end_to_end_and_is_never_redone() {
    let dir = tmp("e2e");
    let c = write_campaign(&dir, 2.0, "theta: List([0.03, 0.05, 0.08])");
    let out = dir.join("out");
    let (code, o, e) = saltus(&["sweep", s(&c), "--out", s(&out), "--jobs", "2"]);
    assert_eq!(code, 0, "{o}\n{e}");
    assert!(o.contains("runs 3/3 done"), "{o}");
    let st = states(&out);
    assert_eq!(st.len(), 3);
    assert!(st.iter().all(|(_, s)| s == "done"), "{st:?}");
    let csv = std::fs::read_to_string(out.join("manifest.csv")).unwrap();
    assert!(csv.starts_with("id,state,reason,s,Ga,Theta,"), "{csv}");
    assert_eq!(csv.lines().count(), 4);
    // the run summaries name their drag law and its D*
    let id = &st[0].0;
    let sum: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("runs").join(id).join("summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(sum["drag"]["law"], "spherical");
    assert!(sum["D_star_drag"]["value"].as_f64().unwrap() > 16.0);
    // re-running redoes nothing and rewrites no run file
    let stamp = |id: &str| {
        std::fs::metadata(out.join("runs").join(id).join("summary.json"))
            .unwrap()
            .modified()
            .unwrap()
    };
    let before: Vec<_> = st.iter().map(|(id, _)| stamp(id)).collect();
    let (code, o, e) = saltus(&["sweep", s(&c), "--out", s(&out)]);
    assert_eq!(code, 0, "{o}\n{e}");
    assert!(!e.contains("start "), "{e}");
    let after: Vec<_> = st.iter().map(|(id, _)| stamp(id)).collect();
    assert_eq!(before, after);
    // status reads the run directories
    let (code, o, _) = saltus(&["sweep", "status", s(&out)]);
    assert_eq!(code, 0);
    assert!(o.contains("3 runs: 3 done, 0 failed"), "{o}");
    // analyze: records exported, tables and figures written; the records alone reproduce
    // the tables exactly
    let (code, o, e) = saltus(&["analyze", s(&out)]);
    assert_eq!(code, 0, "{o}\n{e}");
    assert!(o.contains("3 runs in 1 conditions"), "{o}");
    for f in [
        "thresholds.csv",
        "thresholds.json",
        "runs.csv",
        "runs.json",
        "ut_vs_dstar.png",
        "ut_vs_dstar.svg",
        "phase_space.svg",
    ] {
        assert!(out.join("analysis").join(f).exists(), "{f}");
    }
    // the Q collapse needs a threshold estimate, which these 2-unit transients need not give:
    // then the figure is skipped with a note
    assert!(
        out.join("analysis").join("q_collapse.png").exists()
            || format!("{o}{e}").contains("figure skipped: q_collapse"),
        "{o}\n{e}"
    );
    let again = dir.join("again");
    let (code, _, e) = saltus(&["analyze", s(&out.join("records.json")), "--out", s(&again)]);
    assert_eq!(code, 0, "{e}");
    for f in ["thresholds.csv", "thresholds.json", "runs.csv", "runs.json"] {
        assert_eq!(
            std::fs::read_to_string(out.join("analysis").join(f)).unwrap(),
            std::fs::read_to_string(again.join(f)).unwrap(),
            "{f}"
        );
    }
    // a campaign that adds a run: refused without --extend, before anything is written
    let stamps: Vec<_> = st.iter().map(|(id, _)| stamp(id)).collect();
    let c4 = write_campaign(&dir, 2.0, "theta: List([0.03, 0.05, 0.08, 0.12])");
    let (code, o, e) = saltus(&["sweep", s(&c4), "--out", s(&out)]);
    assert_ne!(code, 0, "{o}\n{e}");
    assert!(e.contains("new runs:") && e.contains("--extend"), "{e}");
    assert_eq!(states(&out).len(), 3);
    assert_eq!(std::fs::read_dir(out.join("runs")).unwrap().count(), 3);
    // with --extend only the new run runs; the finished ones are neither redone nor rewritten
    let (code, o, e) = saltus(&["sweep", s(&c4), "--out", s(&out), "--extend"]);
    assert_eq!(code, 0, "{o}\n{e}");
    assert!(o.contains("runs 4/4 done"), "{o}");
    assert_eq!(e.matches("start ").count(), 1, "{e}");
    let st4 = states(&out);
    assert_eq!(st4.len(), 4);
    assert!(st4.iter().all(|(_, s)| s == "done"), "{st4:?}");
    assert_eq!(
        stamps,
        st.iter().map(|(id, _)| stamp(id)).collect::<Vec<_>>()
    );
    // --extend only adds: a campaign that drops a run is refused with it, naming the run
    let c2 = write_campaign(&dir, 2.0, "theta: List([0.03, 0.05, 0.08])");
    let (code, o, e) = saltus(&["sweep", s(&c2), "--out", s(&out), "--extend"]);
    assert_ne!(code, 0, "{o}\n{e}");
    assert!(
        e.contains("runs in the directory but not in the campaign"),
        "{e}"
    );
    assert_eq!(states(&out).len(), 4);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_campaigns_fail_before_any_run() {
    let dir = tmp("bad");
    for (axes, want) in [
        ("ga: List([])", "axes.ga"),
        ("theta: List([0.05, -0.1])", "-0.1"),
        ("seed: [1, 1]", "duplicate"),
    ] {
        let c = write_campaign(&dir, 2.0, axes);
        let out = dir.join("out");
        let (code, o, e) = saltus(&["sweep", s(&c), "--out", s(&out)]);
        assert_eq!(code, 1, "{axes}: {o}{e}");
        assert!(e.contains(want), "{axes}: {e}");
        assert!(!out.exists(), "{axes}: nothing may be written");
    }
    // an unreadable base scene
    let c = dir.join("nobase.ron");
    std::fs::write(&c, "Campaign(version: 1, base: File(\"missing.ron\"))").unwrap();
    let (code, _, e) = saltus(&["sweep", s(&c), "--out", s(&dir.join("out"))]);
    assert_eq!(code, 1);
    assert!(e.contains("missing.ron"), "{e}");
    // a directory holding another campaign
    let c = write_campaign(&dir, 2.0, "theta: List([0.05])");
    let out = dir.join("held");
    assert_eq!(saltus(&["sweep", s(&c), "--out", s(&out)]).0, 0);
    let c2 = write_campaign(&dir, 2.0, "theta: List([0.06])");
    let (code, _, e) = saltus(&["sweep", s(&c2), "--out", s(&out)]);
    assert_eq!(code, 1);
    assert!(e.contains("different campaign"), "{e}");
    // Theta below the predicted threshold: a warning, the run goes ahead
    let c = write_campaign(&dir, 2.0, "theta: List([0.003])");
    let (code, o, e) = saltus(&["sweep", s(&c), "--out", s(&dir.join("low")), "--dry-run"]);
    assert_eq!(code, 0, "{o}{e}");
    assert!(
        e.contains("warning") && e.contains("below the predicted cessation threshold"),
        "{e}"
    );
    assert!(!dir.join("low").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn failed_and_unstable_runs_do_not_stop_the_campaign() {
    let dir = tmp("fail");
    // a stiffness of 200 m g~/d holds the bed but lets impacting grains sink half a
    // diameter into each other: unstable
    let c = write_campaign(&dir, 2.0, "stiffness: List([2e5, 200]), seed: [1, 2]");
    let out = dir.join("out");
    // expand, then corrupt one run's scene (never overwritten by the sweep): it fails
    let (code, _, e) = saltus(&["sweep", s(&c), "--out", s(&out), "--dry-run"]);
    assert_eq!(code, 0, "{e}");
    let text = std::fs::read_to_string(&c).unwrap();
    let campaign = saltus_campaigns::Campaign::parse(&text).unwrap();
    let exp = saltus_campaigns::expand(&campaign, &dir).unwrap();
    saltus_campaigns::prepare(&out, &text, &exp, false, false).unwrap();
    let broken = &exp.runs[1].id;
    std::fs::write(
        out.join("runs").join(broken).join("scene.ron"),
        "Scene(version: 1, oops)",
    )
    .unwrap();
    let (code, o, e) = saltus(&["sweep", s(&c), "--out", s(&out), "--jobs", "2"]);
    assert_eq!(code, 1, "{o}\n{e}");
    let st = states(&out);
    let count = |w: &str| st.iter().filter(|(_, s)| s == w).count();
    // the soft seed-1 run goes unstable (the soft seed-2 run may or may not)
    let stable = &exp.runs[0].id;
    let soft = &exp.runs[2].id;
    assert!(st.contains(&(stable.clone(), "done".into())), "{st:?}");
    assert!(st.contains(&(soft.clone(), "unstable".into())), "{st:?}");
    assert_eq!(count("failed"), 1, "{st:?}");
    assert_eq!(
        count("done") + count("failed") + count("unstable"),
        4,
        "{st:?}"
    );
    let msg = format!("1 of 4 runs failed and {} went unstable", count("unstable"));
    assert!(e.contains(&msg), "{e}");
    let m = manifest(&out);
    let bad = m["runs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["id"] == broken.as_str())
        .unwrap();
    // the reason is the run's own error message
    assert!(bad["reason"].as_str().unwrap().contains("scene"), "{bad}");
    // failed runs stay failed unless asked; unstable ones are never redone
    let (code, _, e) = saltus(&["sweep", s(&c), "--out", s(&out)]);
    assert_eq!(code, 1);
    assert!(!e.contains("start "), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

fn spawn_sweep(c: &Path, out: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_saltus"))
        .args(["sweep", s(c), "--out", s(out), "--jobs", "1"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn status_of(out: &Path, id: &str) -> serde_json::Value {
    std::fs::read_to_string(out.join("runs").join(id).join("status.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(serde_json::Value::Null)
}

/// Waits until `f` holds (polling), at most 60 s.
fn wait_for(what: &str, mut f: impl FnMut() -> bool) {
    let t = Instant::now();
    while !f() {
        assert!(
            t.elapsed() < Duration::from_secs(60),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn kill(pid: i64, sig: nix::sys::signal::Signal) {
    let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid as i32), sig);
}

fn finish(child: Child) -> (i32, String) {
    let o = child.wait_with_output().unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn an_interrupted_or_killed_campaign_resumes_without_redoing_finished_runs() {
    let dir = tmp("kill");
    let c = write_campaign(&dir, 20.0, "theta: List([0.04, 0.05, 0.06])");
    let out = dir.join("out");
    let ids: Vec<String> = {
        let text = std::fs::read_to_string(&c).unwrap();
        let exp =
            saltus_campaigns::expand(&saltus_campaigns::Campaign::parse(&text).unwrap(), &dir)
                .unwrap();
        exp.runs.iter().map(|r| r.id.clone()).collect()
    };
    let running_with_checkpoint = |id: &str| {
        status_of(&out, id)["state"] == "running"
            && status_of(&out, id)["sim_time"].as_f64().unwrap_or(0.0) > 0.0
            && out.join("runs").join(id).join("checkpoint.bin").exists()
    };
    // 1. Ctrl-C (SIGINT to the sweep) while the second run works
    let child = spawn_sweep(&c, &out);
    wait_for(
        "the first run to finish and the second to checkpoint",
        || status_of(&out, &ids[0])["state"] == "finished" && running_with_checkpoint(&ids[1]),
    );
    let first = std::fs::read(out.join("runs").join(&ids[0]).join("summary.json")).unwrap();
    kill(child.id() as i64, nix::sys::signal::Signal::SIGINT);
    let (code, e) = finish(child);
    assert_eq!(code, 4, "{e}");
    assert!(e.contains("re-run the same command to resume"), "{e}");
    // the manifest is consistent: nothing left "running"
    let st = states(&out);
    assert_eq!(st[0].1, "done");
    assert_eq!(st[1].1, "pending", "{st:?}");
    assert_eq!(st[2].1, "pending");
    assert!(
        manifest(&out)["runs"][1]["reason"]
            .as_str()
            .unwrap()
            .contains("interrupted")
    );
    // 2. kill -9 the sweep and its run while the second run works again
    let t0 = status_of(&out, &ids[1])["sim_time"].as_f64().unwrap();
    let child = spawn_sweep(&c, &out);
    wait_for("the second run to resume and checkpoint", || {
        let s = status_of(&out, &ids[1]);
        s["state"] == "running" && s["sim_time"].as_f64().unwrap_or(0.0) > t0
    });
    let pid = status_of(&out, &ids[1])["pid"].as_i64().unwrap();
    kill(child.id() as i64, nix::sys::signal::Signal::SIGKILL);
    kill(pid, nix::sys::signal::Signal::SIGKILL);
    let (_, e) = finish(child);
    assert!(
        e.contains(&format!("start {} (resuming from its checkpoint)", ids[1])),
        "{e}"
    );
    assert!(!e.contains(&format!("start {}", ids[0])), "{e}");
    wait_for("the killed run's process to be gone", || {
        !saltus_campaigns::pid_alive(pid)
    });
    // status.json still says running, but its process is gone: pending
    let (_, o, _) = saltus(&["sweep", "status", s(&out)]);
    assert!(o.contains("its process is gone"), "{o}");
    // 3. the same command finishes the campaign, resuming, never redoing the first run
    let (code, _o, e) = saltus(&["sweep", s(&c), "--out", s(&out), "--jobs", "1"]);
    assert_eq!(code, 0, "{e}");
    assert!(
        e.contains(&format!("start {} (resuming from its checkpoint)", ids[1])),
        "{e}"
    );
    assert!(!e.contains(&format!("start {}", ids[0])), "{e}");
    assert_eq!(
        std::fs::read(out.join("runs").join(&ids[0]).join("summary.json")).unwrap(),
        first
    );
    assert!(states(&out).iter().all(|(_, s)| s == "done"));
    let _ = std::fs::remove_dir_all(&dir);
}
