//! ParaView output: particle snapshots as VTK PolyData (`.vtp`, ASCII XML) and a `.pvd`
//! collection indexing them by time.

use std::fmt::Write as _;
use std::path::Path;

use crate::AnalysisError;

/// One particle snapshot (columns of equal length; internal units).
#[derive(Debug, Clone, Copy)]
pub struct Snapshot<'a> {
    /// Grain ids.
    pub id: &'a [u32],
    /// Positions (x, z) in d; written as 3D points (x, 0, z).
    pub pos: &'a [[f64; 2]],
    /// Velocities (v_x, v_z) in √(g̃d).
    pub vel: &'a [[f64; 2]],
    /// Spin ω_y in √(g̃/d).
    pub spin: &'a [f64],
    /// Radii in d.
    pub radius: &'a [f64],
    /// 1 for glued grains.
    pub glued: &'a [u8],
}

fn io(path: &Path, e: impl std::fmt::Display) -> AnalysisError {
    AnalysisError::Io {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}

/// Writes a `.vtp` file: points with `radius`, `velocity` (3-vectors, y = 0), `spin_y`,
/// `id` and `glued` point data; one vertex per grain.
pub fn write_vtp(path: &Path, s: &Snapshot<'_>) -> Result<(), AnalysisError> {
    let n = s.pos.len();
    if [
        s.id.len(),
        s.vel.len(),
        s.spin.len(),
        s.radius.len(),
        s.glued.len(),
    ]
    .iter()
    .any(|&l| l != n)
    {
        return Err(AnalysisError::Invalid {
            field: "snapshot",
            value: n as f64,
            allowed: "all snapshot columns must have the same length",
        });
    }
    let mut t = String::with_capacity(120 * n + 1024);
    let _ = writeln!(t, r#"<?xml version="1.0"?>"#);
    let _ = writeln!(
        t,
        r#"<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian">"#
    );
    let _ = writeln!(t, "<PolyData>");
    let _ = writeln!(
        t,
        r#"<Piece NumberOfPoints="{n}" NumberOfVerts="{n}" NumberOfLines="0" NumberOfStrips="0" NumberOfPolys="0">"#
    );
    let _ = writeln!(t, r#"<PointData Scalars="radius" Vectors="velocity">"#);
    let _ = writeln!(
        t,
        r#"<DataArray type="Float64" Name="radius" format="ascii">"#
    );
    for r in s.radius {
        let _ = write!(t, "{r} ");
    }
    let _ = writeln!(t, "\n</DataArray>");
    let _ = writeln!(
        t,
        r#"<DataArray type="Float64" Name="velocity" NumberOfComponents="3" format="ascii">"#
    );
    for v in s.vel {
        let _ = write!(t, "{} 0 {} ", v[0], v[1]);
    }
    let _ = writeln!(t, "\n</DataArray>");
    let _ = writeln!(
        t,
        r#"<DataArray type="Float64" Name="spin_y" format="ascii">"#
    );
    for w in s.spin {
        let _ = write!(t, "{w} ");
    }
    let _ = writeln!(t, "\n</DataArray>");
    let _ = writeln!(t, r#"<DataArray type="UInt32" Name="id" format="ascii">"#);
    for i in s.id {
        let _ = write!(t, "{i} ");
    }
    let _ = writeln!(t, "\n</DataArray>");
    let _ = writeln!(t, r#"<DataArray type="UInt8" Name="glued" format="ascii">"#);
    for g in s.glued {
        let _ = write!(t, "{g} ");
    }
    let _ = writeln!(t, "\n</DataArray>\n</PointData>");
    let _ = writeln!(
        t,
        r#"<Points><DataArray type="Float64" NumberOfComponents="3" format="ascii">"#
    );
    for p in s.pos {
        let _ = write!(t, "{} 0 {} ", p[0], p[1]);
    }
    let _ = writeln!(t, "\n</DataArray></Points>");
    let _ = writeln!(
        t,
        r#"<Verts><DataArray type="Int64" Name="connectivity" format="ascii">"#
    );
    for k in 0..n {
        let _ = write!(t, "{k} ");
    }
    let _ = writeln!(t, "\n</DataArray>");
    let _ = writeln!(
        t,
        r#"<DataArray type="Int64" Name="offsets" format="ascii">"#
    );
    for k in 1..=n {
        let _ = write!(t, "{k} ");
    }
    let _ = writeln!(
        t,
        "\n</DataArray></Verts>\n</Piece>\n</PolyData>\n</VTKFile>"
    );
    crate::write_file(path, t.as_bytes())
}

/// Writes a `.pvd` collection of (time, file name relative to the `.pvd`) entries.
pub fn write_pvd(path: &Path, entries: &[(f64, String)]) -> Result<(), AnalysisError> {
    let mut t = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n<Collection>\n",
    );
    for (time, file) in entries {
        let _ = writeln!(
            t,
            r#"<DataSet timestep="{time}" group="" part="0" file="{file}"/>"#
        );
    }
    t.push_str("</Collection>\n</VTKFile>\n");
    crate::write_file(path, t.as_bytes())
}

/// Reads the (time, file) entries of a `.pvd` collection written by [`write_pvd`] (so that a
/// resumed run extends its series instead of starting a new one).
pub fn read_pvd(path: &Path) -> Result<Vec<(f64, String)>, AnalysisError> {
    let text = std::fs::read_to_string(path).map_err(|e| io(path, e))?;
    let attr = |line: &str, name: &str| -> Option<String> {
        let start = line.find(&format!("{name}=\""))? + name.len() + 2;
        let len = line[start..].find('"')?;
        Some(line[start..start + len].to_string())
    };
    Ok(text
        .lines()
        .filter(|l| l.trim_start().starts_with("<DataSet"))
        .filter_map(|l| Some((attr(l, "timestep")?.parse().ok()?, attr(l, "file")?)))
        .collect())
}
