//! Where a pixel's glossy highlight varies: the rule that refines a pixel
//! by what its sub-samples reflect, not by how far their normals spread.
//!
//! A pixel whose aa² normals spread past the material's tolerance but not
//! past `refine_spread_deg` is shaded at its aa² sub-samples (see
//! [`super::points`]). Where the lighting is smooth those sub-samples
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
//! cosine and shadowing. A pixel is refined at (aa + 2)² when its
//! sub-samples' H spread by more than `highlight_contrast` × L̄, the sky's
//! mean luminance: the contrast a box filter of aa² stratum centres
//! misjudges. Under a constant sky H is the same everywhere and nothing is
//! refined.

use super::importance::{WorldLobe, mean_luminance, world_lobes};
use crate::sg::{product, sphere_integral};
use avis_pipeline::artifact::{EnvTransform, LightingSg};
use glam::Vec3;

/// The lighting as seen by the rule, and its threshold.
pub struct Highlight {
    lobes: Vec<WorldLobe>,
    /// `highlight_contrast` × L̄ (luminance).
    threshold: f32,
}

impl Highlight {
    /// The rule for `lighting` placed by `t`: a pixel is refined where its
    /// sub-samples' H spread by more than `contrast` × L̄. None when
    /// `contrast` is 0 (the rule is off).
    pub fn new(lighting: &LightingSg, t: &EnvTransform, contrast: f32) -> Option<Self> {
        if contrast <= 0.0 {
            return None;
        }
        let lobes = world_lobes(lighting, t);
        let threshold = contrast * mean_luminance(&lobes);
        Some(Highlight { lobes, threshold })
    }

    /// Σ_l ∫ G_l K_r dω for the mirrored view ray `r` (unit) and roughness
    /// `alpha`: each term a_l e^s S(λ_m) / S(λ_b), the lobes' product
    /// (axis, λ_m, s) and the sphere integral S of [`crate::sg`] in their
    /// stable forms (DESIGN §8), in f64.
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

    /// Whether sub-sample highlights `values` spread by more than the threshold.
    pub fn varies(&self, values: impl IntoIterator<Item = f32>) -> bool {
        let (lo, hi) =
            values.into_iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
        hi - lo > self.threshold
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
        let h = Highlight::new(&sg, &t, 1.0).expect("on");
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
    /// every roughness, so no pixel varies; a sharp lobe's does, and the
    /// threshold scales with the contrast.
    #[test]
    fn a_constant_sky_refines_nothing() {
        let sky = LightingSg::synthetic(vec![SgLobe { axis: Vec3::Y, sharpness: 0.0, amplitude: [2.0, 2.0, 2.0] }]);
        let h = Highlight::new(&sky, &EnvTransform::default(), 0.01).expect("on");
        let values: Vec<f32> = [Vec3::X, Vec3::Y, -Vec3::Y, Vec3::new(0.6, 0.0, 0.8)]
            .iter()
            .flat_map(|&r| [0.02f32, 0.3, 1.0].map(|a| h.prefiltered(r, a)))
            .collect();
        assert!(values.iter().all(|v| (v - 2.0).abs() < 1e-4), "{values:?}");
        assert!(!h.varies(values));
        assert!(Highlight::new(&sky, &EnvTransform::default(), 0.0).is_none());

        let mut lobes = sky.lobes.clone();
        lobes.push(SgLobe { axis: Vec3::Y, sharpness: 200.0, amplitude: [100.0, 100.0, 100.0] });
        let box_light = LightingSg::synthetic(lobes);
        let (at, beside) = (Vec3::Y, Vec3::new(0.2, 1.0, 0.0).normalize());
        let h = Highlight::new(&box_light, &EnvTransform::default(), 0.25).expect("on");
        let pair = [h.prefiltered(at, 0.1), h.prefiltered(beside, 0.1)];
        assert!(h.varies(pair), "{pair:?}");
        // The same pair under a threshold past its spread.
        let wide = Highlight::new(&box_light, &EnvTransform::default(), 1e4).expect("on");
        assert!(!wide.varies(pair));
    }
}
