//! The one BRDF of ARCHITECTURE §2, exactly, in f64: Lambert plus GGX with
//! uncorrelated Smith G1 in its stable form, S = ρs or Schlick.
//!
//! Local frame: n = +Z. All functions return 0 where n·ωi ≤ 0 or n·ωo ≤ 0.

use avis_pipeline::artifact::{BrdfParams, Fresnel};
use glam::DVec3;
use std::f64::consts::PI;

/// GGX D(h) for cos θh = n·h: `1 / (π α² (sin²θh/α² + cos²θh)²)`.
pub fn ggx_d(cos_h: f64, alpha: f64) -> f64 {
    let c2 = cos_h * cos_h;
    let a2 = alpha * alpha;
    let t = (1.0 - c2).max(0.0) / a2 + c2;
    1.0 / (PI * a2 * t * t)
}

/// G1(ω)/(n·ω) = 2 / ((n·ω) + √(α² + (1 − α²)(n·ω)²)), no tan at grazing.
pub fn g1_over_cos(cos: f64, alpha: f64) -> f64 {
    let a2 = alpha * alpha;
    2.0 / (cos + (a2 + (1.0 - a2) * cos * cos).sqrt())
}

/// The specular lobe times the cosine for ρs = 1, S = 1:
/// `D(h) G1(ωi) G1(ωo) / (4 (n·ωo))` — what the SG table fits.
pub fn specular_cos(wi: DVec3, wo: DVec3, alpha: f64) -> f64 {
    let (ci, co) = (wi.z, wo.z);
    if ci <= 0.0 || co <= 0.0 {
        return 0.0;
    }
    let h = (wi + wo).normalize();
    ggx_d(h.z, alpha) * g1_over_cos(ci, alpha) * g1_over_cos(co, alpha) * ci / 4.0
}

/// Schlick's S for F0 = ρs at h·ωi.
pub fn schlick(rho_s: f64, h_dot_wi: f64) -> f64 {
    rho_s + (1.0 - rho_s) * (1.0 - h_dot_wi.clamp(0.0, 1.0)).powi(5)
}

/// f(ωi, ωo) per channel (ARCHITECTURE §2).
pub fn eval(p: &BrdfParams, wi: DVec3, wo: DVec3) -> [f64; 3] {
    if wi.z <= 0.0 || wo.z <= 0.0 {
        return [0.0; 3];
    }
    let alpha = p.alpha as f64;
    let h = (wi + wo).normalize();
    let spec = ggx_d(h.z, alpha) * g1_over_cos(wi.z, alpha) * g1_over_cos(wo.z, alpha) / 4.0;
    std::array::from_fn(|c| {
        let s = match p.fresnel {
            Fresnel::None => p.rho_s[c] as f64,
            Fresnel::Schlick => schlick(p.rho_s[c] as f64, h.dot(wi)),
        };
        p.rho_d[c] as f64 / PI + s * spec
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ndf_is_normalised() {
        // ∫ D(h) (n·h) dh = 1 over the hemisphere, for every α.
        for alpha in [0.01, 0.1, 0.5, 1.0] {
            let n = 20000;
            let mut sum = 0.0;
            // Substitute u = tan²θ/(α² + tan²θ): the integral becomes ∫₀¹ du = 1 exactly;
            // here it is done in θ directly to check D itself.
            for k in 0..n {
                let theta = (k as f64 + 0.5) / n as f64 * PI / 2.0;
                sum += ggx_d(theta.cos(), alpha) * theta.cos() * theta.sin() * (PI / 2.0 / n as f64) * 2.0 * PI;
            }
            let tol = if alpha < 0.05 { 2e-2 } else { 1e-3 };
            assert!((sum - 1.0).abs() < tol, "α={alpha}: {sum}");
        }
    }

    #[test]
    fn stable_g1_matches_the_tan_form() {
        for (c, a) in [(0.5f64, 0.3f64), (0.9, 0.05), (0.2, 1.0)] {
            let tan2 = (1.0 - c * c) / (c * c);
            let g1 = 2.0 / (1.0 + (1.0 + a * a * tan2).sqrt());
            assert!((g1_over_cos(c, a) * c - g1).abs() < 1e-12);
        }
        assert!(g1_over_cos(1e-4, 1e-3).is_finite());
    }
}
