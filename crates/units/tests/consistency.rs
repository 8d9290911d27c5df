//! Dimensional and dimensionless descriptions agree; presets reproduce the seed's conditions.

use proptest::prelude::*;
use saltus_units::internal::{PlusConversion, Scales};
use saltus_units::{ControlParameters, Environment, Planet, knudsen_correction, knudsen_number};

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// For random dimensional inputs, every dimensionless number computed from the SI
    /// values equals the one computed from (s, Ga) alone, as the seed's identities require:
    /// Ga = √s d⁺^{3/2}, D* = √s d⁺ = s^{1/6}Ga^{2/3}, Θ = u*⁺²/(s d⁺).
    #[test]
    fn dimensional_equals_dimensionless(
        log_rho_p in 2.5f64..4.0, log_s in 0.5f64..7.5, log_d in -5.0f64..-2.0,
        log_nu in -7.0f64..0.0, g in 0.1f64..10.0, log_theta in -4.0f64..0.0,
    ) {
        let rho_p = 10f64.powf(log_rho_p);
        let s = 10f64.powf(log_s);
        let env = Environment::new(rho_p, rho_p / s, 10f64.powf(log_d), 10f64.powf(log_nu), g).unwrap();
        let c = env.control();
        prop_assert!(rel(c.s, s) < 1e-12);
        prop_assert!(rel(env.d_plus(), c.d_plus()) < 1e-12);
        prop_assert!(rel(c.ga, c.s.sqrt() * c.d_plus().powf(1.5)) < 1e-12);
        prop_assert!(rel(c.d_star(), c.s.powf(1.0 / 6.0) * c.ga.powf(2.0 / 3.0)) < 1e-12);
        let theta = 10f64.powf(log_theta);
        let ustar = env.ustar(theta);
        prop_assert!(rel(env.theta(ustar), theta) < 1e-12);
        prop_assert!(rel(c.ustar_plus(theta), env.ustar_plus(ustar)) < 1e-12);
        // Round trip through to_environment keeps (s, Ga).
        let back = c.to_environment(env.d, env.rho_p, env.g).unwrap();
        prop_assert!(rel(back.ga(), c.ga) < 1e-12);
        prop_assert!(rel(back.nu, env.nu) < 1e-12);
        // Internal units: nu_int = nu / sqrt(g~ d^3), tau_int = rho_f u*^2 / (rho_p g~ d) = Theta.
        let sc = Scales::of(&env);
        prop_assert!(rel(env.nu / (sc.velocity * sc.length), c.nu_internal()) < 1e-12);
        prop_assert!(rel(env.rho_f * ustar * ustar / sc.stress, theta) < 1e-12);
        // Q+ = Q/(rho_p nu) equals the internal flux converted with PlusConversion.
        let q_si = 0.0123;
        let plus = PlusConversion::new(&c);
        prop_assert!(rel(plus.mass_flux(q_si / sc.mass_flux), env.q_plus(q_si)) < 1e-12);
        prop_assert!(rel(plus.velocity(ustar / sc.velocity), env.ustar_plus(ustar)) < 1e-12);
        prop_assert!(rel(plus.length(1.0), env.d_plus()) < 1e-12);
    }

    /// Kn computed dimensionally (√(πk/2) ν/(c d)) equals the dimensionless form
    /// √(πk/2)/(c⁺ d⁺) without the seed's extra factor s.
    #[test]
    fn knudsen_forms_agree(
        log_s in 1.0f64..7.5, log_d in -5.0f64..-3.0, log_nu in -5.0f64..-1.0,
        c in 50.0f64..500.0, k in 1.1f64..1.66,
    ) {
        let rho_p = 1000.0;
        let s = 10f64.powf(log_s);
        let env = Environment::new(rho_p, rho_p / s, 10f64.powf(log_d), 10f64.powf(log_nu), 3.0)
            .unwrap().with_gas(c, k).unwrap();
        let c_plus = c / env.plus_velocity();
        let dimless = ControlParameters::new(env.s(), env.ga()).unwrap()
            .with_sound_speed_plus(c_plus, k).unwrap();
        prop_assert!(rel(env.kn().unwrap(), dimless.kn.unwrap()) < 1e-10);
        prop_assert!(rel(env.kn().unwrap(), knudsen_number(env.d, env.nu, c, k)) < 1e-14);
    }

    /// f_Kn >= 1 and increasing in Kn.
    #[test]
    fn f_kn_monotone(kn in 1e-6f64..1e3, factor in 1.0001f64..10.0) {
        let f = knudsen_correction(kn);
        prop_assert!(f >= 1.0);
        prop_assert!(knudsen_correction(kn * factor) > f);
    }
}

/// The seed's Table 1 footnote: Mars ≈ (s = 2.5e5, Ga = 1) at d ≈ 100 µm and Pluto
/// ≈ (s = 1e7, Ga = 0.2) at d ≈ 200 µm. Our presets come from independently sourced
/// atmospheric data, so agreement to a factor ~1.5 in s and ~30 % in Ga is what we expect.
#[test]
fn presets_reproduce_seed_conditions() {
    let mars = Planet::Mars.environment(100e-6).unwrap();
    assert!((1.5e5..3.5e5).contains(&mars.s()), "Mars s = {}", mars.s());
    assert!((0.8..1.4).contains(&mars.ga()), "Mars Ga = {}", mars.ga());
    let pluto = Planet::Pluto.environment(200e-6).unwrap();
    assert!((5e6..1.5e7).contains(&pluto.s()), "Pluto s = {}", pluto.s());
    assert!(
        (0.15..0.3).contains(&pluto.ga()),
        "Pluto Ga = {}",
        pluto.ga()
    );
    // physics.md §3.5 [X]: Pluto at 200 µm has Kn ≈ 1.5, f_Kn ≈ 5.3.
    let kn = pluto.kn().unwrap();
    assert!((1.0..2.2).contains(&kn), "Pluto Kn = {kn}");
    // The seed: "f_Kn ≃ 1 for s ≲ 1e6" — Mars is continuum.
    assert!(mars.f_kn() < 1.2, "Mars f_Kn = {}", mars.f_kn());
    // Earth air: ISO 2533 values.
    let earth = Planet::EarthAir.environment(250e-6).unwrap();
    assert!(rel(earth.rho_f, 1.225) < 2e-3, "rho_air = {}", earth.rho_f);
    assert!(rel(earth.mu(), 1.7894e-5) < 2e-3, "mu_air = {}", earth.mu());
    assert!(rel(earth.gas.unwrap().sound_speed, 340.29) < 2e-3);
    // Water: nu ≈ 1.0e-6 m²/s at 20 °C.
    let water = Planet::EarthWater.environment(250e-6).unwrap();
    assert!(rel(water.nu, 1.0034e-6) < 1e-3);
    assert!(water.kn().is_none());
}

#[test]
fn bad_inputs_name_the_field() {
    let e = Environment::new(-1.0, 1.0, 1e-4, 1e-5, 9.81).unwrap_err();
    assert!(e.to_string().contains("rho_p = -1"), "{e}");
    let e = Environment::new(2650.0, 1.0, 0.0, 1e-5, 9.81).unwrap_err();
    assert!(e.to_string().contains("invalid d = 0"), "{e}");
    let e = Environment::new(2650.0, 3000.0, 1e-4, 1e-5, 9.81).unwrap_err();
    assert!(
        e.to_string().contains("rho_f") && e.to_string().contains("below rho_p"),
        "{e}"
    );
    let e = Environment::new(2650.0, 1.0, 1e-4, f64::NAN, 9.81).unwrap_err();
    assert!(e.to_string().contains("nu = NaN"), "{e}");
    let e = ControlParameters::new(0.5, 10.0).unwrap_err();
    assert!(e.to_string().contains("invalid s = 0.5"), "{e}");
    assert!(Planet::from_name("mars").is_some());
    assert!(Planet::from_name("vulcan").is_none());
}

/// Scene files name planets as `saltus scene` documents them (`earth`, `water`, `snow`, ...),
/// by their snake-case serialisation (`earth_air`) or by the variant name (`EarthAir`).
#[test]
fn planet_names_of_the_cli_and_the_variants_deserialise() {
    for p in Planet::ALL {
        let variant = format!("{p:?}");
        for name in [p.name().to_string(), variant] {
            let back: Planet = ron::from_str(&name).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(back, p, "{name}");
        }
        let written = ron::to_string(&p).unwrap();
        assert_eq!(ron::from_str::<Planet>(&written).unwrap(), p);
    }
    assert!(ron::from_str::<Planet>("jupiter").is_err());
}
