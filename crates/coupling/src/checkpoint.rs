//! Checkpoints: the complete state of a run (DEM with contact histories, neighbour list and
//! the grains' drag impulse accumulated since the last fluid update; fluid with its phase in
//! the update cadence; statistics; schedule) in the checksummed binary format of
//! `saltus-dem-core::io`, so that a run resumed from a checkpoint written at any step, between
//! fluid updates or not, is bitwise identical to an uninterrupted one.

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
    let saved = saved_scene(r)?;
    if &saved != scene {
        return Err(different_scene());
    }
    Ok(())
}

fn saved_scene(r: &mut BinReader<'_>) -> Result<Scene, CouplingError> {
    let text = String::from_utf8_lossy(r.bytes()?).into_owned();
    Scene::parse(&text)
}

fn different_scene() -> CouplingError {
    CouplingError::Invalid {
        field: "checkpoint",
        value: 0.0,
        allowed: "the checkpoint was written by a different scene; resume with the run directory's own scene.ron",
    }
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
            w.f64s(&f.buffers.phi);
            w.f64s(&f.buffers.force);
            w.f64s(&f.buffers.beta);
        }
    }
    let s = &sim.stats;
    w.u64(s.blocks.len() as u64);
    for b in &s.blocks {
        w.f64(b.t_start);
        w.u64(b.profile.samples);
        for col in b.profile.columns() {
            w.f64s(col);
        }
        w.u64(b.fluid.samples);
        for col in b.fluid.columns() {
            w.f64s(col);
        }
    }
    for col in [&s.t, &s.q, &s.tau_g0, &s.m0, &s.in_flight, &s.mean_speed] {
        w.f64s(col);
    }
    w.f64(s.flight.distance);
    w.u64(s.flight.takeoffs);
    let flying: Vec<u32> = s.flight.flying.iter().map(|&b| b as u32).collect();
    w.u32s(&flying);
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
    blocks: Vec<BlockSaved>,
    series: Vec<Vec<f64>>,
    flight: (f64, u64, Vec<bool>),
    bed_surface: f64,
    records: Vec<f64>,
    mixing_length: Option<Vec<f64>>,
    clock: Clock,
}

struct FluidSaved {
    u: Vec<f64>,
    steps_since_update: u32,
    buffers: [Vec<f64>; 3],
}

struct BlockSaved {
    t_start: f64,
    profile_samples: u64,
    profile: Vec<Vec<f64>>,
    fluid_samples: u64,
    fluid: Vec<Vec<f64>>,
}

/// Reads checkpoint bytes and checks they belong to `scene`.
pub fn read(bytes: &[u8], scene: &Scene) -> Result<Checkpoint, CouplingError> {
    let path = std::path::Path::new("checkpoint");
    let mut r = BinReader::new(bytes, MAGIC, path)?;
    check_scene(&mut r, scene)?;
    read_body(r)
}

/// Reads checkpoint bytes of `scene` with possibly a shorter averaging duration: the saved
/// scene may differ from `scene` in `time.duration` only. Returns the checkpoint and the
/// saved duration (√(d/g̃)).
///
/// Refused with [`CouplingError::Extension`], before the body is read: a `time.duration`
/// shorter than the checkpoint's (a run can be extended, not shortened), and a longer one
/// for a scene with a target error (whose stopping test the extension would have to replay
/// at the old end; a changed `target_error` is a different scene). Every caller that
/// extends a run ([`crate::Simulation::resume_extended`], the CLI's planning, which refuses
/// before it writes anything) checks here, in one place.
pub fn read_for_extension(bytes: &[u8], scene: &Scene) -> Result<(Checkpoint, f64), CouplingError> {
    let path = std::path::Path::new("checkpoint");
    let mut r = BinReader::new(bytes, MAGIC, path)?;
    let mut saved = saved_scene(&mut r)?;
    let duration = saved.time.duration;
    saved.time.duration = scene.time.duration;
    if &saved != scene {
        return Err(different_scene());
    }
    let asked = scene.time.duration;
    if asked.total_cmp(&duration).is_lt() {
        return Err(CouplingError::Extension {
            field: "time.duration",
            value: asked,
            saved: duration,
            allowed: format!(
                "shorter than the run's time.duration {duration} sqrt(d/g~) (its checkpoint's); a run can be extended, not shortened"
            ),
        });
    }
    if asked != duration
        && let Some(e) = scene.time.target_error
    {
        return Err(CouplingError::Extension {
            field: "time.target_error",
            value: e,
            saved: duration,
            allowed: format!(
                "the run stops at a target error of Q (time.target_error = {e}); a run with a target error cannot be extended (its stopping test would have to be replayed at the old end)"
            ),
        });
    }
    Ok((read_body(r)?, duration))
}

fn read_body(mut r: BinReader<'_>) -> Result<Checkpoint, CouplingError> {
    let dem = read_state(&mut r)?;
    let fluid = if r.u64()? == 1 {
        let u = r.f64s()?;
        let steps = r.u64()? as u32;
        let buffers = [r.f64s()?, r.f64s()?, r.f64s()?];
        Some(FluidSaved {
            u,
            steps_since_update: steps,
            buffers,
        })
    } else {
        None
    };
    let nb = r.u64()? as usize;
    let mut blocks = Vec::with_capacity(nb.min(1 << 20));
    for _ in 0..nb {
        let t_start = r.f64()?;
        let profile_samples = r.u64()?;
        let profile = (0..7).map(|_| r.f64s()).collect::<Result<Vec<_>, _>>()?;
        let fluid_samples = r.u64()?;
        let fluid = (0..5).map(|_| r.f64s()).collect::<Result<Vec<_>, _>>()?;
        blocks.push(BlockSaved {
            t_start,
            profile_samples,
            profile,
            fluid_samples,
            fluid,
        });
    }
    let series = (0..6).map(|_| r.f64s()).collect::<Result<Vec<_>, _>>()?;
    let flight = (
        r.f64()?,
        r.u64()?,
        r.u32s()?.into_iter().map(|b| b != 0).collect(),
    );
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
        blocks,
        series,
        flight,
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
            if s.u.len() != n || s.buffers.iter().any(|v| v.len() != n) {
                return Err(bad());
            }
            f.column.set_velocity(&s.u)?;
            if let Some(l) = &ck.mixing_length {
                f.column.set_mixing_length(l).map_err(|_| bad())?;
            }
            f.refresh_table();
            f.steps_since_update = s.steps_since_update;
            let [p, q, r] = s.buffers;
            f.buffers.phi = p;
            f.buffers.force = q;
            f.buffers.beta = r;
        }
        (None, None) => {}
        _ => return Err(bad()),
    }
    let cells = sim.stats.fluid_cells;
    let mut blocks = Vec::with_capacity(ck.blocks.len());
    for b in ck.blocks {
        let mut p = sim.stats.empty_profile.clone();
        if b.profile.iter().any(|c| c.len() != p.len()) || b.fluid.iter().any(|c| c.len() != cells)
        {
            return Err(bad());
        }
        p.samples = b.profile_samples;
        for (dst, src) in p.columns_mut().into_iter().zip(b.profile) {
            *dst = src;
        }
        let mut f = crate::window::FluidSums::new(cells);
        f.samples = b.fluid_samples;
        let mut cols = b.fluid.into_iter();
        for dst in [
            &mut f.tau_f,
            &mut f.force,
            &mut f.phi,
            &mut f.u,
            &mut f.accel,
        ] {
            *dst = cols.next().ok_or_else(bad)?;
        }
        blocks.push(crate::window::Block {
            t_start: b.t_start,
            profile: p,
            fluid: f,
        });
    }
    let mut ser = ck.series.into_iter();
    let s = &mut sim.stats;
    s.blocks = blocks;
    for dst in [
        &mut s.t,
        &mut s.q,
        &mut s.tau_g0,
        &mut s.m0,
        &mut s.in_flight,
        &mut s.mean_speed,
    ] {
        *dst = ser.next().ok_or_else(bad)?;
    }
    s.flight = crate::sim::FlightSums {
        distance: ck.flight.0,
        takeoffs: ck.flight.1,
        flying: ck.flight.2,
    };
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
