//! # saltus-analysis: scaling laws, fits, statistics and plots
//!
//! Usable without running a simulation:
//!
//! * [`laws`]: the seed's cessation-threshold and transport-rate laws, dimensionless and
//!   dimensional (with the seed's misprinted prefactors corrected), validity warnings, and
//!   [`laws::predict`], the calculator behind `saltus predict`;
//! * [`equilibrium`]: where a time series becomes stationary (Chodera 2016; MSER);
//! * [`fit`]: the recommended extrapolation Q = c1(u*² − u*t²) + c2(u*² − u*t²)² by
//!   nonlinear least squares with uncertainties;
//! * [`stats`]: the seed's layer averages, transport rate, grain-borne stresses, bed surface,
//!   loads and velocities, regime, and batch-means errors of correlated time series;
//! * [`vtk`]: particle snapshots for ParaView;
//! * [`plot`]: PNG and SVG figures without system libraries;
//! * [`campaign`]: campaign analysis from run summaries: per-condition thresholds from
//!   eq. (taug) and from Q(Θ), regimes, tables and figures.
#![warn(missing_docs)]

pub mod campaign;
pub mod equilibrium;
pub mod fit;
pub mod laws;
pub mod plot;
pub mod stats;
pub mod vtk;

/// Writes a file atomically and durably ([`saltus_units::fs::write_atomic`]).
pub(crate) fn write_file(path: &std::path::Path, bytes: &[u8]) -> Result<(), AnalysisError> {
    saltus_units::fs::write_atomic(path, bytes).map_err(AnalysisError::from)
}

impl From<saltus_units::fs::WriteError> for AnalysisError {
    fn from(e: saltus_units::fs::WriteError) -> Self {
        AnalysisError::Io {
            path: e.path.display().to_string(),
            reason: e.reason,
        }
    }
}

/// Errors of the analysis crate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum AnalysisError {
    /// An input value is out of range.
    #[error("invalid {field} = {value}: {allowed}")]
    Invalid {
        /// Field name.
        field: &'static str,
        /// Value given.
        value: f64,
        /// What is allowed.
        allowed: &'static str,
    },
    /// A malformed CSV line.
    #[error("malformed CSV at line {line}: {reason}")]
    Csv {
        /// 1-based line number (0 if unknown).
        line: u64,
        /// What is wrong.
        reason: String,
    },
    /// A common averaging window that cannot be applied to a run (`RunRecord::rewindow`).
    #[error("window: {0}")]
    Window(String),
    /// Plotting failed.
    #[error("plot failed: {0}")]
    Plot(String),
    /// I/O failed.
    #[error("I/O error on {path}: {reason}")]
    Io {
        /// File.
        path: String,
        /// OS message.
        reason: String,
    },
}
