//! `VisibilityMaps` (stage 4) and `Ssdf` (stage 5): per-sample hemispherical maps.

use serde::{Deserialize, Serialize};
use std::f32::consts::TAU;

/// The texel grid of a map: Nφ × Nθ texels over φ ∈ [0, 2π), θ ∈ [0, θmax],
/// centres at ((i + ½)·2π/Nφ, (j + ½)·θmax/Nθ) in the sample's (t, b, n) frame
/// (ARCHITECTURE §3 note 4). Texel index = j·Nφ + i.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapLayout {
    /// Nφ.
    pub n_phi: u32,
    /// Nθ.
    pub n_theta: u32,
    /// θmax = π/2 + β.
    pub theta_max: f32,
}

impl MapLayout {
    /// Texels per map.
    pub fn texels(&self) -> usize {
        (self.n_phi * self.n_theta) as usize
    }

    /// (φ, θ) of texel (i, j)'s centre.
    pub fn texel_center(&self, i: u32, j: u32) -> (f32, f32) {
        ((i as f32 + 0.5) * TAU / self.n_phi as f32, (j as f32 + 0.5) * self.theta_max / self.n_theta as f32)
    }

    /// u32 words per bit-packed map.
    pub fn words_per_map(&self) -> usize {
        self.texels().div_ceil(32)
    }
}

/// Binary visibility per sample, bit-packed: bit (t % 32) of word
/// `map · words_per_map + t / 32` is 1 where texel t sees the environment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VisibilityMaps {
    /// The texel grid.
    pub layout: MapLayout,
    /// Number of maps (one per sample).
    pub map_count: u32,
    /// Packed bits.
    pub bits: Vec<u32>,
    /// Rays traced to make these maps (less than `map_count · texels` in incremental mode).
    pub rays_traced: u64,
}

impl VisibilityMaps {
    /// All-occluded maps.
    pub fn new(layout: MapLayout, map_count: u32) -> Self {
        VisibilityMaps { layout, map_count, bits: vec![0; layout.words_per_map() * map_count as usize], rays_traced: 0 }
    }

    /// Whether texel `t` of map `m` is visible.
    pub fn visible(&self, m: usize, t: usize) -> bool {
        let w = self.bits[m * self.layout.words_per_map() + t / 32];
        (w >> (t % 32)) & 1 == 1
    }

    /// Sets texel `t` of map `m`.
    pub fn set(&mut self, m: usize, t: usize, visible: bool) {
        let idx = m * self.layout.words_per_map() + t / 32;
        if visible {
            self.bits[idx] |= 1 << (t % 32);
        } else {
            self.bits[idx] &= !(1 << (t % 32));
        }
    }
}

/// Spherical signed distance per texel (paper Eq. 4), radians, |D| ≤ `d_max`:
/// positive where visible (distance to the nearest occluded texel centre),
/// negative where occluded.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Ssdf {
    /// The texel grid (same as the maps').
    pub layout: MapLayout,
    /// Number of maps.
    pub map_count: u32,
    /// The clamp D_max.
    pub d_max: f32,
    /// `map_count · texels` values, map-major, texel index j·Nφ + i
    /// (packed in binary formats: [`super::packed::floats`]).
    #[serde(with = "super::packed::floats")]
    pub values: Vec<f32>,
}

impl Ssdf {
    /// The values of map `m`.
    pub fn map(&self, m: usize) -> &[f32] {
        let n = self.layout.texels();
        &self.values[m * n..(m + 1) * n]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bits_set_and_clear() {
        let layout = MapLayout { n_phi: 16, n_theta: 3, theta_max: 2.0 };
        let mut m = VisibilityMaps::new(layout, 2);
        m.set(1, 47, true);
        m.set(0, 31, true);
        assert!(m.visible(1, 47) && m.visible(0, 31) && !m.visible(1, 46));
        m.set(1, 47, false);
        assert!(!m.visible(1, 47));
    }
}
