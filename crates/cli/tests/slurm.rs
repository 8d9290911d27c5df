//! A campaign of three tiny runs through a real Slurm cluster (`saltus sweep --slurm`):
//! one job-array task per run, states read back from the run directories
//! (`saltus sweep status`). Skipped, saying so, on a machine without a responding Slurm
//! (`.ci/run` starts a single-node cluster with `slurm-local-up.sh` when the shared tool
//! is there).

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::saltus;
use saltus_coupling::Scene;

/// `sinfo` answers within 5 s with at least one node.
fn cluster() -> Result<(), String> {
    let mut child = Command::new("sinfo")
        .args(["-h", "-o", "%T"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|_| "sinfo not found".to_string())?;
    let t = Instant::now();
    loop {
        match child.try_wait() {
            Ok(Some(st)) if st.success() => break,
            Ok(Some(st)) => return Err(format!("sinfo exited with {st}")),
            Ok(None) if t.elapsed() > Duration::from_secs(5) => {
                let _ = child.kill();
                let _ = child.wait();
                return Err("sinfo not responding".into());
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(50)),
            Err(e) => return Err(e.to_string()),
        }
    }
    let out = child.wait_with_output().map_err(|e| e.to_string())?;
    let states = String::from_utf8_lossy(&out.stdout).to_string();
    if states.trim().is_empty() {
        return Err("sinfo lists no node".into());
    }
    Ok(())
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("saltus-slurm-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn queue_empty(job: &str) -> bool {
    Command::new("squeue")
        .args(["-h", "-j", job, "-o", "%i"])
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim().is_empty())
}

#[test]
fn a_campaign_runs_as_a_slurm_job_array() {
    if let Err(why) = cluster() {
        eprintln!("skipping: no Slurm cluster (sinfo not found / not responding): {why}");
        return;
    }
    let dir = tmp("array");
    let mut scene = Scene::default_scene();
    scene.domain.length = 30.0;
    scene.domain.height = 40.0;
    scene.domain.bed_layers = 4.0;
    scene.time.spin_up = 1.0;
    scene.time.duration = 2.0;
    scene.time.max_wall_seconds = None;
    scene.outputs.report_every = 0.5;
    scene.outputs.plots = false;
    std::fs::write(dir.join("base.ron"), scene.to_ron()).unwrap();
    let c = dir.join("campaign.ron");
    std::fs::write(
        &c,
        "Campaign(version: 1, name: \"slurm test\", base: File(\"base.ron\"),\n  axes: (theta: List([0.03, 0.05, 0.08])),\n  sizing: (length: Base, height: Base, bed_layers: Base))\n",
    )
    .unwrap();
    let out = dir.join("out");
    // --dry-run prints the job script and writes nothing
    let (code, o, e) = saltus(&[
        "sweep",
        s(&c),
        "--out",
        s(&out),
        "--slurm",
        "--dry-run",
        "--time",
        "00:05:00",
    ]);
    assert_eq!(code, 0, "{o}{e}");
    assert!(
        o.contains("#SBATCH --array=0-2") && o.contains("#SBATCH --time=00:05:00"),
        "{o}"
    );
    assert!(o.contains("run --resume"), "{o}");
    assert!(!out.exists());
    // submit
    let (code, o, e) = saltus(&[
        "sweep",
        s(&c),
        "--out",
        s(&out),
        "--slurm",
        "--time",
        "00:05:00",
        "--mem",
        "200M",
        "--cpus-per-task",
        "1",
    ]);
    assert_eq!(code, 0, "{o}{e}");
    let job = o
        .split("submitted job array ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .unwrap_or_else(|| panic!("no job id in: {o}"))
        .to_string();
    assert!(o.contains("(3 runs)"), "{o}");
    // wait for the array, reading the states from the run directories
    let t = Instant::now();
    loop {
        let (_, o, _) = saltus(&["sweep", "status", s(&out), "--json"]);
        let m: serde_json::Value = serde_json::from_str(&o).unwrap();
        if m["counts"]["done"] == 3 && queue_empty(&job) {
            break;
        }
        assert!(
            t.elapsed() < Duration::from_secs(240),
            "timed out; status: {o}\nlogs: {:?}",
            std::fs::read_dir(out.join("slurm").join("logs")).map(|d| d.count())
        );
        std::thread::sleep(Duration::from_secs(1));
    }
    let (code, o, _) = saltus(&["sweep", "status", s(&out)]);
    assert_eq!(code, 0);
    assert!(
        o.contains("3 runs: 3 done, 0 failed, 0 unstable, 0 running, 0 pending"),
        "{o}"
    );
    // every task logged its run
    let logs: Vec<_> = std::fs::read_dir(out.join("slurm").join("logs"))
        .unwrap()
        .collect();
    assert_eq!(logs.len(), 3);
    // nothing left to submit
    let (code, o, e) = saltus(&["sweep", s(&c), "--out", s(&out), "--slurm"]);
    assert_eq!(code, 0, "{e}");
    assert!(o.contains("nothing to submit"), "{o}");
    let _ = std::fs::remove_dir_all(&dir);
}
