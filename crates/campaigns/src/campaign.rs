//! The campaign file format (versioned, strict RON) and its deterministic expansion into
//! runs.
//!
//! ```ron
//! Campaign(
//!     version: 1,
//!     name: "aeolian threshold",
//!     base: Default,                      // | File("base.ron") | Inline(version: 1, ..)
//!     rows: [(s: 2000, ga: 10), (s: 2.65, ga: 20)],            // optional
//!     axes: (theta_over_threshold: List([1.5, 2, 3]), seed: [1, 2]),  // product
//! )
//! ```
//!
//! Runs are rows × the product of the axes (no rows: the product alone; no axes: the rows
//! alone). The product varies the axes in the order of [`AXIS_ORDER`], the last fastest.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use saltus_coupling::output::d_star_of_drag;
use saltus_coupling::{BedSource, EnvironmentSpec, Scene};
use saltus_dem_core::ContactChoice;
use saltus_drag_laws::DragModel;

use crate::CampaignError;
use crate::sizing::{Sizing, SizingRecord};

/// The campaign format version this build reads.
pub const CAMPAIGN_VERSION: u32 = 1;

/// A campaign. Unknown fields are errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Campaign {
    /// Format version; must be [`CAMPAIGN_VERSION`].
    pub version: u32,
    /// Free-text name.
    #[serde(default)]
    pub name: String,
    /// The scene every run starts from.
    #[serde(default)]
    pub base: BaseScene,
    /// Explicit parameter sets; each is combined with the product of the axes.
    #[serde(default)]
    pub rows: Vec<Point>,
    /// Axes combined as a product.
    #[serde(default)]
    pub axes: Axes,
    /// Domain sizing.
    #[serde(default)]
    pub sizing: Sizing,
    /// Execution defaults (not part of the campaign's identity).
    #[serde(default)]
    pub execution: Execution,
}

/// Where the base scene comes from.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub enum BaseScene {
    /// The embedded default scene (`saltus scene`).
    #[default]
    Default,
    /// A scene file, relative to the campaign file.
    File(String),
    /// A scene written inline: the fields of a scene directly, `Inline(version: 1, seed: 1,
    /// ...)` (a scene file's `Scene(...)` with `Scene` replaced by `Inline`).
    Inline(Box<Scene>),
}

/// Values of a numeric axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Values {
    /// These values.
    List(Vec<f64>),
    /// `count` values evenly spaced from `from` to `to` (inclusive).
    Linear {
        /// First value.
        from: f64,
        /// Last value.
        to: f64,
        /// Number of values (≥ 1).
        count: usize,
    },
    /// `count` values evenly spaced in log from `from` to `to` (inclusive; both > 0).
    Log {
        /// First value.
        from: f64,
        /// Last value.
        to: f64,
        /// Number of values (≥ 1).
        count: usize,
    },
}

impl Values {
    /// The values; errors name `field`.
    pub fn expand(&self, field: &str) -> Result<Vec<f64>, CampaignError> {
        let bad = |value: String, allowed: &str| CampaignError::Invalid {
            field: field.into(),
            value,
            allowed: allowed.into(),
        };
        let v = match self {
            Values::List(v) => {
                if v.is_empty() {
                    return Err(bad("List([])".into(), "an axis needs at least one value"));
                }
                v.clone()
            }
            Values::Linear { from, to, count } | Values::Log { from, to, count } => {
                if *count == 0 {
                    return Err(bad(
                        "count: 0".into(),
                        "an axis needs at least one value (count >= 1)",
                    ));
                }
                if *count > MAX_RUNS {
                    return Err(bad(
                        format!("count: {count}"),
                        &format!(
                            "at most {MAX_RUNS} values (a campaign holds at most {MAX_RUNS} runs)"
                        ),
                    ));
                }
                if !(from.is_finite() && to.is_finite()) {
                    return Err(bad(format!("from: {from}, to: {to}"), "must be finite"));
                }
                let log = matches!(self, Values::Log { .. });
                if log && !(*from > 0.0 && *to > 0.0) {
                    return Err(bad(
                        format!("Log(from: {from}, to: {to})"),
                        "a log grid needs from > 0 and to > 0",
                    ));
                }
                (0..*count)
                    .map(|k| {
                        let f = if *count == 1 {
                            0.0
                        } else {
                            k as f64 / (*count - 1) as f64
                        };
                        if k == 0 {
                            *from
                        } else if k + 1 == *count {
                            *to
                        } else if log {
                            from * (to / from).powf(f)
                        } else {
                            from + f * (to - from)
                        }
                    })
                    .collect()
            }
        };
        if let Some(x) = v.iter().find(|x| !x.is_finite()) {
            return Err(bad(format!("{x}"), "values must be finite numbers"));
        }
        Ok(v)
    }
}

/// The largest number of runs a campaign may expand to (each run is a directory with its
/// own scene; more than this is a mistake in an axis rather than a campaign).
pub const MAX_RUNS: usize = 10_000;

/// Axes of the product; each is optional.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Axes {
    /// Density ratio s (Dimensionless base environment).
    pub s: Option<Values>,
    /// Galileo number Ga (Dimensionless base environment).
    pub ga: Option<Values>,
    /// Knudsen number at the median diameter (Dimensionless base environment).
    pub knudsen: Option<Values>,
    /// Drag laws (whole `DragModel`s).
    pub drag: Option<Vec<DragModel>>,
    /// Re_c of the drag law (Spherical, StokesOnly).
    pub re_c: Option<Values>,
    /// C_d∞ of the drag law (Spherical, RarefiedKnudsen).
    pub cd_inf: Option<Values>,
    /// Shields number Θ.
    pub theta: Option<Values>,
    /// Θ as multiples of the condition's predicted threshold Θt ((Utgeneral), (16, 1.6),
    /// with the D* of the run's drag law).
    pub theta_over_threshold: Option<Values>,
    /// Linear contact stiffness (m g̃/d).
    pub stiffness: Option<Values>,
    /// Hertz–Mindlin Young's modulus (ρp g̃ d).
    pub young: Option<Values>,
    /// Restitution coefficient.
    pub restitution: Option<Values>,
    /// Contact friction coefficient.
    pub friction: Option<Values>,
    /// Random seeds.
    pub seed: Option<Vec<u64>>,
}

/// The order in which the product varies the axes (the last fastest).
pub const AXIS_ORDER: [&str; 13] = [
    "s",
    "ga",
    "knudsen",
    "drag",
    "re_c",
    "cd_inf",
    "theta",
    "theta_over_threshold",
    "stiffness",
    "young",
    "restitution",
    "friction",
    "seed",
];

/// One parameter set: a row of the campaign, or a run's merged parameters. Unset fields
/// keep the base scene's value.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Point {
    /// Density ratio s.
    pub s: Option<f64>,
    /// Galileo number Ga.
    pub ga: Option<f64>,
    /// Knudsen number.
    pub knudsen: Option<f64>,
    /// Drag law.
    pub drag: Option<DragModel>,
    /// Re_c of the drag law.
    pub re_c: Option<f64>,
    /// C_d∞ of the drag law.
    pub cd_inf: Option<f64>,
    /// Shields number Θ.
    pub theta: Option<f64>,
    /// Θ/Θt (predicted).
    pub theta_over_threshold: Option<f64>,
    /// Linear contact stiffness.
    pub stiffness: Option<f64>,
    /// Hertz Young's modulus.
    pub young: Option<f64>,
    /// Restitution coefficient.
    pub restitution: Option<f64>,
    /// Friction coefficient.
    pub friction: Option<f64>,
    /// Random seed.
    pub seed: Option<u64>,
}

#[derive(Debug, Clone, Copy)]
enum AxisValue {
    F(f64),
    Drag(DragModel),
    Seed(u64),
}

impl Point {
    fn is_set(&self, name: &str) -> bool {
        match name {
            "s" => self.s.is_some(),
            "ga" => self.ga.is_some(),
            "knudsen" => self.knudsen.is_some(),
            "drag" => self.drag.is_some(),
            "re_c" => self.re_c.is_some(),
            "cd_inf" => self.cd_inf.is_some(),
            "theta" => self.theta.is_some(),
            "theta_over_threshold" => self.theta_over_threshold.is_some(),
            "stiffness" => self.stiffness.is_some(),
            "young" => self.young.is_some(),
            "restitution" => self.restitution.is_some(),
            "friction" => self.friction.is_some(),
            "seed" => self.seed.is_some(),
            _ => false,
        }
    }

    fn set(&mut self, name: &str, v: AxisValue) {
        match (name, v) {
            ("drag", AxisValue::Drag(d)) => self.drag = Some(d),
            ("seed", AxisValue::Seed(s)) => self.seed = Some(s),
            (n, AxisValue::F(x)) => {
                let slot = match n {
                    "s" => &mut self.s,
                    "ga" => &mut self.ga,
                    "knudsen" => &mut self.knudsen,
                    "re_c" => &mut self.re_c,
                    "cd_inf" => &mut self.cd_inf,
                    "theta" => &mut self.theta,
                    "theta_over_threshold" => &mut self.theta_over_threshold,
                    "stiffness" => &mut self.stiffness,
                    "young" => &mut self.young,
                    "restitution" => &mut self.restitution,
                    _ => &mut self.friction,
                };
                *slot = Some(x);
            }
            _ => {}
        }
    }

    /// The set parameters as `name = value` in [`AXIS_ORDER`].
    pub fn describe(&self) -> String {
        let mut parts = Vec::new();
        let f = |p: &mut Vec<String>, n: &str, v: Option<f64>| {
            if let Some(v) = v {
                p.push(format!("{n} = {v}"));
            }
        };
        f(&mut parts, "s", self.s);
        f(&mut parts, "ga", self.ga);
        f(&mut parts, "knudsen", self.knudsen);
        if let Some(d) = &self.drag {
            parts.push(format!("drag = {d:?}"));
        }
        f(&mut parts, "re_c", self.re_c);
        f(&mut parts, "cd_inf", self.cd_inf);
        f(&mut parts, "theta", self.theta);
        f(
            &mut parts,
            "theta_over_threshold",
            self.theta_over_threshold,
        );
        f(&mut parts, "stiffness", self.stiffness);
        f(&mut parts, "young", self.young);
        f(&mut parts, "restitution", self.restitution);
        f(&mut parts, "friction", self.friction);
        if let Some(s) = self.seed {
            parts.push(format!("seed = {s}"));
        }
        if parts.is_empty() {
            "the base scene".into()
        } else {
            parts.join(", ")
        }
    }
}

/// Execution defaults of a campaign (flags override them; not part of its identity).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Execution {
    /// Threads per run (`saltus run --threads`).
    pub threads_per_run: usize,
    /// Slurm settings for `--slurm`.
    pub slurm: SlurmSettings,
}

impl Default for Execution {
    fn default() -> Self {
        Self {
            threads_per_run: 1,
            slurm: SlurmSettings::default(),
        }
    }
}

/// Per-task resources of a Slurm job array.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlurmSettings {
    /// Wall-clock limit per task (`--time`, e.g. "04:00:00").
    pub time: String,
    /// Memory per task (`--mem`, e.g. "2G").
    pub mem: String,
    /// CPUs per task (`--cpus-per-task`); `None`: the threads per run.
    pub cpus_per_task: Option<u32>,
    /// Partition (`--partition`).
    pub partition: Option<String>,
    /// Account (`--account`).
    pub account: Option<String>,
    /// Most tasks running at once (`--array=..%N`).
    pub max_parallel: Option<u32>,
    /// Further `#SBATCH` arguments, e.g. "--qos=long".
    pub extra: Vec<String>,
}

impl Default for SlurmSettings {
    fn default() -> Self {
        Self {
            time: "04:00:00".into(),
            mem: "2G".into(),
            cpus_per_task: None,
            partition: None,
            account: None,
            max_parallel: None,
            extra: Vec::new(),
        }
    }
}

/// The condition of a run, in internal units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Condition {
    /// Density ratio s.
    pub s: f64,
    /// Galileo number Ga.
    pub ga: f64,
    /// Shields number Θ.
    pub theta: f64,
    /// Knudsen number.
    pub kn: Option<f64>,
    /// The drag law (with Kn filled in); `None` without a flow.
    pub drag: Option<DragModel>,
    /// D* of the drag law.
    pub d_star_drag: Option<f64>,
    /// Predicted threshold Θt ((Utgeneral), (16, 1.6), D* of the drag law).
    pub theta_t_predicted: Option<f64>,
}

/// One run of an expanded campaign.
#[derive(Debug, Clone)]
pub struct Run {
    /// Deterministic, filesystem-safe id.
    pub id: String,
    /// Where it came from (row index and axis values).
    pub origin: String,
    /// The campaign's parameters of this run.
    pub point: Point,
    /// The resolved scene.
    pub scene: Scene,
    /// Its condition.
    pub condition: Condition,
    /// What the sizing chose.
    pub sizing: SizingRecord,
}

impl Run {
    /// `scene.ron` of the run: comment lines naming the campaign, the parameters and the
    /// sizing, then `Scene::to_ron()`.
    pub fn scene_text(&self, campaign: &str) -> String {
        let z = &self.sizing;
        format!(
            "// saltus campaign \"{campaign}\", run {id}\n// parameters: {p}\n// domain: length {l} d ({lr}), height {h} d ({hr}), bed_layers {b} ({br}); see sizing.json\n{scene}\n",
            id = self.id,
            p = self.point.describe(),
            l = z.length.value,
            lr = z.length.rule,
            h = z.height.value,
            hr = z.height.rule,
            b = z.bed_layers.value,
            br = z.bed_layers.rule,
            scene = self.scene.to_ron()
        )
    }
}

/// An expanded campaign.
#[derive(Debug, Clone)]
pub struct Expansion {
    /// The campaign's name.
    pub name: String,
    /// The runs, in expansion order.
    pub runs: Vec<Run>,
    /// Warnings (e.g. Θ below the predicted threshold).
    pub warnings: Vec<String>,
    /// Content hash: SHA-256 over every run's id and scene.
    pub hash: String,
}

impl Campaign {
    /// Parses a campaign: the version first, then every field.
    pub fn parse(text: &str) -> Result<Self, CampaignError> {
        #[derive(Deserialize)]
        #[serde(rename = "Campaign")]
        struct Probe {
            version: u32,
        }
        let opts = saltus_coupling::scene::ron_options();
        let probe: Probe = opts
            .from_str(text)
            .map_err(|e| CampaignError::Parse(e.to_string()))?;
        if probe.version != CAMPAIGN_VERSION {
            return Err(CampaignError::Version {
                found: probe.version,
                expected: CAMPAIGN_VERSION,
            });
        }
        let c: Campaign = opts
            .from_str(text)
            .map_err(|e| CampaignError::Parse(e.to_string()))?;
        Ok(c)
    }

    /// Reads and parses a campaign file.
    pub fn read(path: &Path) -> Result<Self, CampaignError> {
        let text = std::fs::read_to_string(path).map_err(|e| crate::io_err(path, e))?;
        Self::parse(&text).map_err(|e| match e {
            CampaignError::Parse(m) => CampaignError::Parse(format!("{}: {m}", path.display())),
            other => other,
        })
    }

    /// The base scene, with a bed file made absolute (runs live in other directories).
    pub fn base_scene(&self, campaign_dir: &Path) -> Result<Scene, CampaignError> {
        let (mut scene, scene_dir) = match &self.base {
            BaseScene::Default => (Scene::default_scene(), campaign_dir.to_path_buf()),
            BaseScene::Inline(s) => {
                s.validate().map_err(|e| CampaignError::BaseScene {
                    path: "Inline".into(),
                    reason: e.to_string(),
                })?;
                ((**s).clone(), campaign_dir.to_path_buf())
            }
            BaseScene::File(f) => {
                let p = campaign_dir.join(f);
                let text = std::fs::read_to_string(&p).map_err(|e| CampaignError::BaseScene {
                    path: p.display().to_string(),
                    reason: e.to_string(),
                })?;
                let s = Scene::parse(&text).map_err(|e| CampaignError::BaseScene {
                    path: p.display().to_string(),
                    reason: e.to_string(),
                })?;
                (s, p.parent().map_or_else(PathBuf::new, Path::to_path_buf))
            }
        };
        if let BedSource::File(f) = &scene.domain.bed {
            let abs = std::path::absolute(scene_dir.join(f)).unwrap_or_else(|_| scene_dir.join(f));
            scene.domain.bed = BedSource::File(abs.display().to_string());
        }
        Ok(scene)
    }
}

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
