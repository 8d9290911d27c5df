//! Campaign analysis on synthetic records with known thresholds: eq. (taug) with slope 1,
//! the free-slope diagnostic, the Q(Θ) extrapolation, ceased runs, disagreement, regime.

use saltus_analysis::campaign::{DragInfo, RunRecord, TimeSeries, ValueErr, Window, analyze};
use saltus_analysis::laws::f_s;
use serde_json::json;

/// Deterministic pseudo-noise in [-1, 1].
fn noise(k: usize) -> f64 {
    ((k as f64 * 12.9898).sin() * 43758.5453).rem_euclid(1.0) * 2.0 - 1.0
}

fn drag(re_c: f64, cd_inf: f64) -> DragInfo {
    DragInfo {
        law: "spherical".into(),
        re_c: Some(re_c),
        cd_inf,
        knudsen: None,
        re_c_effective: re_c,
    }
}

/// Runs of condition (s, Ga) at Θ = m Θt: τ_g(0) = τ − τt (+ noise of `sigma`), Q from the
/// seed's (Qgeneral) in internal units, Q = s^{1/3}[1.7 x + 13 f_s x²] with x = Θ − Θt
/// (since Q⁺/d⁺^{3/2} = Q in internal units), hop height h0 + 100 x.
fn runs(s: f64, ga: f64, tt: f64, sigma: f64, h0: f64) -> Vec<RunRecord> {
    let d_plus = (ga * ga / s).cbrt();
    [1.5, 2.0, 3.0, 4.0, 6.0]
        .iter()
        .enumerate()
        .map(|(k, m)| {
            let theta = m * tt;
            let x = theta - tt;
            RunRecord {
                id: format!("r{s}_{ga}_{k}"),
                status: "finished".into(),
                s,
                ga,
                theta,
                kn: None,
                d_plus,
                drag: Some(drag(24.0, 0.5)),
                d_star: s.sqrt() * d_plus,
                seed: Some(1),
                q: Some(ValueErr {
                    value: s.cbrt() * (1.7 * x + 13.0 * f_s(s) * x * x),
                    error: Some(0.01),
                }),
                tau_g0: Some(ValueErr {
                    value: theta - tt + sigma * noise(k),
                    error: Some(sigma),
                }),
                m0: None,
                hop_height: Some(h0 + 100.0 * x),
                z_bar: Some(1.2 * h0 + 100.0 * x),
                q_last_quarter: None,
                averaged: Some(300.0),
                stationary: None,
                ceased_reported: None,
                tau_f_surface: None,
                balance: None,
                t_stationary: None,
                averaged_kept: None,
                wall: None,
                window: None,
            }
        })
        .collect()
}

#[test]
fn both_estimates_recover_a_known_threshold() {
    let tt = 0.0033;
    let recs = runs(2000.0, 10.0, tt, 1e-4, 20.0);
    let a = analyze(&recs);
    assert_eq!(a.conditions.len(), 1);
    let c = &a.conditions[0];
    let t = c.tau_fit.unwrap();
    let e = t.theta_t_err.unwrap();
    assert!((t.theta_t - tt).abs() < 3.0 * e, "{} +- {e}", t.theta_t);
    // the standard error of a weighted mean of 5 points with sigma 1e-4
    assert!(e >= 1e-4 / 5f64.sqrt() * 0.999 && e < 1e-4, "{e}");
    // exact (Qgeneral) data: the Q extrapolation is exact
    let q = c.q_fit.unwrap();
    assert!((q.theta_t - tt).abs() < 1e-9, "{}", q.theta_t);
    // u*t+ = sqrt(Theta_t s d+)
    assert!((q.ustar_t_plus.unwrap() - (q.theta_t * 2000.0 * c.d_plus).sqrt()).abs() < 1e-12);
    // free slope near 1
    let f = c.free_slope.unwrap();
    assert!((f.slope - 1.0).abs() < 3.0 * f.slope_err.unwrap(), "{f:?}");
    assert_eq!(c.disagree, Some(false));
    // regime at the threshold: hop = 20 at x = 0
    assert!((c.hop_height_t.unwrap() - 20.0).abs() < 100.0 * 3.0 * e);
    assert_eq!(c.regime, "saltation");
    assert_eq!(c.used, 5);
}

/// A run whose column is not steady (raw balance off by more than `BALANCE_LIMIT`) leaves the
/// τ_g(0) and Q fits, but its τ_f(z_s) enters the fluid estimate, which is the mean of the
/// transporting runs' τ_f(z_s) with the standard error of the mean.
#[test]
fn unsteady_runs_leave_the_tau_fit_and_the_fluid_estimate_is_the_mean() {
    use saltus_analysis::campaign::BALANCE_LIMIT;
    let tt = 0.0033;
    let mut recs = runs(2000.0, 10.0, tt, 1e-4, 20.0);
    let tf = [0.0031, 0.0035, 0.0034, 0.0032, 0.0033];
    for (r, t) in recs.iter_mut().zip(tf) {
        r.tau_f_surface = Some(t);
        r.balance = Some(0.05);
    }
    // the first run: its column still drains momentum, tau_g(0) far off
    recs[0].balance = Some(2.0 * BALANCE_LIMIT);
    recs[0].tau_g0 = Some(ValueErr {
        value: recs[0].theta * 1.5,
        error: Some(1e-4),
    });
    let a = analyze(&recs);
    let c = &a.conditions[0];
    assert_eq!(c.used, 4);
    assert!(a.runs[0].excluded.as_ref().unwrap().contains("not steady"));
    let t = c.tau_fit.unwrap();
    assert!(
        (t.theta_t - tt).abs() < 3.0 * t.theta_t_err.unwrap(),
        "{t:?}"
    );
    let f = c.fluid_fit.unwrap();
    assert_eq!(c.fluid_runs, 5);
    let mean = tf.iter().sum::<f64>() / 5.0;
    let sem = (tf.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 4.0 / 5.0).sqrt();
    assert!((f.theta_t - mean).abs() < 1e-15 && (f.theta_t_err.unwrap() - sem).abs() < 1e-15);
}

#[test]
fn ceased_runs_are_kept_out_of_the_fit() {
    let tt = 0.0033;
    let mut recs = runs(2000.0, 10.0, tt, 1e-4, 20.0);
    // near the threshold a finite box lost its transport: resting bed, tau_g(0) ~ tau
    let mut dead = recs[0].clone();
    dead.id = "dead".into();
    dead.theta = 1.1 * tt;
    dead.tau_g0 = Some(ValueErr {
        value: 1.1 * tt,
        error: Some(1e-5),
    });
    dead.q = Some(ValueErr {
        value: 1e-4,
        error: Some(1e-3),
    });
    recs.push(dead.clone());
    // another: its last quarter had almost no transport
    let mut dying = dead.clone();
    dying.id = "dying".into();
    dying.q = Some(ValueErr {
        value: 0.05,
        error: Some(0.001),
    });
    dying.q_last_quarter = Some(0.001);
    recs.push(dying);
    let a = analyze(&recs);
    let c = &a.conditions[0];
    assert_eq!((c.used, c.ceased), (5, 2));
    assert!((c.tau_fit.unwrap().theta_t - tt).abs() < 3e-4);
    let v = a.runs.iter().find(|v| v.id == "dead").unwrap();
    assert!(!v.used && v.ceased.as_deref().unwrap().contains("2 sigma"));
    let v = a.runs.iter().find(|v| v.id == "dying").unwrap();
    assert!(v.ceased.as_deref().unwrap().contains("of the window"));
    // were it used, the resting bed would pull tau_t towards 0
    let mut all = recs.clone();
    for r in &mut all {
        r.q_last_quarter = None;
        r.q = Some(ValueErr {
            value: 1.0,
            error: Some(0.01),
        });
    }
    let biased = analyze(&all).conditions[0].tau_fit.unwrap().theta_t;
    assert!(biased < c.tau_fit.unwrap().theta_t, "{biased}");
}

#[test]
fn disagreement_and_per_law_conditions() {
    let tt = 0.0033;
    // tau_g(0) biased low by 0.003 (as if tau_t were 0.0063) with tiny errors
    let mut recs = runs(2000.0, 10.0, tt, 1e-5, 20.0);
    for r in &mut recs {
        r.tau_g0.as_mut().unwrap().value -= 0.003;
    }
    // the same runs with another drag law form another condition
    let mut other = runs(2000.0, 10.0, tt, 1e-5, 20.0);
    for r in &mut other {
        r.id.push_str("_re6");
        r.drag = Some(drag(6.0, 0.0));
        r.d_star *= 2.0;
    }
    recs.extend(other);
    // interleave the two conditions: verdicts stay in record order
    let n = recs.len() / 2;
    let recs: Vec<RunRecord> = (0..n)
        .flat_map(|k| [recs[k].clone(), recs[n + k].clone()])
        .collect();
    let a = analyze(&recs);
    assert_eq!(a.conditions.len(), 2);
    for (v, r) in a.runs.iter().zip(&recs) {
        assert_eq!(v.id, r.id);
        assert_eq!(v.condition, r.condition_key());
    }
    let biased = a
        .conditions
        .iter()
        .find(|c| c.drag.contains("Re_c=24"))
        .unwrap();
    assert_eq!(biased.disagree, Some(true));
    let re6 = a
        .conditions
        .iter()
        .find(|c| c.drag.contains("Re_c=6"))
        .unwrap();
    assert_eq!(re6.disagree, Some(false));
    assert!((re6.d_star - 2.0 * biased.d_star).abs() < 1e-12);
}

#[test]
fn bedload_is_read_at_the_threshold_not_at_the_runs_theta() {
    // hop heights above 1 d at the runs' Theta, below 1 d extrapolated to Theta_t
    let recs = runs(2.65, 20.0, 0.1, 1e-3, 0.4);
    let a = analyze(&recs);
    let c = &a.conditions[0];
    assert!(
        a.runs
            .iter()
            .any(|v| v.regime.as_deref() == Some("saltation"))
    );
    assert_eq!(c.regime, "bedload", "{:?}", c.hop_height_t);
    assert!(c.z_bar_t.unwrap() > c.hop_height_t.unwrap());
}

#[test]
fn records_from_summaries_treat_missing_fields_as_unknown() {
    // running means: Q = 1 for 3/4 of the window, then 0.02 (instantaneous)
    let recs: Vec<_> = (1..=8)
        .map(|k| {
            let t = 10.0 * k as f64;
            let q = if k <= 6 {
                1.0
            } else {
                (60.0 + 0.02 * (t - 60.0)) / t
            };
            json!({"time": t, "averaged": t, "Q": q})
        })
        .collect();
    let v = json!({
        "status": "finished",
        "scene": {"seed": 3},
        "condition": {"s": {"value": 2000.0}, "Ga": {"value": 10.0}, "Theta": {"value": 0.05},
                      "d_plus": {"value": 0.368}},
        "results": {"Q": {"value": 0.7, "error": 0.01}, "tau_g0": {"value": 0.04, "error": null},
                    "hop_height": {"value": 12.0}},
        "error_vs_time": recs,
    });
    let r = RunRecord::from_summary("x", &v).unwrap();
    assert_eq!(r.seed, Some(3));
    assert_eq!(r.drag, None);
    assert_eq!(r.stationary, None);
    assert_eq!(r.tau_g0.unwrap().error, None);
    assert!((r.d_star - 2000f64.sqrt() * 0.368).abs() < 1e-12);
    // the tail from the record nearest to 0.8 x 80 = 64 (t = 60) to 80: mean 0.02
    assert!(
        (r.q_last_quarter.unwrap() - 0.02).abs() < 1e-12,
        "{:?}",
        r.q_last_quarter
    );
    assert!(r.ceased().unwrap().contains("of the window"));
    // drag and stationarity when reported
    let mut v2 = v.clone();
    v2["drag"] = json!({"law": "spherical", "re_c": {"value": 96.0}, "cd_inf": {"value": 0.0},
                        "re_c_effective": {"value": 96.0}});
    v2["equilibration"] = json!({"stationary": false});
    let r2 = RunRecord::from_summary("y", &v2).unwrap();
    assert!((r2.d_star - 0.5 * r.d_star).abs() < 1e-12);
    assert_eq!(r2.stationary, Some(false));
    let a = analyze(&[r2]);
    assert_eq!(a.runs[0].excluded.as_deref(), Some("never stationary"));
    // a summary without a condition is an error naming the field
    let e = RunRecord::from_summary("z", &json!({"status": "finished"})).unwrap_err();
    assert!(e.to_string().contains('s'));
}

/// `timeseries.csv` as a run writes it (crates/coupling/src/output.rs): t, Q, Q+, tau_g0, M0.
fn timeseries_csv(n: usize, q: impl Fn(f64) -> f64) -> String {
    let mut s = String::from(
        "t [sqrt(d/g~)],Q [rho_p d sqrt(g~ d)],Q+ [rho_p nu],tau_g0 [rho_p g~ d],M0 [rho_p d]\n",
    );
    for k in 0..n {
        let t = 100.0 + 0.5 * k as f64;
        s += &format!("{t},{},{},{},{}\n", q(t), 99.0, 0.01 + 1e-4 * t, 2.0 * q(t));
    }
    s
}

/// A window takes exactly the samples with t0 <= t <= t1 (both ends included): here
/// Q = t - 100 over t = 100, 100.5, ..., so the window 110:125.5 holds the 32 samples
/// Q = 10, 10.5, ..., 25.5 with mean 17.75 and M0 = 2 Q with mean 35.5 exactly.
#[test]
fn a_window_averages_exactly_its_samples() {
    let series = TimeSeries::parse(&timeseries_csv(200, |t| t - 100.0)).unwrap();
    assert_eq!(series.t.len(), 200);
    let mut rec = runs(2000.0, 10.0, 0.01, 1e-4, 5.0).remove(0);
    rec.stationary = Some(true);
    rec.rewindow(&series, 110.0, 125.5, false).unwrap();
    let q = rec.q.unwrap();
    assert_eq!(q.value, 17.75);
    assert_eq!(rec.m0, Some(35.5));
    let tg = rec.tau_g0.unwrap();
    assert!((tg.value - (0.01 + 1e-4 * 117.75)).abs() < 1e-15, "{tg:?}");
    // the error is the blocking estimate of exactly these samples
    let inside: Vec<f64> = (0..32).map(|k| 10.0 + 0.5 * k as f64).collect();
    let (_, e) = saltus_analysis::stats::batch_means_converged(&inside).unwrap();
    assert_eq!(q.error, Some(e));
    assert_eq!(
        rec.window,
        Some(Window {
            t0: 110.0,
            t1: 125.5,
            origin: 0.0,
            from_start: false
        })
    );
    assert_eq!(rec.t_stationary, Some(110.0));
    assert_eq!(rec.averaged_kept, Some(15.5));
    // the runs' own stationarity test over the window's samples: a ramp drifts
    assert_eq!(rec.stationary, Some(false));
    // the last 20 % of 32 samples (6.4, rounded to 6): Q = 23, 23.5, ..., 25.5, mean 24.25
    assert_eq!(rec.q_last_quarter, Some(24.25));
    assert_eq!(rec.ceased_reported, Some(false));
    // counted from the run's start of averaging (its first sample): the same samples for a
    // run starting at t = 100 and for one whose bed settled 37 later
    let mut later = series.clone();
    later.t.iter_mut().for_each(|t| *t += 37.0);
    for (s, origin) in [(&series, 100.0), (&later, 137.0)] {
        let mut r = runs(2000.0, 10.0, 0.01, 1e-4, 5.0).remove(0);
        r.rewindow(s, 10.0, 25.5, true).unwrap();
        assert_eq!(r.q, rec.q);
        assert_eq!(r.window.unwrap().origin, origin);
    }
    // samples a little off the grid (within dt/2 of it in a run) are the same samples
    for shift in [0.01, -0.01] {
        let mut off = series.clone();
        off.t.iter_mut().for_each(|t| *t += shift);
        let mut r = runs(2000.0, 10.0, 0.01, 1e-4, 5.0).remove(0);
        r.rewindow(&off, 110.0, 125.5, false).unwrap();
        assert_eq!(r.q, rec.q);
    }
    // a series that does not cover the whole window is refused, at either end
    let short = TimeSeries::parse(&timeseries_csv(25, |t| t - 100.0)).unwrap(); // t <= 112
    // (samples every 0.5: the window may start up to 0.5 before the first and end up to 0.5
    // after the last; 99.4 and 112.6 are 0.6 out)
    for (t0, t1) in [(110.0, 125.5), (90.0, 111.0), (99.4, 112.0), (100.0, 112.6)] {
        let e = rec.rewindow(&short, t0, t1, false).unwrap_err().to_string();
        assert!(
            e.contains("covers t = 100-112, not the whole window"),
            "{t0}:{t1}: {e}"
        );
    }
    // ... while a window within one sampling interval of its ends is covered
    rec.rewindow(&short, 99.6, 112.4, false).unwrap();
}

/// A window whose tail has no transport is flagged as ceased by the one definition
/// (`transport_ceased`), which keeps a run out of the fits
/// (`ceased_runs_are_kept_out_of_the_fit`); bad windows are refused, saying what is wrong.
#[test]
fn a_window_reports_cessation_and_refuses_bad_windows() {
    let series =
        TimeSeries::parse(&timeseries_csv(100, |t| if t < 130.0 { 1.0 } else { 0.0 })).unwrap();
    let mut rec = runs(2000.0, 10.0, 0.01, 1e-4, 5.0).remove(0);
    rec.rewindow(&series, 100.0, 139.0, false).unwrap();
    assert_eq!(rec.ceased_reported, Some(true));
    for (t0, t1) in [(120.0, 110.0), (110.0, f64::NAN), (140.0, 140.0)] {
        let e = rec
            .rewindow(&series, t0, t1, false)
            .unwrap_err()
            .to_string();
        assert!(e.contains("window") && e.contains("t0 < t1"), "{e}");
    }
    // 15 samples: t = 100 ... 107
    let e = rec
        .rewindow(&series, 100.0, 107.0, false)
        .unwrap_err()
        .to_string();
    assert!(e.contains("= 15") && e.contains("at least 16"), "{e}");
    // 16 are enough
    rec.rewindow(&series, 100.0, 107.5, false).unwrap();
    assert_eq!(rec.averaged_kept, Some(7.5));
    // a non-finite sample inside the window is an error, not a NaN mean
    let mut holed = series.clone();
    holed.q[30] = f64::NAN;
    let e = rec
        .rewindow(&holed, 100.0, 139.0, false)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("line 32") && e.contains("Q = NaN at t = 115") && e.contains("must be finite"),
        "{e}"
    );
    // ... and outside it does not matter
    rec.rewindow(&holed, 116.0, 139.0, false).unwrap();
    // a gap inside the window (samples t = 120 ... 122.5 missing)
    let mut gapped = series.clone();
    for x in [
        &mut gapped.t,
        &mut gapped.q,
        &mut gapped.tau_g0,
        &mut gapped.m0,
    ] {
        x.drain(40..46);
    }
    let e = rec
        .rewindow(&gapped, 100.0, 139.0, false)
        .unwrap_err()
        .to_string();
    assert!(e.contains("gap from t = 119.5 to 123"), "{e}");
    // a series shorter than any window
    let tiny = TimeSeries::parse(&timeseries_csv(15, |_| 1.0)).unwrap();
    let e = rec
        .rewindow(&tiny, 100.0, 107.0, false)
        .unwrap_err()
        .to_string();
    assert!(e.contains("only 15 samples"), "{e}");
}

/// Malformed series are refused with the line and what is wrong.
#[test]
fn malformed_timeseries_are_refused_with_the_line() {
    let good = timeseries_csv(3, |_| 1.0);
    let e = TimeSeries::parse("").unwrap_err().to_string();
    assert!(e.contains("empty"), "{e}");
    let e = TimeSeries::parse("t [s],Q [x]\n1,2\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("tau_g0"), "{e}");
    let bad = good.replacen("100.5,1,", "100.5,x,", 1);
    let e = TimeSeries::parse(&bad).unwrap_err().to_string();
    assert!(e.contains("line 3") && e.contains("not a number"), "{e}");
    let e = TimeSeries::parse(&good.replacen("100.5,", "NaN,", 1))
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 3") && e.contains("not finite"), "{e}");
    let back = good.replacen("101,", "100.5,", 1);
    let e = TimeSeries::parse(&back).unwrap_err().to_string();
    assert!(e.contains("line 4") && e.contains("does not follow"), "{e}");
}

/// A run stopped after the window (`saltus run --until`, status "interrupted", or by an
/// output it could not write, "failed") is used in the fits once it is re-averaged over a
/// window it covers, and not before; an unstable run never is.
#[test]
fn windowed_runs_stopped_after_the_window_enter_the_fits() {
    let used =
        |recs: &[RunRecord]| -> Vec<bool> { analyze(recs).runs.iter().map(|r| r.used).collect() };
    let mut recs = runs(2000.0, 10.0, 0.0036, 1e-4, 5.0);
    assert_eq!(used(&recs), vec![true; 5]);
    recs[2].status = "interrupted".into();
    recs[3].status = "unstable".into();
    // stopped by an output it could not write (resumable)
    recs[4].status = "failed".into();
    assert_eq!(used(&recs), vec![true, true, false, false, false]);
    // a stationary series around each run's own Q and tau_g(0) (pseudo-noise of 1 %)
    for r in recs.iter_mut().skip(2) {
        let (q, tg) = (r.q.unwrap().value, r.tau_g0.unwrap().value);
        let mut text = String::from(
            "t [sqrt(d/g~)],Q [rho_p d sqrt(g~ d)],Q+ [rho_p nu],tau_g0 [rho_p g~ d],M0 [rho_p d]\n",
        );
        for k in 0..400 {
            let e = 1.0 + 0.01 * noise(k);
            text += &format!("{},{},0,{},1\n", 100.0 + 0.5 * k as f64, q * e, tg * e);
        }
        let series = TimeSeries::parse(&text).unwrap();
        r.rewindow(&series, 120.0, 280.0, false).unwrap();
        assert_eq!(r.stationary, Some(true), "{r:?}");
    }
    assert_eq!(used(&recs), vec![true, true, true, false, true]);
}

/// The window is averaged whole, so it is tested whole: a window whose first 30 % is a
/// transient (Q = 2, then 1 with 1 % noise) is not stationary over the window, although the
/// runs' own detection, which may drop a transient, finds the rest stationary.
#[test]
fn a_window_with_a_transient_is_not_stationary() {
    let mut text = String::from(
        "t [sqrt(d/g~)],Q [rho_p d sqrt(g~ d)],Q+ [rho_p nu],tau_g0 [rho_p g~ d],M0 [rho_p d]\n",
    );
    for k in 0..400 {
        let q = if k < 120 { 2.0 } else { 1.0 } + 0.01 * noise(k);
        text += &format!("{},{q},0,0.01,1\n", 100.0 + 0.5 * k as f64);
    }
    let series = TimeSeries::parse(&text).unwrap();
    let detected = saltus_analysis::equilibrium::detect(&series.q).unwrap();
    assert!(detected.stationary && detected.start >= 120, "{detected:?}");
    let mut rec = runs(2000.0, 10.0, 0.01, 1e-4, 5.0).remove(0);
    rec.rewindow(&series, 100.0, 299.5, false).unwrap();
    assert_eq!(rec.stationary, Some(false));
    // from the end of the transient on, it is
    rec.rewindow(&series, 160.0, 299.5, false).unwrap();
    assert_eq!(rec.stationary, Some(true));
}
