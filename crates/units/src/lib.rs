//! # saltus-units: environments, dimensionless numbers and unit conversion
//!
//! One place for every unit question in saltus.
//!
//! * [`Environment`] is a dimensional description (SI units) of grains and fluid:
//!   ρp, ρf, d, ν, g and, for gases, the speed of sound c and adiabatic exponent k.
//! * [`ControlParameters`] is the paper's dimensionless description (s, Ga and,
//!   optionally, Kn). Every `Environment` maps onto one; the reverse needs a choice of
//!   scales and is provided by [`ControlParameters::to_environment`].
//! * [`Planet`] holds sourced presets (Earth air, Earth water, Mars, Venus, Titan, Triton,
//!   Pluto, snow on Earth); every field can be overridden afterwards.
//! * [`fs`] writes files atomically and durably (temporary + fsync + rename), for every
//!   crate that writes outputs.
//! * [`internal`] documents and converts the simulation's internal unit system:
//!   median diameter `d = 1`, buoyancy-reduced gravity `g̃ = 1`, grain density `ρp = 1`.
//!
//! ## Definitions (Pähtz & Durán, the seed paper)
//!
//! | symbol | definition |
//! | --- | --- |
//! | s | ρp/ρf |
//! | g̃ | (1 − 1/s) g |
//! | Ga | √(s g̃ d³)/ν = √s d⁺^{3/2} |
//! | Θ | u*²/(s g̃ d) = u*⁺²/(s d⁺) |
//! | d⁺ | g̃ d/(g̃ν)^{2/3} = (Ga²/s)^{1/3} |
//! | u*⁺ | u*/(g̃ν)^{1/3} |
//! | Q⁺ | Q/(ρp ν) |
//! | D* | √s d⁺ = s^{1/6} Ga^{2/3} |
//! | Kn | λ/d = √(πk/2) ν/(c d) = √(πk/2)/(c⁺ d⁺) (see [`knudsen_number`] for the seed's typo) |
//! | f_Kn | 1 + Kn [2.49 + 0.84 exp(−1.74/Kn)] |
#![warn(missing_docs)]

mod environment;
pub mod fs;
pub mod internal;
mod planets;

pub use environment::{ControlParameters, Environment, Gas, UnitsError};
pub use planets::{Atmosphere, GasSpecies, Planet};

/// Von Kármán constant used throughout (the seed's κ = 0.4).
pub const KARMAN: f64 = 0.4;

/// Knudsen number of a grain of diameter `d` (m) in a gas of kinematic viscosity `nu`
/// (m²/s), speed of sound `c` (m/s) and adiabatic exponent `k` (dimensionless).
///
/// The mean free path of a hard-sphere gas is λ = (μ/p)·√(π R T/2) (kinetic theory; see
/// Crowe et al. 2012, *Multiphase Flows with Droplets and Particles*). With the ideal-gas
/// law p = ρf R T and the speed of sound c = √(k R T) this is λ = ν √(πk/2)/c, so
///
/// Kn = λ/d = √(πk/2) ν/(c d) = √(πk/2)/(c⁺ d⁺), since c⁺ d⁺ = c d/ν.
///
/// **Correction of the seed.** The seed paper prints Kn = √(πk/2) s/(c⁺d⁺), with an extra
/// factor s. That factor is dimensionally allowed (s is dimensionless) but contradicts the
/// kinetic-theory derivation above and the paper's own remark that f_Kn ≃ 1 for s ≲ 10⁶:
/// with the factor s, Mars (s ≈ 2×10⁵, d = 100 µm) would have Kn ≈ 10³ instead of
/// ≈ 0.05. We follow the algebra; `tests/consistency.rs` checks both forms agree.
pub fn knudsen_number(d: f64, nu: f64, sound_speed: f64, adiabatic_exponent: f64) -> f64 {
    (std::f64::consts::PI * adiabatic_exponent / 2.0).sqrt() * nu / (sound_speed * d)
}

/// The Knudsen correction of Stokes drag (Crowe et al. 2012, as quoted in the seed):
/// f_Kn = 1 + Kn [2.49 + 0.84 exp(−1.74/Kn)]. Returns 1 for Kn = 0; f_Kn ≥ 1 and it
/// increases with Kn. Used through Re_c = 24/f_Kn.
pub fn knudsen_correction(kn: f64) -> f64 {
    if kn <= 0.0 {
        return 1.0;
    }
    1.0 + kn * (2.49 + 0.84 * (-1.74 / kn).exp())
}
