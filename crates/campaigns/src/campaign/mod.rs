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
//!
//! This module holds the format (its types, parsing and validation of the file itself);
//! [`expand`](fn@expand) (in `expand.rs`) the expansion into runs and their scenes.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use saltus_coupling::{BedSource, Scene};
use saltus_drag_laws::DragModel;

use crate::CampaignError;
use crate::sizing::{Sizing, SizingRecord};

mod expand;

pub use expand::{expand, id_number};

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
