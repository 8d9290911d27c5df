//! Tables of a campaign analysis: `thresholds.{csv,json}` and `runs.{csv,json}` (units in
//! the headers).

use super::*;

fn o(v: Option<f64>) -> String {
    v.map_or(String::new(), |v| format!("{v}"))
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn vu(v: Option<f64>, unit: &str) -> Value {
    v.map_or(Value::Null, |v| json!({"value": v, "unit": unit}))
}

fn thr_json(t: &Option<Threshold>) -> Value {
    t.map_or(Value::Null, |t| {
        json!({
            "Theta_t": {"value": t.theta_t, "error": t.theta_t_err, "unit": "1 (= tau_t in rho_p g~ d)"},
            "u_star_t_plus": {"value": t.ustar_t_plus, "error": t.ustar_t_plus_err, "unit": "(g~ nu)^(1/3)"},
        })
    })
}

impl CampaignAnalysis {
    /// `thresholds.csv`: one line per condition (units in the header).
    pub fn thresholds_csv(&self) -> String {
        let mut t = String::from(
            "condition,s,Ga,Kn,drag,d_plus,D_star,runs,used,ceased,tau_t [rho_p g~ d],tau_t_err [rho_p g~ d],u*t+_tau [(g~ nu)^(1/3)],u*t+_tau_err,free_slope,free_slope_err,tau_t_free [rho_p g~ d],tau_t_free_err,Theta_t_Q,Theta_t_Q_err,u*t+_Q [(g~ nu)^(1/3)],u*t+_Q_err,tau_t_fluid [rho_p g~ d],tau_t_fluid_err,u*t+_fluid [(g~ nu)^(1/3)],u*t+_fluid_err,fluid_runs,disagree,Theta_t_predicted,u*t+_predicted,hop_height_t [d],z_bar_t [d],regime\n",
        );
        for c in &self.conditions {
            let tf = c.tau_fit;
            let qf = c.q_fit;
            let fs = c.free_slope;
            let _ = writeln!(
                t,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                csv_field(&c.key),
                c.s,
                c.ga,
                o(c.kn),
                csv_field(&c.drag),
                c.d_plus,
                c.d_star,
                c.runs,
                c.used,
                c.ceased,
                o(tf.map(|t| t.theta_t)),
                o(tf.and_then(|t| t.theta_t_err)),
                o(tf.and_then(|t| t.ustar_t_plus)),
                o(tf.and_then(|t| t.ustar_t_plus_err)),
                o(fs.map(|f| f.slope)),
                o(fs.and_then(|f| f.slope_err)),
                o(fs.map(|f| f.threshold.theta_t)),
                o(fs.and_then(|f| f.threshold.theta_t_err)),
                o(qf.map(|t| t.theta_t)),
                o(qf.and_then(|t| t.theta_t_err)),
                o(qf.and_then(|t| t.ustar_t_plus)),
                o(qf.and_then(|t| t.ustar_t_plus_err)),
                o(c.fluid_fit.map(|t| t.theta_t)),
                o(c.fluid_fit.and_then(|t| t.theta_t_err)),
                o(c.fluid_fit.and_then(|t| t.ustar_t_plus)),
                o(c.fluid_fit.and_then(|t| t.ustar_t_plus_err)),
                c.fluid_runs,
                c.disagree
                    .map_or(String::new(), |d| if d { "yes" } else { "no" }.into()),
                c.predicted.theta_t,
                o(c.predicted.ustar_t_plus),
                o(c.hop_height_t),
                o(c.z_bar_t),
                c.regime
            );
        }
        t
    }

    /// `thresholds.json`: every number with its unit.
    pub fn thresholds_json(&self) -> Value {
        let conds: Vec<Value> = self
            .conditions
            .iter()
            .map(|c| {
                json!({
                    "condition": c.key, "s": vu(Some(c.s), "1"), "Ga": vu(Some(c.ga), "1"),
                    "Kn": vu(c.kn, "1"), "drag": c.drag, "d_plus": vu(Some(c.d_plus), "1"),
                    "D_star": vu(Some(c.d_star), "1"), "runs": c.runs, "used": c.used, "ceased": c.ceased,
                    "tau_fit_slope_1": thr_json(&c.tau_fit),
                    "free_slope": c.free_slope.map_or(Value::Null, |f| json!({
                        "slope": {"value": f.slope, "error": f.slope_err, "unit": "1"},
                        "intercept": {"value": f.intercept, "unit": "rho_p g~ d"},
                        "threshold": thr_json(&Some(f.threshold)),
                    })),
                    "Q_fit": thr_json(&c.q_fit),
                    "fluid_stress_at_surface": thr_json(&c.fluid_fit),
                    "fluid_runs": c.fluid_runs,
                    "fluid_definition": "tau_t = mean over the finished runs with transport (stationary in Q or not) of the time-averaged fluid shear stress at the bed surface tau_f(z_s) (eq. (taug) as tau_f(0) = tau_t); error: standard error of the mean across runs",
                    "disagree": c.disagree,
                    "disagree_definition": format!("|Theta_t(tau) - Theta_t(Q)| > {DISAGREE_SIGMAS} x combined standard error"),
                    "predicted_Utgeneral_16_1.6": thr_json(&Some(c.predicted)),
                    "hop_height_t": vu(c.hop_height_t, "d (mean v_z^2/g~ at the threshold)"),
                    "z_bar_t": vu(c.z_bar_t, "d"),
                    "regime": c.regime, "regime_basis": c.regime_basis,
                })
            })
            .collect();
        json!({"format": "saltus-campaign-thresholds", "version": 1, "conditions": conds})
    }

    /// `runs.csv`: one line per run with its verdict. The last two columns name the common
    /// window of `saltus analyze --window` ([`RunRecord::window`]) when the line was
    /// re-averaged over it, as simulated times from and to (√(d/g̃)); they are empty for a
    /// line averaged over the run's own window, which `t_stationary` and `averaged_kept`
    /// describe. On a re-averaged line, `Q`, `tau_g0` (with their errors), `stationary` and
    /// the cessation verdict are the window's, and `t_stationary` and `averaged_kept` hold
    /// the window's first sample and the span to its last ([`RunRecord::rewindow`]);
    /// `hop_height`, `z_bar`, `tau_f_surface` and `raw_balance` stay the run's own, over the
    /// window its `summary.json` names.
    pub fn runs_csv(&self, records: &[RunRecord]) -> String {
        let mut t = String::from(
            "id,condition,s,Ga,Theta,D_star,status,stationary,Q [rho_p d sqrt(g~ d)],Q_err,tau_g0 [rho_p g~ d],tau_g0_err,hop_height [d],z_bar [d],tau_f_surface [rho_p g~ d],raw_balance [1],t_stationary [sqrt(d/g~)],averaged_kept [sqrt(d/g~)],wall [s],regime_at_Theta,ceased,used,excluded,window_from [sqrt(d/g~)],window_to [sqrt(d/g~)]\n",
        );
        for (v, r) in self.runs.iter().zip(records) {
            let _ = writeln!(
                t,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                r.id,
                csv_field(&v.condition),
                r.s,
                r.ga,
                r.theta,
                r.d_star,
                r.status,
                r.stationary.map_or(String::new(), |s| s.to_string()),
                o(r.q.map(|q| q.value)),
                o(r.q.and_then(|q| q.error)),
                o(r.tau_g0.map(|q| q.value)),
                o(r.tau_g0.and_then(|q| q.error)),
                o(r.hop_height),
                o(r.z_bar),
                o(r.tau_f_surface),
                o(r.balance),
                o(r.t_stationary),
                o(r.averaged_kept),
                o(r.wall),
                v.regime.clone().unwrap_or_default(),
                csv_field(v.ceased.as_deref().unwrap_or("")),
                v.used,
                csv_field(v.excluded.as_deref().unwrap_or("")),
                o(r.window.map(|w| w.origin + w.t0)),
                o(r.window.map(|w| w.origin + w.t1)),
            );
        }
        t
    }

    /// Writes `thresholds.{csv,json}` and `runs.{csv,json}` into `dir` (atomically).
    pub fn write_tables(&self, records: &[RunRecord], dir: &Path) -> Result<(), AnalysisError> {
        let io = |p: &Path, e: std::io::Error| AnalysisError::Io {
            path: p.display().to_string(),
            reason: e.to_string(),
        };
        std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
        let write = |name: &str, text: String| -> Result<(), AnalysisError> {
            let p = dir.join(name);
            let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
            std::fs::write(&tmp, text).map_err(|e| io(&tmp, e))?;
            std::fs::rename(&tmp, &p).map_err(|e| io(&p, e))
        };
        write("thresholds.csv", self.thresholds_csv())?;
        write(
            "thresholds.json",
            serde_json::to_string_pretty(&self.thresholds_json()).unwrap_or_default() + "\n",
        )?;
        write("runs.csv", self.runs_csv(records))?;
        let runs: Vec<Value> = self
            .runs
            .iter()
            .map(|v| serde_json::to_value(v).unwrap_or(Value::Null))
            .collect();
        write(
            "runs.json",
            serde_json::to_string_pretty(
                &json!({"format": "saltus-campaign-runs", "version": 1, "runs": runs}),
            )
            .unwrap_or_default()
                + "\n",
        )?;
        Ok(())
    }
}
