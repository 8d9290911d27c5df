//! What a finished (or stopped) run prints: its summary and how the error of Q fell with
//! run time.

use std::path::Path;

use saltus_coupling::StopReason;
use saltus_coupling::output::RunReport;

fn stop_text(stop: &StopReason) -> &'static str {
    match stop {
        StopReason::Unstable(_) => "UNSTABLE",
        StopReason::OutputFailed(_) => "FAILED (an output could not be written)",
        StopReason::Duration => "finished",
        StopReason::TargetError => "finished (target error reached)",
        StopReason::WallClock => "stopped at the wall-clock limit",
        StopReason::Interrupted => "stopped (--until or a signal)",
        StopReason::Running => "running",
    }
}

pub(super) fn print_summary(report: &RunReport, stop: &StopReason, dir: &Path) {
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
