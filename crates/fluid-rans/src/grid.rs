//! The vertical grid: uniform near the bed, geometrically stretched above.

use serde::{Deserialize, Serialize};

use crate::FluidError;

/// Grid parameters, all lengths in the column's length unit (grain diameters d in saltus).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GridSpec {
    /// Uniform cell size near the bottom (d). Default 0.05 d (resolves the in-bed decay
    /// length λ_b ≈ 0.2 d of physics.md §2.4).
    pub dz: f64,
    /// Height up to which cells are uniform (d). Default 20 d.
    pub uniform_height: f64,
    /// Growth ratio of successive cells above `uniform_height` (≥ 1, ≤ 1.2). Default 1.05.
    pub stretch: f64,
    /// Column height: the top face, where the shear stress is imposed (d).
    pub height: f64,
}

impl Default for GridSpec {
    fn default() -> Self {
        Self {
            dz: 0.05,
            uniform_height: 20.0,
            stretch: 1.05,
            height: 200.0,
        }
    }
}

impl GridSpec {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), FluidError> {
        let bad = |field, value, allowed| {
            Err(FluidError::Invalid {
                field,
                value,
                allowed,
            })
        };
        if !(self.dz.is_finite() && self.dz > 0.0) {
            return bad("dz", self.dz, "must be a finite number > 0");
        }
        if !(self.height.is_finite() && self.height > self.dz) {
            return bad("height", self.height, "must be finite and larger than dz");
        }
        if !(self.uniform_height.is_finite() && self.uniform_height >= 0.0) {
            return bad(
                "uniform_height",
                self.uniform_height,
                "must be a finite number >= 0",
            );
        }
        if !(self.stretch.is_finite() && (1.0..=1.2).contains(&self.stretch)) {
            return bad("stretch", self.stretch, "must lie in [1, 1.2]");
        }
        Ok(())
    }

    /// Builds the grid.
    pub fn build(&self) -> Result<Grid, FluidError> {
        self.validate()?;
        let mut faces = vec![0.0];
        let mut dz = self.dz;
        let mut z: f64 = 0.0;
        let n_uniform = (self.uniform_height.min(self.height) / self.dz).round() as usize;
        for i in 1..=n_uniform {
            z = i as f64 * self.dz;
            faces.push(z);
        }
        while z < self.height - 1e-12 {
            if z >= self.uniform_height - 1e-12 {
                dz *= self.stretch;
            }
            let next = z + dz;
            // Avoid a sliver at the top: merge it into the last cell.
            if next > self.height - 0.5 * dz {
                z = self.height;
            } else {
                z = next;
            }
            faces.push(z);
        }
        let last = faces.len() - 1;
        faces[last] = self.height;
        Grid::from_faces(faces, self.dz, n_uniform)
    }
}

/// A built vertical grid: `n` cells between `n + 1` faces, the first face at z = 0 (the
/// bottom wall, u = 0) and the last at the top (imposed stress).
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    faces: Vec<f64>,
    centres: Vec<f64>,
    widths: Vec<f64>,
    /// Distance from centre i−1 to centre i (from the wall for i = 0).
    spacing: Vec<f64>,
    uniform_dz: f64,
    n_uniform: usize,
}

impl Grid {
    /// A grid from explicit faces (strictly increasing, starting at 0).
    pub fn from_faces(
        faces: Vec<f64>,
        uniform_dz: f64,
        n_uniform: usize,
    ) -> Result<Self, FluidError> {
        if faces.len() < 2 || faces[0] != 0.0 || faces.windows(2).any(|w| !(w[1] > w[0])) {
            return Err(FluidError::Invalid {
                field: "faces",
                value: faces.len() as f64,
                allowed: "need >= 2 strictly increasing faces starting at 0",
            });
        }
        let n = faces.len() - 1;
        let centres: Vec<f64> = (0..n).map(|i| 0.5 * (faces[i] + faces[i + 1])).collect();
        let widths: Vec<f64> = (0..n).map(|i| faces[i + 1] - faces[i]).collect();
        let spacing: Vec<f64> = (0..n)
            .map(|i| {
                if i == 0 {
                    centres[0]
                } else {
                    centres[i] - centres[i - 1]
                }
            })
            .collect();
        Ok(Self {
            faces,
            centres,
            widths,
            spacing,
            uniform_dz,
            n_uniform: n_uniform.min(n),
        })
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.centres.len()
    }
    /// Always false (a grid has at least one cell).
    pub fn is_empty(&self) -> bool {
        self.centres.is_empty()
    }
    /// Face heights (n + 1).
    pub fn faces(&self) -> &[f64] {
        &self.faces
    }
    /// Cell-centre heights (n).
    pub fn centres(&self) -> &[f64] {
        &self.centres
    }
    /// Cell widths (n).
    pub fn widths(&self) -> &[f64] {
        &self.widths
    }
    /// Centre-to-centre spacing (n); entry 0 is the wall distance of the first centre.
    pub fn spacing(&self) -> &[f64] {
        &self.spacing
    }
    /// The uniform part of the grid: (cell size, number of uniform cells from the wall).
    pub fn uniform(&self) -> (f64, usize) {
        (self.uniform_dz, self.n_uniform)
    }
    /// Column height.
    pub fn height(&self) -> f64 {
        *self.faces.last().expect("grid has faces")
    }

    /// The cell containing height `z`, clamped to [0, n−1].
    #[inline]
    pub fn cell_of(&self, z: f64) -> usize {
        if z <= 0.0 {
            return 0;
        }
        let top_uniform = self.n_uniform as f64 * self.uniform_dz;
        if z < top_uniform {
            return ((z / self.uniform_dz) as usize).min(self.n_uniform - 1);
        }
        let i = self.faces.partition_point(|&f| f <= z);
        i.saturating_sub(1).min(self.len() - 1)
    }

    /// Linear interpolation of a cell-centred field `u` at height `z`, with u = 0 at the
    /// wall (z = 0) and constant above the last centre.
    #[inline]
    pub fn interpolate(&self, u: &[f64], z: f64) -> f64 {
        if z <= 0.0 {
            return 0.0;
        }
        let n = self.len();
        if z >= self.centres[n - 1] {
            return u[n - 1];
        }
        let i = self.cell_of(z);
        // bracket [c_{j-1}, c_j] with c_{-1} = 0, u_{-1} = 0
        let j = if z >= self.centres[i] { i + 1 } else { i };
        let (z0, u0) = if j == 0 {
            (0.0, 0.0)
        } else {
            (self.centres[j - 1], u[j - 1])
        };
        let (z1, u1) = (self.centres[j], u[j]);
        u0 + (u1 - u0) * (z - z0) / (z1 - z0)
    }
}
