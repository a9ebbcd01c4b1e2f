//! The base grid of every shading point's hemisphere cells: 12 cells in φ,
//! 3 in θ over [0, π/2] (30° × 30°). The interpolation subdivides these
//! cells, the shading buckets a point's cells by them, and the shading
//! shader reads the same column count (its prelude's `BASE_PHI`).

use std::f64::consts::{FRAC_PI_2, TAU};

/// Base grid: (columns in φ, rows in θ). Their angular radius (≤ 0.36 rad)
/// is below D_max = π/8, so a cell deep in visible space is proven visible
/// without splitting.
pub const BASE: (u32, u32) = (12, 3);

/// Cells of the base grid.
pub const BASE_CELLS: usize = (BASE.0 * BASE.1) as usize;

/// A base cell's width in φ (radians).
pub const BASE_DPHI: f64 = TAU / BASE.0 as f64;

/// A base cell's height in θ (radians).
pub const BASE_DTHETA: f64 = FRAC_PI_2 / BASE.1 as f64;

/// Base cells per radian in φ: a base-cell index by a multiplication, not
/// a division. Each caller's range has a margin far past the product's
/// rounding, and a cell's centre lies half a leaf from its base cell's
/// edges, so the indices are the same as by division.
pub const PER_DPHI: f64 = BASE.0 as f64 / TAU;

/// Base cells per radian in θ (as [`PER_DPHI`]).
pub const PER_DTHETA: f64 = BASE.1 as f64 / FRAC_PI_2;
