//! # saltus
//!
//! A DEM–RANS simulator and toolkit for wind- and water-driven sediment transport on any
//! planet, after Durán, Andreotti & Claudin (2012) as used by Pähtz & Durán (2023).
//!
//! This façade crate re-exports the workspace's library crates so that a library user
//! depends on one crate:
//!
//! | module | crate | what |
//! | --- | --- | --- |
//! | [`units`] | `saltus-units` | environments, planet presets, dimensionless numbers, unit conversion |
//! | [`drag`] | `saltus-drag-laws` | the [`drag::DragLaw`] trait and the paper's drag laws |
//! | [`fluid`] | `saltus-fluid-rans` | the 1D RANS column and [`fluid::TurbulenceClosure`]s |
//! | [`dem`] | `saltus-dem-core` | the quasi-2D DEM and [`dem::ContactModel`]s |
//! | [`coupling`] | `saltus-coupling` | scenes, the coupled DEM–RANS simulation |
//! | [`analysis`] | `saltus-analysis` | scaling laws, statistics, fits, plots, campaign analysis |
//! | [`campaigns`] | `saltus-campaigns` | campaigns of runs: expansion, sizing, local and Slurm execution |
//!
//! Internal units everywhere: median diameter `d = 1`, buoyancy-reduced gravity `g̃ = 1`,
//! grain density `ρp = 1` (see `saltus_units::internal`).
pub use saltus_analysis as analysis;
pub use saltus_campaigns as campaigns;
pub use saltus_coupling as coupling;
pub use saltus_dem_core as dem;
pub use saltus_drag_laws as drag;
pub use saltus_fluid_rans as fluid;
pub use saltus_units as units;
