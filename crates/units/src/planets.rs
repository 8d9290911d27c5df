//! Planet presets with sourced values.
//!
//! Gas properties are computed from a cited surface pressure and temperature and the gas's
//! composition: density from the ideal-gas law, viscosity from Sutherland's law with the
//! constants of White (2006, *Viscous Fluid Flow*, 3rd ed., Table 1-2), speed of sound
//! c = √(k R T/M). Sutherland's law is fitted near room temperature; at 40–90 K it is an
//! extrapolation (a few-% to ~20 % uncertainty in μ), which is smaller than the spread of
//! the surface conditions themselves. Every number can be overridden on the returned
//! [`Environment`].

use serde::{Deserialize, Serialize};

use crate::{Environment, UnitsError};

/// Universal gas constant, J/(mol K) (CODATA 2018, exact).
const R_UNIVERSAL: f64 = 8.314_462_618;

/// A gas species with Sutherland constants.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum GasSpecies {
    /// Dry air: M = 28.9644 g/mol (ISO 2533), Sutherland μ0 = 1.716e-5 Pa s at 273 K,
    /// S = 111 K (White 2006), k = 1.4.
    Air,
    /// Molecular nitrogen N₂: M = 28.0134 g/mol, μ0 = 1.663e-5 Pa s at 273 K, S = 107 K
    /// (White 2006), k = 1.4.
    Nitrogen,
    /// Carbon dioxide CO₂: M = 44.0095 g/mol, μ0 = 1.370e-5 Pa s at 273 K, S = 222 K
    /// (White 2006), k = 1.30 (c_p/c_v of CO₂ near 200–300 K).
    CarbonDioxide,
}

impl GasSpecies {
    /// Molar mass, kg/mol.
    pub fn molar_mass(self) -> f64 {
        match self {
            GasSpecies::Air => 0.028_964_4,
            GasSpecies::Nitrogen => 0.028_013_4,
            GasSpecies::CarbonDioxide => 0.044_009_5,
        }
    }
    /// Adiabatic exponent k.
    pub fn adiabatic_exponent(self) -> f64 {
        match self {
            GasSpecies::Air | GasSpecies::Nitrogen => 1.4,
            GasSpecies::CarbonDioxide => 1.30,
        }
    }
    /// Dynamic viscosity μ(T) from Sutherland's law, Pa s.
    pub fn viscosity(self, temperature: f64) -> f64 {
        let (mu0, t0, s) = match self {
            GasSpecies::Air => (1.716e-5, 273.0, 111.0),
            GasSpecies::Nitrogen => (1.663e-5, 273.0, 107.0),
            GasSpecies::CarbonDioxide => (1.370e-5, 273.0, 222.0),
        };
        mu0 * (temperature / t0).powf(1.5) * (t0 + s) / (temperature + s)
    }
}

/// A surface atmosphere: species, pressure (Pa) and temperature (K).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Atmosphere {
    /// Gas species.
    pub species: GasSpecies,
    /// Surface pressure, Pa.
    pub pressure: f64,
    /// Surface temperature, K.
    pub temperature: f64,
}

impl Atmosphere {
    /// Ideal-gas density ρ = p M/(R T), kg/m³.
    pub fn density(&self) -> f64 {
        self.pressure * self.species.molar_mass() / (R_UNIVERSAL * self.temperature)
    }
    /// Kinematic viscosity ν = μ/ρ, m²/s.
    pub fn kinematic_viscosity(&self) -> f64 {
        self.species.viscosity(self.temperature) / self.density()
    }
    /// Speed of sound c = √(k R T/M), m/s.
    pub fn sound_speed(&self) -> f64 {
        (self.species.adiabatic_exponent() * R_UNIVERSAL * self.temperature
            / self.species.molar_mass())
        .sqrt()
    }
}

/// Planetary presets. Each names the grain material assumed.
///
/// In scene files (serde) a preset may be named as on the command line (`earth`, `water`,
/// `mars`, `venus`, `titan`, `triton`, `pluto`, `snow`, as `saltus scene` documents), by its
/// snake-case name (`earth_air`, `earth_water`, `earth_snow`: what serialisation writes) or
/// by the variant name (`EarthAir`, `Mars`, ...).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Planet {
    /// Earth, air at sea level, quartz sand.
    ///
    /// ISO 2533 standard atmosphere at sea level: p = 101 325 Pa, T = 288.15 K (gives
    /// ρ = 1.225 kg/m³, μ = 1.79e-5 Pa s as tabulated). g = 9.80665 m/s² (standard
    /// gravity, CGPM 1901). Quartz ρp = 2650 kg/m³.
    #[serde(alias = "earth", alias = "air", alias = "EarthAir")]
    EarthAir,
    /// Earth, water at 20 °C, quartz sand.
    ///
    /// ρf = 998.2 kg/m³, μ = 1.0016e-3 Pa s (IAPWS-95 / IAPWS 2008 viscosity formulation, as
    /// tabulated in the CRC Handbook of Chemistry and Physics). Quartz ρp = 2650 kg/m³.
    #[serde(alias = "water", alias = "EarthWater")]
    EarthWater,
    /// Mars, CO₂ atmosphere, basaltic sand.
    ///
    /// p = 636 Pa (6.36 mbar at the mean radius), T = 210 K (mean surface temperature),
    /// g = 3.71 m/s²: NASA NSSDC Mars Fact Sheet (Williams; ESA's "Meet Mars" gives 6.35 mbar
    /// and 3.711 m/s²). Basalt ρp = 3000 kg/m³ (dark Martian dune sand is basaltic).
    #[serde(alias = "Mars")]
    Mars,
    /// Venus, CO₂ atmosphere, basaltic sand.
    ///
    /// p = 9.2 MPa (92 bar), T = 737 K, g = 8.87 m/s²: NASA NSSDC Venus Fact Sheet (which
    /// lists ρ ≈ 65 kg/m³; the ideal gas gives 66). Basalt ρp = 3000 kg/m³.
    #[serde(alias = "Venus")]
    Venus,
    /// Titan, N₂ atmosphere, organic sand.
    ///
    /// p = 146 700 Pa, T = 93.65 K: Huygens HASI at the surface (Fulchignoni et al. 2005,
    /// Nature 438, 785). g = 1.352 m/s² (NASA NSSDC Saturnian Satellite Fact Sheet).
    /// Grains: organic (hydrocarbon/nitrile) sand, ρp = 1000 kg/m³ — an *assumption*; the
    /// literature uses 800–1500 kg/m³.
    #[serde(alias = "Titan")]
    Titan,
    /// Triton, N₂ atmosphere, nitrogen-ice grains.
    ///
    /// p = 1.4 Pa (14 µbar), T = 38 K: Voyager 2 (Tyler et al. 1989, Science 246, 1466;
    /// LPI and Britannica summaries give 14 µbar and 38 K). g = 0.779 m/s² (NASA NSSDC
    /// Neptunian Satellite Fact Sheet). Grains: solid N₂, ρp = 1000 kg/m³ (solid nitrogen is
    /// 0.95–1.03 g/cm³ between 35 and 63 K; Scott 1976, Phys. Rep. 27, 89) — the grain
    /// material of Triton's streaks is not known.
    #[serde(alias = "Triton")]
    Triton,
    /// Pluto, N₂ atmosphere, methane-ice sand.
    ///
    /// p = 1.0 Pa (10 µbar, New Horizons REX radio occultation, 2015; Hinson et al. 2017,
    /// Icarus 290, 96), T = 45 K (near-surface, New Horizons; Britannica), g = 0.62 m/s²
    /// (NASA NSSDC Pluto Fact Sheet). Grains: methane ice (Telfer et al. 2018, Science 360,
    /// 992: dunes of 200–300 µm methane-ice grains), ρp = 500 kg/m³ (solid CH₄ ≈ 0.5 g/cm³).
    #[serde(alias = "Pluto")]
    Pluto,
    /// Earth, snow: ice grains in air at −10 °C at sea level.
    ///
    /// p = 101 325 Pa, T = 263.15 K, dry air; ice Ih ρp = 917 kg/m³ (at 0 °C; CRC Handbook).
    /// g = 9.80665 m/s².
    #[serde(alias = "snow", alias = "EarthSnow")]
    EarthSnow,
}

impl Planet {
    /// All presets, in a fixed order.
    pub const ALL: [Planet; 8] = [
        Planet::EarthAir,
        Planet::EarthWater,
        Planet::Mars,
        Planet::Venus,
        Planet::Titan,
        Planet::Triton,
        Planet::Pluto,
        Planet::EarthSnow,
    ];

    /// Name used on the command line (`earth`, `water`, `mars`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Planet::EarthAir => "earth",
            Planet::EarthWater => "water",
            Planet::Mars => "mars",
            Planet::Venus => "venus",
            Planet::Titan => "titan",
            Planet::Triton => "triton",
            Planet::Pluto => "pluto",
            Planet::EarthSnow => "snow",
        }
    }

    /// Parses a command-line name (also accepts `earth_air`, `earth_water`, `earth_snow`).
    pub fn from_name(name: &str) -> Option<Planet> {
        let n = name.to_ascii_lowercase();
        Planet::ALL.into_iter().find(|p| {
            p.name() == n
                || matches!(
                    (p, n.as_str()),
                    (Planet::EarthAir, "earth_air" | "air")
                        | (Planet::EarthWater, "earth_water")
                        | (Planet::EarthSnow, "earth_snow")
                )
        })
    }

    /// The grain material assumed by this preset.
    pub fn grain_material(self) -> &'static str {
        match self {
            Planet::EarthAir | Planet::EarthWater => "quartz (2650 kg/m^3)",
            Planet::Mars | Planet::Venus => "basalt (3000 kg/m^3)",
            Planet::Titan => "organic sand (1000 kg/m^3, assumed)",
            Planet::Triton => "nitrogen ice (1000 kg/m^3)",
            Planet::Pluto => "methane ice (500 kg/m^3)",
            Planet::EarthSnow => "ice (917 kg/m^3)",
        }
    }

    /// The fluid: the surface atmosphere for gases, `None` for water.
    pub fn atmosphere(self) -> Option<Atmosphere> {
        let (species, pressure, temperature) = match self {
            Planet::EarthAir => (GasSpecies::Air, 101_325.0, 288.15),
            Planet::EarthWater => return None,
            Planet::Mars => (GasSpecies::CarbonDioxide, 636.0, 210.0),
            Planet::Venus => (GasSpecies::CarbonDioxide, 9.2e6, 737.0),
            Planet::Titan => (GasSpecies::Nitrogen, 146_700.0, 93.65),
            Planet::Triton => (GasSpecies::Nitrogen, 1.4, 38.0),
            Planet::Pluto => (GasSpecies::Nitrogen, 1.0, 45.0),
            Planet::EarthSnow => (GasSpecies::Air, 101_325.0, 263.15),
        };
        Some(Atmosphere {
            species,
            pressure,
            temperature,
        })
    }

    /// Gravitational acceleration, m/s².
    pub fn gravity(self) -> f64 {
        match self {
            Planet::EarthAir | Planet::EarthWater | Planet::EarthSnow => 9.806_65,
            Planet::Mars => 3.71,
            Planet::Venus => 8.87,
            Planet::Titan => 1.352,
            Planet::Triton => 0.779,
            Planet::Pluto => 0.62,
        }
    }

    /// Grain density, kg/m³.
    pub fn grain_density(self) -> f64 {
        match self {
            Planet::EarthAir | Planet::EarthWater => 2650.0,
            Planet::Mars | Planet::Venus => 3000.0,
            Planet::Titan | Planet::Triton => 1000.0,
            Planet::Pluto => 500.0,
            Planet::EarthSnow => 917.0,
        }
    }

    /// The environment for grains of median diameter `d` (m).
    pub fn environment(self, d: f64) -> Result<Environment, UnitsError> {
        let rho_p = self.grain_density();
        let g = self.gravity();
        match self.atmosphere() {
            None => Environment::with_dynamic_viscosity(rho_p, 998.2, d, 1.0016e-3, g),
            Some(a) => Environment::new(rho_p, a.density(), d, a.kinematic_viscosity(), g)?
                .with_gas(a.sound_speed(), a.species.adiabatic_exponent()),
        }
    }
}

impl std::fmt::Display for Planet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
