//! `saltus sweep CAMPAIGN --out DIR` (local worker pool or Slurm job array) and
//! `saltus sweep status DIR`.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use saltus_campaigns::local::{Event, LocalOptions, Progress, run_local};
use saltus_campaigns::slurm::{SlurmOptions, submit};
use saltus_campaigns::{Campaign, Manifest, State, expand, prepare};

/// Exit code of a sweep that stopped resumably (interrupted, or runs still to do).
pub const EXIT_RESUMABLE: i32 = 4;

/// Arguments of `saltus sweep`.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct SweepArgs {
    /// `saltus sweep status DIR`.
    #[command(subcommand)]
    pub command: Option<SweepCommand>,
    /// Campaign file (RON; see campaigns/example.ron).
    #[arg(required = true)]
    pub campaign: Option<PathBuf>,
    /// Campaign directory (created; re-running on it resumes, never redoes a finished run).
    #[arg(long, required = true)]
    pub out: Option<PathBuf>,
    /// Runs at once (default: the cores divided by the threads per run).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Threads per run (default: the campaign's execution.threads_per_run, else 1).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Validate and expand, print the runs (and with --slurm the job script), write nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// Accept a campaign that adds runs to those in DIR (every existing run unchanged).
    #[arg(long)]
    pub extend: bool,
    /// Run failed runs again (by default they stay failed; done and unstable runs are never redone).
    #[arg(long)]
    pub retry_failed: bool,
    /// No progress output, only the final summary.
    #[arg(long)]
    pub quiet: bool,
    /// Submit a Slurm job array (one task per run) instead of running locally.
    #[arg(long)]
    pub slurm: bool,
    /// Slurm: wall-clock limit per task, e.g. 04:00:00 (default: campaign, else 04:00:00).
    #[arg(long, requires = "slurm")]
    pub time: Option<String>,
    /// Slurm: memory per task, e.g. 2G (default: campaign, else 2G).
    #[arg(long, requires = "slurm")]
    pub mem: Option<String>,
    /// Slurm: CPUs per task (default: campaign, else the threads per run).
    #[arg(long, requires = "slurm")]
    pub cpus_per_task: Option<u32>,
    /// Slurm: partition.
    #[arg(long, requires = "slurm")]
    pub partition: Option<String>,
    /// Slurm: account.
    #[arg(long, requires = "slurm")]
    pub account: Option<String>,
    /// Slurm: most tasks running at once (--array=...%N).
    #[arg(long, requires = "slurm")]
    pub max_parallel: Option<u32>,
    /// Slurm: a further #SBATCH argument (repeatable), e.g. --sbatch-arg=--qos=long.
    #[arg(long, requires = "slurm", allow_hyphen_values = true)]
    pub sbatch_arg: Vec<String>,
}

/// Subcommands of `saltus sweep`.
#[derive(Debug, Subcommand)]
pub enum SweepCommand {
    /// Report every run's state from the run directories (and refresh the manifest).
    Status(StatusArgs),
}

/// Arguments of `saltus sweep status`.
#[derive(Debug, Args)]
pub struct StatusArgs {
    /// Campaign directory.
    pub dir: PathBuf,
    /// Print the manifest as JSON.
    #[arg(long)]
    pub json: bool,
}

fn hms(s: f64) -> String {
    let s = s.max(0.0) as u64;
    if s >= 3600 {
        format!("{}h{:02}m", s / 3600, (s % 3600) / 60)
    } else if s >= 60 {
        format!("{}m{:02}s", s / 60, s % 60)
    } else {
        format!("{s}s")
    }
}

fn progress_line(p: &Progress) -> String {
    format!(
        "runs {}/{} done, {} failed, {} unstable, {} running, {} pending{}{}",
        p.done,
        p.total,
        p.failed,
        p.unstable,
        p.running,
        p.pending,
        p.eta.map_or(String::new(), |e| format!(", ETA {}", hms(e))),
        if p.stopping { " (stopping)" } else { "" }
    )
}

fn counts_line(m: &Manifest) -> String {
    let c = |s: State| m.runs.iter().filter(|r| r.state == s).count();
    format!(
        "{} runs: {} done, {} failed, {} unstable, {} running, {} pending",
        m.runs.len(),
        c(State::Done),
        c(State::Failed),
        c(State::Unstable),
        c(State::Running),
        c(State::Pending)
    )
}

/// Runs `saltus sweep`; returns the exit code (0 all done; 1 runs failed or went
/// unstable; 4 interrupted or runs left to do: re-run the command).
pub fn run(args: &SweepArgs) -> Result<i32> {
    if let Some(SweepCommand::Status(s)) = &args.command {
        return status(s);
    }
    let (Some(path), Some(dir)) = (&args.campaign, &args.out) else {
        bail!("give a campaign file and --out DIR (or `saltus sweep status DIR`)");
    };
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let campaign = Campaign::parse(&text).with_context(|| format!("in {}", path.display()))?;
    let cdir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let exp = expand(&campaign, cdir).with_context(|| format!("in {}", path.display()))?;
    for w in &exp.warnings {
        eprintln!("warning: {w}");
    }
    let mut manifest = prepare(dir, &text, &exp, args.extend, args.dry_run)?;
    let threads = args
        .threads
        .unwrap_or(campaign.execution.threads_per_run)
        .max(1);
    let binary = std::env::current_exe().context("locating the saltus binary")?;
    if args.dry_run {
        crate::outln!(
            "campaign \"{}\": {} runs (hash {}); nothing written",
            exp.name,
            exp.runs.len(),
            &exp.hash[..12]
        );
        crate::outln!(
            "{:<48} {:>11} {:>9} {:>8} {:>6}  sizing (length/height/bed)",
            "id",
            "Theta",
            "L [d]",
            "H [d]",
            "bed"
        );
        for r in &exp.runs {
            crate::outln!(
                "{:<48} {:>11.4e} {:>9} {:>8} {:>6}  {}/{}/{}  [{}]",
                r.id,
                r.condition.theta,
                r.scene.domain.length,
                r.scene.domain.height,
                r.scene.domain.bed_layers,
                r.sizing.length.rule,
                r.sizing.height.rule,
                r.sizing.bed_layers.rule,
                manifest
                    .runs
                    .iter()
                    .find(|m| m.id == r.id)
                    .map_or("pending", |m| m.state.as_str())
            );
        }
    }
    if args.slurm {
        let mut settings = campaign.execution.slurm.clone();
        if let Some(t) = &args.time {
            settings.time = t.clone();
        }
        if let Some(m) = &args.mem {
            settings.mem = m.clone();
        }
        if args.cpus_per_task.is_some() {
            settings.cpus_per_task = args.cpus_per_task;
        }
        if args.partition.is_some() {
            settings.partition = args.partition.clone();
        }
        if args.account.is_some() {
            settings.account = args.account.clone();
        }
        if args.max_parallel.is_some() {
            settings.max_parallel = args.max_parallel;
        }
        settings.extra.extend(args.sbatch_arg.iter().cloned());
        let opts = SlurmOptions {
            binary,
            settings,
            threads,
            retry_failed: args.retry_failed,
        };
        let arrays = submit(dir, &mut manifest, &opts, args.dry_run)?;
        if arrays.is_empty() {
            crate::outln!("nothing to submit: {}", counts_line(&manifest));
            return Ok(0);
        }
        for a in &arrays {
            if args.dry_run {
                crate::outln!(
                    "# would write {} ({} runs) and {}:",
                    a.list.display(),
                    a.runs.len(),
                    a.script.display()
                );
                crate::outln!("{}", a.text.trim_end());
            } else {
                crate::outln!(
                    "submitted job array {} ({} runs): {}",
                    a.job_id.as_deref().unwrap_or("?"),
                    a.runs.len(),
                    a.script.display()
                );
            }
        }
        if !args.dry_run {
            crate::outln!("follow with: saltus sweep status {}", dir.display());
        }
        return Ok(0);
    }
    if args.dry_run {
        return Ok(0);
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let jobs = args.jobs.unwrap_or((cores / threads).max(1)).max(1);
    let interrupts = Arc::new(AtomicUsize::new(0));
    {
        let i = interrupts.clone();
        ctrlc::set_handler(move || {
            let n = i.fetch_add(1, Ordering::SeqCst) + 1;
            if n == 1 {
                eprintln!(
                    "\ninterrupted: runs checkpoint and stop; the manifest is rewritten (Ctrl-C again to kill them at once)"
                );
            } else {
                eprintln!("\nkilling the runs (each resumes from its last checkpoint)");
            }
        })
        .context("installing the Ctrl-C handler")?;
    }
    let quiet = args.quiet;
    let tty = std::io::stderr().is_terminal() && !quiet;
    let bar = tty.then(|| {
        let b = ProgressBar::new(manifest.runs.len() as u64);
        b.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        b
    });
    if !quiet {
        eprintln!(
            "sweep \"{}\": {}; {jobs} at a time, {threads} thread(s) each; outputs in {}",
            exp.name,
            counts_line(&manifest),
            dir.display()
        );
    }
    let start = Instant::now();
    let mut last_log = Instant::now();
    let mut on_event = |e: &Event| {
        if quiet {
            return;
        }
        let line = match e {
            Event::Started { id, resumed } => {
                format!(
                    "start {id}{}",
                    if *resumed {
                        " (resuming from its checkpoint)"
                    } else {
                        ""
                    }
                )
            }
            Event::Ended {
                id,
                state,
                reason,
                wall,
            } => format!("{} {id} after {} ({reason})", state.as_str(), hms(*wall)),
        };
        match &bar {
            Some(b) => b.println(line),
            None => eprintln!("{line}"),
        }
    };
    let mut on_progress = |p: &Progress| {
        if let Some(b) = &bar {
            b.set_position((p.done + p.failed + p.unstable) as u64);
            b.set_message(progress_line(p));
        } else if !quiet && last_log.elapsed().as_secs_f64() > 30.0 {
            eprintln!(
                "{} ({} elapsed)",
                progress_line(p),
                hms(start.elapsed().as_secs_f64())
            );
            last_log = Instant::now();
        }
    };
    let outcome = run_local(
        dir,
        &LocalOptions {
            binary,
            jobs,
            threads,
            retry_failed: args.retry_failed,
        },
        &interrupts,
        &mut on_event,
        &mut on_progress,
    )?;
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let p = &outcome.progress;
    crate::outln!(
        "saltus sweep: {} ({} wall); manifest in {}",
        progress_line(p),
        hms(start.elapsed().as_secs_f64()),
        dir.join("manifest.csv").display()
    );
    if !outcome.busy_elsewhere.is_empty() {
        crate::outln!(
            "  {} run(s) are being run by another process (e.g. a Slurm task): {}",
            outcome.busy_elsewhere.len(),
            outcome.busy_elsewhere.join(", ")
        );
    }
    if outcome.interrupted {
        eprintln!(
            "interrupted: {} run(s) left; re-run the same command to resume",
            p.pending + p.running
        );
        return Ok(EXIT_RESUMABLE);
    }
    if p.failed + p.unstable > 0 {
        eprintln!(
            "error: {} of {} runs failed and {} went unstable (reasons in {}; --retry-failed runs failed ones again)",
            p.failed,
            p.total,
            p.unstable,
            dir.join("manifest.csv").display()
        );
        return Ok(1);
    }
    if p.pending + p.running > 0 {
        eprintln!(
            "{} run(s) not finished; re-run the same command",
            p.pending + p.running
        );
        return Ok(EXIT_RESUMABLE);
    }
    Ok(0)
}

fn status(args: &StatusArgs) -> Result<i32> {
    let mut m = Manifest::read(&args.dir).with_context(|| {
        format!(
            "{} is not a campaign directory (no readable manifest.json)",
            args.dir.display()
        )
    })?;
    m.refresh(&args.dir)?;
    if args.json {
        crate::outln!("{}", serde_json::to_string_pretty(&m)?);
        return Ok(0);
    }
    crate::outln!(
        "campaign \"{}\" in {}: {}",
        m.name,
        args.dir.display(),
        counts_line(&m)
    );
    for r in &m.runs {
        crate::outln!(
            "  {:<9} {:<48} t = {:>9}  {}",
            r.state.as_str(),
            r.id,
            r.sim_time.map_or("-".to_string(), |t| format!("{t:.1}")),
            r.reason
        );
    }
    Ok(0)
}
