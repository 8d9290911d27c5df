//! `saltus run` and `saltus scene`.
//!
//! A run directory holds one run: `scene.ron`, the outputs, `checkpoint.bin` (or, while the
//! bed is being prepared, `bed_checkpoint.bin`) and `status.json`, the contract with job
//! schedulers and campaigns (see README "Run directories"): written when the run starts, at
//! every checkpoint and at the end, with the state `running`, `finished`, `unstable`,
//! `interrupted` or `failed`. Exit codes: 0 finished, 1 failed, 2 bad command line,
//! 3 unstable, 4 interrupted (resumable: wall-clock limit, `--until`, SIGINT, SIGTERM).

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::json;

use saltus_coupling::output::{Provenance, RunReport, write_all, write_snapshot};
use saltus_coupling::{
    BuildControl, BuildOptions, Built, Control, CouplingError, DEFAULT_SCENE, ErrorRecord, Phase,
    Scene, StopReason,
};

/// Exit code of a finished run.
pub const EXIT_FINISHED: i32 = 0;
/// Exit code of a failed run (an error: bad scene, I/O, ...).
pub const EXIT_FAILED: i32 = 1;
/// Exit code of a bad command line (clap's usage errors).
pub const EXIT_USAGE: i32 = 2;
/// Exit code of a run stopped by a numerical instability.
pub const EXIT_UNSTABLE: i32 = 3;
/// Exit code of a run stopped resumably (wall clock, `--until`, SIGINT, SIGTERM).
pub const EXIT_INTERRUPTED: i32 = 4;

/// Files whose presence means a directory already holds a run.
const RUN_MARKERS: [&str; 5] = [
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

/// Arguments of `saltus run`.
#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
pub struct RunArgs {
    /// Scene file (RON); without it the embedded default scene (terrestrial aeolian
    /// saltation) runs. See `saltus scene`.
    pub scene: Option<PathBuf>,
    /// Output directory (created; default run-out). A directory that already holds a run
    /// is refused: continue that run with `--resume DIR`, or add `--force`.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// With --out: delete the outputs of the run already in the directory, then start anew.
    #[arg(long)]
    pub force: bool,
    /// Continue the run in this directory: from its checkpoint, else (only scene.ron, maybe
    /// a bed-preparation checkpoint) from its scene.ron; nothing to do if it finished.
    #[arg(long, conflicts_with_all = ["scene", "out", "force"])]
    pub resume: Option<PathBuf>,
    /// Worker threads (default: all cores from 513 grains, i.e. two grain chunks of 512;
    /// 1 below, where a step has one chunk). Results are bitwise identical for any count.
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress bar or periodic log lines.
    #[arg(long)]
    pub quiet: bool,
    /// Stop at the first report at or after this simulated time (sqrt(d/g~)), with a
    /// checkpoint and the outputs so far (exit code 4); continue later with `--resume DIR`
    /// (for job schedulers with time limits; the resumed run is bitwise the uninterrupted one).
    #[arg(long)]
    pub until: Option<f64>,
}

/// Prints the default scene with a comment on every field.
pub fn print_scene() -> Result<()> {
    crate::outln!("{}", DEFAULT_SCENE.trim_end());
    Ok(())
}

/// SIGINT and SIGTERM set these flags; the run stops at its next check, writes a checkpoint,
/// its outputs and status.json (interrupted) and exits 4. A second signal of the same kind
/// ends the process at once (130 / 143), leaving the last checkpoint.
#[derive(Debug, Clone, Default)]
struct Signals {
    int: Arc<AtomicBool>,
    term: Arc<AtomicBool>,
}

impl Signals {
    fn install() -> Result<Self> {
        let s = Signals::default();
        #[cfg(unix)]
        {
            use signal_hook::consts::{SIGINT, SIGTERM};
            use signal_hook::flag;
            for (sig, f, code) in [(SIGINT, &s.int, 130), (SIGTERM, &s.term, 143)] {
                // the order matters: the shutdown is armed only once the flag is already set
                flag::register_conditional_shutdown(sig, code, Arc::clone(f))
                    .context("installing the signal handler")?;
                flag::register(sig, Arc::clone(f)).context("installing the signal handler")?;
            }
        }
        Ok(s)
    }
    fn received(&self) -> Option<&'static str> {
        if self.int.load(Ordering::Relaxed) {
            Some("SIGINT")
        } else if self.term.load(Ordering::Relaxed) {
            Some("SIGTERM")
        } else {
            None
        }
    }
}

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
struct Status {
    path: PathBuf,
    host: String,
}

impl Status {
    fn new(dir: &Path) -> Self {
        Status {
            path: dir.join("status.json"),
            host: hostname(),
        }
    }
    fn write(&self, state: &str, reason: &str, sim_time: f64) -> Result<()> {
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
        saltus_units::fs::write_atomic(&self.path, format!("{v:#}\n").as_bytes())?;
        Ok(())
    }
}

/// The state a run directory records: status.json's, else summary.json's "status".
fn recorded_state(dir: &Path) -> Option<(String, serde_json::Value)> {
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
fn check_not_running(dir: &Path, status: &serde_json::Value, scene: &Scene) -> Result<()> {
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

fn read_scene(path: &Path) -> Result<Scene> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    Scene::parse(&text).with_context(|| format!("in {}", path.display()))
}

/// What this invocation does.
enum Plan {
    /// A new run in `dir` (scene.ron written with provenance).
    Fresh { scene: Scene, base: PathBuf },
    /// Continue from `dir/checkpoint.bin`.
    Resume { scene: Scene, checkpoint: Vec<u8> },
    /// Start from `dir/scene.ron` (left as it is), continuing a bed preparation if
    /// `dir/bed_checkpoint.bin` exists.
    FromSceneFile {
        scene: Scene,
        bed_checkpoint: Option<Vec<u8>>,
    },
}

/// Deletes the outputs of the run in `dir` (only the files `saltus run` writes).
fn clear_run(dir: &Path) -> Result<()> {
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

/// Runs `saltus run`; returns the exit code (errors: 1, printed by the caller).
pub fn run(args: &RunArgs) -> Result<i32> {
    let started = Instant::now();
    if let Some(u) = args.until
        && u.is_nan()
    {
        bail!("--until {u}: must be a simulated time in sqrt(d/g~)");
    }
    let (dir, plan) = match &args.resume {
        Some(dir) => {
            if !dir.is_dir() {
                bail!(
                    "--resume {}: not a directory (a run directory holds scene.ron and the outputs of saltus run)",
                    dir.display()
                );
            }
            let recorded = recorded_state(dir);
            if let Some((state, _)) = &recorded
                && (state == "finished" || state == "unstable")
            {
                eprintln!("{}: already {state}; nothing to do", dir.display());
                return Ok(if state == "finished" {
                    EXIT_FINISHED
                } else {
                    EXIT_UNSTABLE
                });
            }
            let scene_path = dir.join("scene.ron");
            if !scene_path.exists() {
                bail!(
                    "{}: no such file; --resume needs a run directory with its scene.ron",
                    scene_path.display()
                );
            }
            let scene = read_scene(&scene_path)?;
            if let Some((state, v)) = &recorded
                && state == "running"
            {
                check_not_running(dir, v, &scene)?;
            }
            let ck = dir.join("checkpoint.bin");
            let plan = if ck.exists() {
                let checkpoint =
                    std::fs::read(&ck).with_context(|| format!("reading {}", ck.display()))?;
                Plan::Resume { scene, checkpoint }
            } else {
                let bp = dir.join("bed_checkpoint.bin");
                let bed_checkpoint = if bp.exists() {
                    Some(std::fs::read(&bp).with_context(|| format!("reading {}", bp.display()))?)
                } else {
                    None
                };
                Plan::FromSceneFile {
                    scene,
                    bed_checkpoint,
                }
            };
            (dir.clone(), plan)
        }
        None => {
            let scene = match &args.scene {
                Some(p) => read_scene(p)?,
                None => Scene::default_scene(),
            };
            let dir = args.out.clone().unwrap_or_else(|| PathBuf::from("run-out"));
            let present: Vec<&str> = RUN_MARKERS
                .into_iter()
                .filter(|m| dir.join(m).exists())
                .collect();
            if !present.is_empty() {
                if !args.force {
                    bail!(
                        "{} already holds a run ({}): continue it with `saltus run --resume {}`, or add --force to delete its outputs and start a new run there",
                        dir.display(),
                        present.join(", "),
                        dir.display()
                    );
                }
                if let Some((state, v)) = recorded_state(&dir)
                    && state == "running"
                {
                    check_not_running(&dir, &v, &scene)?;
                }
                clear_run(&dir)?;
            }
            let base = args
                .scene
                .as_ref()
                .and_then(|p| p.parent().map(Path::to_path_buf))
                .unwrap_or_else(|| PathBuf::from("."));
            (dir, Plan::Fresh { scene, base })
        }
    };
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    saltus_units::fs::remove_stale_temporaries(&dir);
    saltus_units::fs::remove_stale_temporaries(&dir.join("snapshots"));
    let status = Status::new(&dir);
    let signals = Signals::install()?;
    match execute(args, &dir, plan, started, &status, &signals) {
        Ok(code) => Ok(code),
        Err(e) => {
            // record the failure; the error itself is printed by the caller
            let _ = status.write("failed", &format!("{e:#}"), f64::NAN);
            Err(e)
        }
    }
}

/// Bed preparation: progress, checkpoints (bed_checkpoint.bin), status, signals.
struct Preparing<'a> {
    dir: &'a Path,
    status: &'a Status,
    signals: &'a Signals,
    quiet: bool,
    last_log: Instant,
    last_checkpoint: Instant,
    checkpoint_every: f64,
}

impl BuildControl for Preparing<'_> {
    fn progress(&mut self, t: f64, ke: f64) {
        if !self.quiet && self.last_log.elapsed().as_secs_f64() > 5.0 {
            eprintln!("  settling: t = {t:.0} sqrt(d/g~), kinetic energy per grain {ke:.2e}");
            self.last_log = Instant::now();
        }
    }
    fn checkpoint_due(&mut self) -> bool {
        self.last_checkpoint.elapsed().as_secs_f64() >= self.checkpoint_every
    }
    fn checkpoint(&mut self, bytes: &[u8], t: f64) -> Result<(), CouplingError> {
        write_bytes(&self.dir.join("bed_checkpoint.bin"), bytes)?;
        let reason = format!("preparing the bed (settling t = {t:.2} sqrt(d/g~))");
        self.status
            .write("running", &reason, 0.0)
            .map_err(|e| CouplingError::Io {
                path: self.status.path.display().to_string(),
                reason: e.to_string(),
            })?;
        self.last_checkpoint = Instant::now();
        Ok(())
    }
    fn interrupted(&self) -> bool {
        self.signals.received().is_some()
    }
}

fn write_bytes(path: &Path, bytes: &[u8]) -> Result<(), CouplingError> {
    saltus_units::fs::write_atomic(path, bytes).map_err(|e| CouplingError::Io {
        path: e.path.display().to_string(),
        reason: e.reason,
    })
}

fn execute(
    args: &RunArgs,
    dir: &Path,
    plan: Plan,
    started: Instant,
    status: &Status,
    signals: &Signals,
) -> Result<i32> {
    let prov = provenance();
    let quiet = args.quiet;
    let resumed_from_checkpoint = matches!(plan, Plan::Resume { .. });
    let (scene, built) = match plan {
        Plan::Resume { scene, checkpoint } => {
            status.write("running", "resuming from checkpoint.bin", f64::NAN)?;
            if !quiet {
                eprintln!(
                    "resuming {} from {}",
                    scene.name,
                    dir.join("checkpoint.bin").display()
                );
            }
            let mut sim = saltus_coupling::resume(scene.clone(), &checkpoint, args.threads)
                .with_context(|| {
                    format!("resuming from {}", dir.join("checkpoint.bin").display())
                })?;
            sim.set_wall_start(started);
            (scene, Built::Ready(sim))
        }
        Plan::Fresh { scene, base } => {
            write_scene_file(dir, &scene, &prov)?;
            let built = prepare(args, dir, &scene, &base, None, started, status, signals)?;
            (scene, built)
        }
        Plan::FromSceneFile {
            scene,
            bed_checkpoint,
        } => {
            let built = prepare(
                args,
                dir,
                &scene,
                dir,
                bed_checkpoint.as_deref(),
                started,
                status,
                signals,
            )?;
            (scene, built)
        }
    };
    let mut sim = match built {
        Built::Ready(sim) => sim,
        Built::Stopped {
            reason,
            checkpoint,
            time,
        } => {
            write_bytes(&dir.join("bed_checkpoint.bin"), &checkpoint)?;
            let why = interruption(&reason, signals, &scene);
            status.write(
                "interrupted",
                &format!("{why} during bed preparation (settling t = {time:.2} sqrt(d/g~))"),
                0.0,
            )?;
            crate::outln!(
                "saltus run: {why} during bed preparation (settling t = {time:.1} sqrt(d/g~)); nothing to report yet"
            );
            crate::outln!("  continue with: saltus run --resume {}", dir.display());
            return Ok(EXIT_INTERRUPTED);
        }
    };
    if !resumed_from_checkpoint {
        // the run's own first checkpoint supersedes the bed-preparation one
        write_bytes(&dir.join("checkpoint.bin"), &sim.checkpoint_bytes())?;
        let bp = dir.join("bed_checkpoint.bin");
        if bp.exists() {
            std::fs::remove_file(&bp).with_context(|| format!("removing {}", bp.display()))?;
            saltus_units::fs::sync_dir(dir);
        }
    }
    let t_start = sim.report().time;
    status.write("running", "running", t_start)?;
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
        dir: dir.to_path_buf(),
        bar,
        log: !quiet,
        last_log: Instant::now(),
        last_checkpoint: Instant::now(),
        checkpoint_every: scene.outputs.checkpoint_every,
        snapshots: resumed_snapshots(dir, resumed_from_checkpoint, &*sim),
        prov: prov.clone(),
        until: args.until.unwrap_or(f64::INFINITY),
        last_time: f64::NEG_INFINITY,
        status,
        signals,
    };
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
    write_bytes(&dir.join("checkpoint.bin"), &sim.checkpoint_bytes())?;
    for note in write_all(dir, &report, &stop, &prov)? {
        eprintln!("note: {note}");
    }
    print_summary(&report, &stop, dir);
    let (state, reason, code) = match &stop {
        StopReason::Duration => ("finished", "duration reached".to_string(), EXIT_FINISHED),
        StopReason::TargetError => (
            "finished",
            "target error of Q reached".to_string(),
            EXIT_FINISHED,
        ),
        StopReason::Unstable(what) => ("unstable", what.clone(), EXIT_UNSTABLE),
        StopReason::WallClock | StopReason::Interrupted => (
            "interrupted",
            interruption(&stop, signals, &scene),
            EXIT_INTERRUPTED,
        ),
        StopReason::Running => ("running", "running".to_string(), EXIT_FAILED),
    };
    status.write(state, &reason, report.time)?;
    if let StopReason::Unstable(what) = &stop {
        eprintln!(
            "error: the run went unstable: {what}; outputs up to that point are in {}",
            dir.display()
        );
    }
    Ok(code)
}

/// Why a run stopped resumably.
fn interruption(stop: &StopReason, signals: &Signals, scene: &Scene) -> String {
    match (stop, signals.received()) {
        (StopReason::WallClock, _) => format!(
            "wall-clock limit time.max_wall_seconds = {} s reached",
            scene.time.max_wall_seconds.unwrap_or(f64::NAN)
        ),
        (_, Some(sig)) => format!("{sig} received"),
        _ => "--until reached".to_string(),
    }
}

/// Builds the run (bed preparation stoppable and checkpointed).
#[allow(clippy::too_many_arguments)]
fn prepare(
    args: &RunArgs,
    dir: &Path,
    scene: &Scene,
    base: &Path,
    bed_checkpoint: Option<&[u8]>,
    started: Instant,
    status: &Status,
    signals: &Signals,
) -> Result<Built> {
    let quiet = args.quiet;
    let what = if bed_checkpoint.is_some() {
        "continuing the bed preparation from bed_checkpoint.bin"
    } else {
        "preparing the bed"
    };
    status.write("running", what, 0.0)?;
    if !quiet && scene.domain.bed == saltus_coupling::BedSource::Prepare {
        eprintln!(
            "{what} ({} d x {} layers) ...",
            scene.domain.length, scene.domain.bed_layers
        );
    }
    let mut ctl = Preparing {
        dir,
        status,
        signals,
        quiet,
        last_log: Instant::now(),
        last_checkpoint: Instant::now(),
        checkpoint_every: scene.outputs.checkpoint_every,
    };
    let opts = BuildOptions {
        base,
        threads: args.threads,
        started,
        bed_checkpoint,
    };
    let built =
        saltus_coupling::build_resumable(scene.clone(), opts, &mut ctl).with_context(|| {
            match bed_checkpoint {
                Some(_) => format!(
                    "continuing the bed preparation from {}",
                    dir.join("bed_checkpoint.bin").display()
                ),
                None => "building the run".to_string(),
            }
        })?;
    Ok(built)
}

/// scene.ron of a new run: the resolved scene with its provenance.
fn write_scene_file(dir: &Path, scene: &Scene, prov: &Provenance) -> Result<()> {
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

struct Cli<'a> {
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
    status: &'a Status,
    signals: &'a Signals,
}

impl Control for Cli<'_> {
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
        self.last_time >= self.until || self.signals.received().is_some()
    }
    fn checkpoint_due(&mut self, _wall: f64) -> bool {
        self.last_checkpoint.elapsed().as_secs_f64() >= self.checkpoint_every
    }
    fn checkpoint(&mut self, bytes: &[u8], report: &RunReport) -> Result<(), CouplingError> {
        write_bytes(&self.dir.join("checkpoint.bin"), bytes)?;
        // outputs so far, so that killing the run loses at most one checkpoint interval
        write_all(&self.dir, report, &StopReason::Running, &self.prov)?;
        self.status
            .write("running", "running", report.time)
            .map_err(|e| CouplingError::Io {
                path: self.status.path.display().to_string(),
                reason: e.to_string(),
            })?;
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
        StopReason::Interrupted => "stopped (--until or a signal)",
        StopReason::Running => "running",
    }
}

fn print_summary(report: &RunReport, stop: &StopReason, dir: &Path) {
    let last = &report.last;
    if let Some(q) = &report.quantities {
        crate::outln!(
            "saltus run: {} after {:.1} sqrt(d/g~) ({:.0} s wall, {} samples)",
            stop_text(stop),
            report.time,
            report.wall,
            last.samples
        );
        let plus = saltus_units::internal::PlusConversion::new(&report.resolved.control);
        let pm = |e: f64| {
            if e.is_finite() {
                format!("{e:.1e}")
            } else {
                "n/a".to_string()
            }
        };
        let err = report.stationarity.as_ref().map_or(last.q.1, |st| st.q.1);
        crate::outln!(
            "  Q = {:.4e} +- {} rho_p d sqrt(g~ d)   (Q+ = {:.4e} +- {})",
            q.q,
            pm(err),
            plus.mass_flux(q.q),
            pm(plus.mass_flux(err))
        );
        if let Some(st) = &report.stationarity {
            crate::outln!(
                "  stationary from t = {:.1} sqrt(d/g~) (averages from the block at {:.1}: {} samples, {:.0} effectively independent){}",
                st.t_detected,
                st.t_kept,
                st.samples_kept,
                st.detection.n_eff,
                if st.detection.stationary {
                    String::new()
                } else {
                    format!(
                        "\n  warning: NOT stationary: {}",
                        st.detection.reason.as_deref().unwrap_or("")
                    )
                }
            );
        }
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
                "    solver residual (the fluid's own momentum change added back; checks the solver, not the physics): {res:.2e}"
            );
        }
        let c = &report.contact;
        crate::outln!(
            "  contacts: largest overlap {:.2e} d, impacts {} (peak overlap p99 {}), grains in flight {:.1}, intermittency {:.2}, mean hop {:.0} d (L = {:.0} d), top hits {}",
            c.run_max_overlap,
            c.impacts,
            c.impact_peak_quantile(0.99)
                .map_or("n/a".into(), |p| format!("{p:.2e} d")),
            report.flight.mean_in_flight,
            report.flight.intermittency,
            report.flight.mean_hop_length,
            report.scene.domain.length,
            c.top_hits
        );
        for w in &report.warnings {
            crate::outln!("  warning: {w}");
        }
        if last.samples < 2 {
            crate::outln!(
                "  note: {} statistics sample(s): no error estimate (time.sample_every = {}, averaging window {:.3} sqrt(d/g~))",
                last.samples,
                report.scene.time.sample_every,
                (report.time - report.t_average).max(0.0)
            );
        }
    } else {
        crate::outln!(
            "saltus run: {} before averaging started ({:.1} sqrt(d/g~))",
            stop_text(stop),
            report.time
        );
    }
    crate::outln!("  outputs in {}", dir.display());
    if *stop == StopReason::Interrupted || *stop == StopReason::WallClock {
        crate::outln!("  continue with: saltus run --resume {}", dir.display());
    }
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
