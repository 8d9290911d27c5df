//! # saltus-campaigns: campaigns of runs
//!
//! Orchestration above the coupling layer. A [`Campaign`] (a versioned, strict RON file)
//! names a base scene and the parameters to vary — axes combined as a product, explicit
//! rows, or rows times axes — and expands deterministically into one resolved scene per run
//! ([`expand`]), each with a domain sized from the seed's laws for its condition
//! ([`sizing`]). A campaign directory holds
//!
//! ```text
//! DIR/campaign.json      the campaign's content hash (refuses a different campaign)
//! DIR/campaign.ron       the campaign file as given
//! DIR/manifest.{csv,json} every run's parameters, domain and state
//! DIR/runs/<id>/         one run directory each (the run-directory contract: scene.ron,
//!                        sizing.json, and what `saltus run` writes: status.json, summary.json, ...)
//! DIR/slurm/             job-array scripts, run lists, logs (with --slurm)
//! ```
//!
//! Runs execute as child processes `saltus run --resume RUNDIR` — locally in a worker pool
//! ([`local`]) or as a Slurm job array ([`slurm`]) — and their states are read back from
//! the run directories themselves ([`state`]), so any sweep, status query or analysis sees
//! the same truth on a workstation and on a cluster.
#![warn(missing_docs)]

pub mod campaign;
pub mod dir;
pub mod local;
pub mod sizing;
pub mod slurm;
pub mod state;

pub use campaign::{
    BaseScene, CAMPAIGN_VERSION, Campaign, Execution, Expansion, Point, Run, SlurmSettings, Values,
    expand,
};
pub use dir::{Manifest, ManifestRun, prepare};
pub use sizing::{Size, Sizing, SizingRecord};
pub use state::{RunState, State};

/// Errors of campaigns. Messages name the field, the value and what is allowed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CampaignError {
    /// The campaign text is not valid RON for a campaign (with line:column).
    #[error("campaign: {0}")]
    Parse(String),
    /// Wrong campaign version.
    #[error("campaign version {found} is not supported (this saltus reads version {expected})")]
    Version {
        /// Version in the file.
        found: u32,
        /// Version supported.
        expected: u32,
    },
    /// A campaign field has an invalid value.
    #[error("campaign field {field} = {value}: {allowed}")]
    Invalid {
        /// Field path, e.g. `axes.ga`.
        field: String,
        /// The value given.
        value: String,
        /// What is allowed.
        allowed: String,
    },
    /// The base scene cannot be read or is invalid.
    #[error("base scene {path}: {reason}")]
    BaseScene {
        /// Where it was looked for.
        path: String,
        /// What went wrong.
        reason: String,
    },
    /// A run's scene is invalid.
    #[error("run {id} ({params}): {reason}")]
    Scene {
        /// Run id.
        id: String,
        /// The parameters that made it.
        params: String,
        /// The scene's error (names the scene field and value).
        reason: String,
    },
    /// Two runs are the same.
    #[error("duplicate runs: {first} and {second} are both run {id}")]
    Duplicate {
        /// Run id.
        id: String,
        /// Where the first came from.
        first: String,
        /// Where the second came from.
        second: String,
    },
    /// The directory holds a different campaign.
    #[error("{dir} holds a different campaign: {detail}")]
    DifferentCampaign {
        /// The campaign directory.
        dir: String,
        /// What differs.
        detail: String,
    },
    /// Another sweep works on the directory.
    #[error("{dir}: another sweep (pid {pid} on {host}) is working on it; wait for it or stop it")]
    Locked {
        /// The campaign directory.
        dir: String,
        /// Its process id.
        pid: i64,
        /// Its host.
        host: String,
    },
    /// Slurm submission failed.
    #[error("slurm: {0}")]
    Slurm(String),
    /// I/O.
    #[error("{path}: {reason}")]
    Io {
        /// File.
        path: String,
        /// What went wrong.
        reason: String,
    },
}

pub(crate) fn io_err(path: &std::path::Path, e: impl std::fmt::Display) -> CampaignError {
    CampaignError::Io {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}

/// Writes a file atomically (temp + rename).
pub(crate) fn write_atomic(path: &std::path::Path, text: &str) -> Result<(), CampaignError> {
    saltus_dem_core::io::write_atomic(path, text.as_bytes()).map_err(|e| io_err(path, e))
}

/// Seconds since the Unix epoch.
pub(crate) fn now_unix() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// This machine's host name ("unknown" if it cannot be read).
pub fn hostname() -> String {
    nix::unistd::gethostname()
        .ok()
        .and_then(|h| h.into_string().ok())
        .unwrap_or_else(|| "unknown".into())
}

/// Whether process `pid` exists on this machine.
pub fn pid_alive(pid: i64) -> bool {
    i32::try_from(pid)
        .is_ok_and(|p| p > 0 && nix::sys::signal::kill(nix::unistd::Pid::from_raw(p), None).is_ok())
}

/// Hex SHA-256 of a text.
pub(crate) fn sha256(text: &str) -> String {
    use sha2::Digest;
    let d = sha2::Sha256::digest(text.as_bytes());
    d.iter().map(|b| format!("{b:02x}")).collect()
}
