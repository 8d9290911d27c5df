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

use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use saltus_coupling::output::{Provenance, RunReport, write_all, write_snapshot};
use saltus_coupling::{
    BuildControl, BuildOptions, Built, Control, CouplingError, DEFAULT_SCENE, ErrorRecord, Phase,
    Scene, StopReason,
};

mod dir;
mod summary;

use dir::{
    RUN_MARKERS, Status, check_not_running, clear_run, recorded_state, resumed_snapshots,
    rewrite_scene_duration, write_bytes, write_scene_file,
};
use summary::print_summary;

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
    /// a bed-preparation checkpoint) from its scene.ron; nothing to do if it finished
    /// (unless --duration extends it). An extension stopped before its first checkpoint
    /// (scene.ron records it) continues.
    #[arg(long, conflicts_with_all = ["scene", "out", "force"])]
    pub resume: Option<PathBuf>,
    /// With --resume: extend the run's averaging to this duration (sqrt(d/g~); at least
    /// its checkpoint's time.duration), also a finished run. scene.ron records the new
    /// duration; the run goes on as if it had been started with it (bitwise, unless a
    /// note says otherwise: README, "Run directories, exit codes and resuming").
    #[arg(long, requires = "resume")]
    pub duration: Option<f64>,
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

fn read_scene(path: &Path) -> Result<Scene> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    Scene::parse(&text).with_context(|| format!("in {}", path.display()))
}

/// What this invocation does.
enum Plan {
    /// A new run in `dir` (scene.ron written with provenance).
    Fresh { scene: Scene, base: PathBuf },
    /// Continue from `dir/checkpoint.bin`; `extended_from`: the checkpoint's duration when
    /// `scene`'s is longer; `rewrite_scene`: scene.ron's duration, if it is to get
    /// `scene`'s (--duration).
    Resume {
        scene: Scene,
        checkpoint: Vec<u8>,
        extended_from: Option<f64>,
        rewrite_scene: Option<f64>,
    },
    /// Start from `dir/scene.ron` (left as it is), continuing a bed preparation if
    /// `dir/bed_checkpoint.bin` exists.
    FromSceneFile {
        scene: Scene,
        bed_checkpoint: Option<Vec<u8>>,
    },
}

/// Runs `saltus run`; returns the exit code (errors: 1, printed by the caller).
pub fn run(args: &RunArgs) -> Result<i32> {
    let started = Instant::now();
    if let Some(u) = args.until
        && u.is_nan()
    {
        bail!("--until {u}: must be a simulated time in sqrt(d/g~)");
    }
    // clap does not enforce `requires = "resume"` here: it drops a requirement whose target
    // conflicts with an argument given (the scene)
    if args.duration.is_some() && args.resume.is_none() {
        eprintln!(
            "error: --duration extends an existing run and needs --resume DIR (a new run takes its duration from the scene's time.duration)"
        );
        return Ok(EXIT_USAGE);
    }
    let (dir, plan) = match &args.resume {
        Some(dir) => {
            if !dir.is_dir() {
                bail!(
                    "--resume {}: not a directory (a run directory holds scene.ron and the outputs of saltus run)",
                    dir.display()
                );
            }
            if let Some(d) = args.duration
                && !(d.is_finite() && d > 0.0)
            {
                bail!("--duration {d}: must be a finite averaging duration > 0 in sqrt(d/g~)");
            }
            let recorded = recorded_state(dir);
            if let Some((state, _)) = &recorded
                && (state == "unstable" || (state == "finished" && args.duration.is_none()))
            {
                eprintln!("{}: already {state}; nothing to do", dir.display());
                return Ok(if state == "finished" {
                    EXIT_FINISHED
                } else {
                    EXIT_UNSTABLE
                });
            }
            let finished = recorded.as_ref().is_some_and(|(s, _)| s == "finished");
            let scene_path = dir.join("scene.ron");
            if !scene_path.exists() {
                bail!(
                    "{}: no such file; --resume needs a run directory with its scene.ron",
                    scene_path.display()
                );
            }
            let mut scene = read_scene(&scene_path)?;
            if let Some((state, v)) = &recorded
                && state == "running"
            {
                check_not_running(dir, v, &scene)?;
            }
            let ck = dir.join("checkpoint.bin");
            let plan = if ck.exists() {
                // a checkpoint that cannot be read, or that belongs to another scene, fails
                // the run (recorded in status.json, as a failed resume always was), unless
                // it finished: that record stays. (Damage anywhere in the file is found
                // first, by its checksum, even where the duration asked is then refused:
                // tests/bad_inputs/checkpoints/checkpoint_body_bit_flip_*.case.)
                let fail = |e: anyhow::Error| -> anyhow::Error {
                    if !finished {
                        let _ = Status::new(dir).write("failed", &format!("{e:#}"), f64::NAN);
                    }
                    e
                };
                let checkpoint = std::fs::read(&ck)
                    .with_context(|| format!("reading {}", ck.display()))
                    .map_err(fail)?;
                // the duration to reach, checked against the checkpoint's own (its scene
                // may differ from scene.ron there and nowhere else) before anything is
                // written: a shorter one, or a longer one with a target error, is refused
                // there (`read_for_extension`); from --duration the refusal leaves the run
                // as it was, from scene.ron it fails the run (after the check for a
                // hand-edited duration below, which leaves it as it was)
                let target = args.duration.unwrap_or(scene.time.duration);
                let mut asked = scene.clone();
                asked.time.duration = target;
                let (saved, refusal) =
                    match saltus_coupling::checkpoint::read_for_extension(&checkpoint, &asked) {
                        Ok((_, saved)) => (saved, None),
                        Err(CouplingError::Extension { saved, allowed, .. }) => {
                            (saved, Some(allowed))
                        }
                        Err(e) => {
                            return Err(fail(
                                anyhow::Error::new(e).context(format!("reading {}", ck.display())),
                            ));
                        }
                    };
                // without --duration, scene.ron may carry a longer duration only as the
                // record of an extension that stopped before its first checkpoint
                if args.duration.is_none() && scene.time.duration > saved {
                    let text = std::fs::read_to_string(&scene_path)
                        .with_context(|| format!("reading {}", scene_path.display()))?;
                    let mark = format!(
                        "// time.duration {saved} -> {} sqrt(d/g~) by saltus",
                        scene.time.duration
                    );
                    if !text.lines().any(|l| l.starts_with(&mark)) {
                        bail!(
                            "{}: time.duration {} is longer than its checkpoint's {saved} sqrt(d/g~); to extend the run, use `saltus run --resume {} --duration {}`",
                            scene_path.display(),
                            scene.time.duration,
                            dir.display(),
                            scene.time.duration
                        );
                    }
                }
                if let Some(allowed) = refusal {
                    return Err(if args.duration.is_some() {
                        anyhow!("--duration {target}: {allowed}")
                    } else {
                        fail(anyhow!(
                            "time.duration {target} in {}: {allowed}",
                            scene_path.display()
                        ))
                    });
                }
                if finished && target == saved {
                    eprintln!(
                        "{}: already finished with time.duration {saved}; nothing to do",
                        dir.display()
                    );
                    return Ok(EXIT_FINISHED);
                }
                let rewrite_scene = (scene.time.duration != target).then_some(scene.time.duration);
                scene.time.duration = target;
                Plan::Resume {
                    scene,
                    checkpoint,
                    extended_from: (target > saved).then_some(saved),
                    rewrite_scene,
                }
            } else if args.duration.is_some() {
                bail!(
                    "--duration: {} has no checkpoint.bin to extend (a run that has not begun: resume it without --duration, then extend it)",
                    dir.display()
                );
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
        self.status.write("running", &reason, 0.0)?;
        self.last_checkpoint = Instant::now();
        Ok(())
    }
    fn interrupted(&self) -> bool {
        self.signals.received().is_some()
    }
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
        Plan::Resume {
            scene,
            checkpoint,
            extended_from,
            rewrite_scene,
        } => {
            let what = match extended_from {
                Some(old) => format!(
                    "resuming from checkpoint.bin, extending time.duration from {old} to {} sqrt(d/g~)",
                    scene.time.duration
                ),
                None => "resuming from checkpoint.bin".to_string(),
            };
            // the checkpoint's scene may have a shorter duration than `scene`: an extension
            // (--duration, a longer time.duration in scene.ron, or an extension interrupted
            // before its first checkpoint)
            let mut sim =
                saltus_coupling::resume_extended(scene.clone(), &checkpoint, args.threads)
                    .with_context(|| {
                        format!("resuming from {}", dir.join("checkpoint.bin").display())
                    })?;
            status.write("running", &what, f64::NAN)?;
            // an extension is said also under --quiet (campaigns run quietly)
            if !quiet || extended_from.is_some() {
                eprintln!("{what}: {} in {}", scene.name, dir.display());
            }
            if let Some(old) = extended_from {
                let r = sim.report();
                if r.time >= r.t_average + old - 0.5 * r.dt
                    && !saltus_coupling::extension_is_exact(&scene.time, old)
                {
                    eprintln!(
                        "note: the old time.duration {old} is not a whole number of time.sample_every = {}: the extended run is the longer run's physics, but an event due just after the old end may fire a step early, so its bits may differ from a run started with time.duration {}",
                        scene.time.sample_every, scene.time.duration
                    );
                }
            }
            if let Some(old) = rewrite_scene {
                rewrite_scene_duration(dir, &scene, old, &prov)?;
            }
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
    // except after a failed output: the loop stopped inside a step, and the last complete
    // checkpoint.bin (writes are atomic) is the one to resume from, so that the resumed run
    // replays that step whole (the missed output included)
    let finals = if matches!(stop, StopReason::OutputFailed(_)) {
        write_all(dir, &report, &stop, &prov)
    } else {
        write_bytes(&dir.join("checkpoint.bin"), &sim.checkpoint_bytes())
            .and_then(|()| write_all(dir, &report, &stop, &prov))
    };
    match (finals, &stop) {
        (Ok(notes), _) => {
            for note in notes {
                eprintln!("note: {note}");
            }
        }
        // the run already stopped because an output failed: say so, not the second failure
        (Err(e), StopReason::OutputFailed(_)) => {
            eprintln!("note: the other outputs could not be written either ({e})")
        }
        (Err(e), _) => return Err(e.into()),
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
        StopReason::OutputFailed(what) => ("failed", what.clone(), EXIT_FAILED),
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
    if let StopReason::OutputFailed(what) = &stop {
        eprintln!(
            "error: {what}; outputs up to that point are in {dir}; once the cause is fixed, continue with `saltus run --resume {dir}`",
            dir = dir.display()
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
        self.status.write("running", "running", report.time)?;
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
