//! Where a pixel's glossy highlight varies: the rule that refines a pixel
//! by what its sub-samples reflect, not by how far their normals spread.
//!
//! A pixel whose aa² normals spread past the material's tolerance but not
//! past `refine_spread_deg` is shaded at its aa² sub-samples (see
//! [`crate::primary`]). Where the lighting is smooth those sub-samples
//! estimate the pixel's box integral well; where a softbox's highlight
//! crosses the pixel they do not (glossy_studio's Suzanne under studio.hdr:
//! two thirds of `default`'s squared error over a fifth of the geometry
//! pixels). An angle rule refines both kinds alike and costs the default
//! scene's smooth city sky as much as the studio's softboxes; this rule
//! asks the lighting. Each sub-sample's **prefiltered highlight** is
//!
//! ```text
//! H = ρs Σ_l ∫ G_l(ω) K_r(ω) dω,   K_r(ω) = λ_b e^(λ_b (r·ω − 1)) / (2π (1 − e^(−2λ_b)))
//! ```
//!
//! the lighting lobes seen through a normalised SG kernel about the mirrored
//! view ray r, of sharpness λ_b = 1/(2α²) (GGX's lobe of roughness α in
//! the reflected direction): the glossy reflection without its Fresnel,
//! cosine and shadowing. The pixel's **contrast** is the spread of its
//! sub-samples' H in units of L̄, the sky's mean luminance
//! ([`Highlight::contrast`]). Past `highlight_contrast` the pixel is refined
//! at (aa + 2)²: the contrast a box filter of aa² stratum centres
//! misjudges. At most `share_contrast`, and with its normals within
//! [`crate::primary::SHARE_SPREAD_MAX_DEG`], it shares one point as a pixel
//! within the material's tolerance does: its value varies across it too
//! little for the sub-samples to change it (the default scene's Suzanne
//! under city.hdr: three in four of its spread pixels). Under a constant
//! sky H is the same everywhere: the contrast is 0, nothing is refined and
//! every such pixel shares.

use super::importance::{WorldLobe, mean_luminance, world_lobes};
use crate::sg::{product, sphere_integral};
use avis_pipeline::artifact::{EnvTransform, LightingSg};
use glam::Vec3;

/// The lighting as seen by the rule, and its mean luminance.
pub struct Highlight {
    lobes: Vec<WorldLobe>,
    /// L̄, the sky's mean luminance.
    mean: f32,
}

impl Highlight {
    /// The rule's view of `lighting` placed by `t`.
    pub fn new(lighting: &LightingSg, t: &EnvTransform) -> Self {
        let lobes = world_lobes(lighting, t);
        let mean = mean_luminance(&lobes);
        Highlight { lobes, mean }
    }

    /// Σ_l ∫ G_l K_r dω for the mirrored view ray `r` (unit) and roughness
    /// `alpha`: each term a_l e^s S(λ_m) / S(λ_b), the lobes' product
    /// (axis, λ_m, s) and the sphere integral S of [`crate::sg`] in their
    /// stable forms (ARCHITECTURE §8), in f64.
    pub fn prefiltered(&self, r: Vec3, alpha: f32) -> f32 {
        let a = alpha.clamp(1e-3, 1.0) as f64;
        let lb = 1.0 / (2.0 * a * a);
        let (r, kernel) = (r.as_dvec3(), sphere_integral(lb));
        let sum: f64 = self
            .lobes
            .iter()
            .map(|l| {
                let (_, lm, s) = product(l.axis.as_dvec3(), l.lambda as f64, r, lb);
                l.amplitude as f64 * s.exp() * sphere_integral(lm) / kernel
            })
            .sum();
        sum as f32
    }

    /// The contrast of sub-sample highlights `values`: their spread over L̄
    /// (0 for one value or none, or equal ones; ∞ for different ones under a black sky).
    pub fn contrast(&self, values: impl IntoIterator<Item = f32>) -> f32 {
        let (lo, hi) =
            values.into_iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
        match (hi - lo > 0.0, self.mean > 0.0) {
            (false, _) => 0.0,
            (true, true) => (hi - lo) / self.mean,
            (true, false) => f32::INFINITY,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use avis_pipeline::artifact::SgLobe;
    use std::f32::consts::{PI, TAU};

    /// The closed form against brute-force quadrature over the sphere of
    /// the lobes times the normalised kernel, from a near-mirror to α = 1,
    /// with r at, beside and away from a sharp lobe.
    #[test]
    fn the_closed_form_is_the_kernel_s_integral() {
        let sun = Vec3::new(0.3, 0.8, -0.5).normalize();
        let sg = LightingSg::synthetic(vec![
            SgLobe { axis: sun, sharpness: 400.0, amplitude: [60.0, 50.0, 40.0] },
            SgLobe { axis: Vec3::new(-0.6, 0.3, 0.2).normalize(), sharpness: 8.0, amplitude: [2.0, 1.0, 1.0] },
            SgLobe { axis: Vec3::Y, sharpness: 0.3, amplitude: [0.5, 0.5, 0.5] },
        ]);
        let t = EnvTransform { scale: 0.7, rotate_y_deg: 40.0 };
        let h = Highlight::new(&sg, &t);
        let lum = |w: Vec3| t.scale * sg.radiance(t.world_to_map(w)).iter().sum::<f32>() / 3.0;
        let (n_theta, n_phi) = (800, 1600);
        let tangent = sun.cross(Vec3::X).normalize();
        for alpha in [0.05f32, 0.2, 0.5, 1.0] {
            for off in [0.0f32, 0.05, 0.3, 1.5] {
                let r = (sun * off.cos() + tangent * off.sin()).normalize();
                let lb = 1.0 / (2.0 * alpha * alpha);
                let norm = lb / (TAU * -(-2.0 * lb).exp_m1());
                // Midpoint rule in (θ, φ) about r, so the kernel's peak is resolved.
                let (u, v) = {
                    let u = r.any_orthonormal_vector();
                    (u, r.cross(u))
                };
                let mut sum = 0.0f64;
                for j in 0..n_theta {
                    let th = (j as f32 + 0.5) * PI / n_theta as f32;
                    let dw = th.sin() * (PI / n_theta as f32) * (TAU / n_phi as f32);
                    let k = norm * (lb * (th.cos() - 1.0)).exp();
                    if k * dw < 1e-12 {
                        continue;
                    }
                    for i in 0..n_phi {
                        let ph = (i as f32 + 0.5) * TAU / n_phi as f32;
                        let w = r * th.cos() + (u * ph.cos() + v * ph.sin()) * th.sin();
                        sum += (lum(w) * k * dw) as f64;
                    }
                }
                let got = h.prefiltered(r, alpha);
                let rel = (got as f64 - sum).abs() / sum.max(1e-3);
                assert!(rel < 2e-3, "α {alpha}, {off} rad off the sun: closed form {got}, quadrature {sum}");
            }
        }
    }

    /// A constant sky's highlight is its radiance in every direction and at
    /// every roughness, so its contrast is 0 (to the rounding of the closed
    /// form); a sharp lobe's is its spread over the sky's mean luminance.
    #[test]
    fn a_constant_sky_has_no_contrast() {
        let sky = LightingSg::synthetic(vec![SgLobe { axis: Vec3::Y, sharpness: 0.0, amplitude: [2.0, 2.0, 2.0] }]);
        let h = Highlight::new(&sky, &EnvTransform::default());
        let values: Vec<f32> = [Vec3::X, Vec3::Y, -Vec3::Y, Vec3::new(0.6, 0.0, 0.8)]
            .iter()
            .flat_map(|&r| [0.02f32, 0.3, 1.0].map(|a| h.prefiltered(r, a)))
            .collect();
        assert!(values.iter().all(|v| (v - 2.0).abs() < 1e-4), "{values:?}");
        assert!(h.contrast(values) < 1e-4);
        assert_eq!(h.contrast([3.0]), 0.0);
        assert_eq!(h.contrast([]), 0.0);

        let mut lobes = sky.lobes.clone();
        lobes.push(SgLobe { axis: Vec3::Y, sharpness: 200.0, amplitude: [100.0, 100.0, 100.0] });
        let box_light = LightingSg::synthetic(lobes);
        let (at, beside) = (Vec3::Y, Vec3::new(0.2, 1.0, 0.0).normalize());
        let h = Highlight::new(&box_light, &EnvTransform::default());
        let pair = [h.prefiltered(at, 0.1), h.prefiltered(beside, 0.1)];
        // L̄ = (2 · 4π + 100 · 2π/200) / 4π = 2.25.
        let want = (pair[0] - pair[1]).abs() / 2.25;
        assert!(want > 0.25 && (h.contrast(pair) - want).abs() < 1e-4 * want, "{pair:?}: {}", h.contrast(pair));
        // Under a black sky any spread is infinite and none is 0.
        let black = Highlight::new(&LightingSg::synthetic(vec![]), &EnvTransform::default());
        assert_eq!((black.contrast([0.0, 1.0]), black.contrast([0.0, 0.0])), (f32::INFINITY, 0.0));
    }
}
