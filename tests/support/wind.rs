//! The wind of the kernel tests and benches (`tests/baseline_kernels.rs`,
//! `benches/dem_kernels.rs`, included with `#[path]`): s = 2000, Ga = 10 in internal units
//! (d = g̃ = ρp = 1), and a log-law fluid velocity u(z) = (6.3/0.4) ln(1 + max(z − z₀, 0)) on
//! the default grid, at rest below z₀.

use saltus::coupling::forces::VelocityTable;
use saltus::drag::Fluid;
use saltus::fluid::GridSpec;

/// The fluid of s = 2000, Ga = 10: ρf = 1/s, ν = √s/Ga.
pub fn fluid() -> Fluid {
    Fluid {
        density: 1.0 / 2000.0,
        viscosity: 2000f64.sqrt() / 10.0,
    }
}

/// The log-law velocity table from height `z0` (d) up.
pub fn log_law(z0: f64) -> VelocityTable {
    let grid = GridSpec::default().build().expect("grid");
    let u: Vec<f64> = grid
        .centres()
        .iter()
        .map(|z| 6.3 / 0.4 * (1.0 + (z - z0).max(0.0)).ln())
        .collect();
    VelocityTable::new(&grid, &u)
}
