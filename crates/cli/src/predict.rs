//! `saltus predict`: the seed's scaling laws as a calculator for any planet.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use serde_json::{Value, json};

use saltus_analysis::laws::{self, Prediction, Regime};
use saltus_analysis::plot::{Figure, Series};
use saltus_units::{ControlParameters, Environment, Gas, Planet};

/// Arguments of `saltus predict`.
#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
pub struct PredictArgs {
    /// Planet preset(s): earth, water, mars, venus, titan, triton, pluto, snow
    /// (comma-separated for a sweep plot). Default: earth.
    #[arg(long, value_delimiter = ',', value_parser = parse_planet)]
    pub planet: Vec<Planet>,
    /// Median grain diameter in m, or a log-spaced sweep FROM:TO:N (e.g. 50e-6:2e-3:20).
    #[arg(long, allow_hyphen_values = true)]
    pub d: Option<String>,
    /// Dimensionless mode: density ratio s = rho_p/rho_f (needs --ga).
    #[arg(long)]
    pub s: Option<f64>,
    /// Dimensionless mode: Galileo number Ga = sqrt(s g~ d^3)/nu (needs --s).
    #[arg(long)]
    pub ga: Option<f64>,
    /// Dimensionless mode: Knudsen number at the median diameter (optional).
    #[arg(long)]
    pub kn: Option<f64>,
    /// Override: grain density, kg/m^3.
    #[arg(long)]
    pub rho_p: Option<f64>,
    /// Override: fluid density, kg/m^3.
    #[arg(long)]
    pub rho_f: Option<f64>,
    /// Override: kinematic viscosity, m^2/s.
    #[arg(long, conflicts_with = "mu")]
    pub nu: Option<f64>,
    /// Override: dynamic viscosity, Pa s.
    #[arg(long)]
    pub mu: Option<f64>,
    /// Override: gravity, m/s^2.
    #[arg(long)]
    pub g: Option<f64>,
    /// Override: speed of sound, m/s (enables the Knudsen number).
    #[arg(long)]
    pub sound_speed: Option<f64>,
    /// Override: adiabatic exponent of the gas.
    #[arg(long)]
    pub gamma: Option<f64>,
    /// Shear velocity u*, m/s (gives the transport rate).
    #[arg(long, conflicts_with = "theta")]
    pub ustar: Option<f64>,
    /// Shields number Theta (gives the transport rate).
    #[arg(long)]
    pub theta: Option<f64>,
    /// Machine-readable JSON output (every quantity with its unit).
    #[arg(long)]
    pub json: bool,
    /// With a sweep over d: draw u*t versus d to this PNG file.
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

fn parse_planet(s: &str) -> Result<Planet, String> {
    Planet::from_name(s).ok_or_else(|| {
        let names: Vec<&str> = Planet::ALL.iter().map(|p| p.name()).collect();
        format!("unknown planet '{s}'; allowed: {}", names.join(", "))
    })
}

/// Most points of a sweep (diameters × planets): enough for any plot, small enough that a
/// typo (`--d 1e-6:1:100000000`) is refused instead of printing for hours.
pub const MAX_SWEEP_POINTS: usize = 10_000;

/// Refuses a prediction with a non-finite number, naming the inputs.
fn check_finite(p: &Prediction, inputs: &str) -> Result<()> {
    if let Some((what, v)) = p.first_non_finite() {
        bail!(
            "{inputs}: the scaling laws give {what} = {v}, not a finite number: the inputs are outside any physical range (check the magnitudes and units: d in m, densities in kg/m^3, nu in m^2/s)"
        );
    }
    Ok(())
}

/// Parses `--d`: a single value or FROM:TO:N (log-spaced, 2 <= N <= MAX_SWEEP_POINTS).
pub fn parse_diameters(text: &str) -> Result<Vec<f64>> {
    let num = |s: &str| -> Result<f64> {
        let v: f64 = s
            .trim()
            .parse()
            .with_context(|| format!("invalid --d '{text}': '{s}' is not a number"))?;
        if !(v.is_finite() && v > 0.0) {
            bail!("invalid --d = {v}: grain diameter must be a finite number > 0 (in m)");
        }
        Ok(v)
    };
    let parts: Vec<&str> = text.split(':').collect();
    match parts.as_slice() {
        [one] => Ok(vec![num(one)?]),
        [a, b, n] => {
            let (a, b) = (num(a)?, num(b)?);
            let n: usize = n
                .trim()
                .parse()
                .ok()
                .filter(|&n| n >= 2)
                .with_context(|| format!("invalid --d '{text}': N must be an integer >= 2"))?;
            if n > MAX_SWEEP_POINTS {
                bail!(
                    "invalid --d '{text}': N = {n} points exceeds the sweep limit of {MAX_SWEEP_POINTS}"
                );
            }
            if b <= a {
                bail!("invalid --d '{text}': TO must exceed FROM");
            }
            Ok((0..n)
                .map(|i| (a.ln() + (b.ln() - a.ln()) * i as f64 / (n - 1) as f64).exp())
                .collect())
        }
        _ => bail!("invalid --d '{text}': give a diameter in m or FROM:TO:N"),
    }
}

/// The environment of a planet preset (or Earth) at diameter d with the overrides applied.
fn environment(args: &PredictArgs, planet: Planet, d: f64) -> Result<Environment> {
    let mut env = planet.environment(d)?;
    if let Some(v) = args.rho_p {
        env.rho_p = v;
    }
    if let Some(v) = args.rho_f {
        env.rho_f = v;
    }
    if let Some(v) = args.nu {
        env.nu = v;
    }
    if let Some(v) = args.mu {
        env.nu = v / env.rho_f;
        if !(v.is_finite() && v > 0.0) {
            bail!("invalid mu = {v}: must be a finite number > 0 (Pa s)");
        }
    }
    if let Some(v) = args.g {
        env.g = v;
    }
    if args.sound_speed.is_some() || args.gamma.is_some() {
        let base = env.gas.unwrap_or(Gas {
            sound_speed: f64::NAN,
            adiabatic_exponent: 1.4,
        });
        env.gas = Some(Gas {
            sound_speed: args.sound_speed.unwrap_or(base.sound_speed),
            adiabatic_exponent: args.gamma.unwrap_or(base.adiabatic_exponent),
        });
        if env.gas.is_some_and(|g| g.sound_speed.is_nan()) {
            bail!("invalid sound_speed: --gamma given for a liquid preset without --sound-speed");
        }
    }
    env.validate()?;
    Ok(env)
}

/// The inputs of one prediction, for error messages.
fn inputs(args: &PredictArgs, planet: Planet, d: f64) -> String {
    let mut t = format!("--planet {planet} --d {d:e} m");
    for (name, v) in [
        ("--rho-p", args.rho_p),
        ("--rho-f", args.rho_f),
        ("--nu", args.nu),
        ("--mu", args.mu),
        ("--g", args.g),
        ("--ustar", args.ustar),
        ("--theta", args.theta),
    ] {
        if let Some(v) = v {
            t.push_str(&format!(" {name} {v:e}"));
        }
    }
    t
}

/// Refuses a --plot path that cannot be written before any work is done.
fn check_plot_path(path: &std::path::Path) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(std::path::Path::new("."));
    if !dir.is_dir() {
        bail!(
            "--plot {}: the directory {} does not exist",
            path.display(),
            dir.display()
        );
    }
    if path.is_dir() {
        bail!(
            "--plot {}: is a directory; give a .png file name",
            path.display()
        );
    }
    Ok(())
}

fn planets(args: &PredictArgs) -> Vec<Planet> {
    if args.planet.is_empty() {
        vec![Planet::EarthAir]
    } else {
        args.planet.clone()
    }
}

/// Runs `saltus predict`.
pub fn run(args: &PredictArgs) -> Result<()> {
    if args.s.is_some() || args.ga.is_some() {
        return run_dimensionless(args);
    }
    let ds = parse_diameters(args.d.as_deref().unwrap_or("250e-6"))?;
    if let Some(t) = args.theta
        && !(t.is_finite() && t > 0.0)
    {
        bail!("invalid theta = {t}: Shields number must be a finite number > 0");
    }
    if let Some(u) = args.ustar
        && !(u.is_finite() && u > 0.0)
    {
        bail!("invalid ustar = {u}: shear velocity must be a finite number > 0 (m/s)");
    }
    let planets = planets(args);
    if ds.len() * planets.len() > MAX_SWEEP_POINTS {
        bail!(
            "a sweep of {} diameters x {} planets = {} points exceeds the sweep limit of {MAX_SWEEP_POINTS}",
            ds.len(),
            planets.len(),
            ds.len() * planets.len()
        );
    }
    if let Some(path) = &args.plot {
        check_plot_path(path)?;
    }
    if ds.len() > 1 || planets.len() > 1 {
        return run_sweep(args, &planets, &ds);
    }
    if args.plot.is_some() {
        bail!("--plot needs a sweep: give --d FROM:TO:N");
    }
    let env = environment(args, planets[0], ds[0])?;
    let theta = args.theta.or(args.ustar.map(|u| env.theta(u)));
    let p = laws::predict(&env.control(), Some(&env), theta);
    check_finite(&p, &inputs(args, planets[0], ds[0]))?;
    if args.json {
        crate::outln!(
            "{}",
            serde_json::to_string_pretty(&json_prediction(&p, Some((planets[0], &env))))?
        );
    } else {
        print_prediction(&p, Some((planets[0], &env)));
    }
    Ok(())
}

fn run_dimensionless(args: &PredictArgs) -> Result<()> {
    let (Some(s), Some(ga)) = (args.s, args.ga) else {
        bail!("dimensionless mode needs both --s and --ga");
    };
    if !args.planet.is_empty() || args.d.is_some() || args.ustar.is_some() {
        bail!(
            "--s/--ga (dimensionless mode) cannot be combined with --planet, --d or --ustar; use --theta"
        );
    }
    let mut c = ControlParameters::new(s, ga)?;
    c.kn = args.kn;
    c.validate()?;
    if let Some(t) = args.theta
        && !(t.is_finite() && t > 0.0)
    {
        bail!("invalid theta = {t}: Shields number must be a finite number > 0");
    }
    let p = laws::predict(&c, None, args.theta);
    check_finite(
        &p,
        &format!(
            "--s {s:e} --ga {ga:e}{}",
            args.theta
                .map_or(String::new(), |t| format!(" --theta {t:e}"))
        ),
    )?;
    if args.json {
        crate::outln!(
            "{}",
            serde_json::to_string_pretty(&json_prediction(&p, None))?
        );
    } else {
        print_prediction(&p, None);
    }
    Ok(())
}

fn regime_name(r: Regime) -> &'static str {
    match r {
        Regime::Saltation => "saltation",
        Regime::TurbulentBedload => "turbulent bedload",
        Regime::ViscousBedload => "viscous bedload",
    }
}

fn print_prediction(p: &Prediction, env: Option<(Planet, &Environment)>) {
    if let Some((planet, e)) = env {
        crate::outln!(
            "saltus predict: {planet}, grains {}, d = {:.4e} m",
            planet.grain_material(),
            e.d
        );
        crate::outln!("environment");
        crate::outln!("  rho_p       = {:<12.5e} kg/m^3", e.rho_p);
        crate::outln!("  rho_f       = {:<12.5e} kg/m^3", e.rho_f);
        crate::outln!(
            "  nu          = {:<12.5e} m^2/s   (mu = {:.4e} Pa s)",
            e.nu,
            e.mu()
        );
        crate::outln!(
            "  g           = {:<12.5} m/s^2   (g~ = {:.5} m/s^2)",
            e.g,
            e.g_tilde()
        );
        if let Some(g) = e.gas {
            crate::outln!(
                "  c           = {:<12.5} m/s     (adiabatic exponent {})",
                g.sound_speed,
                g.adiabatic_exponent
            );
        }
    } else {
        crate::outln!("saltus predict: dimensionless condition");
    }
    crate::outln!("dimensionless numbers");
    crate::outln!("  s           = {:<12.5e} (rho_p/rho_f)", p.s);
    crate::outln!("  Ga          = {:<12.5} (sqrt(s g~ d^3)/nu)", p.ga);
    crate::outln!("  d+          = {:<12.5} (g~ d/(g~ nu)^(2/3))", p.d_plus);
    crate::outln!("  D*          = {:<12.5} (sqrt(s) d+)", p.d_star);
    match p.kn {
        Some(kn) => crate::outln!("  Kn          = {kn:<12.5} f_Kn = {:.5}", p.f_kn),
        None => crate::outln!("  Kn          = n/a          (no gas properties; f_Kn = 1)"),
    }
    crate::outln!(
        "  D* used     = {:<12.5} ({:?})",
        p.d_star_used,
        p.d_star_kind
    );
    crate::outln!(
        "  Ga*sqrt(s)  = {:<12.5} (laws calibrated for > 81)",
        p.ga_sqrt_s
    );
    crate::outln!("  f_s         = {:<12.5} ((1 + sqrt(10/s))^-1)", p.f_s);
    crate::outln!("cessation threshold");
    crate::outln!(
        "  {:<24} {:>13} {:>13} {:>13} {:>13} {:>14}",
        "fit",
        "u*t+ (Ut)",
        "u*t+ (Utgen)",
        "Theta_t (Ut)",
        "Theta_t (gen)",
        "u*t gen [m/s]"
    );
    for t in &p.thresholds {
        crate::outln!(
            "  {:<24} {:>13.5} {:>13.5} {:>13.5e} {:>13.5e} {:>14}",
            t.fit,
            t.ustar_t_plus_saltation,
            t.ustar_t_plus_general,
            t.theta_t_saltation,
            t.theta_t_general,
            t.ustar_t_general_m_s
                .map_or("n/a".into(), |v| format!("{v:.5e}"))
        );
    }
    crate::outln!(
        "regime: {} (predicted hop height (v_z^2)_t/g~ = {:.4} d from (delta_vs))",
        regime_name(p.regime),
        p.hop_height_over_d
    );
    if let Some(theta) = p.theta {
        match p.ustar_m_s {
            Some(u) => crate::outln!("transport rate at Theta = {theta:.5e} (u* = {u:.5e} m/s)"),
            None => crate::outln!("transport rate at Theta = {theta:.5e}"),
        }
        crate::outln!(
            "  {:<24} {:>13} {:>13} {:>16} {:>16}",
            "fit",
            "Q+ (Q)",
            "Q+ (Qgen)",
            "Q (Q) [kg/m/s]",
            "Q (Qgen) [kg/m/s]"
        );
        for r in &p.rates {
            crate::outln!(
                "  {:<24} {:>13.5e} {:>13.5e} {:>16} {:>16}",
                r.fit,
                r.q_plus_saltation,
                r.q_plus_general,
                r.q_saltation_kg_m_s
                    .map_or("n/a".into(), |v| format!("{v:.5e}")),
                r.q_general_kg_m_s
                    .map_or("n/a".into(), |v| format!("{v:.5e}"))
            );
        }
    }
    if p.warnings.is_empty() {
        crate::outln!("warnings: none");
    } else {
        crate::outln!("warnings:");
        for w in &p.warnings {
            crate::outln!("  - [{}] {}", w.code, w.message);
        }
    }
}

fn q(v: f64, unit: &str) -> Value {
    json!({ "value": v, "unit": unit })
}
fn qo(v: Option<f64>, unit: &str) -> Value {
    v.map_or(Value::Null, |v| q(v, unit))
}

fn json_prediction(p: &Prediction, env: Option<(Planet, &Environment)>) -> Value {
    let environment = env.map(|(planet, e)| {
        json!({
            "planet": planet.name(),
            "grain_material": planet.grain_material(),
            "rho_p": q(e.rho_p, "kg/m^3"),
            "rho_f": q(e.rho_f, "kg/m^3"),
            "d": q(e.d, "m"),
            "nu": q(e.nu, "m^2/s"),
            "mu": q(e.mu(), "Pa s"),
            "g": q(e.g, "m/s^2"),
            "g_tilde": q(e.g_tilde(), "m/s^2"),
            "sound_speed": qo(e.gas.map(|g| g.sound_speed), "m/s"),
            "adiabatic_exponent": qo(e.gas.map(|g| g.adiabatic_exponent), "1"),
        })
    });
    let thresholds: Vec<Value> = p
        .thresholds
        .iter()
        .map(|t| {
            json!({
                "fit": t.fit,
                "d_star_min": q(t.law.d_star_min, "1"),
                "ustar_t_plus_min": q(t.law.u_min, "1"),
                "ustar_t_plus_saltation": q(t.ustar_t_plus_saltation, "1"),
                "ustar_t_plus_general": q(t.ustar_t_plus_general, "1"),
                "theta_t_saltation": q(t.theta_t_saltation, "1"),
                "theta_t_general": q(t.theta_t_general, "1"),
                "ustar_t_saltation": qo(t.ustar_t_saltation_m_s, "m/s"),
                "ustar_t_general": qo(t.ustar_t_general_m_s, "m/s"),
            })
        })
        .collect();
    let rates: Vec<Value> = p
        .rates
        .iter()
        .map(|r| {
            json!({
                "fit": r.fit,
                "q_plus_saltation": q(r.q_plus_saltation, "1 (Q/(rho_p nu))"),
                "q_plus_general": q(r.q_plus_general, "1 (Q/(rho_p nu))"),
                "q_saltation": qo(r.q_saltation_kg_m_s, "kg/(m s)"),
                "q_general": qo(r.q_general_kg_m_s, "kg/(m s)"),
            })
        })
        .collect();
    json!({
        "environment": environment,
        "dimensionless": {
            "s": q(p.s, "1"),
            "ga": q(p.ga, "1"),
            "d_plus": q(p.d_plus, "1"),
            "d_star": q(p.d_star, "1"),
            "kn": qo(p.kn, "1"),
            "f_kn": q(p.f_kn, "1"),
            "d_star_used": q(p.d_star_used, "1"),
            "d_star_kind": format!("{:?}", p.d_star_kind),
            "ga_sqrt_s": q(p.ga_sqrt_s, "1"),
            "f_s": q(p.f_s, "1"),
        },
        "thresholds": thresholds,
        "regime": regime_name(p.regime),
        "hop_height": q(p.hop_height_over_d, "d"),
        "theta": qo(p.theta, "1"),
        "ustar": qo(p.ustar_m_s, "m/s"),
        "rates": rates,
        "warnings": p.warnings,
    })
}

fn run_sweep(args: &PredictArgs, planets: &[Planet], ds: &[f64]) -> Result<()> {
    let mut series = Vec::new();
    let mut rows = Vec::new();
    if !args.json {
        crate::outln!(
            "{:<8} {:>11} {:>9} {:>9} {:>9} {:>13} {:>13} {:>12} {:<18}",
            "planet",
            "d [um]",
            "Ga",
            "D* used",
            "f_Kn",
            "u*t sim [m/s]",
            "u*t exp [m/s]",
            "Theta_t sim",
            "regime"
        );
    }
    for (k, &planet) in planets.iter().enumerate() {
        let mut sim = Vec::new();
        let mut exp = Vec::new();
        for &d in ds {
            let env = environment(args, planet, d)?;
            let theta = args.theta.or(args.ustar.map(|u| env.theta(u)));
            let p = laws::predict(&env.control(), Some(&env), theta);
            check_finite(&p, &inputs(args, planet, d))?;
            let us = p.thresholds[0].ustar_t_general_m_s.unwrap_or(f64::NAN);
            let ue = p.thresholds[1].ustar_t_general_m_s.unwrap_or(f64::NAN);
            sim.push((d * 1e6, us));
            exp.push((d * 1e6, ue));
            if args.json {
                rows.push(json!({"planet": planet.name(), "prediction": json_prediction(&p, Some((planet, &env)))}));
            } else {
                crate::outln!(
                    "{:<8} {:>11.4} {:>9.4} {:>9.4} {:>9.4} {:>13.5e} {:>13.5e} {:>12.5e} {:<18}",
                    planet.name(),
                    d * 1e6,
                    p.ga,
                    p.d_star_used,
                    p.f_kn,
                    us,
                    ue,
                    p.thresholds[0].theta_t_general,
                    regime_name(p.regime)
                );
            }
        }
        series.push(Series {
            label: format!("{planet}: simulations (16, 1.6)"),
            points: sim,
            color: Some(k),
            ..Default::default()
        });
        series.push(Series {
            label: format!("{planet}: experiments (18, 2.3)"),
            points: exp,
            dashed: true,
            color: Some(k),
            ..Default::default()
        });
    }
    if args.json {
        crate::outln!("{}", serde_json::to_string_pretty(&Value::Array(rows))?);
    }
    if let Some(path) = &args.plot {
        let fig = Figure {
            title: "Cessation threshold (Utgeneral) versus grain size".into(),
            x_label: "median grain diameter d [um]".into(),
            y_label: "threshold shear velocity u*t [m/s]".into(),
            log_x: true,
            log_y: true,
            series,
            bands: vec![],
        };
        fig.save_png(path, (900, 650))
            .with_context(|| format!("writing plot {}", path.display()))?;
        eprintln!("plot written to {}", path.display());
    }
    Ok(())
}
