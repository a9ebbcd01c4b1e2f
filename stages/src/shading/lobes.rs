//! The lobes a frame shades with, and their unoccluded integrals.
//!
//! Lighting lobes are turned into world space once per frame (the map's
//! `rotate_y_deg` turns the axes, `scale` the amplitudes). Integrals over
//! the hemisphere use the tables of [`crate::sg::hemisphere`] (bound
//! [`crate::sg::HEMISPHERE_TABLE_MAX_ERROR`] of the lobe's sphere integral),
//! with a closed-form fast path for lobes that lie wholly above or below
//! the horizon: when the lobe's value on the horizon is below e^(−16)
//! (~1e-7) of its peak, the hemisphere holds all or none of it.

use crate::sg::{Weight, hemisphere_integral, sphere_integral};
use avis_pipeline::artifact::{EnvTransform, LightingSg};
use glam::{DVec3, Vec3};
use std::f64::consts::TAU;

/// A lighting lobe in world space.
#[derive(Clone, Copy, Debug)]
pub struct WorldLight {
    /// Unit axis.
    pub axis: DVec3,
    /// Sharpness λ.
    pub lambda: f64,
    /// RGB amplitude, scaled by the map's `scale`.
    pub mu: [f64; 3],
}

/// The frame's lighting lobes in world space.
pub fn world_lights(sg: &LightingSg, t: &EnvTransform) -> Vec<WorldLight> {
    sg.lobes
        .iter()
        .map(|l| WorldLight {
            axis: t.map_to_world(l.axis.normalize_or(Vec3::Y)).as_dvec3().normalize(),
            lambda: l.sharpness as f64,
            mu: l.amplitude.map(|m| m as f64 * t.scale as f64),
        })
        .collect()
}

/// e^(λ (√(1 − c²) − 1)) below e^(−16): the lobe does not reach the horizon.
fn clear_of_horizon(lambda: f64, c: f64) -> bool {
    let s = (1.0 - c * c).max(0.0).sqrt();
    // 1 − s computed as c² / (1 + s), without cancellation.
    lambda * (c * c / (1.0 + s)) > 16.0
}

/// ∫ over the hemisphere about n of exp(λ (p·ω − 1)), c = n·p.
pub fn hemisphere_flat(lambda: f64, c: f64) -> f64 {
    if clear_of_horizon(lambda, c) {
        return if c > 0.0 { sphere_integral(lambda) } else { 0.0 };
    }
    hemisphere_integral(lambda, c, Weight::Flat)
}

/// ∫ over the hemisphere about n of exp(λ (p·ω − 1)) (n·ω), c = n·p.
///
/// Wholly above the horizon the clamped cosine is the cosine, and
/// ∫ e^(λ(p·ω−1)) ω dω = p · 2π [(1 + e^(−2λ))/λ − (1 − e^(−2λ))/λ²].
pub fn hemisphere_cosine(lambda: f64, c: f64) -> f64 {
    if clear_of_horizon(lambda, c) {
        if c <= 0.0 {
            return 0.0;
        }
        let e = (-2.0 * lambda).exp();
        return c * TAU * ((1.0 + e) / lambda + (-2.0 * lambda).exp_m1() / (lambda * lambda));
    }
    hemisphere_integral(lambda, c, Weight::Cosine)
}

/// The wide lighting lobes (λ ≤ λₛ) summed once per frame on an
/// equirectangular grid of world directions, so that the quadrature over
/// the occluded cells reads one bilinear lookup per node instead of
/// summing every wide lobe (32 M nodes × ~40 lobes on the default scene).
///
/// Column i lies at φ = 2π i / W (periodic), row j at θ = π j / (H − 1)
/// from +Y (the poles are rows). Bilinear interpolation of a lobe of
/// sharpness λ errs by at most h² λ / 8 of its peak for a grid step h, so
/// the step is chosen from λₛ to keep that under [`WIDE_MAP_MAX_ERROR`].
/// The texels are f32: the GPU twin uploads the same values.
#[derive(Clone, Debug)]
pub struct WideLightMap {
    /// Columns W (= 2 (H − 1)).
    pub width: usize,
    /// Rows H.
    pub height: usize,
    /// RGB, row-major.
    pub texels: Vec<[f32; 3]>,
    /// Whether any lobe is wide (otherwise the map is all zero and unused).
    pub any: bool,
}

/// Bound on the map's bilinear error, relative to the peak of the
/// sharpest wide lobe (the quadrature's own bound is 1e-3 of a lobe's
/// sphere integral; `wide_map_matches_the_lobe_sum` checks this one).
pub const WIDE_MAP_MAX_ERROR: f64 = 2.5e-4;

impl WideLightMap {
    /// Sums the lobes of `lights` with λ ≤ `lambda_split` on the grid.
    pub fn build(lights: &[WorldLight], lambda_split: f64) -> Self {
        use rayon::prelude::*;
        let wide: Vec<&WorldLight> = lights.iter().filter(|l| l.lambda <= lambda_split).collect();
        let sharpest = wide.iter().map(|l| l.lambda).fold(1.0, f64::max);
        // h² λ / 8 ≤ bound, h = π / (H − 1).
        let step = (8.0 * WIDE_MAP_MAX_ERROR / sharpest).sqrt();
        let height = ((std::f64::consts::PI / step).ceil() as usize + 1).clamp(17, 2049);
        let width = 2 * (height - 1);
        let texels = if wide.is_empty() {
            vec![[0.0; 3]; width * height]
        } else {
            (0..width * height)
                .into_par_iter()
                .map(|k| {
                    let d = Self::direction(k % width, k / width, width, height);
                    let mut sum = [0.0f64; 3];
                    for l in &wide {
                        let g = (-0.5 * l.lambda * (d - l.axis).length_squared()).exp();
                        for c in 0..3 {
                            sum[c] += l.mu[c] * g;
                        }
                    }
                    sum.map(|v| v as f32)
                })
                .collect()
        };
        WideLightMap { width, height, texels, any: !wide.is_empty() }
    }

    fn direction(i: usize, j: usize, width: usize, height: usize) -> DVec3 {
        let phi = TAU * i as f64 / width as f64;
        let theta = std::f64::consts::PI * j as f64 / (height - 1) as f64;
        DVec3::new(theta.sin() * phi.sin(), theta.cos(), -theta.sin() * phi.cos())
    }

    /// The wide lighting at unit world direction `d`, bilinearly.
    pub fn lookup(&self, d: DVec3) -> [f64; 3] {
        let phi = d.x.atan2(-d.z);
        let theta = (d.x * d.x + d.z * d.z).sqrt().atan2(d.y);
        let x = (phi / TAU).rem_euclid(1.0) * self.width as f64;
        let y = (theta / std::f64::consts::PI * (self.height - 1) as f64).clamp(0.0, (self.height - 1) as f64);
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let i0 = (x0 as usize) % self.width;
        let i1 = (i0 + 1) % self.width;
        let j0 = (y0 as usize).min(self.height - 1);
        let j1 = (j0 + 1).min(self.height - 1);
        let t = |i: usize, j: usize| self.texels[j * self.width + i];
        let (a, b, c, e) = (t(i0, j0), t(i1, j0), t(i0, j1), t(i1, j1));
        std::array::from_fn(|k| {
            let top = a[k] as f64 * (1.0 - fx) + b[k] as f64 * fx;
            let bottom = c[k] as f64 * (1.0 - fx) + e[k] as f64 * fx;
            top * (1.0 - fy) + bottom * fy
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sg::hemisphere_integral_exact;

    #[test]
    fn fast_paths_match_the_exact_integrals() {
        for lambda in [20.0, 100.0, 1e3, 1e5] {
            for c in [0.999f64, 0.9, 0.6, 0.3, -0.3, -0.9] {
                if !clear_of_horizon(lambda, c) {
                    continue;
                }
                let s = sphere_integral(lambda);
                let flat = hemisphere_integral_exact(lambda, c, Weight::Flat);
                let cos = hemisphere_integral_exact(lambda, c, Weight::Cosine);
                assert!((hemisphere_flat(lambda, c) - flat).abs() < 1e-6 * s, "λ={lambda} c={c}");
                assert!((hemisphere_cosine(lambda, c) - cos).abs() < 1e-6 * s, "λ={lambda} c={c}");
            }
        }
    }

    #[test]
    fn wide_map_matches_the_lobe_sum() {
        // Wide lobes of λ up to the split, one at a pole, one on the seam φ = 0.
        let lights = vec![
            WorldLight { axis: DVec3::Y, lambda: 16.0, mu: [1.0, 0.5, 0.25] },
            WorldLight { axis: DVec3::new(0.0, 0.0, -1.0), lambda: 9.0, mu: [2.0; 3] },
            WorldLight { axis: DVec3::new(0.6, -0.64, 0.48), lambda: 0.5, mu: [0.3; 3] },
            WorldLight { axis: DVec3::X, lambda: 1e4, mu: [1e3; 3] },
        ];
        let map = WideLightMap::build(&lights, 16.0);
        let peak = 2.0f64;
        let mut worst = 0.0f64;
        for k in 0..20_000 {
            // A Fibonacci sphere of directions.
            let z = 1.0 - 2.0 * (k as f64 + 0.5) / 20_000.0;
            let phi = k as f64 * 2.399_963_229_728_653;
            let r = (1.0 - z * z).sqrt();
            let d = DVec3::new(r * phi.cos(), z, r * phi.sin());
            let got = map.lookup(d);
            for c in 0..3 {
                let want: f64 =
                    lights[..3].iter().map(|l| l.mu[c] * (-0.5 * l.lambda * (d - l.axis).length_squared()).exp()).sum();
                worst = worst.max((got[c] - want).abs() / peak);
            }
        }
        assert!(worst < WIDE_MAP_MAX_ERROR, "worst {worst}");
        assert!(worst > 0.0);
    }
}
