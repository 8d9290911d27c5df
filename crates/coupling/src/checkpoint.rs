//! Checkpoints: the complete state of a run (DEM with contact histories and neighbour list,
//! fluid, statistics, schedule) in the checksummed binary format of `saltus-dem-core::io`,
//! written at fluid-update boundaries, so that a resumed run is bitwise identical to an
//! uninterrupted one.

use saltus_dem_core::io::{BinReader, BinWriter, read_state, write_state};
use saltus_dem_core::{ContactModel, Dem, DemState};
use saltus_drag_laws::DragLaw;
use saltus_fluid_rans::TurbulenceClosure;

use crate::sim::{Clock, ErrorRecord, Phase, Simulation};
use crate::{CouplingError, Scene};

// version 2: the DEM state carries the rebuild reference positions and contact diagnostics
const MAGIC: &[u8; 8] = b"SALTCKP\x02";
const PREP_MAGIC: &[u8; 8] = b"SALTPRP\x02";

/// A bed-preparation checkpoint: the scene and the settling DEM's complete state
/// ([`crate::prepare::build_resumable`] continues from it bitwise identically).
pub fn write_preparing<C: ContactModel>(scene: &Scene, dem: &Dem<C>) -> Vec<u8> {
    let mut w = BinWriter::new(PREP_MAGIC);
    w.bytes(scene.to_ron().as_bytes());
    write_state(&mut w, &dem.export_state());
    w.finish()
}

/// Reads a bed-preparation checkpoint and checks it belongs to `scene`.
pub fn read_preparing(bytes: &[u8], scene: &Scene) -> Result<DemState, CouplingError> {
    let mut r = BinReader::new(bytes, PREP_MAGIC, std::path::Path::new("bed checkpoint"))?;
    check_scene(&mut r, scene)?;
    Ok(read_state(&mut r)?)
}

fn check_scene(r: &mut BinReader<'_>, scene: &Scene) -> Result<(), CouplingError> {
    let text = String::from_utf8_lossy(r.bytes()?).into_owned();
    let saved = Scene::parse(&text)?;
    if &saved != scene {
        return Err(CouplingError::Invalid {
            field: "checkpoint",
            value: 0.0,
            allowed: "the checkpoint was written by a different scene; resume with the run directory's own scene.ron",
        });
    }
    Ok(())
}

/// Serialises the state of `sim`.
pub fn write<D: DragLaw, C: ContactModel + Copy, T: TurbulenceClosure>(
    sim: &Simulation<D, C, T>,
) -> Vec<u8> {
    let mut w = BinWriter::new(MAGIC);
    w.bytes(sim.scene.to_ron().as_bytes());
    write_state(&mut w, &sim.dem.export_state());
    match &sim.fluid {
        None => w.u64(0),
        Some(f) => {
            w.u64(1);
            w.f64s(f.column.velocity());
            w.u64(f.steps_since_update as u64);
            w.f64s(&f.tau_f_sum);
            w.f64s(&f.force_sum);
            w.f64s(&f.phi_sum);
            w.f64s(&f.u_sum);
            w.f64s(&f.accel_sum);
            w.u64(f.samples);
            w.f64s(&f.buffers.phi);
            w.f64s(&f.buffers.force);
            w.f64s(&f.buffers.beta);
        }
    }
    let p = &sim.stats.profile;
    w.u64(p.samples);
    for col in [&p.m, &p.mvx, &p.mvx2, &p.mvz2, &p.max, &p.maz, &p.mz] {
        w.f64s(col);
    }
    let s = &sim.stats;
    for col in [&s.t, &s.q, &s.tau_g0, &s.m0] {
        w.f64s(col);
    }
    w.f64(s.bed_surface);
    let flat: Vec<f64> = s
        .records
        .iter()
        .flat_map(|r| {
            [
                r.time,
                r.averaged,
                r.wall,
                r.samples as f64,
                r.q.0,
                r.q.1,
                r.tau_g0.0,
                r.tau_g0.1,
                r.m0.0,
                r.m0.1,
                r.q_now,
            ]
        })
        .collect();
    w.f64s(&flat);
    let c = &sim.clock;
    w.u64(match c.phase {
        Phase::SpinUp => 0,
        Phase::Averaging => 1,
        Phase::Done => 2,
    });
    for v in [
        c.t_average,
        c.t_end,
        c.next_sample,
        c.next_report,
        c.next_snapshot,
        c.next_checkpoint,
    ] {
        w.f64(v);
    }
    w.u64(c.snapshots);
    w.f64(sim.wall());
    // appended last (checkpoints written before it lack it): the mixing length as of the
    // last fluid update, so that a run resumed from its final checkpoint reports it too
    if let Some(f) = &sim.fluid {
        w.f64s(f.column.mixing_length());
    }
    w.finish()
}

/// A checkpoint read back.
pub struct Checkpoint {
    /// DEM state.
    pub dem: DemState,
    fluid: Option<FluidSaved>,
    profile_samples: u64,
    profile: Vec<Vec<f64>>,
    series: Vec<Vec<f64>>,
    bed_surface: f64,
    records: Vec<f64>,
    mixing_length: Option<Vec<f64>>,
    clock: Clock,
}

struct FluidSaved {
    u: Vec<f64>,
    steps_since_update: u32,
    sums: [Vec<f64>; 5],
    samples: u64,
    buffers: [Vec<f64>; 3],
}

/// Reads checkpoint bytes and checks they belong to `scene`.
pub fn read(bytes: &[u8], scene: &Scene) -> Result<Checkpoint, CouplingError> {
    let path = std::path::Path::new("checkpoint");
    let mut r = BinReader::new(bytes, MAGIC, path)?;
    check_scene(&mut r, scene)?;
    let dem = read_state(&mut r)?;
    let fluid = if r.u64()? == 1 {
        let u = r.f64s()?;
        let steps = r.u64()? as u32;
        let sums = [r.f64s()?, r.f64s()?, r.f64s()?, r.f64s()?, r.f64s()?];
        let samples = r.u64()?;
        let buffers = [r.f64s()?, r.f64s()?, r.f64s()?];
        Some(FluidSaved {
            u,
            steps_since_update: steps,
            sums,
            samples,
            buffers,
        })
    } else {
        None
    };
    let profile_samples = r.u64()?;
    let profile = (0..7).map(|_| r.f64s()).collect::<Result<Vec<_>, _>>()?;
    let series = (0..4).map(|_| r.f64s()).collect::<Result<Vec<_>, _>>()?;
    let bed_surface = r.f64()?;
    let records = r.f64s()?;
    let phase = match r.u64()? {
        0 => Phase::SpinUp,
        1 => Phase::Averaging,
        _ => Phase::Done,
    };
    let v: Vec<f64> = (0..6).map(|_| r.f64()).collect::<Result<Vec<_>, _>>()?;
    let snapshots = r.u64()?;
    let wall_before = r.f64()?;
    let mixing_length = if fluid.is_some() { r.f64s().ok() } else { None };
    Ok(Checkpoint {
        dem,
        fluid,
        profile_samples,
        profile,
        series,
        bed_surface,
        records,
        mixing_length,
        clock: Clock {
            phase,
            t_average: v[0],
            t_end: v[1],
            next_sample: v[2],
            next_report: v[3],
            next_snapshot: v[4],
            next_checkpoint: v[5],
            snapshots,
            wall_before,
        },
    })
}

/// Restores fluid, statistics and schedule into a freshly assembled simulation.
pub fn restore<D: DragLaw, C: ContactModel + Copy, T: TurbulenceClosure>(
    sim: &mut Simulation<D, C, T>,
    ck: Checkpoint,
) -> Result<(), CouplingError> {
    let bad = || CouplingError::Invalid {
        field: "checkpoint",
        value: 0.0,
        allowed: "checkpoint arrays do not match the scene's grids (corrupted or from another build)",
    };
    match (sim.fluid.as_mut(), ck.fluid) {
        (Some(f), Some(s)) => {
            let n = f.column.grid().len();
            if s.u.len() != n || s.sums.iter().chain(&s.buffers).any(|v| v.len() != n) {
                return Err(bad());
            }
            f.column.set_velocity(&s.u)?;
            if let Some(l) = &ck.mixing_length {
                f.column.set_mixing_length(l).map_err(|_| bad())?;
            }
            f.refresh_table();
            f.steps_since_update = s.steps_since_update;
            let [a, b, c, d, e] = s.sums;
            f.tau_f_sum = a;
            f.force_sum = b;
            f.phi_sum = c;
            f.u_sum = d;
            f.accel_sum = e;
            f.samples = s.samples;
            let [p, q, r] = s.buffers;
            f.buffers.phi = p;
            f.buffers.force = q;
            f.buffers.beta = r;
        }
        (None, None) => {}
        _ => return Err(bad()),
    }
    let p = &mut sim.stats.profile;
    if ck.profile.iter().any(|c| c.len() != p.len()) {
        return Err(bad());
    }
    p.samples = ck.profile_samples;
    let mut cols = ck.profile.into_iter();
    for dst in [
        &mut p.m,
        &mut p.mvx,
        &mut p.mvx2,
        &mut p.mvz2,
        &mut p.max,
        &mut p.maz,
        &mut p.mz,
    ] {
        *dst = cols.next().ok_or_else(bad)?;
    }
    let mut ser = ck.series.into_iter();
    let s = &mut sim.stats;
    for dst in [&mut s.t, &mut s.q, &mut s.tau_g0, &mut s.m0] {
        *dst = ser.next().ok_or_else(bad)?;
    }
    s.bed_surface = ck.bed_surface;
    s.records = ck
        .records
        .chunks_exact(11)
        .map(|r| ErrorRecord {
            time: r[0],
            averaged: r[1],
            wall: r[2],
            samples: r[3] as usize,
            q: (r[4], r[5]),
            tau_g0: (r[6], r[7]),
            m0: (r[8], r[9]),
            q_now: r[10],
        })
        .collect();
    sim.clock = ck.clock;
    Ok(())
}
