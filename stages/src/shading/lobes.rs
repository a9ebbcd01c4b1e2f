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
}
