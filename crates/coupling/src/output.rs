//! Run outputs: the summary with errors, CSV profiles and time series (units in the
//! headers), plots, VTK snapshots. Every file is written atomically (a reader never sees a
//! half-written file).

use std::fmt::Write as _;
use std::path::Path;

use serde_json::{Value, json};

use saltus_analysis::laws;
use saltus_analysis::plot::{Band, Figure, Series, save_panels_png};
use saltus_analysis::stats::{Profiles, TransportQuantities, interpolate_within, regime};
use saltus_dem_core::{ContactModel, ContactStats, Grains};
use saltus_drag_laws::{DragLaw, DragModel};
use saltus_fluid_rans::TurbulenceClosure;
use saltus_units::internal::{PlusConversion, Scales};

use crate::sim::{ErrorRecord, Simulation, StopReason};
use crate::window::{self, FluidSums, Stationarity};
use crate::{CouplingError, Resolved, Scene};

/// The fluid's time-averaged profiles (at the statistics samples).
#[derive(Debug, Clone)]
pub struct FluidProfiles {
    /// Cell centres (d).
    pub z: Vec<f64>,
    /// Faces below the top (d).
    pub z_faces: Vec<f64>,
    /// Time-averaged velocity (√(g̃d)).
    pub u: Vec<f64>,
    /// Final velocity.
    pub u_final: Vec<f64>,
    /// Final mixing length at the faces (d).
    pub l_m: Vec<f64>,
    /// Time-averaged fluid shear stress at the faces (ρp g̃ d).
    pub tau_f: Vec<f64>,
    /// Time-averaged grain-borne stress of the exchange, ∫_z^H F dz′, at the faces.
    pub tau_g: Vec<f64>,
    /// Time-averaged solid fraction per cell.
    pub phi: Vec<f64>,
}

/// Everything a finished (or stopped) run reports.
#[derive(Debug, Clone)]
pub struct RunReport {
    /// The scene.
    pub scene: Scene,
    /// Its condition.
    pub resolved: Resolved,
    /// DEM time step (√(d/g̃)).
    pub dt: f64,
    /// Shortest binary contact time (√(d/g̃)).
    pub contact_time: f64,
    /// Steps taken.
    pub steps: u64,
    /// Simulated time.
    pub time: f64,
    /// Averaging start.
    pub t_average: f64,
    /// Wall seconds.
    pub wall: f64,
    /// Grains (mobile, glued).
    pub grains: (usize, usize),
    /// Largest overlap of the last step (d).
    pub max_overlap: f64,
    /// Averaged grain profiles.
    pub profiles: Option<Profiles>,
    /// Transport quantities.
    pub quantities: Option<TransportQuantities>,
    /// Fluid profiles.
    pub fluid: Option<FluidProfiles>,
    /// Sample times and instantaneous Q, τ_g(0), M0.
    pub series: [Vec<f64>; 4],
    /// Error-versus-run-time records.
    pub records: Vec<ErrorRecord>,
    /// Final running estimates.
    pub last: ErrorRecord,
    /// Momentum balance: (largest |τ_f + τ_g − τ|/τ, at z).
    pub balance: Option<(f64, f64)>,
    /// The balance with the fluid's own momentum change added back, (largest relative
    /// residual, at z): it adds back exactly the discrete equation's terms, so it checks the
    /// solver and the exchange bookkeeping (the fluid receives exactly minus what the grains
    /// got), not the physics.
    pub residual: Option<(f64, f64)>,
    /// Where Q became stationary and the estimates over the part kept.
    pub stationarity: Option<Stationarity>,
    /// Contact diagnostics of the whole run (run-maximum overlap, impacts, ...).
    pub contact: ContactStats,
    /// Flight diagnostics over the part of the window kept.
    pub flight: FlightReport,
    /// Whether transport ceased during the window (see [`FlightReport`]).
    pub transport_ceased: Option<bool>,
    /// Warnings about how far to trust the run.
    pub warnings: Vec<String>,
    /// Mean speed of the mobile grains at the last sample (√(g̃d)).
    pub mean_speed_final: f64,
    /// Its mean over the samples kept.
    pub mean_speed_kept: f64,
}

/// Flight diagnostics (grains in flight: centre more than [`crate::FLIGHT_HEIGHT`] above the
/// bed-surface estimate).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FlightReport {
    /// Mean number of grains in flight over the samples kept.
    pub mean_in_flight: f64,
    /// Fraction of the samples kept with no grain in flight (intermittency).
    pub intermittency: f64,
    /// Mean hop length: distance flown / take-offs over the whole window (d); NaN without
    /// take-offs. Both are sampled every `sample_every`, so this is a coarse estimate with
    /// known biases: only the part of a hop above z_s + [`crate::FLIGHT_HEIGHT`] counts (short
    /// of the full hop by the legs near the bed), hops that stay below that height or take off
    /// and land between two samples are missed (longer mean), and v_x Δt between samples
    /// stands for the path flown. It is meant for the L/3 warning, not as a measurement of
    /// the hop-length law.
    pub mean_hop_length: f64,
    /// Take-offs counted.
    pub takeoffs: u64,
}

pub use saltus_analysis::campaign::CEASED_FRACTION;

impl RunReport {
    /// Collects the report of a simulation.
    pub fn of<D: DragLaw, C: ContactModel + Copy, T: TurbulenceClosure>(
        sim: &Simulation<D, C, T>,
    ) -> Self {
        let g = sim.dem.grains();
        let glued = g.glued_count();
        let stationarity = sim.stationarity();
        let first = stationarity.as_ref().map_or(0, |st| st.first_block);
        let merged = window::merged(&sim.stats.blocks, first);
        let profiles = merged
            .as_ref()
            .filter(|(p, _)| p.samples > 0)
            .map(|(p, _)| p.profiles());
        let fluid = sim.fluid.as_ref().map(|f| {
            let grid = f.column.grid();
            let n = grid.len();
            let empty = FluidSums::new(n);
            let sums = merged.as_ref().map_or(&empty, |(_, s)| s);
            let inv = if sums.samples > 0 {
                1.0 / sums.samples as f64
            } else {
                0.0
            };
            let mut tg = vec![0.0; n];
            let mut acc = 0.0;
            for i in (0..n).rev() {
                acc += sums.force[i] * inv * grid.widths()[i];
                tg[i] = acc;
            }
            FluidProfiles {
                z: grid.centres().to_vec(),
                z_faces: grid.faces()[..n].to_vec(),
                u: sums.u.iter().map(|v| v * inv).collect(),
                u_final: f.column.velocity().to_vec(),
                l_m: f.column.mixing_length()[..n].to_vec(),
                tau_f: sums.tau_f.iter().map(|v| v * inv).collect(),
                tau_g: tg,
                phi: sums.phi.iter().map(|v| v * inv).collect(),
            }
        });
        // flight diagnostics over the kept samples
        let st = &sim.stats;
        let k0 = stationarity
            .as_ref()
            .map_or(0, |x| st.t.len() - x.samples_kept);
        let kept = &st.in_flight[k0.min(st.in_flight.len())..];
        let flight = FlightReport {
            mean_in_flight: if kept.is_empty() {
                f64::NAN
            } else {
                kept.iter().sum::<f64>() / kept.len() as f64
            },
            intermittency: if kept.is_empty() {
                f64::NAN
            } else {
                kept.iter().filter(|&&n| n == 0.0).count() as f64 / kept.len() as f64
            },
            mean_hop_length: if st.flight.takeoffs > 0 {
                st.flight.distance / st.flight.takeoffs as f64
            } else {
                f64::NAN
            },
            takeoffs: st.flight.takeoffs,
        };
        let transport_ceased = saltus_analysis::campaign::transport_ceased(&st.q);
        let contact = sim.dem.contact_stats().clone();
        let warnings = warnings(
            sim,
            &contact,
            &flight,
            stationarity.as_ref(),
            transport_ceased,
        );
        Self {
            scene: sim.scene.clone(),
            resolved: sim.resolved.clone(),
            dt: sim.dem.dt(),
            contact_time: sim.dem.contact_time(),
            steps: sim.dem.step_count(),
            time: sim.dem.time(),
            t_average: sim.clock.t_average,
            wall: sim.wall(),
            grains: (g.len() - glued, glued),
            max_overlap: sim.dem.diagnostics().max_overlap,
            profiles,
            quantities: sim.quantities(),
            fluid,
            series: [
                sim.stats.t.clone(),
                sim.stats.q.clone(),
                sim.stats.tau_g0.clone(),
                sim.stats.m0.clone(),
            ],
            records: sim.stats.records.clone(),
            last: sim.record(),
            balance: sim.momentum_balance(),
            residual: sim.momentum_residual(),
            stationarity,
            contact,
            flight,
            transport_ceased,
            warnings,
            mean_speed_final: sim.stats.mean_speed.last().copied().unwrap_or(f64::NAN),
            mean_speed_kept: {
                let v = &sim.stats.mean_speed[k0.min(sim.stats.mean_speed.len())..];
                if v.is_empty() {
                    f64::NAN
                } else {
                    v.iter().sum::<f64>() / v.len() as f64
                }
            },
        }
    }
}

/// Largest overlap (relative to d) the contacts are meant to keep at impacts.
pub const OVERLAP_TARGET: f64 = 0.02;
/// Fewer grains in flight on average than this, and a saltation run reports the decay of a
/// few hops rather than equilibrium transport.
pub const MIN_GRAINS_IN_FLIGHT: f64 = 10.0;

/// The run's warnings: how far to trust it.
fn warnings<D: DragLaw, C: ContactModel + Copy, T: TurbulenceClosure>(
    sim: &Simulation<D, C, T>,
    contact: &ContactStats,
    flight: &FlightReport,
    st: Option<&Stationarity>,
    ceased: Option<bool>,
) -> Vec<String> {
    let mut w = Vec::new();
    let length = sim.scene.domain.length;
    if let Some(st) = st
        && !st.detection.stationary
    {
        w.push(format!(
            "Q never became stationary in the window: {}",
            st.detection.reason.as_deref().unwrap_or("")
        ));
    }
    if ceased == Some(true) {
        w.push(
            "transport ceased during the window (Q in its last fifth below 5 % of its mean): a finite box lost its grains in flight; eq. (taug) does not apply"
                .into(),
        );
    }
    if flight.mean_hop_length.is_finite() && flight.mean_hop_length > length / 3.0 {
        w.push(format!(
            "mean hop length {:.0} d is longer than L/3 = {:.0} d: grains meet their own wake through the periodic boundary; use a longer domain",
            flight.mean_hop_length,
            length / 3.0
        ));
    }
    if contact.top_hits > 0 {
        w.push(format!(
            "grains hit the top of the domain {} times: raise the domain height",
            contact.top_hits
        ));
    }
    let hop = sim.quantities().map(|q| q.hop_height).unwrap_or(0.0);
    if hop >= 1.0
        && flight.mean_in_flight.is_finite()
        && flight.mean_in_flight < MIN_GRAINS_IN_FLIGHT
    {
        w.push(format!(
            "only {:.1} grains in flight on average (< {MIN_GRAINS_IN_FLIGHT}): what this reports may be the decay of a few hops; use a longer domain",
            flight.mean_in_flight
        ));
    }
    if contact.run_max_overlap > OVERLAP_TARGET {
        w.push(format!(
            "largest overlap {:.3} d exceeds {OVERLAP_TARGET} d (p99 at impacts {}): stiffen the contacts",
            contact.run_max_overlap,
            contact
                .impact_peak_quantile(0.99)
                .map_or("n/a".into(), |p| format!("{p:.3} d"))
        ));
    }
    if contact.glued_impacts > 0 {
        w.push(format!(
            "{} impacts reached the glued bottom layer: deepen the bed",
            contact.glued_impacts
        ));
    }
    if contact.floor_contacts > 0 {
        w.push(format!(
            "mobile grains touched the bottom wall ({} grain-steps): the bed was excavated to the floor; deepen it",
            contact.floor_contacts
        ));
    }
    w
}

fn io(path: &Path, e: impl std::fmt::Display) -> CouplingError {
    CouplingError::Io {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}

/// Every output goes through the shared atomic writer (temporary + fsync + rename).
fn write(path: &Path, text: &str) -> Result<(), CouplingError> {
    saltus_units::fs::write_atomic(path, text.as_bytes()).map_err(|e| CouplingError::Io {
        path: e.path.display().to_string(),
        reason: e.reason,
    })
}

fn q(value: f64, unit: &str) -> Value {
    json!({"value": value, "unit": unit})
}
fn qe(value: f64, error: f64, unit: &str) -> Value {
    json!({"value": value, "error": if error.is_finite() { json!(error) } else { Value::Null }, "unit": unit})
}

/// Provenance written next to the outputs.
#[derive(Debug, Clone)]
pub struct Provenance {
    /// saltus version.
    pub version: String,
    /// git revision of the build (or "unknown").
    pub git: String,
    /// Command line.
    pub command: String,
}

/// The summary as JSON (every quantity with its unit; internal, "+" and SI where known).
pub fn summary(r: &RunReport, stop: &StopReason, prov: &Provenance) -> Value {
    let c = r.resolved.control;
    let plus = PlusConversion::new(&c);
    let scales = r.resolved.env.as_ref().map(Scales::of);
    let (status, reason) = match stop {
        StopReason::Unstable(what) => ("unstable", what.clone()),
        StopReason::OutputFailed(what) => ("failed", what.clone()),
        StopReason::Running => ("running", "checkpoint".into()),
        // stopped resumably: not finished (status.json and `--resume` rely on this)
        StopReason::WallClock => ("interrupted", "wall_clock".into()),
        StopReason::Interrupted => ("interrupted", "interrupted".into()),
        other => ("finished", format!("{other:?}").to_lowercase()),
    };
    let last = &r.last;
    let rel = |e: (f64, f64)| {
        if e.0 != 0.0 {
            e.1 / e.0.abs()
        } else {
            f64::NAN
        }
    };
    // errors over the part of the window kept (from the start of stationarity), else over all
    let (eq, etg, em0) = r
        .stationarity
        .as_ref()
        .map_or((last.q.1, last.tau_g0.1, last.m0.1), |st| {
            (st.q.1, st.tau_g0.1, st.m0.1)
        });
    // the time-averaged fluid shear stress at the bed surface (eq. (taug) as τ_f(0) = τ_t)
    let tau_f_surface = |zs: f64| -> f64 {
        r.fluid
            .as_ref()
            .and_then(|f| interpolate_within(&f.z_faces, &f.tau_f, zs))
            .unwrap_or(f64::NAN)
    };
    let results = r.quantities.map(|t| {
        json!({
            "tau_f_surface": q(tau_f_surface(t.bed_surface), "rho_p g~ d (time-averaged fluid shear stress at the bed surface)"),
            "bed_surface": q(t.bed_surface, "d (height above the bottom wall)"),
            "Q": qe(t.q, eq, "rho_p d sqrt(g~ d)"),
            "Q_plus": qe(plus.mass_flux(t.q), plus.mass_flux(eq), "rho_p nu"),
            "Q_SI": scales.map_or(Value::Null, |s| qe(t.q * s.mass_flux, eq * s.mass_flux, "kg/(m s)")),
            "tau_g0": qe(t.tau_g0, etg, "rho_p g~ d"),
            "tau_g0_over_tau": q(t.tau_g0 / r.resolved.tau(), "1"),
            "p_g0": q(t.p_g0, "rho_p g~ d"),
            "M0": qe(t.m0, em0, "rho_p d"),
            "M0_plus": q(t.m0 * c.d_plus(), "rho_p (g~ nu)^(2/3)/g~"),
            "vx_bar": q(t.vx_bar, "sqrt(g~ d)"),
            "vx_bar_plus": q(plus.velocity(t.vx_bar), "(g~ nu)^(1/3)"),
            "Mq": q(t.mq, "rho_p d"),
            "vxq_bar": q(t.vxq_bar, "sqrt(g~ d)"),
            "z_bar": q(t.z_bar, "d"),
            "hop_height": q(t.hop_height, "d (mean v_z^2/g~)"),
            "regime": regime(t.hop_height),
            "transport_ceased": r.transport_ceased,
        })
    });
    let equilibration = r.stationarity.as_ref().map_or(Value::Null, |st| {
        let d = &st.detection;
        let t_of = |k: usize| r.series[0].get(k).copied().unwrap_or(f64::NAN);
        json!({
            "method": "Chodera 2016: the start that maximises the effectively independent samples of Q; MSER (White 1997) for comparison",
            "stationary": d.stationary,
            "reason": d.reason,
            "t_stationary": q(st.t_detected, "sqrt(d/g~)"),
            "t_kept": q(st.t_kept, "sqrt(d/g~)"),
            "averaged_kept": q((r.time - st.t_kept).max(0.0), "sqrt(d/g~)"),
            "samples_kept": st.samples_kept,
            "effective_samples": d.n_eff,
            "statistical_inefficiency_samples": d.inefficiency,
            "t_mser": q(t_of(d.mser_start), "sqrt(d/g~)"),
            "note": "the reported averages, profiles and balance use the blocks of the window from t_kept on (the detected start rounded up to a report interval)",
        })
    });
    let cs = &r.contact;
    let quant = |p: f64| {
        cs.impact_peak_quantile(p)
            .map_or(Value::Null, |v| q(v, "d"))
    };
    let diagnostics = json!({
        "run_max_overlap": q(cs.run_max_overlap, "d"),
        "run_max_overlap_step": cs.run_max_step,
        "impacts": cs.impacts,
        "impact_peak_overlap_p50": quant(0.5),
        "impact_peak_overlap_p99": quant(0.99),
        "max_impact_speed": q(cs.max_impact_speed, "sqrt(g~ d)"),
        "impact_definition": format!("a contact episode whose normal approach speed at first touch is >= {} sqrt(g~ d); its peak overlap; quantiles are upper bin edges (bins 12 % wide)", saltus_dem_core::stats::IMPACT_SPEED),
        "glued_layer_impacts": cs.glued_impacts,
        "floor_contact_grain_steps": cs.floor_contacts,
        "top_hits": cs.top_hits,
        "mean_grains_in_flight": q(r.flight.mean_in_flight, "1"),
        "intermittency": q(r.flight.intermittency, "1 (fraction of samples with no grain in flight)"),
        "mean_hop_length": q(r.flight.mean_hop_length, "d"),
        "mean_hop_length_over_L": q(r.flight.mean_hop_length / r.scene.domain.length, "1"),
        "takeoffs": r.flight.takeoffs,
        "mean_grain_speed_final": q(r.mean_speed_final, "sqrt(g~ d) (mean |v| of the mobile grains at the last sample)"),
        "mean_grain_speed_kept": q(r.mean_speed_kept, "sqrt(g~ d) (its mean over the samples kept)"),
        "in_flight_definition": format!("grain centre more than {} d above the bed-surface estimate; hop length = distance flown / take-offs", crate::FLIGHT_HEIGHT),
    });
    let pred = laws::predict(&c, r.resolved.env.as_ref(), Some(r.resolved.theta));
    let ds_drag = r.resolved.drag.as_ref().and_then(|d| d_star_of_drag(d, &c));
    let seed_laws = json!({
        "theta_t_general_16_1.6": q(pred.thresholds[0].theta_t_general, "1"),
        "theta_t_general_16_1.6_with_D_star_drag": ds_drag.map_or(Value::Null, |ds| {
            q(laws::kinematics::threshold_theta(c.s, c.ga, ds), "1")
        }),
        "Q_plus_eq_Q": q(pred.rates[0].q_plus_saltation, "rho_p nu"),
        "Q_plus_eq_Qgeneral": q(pred.rates[0].q_plus_general, "rho_p nu"),
        "regime": format!("{:?}", pred.regime),
        "note": "the seed's scaling laws with the simulation fit (16, 1.6), for comparison; theta_t_general_16_1.6 uses the standard D* (Re_c = 24), ..._with_D_star_drag the D* of the run's drag law",
    });
    let drag = r
        .resolved
        .drag
        .as_ref()
        .map_or(Value::Null, |d| drag_json(d, &c));
    let d_star_drag = ds_drag.map_or(Value::Null, |v| q(v, "1"));
    let records: Vec<Value> = r
        .records
        .iter()
        .map(|e| {
            json!({"time": e.time, "averaged": e.averaged, "wall_s": e.wall, "samples": e.samples,
                   "Q": e.q.0, "Q_err": e.q.1, "Q_rel_err": rel(e.q),
                   "tau_g0": e.tau_g0.0, "tau_g0_err": e.tau_g0.1, "M0": e.m0.0, "M0_err": e.m0.1})
        })
        .collect();
    json!({
        "saltus": {"version": prov.version, "git": prov.git, "command": prov.command},
        "scene": {"name": r.scene.name, "seed": r.scene.seed},
        "status": status,
        "stop_reason": reason,
        "condition": {
            "s": q(c.s, "1"), "Ga": q(c.ga, "1"), "Theta": q(r.resolved.theta, "1"),
            "Kn": c.kn.map_or(Value::Null, |k| q(k, "1")), "d_plus": q(c.d_plus(), "1"), "D_star": q(c.d_star(), "1"),
            "rho_f": q(r.resolved.rho_f(), "rho_p"), "nu": q(r.resolved.nu(), "sqrt(g~ d^3)"),
            "tau": q(r.resolved.tau(), "rho_p g~ d"), "u_star": q(r.resolved.ustar(), "sqrt(g~ d)"),
        },
        "drag": drag,
        "D_star_drag": d_star_drag,
        "contact": serde_json::to_value(r.resolved.contact).unwrap_or(Value::Null),
        "contact_stiffness_source": r.resolved.stiffness_source,
        "numerics": {
            "dt": q(r.dt, "sqrt(d/g~)"), "contact_time": q(r.contact_time, "sqrt(d/g~)"),
            "steps": r.steps, "mobile_grains": r.grains.0, "glued_grains": r.grains.1,
            "max_overlap_last_step": q(r.max_overlap, "d"),
            "run_max_overlap": q(r.contact.run_max_overlap, "d"),
            "fluid_cells": r.fluid.as_ref().map_or(0, |f| f.z.len()),
        },
        "time": {
            "simulated": q(r.time, "sqrt(d/g~)"), "averaged": q((r.time - r.t_average).max(0.0), "sqrt(d/g~)"),
            "wall": q(r.wall, "s"), "samples": r.series[0].len(),
        },
        "results": results,
        "relative_error_of_Q": if eq.is_finite() { json!(eq / results_q(r)) } else { Value::Null },
        "equilibration": equilibration,
        "diagnostics": diagnostics,
        "warnings": r.warnings,
        "momentum_balance": r.balance.map_or(Value::Null, |(d, z)| json!({
            "max_relative_deviation": d, "at_z": q(z, "d"),
            "definition": "the raw steady balance: max over fluid faces of |tau_f + tau_g - tau|/tau, with the time-averaged fluid stress tau_f and the exchange's grain-borne stress tau_g over the window kept; it closes only where the window is steady",
            "solver_residual": r.residual.map_or(Value::Null, |(d, _)| json!(d)),
            "solver_residual_definition": "the same with the fluid's own momentum change over the window added back: it adds back exactly the discrete equation's terms, so it checks the solver and the exchange bookkeeping (the fluid receives exactly minus what the grains got), not the physics"})),
        "seed_laws": seed_laws,
        "error_vs_time": records,
        "error_vs_time_units": {"time": "sqrt(d/g~)", "averaged": "sqrt(d/g~)", "wall_s": "s",
            "Q": "rho_p d sqrt(g~ d)", "Q_err": "rho_p d sqrt(g~ d)", "Q_rel_err": "1",
            "tau_g0": "rho_p g~ d", "tau_g0_err": "rho_p g~ d", "M0": "rho_p d", "M0_err": "rho_p d"},
    })
}

/// Q of the report (for relative errors; NaN without averages).
fn results_q(r: &RunReport) -> f64 {
    r.quantities.map_or(f64::NAN, |t| t.q.abs())
}

/// The drag law of a run as JSON: its name, parameters and the effective Stokes coefficient
/// Re_c at the median diameter (24/f_Kn for `RarefiedKnudsen`).
fn drag_json(d: &DragModel, c: &saltus_units::ControlParameters) -> Value {
    let re_c_eff = d.paper_form(1.0).re_c;
    let (law, re_c, cd_inf, kn) = match d {
        DragModel::Spherical(l) => ("spherical", Some(l.re_c), l.cd_inf, None),
        DragModel::StokesOnly(l) => ("stokes_only", Some(l.re_c), 0.0, None),
        DragModel::RarefiedKnudsen(l) => ("rarefied_knudsen", None, l.cd_inf, l.knudsen.or(c.kn)),
    };
    json!({
        "law": law,
        "re_c": re_c.map_or(Value::Null, |v| q(v, "1")),
        "cd_inf": q(cd_inf, "1"),
        "knudsen": kn.map_or(Value::Null, |v| q(v, "1")),
        "re_c_effective": q(re_c_eff, "1"),
        "note": "re_c_effective: the Stokes coefficient at the median diameter (24/f_Kn for rarefied_knudsen)",
    })
}

/// D* for the run's drag law, √(24 s/Re_c) d⁺ with the effective Re_c at the median
/// diameter; for `RarefiedKnudsen` (Re_c = 24/f_Kn) this is the seed's (Dgeneral)
/// √f_Kn √s d⁺. `None` without a Stokes part (Re_c = 0).
pub fn d_star_of_drag(d: &DragModel, c: &saltus_units::ControlParameters) -> Option<f64> {
    let re_c = d.paper_form(1.0).re_c;
    (re_c > 0.0).then(|| c.d_star_for_re_c(re_c))
}

/// Writes `summary.json`, the CSV files and (if the scene asks) the plots into `dir`.
/// Returns notes on what was skipped: a plot that cannot be drawn (e.g. a run with a single
/// statistics sample) is left out with a note instead of failing the outputs.
pub fn write_all(
    dir: &Path,
    r: &RunReport,
    stop: &StopReason,
    prov: &Provenance,
) -> Result<Vec<String>, CouplingError> {
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    let s = summary(r, stop, prov);
    write(
        &dir.join("summary.json"),
        &serde_json::to_string_pretty(&s).map_err(|e| io(dir, e))?,
    )?;
    let plus = PlusConversion::new(&r.resolved.control);
    // time series
    let mut t = String::from(
        "t [sqrt(d/g~)],Q [rho_p d sqrt(g~ d)],Q+ [rho_p nu],tau_g0 [rho_p g~ d],M0 [rho_p d]\n",
    );
    let [ts, qs, tg, m0] = &r.series;
    for k in 0..ts.len() {
        let _ = writeln!(
            t,
            "{},{},{},{},{}",
            ts[k],
            qs[k],
            plus.mass_flux(qs[k]),
            tg[k],
            m0[k]
        );
    }
    write(&dir.join("timeseries.csv"), &t)?;
    let mut e = String::from(
        "t [sqrt(d/g~)],averaged [sqrt(d/g~)],wall [s],samples,Q [rho_p d sqrt(g~ d)],Q_err [rho_p d sqrt(g~ d)],tau_g0 [rho_p g~ d],tau_g0_err [rho_p g~ d],M0 [rho_p d],M0_err [rho_p d],Q_now [rho_p d sqrt(g~ d)]\n",
    );
    for x in &r.records {
        let _ = writeln!(
            e,
            "{},{},{},{},{},{},{},{},{},{},{}",
            x.time,
            x.averaged,
            x.wall,
            x.samples,
            x.q.0,
            x.q.1,
            x.tau_g0.0,
            x.tau_g0.1,
            x.m0.0,
            x.m0.1,
            x.q_now
        );
    }
    write(&dir.join("error_vs_time.csv"), &e)?;
    // grain profiles relative to the bed surface
    if let (Some(p), Some(qq)) = (&r.profiles, &r.quantities) {
        let mut c = String::from(
            "z-z_s [d],z [d],rho [rho_p],vx [sqrt(g~ d)],vx2 [g~ d],vz2 [g~ d],ax [g~],az [g~],tau_g [rho_p g~ d],p_g [rho_p g~ d],u_x [sqrt(g~ d)]\n",
        );
        for k in 0..p.z.len() {
            let ux = r
                .fluid
                .as_ref()
                .map_or(f64::NAN, |f| interp(&f.z, &f.u, p.z[k]));
            let _ = writeln!(
                c,
                "{},{},{},{},{},{},{},{},{},{},{}",
                p.z[k] - qq.bed_surface,
                p.z[k],
                p.rho[k],
                p.vx[k],
                p.vx2[k],
                p.vz2[k],
                p.ax[k],
                p.az[k],
                p.tau_g[k],
                p.p_g[k],
                ux
            );
        }
        write(&dir.join("profiles.csv"), &c)?;
    }
    if let Some(f) = &r.fluid {
        let mut c = String::from(
            "z_face [d],tau_f [rho_p g~ d],tau_g_exchange [rho_p g~ d],l_m [d],z_centre [d],u_x_mean [sqrt(g~ d)],u_x_final [sqrt(g~ d)],phi [1]\n",
        );
        for k in 0..f.z.len() {
            let _ = writeln!(
                c,
                "{},{},{},{},{},{},{},{}",
                f.z_faces[k],
                f.tau_f[k],
                f.tau_g[k],
                f.l_m[k],
                f.z[k],
                f.u[k],
                f.u_final[k],
                f.phi[k]
            );
        }
        write(&dir.join("fluid.csv"), &c)?;
    }
    let mut notes = Vec::new();
    if r.scene.outputs.plots {
        plots(dir, r, &mut notes);
    }
    Ok(notes)
}

/// Saves one plot, or notes why it was skipped (and removes an older version of it, so that
/// no plot of an earlier state is left next to the new outputs).
fn plot_or_note(
    path: &Path,
    notes: &mut Vec<String>,
    draw: impl FnOnce(&Path) -> Result<(), saltus_analysis::AnalysisError>,
) {
    if let Err(e) = draw(path) {
        let _ = std::fs::remove_file(path);
        let name = path
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        notes.push(format!("{name} not drawn: {e}"));
    }
}

fn interp(z: &[f64], v: &[f64], x: f64) -> f64 {
    if z.is_empty() {
        return f64::NAN;
    }
    let k = z.partition_point(|&a| a < x);
    if k == 0 {
        return v[0] * (x / z[0]).clamp(0.0, 1.0);
    }
    if k >= z.len() {
        return v[z.len() - 1];
    }
    let w = (x - z[k - 1]) / (z[k] - z[k - 1]);
    v[k - 1] * (1.0 - w) + v[k] * w
}

/// Bins with fewer grain-samples than this are left out of the plotted grain averages.
const PLOT_MIN_GRAINS: f64 = 10.0;

fn plots(dir: &Path, r: &RunReport, notes: &mut Vec<String>) {
    if let (Some(p), Some(qq)) = (&r.profiles, &r.quantities) {
        let zs = qq.bed_surface;
        let top = r.scene.domain.height;
        let keep = |k: usize| p.z[k] - zs > -3.0 && p.z[k] < top;
        // grain averages ⟨·⟩ only where a bin holds at least PLOT_MIN_GRAINS median-grain
        // masses over all samples (else ⟨v_x⟩ is a handful of grains and swamps the panel)
        let samples = r.series[0].len().max(1) as f64;
        let bin_mass = p.dz * r.scene.domain.length * crate::forces::SLAB_DEPTH * samples;
        let well_sampled =
            |k: usize| p.rho[k] * bin_mass >= PLOT_MIN_GRAINS * std::f64::consts::FRAC_PI_6;
        // a bed that has been blown apart (tiny or eroded beds) may have no well-sampled bin
        // above z_s − 3 d: then draw every bin that holds grains at all and say so
        let sparse = !(0..p.z.len()).any(|k| keep(k) && well_sampled(k));
        if sparse {
            notes.push(format!(
                "profiles.png: no bin above z_s - 3 d holds {PLOT_MIN_GRAINS} grain masses over the \
                 window; grain averages drawn from every occupied bin (noisy)"
            ));
        }
        let enough = |k: usize| (sparse && p.rho[k] > 0.0) || well_sampled(k);
        let line = |label: &str, v: &[f64]| Series {
            label: label.into(),
            points: (0..p.z.len())
                .filter(|&k| keep(k))
                .map(|k| (v[k], p.z[k] - zs))
                .collect(),
            ..Default::default()
        };
        let averaged = |label: &str, v: &[f64]| Series {
            label: label.into(),
            points: (0..p.z.len())
                .filter(|&k| keep(k) && enough(k))
                .map(|k| (v[k], p.z[k] - zs))
                .collect(),
            ..Default::default()
        };
        let fig = |title: &str, x: &str, s: Vec<Series>| Figure {
            title: title.into(),
            x_label: x.into(),
            y_label: "z - z_s [d]".into(),
            series: s,
            ..Default::default()
        };
        let mut panels = vec![
            Figure {
                log_x: true,
                ..fig(
                    "mass concentration (log scale)",
                    "rho [rho_p]",
                    vec![averaged("rho", &p.rho)],
                )
            },
            fig(
                "grain velocity",
                "<v_x> [sqrt(g~ d)]",
                vec![averaged("<v_x>", &p.vx)],
            ),
            fig(
                "grain-borne stresses",
                "[rho_p g~ d]",
                vec![line("tau_g", &p.tau_g), line("p_g", &p.p_g)],
            ),
        ];
        if let Some(f) = &r.fluid {
            // (value, z − z_s) from 3 d below the bed surface up
            let above = |z: &[f64], v: &[f64]| -> Vec<(f64, f64)> {
                z.iter()
                    .zip(v)
                    .filter(|(z, _)| **z - zs > -3.0)
                    .map(|(z, v)| (*v, z - zs))
                    .collect()
            };
            let pts = above(&f.z, &f.u);
            let tf = above(&f.z_faces, &f.tau_f);
            let tg = above(&f.z_faces, &f.tau_g);
            panels.push(fig(
                "fluid velocity",
                "u_x [sqrt(g~ d)]",
                vec![Series {
                    label: "u_x".into(),
                    points: pts,
                    ..Default::default()
                }],
            ));
            panels.push(fig(
                "momentum balance",
                "stress [rho_p g~ d]",
                vec![
                    Series {
                        label: "tau_f".into(),
                        points: tf,
                        ..Default::default()
                    },
                    Series {
                        label: "tau_g (exchange)".into(),
                        points: tg,
                        ..Default::default()
                    },
                ],
            ));
        }
        plot_or_note(&dir.join("profiles.png"), notes, |p| {
            save_panels_png(&panels, 3, p, (520, 420))
        });
    }
    if !r.records.is_empty() {
        let band = Band {
            label: "Q +- standard error".into(),
            points: r
                .records
                .iter()
                .filter(|e| e.q.1.is_finite())
                .map(|e| (e.time, e.q.0 - e.q.1, e.q.0 + e.q.1))
                .collect(),
        };
        let fig = Figure {
            title: "transport rate: running mean with batch-means error".into(),
            x_label: "simulated time [sqrt(d/g~)]".into(),
            y_label: "Q [rho_p d sqrt(g~ d)]".into(),
            series: vec![Series {
                label: "running mean Q".into(),
                points: r.records.iter().map(|e| (e.time, e.q.0)).collect(),
                ..Default::default()
            }],
            bands: if band.points.is_empty() {
                vec![]
            } else {
                vec![band]
            },
            ..Default::default()
        };
        plot_or_note(&dir.join("q_error.png"), notes, |p| {
            fig.save_png(p, (800, 500))
        });
    }
}

/// Writes one VTK particle snapshot `snapshots/grains_NNNNN.vtp`.
pub fn write_snapshot(dir: &Path, index: u64, grains: &Grains) -> Result<String, CouplingError> {
    let sub = dir.join("snapshots");
    std::fs::create_dir_all(&sub).map_err(|e| io(&sub, e))?;
    let name = format!("snapshots/grains_{index:05}.vtp");
    let pos: Vec<[f64; 2]> = grains.pos.iter().map(|p| [p.x, p.y]).collect();
    let vel: Vec<[f64; 2]> = grains.vel.iter().map(|v| [v.x, v.y]).collect();
    let glued: Vec<u8> = grains.inv_mass.iter().map(|&m| (m == 0.0) as u8).collect();
    saltus_analysis::vtk::write_vtp(
        &dir.join(&name),
        &saltus_analysis::vtk::Snapshot {
            id: &grains.id,
            pos: &pos,
            vel: &vel,
            spin: &grains.spin,
            radius: &grains.radius,
            glued: &glued,
        },
    )?;
    Ok(name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use saltus_drag_laws::{RarefiedKnudsen, Spherical, StokesOnly};
    use saltus_units::ControlParameters;

    /// D* of the drag law: √(24 s/Re_c) d⁺ (the seed's drag experiments scale D* by
    /// √(24/Re_c)), and (Dgeneral) √f_Kn √s d⁺ for rarefied drag.
    #[test]
    fn d_star_follows_the_drag_law() {
        let mut c = ControlParameters::new(2000.0, 10.0).unwrap();
        let std = c.d_star();
        let sph = |re_c| DragModel::Spherical(Spherical { re_c, cd_inf: 0.0 });
        assert!((d_star_of_drag(&sph(24.0), &c).unwrap() - std).abs() < 1e-12 * std);
        assert!((d_star_of_drag(&sph(6.0), &c).unwrap() - 2.0 * std).abs() < 1e-12 * std);
        assert!((d_star_of_drag(&sph(96.0), &c).unwrap() - 0.5 * std).abs() < 1e-12 * std);
        assert_eq!(d_star_of_drag(&sph(0.0), &c), None);
        let stokes = DragModel::StokesOnly(StokesOnly { re_c: 24.0 });
        assert!((d_star_of_drag(&stokes, &c).unwrap() - std).abs() < 1e-12 * std);
        c.kn = Some(1.5);
        let rar = DragModel::RarefiedKnudsen(RarefiedKnudsen::new(1.5, 0.5));
        let want = c.d_star_rarefied();
        assert!((d_star_of_drag(&rar, &c).unwrap() - want).abs() < 1e-12 * want);
        let j = drag_json(&rar, &c);
        assert_eq!(j["law"], "rarefied_knudsen");
        assert_eq!(j["knudsen"]["value"], 1.5);
    }
}
