//! `ShadingVisibility`: per shading point, the interpolated SSDF's cells (stage 6).

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// How a cell's (φ, θ) rectangle is split by the SSDF's zero iso-line (paper Eq. 5).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum CellBoundary {
    /// The whole cell sees the environment.
    Visible,
    /// The whole cell is blocked.
    Occluded,
    /// Cut by θ = kφ + b; `visible_below` says whether θ < kφ + b is the visible side.
    Line {
        /// Slope k.
        k: f32,
        /// Offset b.
        b: f32,
        /// Which side is visible.
        visible_below: bool,
    },
    /// Cut by the meridian φ = c (k → ∞); `visible_left` says whether φ < c is visible.
    Meridian {
        /// The meridian φ = c.
        c: f32,
        /// Which side is visible.
        visible_left: bool,
    },
}

/// A cell of a shading point's hemisphere.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// φ range [φ0, φ1] in radians.
    pub phi: [f32; 2],
    /// θ range [θ0, θ1] in radians.
    pub theta: [f32; 2],
    /// Its visibility.
    pub boundary: CellBoundary,
}

/// One shading point (one per pixel, or one per hit of the pixel's aa × aa
/// or finer sub-sample grid where its sub-samples disagree).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShadingPoint {
    /// Pixel index y·W + x.
    pub pixel: u32,
    /// Weight in the pixel's box filter: 1 when the pixel shares one point,
    /// else 1/n² for the pixel's n × n sub-sample grid (the misses of that
    /// grid see the environment).
    pub weight: f32,
    /// Object index.
    pub object: u32,
    /// World position.
    pub position: Vec3,
    /// World unit shading normal (flipped toward the viewer where two-sided).
    pub normal: Vec3,
    /// Texture coordinates (the pixel-centre hit's when the pixel shares one point).
    pub uv: [f32; 2],
    /// The variance per axis (rad²) of the mirror direction over the part
    /// of the pixel the point stands for: the shading widens its glossy
    /// lobes by it (0: a point of its own, not widened).
    #[serde(default)]
    pub footprint: f32,
    /// First cell in [`ShadingVisibility::cells`].
    pub first_cell: u32,
    /// Number of cells.
    pub cell_count: u32,
    /// True when no sample qualified and the point traced its own map.
    pub traced_own_map: bool,
}

/// Cells for every shading point of a frame: each point lists its occluded
/// and cut cells; every direction of its hemisphere outside them is visible.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShadingVisibility {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// The shading points.
    pub points: Vec<ShadingPoint>,
    /// All cells, point by point (packed in binary formats: [`super::packed::cells`]).
    #[serde(with = "super::packed::cells")]
    pub cells: Vec<Cell>,
}

impl ShadingVisibility {
    /// The cells of point `p`.
    pub fn cells_of(&self, p: usize) -> &[Cell] {
        let pt = &self.points[p];
        &self.cells[pt.first_cell as usize..(pt.first_cell + pt.cell_count) as usize]
    }

    /// How many points traced their own map.
    pub fn own_map_count(&self) -> usize {
        self.points.iter().filter(|p| p.traced_own_map).count()
    }
}
