//! `LightingSg`: the environment map fitted by L spherical Gaussians (stage 1).

use super::EnvironmentMap;
use glam::Vec3;
use serde::{Deserialize, Serialize};

/// One spherical Gaussian `G(ω) = μ · exp(λ (p·ω − 1))` (ARCHITECTURE §1), with RGB μ.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SgLobe {
    /// Unit lobe axis p.
    pub axis: Vec3,
    /// Sharpness λ ≥ 0.
    pub sharpness: f32,
    /// RGB amplitude μ ≥ 0.
    pub amplitude: [f32; 3],
}

impl SgLobe {
    /// Value in direction `w` (unit), in the stable form `μ · exp(−½ λ |ω − p|²)`:
    /// equal to `μ · exp(λ (p·ω − 1))` for unit vectors, without the
    /// cancellation of `p·ω − 1` near the axis.
    pub fn eval(&self, w: Vec3) -> [f32; 3] {
        let e = (-0.5 * self.sharpness * (w - self.axis).length_squared()).exp();
        self.amplitude.map(|m| m * e)
    }
}

/// The fitted lighting of an environment map, in map space (unrotated,
/// unscaled: apply the scene's `EnvTransform` to the axes and amplitudes).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LightingSg {
    /// The L lobes.
    pub lobes: Vec<SgLobe>,
    /// Width of the map that was fitted (so a reconstruction can match it).
    pub source_width: u32,
    /// Height of the map that was fitted.
    pub source_height: u32,
    /// Relative L2 error of the reconstruction over the sphere (solid-angle weighted).
    pub rel_l2_error: f32,
    /// Relative L2 error of the cosine-prefiltered (irradiance) maps.
    pub rel_l2_error_cosine: f32,
    /// Relative L2 error of the gloss-prefiltered maps (an SG kernel of moderate sharpness).
    pub rel_l2_error_gloss: f32,
    /// What the lobes miss of the map, prefiltered for the shading's
    /// unshadowed terms (None: a synthetic light, or a fit made without it).
    #[serde(default)]
    pub residual: Option<FitResidual>,
}

/// The fit's residual Δ = L − Σ G_l (map space, signed), prefiltered the two
/// ways the shading integrates light, so that a point's unshadowed radiance
/// can be the map's rather than the lobes' (the shading's ratio estimator).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitResidual {
    /// ∫ Δ(ω) max(n·ω, 0) dω at the texel directions n of an equirectangular
    /// grid (the map's conventions), read bilinearly.
    pub irradiance: EnvironmentMap,
    /// The SG-weighted means ∫ Δ G / ∫ G of kernels G = exp(λ (p·ω − 1)) at
    /// the texel directions p of each level, λ ascending; the last level is
    /// Δ itself at the map's resolution.
    pub levels: Vec<ResidualLevel>,
}

/// One level of [`FitResidual::levels`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ResidualLevel {
    /// The kernel's sharpness λ.
    pub lambda: f32,
    /// The means on a grid of axes.
    pub map: EnvironmentMap,
}

impl FitResidual {
    /// ∫ Δ(ω) max(n·ω, 0) dω for unit map-space normal `n`.
    pub fn irradiance(&self, n: Vec3) -> [f32; 3] {
        self.irradiance.lookup_map(n)
    }

    /// The mean of Δ under an SG of sharpness `lambda` about unit map-space
    /// axis `p`: the levels' lookups interpolated linearly in ln λ, clamped
    /// to the first and last level.
    pub fn mean(&self, p: Vec3, lambda: f32) -> [f32; 3] {
        let levels = &self.levels;
        let Some(first) = levels.first() else { return [0.0; 3] };
        let last = &levels[levels.len() - 1];
        if lambda <= first.lambda || levels.len() == 1 {
            return first.map.lookup_map(p);
        }
        if lambda >= last.lambda {
            return last.map.lookup_map(p);
        }
        let k = levels.partition_point(|l| l.lambda <= lambda).clamp(1, levels.len() - 1);
        let (a, b) = (&levels[k - 1], &levels[k]);
        let t = (lambda / a.lambda).ln() / (b.lambda / a.lambda).ln();
        let (va, vb) = (a.map.lookup_map(p), b.map.lookup_map(p));
        std::array::from_fn(|c| va[c] + (vb[c] - va[c]) * t)
    }
}

impl LightingSg {
    /// Lobes not fitted to a map (a hand-made light for tests and tools):
    /// the fit's errors zero, a 64 × 32 source.
    pub fn synthetic(lobes: Vec<SgLobe>) -> Self {
        LightingSg {
            lobes,
            source_width: 64,
            source_height: 32,
            rel_l2_error: 0.0,
            rel_l2_error_cosine: 0.0,
            rel_l2_error_gloss: 0.0,
            residual: None,
        }
    }

    /// Sum of all lobes in map-space direction `w`.
    pub fn radiance(&self, w: Vec3) -> [f32; 3] {
        self.lobes.iter().fold([0.0; 3], |acc, l| {
            let v = l.eval(w);
            [acc[0] + v[0], acc[1] + v[1], acc[2] + v[2]]
        })
    }
}
