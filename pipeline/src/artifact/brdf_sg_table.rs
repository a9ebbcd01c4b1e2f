//! `BrdfSgTable`: the GGX specular lobe times the cosine as M SGs, tabulated
//! over α and θo (stage 2).

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// One fitted lobe in the local frame of a table entry: n = +Z, the view
/// direction ωo in the x–z plane with x ≥ 0.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BrdfLobe {
    /// Unit axis in the local frame.
    pub axis: Vec3,
    /// Sharpness λ.
    pub sharpness: f32,
    /// Amplitude for ρs = 1 and S = 1 (scale by the point's specular term).
    pub amplitude: f32,
}

/// The fit at one (α, θo) grid point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BrdfFitEntry {
    /// The M lobes.
    pub lobes: Vec<BrdfLobe>,
    /// Relative L2 error of the fitted f·cos against the exact one over the hemisphere.
    pub rel_l2_error: f32,
    /// Relative error of the fitted lobe energy ∫ f·cos dω against the exact one.
    pub energy_error: f32,
}

/// The table over log-spaced α and θo.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BrdfSgTable {
    /// Lobes per entry, M.
    pub lobes_per_entry: u32,
    /// The α grid (increasing, log-spaced).
    pub alphas: Vec<f32>,
    /// The θo grid in radians (increasing, from 0 toward π/2).
    pub theta_o: Vec<f32>,
    /// `alphas.len() * theta_o.len()` entries, α-major.
    pub entries: Vec<BrdfFitEntry>,
}

impl BrdfSgTable {
    /// The entry at grid indices (α index `a`, θo index `t`).
    pub fn entry(&self, a: usize, t: usize) -> &BrdfFitEntry {
        &self.entries[a * self.theta_o.len() + t]
    }
}
