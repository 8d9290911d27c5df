//! `saltus run` and `saltus scene`.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use saltus_coupling::output::{Provenance, write_all, write_snapshot};
use saltus_coupling::{
    Control, CouplingError, DEFAULT_SCENE, ErrorRecord, Phase, Scene, StopReason,
};

/// Arguments of `saltus run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Scene file (RON); without it the embedded default scene (terrestrial aeolian
    /// saltation) runs. See `saltus scene`.
    pub scene: Option<PathBuf>,
    /// Output directory (created; existing outputs are overwritten).
    #[arg(long, default_value = "run-out")]
    pub out: PathBuf,
    /// Continue the run in this directory from its checkpoint (uses its scene.ron).
    #[arg(long, conflicts_with = "scene")]
    pub resume: Option<PathBuf>,
    /// Worker threads (default: 1 below 2500 grains, where one thread is faster, else all
    /// cores). Results are bitwise identical for any count.
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress bar or periodic log lines.
    #[arg(long)]
    pub quiet: bool,
    /// Stop at the first report at or after this simulated time (sqrt(d/g~)), with a
    /// checkpoint and the outputs so far; continue later with `--resume DIR` (for job
    /// schedulers with time limits; the resumed run is bitwise the uninterrupted one).
    #[arg(long)]
    pub until: Option<f64>,
}

/// Prints the default scene with a comment on every field.
pub fn print_scene() -> Result<()> {
    crate::outln!("{}", DEFAULT_SCENE.trim_end());
    Ok(())
}

struct Cli {
    dir: PathBuf,
    bar: Option<ProgressBar>,
    log: bool,
    last_log: Instant,
    last_checkpoint: Instant,
    checkpoint_every: f64,
    snapshots: Vec<(f64, String)>,
    prov: Provenance,
    until: f64,
    last_time: f64,
}

impl Control for Cli {
    fn report(&mut self, rec: &ErrorRecord, phase: Phase, t_end: f64) {
        self.last_time = rec.time;
        let q = if rec.q.1.is_finite() {
            format!("Q = {:.4e} +- {:.1e}", rec.q.0, rec.q.1)
        } else {
            format!("Q now = {:.3e}", rec.q_now)
        };
        let what = match phase {
            Phase::SpinUp => "spin-up",
            Phase::Averaging => "averaging",
            Phase::Done => "done",
        };
        if let Some(b) = &self.bar {
            b.set_length((t_end * 1000.0) as u64);
            b.set_position((rec.time * 1000.0) as u64);
            b.set_message(format!(
                "t = {:.1}/{t_end:.0} sqrt(d/g~), {what}, {q} rho_p d sqrt(g~ d)",
                rec.time
            ));
        } else if self.log && self.last_log.elapsed().as_secs_f64() > 10.0 {
            eprintln!(
                "t = {:.1}/{:.0} sqrt(d/g~), wall {:.0} s, {what}, {q}",
                rec.time, t_end, rec.wall
            );
            self.last_log = Instant::now();
        }
    }
    fn snapshot(
        &mut self,
        index: u64,
        t: f64,
        grains: &saltus_dem_core::Grains,
    ) -> Result<(), CouplingError> {
        let name = write_snapshot(&self.dir, index, grains)?;
        self.snapshots.push((t, name));
        saltus_analysis::vtk::write_pvd(&self.dir.join("grains.pvd"), &self.snapshots)?;
        Ok(())
    }
    fn interrupted(&self) -> bool {
        self.last_time >= self.until
    }
    fn checkpoint_due(&mut self, _wall: f64) -> bool {
        self.last_checkpoint.elapsed().as_secs_f64() >= self.checkpoint_every
    }
    fn checkpoint(
        &mut self,
        bytes: &[u8],
        report: &saltus_coupling::output::RunReport,
    ) -> Result<(), CouplingError> {
        saltus_dem_core::io::write_atomic(&self.dir.join("checkpoint.bin"), bytes)?;
        // outputs so far, so that killing the run loses at most one checkpoint interval
        write_all(&self.dir, report, &StopReason::Running, &self.prov)?;
        write_status(&self.dir, "running", "checkpoint", report.time);
        self.last_checkpoint = Instant::now();
        Ok(())
    }
}

fn provenance() -> Provenance {
    Provenance {
        version: env!("CARGO_PKG_VERSION").into(),
        git: env!("SALTUS_GIT_REV").into(),
        command: std::env::args().collect::<Vec<_>>().join(" "),
    }
}

fn stop_text(stop: &StopReason) -> &'static str {
    match stop {
        StopReason::Unstable(_) => "UNSTABLE",
        StopReason::Duration => "finished",
        StopReason::TargetError => "finished (target error reached)",
        StopReason::WallClock => "stopped at the wall-clock limit",
        StopReason::Interrupted => "stopped (--until)",
        StopReason::Running => "running",
    }
}

/// `status.json` of a run directory (the run-directory contract), written atomically.
fn write_status(dir: &Path, state: &str, reason: &str, sim_time: f64) {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .unwrap_or_else(|_| "unknown".into());
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64());
    let v = serde_json::json!({
        "state": state, "reason": reason,
        "sim_time": if sim_time.is_finite() { serde_json::json!(sim_time) } else { serde_json::Value::Null },
        "updated_unix": now, "pid": std::process::id(), "host": host,
        "saltus_version": env!("CARGO_PKG_VERSION"),
    });
    if let Err(e) = saltus_dem_core::io::write_atomic(
        &dir.join("status.json"),
        serde_json::to_string_pretty(&v)
            .unwrap_or_default()
            .as_bytes(),
    ) {
        eprintln!(
            "warning: writing {}: {e}",
            dir.join("status.json").display()
        );
    }
}

/// The terminal state of a run directory from its status.json (or, lacking it, its
/// summary.json): `Some("finished" | "unstable")` if there is nothing left to do.
fn terminal_state(dir: &Path) -> Option<String> {
    let read = |f: &str, key: &str| -> Option<String> {
        let text = std::fs::read_to_string(dir.join(f)).ok()?;
        let v: serde_json::Value = serde_json::from_str(&text).ok()?;
        v.get(key)?.as_str().map(str::to_string)
    };
    let state = if dir.join("status.json").exists() {
        read("status.json", "state")
    } else {
        read("summary.json", "status")
    }?;
    matches!(state.as_str(), "finished" | "unstable").then_some(state)
}

/// Runs `saltus run`; exits 3 when the run went unstable and 4 when it stopped resumably
/// (--until, wall-clock limit); an error (exit 1) is recorded in status.json.
pub fn run(args: &RunArgs) -> Result<()> {
    if let Some(dir) = &args.resume
        && let Some(state) = terminal_state(dir)
    {
        eprintln!("{}: already {state}; nothing to do", dir.display());
        std::process::exit(if state == "unstable" { 3 } else { 0 });
    }
    let result = run_inner(args);
    if let (Err(e), Some(dir)) = (&result, &args.resume) {
        write_status(dir, "failed", &format!("{e:#}"), f64::NAN);
    }
    result
}

fn run_inner(args: &RunArgs) -> Result<()> {
    let (scene, dir, checkpoint) = match &args.resume {
        Some(dir) => {
            let text = std::fs::read_to_string(dir.join("scene.ron"))
                .with_context(|| format!("reading {}", dir.join("scene.ron").display()))?;
            let scene = Scene::parse(&text)
                .with_context(|| format!("in {}", dir.join("scene.ron").display()))?;
            // no checkpoint yet: start the run from the directory's scene.ron
            let bytes =
                if dir.join("checkpoint.bin").exists() {
                    Some(std::fs::read(dir.join("checkpoint.bin")).with_context(|| {
                        format!("reading {}", dir.join("checkpoint.bin").display())
                    })?)
                } else {
                    None
                };
            (scene, dir.clone(), bytes)
        }
        None => {
            let scene = match &args.scene {
                Some(p) => {
                    let text = std::fs::read_to_string(p)
                        .with_context(|| format!("reading {}", p.display()))?;
                    Scene::parse(&text).with_context(|| format!("in {}", p.display()))?
                }
                None => Scene::default_scene(),
            };
            (scene, args.out.clone(), None)
        }
    };
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let prov = provenance();
    let base = args
        .scene
        .as_ref()
        .and_then(|p| p.parent().map(Path::to_path_buf))
        .or_else(|| args.resume.clone())
        .unwrap_or_else(|| PathBuf::from("."));
    let quiet = args.quiet;
    let mut sim = match &checkpoint {
        Some(bytes) => {
            if !quiet {
                eprintln!(
                    "resuming {} from {}",
                    scene.name,
                    dir.join("checkpoint.bin").display()
                );
            }
            saltus_coupling::resume(scene.clone(), bytes, args.threads)?
        }
        None => {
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
            if args.resume.is_none() {
                saltus_dem_core::io::write_atomic(
                    &dir.join("scene.ron"),
                    format!("{header}{}\n", scene.to_ron()).as_bytes(),
                )?;
            }
            write_status(&dir, "running", "started", 0.0);
            if !quiet {
                eprintln!(
                    "preparing the bed ({} d x {} layers) ...",
                    scene.domain.length, scene.domain.bed_layers
                );
            }
            let mut last = Instant::now();
            saltus_coupling::build(scene.clone(), &base, args.threads, |t, ke| {
                if !quiet && last.elapsed().as_secs_f64() > 5.0 {
                    eprintln!(
                        "  settling: t = {t:.0} sqrt(d/g~), kinetic energy per grain {ke:.2e}"
                    );
                    last = Instant::now();
                }
            })?
        }
    };
    let tty = std::io::stderr().is_terminal() && !quiet;
    let t_end = scene.time.spin_up + scene.time.duration;
    let bar = tty.then(|| {
        let b = ProgressBar::new((t_end * 1000.0) as u64);
        b.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:30}] ETA {eta} {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        b
    });
    let mut ctl = Cli {
        dir: dir.clone(),
        bar,
        log: !quiet,
        last_log: Instant::now(),
        last_checkpoint: Instant::now(),
        checkpoint_every: scene.outputs.checkpoint_every,
        snapshots: resumed_snapshots(&dir, checkpoint.is_some(), &*sim),
        prov: prov.clone(),
        until: args.until.unwrap_or(f64::INFINITY),
        last_time: f64::NEG_INFINITY,
    };
    if let Some(u) = args.until
        && !u.is_finite()
    {
        bail!("--until {u}: must be a finite simulated time in sqrt(d/g~)");
    }
    if !quiet {
        eprintln!(
            "running {} for {} sqrt(d/g~) (spin-up {}), outputs in {}",
            scene.name,
            t_end,
            scene.time.spin_up,
            dir.display()
        );
    }
    let stop = sim.run(&mut ctl);
    if let Some(b) = &ctl.bar {
        b.finish_and_clear();
    }
    let report = sim.report();
    // the final checkpoint lets a finished run be extended or inspected
    saltus_dem_core::io::write_atomic(&dir.join("checkpoint.bin"), &sim.checkpoint_bytes())?;
    write_all(&dir, &report, &stop, &prov)?;
    let (state, code) = match &stop {
        StopReason::Unstable(_) => ("unstable", 3),
        StopReason::Interrupted | StopReason::WallClock => ("interrupted", 4),
        _ => ("finished", 0),
    };
    write_status(&dir, state, stop_text(&stop), report.time);
    let last = &report.last;
    if let Some(q) = &report.quantities {
        crate::outln!(
            "saltus run: {} after {:.1} sqrt(d/g~) ({:.0} s wall, {} samples)",
            stop_text(&stop),
            report.time,
            report.wall,
            last.samples
        );
        let plus = saltus_units::internal::PlusConversion::new(&report.resolved.control);
        crate::outln!(
            "  Q = {:.4e} +- {:.1e} rho_p d sqrt(g~ d)   (Q+ = {:.4e} +- {:.1e})",
            q.q,
            last.q.1,
            plus.mass_flux(q.q),
            plus.mass_flux(last.q.1)
        );
        if let Some(line) = error_history(&report.records) {
            crate::outln!("{line}");
        }
        crate::outln!(
            "  tau_g(0) = {:.4e} rho_p g~ d (tau = {:.4e}), M0 = {:.4e} rho_p d, hop height {:.3} d -> {}",
            q.tau_g0,
            report.resolved.tau(),
            q.m0,
            q.hop_height,
            saltus_analysis::stats::regime(q.hop_height)
        );
        if let Some((dev, z)) = report.balance {
            crate::outln!(
                "  momentum balance: max |tau_f + tau_g - tau|/tau = {:.2e} (at z = {:.2} d)",
                dev,
                z
            );
        }
        if let Some((res, _)) = report.residual {
            crate::outln!(
                "    of which not the fluid's own acceleration over the window: {res:.2e}"
            );
        }
    } else {
        crate::outln!(
            "saltus run: {} before averaging started ({:.1} sqrt(d/g~))",
            stop_text(&stop),
            report.time
        );
    }
    crate::outln!("  outputs in {}", dir.display());
    if stop == StopReason::Interrupted || stop == StopReason::WallClock {
        crate::outln!("  continue with: saltus run --resume {}", dir.display());
    }
    if let StopReason::Unstable(what) = stop {
        eprintln!(
            "error: the run went unstable: {what}; outputs up to that point are in {}",
            dir.display()
        );
    }
    if code != 0 {
        std::process::exit(code);
    }
    Ok(())
}

/// The snapshot series a resumed run continues: the entries of its `grains.pvd` taken up
/// to the checkpoint (a snapshot due at the checkpoint's time is taken before the
/// checkpoint is written; later ones are written again, under the same names).
fn resumed_snapshots(
    dir: &Path,
    resumed: bool,
    sim: &dyn saltus_coupling::Runnable,
) -> Vec<(f64, String)> {
    let pvd = dir.join("grains.pvd");
    if !resumed || !pvd.exists() {
        return Vec::new();
    }
    let t = sim.report().time;
    match saltus_analysis::vtk::read_pvd(&pvd) {
        Ok(entries) => entries.into_iter().filter(|(s, _)| *s <= t).collect(),
        Err(e) => {
            eprintln!("warning: {e}; the snapshot series restarts at the checkpoint");
            Vec::new()
        }
    }
}

/// How the relative error of Q fell with run time: the records nearest to a quarter, half
/// and all of the averaging window (None before there are errors to show).
fn error_history(records: &[saltus_coupling::ErrorRecord]) -> Option<String> {
    let with_err: Vec<_> = records
        .iter()
        .filter(|r| r.q.0 != 0.0 && r.q.1.is_finite() && r.samples > 1)
        .collect();
    let total = with_err.last()?.averaged;
    let mut parts = Vec::new();
    let mut rel = Vec::new();
    let mut last_index = usize::MAX;
    for frac in [0.25, 0.5, 1.0] {
        let k = with_err
            .iter()
            .enumerate()
            .min_by(|a, b| {
                let da = (a.1.averaged - frac * total).abs();
                let db = (b.1.averaged - frac * total).abs();
                da.total_cmp(&db)
            })
            .map(|(k, _)| k)?;
        if k == last_index {
            continue;
        }
        last_index = k;
        let r = with_err[k];
        rel.push(r.q.1 / r.q.0.abs());
        parts.push(format!(
            "{:.1} % after {:.0} sqrt(d/g~) ({:.0} s wall)",
            100.0 * r.q.1 / r.q.0.abs(),
            r.averaged,
            r.wall
        ));
    }
    // With independent batches the error falls as 1/sqrt(t), by 0.71 from half the window
    // to all of it; if it did not fall, the correlation time is comparable to the window.
    let warn = match rel.as_slice() {
        [.., half, full] if full > &(0.9 * half) => {
            "\n  warning: the error of Q did not fall over the second half of the window: \
             correlations as long as the window, treat the error as a lower bound and run longer"
        }
        _ => "",
    };
    Some(format!(
        "  error of Q against averaging time: {} (error_vs_time.csv){warn}",
        parts.join(", ")
    ))
}
