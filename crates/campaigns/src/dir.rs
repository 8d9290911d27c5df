//! The campaign directory: identity (content hash), run directories, the manifest and the
//! sweep lock.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use saltus_coupling::Scene;
use saltus_drag_laws::DragModel;

use crate::campaign::{Condition, Expansion, Point};
use crate::state::{RunState, State, read_state};
use crate::{CampaignError, io_err, write_atomic};

/// One run in the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManifestRun {
    /// Run id (directory `runs/<id>`).
    pub id: String,
    /// Its state.
    pub state: State,
    /// Why.
    pub reason: String,
    /// The campaign's parameters of the run.
    pub params: Point,
    /// The resolved condition (internal units).
    pub condition: Condition,
    /// Domain length, height (d) and mobile bed layers.
    pub domain: [f64; 3],
    /// Rules that chose them.
    pub sizing_rules: [String; 3],
    /// Contact model ("linear/viscous_coulomb", "linear/spring" or "hertz_mindlin") and its
    /// (stiffness or Young's modulus, restitution, friction).
    pub contact: (String, f64, f64, f64),
    /// Seed.
    pub seed: u64,
    /// Simulated time reached (√(d/g̃)).
    pub sim_time: Option<f64>,
    /// Spin-up + duration (√(d/g̃)).
    pub t_end: f64,
    /// Whether the run reports a stationary Q (summary.json `equilibration.stationary`).
    pub stationary: Option<bool>,
    /// Wall-clock checkpoint interval (s), for staleness of a running state.
    pub checkpoint_every: f64,
    /// SHA-256 of the scene (`Scene::to_ron()`).
    pub scene_sha256: String,
}

impl ManifestRun {
    /// Relative cost of the run for progress estimates: grains × simulated time.
    pub fn cost(&self) -> f64 {
        (self.domain[0] * (self.domain[2] + 1.0)).max(1.0) * self.t_end.max(1.0)
    }
}

/// The manifest: every run's parameters and state (`manifest.json`, `manifest.csv`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Always "saltus-campaign-manifest".
    pub format: String,
    /// Format version (1).
    pub version: u32,
    /// Campaign name.
    pub name: String,
    /// Campaign content hash.
    pub hash: String,
    /// When written (s since the epoch).
    pub updated_unix: f64,
    /// Runs per state.
    pub counts: BTreeMap<String, usize>,
    /// The runs in expansion order.
    pub runs: Vec<ManifestRun>,
}

/// What a directory's `campaign.json` records.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Identity {
    format: String,
    name: String,
    hash: String,
    runs: Vec<String>,
    saltus_version: String,
    created_unix: f64,
}

fn drag_params(d: &Option<DragModel>) -> (String, f64, f64) {
    match d {
        None => ("none".into(), f64::NAN, f64::NAN),
        Some(DragModel::Spherical(l)) => ("spherical".into(), l.re_c, l.cd_inf),
        Some(DragModel::StokesOnly(l)) => ("stokes_only".into(), l.re_c, 0.0),
        Some(DragModel::RarefiedKnudsen(l)) => ("rarefied_knudsen".into(), l.re_c(1.0), l.cd_inf),
    }
}

/// The run's contact model as resolved (a stiffness left to the condition is the value it
/// gets).
fn contact_params(s: &Scene) -> (String, f64, f64, f64) {
    let contact = s.resolve().map_or(s.contact, |r| r.contact);
    match &contact {
        saltus_dem_core::ContactChoice::Linear(m) => (
            match m.tangential {
                saltus_dem_core::contact::Tangential::ViscousCoulomb { .. } => {
                    "linear/viscous_coulomb".into()
                }
                saltus_dem_core::contact::Tangential::Spring { .. } => "linear/spring".into(),
            },
            m.stiffness.unwrap_or(f64::NAN),
            m.restitution,
            m.friction,
        ),
        saltus_dem_core::ContactChoice::HertzMindlin(m) => (
            "hertz_mindlin".into(),
            m.young.unwrap_or(f64::NAN),
            m.restitution,
            m.friction,
        ),
    }
}

impl Manifest {
    fn counts(runs: &[ManifestRun]) -> BTreeMap<String, usize> {
        let mut c = BTreeMap::new();
        for s in [
            State::Pending,
            State::Running,
            State::Done,
            State::Failed,
            State::Unstable,
        ] {
            c.insert(s.as_str().to_string(), 0);
        }
        for r in runs {
            *c.entry(r.state.as_str().to_string()).or_default() += 1;
        }
        c
    }

    /// Reads `DIR/manifest.json`.
    pub fn read(dir: &Path) -> Result<Self, CampaignError> {
        let p = dir.join("manifest.json");
        let text = std::fs::read_to_string(&p).map_err(|e| io_err(&p, e))?;
        serde_json::from_str(&text).map_err(|e| io_err(&p, e))
    }

    /// Re-reads every run's state from its directory and rewrites the manifest.
    pub fn refresh(&mut self, dir: &Path) -> Result<(), CampaignError> {
        let host = crate::hostname();
        for r in &mut self.runs {
            let st = read_state(&dir.join("runs").join(&r.id), r.checkpoint_every, &host);
            apply_state(r, &st);
        }
        self.counts = Self::counts(&self.runs);
        self.updated_unix = crate::now_unix();
        self.write(dir)
    }

    /// Re-reads one run's state from its directory (the manifest is not written).
    pub fn refresh_run(&mut self, dir: &Path, id: &str) {
        let host = crate::hostname();
        if let Some(r) = self.runs.iter_mut().find(|r| r.id == id) {
            let st = read_state(&dir.join("runs").join(&r.id), r.checkpoint_every, &host);
            apply_state(r, &st);
        }
        self.counts = Self::counts(&self.runs);
        self.updated_unix = crate::now_unix();
    }

    /// Writes `manifest.json` and `manifest.csv` atomically.
    pub fn write(&self, dir: &Path) -> Result<(), CampaignError> {
        write_atomic(
            &dir.join("manifest.json"),
            &serde_json::to_string_pretty(self).map_err(|e| io_err(dir, e))?,
        )?;
        write_atomic(&dir.join("manifest.csv"), &self.csv())
    }

    /// The manifest as CSV (units in the header).
    pub fn csv(&self) -> String {
        let mut t = String::from(
            "id,state,reason,s,Ga,Theta,Theta/Theta_t_predicted,drag,Re_c,C_d_inf,Kn,D_star_drag,seed,contact,stiffness_or_young,restitution,friction,length [d],height [d],bed_layers,sizing (length/height/bed),sim_time [sqrt(d/g~)],t_end [sqrt(d/g~)],stationary\n",
        );
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v}"));
        let quote = |s: &str| {
            if s.contains([',', '"', '\n']) {
                format!("\"{}\"", s.replace('"', "\"\"").replace('\n', " "))
            } else {
                s.to_string()
            }
        };
        for r in &self.runs {
            let c = &r.condition;
            let (law, re_c, cd) = drag_params(&c.drag);
            let _ = writeln!(
                t,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                r.id,
                r.state.as_str(),
                quote(&r.reason),
                c.s,
                c.ga,
                c.theta,
                opt(c.theta_t_predicted.map(|t| c.theta / t)),
                law,
                if re_c.is_finite() {
                    format!("{re_c}")
                } else {
                    String::new()
                },
                if cd.is_finite() {
                    format!("{cd}")
                } else {
                    String::new()
                },
                opt(c.kn),
                opt(c.d_star_drag),
                r.seed,
                r.contact.0,
                r.contact.1,
                r.contact.2,
                r.contact.3,
                r.domain[0],
                r.domain[1],
                r.domain[2],
                r.sizing_rules.join("/"),
                opt(r.sim_time),
                r.t_end,
                r.stationary.map_or(String::new(), |s| s.to_string()),
            );
        }
        t
    }
}

fn apply_state(r: &mut ManifestRun, st: &RunState) {
    r.state = st.state;
    r.reason = st.reason.clone();
    r.sim_time = st.sim_time;
    r.stationary = st.stationary;
}

fn read_identity(dir: &Path) -> Result<Option<Identity>, CampaignError> {
    let p = dir.join("campaign.json");
    if !p.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&p).map_err(|e| io_err(&p, e))?;
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| io_err(&p, format!("not a saltus campaign.json: {e}")))
}

fn scene_in(dir: &Path, id: &str) -> Option<Scene> {
    let text = std::fs::read_to_string(dir.join("runs").join(id).join("scene.ron")).ok()?;
    Scene::parse(&text).ok()
}

/// Whether a run directory's scene `existing` is still the campaign's `planned` run: equal,
/// or extended (`saltus run --resume DIR --duration D`: the same scene with a longer
/// averaging duration).
pub(crate) fn same_run(existing: &Scene, planned: &Scene) -> bool {
    if existing.time.duration > planned.time.duration {
        let mut e = existing.clone();
        e.time.duration = planned.time.duration;
        &e == planned
    } else {
        existing == planned
    }
}

fn list(v: &[&String]) -> String {
    let n = v.len();
    let shown: Vec<&str> = v.iter().take(5).map(|s| s.as_str()).collect();
    if n > 5 {
        format!("{} and {} more", shown.join(", "), n - 5)
    } else {
        shown.join(", ")
    }
}

/// Prepares campaign directory `dir` for expansion `exp`: checks that it is empty, new or
/// holds this campaign (with `extend`: a campaign whose runs are a subset of this one's,
/// unchanged), then (unless `dry_run`) writes `campaign.ron` (the text given),
/// `campaign.json`, every run's `scene.ron` and `sizing.json` that does not exist yet
/// (nothing existing is overwritten), and the manifest with every run's state.
pub fn prepare(
    dir: &Path,
    campaign_text: &str,
    exp: &Expansion,
    extend: bool,
    dry_run: bool,
) -> Result<Manifest, CampaignError> {
    let new_ids: BTreeSet<&String> = exp.runs.iter().map(|r| &r.id).collect();
    match read_identity(dir)? {
        Some(old) if old.hash == exp.hash => {}
        Some(old) => {
            let old_ids: BTreeSet<&String> = old.runs.iter().collect();
            let removed: Vec<&String> = old_ids.difference(&new_ids).copied().collect();
            let added: Vec<&String> = new_ids.difference(&old_ids).copied().collect();
            let changed: Vec<&String> = exp
                .runs
                .iter()
                .filter(|r| old_ids.contains(&r.id))
                .filter(|r| scene_in(dir, &r.id).is_some_and(|s| !same_run(&s, &r.scene)))
                .map(|r| &r.id)
                .collect();
            let ok = removed.is_empty() && changed.is_empty() && (added.is_empty() || extend);
            if !ok {
                let mut d = Vec::new();
                if !changed.is_empty() {
                    d.push(format!("runs whose scene differs: {}", list(&changed)));
                }
                if !removed.is_empty() {
                    d.push(format!(
                        "runs in the directory but not in the campaign: {}",
                        list(&removed)
                    ));
                }
                if !added.is_empty() {
                    d.push(format!(
                        "new runs: {} (add them with --extend: a campaign may grow by new runs as long as every existing run is unchanged)",
                        list(&added)
                    ));
                }
                return Err(CampaignError::DifferentCampaign {
                    dir: dir.display().to_string(),
                    detail: format!(
                        "campaign \"{}\" (hash {}) vs \"{}\" (hash {}): {}",
                        old.name,
                        &old.hash[..12.min(old.hash.len())],
                        exp.name,
                        &exp.hash[..12],
                        d.join("; ")
                    ),
                });
            }
        }
        None => {
            if dir.exists() {
                let busy = std::fs::read_dir(dir)
                    .map_err(|e| io_err(dir, e))?
                    .next()
                    .is_some();
                if busy {
                    return Err(CampaignError::DifferentCampaign {
                        dir: dir.display().to_string(),
                        detail: "the directory is not empty and holds no campaign.json; give a new or empty directory".into(),
                    });
                }
            }
        }
    }
    let host = crate::hostname();
    let mut runs = Vec::new();
    for r in &exp.runs {
        let rd = dir.join("runs").join(&r.id);
        let mut m = ManifestRun {
            id: r.id.clone(),
            state: State::Pending,
            reason: "not started".into(),
            params: r.point.clone(),
            condition: r.condition.clone(),
            domain: [
                r.scene.domain.length,
                r.scene.domain.height,
                r.scene.domain.bed_layers,
            ],
            sizing_rules: [
                r.sizing.length.rule.clone(),
                r.sizing.height.rule.clone(),
                r.sizing.bed_layers.rule.clone(),
            ],
            contact: contact_params(&r.scene),
            seed: r.scene.seed,
            sim_time: None,
            t_end: r.scene.time.spin_up + r.scene.time.duration,
            stationary: None,
            checkpoint_every: r.scene.outputs.checkpoint_every,
            scene_sha256: crate::sha256(&r.scene.to_ron()),
        };
        if rd.exists() {
            let st = read_state(&rd, m.checkpoint_every, &host);
            apply_state(&mut m, &st);
        }
        runs.push(m);
    }
    let manifest = Manifest {
        format: "saltus-campaign-manifest".into(),
        version: 1,
        name: exp.name.clone(),
        hash: exp.hash.clone(),
        updated_unix: crate::now_unix(),
        counts: Manifest::counts(&runs),
        runs,
    };
    if dry_run {
        return Ok(manifest);
    }
    std::fs::create_dir_all(dir.join("runs")).map_err(|e| io_err(dir, e))?;
    for r in &exp.runs {
        let rd = dir.join("runs").join(&r.id);
        std::fs::create_dir_all(&rd).map_err(|e| io_err(&rd, e))?;
        if !rd.join("scene.ron").exists() {
            write_atomic(&rd.join("scene.ron"), &r.scene_text(&exp.name))?;
        }
        if !rd.join("sizing.json").exists() {
            write_atomic(
                &rd.join("sizing.json"),
                &serde_json::to_string_pretty(&r.sizing).map_err(|e| io_err(&rd, e))?,
            )?;
        }
    }
    write_atomic(&dir.join("campaign.ron"), campaign_text)?;
    let id = Identity {
        format: "saltus-campaign".into(),
        name: exp.name.clone(),
        hash: exp.hash.clone(),
        runs: exp.runs.iter().map(|r| r.id.clone()).collect(),
        saltus_version: env!("CARGO_PKG_VERSION").into(),
        created_unix: crate::now_unix(),
    };
    write_atomic(
        &dir.join("campaign.json"),
        &serde_json::to_string_pretty(&id).map_err(|e| io_err(dir, e))?,
    )?;
    manifest.write(dir)?;
    Ok(manifest)
}

/// A lock on a campaign directory for one local sweep (`DIR/sweep.lock`), released on drop.
#[derive(Debug)]
pub struct Lock(PathBuf);

impl Lock {
    /// Takes the lock; a lock of a live process on this host (or of any other host) is an
    /// error, a lock whose process is gone is taken over.
    pub fn acquire(dir: &Path) -> Result<Self, CampaignError> {
        let p = dir.join("sweep.lock");
        let host = crate::hostname();
        if let Ok(text) = std::fs::read_to_string(&p)
            && let Ok(v) = serde_json::from_str::<serde_json::Value>(&text)
        {
            let pid = v.get("pid").and_then(|x| x.as_i64()).unwrap_or(0);
            let h = v
                .get("host")
                .and_then(|x| x.as_str())
                .unwrap_or("")
                .to_string();
            let live = if h == host {
                pid as u32 != std::process::id() && crate::pid_alive(pid)
            } else {
                true
            };
            if live {
                return Err(CampaignError::Locked {
                    dir: dir.display().to_string(),
                    pid,
                    host: h,
                });
            }
        }
        let v = serde_json::json!({"pid": std::process::id(), "host": host, "since_unix": crate::now_unix()});
        write_atomic(&p, &v.to_string())?;
        Ok(Self(p))
    }
}

impl Drop for Lock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

#[cfg(test)]
mod tests {
    use super::same_run;
    use saltus_coupling::Scene;

    /// A run extended by `saltus run --resume DIR --duration D` is still the campaign's run;
    /// a shortened one, or one changed elsewhere, is not.
    #[test]
    fn an_extended_run_is_the_same_run_and_other_changes_are_not() {
        let planned = Scene::default_scene();
        assert!(same_run(&planned, &planned));
        let mut longer = planned.clone();
        longer.time.duration += 100.0;
        assert!(same_run(&longer, &planned));
        assert!(!same_run(&planned, &longer));
        let mut other = longer.clone();
        other.seed += 1;
        assert!(!same_run(&other, &planned));
    }
}
