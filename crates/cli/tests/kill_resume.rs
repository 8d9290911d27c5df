//! A run killed with SIGKILL at pseudo-random moments (one of them during bed preparation)
//! and resumed each time with `saltus run --resume` ends bitwise identical to an
//! uninterrupted run, and after every kill each output file present is complete.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use saltus_coupling::Scene;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("saltus-kill-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The small scene of `run.rs` (L = 30 d, 4 layers, 1 + 3 sqrt(d/g~)) with VTK snapshots
/// and a checkpoint every 0.5 sqrt(d/g~) of simulated time (bed preparation included).
fn scene() -> Scene {
    let mut s = Scene::default_scene();
    s.domain.length = 30.0;
    s.domain.height = 40.0;
    s.domain.bed_layers = 4.0;
    s.time.spin_up = 1.0;
    s.time.duration = 3.0;
    s.outputs.report_every = 0.5;
    s.outputs.snapshots_every = Some(1.0);
    s.outputs.checkpoint_every_time = Some(0.5);
    s
}

fn spawn(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_saltus"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start saltus")
}

/// Kills `child` with SIGKILL (if it is still running); returns its exit code if it had
/// already ended.
fn kill(mut child: Child) -> Option<i32> {
    if let Ok(Some(status)) = child.try_wait() {
        return status.code();
    }
    let _ = child.kill(); // SIGKILL
    child.wait().unwrap().code()
}

fn is_temporary(name: &str) -> bool {
    name.starts_with(".tmp.")
}

/// Every output file present in `dir` is complete: it parses as what it is.
fn assert_complete(dir: &Path, scene: &Scene) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let p = e.path();
        if is_temporary(&name) || p.is_dir() {
            continue;
        }
        let bytes = std::fs::read(&p).unwrap();
        let text = || String::from_utf8(bytes.clone()).unwrap();
        match name.as_str() {
            "scene.ron" => {
                assert_eq!(&Scene::parse(&text()).unwrap(), scene, "{name}");
            }
            "checkpoint.bin" => {
                saltus_coupling::checkpoint::read(&bytes, scene)
                    .unwrap_or_else(|e| panic!("{name}: {e}"));
            }
            "bed_checkpoint.bin" => {
                saltus_coupling::checkpoint::read_preparing(&bytes, scene)
                    .unwrap_or_else(|e| panic!("{name}: {e}"));
            }
            "grains.pvd" => {
                let entries = saltus_analysis::vtk::read_pvd(&p).unwrap();
                for (_, f) in entries {
                    assert!(dir.join(&f).exists(), "grains.pvd lists a missing {f}");
                }
            }
            n if n.ends_with(".json") => {
                serde_json::from_slice::<serde_json::Value>(&bytes)
                    .unwrap_or_else(|e| panic!("{name}: {e}"));
            }
            n if n.ends_with(".csv") => {
                let t = text();
                let mut lines = t.lines();
                let cols = lines.next().unwrap().split(',').count();
                assert!(t.ends_with('\n'), "{name} does not end with a newline");
                for l in lines {
                    let f: Vec<&str> = l.split(',').collect();
                    assert_eq!(f.len(), cols, "{name}: {l}");
                    for x in f {
                        x.parse::<f64>()
                            .unwrap_or_else(|_| panic!("{name}: {x} in {l}"));
                    }
                }
            }
            n if n.ends_with(".png") => {
                assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "{name}");
                assert!(bytes.ends_with(b"IEND\xaeB`\x82"), "{name} is truncated");
            }
            other => panic!("unexpected file {other} in the run directory"),
        }
    }
    if let Ok(entries) = std::fs::read_dir(dir.join("snapshots")) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if is_temporary(&name) {
                continue;
            }
            let t = std::fs::read_to_string(e.path()).unwrap();
            assert!(t.ends_with("</VTKFile>\n"), "snapshots/{name} is truncated");
        }
    }
}

/// Deterministic delays in [lo, hi) ms (a 64-bit LCG; the seed fixes the kill schedule).
struct Delays(u64);

impl Delays {
    fn next(&mut self, lo: u64, hi: u64) -> Duration {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        Duration::from_millis(lo + (self.0 >> 33) % (hi - lo))
    }
}

#[test]
fn runs_killed_at_random_moments_resume_bitwise_identically() {
    let root = tmp("chain");
    let s = scene();
    let scene_file = root.join("in.ron");
    std::fs::write(&scene_file, s.to_ron()).unwrap();
    let (full, cut) = (root.join("full"), root.join("cut"));
    let sf = scene_file.to_str().unwrap();
    let (code, o, e) = common::saltus(&["run", sf, "--out", full.to_str().unwrap(), "--quiet"]);
    assert_eq!(code, 0, "{o}{e}");

    // kill 1: during bed preparation, right after its first checkpoint
    let cutp = cut.to_str().unwrap();
    let child = spawn(&["run", sf, "--out", cutp, "--quiet"]);
    let t0 = Instant::now();
    while !cut.join("bed_checkpoint.bin").exists() {
        assert!(t0.elapsed() < Duration::from_secs(60), "no bed checkpoint");
        std::thread::sleep(Duration::from_millis(1));
    }
    assert_eq!(kill(child), None, "the run ended before it could be killed");
    assert!(
        !cut.join("checkpoint.bin").exists(),
        "killed after the bed preparation, not during it"
    );
    assert_complete(&cut, &s);

    // then kills at pseudo-random moments of the resumed runs
    let mut delays = Delays(20_260_417);
    let mut kills = 1;
    let mut in_run = 0;
    let mut finished = false;
    for _ in 0..12 {
        let child = spawn(&["run", "--resume", cutp, "--quiet"]);
        std::thread::sleep(delays.next(20, 700));
        match kill(child) {
            None => {
                kills += 1;
                in_run += cut.join("checkpoint.bin").exists() as usize;
            }
            Some(0) => {
                finished = true;
                break;
            }
            Some(c) => panic!("a resumed run failed with exit code {c}"),
        }
        assert_complete(&cut, &s);
    }
    if !finished {
        let (code, o, e) = common::saltus(&["run", "--resume", cutp, "--quiet"]);
        assert_eq!(code, 0, "{o}{e}");
    }
    eprintln!("{kills} kills, {in_run} of them after the bed preparation");
    assert!(kills >= 3, "only {kills} kills landed");
    assert!(in_run >= 1, "no kill landed after the bed preparation");
    assert_complete(&cut, &s);
    assert!(!cut.join("bed_checkpoint.bin").exists());

    // the whole chain equals the uninterrupted run, bit for bit
    for f in ["timeseries.csv", "profiles.csv", "fluid.csv", "grains.pvd"] {
        assert_eq!(
            std::fs::read(full.join(f)).unwrap(),
            std::fs::read(cut.join(f)).unwrap(),
            "{f} differs after {kills} kills"
        );
    }
    let snaps = |d: &Path| {
        let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(d.join("snapshots"))
            .unwrap()
            .flatten()
            .map(|e| {
                (
                    e.file_name().to_string_lossy().into_owned(),
                    std::fs::read(e.path()).unwrap(),
                )
            })
            .collect();
        v.sort();
        v
    };
    assert_eq!(snaps(&full), snaps(&cut), "snapshots differ");
    let json = |d: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(d.join("summary.json")).unwrap()).unwrap()
    };
    // everything but what depends on the wall clock or the command line
    let strip = |mut v: serde_json::Value| {
        let o = v.as_object_mut().unwrap();
        o.remove("saltus");
        o["time"].as_object_mut().unwrap().remove("wall");
        for row in o["error_vs_time"].as_array_mut().unwrap() {
            row.as_object_mut().unwrap().remove("wall_s");
        }
        v
    };
    let (a, b) = (strip(json(&full)), strip(json(&cut)));
    for key in a.as_object().unwrap().keys() {
        assert_eq!(a[key], b[key], "summary.json {key} differs");
    }
    assert_eq!(a, b, "summary.json differs");
    let status: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cut.join("status.json")).unwrap()).unwrap();
    assert_eq!(status["state"], "finished");

    // killed after the final checkpoint, before status.json said finished: the resumed run
    // has nothing left to do and rewrites the same outputs (it took one more step before)
    std::fs::write(
        full.join("status.json"),
        r#"{"state": "running", "pid": 0, "host": "elsewhere", "updated_unix": 0}"#,
    )
    .unwrap();
    std::fs::remove_file(full.join("summary.json")).unwrap();
    let (code, o, e) = common::saltus(&["run", "--resume", full.to_str().unwrap(), "--quiet"]);
    assert_eq!(code, 0, "{o}{e}");
    for f in ["timeseries.csv", "profiles.csv", "fluid.csv", "grains.pvd"] {
        assert_eq!(
            std::fs::read(full.join(f)).unwrap(),
            std::fs::read(cut.join(f)).unwrap(),
            "{f} changed by resuming a finished run"
        );
    }
    assert_eq!(json(&full)["numerics"], b["numerics"]);
    let _ = std::fs::remove_dir_all(&root);
}
