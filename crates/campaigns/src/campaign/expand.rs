//! The deterministic expansion of a campaign into runs: the product of rows and axes,
//! each point applied to the base scene, validated, sized and named.

use std::collections::BTreeMap;
use std::path::Path;

use saltus_coupling::output::d_star_of_drag;
use saltus_coupling::{EnvironmentSpec, Scene};
use saltus_dem_core::ContactChoice;
use saltus_drag_laws::DragModel;

use super::{AXIS_ORDER, AxisValue, Campaign, Condition, Expansion, MAX_RUNS, Point, Run};
use crate::CampaignError;
use crate::sizing::Sizing;

/// Expands a campaign into its runs (deterministic). `campaign_dir` resolves a base scene
/// file. Every run's scene is validated; any error stops the expansion before a run starts.
pub fn expand(c: &Campaign, campaign_dir: &Path) -> Result<Expansion, CampaignError> {
    c.sizing.validate()?;
    let base = c.base_scene(campaign_dir)?;
    // axes in order, each as (name, values)
    let mut axes: Vec<(&'static str, Vec<AxisValue>)> = Vec::new();
    let a = &c.axes;
    for name in AXIS_ORDER {
        let field = format!("axes.{name}");
        let vals: Option<Vec<AxisValue>> = match name {
            "drag" => match &a.drag {
                Some(v) if v.is_empty() => {
                    return Err(CampaignError::Invalid {
                        field,
                        value: "[]".into(),
                        allowed: "an axis needs at least one value".into(),
                    });
                }
                Some(v) => Some(v.iter().map(|d| AxisValue::Drag(*d)).collect()),
                None => None,
            },
            "seed" => match &a.seed {
                Some(v) if v.is_empty() => {
                    return Err(CampaignError::Invalid {
                        field,
                        value: "[]".into(),
                        allowed: "an axis needs at least one value".into(),
                    });
                }
                Some(v) => Some(v.iter().map(|s| AxisValue::Seed(*s)).collect()),
                None => None,
            },
            n => {
                let v = match n {
                    "s" => &a.s,
                    "ga" => &a.ga,
                    "knudsen" => &a.knudsen,
                    "re_c" => &a.re_c,
                    "cd_inf" => &a.cd_inf,
                    "theta" => &a.theta,
                    "theta_over_threshold" => &a.theta_over_threshold,
                    "stiffness" => &a.stiffness,
                    "young" => &a.young,
                    "restitution" => &a.restitution,
                    _ => &a.friction,
                };
                match v {
                    Some(v) => Some(v.expand(&field)?.into_iter().map(AxisValue::F).collect()),
                    None => None,
                }
            }
        };
        if let Some(v) = vals {
            axes.push((name, v));
        }
    }
    let rows: Vec<(String, Point)> = if c.rows.is_empty() {
        vec![(String::new(), Point::default())]
    } else {
        c.rows
            .iter()
            .enumerate()
            .map(|(i, p)| (format!("rows[{i}]"), p.clone()))
            .collect()
    };
    // conflicts: a parameter set by a row and by an axis
    for (label, row) in &rows {
        for (name, _) in &axes {
            if row.is_set(name) {
                return Err(CampaignError::Invalid {
                    field: format!("{label}.{name}"),
                    value: row.describe(),
                    allowed: format!(
                        "{name} is also an axis; set it in the rows or in axes, not both"
                    ),
                });
            }
        }
    }
    let total = axes
        .iter()
        .try_fold(1usize, |acc, (_, v)| acc.checked_mul(v.len()))
        .unwrap_or(usize::MAX);
    if total.saturating_mul(rows.len()) > MAX_RUNS {
        return Err(CampaignError::Invalid {
            field: "axes".into(),
            value: format!(
                "{} rows x {} axis combinations = {} runs",
                rows.len(),
                total,
                total.saturating_mul(rows.len())
            ),
            allowed: format!("at most {MAX_RUNS} runs per campaign (split it into several)"),
        });
    }
    let mut runs = Vec::new();
    let mut warnings = Vec::new();
    let mut seen: BTreeMap<String, String> = BTreeMap::new();
    for (label, row) in &rows {
        for k in 0..total {
            let mut p = row.clone();
            let mut rem = k;
            let mut idx = vec![0usize; axes.len()];
            for (j, (_, v)) in axes.iter().enumerate().rev() {
                idx[j] = rem % v.len();
                rem /= v.len();
            }
            let mut parts = Vec::new();
            for (j, (name, v)) in axes.iter().enumerate() {
                p.set(name, v[idx[j]]);
                parts.push(format!("{name}[{}]", idx[j]));
            }
            let origin = match (label.is_empty(), parts.is_empty()) {
                (true, true) => "the base scene".to_string(),
                (true, false) => format!("axes {}", parts.join(" ")),
                (false, true) => label.clone(),
                (false, false) => format!("{label} x axes {}", parts.join(" ")),
            };
            let run = make_run(&base, &p, &c.sizing, &origin, &mut warnings)?;
            if let Some(first) = seen.insert(run.id.clone(), origin.clone()) {
                return Err(CampaignError::Duplicate {
                    id: run.id,
                    first,
                    second: origin,
                });
            }
            runs.push(run);
        }
    }
    let mut sorted: Vec<(&str, String)> = runs
        .iter()
        .map(|r| (r.id.as_str(), r.scene.to_ron()))
        .collect();
    sorted.sort();
    let mut all = String::new();
    for (id, scene) in sorted {
        all.push_str(id);
        all.push('\n');
        all.push_str(&scene);
        all.push('\n');
    }
    Ok(Expansion {
        name: c.name.clone(),
        runs,
        warnings,
        hash: crate::sha256(&all),
    })
}

/// A compact number for ids: 10 significant digits in the shortest form, exponent form
/// outside [1e-3, 1e5). (Values equal to 10 digits give the same id: a duplicate run.)
pub fn id_number(x: f64) -> String {
    let x: f64 = format!("{x:.9e}").parse().unwrap_or(x);
    let a = x.abs();
    let t = if x != 0.0 && !(1e-3..1e5).contains(&a) {
        format!("{x:e}")
    } else {
        format!("{x}")
    };
    t.replace('+', "")
}

fn drag_tag(d: Option<&DragModel>) -> String {
    match d {
        None => "noflow".into(),
        Some(DragModel::Spherical(l)) => {
            format!("sph{}-{}", id_number(l.re_c), id_number(l.cd_inf))
        }
        Some(DragModel::StokesOnly(l)) => format!("stokes{}", id_number(l.re_c)),
        Some(DragModel::RarefiedKnudsen(l)) => format!(
            "kn{}-{}",
            id_number(l.knudsen.unwrap_or(0.0)),
            id_number(l.cd_inf)
        ),
    }
}

fn scene_err(id: &str, p: &Point, reason: impl std::fmt::Display) -> CampaignError {
    CampaignError::Scene {
        id: id.into(),
        params: p.describe(),
        reason: reason.to_string(),
    }
}

fn needs(field: &str, v: f64, what: &str) -> CampaignError {
    CampaignError::Invalid {
        field: field.into(),
        value: format!("{v}"),
        allowed: what.into(),
    }
}

fn make_run(
    base: &Scene,
    p: &Point,
    sizing: &Sizing,
    origin: &str,
    warnings: &mut Vec<String>,
) -> Result<Run, CampaignError> {
    let mut scene = base.clone();
    let label = format!("{origin}: ");
    // the environment
    if p.s.is_some() || p.ga.is_some() || p.knudsen.is_some() {
        match &mut scene.environment {
            EnvironmentSpec::Dimensionless { s, ga, knudsen, .. } => {
                if let Some(v) = p.s {
                    *s = v;
                }
                if let Some(v) = p.ga {
                    *ga = v;
                }
                if let Some(v) = p.knudsen {
                    *knudsen = Some(v);
                }
            }
            _ => {
                let (f, v) = [("s", p.s), ("ga", p.ga), ("knudsen", p.knudsen)]
                    .into_iter()
                    .find_map(|(f, v)| v.map(|v| (f, v)))
                    .unwrap_or(("s", f64::NAN));
                return Err(needs(
                    f,
                    v,
                    &format!("{label}s, ga and knudsen need a Dimensionless(..) base environment"),
                ));
            }
        }
    }
    // the drag law
    if let Some(d) = p.drag {
        match &mut scene.flow {
            Some(f) => f.drag = d,
            None => {
                return Err(CampaignError::Invalid {
                    field: "drag".into(),
                    value: format!("{d:?}"),
                    allowed: format!("{label}the base scene has no flow"),
                });
            }
        }
    }
    if p.re_c.is_some() || p.cd_inf.is_some() || p.knudsen.is_some() {
        if let Some(f) = &mut scene.flow {
            match &mut f.drag {
                DragModel::Spherical(l) => {
                    if let Some(v) = p.re_c {
                        l.re_c = v;
                    }
                    if let Some(v) = p.cd_inf {
                        l.cd_inf = v;
                    }
                }
                DragModel::StokesOnly(l) => {
                    if let Some(v) = p.cd_inf {
                        return Err(needs(
                            "cd_inf",
                            v,
                            &format!("{label}StokesOnly drag has no cd_inf"),
                        ));
                    }
                    if let Some(v) = p.re_c {
                        l.re_c = v;
                    }
                }
                DragModel::RarefiedKnudsen(l) => {
                    if let Some(v) = p.re_c {
                        return Err(needs(
                            "re_c",
                            v,
                            &format!(
                                "{label}RarefiedKnudsen drag takes Re_c = 24/f_Kn from the Knudsen number"
                            ),
                        ));
                    }
                    if let Some(v) = p.cd_inf {
                        l.cd_inf = v;
                    }
                    if let (Some(v), Some(_)) = (p.knudsen, l.knudsen) {
                        l.knudsen = Some(v);
                    }
                }
            }
        } else if let Some(v) = p.re_c.or(p.cd_inf) {
            return Err(needs(
                "re_c",
                v,
                &format!("{label}the base scene has no flow"),
            ));
        }
    }
    // contacts
    match &mut scene.contact {
        ContactChoice::Linear(m) => {
            if let Some(v) = p.young {
                return Err(needs(
                    "young",
                    v,
                    &format!("{label}the base contact model is Linear (use stiffness)"),
                ));
            }
            if let Some(v) = p.stiffness {
                m.stiffness = Some(v);
            }
            if let Some(v) = p.restitution {
                m.restitution = v;
            }
            if let Some(v) = p.friction {
                m.friction = v;
            }
        }
        ContactChoice::HertzMindlin(m) => {
            if let Some(v) = p.stiffness {
                return Err(needs(
                    "stiffness",
                    v,
                    &format!("{label}the base contact model is HertzMindlin (use young)"),
                ));
            }
            if let Some(v) = p.young {
                m.young = Some(v);
            }
            if let Some(v) = p.restitution {
                m.restitution = v;
            }
            if let Some(v) = p.friction {
                m.friction = v;
            }
        }
    }
    if let Some(s) = p.seed {
        scene.seed = s;
    }
    if let (Some(a), Some(b)) = (p.theta, p.theta_over_threshold) {
        return Err(needs(
            "theta_over_threshold",
            b,
            &format!("{label}give theta ({a}) or theta_over_threshold, not both"),
        ));
    }
    let set_theta = |scene: &mut Scene, t: f64| match &mut scene.environment {
        EnvironmentSpec::Dimensionless { theta, .. } => *theta = t,
        EnvironmentSpec::Planet { theta, ustar, .. }
        | EnvironmentSpec::Dimensional { theta, ustar, .. } => {
            *theta = Some(t);
            *ustar = None;
        }
    };
    if let Some(t) = p.theta {
        set_theta(&mut scene, t);
    }
    let provisional = format!("({origin})");
    let res = scene.resolve().map_err(|e| scene_err(&provisional, p, e))?;
    let d_star = res
        .drag
        .as_ref()
        .and_then(|d| d_star_of_drag(d, &res.control));
    let (s, ga) = (res.control.s, res.control.ga);
    let theta_t = d_star.map(|ds| saltus_analysis::laws::kinematics::threshold_theta(s, ga, ds));
    if let Some(m) = p.theta_over_threshold {
        if !(m.is_finite() && m > 0.0) {
            return Err(needs(
                "theta_over_threshold",
                m,
                &format!("{label}must be a finite number > 0"),
            ));
        }
        let Some(tt) = theta_t else {
            return Err(needs(
                "theta_over_threshold",
                m,
                &format!(
                    "{label}needs a flow with a drag law that has a Stokes part (Re_c > 0) to predict the threshold"
                ),
            ));
        };
        set_theta(&mut scene, m * tt);
    }
    let theta = scene
        .resolve()
        .map_err(|e| scene_err(&provisional, p, e))?
        .theta;
    // the id: the full condition, then what else the campaign set
    let mut id = format!(
        "s{}_ga{}_th{}_{}",
        id_number(s),
        id_number(ga),
        match p.theta_over_threshold {
            Some(m) => format!("{}xt", id_number(m)),
            None => id_number(theta),
        },
        drag_tag(res.drag.as_ref())
    );
    if p.knudsen.is_some()
        && !matches!(res.drag, Some(DragModel::RarefiedKnudsen(_)))
        && let Some(k) = res.control.kn
    {
        id.push_str(&format!("_kn{}", id_number(k)));
    }
    for (tag, v) in [
        ("k", p.stiffness),
        ("E", p.young),
        ("e", p.restitution),
        ("mu", p.friction),
    ] {
        if let Some(v) = v {
            id.push_str(&format!("_{tag}{}", id_number(v)));
        }
    }
    id.push_str(&format!("_seed{}", scene.seed));
    let id: String = id
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_') {
                c
            } else {
                '-'
            }
        })
        .collect();
    let id = if id.len() > 120 {
        format!("run-{}", &crate::sha256(&id)[..16])
    } else {
        id
    };
    if let Some(tt) = theta_t
        && theta <= tt
    {
        warnings.push(format!(
            "run {id}: Theta = {theta:.4e} is at or below the predicted cessation threshold Theta_t = {tt:.4e} ((Utgeneral), (16, 1.6), D* = {:.4}): transport may cease",
            d_star.unwrap_or(f64::NAN)
        ));
    }
    let record = sizing.apply(&mut scene, s, ga, theta, d_star);
    scene.validate().map_err(|e| scene_err(&id, p, e))?;
    Ok(Run {
        id,
        origin: origin.into(),
        point: p.clone(),
        condition: Condition {
            s,
            ga,
            theta,
            kn: res.control.kn,
            drag: res.drag,
            d_star_drag: d_star,
            theta_t_predicted: theta_t,
        },
        scene,
        sizing: record,
    })
}
