//! `saltus scene` and `saltus run` end to end: outputs, units in headers, --until/--resume,
//! and an unstable run that stops with a report and keeps its outputs.

mod common;

use std::path::{Path, PathBuf};

use common::saltus;
use saltus_coupling::{BedSource, DEFAULT_SCENE, Scene};

/// `saltus run SCENE --out OUT [extra...]`.
fn run_scene(scene: &Path, out: &Path, extra: &[&str]) -> (i32, String, String) {
    let mut args = vec![
        "run",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    saltus(&args)
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("saltus-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The default scene in a 30 d domain, 1 + 3 √(d/g̃), with VTK snapshots.
fn small_scene() -> Scene {
    let mut s = Scene::default_scene();
    s.domain.length = 30.0;
    s.domain.height = 40.0;
    s.domain.bed_layers = 4.0;
    s.time.spin_up = 1.0;
    s.time.duration = 3.0;
    s.outputs.report_every = 0.5;
    s.outputs.snapshots_every = Some(1.0);
    s
}

fn write_scene(dir: &Path, s: &Scene) -> PathBuf {
    let p = dir.join("in.ron");
    std::fs::write(&p, s.to_ron()).unwrap();
    p
}

/// `error_vs_time.csv` without its wall-clock column (the one output a resumed or extended
/// run may not share with the uninterrupted one).
fn error_vs_time_without_wall(dir: &Path) -> String {
    let text = std::fs::read_to_string(dir.join("error_vs_time.csv")).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let wall = header.iter().position(|h| h.starts_with("wall")).unwrap();
    text.lines()
        .map(|l| {
            let mut f: Vec<&str> = l.split(',').collect();
            f.remove(wall);
            f.join(",")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// `summary.json` without what depends on the wall clock or the command line (keys naming
/// wall time or cost, and the provenance object `saltus`), for comparing runs made
/// differently.
fn summary_without_wall(dir: &Path) -> serde_json::Value {
    fn strip(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Object(m) => {
                m.retain(|k, _| {
                    k != "saltus" && !["wall", "cost", "seconds"].iter().any(|w| k.contains(w))
                });
                m.values_mut().for_each(strip);
            }
            serde_json::Value::Array(a) => a.iter_mut().for_each(strip),
            _ => {}
        }
    }
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    strip(&mut v);
    v
}

#[test]
fn scene_prints_the_commented_default() {
    let (code, out, _) = saltus(&["scene"]);
    assert_eq!(code, 0);
    assert_eq!(out.trim_end(), DEFAULT_SCENE.trim_end());
    assert_eq!(Scene::parse(&out).unwrap(), Scene::default_scene());
}

#[test]
fn run_writes_every_output_with_units() {
    let dir = tmp("outputs");
    let scene = write_scene(&dir, &small_scene());
    let out = dir.join("out");
    let (code, stdout, stderr) = run_scene(&scene, &out, &[]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(
        stdout.contains("Q = ") && stdout.contains("momentum balance"),
        "{stdout}"
    );
    // the summary says how the error of Q fell with run time
    assert!(
        stdout.contains("error of Q against averaging time:") && stdout.contains("% after"),
        "{stdout}"
    );
    for f in [
        "scene.ron",
        "summary.json",
        "timeseries.csv",
        "error_vs_time.csv",
        "profiles.csv",
        "fluid.csv",
        "profiles.png",
        "q_error.png",
        "grains.pvd",
        "checkpoint.bin",
    ] {
        let p = out.join(f);
        assert!(
            p.metadata().is_ok_and(|m| m.len() > 0),
            "{f} missing or empty"
        );
    }
    let vtp = std::fs::read_dir(out.join("snapshots"))
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "vtp")
        })
        .count();
    assert!(vtp >= 3, "{vtp} snapshots");
    // provenance and a scene that parses back
    let text = std::fs::read_to_string(out.join("scene.ron")).unwrap();
    assert!(text.starts_with("// saltus ") && text.contains("git") && text.contains("seed 1"));
    assert!(text.contains("Theta = 5.000000e-2"), "{text}");
    let mut expect = small_scene();
    expect.outputs.snapshots_every = Some(1.0);
    assert_eq!(Scene::parse(&text).unwrap(), expect);
    // every CSV column names its unit
    for f in [
        "timeseries.csv",
        "error_vs_time.csv",
        "profiles.csv",
        "fluid.csv",
    ] {
        let head = std::fs::read_to_string(out.join(f)).unwrap();
        let head = head.lines().next().unwrap();
        for col in head.split(',') {
            assert!(
                col.contains('[') && col.ends_with(']') || col == "samples",
                "{f}: column {col} has no unit"
            );
        }
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "finished");
    assert_eq!(summary["stop_reason"], "duration");
    let q = &summary["results"]["Q"];
    assert!(q["value"].as_f64().unwrap() > 0.0, "{q}");
    assert!(q["unit"].as_str().unwrap().contains("rho_p"), "{q}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn until_then_resume_equals_the_uninterrupted_run() {
    let dir = tmp("resume");
    let scene = write_scene(&dir, &small_scene());
    let (full, part) = (dir.join("full"), dir.join("part"));
    let (c, o, e) = run_scene(&scene, &full, &["--quiet"]);
    assert_eq!(c, 0, "{o}{e}");
    // stop 1.5 sqrt(d/g~) into the averaging window (the first sample is at its start)
    let series = std::fs::read_to_string(full.join("timeseries.csv")).unwrap();
    let t_avg: f64 = series
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    let until = format!("{}", t_avg + 1.5);
    let (c, o, e) = run_scene(&scene, &part, &["--quiet", "--until", &until]);
    // stopped resumably: exit code 4, "interrupted" in summary.json and status.json
    assert_eq!(c, 4, "{o}{e}");
    assert!(o.contains("--resume"), "{o}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(part.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["status"], "interrupted", "{summary}");
    let status: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(part.join("status.json")).unwrap()).unwrap();
    assert_eq!(status["state"], "interrupted", "{status}");
    assert_eq!(status["reason"], "--until reached", "{status}");
    let cut = std::fs::read_to_string(part.join("timeseries.csv")).unwrap();
    assert!(
        cut.lines().count() < series.lines().count() - 3,
        "stopped early"
    );
    let (c, o, e) = saltus(&["run", "--resume", part.to_str().unwrap(), "--quiet"]);
    assert_eq!(c, 0, "{o}{e}");
    // a finished run is not run again
    let (c, o, e) = saltus(&["run", "--resume", part.to_str().unwrap(), "--quiet"]);
    assert_eq!(c, 0, "{o}{e}");
    assert!(e.contains("already finished; nothing to do"), "{e}");
    // the statistics samples (simulated time, Q, τ_g(0), M0) are bitwise the same
    let a = std::fs::read_to_string(full.join("timeseries.csv")).unwrap();
    let b = std::fs::read_to_string(part.join("timeseries.csv")).unwrap();
    assert!(a.lines().count() > 10);
    assert_eq!(a, b);
    assert_eq!(
        std::fs::read_to_string(full.join("profiles.csv")).unwrap(),
        std::fs::read_to_string(part.join("profiles.csv")).unwrap()
    );
    // the VTK series spans the whole run, not only the resumed part
    let pvd = std::fs::read_to_string(full.join("grains.pvd")).unwrap();
    assert!(pvd.matches("<DataSet").count() >= 4, "{pvd}");
    assert_eq!(
        pvd,
        std::fs::read_to_string(part.join("grains.pvd")).unwrap()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `saltus run --resume DIR --duration D` extends a finished run: its outputs then equal
/// those of the run started with duration D (samples, profiles, snapshots), scene.ron
/// records the new duration under its old header, and what cannot be done is refused
/// before anything is written.
#[test]
fn a_finished_run_extended_with_duration_equals_the_longer_run() {
    let dir = tmp("extend");
    let mut s = small_scene();
    let scene = write_scene(&dir, &s);
    s.time.duration = 4.5;
    let longer = dir.join("longer.ron");
    std::fs::write(&longer, s.to_ron()).unwrap();
    let (ext, full) = (dir.join("ext"), dir.join("full"));
    let (c, o, e) = run_scene(&scene, &ext, &["--quiet"]);
    assert_eq!(c, 0, "{o}{e}");
    let (c, o, e) = run_scene(&longer, &full, &["--quiet"]);
    assert_eq!(c, 0, "{o}{e}");
    let extp = ext.to_str().unwrap();
    let status = |d: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("status.json")).unwrap()).unwrap()
    };
    let short_series = std::fs::read_to_string(ext.join("timeseries.csv")).unwrap();
    // refused, leaving the finished run as it was: shorter, not a number, --duration alone
    let (c, o, e) = saltus(&["run", "--resume", extp, "--duration", "2", "--quiet"]);
    assert_eq!(c, 1, "{o}{e}");
    assert!(
        e.contains("--duration 2: shorter than the run's time.duration 3"),
        "{e}"
    );
    let (c, _, e) = saltus(&["run", "--resume", extp, "--duration", "NaN", "--quiet"]);
    assert_eq!(c, 1, "{e}");
    assert!(e.contains("--duration NaN: must be a finite"), "{e}");
    let (c, _, e) = saltus(&["run", scene.to_str().unwrap(), "--duration", "5"]);
    assert_eq!(c, 2, "{e}");
    assert_eq!(status(&ext)["state"], "finished");
    assert_eq!(
        std::fs::read_to_string(ext.join("timeseries.csv")).unwrap(),
        short_series
    );
    // the same duration: nothing to do
    let (c, _, e) = saltus(&["run", "--resume", extp, "--duration", "3", "--quiet"]);
    assert_eq!(c, 0, "{e}");
    assert!(e.contains("already finished"), "{e}");
    // extended
    let (c, o, e) = saltus(&["run", "--resume", extp, "--duration", "4.5", "--quiet"]);
    assert_eq!(c, 0, "{o}{e}");
    assert_eq!(status(&ext)["state"], "finished");
    for f in ["timeseries.csv", "profiles.csv", "fluid.csv", "grains.pvd"] {
        let a = std::fs::read_to_string(full.join(f)).unwrap();
        assert_eq!(a, std::fs::read_to_string(ext.join(f)).unwrap(), "{f}");
    }
    assert_eq!(
        error_vs_time_without_wall(&full),
        error_vs_time_without_wall(&ext)
    );
    assert!(
        summary_without_wall(&full) == summary_without_wall(&ext),
        "summary.json differs beyond wall time and provenance"
    );
    assert!(
        short_series.lines().count() + 5
            < std::fs::read_to_string(ext.join("timeseries.csv"))
                .unwrap()
                .lines()
                .count()
    );
    let text = std::fs::read_to_string(ext.join("scene.ron")).unwrap();
    assert!(text.starts_with("// saltus "), "{text}");
    assert!(
        text.contains("// time.duration 3 -> 4.5 sqrt(d/g~) by saltus"),
        "{text}"
    );
    assert_eq!(Scene::parse(&text).unwrap(), s);
    // and the extended run is now finished at its new duration
    let (c, _, e) = saltus(&["run", "--resume", extp, "--quiet"]);
    assert_eq!(c, 0, "{e}");
    assert!(e.contains("already finished"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// An unfinished run (stopped by --until) is extended by --duration too, bitwise; a longer
/// time.duration edited into its scene.ron is refused without touching the run (it is
/// not an extension), a shorter one is refused and fails it; a checkpoint that cannot be read fails the run; a finished run whose
/// old duration is not a whole number of samples gets the note that its extension may
/// differ in the last bits.
#[test]
fn unfinished_runs_extend_and_edited_durations_are_refused() {
    let dir = tmp("extend2");
    let mut s = small_scene();
    let scene = write_scene(&dir, &s);
    s.time.duration = 4.5;
    let longer = dir.join("longer.ron");
    std::fs::write(&longer, s.to_ron()).unwrap();
    let (part, full) = (dir.join("part"), dir.join("full"));
    let (c, o, e) = run_scene(&longer, &full, &["--quiet"]);
    assert_eq!(c, 0, "{o}{e}");
    let (c, o, e) = run_scene(&scene, &part, &["--quiet", "--until", "12.2"]);
    assert_eq!(c, 4, "{o}{e}");
    let partp = part.to_str().unwrap();
    let state = |d: &Path| -> String {
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("status.json")).unwrap()).unwrap();
        v["state"].as_str().unwrap().to_string()
    };
    let ron = part.join("scene.ron");
    let original = std::fs::read_to_string(&ron).unwrap();
    assert!(original.contains("duration: 3.0"), "{original}");
    std::fs::write(&ron, original.replace("duration: 3.0", "duration: 4.5")).unwrap();
    let (c, _, e) = saltus(&["run", "--resume", partp, "--quiet"]);
    assert_eq!(c, 1, "{e}");
    assert!(
        e.contains("time.duration 4.5 is longer than its checkpoint's 3 sqrt(d/g~)")
            && e.contains("--duration 4.5"),
        "{e}"
    );
    assert_eq!(state(&part), "interrupted");
    // a shorter one is refused (naming the file) and fails the run: scene.ron no longer
    // describes the run; the run itself stays resumable
    std::fs::write(&ron, original.replace("duration: 3.0", "duration: 2.0")).unwrap();
    let (c, _, e) = saltus(&["run", "--resume", partp, "--quiet"]);
    assert_eq!(c, 1, "{e}");
    assert!(
        e.contains("time.duration 2 in ")
            && e.contains("scene.ron: shorter than the run's time.duration 3 sqrt(d/g~)"),
        "{e}"
    );
    assert_eq!(state(&part), "failed");
    std::fs::write(&ron, &original).unwrap();
    // extended under --quiet (from the failed state): said anyway
    let (c, o, e) = saltus(&["run", "--resume", partp, "--duration", "4.5", "--quiet"]);
    assert_eq!(c, 0, "{o}{e}");
    assert!(e.contains("extending time.duration from 3 to 4.5"), "{e}");
    for f in ["timeseries.csv", "profiles.csv", "fluid.csv", "grains.pvd"] {
        let a = std::fs::read_to_string(full.join(f)).unwrap();
        assert_eq!(a, std::fs::read_to_string(part.join(f)).unwrap(), "{f}");
    }
    assert_eq!(
        error_vs_time_without_wall(&full),
        error_vs_time_without_wall(&part)
    );
    // a finished run of 3.1 (not a whole number of samples of 0.25) gets the note
    let mut odd = small_scene();
    odd.time.duration = 3.1;
    let odd_scene = dir.join("odd.ron");
    std::fs::write(&odd_scene, odd.to_ron()).unwrap();
    let oddd = dir.join("odd");
    let (c, o, e) = run_scene(&odd_scene, &oddd, &["--quiet"]);
    assert_eq!(c, 0, "{o}{e}");
    let oddp = oddd.to_str().unwrap();
    let (c, o, e) = saltus(&["run", "--resume", oddp, "--duration", "3.5", "--quiet"]);
    assert_eq!(c, 0, "{o}{e}");
    assert!(
        e.contains(
            "note: the old time.duration 3.1 is not a whole number of time.sample_every = 0.25"
        ),
        "{e}"
    );
    // a truncated checkpoint of an unfinished run: the resume fails, and says so in
    // status.json
    let (c, o, e) = run_scene(&scene, &dir.join("cut"), &["--quiet", "--until", "12.2"]);
    assert_eq!(c, 4, "{o}{e}");
    let ck = dir.join("cut/checkpoint.bin");
    let bytes = std::fs::read(&ck).unwrap();
    std::fs::write(&ck, &bytes[..300]).unwrap();
    let (c, _, e) = saltus(&[
        "run",
        "--resume",
        dir.join("cut").to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(c, 1, "{e}");
    assert_eq!(state(&dir.join("cut")), "failed");
    let _ = std::fs::remove_dir_all(&dir);
}

/// An output that cannot be written stops the run as failed (exit 1), not unstable, with
/// the reason in status.json, and leaves the last complete checkpoint; once the cause is
/// gone, `--resume` replays from it to exactly the uninterrupted run, snapshots and
/// records included. The failing output is snapshot 1 (a directory stands where its file
/// goes) at t0 + 1, where a report is due too: a checkpoint of the state inside that step
/// would resume with the report one step late.
#[test]
fn a_failed_output_leaves_a_resumable_failed_run() {
    let dir = tmp("outfail");
    let scene = write_scene(&dir, &small_scene());
    let (full, part) = (dir.join("full"), dir.join("part"));
    let (c, o, e) = run_scene(&scene, &full, &["--quiet"]);
    assert_eq!(c, 0, "{o}{e}");
    std::fs::create_dir_all(part.join("snapshots/grains_00001.vtp")).unwrap();
    std::fs::copy(full.join("scene.ron"), part.join("scene.ron")).unwrap();
    let partp = part.to_str().unwrap();
    let (c, o, e) = saltus(&["run", "--resume", partp, "--quiet"]);
    assert_eq!(c, 1, "{o}{e}");
    assert!(
        e.contains("error: writing a snapshot failed at t = "),
        "{e}"
    );
    assert!(e.contains(&format!("saltus run --resume {partp}")), "{e}");
    let status: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(part.join("status.json")).unwrap()).unwrap();
    assert_eq!(status["state"], "failed", "{status}");
    assert!(
        status["reason"].as_str().unwrap().contains("snapshot"),
        "{status}"
    );
    std::fs::remove_dir(part.join("snapshots/grains_00001.vtp")).unwrap();
    let (c, o, e) = saltus(&["run", "--resume", partp, "--quiet"]);
    assert_eq!(c, 0, "{o}{e}");
    for f in ["timeseries.csv", "profiles.csv", "fluid.csv", "grains.pvd"] {
        let a = std::fs::read_to_string(full.join(f)).unwrap();
        assert_eq!(a, std::fs::read_to_string(part.join(f)).unwrap(), "{f}");
    }
    assert_eq!(
        error_vs_time_without_wall(&full),
        error_vs_time_without_wall(&part)
    );
    assert!(
        summary_without_wall(&full) == summary_without_wall(&part),
        "summary.json differs beyond wall time and provenance"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_unstable_run_exits_non_zero_and_keeps_its_outputs() {
    let dir = tmp("unstable");
    // a settled bed, then a time step 5 times the contact time
    let s = small_scene();
    let sim = saltus_coupling::build(s.clone(), Path::new("."), None, |_, _| {}).unwrap();
    let (l, h) = (s.domain.length, s.domain.height);
    saltus_dem_core::io::save_bed(&dir.join("bed.bin"), sim.grains(), l, h).unwrap();
    let tc = sim.report().contact_time;
    drop(sim);
    let mut bad = s;
    bad.domain.bed = BedSource::File("bed.bin".into());
    bad.time.dt = Some(5.0 * tc);
    bad.time.spin_up = 0.0;
    bad.time.duration = 50.0;
    bad.outputs.snapshots_every = None;
    let scene = write_scene(&dir, &bad);
    let out = dir.join("out");
    let (code, stdout, stderr) = run_scene(&scene, &out, &[]);
    assert_eq!(code, 3, "{stdout}{stderr}");
    assert!(
        stderr.contains("unstable") && stderr.contains("t = "),
        "{stderr}"
    );
    let status = std::fs::read_to_string(out.join("status.json")).unwrap();
    assert!(status.contains("\"unstable\""), "{status}");
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(summary.contains("unstable"), "{summary}");
    assert!(out.join("scene.ron").exists() && out.join("checkpoint.bin").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_scenes_give_one_line_errors() {
    let dir = tmp("bad");
    let p = dir.join("bad.ron");
    std::fs::write(&p, DEFAULT_SCENE.replace("length: 120.0", "length: -1.0")).unwrap();
    let (code, _, err) = saltus(&[
        "run",
        p.to_str().unwrap(),
        "--out",
        dir.join("o").to_str().unwrap(),
    ]);
    assert_ne!(code, 0);
    assert!(err.contains("domain.length") && err.contains("-1"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let (code, _, err) = saltus(&["run", dir.join("missing.ron").to_str().unwrap()]);
    assert_ne!(code, 0);
    assert!(err.contains("missing.ron"), "{err}");
    // a thread count out of range is refused, not built (10^5 threads busied a core for
    // minutes) and not read as "one per core" (0)
    let small = write_scene(&dir, &small_scene());
    for n in ["0", "100000"] {
        let out = dir.join(format!("t{n}"));
        let (code, _, err) = run_scene(&small, &out, &["--quiet", "--threads", n]);
        assert_eq!(code, 1, "{err}");
        assert!(
            err.contains(&format!("{n} threads asked: allowed 1 to 1024")),
            "{err}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
