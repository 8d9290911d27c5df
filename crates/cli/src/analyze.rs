//! `saltus analyze DIR|records.json`: per-condition thresholds, regimes, tables and figures
//! of a finished or partial campaign (or of its exported records, without run directories).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;

use saltus_analysis::campaign::{Records, RunRecord, TimeSeries, analyze};

/// Arguments of `saltus analyze`.
#[derive(Debug, Args)]
pub struct AnalyzeArgs {
    /// A campaign directory (its runs' summary.json are read and exported to
    /// DIR/records.json) or a records file written by an earlier analyze.
    pub input: PathBuf,
    /// Output directory of the tables and figures (default: DIR/analysis, or the records
    /// file's directory/analysis).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Tables only, no figures.
    #[arg(long)]
    pub no_figures: bool,
    /// Re-average every run's Q, tau_g0 and M0 over one common window T0:T1 of simulated
    /// time (sqrt(d/g~)), from its timeseries.csv, with blocking errors, instead of each
    /// run's own window; stationarity and cessation are tested over the window (hop height,
    /// z_bar, tau_f(z_s), the momentum balance and the status stay the run's own). Needs a
    /// campaign directory; a run whose series does not cover the window, or has fewer than
    /// 16 samples in it, is left out. Default output: DIR/analysis-window-T0-T1, records in
    /// it (DIR/records.json is not touched).
    #[arg(long, value_name = "T0:T1", value_parser = parse_window)]
    pub window: Option<(f64, f64)>,
    /// With --window: T0 and T1 count from each run's start of averaging (its first sample),
    /// so that runs whose beds settled at different times are compared at the same age of
    /// the flow. Default output: DIR/analysis-window-from-start-T0-T1. (A negative T0 is
    /// written --window=-5:10.)
    #[arg(long, requires = "window")]
    pub from_start: bool,
}

/// Parses `--window T0:T1` (two finite times, T0 < T1).
fn parse_window(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(':')
        .ok_or_else(|| format!("--window {s:?}: expected T0:T1, e.g. 185:310"))?;
    let num = |x: &str| {
        x.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("--window {s:?}: {x:?} is not a finite time (sqrt(d/g~))"))
    };
    let (t0, t1) = (num(a)?, num(b)?);
    if t0 >= t1 {
        return Err(format!("--window {s:?}: T0 = {t0} must be below T1 = {t1}"));
    }
    Ok((t0, t1))
}

/// Re-averages the records of campaign `dir` over `window` from each run's timeseries.csv
/// (`RunRecord::rewindow`); runs it cannot re-average are left out, each with a line saying
/// why.
fn rewindow_all(
    dir: &Path,
    records: Vec<RunRecord>,
    (t0, t1): (f64, f64),
    from_start: bool,
) -> Vec<RunRecord> {
    let mut kept = Vec::with_capacity(records.len());
    for mut rec in records {
        let p = dir.join("runs").join(&rec.id).join("timeseries.csv");
        let res = std::fs::read_to_string(&p)
            .map_err(|e| e.to_string())
            .and_then(|text| TimeSeries::parse(&text).map_err(|e| e.to_string()))
            .and_then(|series| {
                let span = series
                    .t
                    .first()
                    .zip(series.t.last())
                    .map_or("no samples".to_string(), |(a, b)| format!("t = {a}-{b}"));
                rec.rewindow(&series, t0, t1, from_start).map_err(|e| {
                    let e = e.to_string();
                    // (the coverage error names the span itself)
                    if e.contains("covers t =") {
                        e
                    } else {
                        format!("{e} (its series covers {span})")
                    }
                })
            });
        match res {
            Ok(()) => kept.push(rec),
            Err(e) => eprintln!("{}: left out of the window {t0}:{t1}: {e}", p.display()),
        }
    }
    kept
}

/// The run ids of a campaign directory: from manifest.json, else the runs/ directories.
fn run_ids(dir: &Path) -> Result<Vec<String>> {
    if let Ok(m) = saltus_campaigns::Manifest::read(dir) {
        return Ok(m.runs.into_iter().map(|r| r.id).collect());
    }
    let runs = dir.join("runs");
    let mut ids: Vec<String> = std::fs::read_dir(&runs)
        .with_context(|| format!("{} has neither manifest.json nor runs/", dir.display()))?
        .filter_map(|e| e.ok())
        .filter(|e| e.path().is_dir())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    ids.sort();
    Ok(ids)
}

/// Reads the records of a campaign directory (runs without a summary are skipped).
pub fn records_of(dir: &Path) -> Result<(Vec<RunRecord>, usize)> {
    let mut out = Vec::new();
    let mut missing = 0;
    for id in run_ids(dir)? {
        let p = dir.join("runs").join(&id).join("summary.json");
        let Ok(text) = std::fs::read_to_string(&p) else {
            missing += 1;
            continue;
        };
        let v: serde_json::Value =
            serde_json::from_str(&text).with_context(|| format!("parsing {}", p.display()))?;
        let mut rec =
            RunRecord::from_summary(&id, &v).with_context(|| format!("in {}", p.display()))?;
        if rec.tau_f_surface.is_none() {
            // summaries written before `results.tau_f_surface` existed: read it from fluid.csv
            let zs = v["results"]["bed_surface"]["value"].as_f64();
            let fluid = dir.join("runs").join(&id).join("fluid.csv");
            rec.tau_f_surface = zs.and_then(|zs| tau_f_at(&fluid, zs));
        }
        out.push(rec);
    }
    Ok((out, missing))
}

/// The time-averaged fluid shear stress at height `z` (d), linearly interpolated between the
/// faces of a run's `fluid.csv` (columns `z_face [d]`, `tau_f [rho_p g~ d]`); `None` when the
/// file is missing or malformed.
fn tau_f_at(fluid_csv: &Path, z: f64) -> Option<f64> {
    let text = std::fs::read_to_string(fluid_csv).ok()?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next()?.split(',').collect();
    let iz = header.iter().position(|h| h.starts_with("z_face"))?;
    let it = header.iter().position(|h| h.starts_with("tau_f"))?;
    let (zs, taus): (Vec<f64>, Vec<f64>) = lines
        .filter_map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            Some((
                c.get(iz)?.parse::<f64>().ok()?,
                c.get(it)?.parse::<f64>().ok()?,
            ))
        })
        .unzip();
    saltus_analysis::stats::interpolate_within(&zs, &taus, z)
}

/// Runs `saltus analyze`.
pub fn run(args: &AnalyzeArgs) -> Result<()> {
    let (records, out) = if let Some(w) = args.window {
        if !args.input.is_dir() {
            bail!(
                "--window needs a campaign directory (it reads each run's timeseries.csv), \
                 not the records file {}",
                args.input.display()
            );
        }
        let (records, missing) = records_of(&args.input)?;
        if missing > 0 {
            eprintln!("{missing} run(s) have no summary.json yet (pending): left out");
        }
        let records = rewindow_all(&args.input, records, w, args.from_start);
        if records.is_empty() {
            bail!(
                "no run covers the window {}:{} with 16 or more samples: nothing to analyse",
                w.0,
                w.1
            );
        }
        let out = args.out.clone().unwrap_or_else(|| {
            let from = if args.from_start { "from-start-" } else { "" };
            args.input
                .join(format!("analysis-window-{from}{}-{}", w.0, w.1))
        });
        std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
        let file = out.join("records.json");
        let text = serde_json::to_string_pretty(&Records::new(records.clone()))? + "\n";
        saltus_dem_core::io::write_atomic(&file, text.as_bytes())?;
        eprintln!(
            "Q, tau_g0 and M0 of {} runs re-averaged over t = {}-{} sqrt(d/g~){}; records in {}",
            records.len(),
            w.0,
            w.1,
            if args.from_start {
                " after each run's start of averaging"
            } else {
                ""
            },
            file.display()
        );
        (records, out)
    } else if args.input.is_dir() {
        let (records, missing) = records_of(&args.input)?;
        if missing > 0 {
            eprintln!("{missing} run(s) have no summary.json yet (pending): left out");
        }
        let file = args.input.join("records.json");
        let text = serde_json::to_string_pretty(&Records::new(records.clone()))? + "\n";
        saltus_dem_core::io::write_atomic(&file, text.as_bytes())?;
        eprintln!(
            "records of {} runs exported to {}",
            records.len(),
            file.display()
        );
        (
            records,
            args.out
                .clone()
                .unwrap_or_else(|| args.input.join("analysis")),
        )
    } else {
        let text = std::fs::read_to_string(&args.input)
            .with_context(|| format!("reading {}", args.input.display()))?;
        let r = Records::parse(&text).with_context(|| format!("in {}", args.input.display()))?;
        let base = args
            .input
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        (
            r.records,
            args.out.clone().unwrap_or_else(|| base.join("analysis")),
        )
    };
    if records.is_empty() {
        bail!("no run has a summary.json yet: nothing to analyse");
    }
    let a = analyze(&records);
    a.write_tables(&records, &out)?;
    let skipped = if args.no_figures {
        Vec::new()
    } else {
        a.write_figures(&records, &out)?
    };
    crate::outln!(
        "saltus analyze: {} runs in {} conditions; tables and figures in {}",
        records.len(),
        a.conditions.len(),
        out.display()
    );
    let f = |v: Option<f64>, e: Option<f64>| match (v, e) {
        (Some(v), Some(e)) => format!("{v:.4e} +- {e:.1e}"),
        (Some(v), None) => format!("{v:.4e}"),
        _ => "-".into(),
    };
    for c in &a.conditions {
        crate::outln!(
            "  {} (D* = {:.4}): {} runs, {} used, {} ceased",
            c.key,
            c.d_star,
            c.runs,
            c.used,
            c.ceased
        );
        crate::outln!(
            "    Theta_t from tau_g(0) = tau - tau_t: {}   (u*t+ {}); from Q(Theta): {}   (u*t+ {}){}",
            f(
                c.tau_fit.map(|t| t.theta_t),
                c.tau_fit.and_then(|t| t.theta_t_err)
            ),
            f(
                c.tau_fit.and_then(|t| t.ustar_t_plus),
                c.tau_fit.and_then(|t| t.ustar_t_plus_err)
            ),
            f(
                c.q_fit.map(|t| t.theta_t),
                c.q_fit.and_then(|t| t.theta_t_err)
            ),
            f(
                c.q_fit.and_then(|t| t.ustar_t_plus),
                c.q_fit.and_then(|t| t.ustar_t_plus_err)
            ),
            if c.disagree == Some(true) {
                "  DISAGREE beyond their errors"
            } else {
                ""
            }
        );
        crate::outln!(
            "    tau_t from the fluid stress at the bed surface tau_f(z_s), {} runs: {}   (u*t+ {})",
            c.fluid_runs,
            f(
                c.fluid_fit.map(|t| t.theta_t),
                c.fluid_fit.and_then(|t| t.theta_t_err)
            ),
            f(
                c.fluid_fit.and_then(|t| t.ustar_t_plus),
                c.fluid_fit.and_then(|t| t.ustar_t_plus_err)
            ),
        );
        crate::outln!(
            "    predicted (Utgeneral) (16, 1.6): Theta_t = {:.4e} (u*t+ {}); regime {} ({})",
            c.predicted.theta_t,
            f(c.predicted.ustar_t_plus, None),
            c.regime,
            c.regime_basis
        );
    }
    for s in skipped {
        eprintln!("figure skipped: {s}");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::tau_f_at;

    /// Linear interpolation between faces, a height on a face, and heights outside the grid
    /// or a file without the columns (None).
    #[test]
    fn fluid_stress_is_read_at_the_bed_surface() {
        let dir = std::env::temp_dir().join(format!("saltus-tau-f-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("fluid.csv");
        std::fs::write(
            &f,
            "z_face [d],tau_f [rho_p g~ d],tau_g_exchange [rho_p g~ d]\n0,0,0.01\n1,0.002,0.008\n3,0.006,0.004\n",
        )
        .unwrap();
        assert!((tau_f_at(&f, 2.0).unwrap() - 0.004).abs() < 1e-15);
        assert_eq!(tau_f_at(&f, 1.0), Some(0.002));
        assert_eq!(tau_f_at(&f, 3.5), None);
        assert_eq!(tau_f_at(&f, -0.1), None);
        let g = dir.join("other.csv");
        std::fs::write(&g, "a,b\n0,1\n1,2\n").unwrap();
        assert_eq!(tau_f_at(&g, 0.5), None);
        assert_eq!(tau_f_at(&dir.join("missing.csv"), 0.5), None);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
