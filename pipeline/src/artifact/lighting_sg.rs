//! `LightingSg`: the environment map fitted by L spherical Gaussians (stage 1).

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// One spherical Gaussian `G(ω) = μ · exp(λ (p·ω − 1))` (DESIGN §1), with RGB μ.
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
