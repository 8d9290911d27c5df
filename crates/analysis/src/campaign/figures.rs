//! Figures of a campaign analysis (PNG and SVG): u*t+ against D*, the Q collapses, the
//! phase space and the drag-law experiments.

use super::*;

impl CampaignAnalysis {
    /// The campaign figures: (file stem, figure).
    pub fn figures(&self, records: &[RunRecord]) -> Vec<(&'static str, Figure)> {
        let mut out = Vec::new();
        let (d_lo, d_hi) = self
            .conditions
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), c| {
                (a.min(c.d_star), b.max(c.d_star))
            });
        let (d_lo, d_hi) = if d_lo.is_finite() {
            ((d_lo / 2.0).min(4.0), (d_hi * 2.0).max(100.0))
        } else {
            (4.0, 100.0)
        };
        let curve = |law: ThresholdLaw| -> Vec<(f64, f64)> {
            (0..=100)
                .map(|k| {
                    let d = d_lo * (d_hi / d_lo).powf(k as f64 / 100.0);
                    (d, law.saltation(d))
                })
                .collect()
        };
        let seed_curves = || {
            vec![
                Series {
                    label: "seed (Ut), simulations (16, 1.6)".into(),
                    points: curve(ThresholdLaw::SIMULATIONS),
                    color: Some(2),
                    ..Default::default()
                },
                Series {
                    label: "seed (Ut), experiments (18, 2.3)".into(),
                    points: curve(ThresholdLaw::EXPERIMENTS),
                    dashed: true,
                    color: Some(3),
                    ..Default::default()
                },
            ]
        };
        let pts = |f: fn(&ConditionResult) -> Option<Threshold>| -> (Vec<(f64, f64)>, Vec<f64>) {
            self.conditions
                .iter()
                .filter_map(|c| {
                    let t = f(c)?;
                    Some((
                        (c.d_star, t.ustar_t_plus?),
                        t.ustar_t_plus_err.unwrap_or(f64::NAN),
                    ))
                })
                .unzip()
        };
        let (tp, te) = pts(|c| c.tau_fit);
        let (qp, qe) = pts(|c| c.q_fit);
        let (fp, fe) = pts(|c| c.fluid_fit);
        let mut s = vec![
            Series {
                label: "tau_g(0) = tau - tau_t (slope 1)".into(),
                points: tp,
                y_errors: te,
                markers: true,
                color: Some(0),
                ..Default::default()
            },
            Series {
                label: "Q(Theta) extrapolation".into(),
                points: qp,
                y_errors: qe,
                markers: true,
                color: Some(1),
                ..Default::default()
            },
            Series {
                label: "fluid stress at the bed surface tau_f(z_s)".into(),
                points: fp,
                y_errors: fe,
                markers: true,
                color: Some(4),
                ..Default::default()
            },
        ];
        s.extend(seed_curves());
        out.push((
            "ut_vs_dstar",
            Figure {
                title: "cessation threshold".into(),
                x_label: "D* of the drag law [1]".into(),
                y_label: "u*t+ [1]".into(),
                log_x: true,
                log_y: true,
                series: s,
                ..Default::default()
            },
        ));
        // the Q collapse, with each condition's Theta_t (tau fit, else Q fit)
        let theta_t: BTreeMap<&str, f64> = self
            .conditions
            .iter()
            .filter_map(|c| {
                let t = c.tau_fit.filter(|t| t.theta_t > 0.0).or(c.q_fit)?.theta_t;
                Some((c.key.as_str(), t))
            })
            .collect();
        let mut col: Vec<(f64, f64, f64)> = Vec::new(); // (x, y, f_s)
        for (v, r) in self.runs.iter().zip(records) {
            if let (true, Some(q), Some(t)) = (v.used, r.q, theta_t.get(v.condition.as_str()))
                && r.theta > *t
                && q.value > 0.0
            {
                col.push((r.theta - t, r.s.powf(-1.0 / 3.0) * q.value, f_s(r.s)));
            }
        }
        let xs: Vec<f64> = col.iter().map(|p| p.0).filter(|x| *x > 0.0).collect();
        let (x0, x1) = xs
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(*x), b.max(*x)));
        let law_curve = |c2: f64| -> Vec<(f64, f64)> {
            if !x0.is_finite() {
                return Vec::new();
            }
            (0..=60)
                .map(|k| {
                    let x = x0 / 2.0 * (4.0 * x1 / x0).powf(k as f64 / 60.0);
                    (x, 1.7 * x + c2 * x * x)
                })
                .collect()
        };
        out.push((
            "q_collapse",
            Figure {
                title: "transport rate collapse, eq. (Q)".into(),
                x_label: "Theta - Theta_t [1]".into(),
                y_label: "s^(-1/3) Q+/d+^(3/2) [1]".into(),
                log_x: true,
                log_y: true,
                series: vec![
                    Series {
                        label: "saltus runs".into(),
                        points: col.iter().map(|p| (p.0, p.1)).collect(),
                        markers: true,
                        color: Some(0),
                        ..Default::default()
                    },
                    Series {
                        label: "(Q): 1.7 x + 12 x^2".into(),
                        points: law_curve(12.0),
                        color: Some(1),
                        ..Default::default()
                    },
                ],
                ..Default::default()
            },
        ));
        let law_general: Vec<(f64, f64)> = law_curve(0.0)
            .into_iter()
            .map(|(x, _)| (x, 1.7 * x + 13.0 * x * x))
            .collect();
        out.push((
            "q_collapse_general",
            Figure {
                title: "transport rate collapse with f_s, eq. (Qgeneral)".into(),
                x_label: "f_s (Theta - Theta_t) [1]".into(),
                y_label: "f_s s^(-1/3) Q+/d+^(3/2) [1]".into(),
                log_x: true,
                log_y: true,
                series: vec![
                    Series {
                        label: "saltus runs".into(),
                        points: col.iter().map(|p| (p.2 * p.0, p.2 * p.1)).collect(),
                        markers: true,
                        color: Some(0),
                        ..Default::default()
                    },
                    Series {
                        label: "(Qgeneral): 1.7 X + 13 X^2".into(),
                        points: law_general,
                        color: Some(1),
                        ..Default::default()
                    },
                ],
                ..Default::default()
            },
        ));
        // phase space: each run at its (s, Ga), by the regime of its condition
        let regime_of: BTreeMap<&str, &str> = self
            .conditions
            .iter()
            .map(|c| (c.key.as_str(), c.regime.as_str()))
            .collect();
        let mut by_regime: BTreeMap<&str, Vec<(f64, f64)>> = BTreeMap::new();
        for (v, r) in self.runs.iter().zip(records) {
            let reg = regime_of
                .get(v.condition.as_str())
                .copied()
                .unwrap_or("unknown");
            by_regime.entry(reg).or_default().push((r.s, r.ga));
        }
        out.push((
            "phase_space",
            Figure {
                title: "phase space: regime near the threshold".into(),
                x_label: "s [1]".into(),
                y_label: "Ga [1]".into(),
                log_x: true,
                log_y: true,
                series: by_regime
                    .into_iter()
                    .enumerate()
                    .map(|(k, (reg, p))| Series {
                        label: reg.to_string(),
                        points: p,
                        markers: true,
                        color: Some(k),
                        ..Default::default()
                    })
                    .collect(),
                ..Default::default()
            },
        ));
        // drag experiments: u*t+ against the D* of each law
        type PointsWithErrors = (Vec<(f64, f64)>, Vec<f64>);
        let mut by_drag: BTreeMap<String, PointsWithErrors> = BTreeMap::new();
        for c in &self.conditions {
            for (which, t) in [("tau_g(0) fit", c.tau_fit), ("tau_f(z_s)", c.fluid_fit)] {
                if let Some(t) = t
                    && let Some(u) = t.ustar_t_plus
                {
                    let e = by_drag.entry(format!("{} ({which})", c.drag)).or_default();
                    e.0.push((c.d_star, u));
                    e.1.push(t.ustar_t_plus_err.unwrap_or(f64::NAN));
                }
            }
        }
        let mut ds: Vec<Series> = by_drag
            .into_iter()
            .enumerate()
            .map(|(k, (label, (p, e)))| Series {
                label: label.to_string(),
                points: p,
                y_errors: e,
                markers: true,
                color: Some(k + 4),
                ..Default::default()
            })
            .collect();
        ds.extend(seed_curves());
        out.push((
            "drag_experiments",
            Figure {
                title: "drag-law experiments: threshold against the law's D*".into(),
                x_label: "D* = sqrt(24 s/Re_c) d+ [1]".into(),
                y_label: "u*t+ [1]".into(),
                log_x: true,
                log_y: true,
                series: ds,
                ..Default::default()
            },
        ));
        out
    }

    /// Writes every figure as PNG and SVG into `dir`; a figure without data is skipped and
    /// named in the returned list.
    pub fn write_figures(
        &self,
        records: &[RunRecord],
        dir: &Path,
    ) -> Result<Vec<String>, AnalysisError> {
        let mut skipped = Vec::new();
        for (stem, fig) in self.figures(records) {
            let positive =
                |s: &&crate::plot::Series| s.points.iter().any(|p| p.0 > 0.0 && p.1 > 0.0);
            // the laws' curves are drawn even without simulated points (a partial campaign
            // still shows where its points will go); nothing drawable at all is skipped
            if !fig.series.iter().any(|s| positive(&s)) {
                skipped.push(format!("{stem}: no data"));
                continue;
            }
            if !fig
                .series
                .iter()
                .filter(|s| s.markers)
                .any(|s| positive(&s))
            {
                skipped.push(format!("{stem}: no simulated points yet (the laws only)"));
            }
            fig.save_png(&dir.join(format!("{stem}.png")), (900, 640))?;
            fig.save_svg(&dir.join(format!("{stem}.svg")), (900, 640))?;
        }
        Ok(skipped)
    }
}
