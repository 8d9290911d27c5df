//! The run-directory contract: which files mark a run and which it writes, `status.json`
//! (the state schedulers and campaigns read), the provenance header of `scene.ron`, and the
//! snapshot series a resumed run continues.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde_json::json;

use saltus_coupling::output::Provenance;
use saltus_coupling::{CouplingError, Scene};

/// Files whose presence means a directory already holds a run.
pub(super) const RUN_MARKERS: [&str; 5] = [
    "summary.json",
    "checkpoint.bin",
    "bed_checkpoint.bin",
    "status.json",
    "snapshots",
];

/// Everything `saltus run` writes into a run directory (what `--force` deletes).
const RUN_OUTPUTS: [&str; 13] = [
    "scene.ron",
    "summary.json",
    "status.json",
    "checkpoint.bin",
    "bed_checkpoint.bin",
    "timeseries.csv",
    "error_vs_time.csv",
    "profiles.csv",
    "fluid.csv",
    "profiles.png",
    "q_error.png",
    "grains.pvd",
    "snapshots",
];

fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

fn hostname() -> String {
    let read = |p: &str| {
        std::fs::read_to_string(p)
            .ok()
            .map(|s| s.trim().to_string())
    };
    read("/proc/sys/kernel/hostname")
        .or_else(|| read("/etc/hostname"))
        .or_else(|| std::env::var("HOSTNAME").ok())
        .or_else(|| std::env::var("COMPUTERNAME").ok())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "unknown".into())
}

/// `status.json` of a run directory.
pub(super) struct Status {
    path: PathBuf,
    host: String,
}

impl Status {
    pub(super) fn new(dir: &Path) -> Self {
        Status {
            path: dir.join("status.json"),
            host: hostname(),
        }
    }
    pub(super) fn write(
        &self,
        state: &str,
        reason: &str,
        sim_time: f64,
    ) -> Result<(), CouplingError> {
        let v = json!({
            "state": state,
            "reason": reason,
            "sim_time": if sim_time.is_finite() { sim_time } else { 0.0 },
            "sim_time_unit": "sqrt(d/g~)",
            "updated_unix": unix_now(),
            "pid": std::process::id(),
            "host": self.host,
            "saltus_version": env!("CARGO_PKG_VERSION"),
        });
        write_bytes(&self.path, format!("{v:#}\n").as_bytes())
    }
}

/// The state a run directory records: status.json's, else summary.json's "status".
pub(super) fn recorded_state(dir: &Path) -> Option<(String, serde_json::Value)> {
    let read = |name: &str| -> Option<serde_json::Value> {
        serde_json::from_str(&std::fs::read_to_string(dir.join(name)).ok()?).ok()
    };
    if let Some(v) = read("status.json")
        && let Some(s) = v["state"].as_str()
    {
        return Some((s.to_string(), v.clone()));
    }
    let v = read("summary.json")?;
    Some((v["status"].as_str()?.to_string(), v))
}

/// Refuses to work on a run that another live process on this machine is working on.
pub(super) fn check_not_running(
    dir: &Path,
    status: &serde_json::Value,
    scene: &Scene,
) -> Result<()> {
    let pid = status["pid"].as_u64().unwrap_or(0);
    let same_host = status["host"].as_str() == Some(hostname().as_str());
    let age = unix_now() - status["updated_unix"].as_f64().unwrap_or(0.0);
    let fresh = age < 3.0 * scene.outputs.checkpoint_every + 60.0;
    let alive = Path::new(&format!("/proc/{pid}")).exists();
    if same_host && fresh && alive && pid != u64::from(std::process::id()) {
        bail!(
            "{}: a saltus process (pid {pid}) is running this run (status.json updated {age:.0} s ago); stop it before resuming",
            dir.display()
        );
    }
    Ok(())
}

/// Deletes the outputs of the run in `dir` (only the files `saltus run` writes).
pub(super) fn clear_run(dir: &Path) -> Result<()> {
    for name in RUN_OUTPUTS {
        let p = dir.join(name);
        if name == "snapshots" {
            if p.is_dir() {
                for e in std::fs::read_dir(&p)
                    .with_context(|| format!("reading {}", p.display()))?
                    .flatten()
                {
                    let n = e.file_name().to_string_lossy().into_owned();
                    if n.starts_with("grains_") && n.ends_with(".vtp")
                        || n.starts_with(saltus_units::fs::TEMP_PREFIX)
                    {
                        std::fs::remove_file(e.path())
                            .with_context(|| format!("removing {}", e.path().display()))?;
                    }
                }
                // left in place if it holds files of the user's
                let _ = std::fs::remove_dir(&p);
            }
        } else if p.is_file() {
            std::fs::remove_file(&p).with_context(|| format!("removing {}", p.display()))?;
        }
    }
    saltus_units::fs::remove_stale_temporaries(dir);
    saltus_units::fs::sync_dir(dir);
    Ok(())
}

pub(super) fn write_bytes(path: &Path, bytes: &[u8]) -> Result<(), CouplingError> {
    saltus_units::fs::write_atomic(path, bytes).map_err(|e| CouplingError::Io {
        path: e.path.display().to_string(),
        reason: e.reason,
    })
}

/// scene.ron of a new run: the resolved scene with its provenance.
pub(super) fn write_scene_file(dir: &Path, scene: &Scene, prov: &Provenance) -> Result<()> {
    let res = scene.resolve()?;
    let kn = res
        .control
        .kn
        .map_or("none (continuum)".to_string(), |k| format!("{k:.4e}"));
    let header = format!(
        "// saltus {} (git {}), resolved scene of: {}\n// seed {}; resume with: saltus run --resume {}\n// condition in internal units (d = g~ = rho_p = 1): s = {:.6e}, Ga = {:.6e}, Theta = {:.6e}, Kn = {kn},\n//   u* = {:.6e} sqrt(g~ d), nu = {:.6e} sqrt(g~ d^3), rho_f = {:.6e} rho_p\n",
        prov.version,
        prov.git,
        prov.command,
        scene.seed,
        dir.display(),
        res.control.s,
        res.control.ga,
        res.theta,
        res.ustar(),
        res.nu(),
        res.rho_f()
    );
    saltus_units::fs::write_atomic(
        &dir.join("scene.ron"),
        format!("{header}{}\n", scene.to_ron()).as_bytes(),
    )?;
    Ok(())
}

/// Rewrites `dir/scene.ron` with `scene` (its duration changed from `old`, by `--duration`):
/// the comment lines above the scene are kept, a line recording the change is added below
/// them.
pub(super) fn rewrite_scene_duration(
    dir: &Path,
    scene: &Scene,
    old: f64,
    prov: &Provenance,
) -> Result<()> {
    let path = dir.join("scene.ron");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let mut header: String = text
        .lines()
        .take_while(|l| l.trim_start().starts_with("//") || l.trim().is_empty())
        .filter(|l| !l.trim().is_empty())
        .map(|l| format!("{l}\n"))
        .collect();
    header.push_str(&format!(
        "// time.duration {old} -> {} sqrt(d/g~) by saltus {} (git {}): {}\n",
        scene.time.duration, prov.version, prov.git, prov.command
    ));
    saltus_units::fs::write_atomic(&path, format!("{header}{}\n", scene.to_ron()).as_bytes())?;
    Ok(())
}

/// The snapshot series a resumed run continues: the entries of its `grains.pvd` taken up
/// to the checkpoint (a snapshot due at the checkpoint's time is taken before the
/// checkpoint is written; later ones are written again, under the same names).
pub(super) fn resumed_snapshots(
    dir: &Path,
    resumed: bool,
    sim: &dyn saltus_coupling::Runnable,
) -> Vec<(f64, String)> {
    let pvd = dir.join("grains.pvd");
    if !resumed || !pvd.exists() {
        return Vec::new();
    }
    let t = sim.report().time;
    let kept: Vec<(f64, String)> = match saltus_analysis::vtk::read_pvd(&pvd) {
        Ok(entries) => entries.into_iter().filter(|(s, _)| *s <= t).collect(),
        Err(e) => {
            eprintln!("warning: {e}; the snapshot series restarts at the checkpoint");
            Vec::new()
        }
    };
    // snapshots a killed run took after its checkpoint are taken again (same names); any
    // others are stale
    if let Ok(entries) = std::fs::read_dir(dir.join("snapshots")) {
        for e in entries.flatten() {
            let name = format!("snapshots/{}", e.file_name().to_string_lossy());
            if name.ends_with(".vtp") && !kept.iter().any(|(_, k)| *k == name) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
    kept
}
