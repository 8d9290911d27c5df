//! Files: beds and complete DEM states in a checksummed binary format written atomically,
//! and LAMMPS data files (for starting from the same state as the LAMMPS benchmark).
//!
//! Binary layout: 8-byte magic, then little-endian fields and arrays, then an FNV-1a-64
//! checksum of everything before it. Floats are stored bit for bit, so a loaded state is
//! exactly the saved one.

use std::path::Path;

use glam::DVec2;

use crate::{ContactStats, DemError, DemState, Fnv, Grains};

fn io_err(path: &Path, reason: impl std::fmt::Display) -> DemError {
    DemError::Io {
        path: path.display().to_string(),
        reason: reason.to_string(),
    }
}

/// Writes `bytes` to `path` atomically and durably (a unique temporary `.tmp.PID-N.NAME` in the same
/// directory, fsync, rename, directory fsync), so readers never see a half-written file.
/// The implementation is [`saltus_units::fs::write_atomic`], shared by every crate that
/// writes outputs; this wrapper keeps the DEM's error type.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), DemError> {
    saltus_units::fs::write_atomic(path, bytes).map_err(|e| DemError::Io {
        path: e.path.display().to_string(),
        reason: e.reason,
    })
}

/// Little-endian binary writer with a trailing checksum.
#[derive(Debug, Default)]
pub struct BinWriter {
    buf: Vec<u8>,
}

impl BinWriter {
    /// Starts a file with an 8-byte magic.
    pub fn new(magic: &[u8; 8]) -> Self {
        Self {
            buf: magic.to_vec(),
        }
    }
    /// A u64.
    pub fn u64(&mut self, v: u64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// An f64 (bit exact).
    pub fn f64(&mut self, v: f64) {
        self.u64(v.to_bits());
    }
    /// A length-prefixed byte string.
    pub fn bytes(&mut self, b: &[u8]) {
        self.u64(b.len() as u64);
        self.buf.extend_from_slice(b);
    }
    /// A length-prefixed f64 array.
    pub fn f64s(&mut self, v: &[f64]) {
        self.u64(v.len() as u64);
        for x in v {
            self.f64(*x);
        }
    }
    /// A length-prefixed u32 array.
    pub fn u32s(&mut self, v: &[u32]) {
        self.u64(v.len() as u64);
        for x in v {
            self.buf.extend_from_slice(&x.to_le_bytes());
        }
    }
    /// A length-prefixed array of 2-vectors.
    pub fn dvec2s(&mut self, v: &[DVec2]) {
        self.u64(v.len() as u64);
        for x in v {
            self.f64(x.x);
            self.f64(x.y);
        }
    }
    /// The finished bytes with checksum.
    pub fn finish(mut self) -> Vec<u8> {
        let mut h = Fnv::new();
        for chunk in self.buf.chunks(8) {
            let mut b = [0u8; 8];
            b[..chunk.len()].copy_from_slice(chunk);
            h.u64(u64::from_le_bytes(b));
        }
        let sum = h.0;
        self.u64(sum);
        self.buf
    }
}

/// Reader for [`BinWriter`] output; verifies magic and checksum up front.
#[derive(Debug)]
pub struct BinReader<'a> {
    data: &'a [u8],
    pos: usize,
    path: String,
}

impl<'a> BinReader<'a> {
    /// Checks magic and checksum.
    pub fn new(data: &'a [u8], magic: &[u8; 8], path: &Path) -> Result<Self, DemError> {
        if data.len() < 16 || &data[..8] != magic {
            return Err(io_err(
                path,
                format!("not a {} file", String::from_utf8_lossy(&magic[..7])),
            ));
        }
        let body = &data[..data.len() - 8];
        let mut h = Fnv::new();
        for chunk in body.chunks(8) {
            let mut b = [0u8; 8];
            b[..chunk.len()].copy_from_slice(chunk);
            h.u64(u64::from_le_bytes(b));
        }
        let stored = u64::from_le_bytes(data[data.len() - 8..].try_into().expect("8 bytes"));
        if stored != h.0 {
            return Err(io_err(
                path,
                "checksum mismatch: the file is corrupted or truncated",
            ));
        }
        Ok(Self {
            data: body,
            pos: 8,
            path: path.display().to_string(),
        })
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], DemError> {
        if self.pos + n > self.data.len() {
            return Err(DemError::Io {
                path: self.path.clone(),
                reason: "unexpected end of data".into(),
            });
        }
        let s = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    /// A u64.
    pub fn u64(&mut self) -> Result<u64, DemError> {
        Ok(u64::from_le_bytes(
            self.take(8)?.try_into().expect("8 bytes"),
        ))
    }
    /// An f64.
    pub fn f64(&mut self) -> Result<f64, DemError> {
        Ok(f64::from_bits(self.u64()?))
    }
    fn len(&mut self, elem: usize) -> Result<usize, DemError> {
        let n = self.u64()? as usize;
        if n.saturating_mul(elem) > self.data.len() - self.pos {
            return Err(DemError::Io {
                path: self.path.clone(),
                reason: format!("array length {n} exceeds the file"),
            });
        }
        Ok(n)
    }
    /// A byte string.
    pub fn bytes(&mut self) -> Result<&'a [u8], DemError> {
        let n = self.len(1)?;
        self.take(n)
    }
    /// An f64 array.
    pub fn f64s(&mut self) -> Result<Vec<f64>, DemError> {
        let n = self.len(8)?;
        (0..n).map(|_| self.f64()).collect()
    }
    /// A u32 array.
    pub fn u32s(&mut self) -> Result<Vec<u32>, DemError> {
        let n = self.len(4)?;
        let raw = self.take(4 * n)?;
        Ok(raw
            .chunks(4)
            .map(|c| u32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect())
    }
    /// An array of 2-vectors.
    pub fn dvec2s(&mut self) -> Result<Vec<DVec2>, DemError> {
        let n = self.len(16)?;
        (0..n)
            .map(|_| Ok(DVec2::new(self.f64()?, self.f64()?)))
            .collect()
    }
}

const BED_MAGIC: &[u8; 8] = b"SALTBED\x01";

/// Writes grains (ids, diameters, glued flags, positions, velocities, spins) and the domain
/// size (length, height in d) to a bed file.
pub fn save_bed(path: &Path, grains: &Grains, length: f64, height: f64) -> Result<(), DemError> {
    let mut w = BinWriter::new(BED_MAGIC);
    w.f64(length);
    w.f64(height);
    write_grains(&mut w, grains);
    write_atomic(path, &w.finish())
}

/// Reads a bed file: (grains, length, height).
pub fn load_bed(path: &Path) -> Result<(Grains, f64, f64), DemError> {
    let data = std::fs::read(path).map_err(|e| io_err(path, e))?;
    let mut r = BinReader::new(&data, BED_MAGIC, path)?;
    let length = r.f64()?;
    let height = r.f64()?;
    let g = read_grains(&mut r)?;
    Ok((g, length, height))
}

/// Appends grains to a binary file.
pub fn write_grains(w: &mut BinWriter, g: &Grains) {
    w.u32s(&g.id);
    let diam: Vec<f64> = g.radius.iter().map(|r| 2.0 * r).collect();
    w.f64s(&diam);
    let glued: Vec<u32> = g.inv_mass.iter().map(|&m| (m == 0.0) as u32).collect();
    w.u32s(&glued);
    w.dvec2s(&g.pos);
    w.dvec2s(&g.vel);
    w.f64s(&g.spin);
    w.dvec2s(&g.force);
    w.f64s(&g.torque);
    w.dvec2s(&g.external_dv_accum);
}

/// Reads grains written by [`write_grains`].
pub fn read_grains(r: &mut BinReader<'_>) -> Result<Grains, DemError> {
    let id = r.u32s()?;
    let diam = r.f64s()?;
    let glued = r.u32s()?;
    let pos = r.dvec2s()?;
    let vel = r.dvec2s()?;
    let spin = r.f64s()?;
    let force = r.dvec2s()?;
    let torque = r.f64s()?;
    let dva = r.dvec2s()?;
    let n = id.len();
    if [
        diam.len(),
        glued.len(),
        pos.len(),
        vel.len(),
        spin.len(),
        force.len(),
        torque.len(),
        dva.len(),
    ]
    .iter()
    .any(|&l| l != n)
    {
        return Err(DemError::Io {
            path: r.path.clone(),
            reason: "grain columns of different lengths".into(),
        });
    }
    let mut g = Grains::default();
    for i in 0..n {
        g.push(id[i], pos[i], vel[i], spin[i], diam[i], glued[i] != 0);
    }
    g.force = force;
    g.torque = torque;
    g.external_dv_accum = dva;
    Ok(g)
}

/// Appends a complete DEM state.
pub fn write_state(w: &mut BinWriter, st: &DemState) {
    write_grains(w, &st.grains);
    w.u32s(&st.pi);
    w.u32s(&st.pj);
    w.u32s(
        &st.shift
            .iter()
            .map(|&x| x as i32 as u32)
            .collect::<Vec<u32>>(),
    );
    w.f64s(&st.history);
    w.f64s(&st.wall_history);
    w.dvec2s(&st.x_ref);
    w.f64s(&st.allow2);
    w.f64s(&st.peak);
    w.f64s(&st.approach);
    let cs = &st.contact_stats;
    w.f64(cs.run_max_overlap);
    w.f64(cs.max_impact_speed);
    let counts: Vec<f64> = cs.counts().iter().map(|&c| c as f64).collect();
    w.f64s(&counts);
    w.u64(st.builds);
    w.u64(st.step);
    w.f64(st.time);
    w.f64(st.max_overlap);
    w.u64(st.contacts as u64);
    w.u64(st.forces_valid as u64);
}

/// Reads a state written by [`write_state`].
pub fn read_state(r: &mut BinReader<'_>) -> Result<DemState, DemError> {
    Ok(DemState {
        grains: read_grains(r)?,
        pi: r.u32s()?,
        pj: r.u32s()?,
        shift: r.u32s()?.into_iter().map(|x| x as i32 as i8).collect(),
        history: r.f64s()?,
        wall_history: r.f64s()?,
        x_ref: r.dvec2s()?,
        allow2: r.f64s()?,
        peak: r.f64s()?,
        approach: r.f64s()?,
        contact_stats: {
            let run_max = r.f64()?;
            let max_speed = r.f64()?;
            let counts: Vec<u64> = r.f64s()?.into_iter().map(|c| c as u64).collect();
            ContactStats::from_counts(&counts, run_max, max_speed).ok_or_else(|| DemError::Io {
                path: r.path.clone(),
                reason:
                    "contact statistics of the wrong size (a checkpoint of another saltus version)"
                        .into(),
            })?
        },
        builds: r.u64()?,
        step: r.u64()?,
        time: r.f64()?,
        max_overlap: r.f64()?,
        contacts: r.u64()? as usize,
        forces_valid: r.u64()? != 0,
    })
}

/// A state read from a LAMMPS data file.
#[derive(Debug, Clone)]
pub struct LammpsData {
    /// Grains: LAMMPS (x, y) → (x, z), spin ω_y = −ω_z(LAMMPS) (LAMMPS's out-of-plane
    /// axis is x̂ × ŷ = −ŷ in our x–z frame); type 2 = glued.
    pub grains: Grains,
    /// Box (xlo, xhi).
    pub x_range: (f64, f64),
    /// Box (ylo, yhi) (vertical).
    pub y_range: (f64, f64),
}

/// Reads a LAMMPS data file with `Atoms # sphere` (id type diameter density x y z ix iy iz)
/// and `Velocities` (id vx vy vz wx wy wz) sections; type 2 atoms are glued. Densities must
/// be 1 (internal units).
pub fn read_lammps_data(path: &Path) -> Result<LammpsData, DemError> {
    let text = std::fs::read_to_string(path).map_err(|e| io_err(path, e))?;
    let err = |line: usize, what: &str| io_err(path, format!("line {}: {what}", line + 1));
    let mut x_range = None;
    let mut y_range = None;
    let mut atoms: Vec<(u32, u32, f64, f64, DVec2)> = Vec::new();
    let mut vels: std::collections::HashMap<u32, (DVec2, f64)> = std::collections::HashMap::new();
    let mut section = "";
    for (ln, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if raw.trim_start().starts_with("Atoms") {
            section = "atoms";
            continue;
        }
        if raw.trim_start().starts_with("Velocities") {
            section = "velocities";
            continue;
        }
        if line.is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() == 4 && f[2] == "xlo" {
            x_range = Some((
                f[0].parse().map_err(|_| err(ln, "bad xlo"))?,
                f[1].parse().map_err(|_| err(ln, "bad xhi"))?,
            ));
            continue;
        }
        if f.len() == 4 && f[2] == "ylo" {
            y_range = Some((
                f[0].parse().map_err(|_| err(ln, "bad ylo"))?,
                f[1].parse().map_err(|_| err(ln, "bad yhi"))?,
            ));
            continue;
        }
        let num = |k: usize| -> Result<f64, DemError> {
            f.get(k)
                .and_then(|s| s.parse::<f64>().ok())
                .ok_or_else(|| err(ln, "expected a number"))
        };
        match section {
            "atoms" => {
                if f.len() < 7 {
                    return Err(err(ln, "Atoms line needs id type diameter density x y z"));
                }
                let id = num(0)? as u32;
                let ty = num(1)? as u32;
                let dia = num(2)?;
                let rho = num(3)?;
                if (rho - 1.0).abs() > 1e-12 {
                    return Err(err(ln, "density must be 1 (internal units)"));
                }
                atoms.push((id, ty, dia, rho, DVec2::new(num(4)?, num(5)?)));
            }
            "velocities" => {
                if f.len() < 7 {
                    return Err(err(ln, "Velocities line needs id vx vy vz wx wy wz"));
                }
                vels.insert(num(0)? as u32, (DVec2::new(num(1)?, num(2)?), -num(6)?));
            }
            _ => {}
        }
    }
    let (Some(x_range), Some(y_range)) = (x_range, y_range) else {
        return Err(io_err(path, "missing xlo xhi / ylo yhi header lines"));
    };
    atoms.sort_by_key(|a| a.0);
    let mut g = Grains::default();
    for (id, ty, dia, _, pos) in atoms {
        let (v, w) = vels.get(&id).copied().unwrap_or((DVec2::ZERO, 0.0));
        g.push(
            id,
            DVec2::new(pos.x - x_range.0, pos.y - y_range.0),
            v,
            w,
            dia,
            ty == 2,
        );
    }
    Ok(LammpsData {
        grains: g,
        x_range,
        y_range,
    })
}
