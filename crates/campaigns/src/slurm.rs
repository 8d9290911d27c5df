//! Slurm job arrays: one array task per pending run, each running
//! `saltus run --resume RUNDIR` — a requeued task (node failure, preemption: the script asks
//! for `--requeue`) or a resubmitted one resumes from the run's checkpoint, and a finished
//! run is a no-op. States come from the run directories (`saltus sweep status`), never from
//! Slurm's accounting.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::dir::Manifest;
use crate::state::State;
use crate::{CampaignError, SlurmSettings, io_err, write_atomic};

/// The largest array a submission uses (Slurm's default MaxArraySize is 1001).
pub const MAX_ARRAY: usize = 1000;

/// Options of a Slurm submission.
#[derive(Debug, Clone)]
pub struct SlurmOptions {
    /// The `saltus` binary (an absolute path the compute nodes can run).
    pub binary: PathBuf,
    /// Per-task resources.
    pub settings: SlurmSettings,
    /// Threads per run.
    pub threads: usize,
    /// Submit failed runs again.
    pub retry_failed: bool,
}

/// One job array: its script and run list.
#[derive(Debug, Clone, PartialEq)]
pub struct ArrayJob {
    /// Script path.
    pub script: PathBuf,
    /// The script's text.
    pub text: String,
    /// Run-list path (line k = array index k − 1).
    pub list: PathBuf,
    /// The runs, in array order.
    pub runs: Vec<String>,
    /// Job id once submitted.
    pub job_id: Option<String>,
}

/// Single-quotes a string for a POSIX shell.
pub fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

fn sanitize(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '-'
            }
        })
        .take(40)
        .collect();
    if s.is_empty() { "campaign".into() } else { s }
}

/// The job-array script for `n` runs listed in `list`.
pub fn script(dir: &Path, name: &str, list: &Path, n: usize, opts: &SlurmOptions) -> String {
    let s = &opts.settings;
    let cpus = s.cpus_per_task.unwrap_or(opts.threads.max(1) as u32);
    let mut t = String::new();
    t.push_str("#!/bin/bash\n");
    t.push_str(&format!(
        "# saltus campaign \"{name}\": one array task per run, written by `saltus sweep --slurm`.\n"
    ));
    t.push_str(
        "# Each task runs `saltus run --resume` on its run directory: a requeued or resubmitted\n",
    );
    t.push_str(
        "# task resumes from the run's checkpoint; a finished run is a no-op. Run states are in\n",
    );
    t.push_str("# the run directories: `saltus sweep status DIR`.\n");
    t.push_str(&format!("#SBATCH --job-name=saltus-{}\n", sanitize(name)));
    let throttle = s.max_parallel.map_or(String::new(), |p| format!("%{p}"));
    t.push_str(&format!(
        "#SBATCH --array=0-{}{throttle}\n",
        n.saturating_sub(1)
    ));
    t.push_str(&format!("#SBATCH --time={}\n", s.time));
    t.push_str(&format!("#SBATCH --mem={}\n", s.mem));
    t.push_str("#SBATCH --ntasks=1\n");
    t.push_str(&format!("#SBATCH --cpus-per-task={cpus}\n"));
    t.push_str(&format!(
        "#SBATCH --output={}\n",
        dir.join("slurm").join("logs").join("%A_%a.out").display()
    ));
    t.push_str("#SBATCH --open-mode=append\n#SBATCH --requeue\n");
    if let Some(p) = &s.partition {
        t.push_str(&format!("#SBATCH --partition={p}\n"));
    }
    if let Some(a) = &s.account {
        t.push_str(&format!("#SBATCH --account={a}\n"));
    }
    for e in &s.extra {
        t.push_str(&format!("#SBATCH {e}\n"));
    }
    t.push_str("set -uo pipefail\n");
    t.push_str(&format!("LIST={}\n", sh_quote(&list.display().to_string())));
    t.push_str(&format!(
        "RUNS={}\n",
        sh_quote(&dir.join("runs").display().to_string())
    ));
    t.push_str("ID=$(sed -n \"$((SLURM_ARRAY_TASK_ID + 1))p\" \"$LIST\")\n");
    t.push_str("[ -n \"$ID\" ] || { echo \"no run for array index $SLURM_ARRAY_TASK_ID in $LIST\" >&2; exit 1; }\n");
    t.push_str("echo \"saltus task ${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID} on $(hostname): $RUNS/$ID\"\n");
    t.push_str(&format!(
        "BIN={}\n",
        sh_quote(&opts.binary.display().to_string())
    ));
    t.push_str(
        "# Slurm ends a task with SIGTERM (time limit, preemption): saltus run checkpoints and\n",
    );
    t.push_str(
        "# exits 4, and so does this script. Exit 4 for any other reason (the scene's own\n",
    );
    t.push_str("# wall-clock limit per invocation) resumes at once, within the task's time.\n");
    t.push_str("stop=0\ntrap 'stop=1' TERM\n");
    t.push_str("for attempt in $(seq 100); do\n");
    t.push_str(&format!(
        "  \"$BIN\" run --resume \"$RUNS/$ID\" --threads \"${{SLURM_CPUS_PER_TASK:-{cpus}}}\" --quiet\n"
    ));
    t.push_str("  rc=$?\n");
    t.push_str("  if [ \"$rc\" -ne 4 ] || [ \"$stop\" -eq 1 ]; then exit \"$rc\"; fi\n");
    t.push_str("  echo \"run stopped resumably (attempt $attempt); resuming\"\n");
    t.push_str("done\nexit 4\n");
    t
}

/// Runs still queued or running in Slurm from earlier submissions (`DIR/slurm/jobs.json`,
/// checked with `squeue`); empty when squeue is not available.
pub fn queued_runs(dir: &Path) -> Vec<String> {
    let Ok(text) = std::fs::read_to_string(dir.join("slurm").join("jobs.json")) else {
        return Vec::new();
    };
    let Ok(jobs) = serde_json::from_str::<Vec<serde_json::Value>>(&text) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for j in jobs {
        let (Some(id), Some(list)) = (j["job_id"].as_str(), j["list"].as_str()) else {
            continue;
        };
        let q = Command::new("squeue")
            .args(["-h", "-j", id, "-o", "%i"])
            .output();
        if let Ok(o) = q
            && o.status.success()
            && !String::from_utf8_lossy(&o.stdout).trim().is_empty()
            && let Ok(l) = std::fs::read_to_string(list)
        {
            out.extend(l.lines().map(str::to_string));
        }
    }
    out
}

/// Writes (and unless `dry_run` submits with `sbatch`) job arrays for the runs of `dir`
/// that are still to run. Returns the arrays (with job ids when submitted).
pub fn submit(
    dir: &Path,
    manifest: &mut Manifest,
    opts: &SlurmOptions,
    dry_run: bool,
) -> Result<Vec<ArrayJob>, CampaignError> {
    let dir = &std::path::absolute(dir).map_err(|e| io_err(dir, e))?;
    if !dry_run {
        manifest.refresh(dir)?;
    }
    let queued = queued_runs(dir);
    let runs: Vec<String> = manifest
        .runs
        .iter()
        .filter(|r| r.state == State::Pending || (opts.retry_failed && r.state == State::Failed))
        .filter(|r| !queued.contains(&r.id))
        .map(|r| r.id.clone())
        .collect();
    let stamp = format!("{:.0}", crate::now_unix());
    let sd = dir.join("slurm");
    let mut arrays = Vec::new();
    for (k, chunk) in runs.chunks(MAX_ARRAY).enumerate() {
        let list = sd.join(format!("array-{stamp}-{k}.txt"));
        let path = sd.join(format!("array-{stamp}-{k}.sbatch"));
        let text = script(dir, &manifest.name, &list, chunk.len(), opts);
        arrays.push(ArrayJob {
            script: path,
            text,
            list,
            runs: chunk.to_vec(),
            job_id: None,
        });
    }
    if dry_run || arrays.is_empty() {
        return Ok(arrays);
    }
    std::fs::create_dir_all(sd.join("logs")).map_err(|e| io_err(&sd, e))?;
    let jobs_path = sd.join("jobs.json");
    let mut jobs: Vec<serde_json::Value> = std::fs::read_to_string(&jobs_path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    for a in &mut arrays {
        write_atomic(&a.list, &(a.runs.join("\n") + "\n"))?;
        write_atomic(&a.script, &a.text)?;
        let out = Command::new("sbatch")
            .arg("--parsable")
            .arg(&a.script)
            .output()
            .map_err(|e| {
                CampaignError::Slurm(format!(
                    "cannot run sbatch: {e} (is Slurm installed and on PATH?)"
                ))
            })?;
        if !out.status.success() {
            return Err(CampaignError::Slurm(format!(
                "sbatch {} failed ({}): {}",
                a.script.display(),
                out.status,
                String::from_utf8_lossy(&out.stderr).trim()
            )));
        }
        let id = String::from_utf8_lossy(&out.stdout)
            .trim()
            .split(';')
            .next()
            .unwrap_or("")
            .to_string();
        jobs.push(serde_json::json!({
            "job_id": id, "script": a.script.display().to_string(),
            "list": a.list.display().to_string(), "runs": a.runs.len(),
            "submitted_unix": crate::now_unix(),
        }));
        write_atomic(
            &jobs_path,
            &serde_json::to_string_pretty(&jobs).map_err(|e| io_err(&jobs_path, e))?,
        )?;
        a.job_id = Some(id);
    }
    Ok(arrays)
}
