//! The ratio estimator: a point's unshadowed light from the map, its
//! shadowing from the lobes (Heitz et al. 2018, "Combining analytic direct
//! illumination and stochastic shadows").
//!
//! The shading integrates each of a point's terms — the diffuse one and
//! one per BRDF lobe — twice with the lighting lobes: unshadowed (U, over
//! the hemisphere) and shadowed (S, over its visible part). The lobes
//! miss part of the map ([`crate::sg_lighting_fit::residual`]); the
//! correction C adds it back to the unshadowed term, and the term becomes
//!
//! ```text
//! (U + C) · S / U
//! ```
//!
//! exact where the point sees its whole hemisphere (S = U) up to C's own
//! bounds, and where it is shadowed the lobes' visible fraction S / U
//! weighs the map's light instead of the lobes'. Per channel (the caller
//! clamps the point's sum at 0: a term may be negative, as the SVBRDF's
//! horizon lobe is); where the
//! lobes carry almost none of a channel's light ([`RATIO_FLOOR`]) the
//! term's grey fraction stands in, then the point's, then 1.

use super::ShadingParams;
use super::lobes::hemisphere_flat;
use crate::sg::Sg;
use avis_pipeline::artifact::{EnvTransform, FitResidual, LightingSg};
use glam::DVec3;

/// A channel's S / U is read where |U| is at least this share of |U| + |C|:
/// below it the lobes hold too little of the light for their ratio to
/// mean anything (and in f32 it is rounding).
pub const RATIO_FLOOR: f64 = 1e-4;

/// One term's unshadowed and shadowed radiance by the lobes.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TermSums {
    /// U: with V = 1 over the hemisphere.
    pub unshadowed: [f64; 3],
    /// S: over the visible part.
    pub shadowed: [f64; 3],
}

impl TermSums {
    /// Adds a lobe pair's unshadowed RGB and its visibility.
    pub fn add(&mut self, rgb: [f64; 3], v: f64) {
        for c in 0..3 {
            self.unshadowed[c] += rgb[c];
            self.shadowed[c] += rgb[c] * v;
        }
    }

    /// Subtracts blocked light from the shadowed sum.
    pub fn block(&mut self, rgb: [f64; 3]) {
        for c in 0..3 {
            self.shadowed[c] -= rgb[c];
        }
    }
}

/// The residual the shading reads under `p`: the lighting's, where it has
/// one and `p.residual` asks for it.
pub fn residual_for<'a>(p: &ShadingParams, lighting: &'a LightingSg) -> Option<&'a FitResidual> {
    lighting.residual.as_ref().filter(|_| p.residual)
}

/// A point's radiance (unclamped) from its terms' `sums`: with `residual`,
/// each term corrected ([`corrections`], into the reused `corr`) and
/// scaled by its lobes' S / U ([`combine`]); without, Σ S.
pub fn point_radiance(
    residual: Option<&FitResidual>,
    env: &EnvTransform,
    n: DVec3,
    kd: [f64; 3],
    brdf: &[(Sg, [f64; 3])],
    sums: &[TermSums],
    corr: &mut Vec<[f64; 3]>,
) -> [f64; 3] {
    match residual {
        Some(r) => {
            corrections(r, env, n, kd, brdf, corr);
            combine(&sums[..1 + brdf.len()], Some(corr))
        }
        None => combine(sums, None),
    }
}

/// The corrections C of a point's terms, in the order of its terms: the
/// diffuse one (ρd/π E_Δ(n)), then per BRDF lobe (s μ ∫_H G dω m_Δ(a, λ)).
pub fn corrections(
    residual: &FitResidual,
    env: &EnvTransform,
    n: DVec3,
    kd: [f64; 3],
    brdf: &[(Sg, [f64; 3])],
    out: &mut Vec<[f64; 3]>,
) {
    out.clear();
    let scale = env.scale as f64;
    let to_map = |d: DVec3| env.world_to_map(d.as_vec3());
    let e = residual.irradiance(to_map(n));
    out.push(std::array::from_fn(|c| kd[c] * e[c] as f64 * scale));
    for (m, s) in brdf {
        let mean = residual.mean(to_map(m.axis), m.lambda as f32);
        let h = m.mu * hemisphere_flat(m.lambda, n.dot(m.axis)) * scale;
        out.push(std::array::from_fn(|c| s[c] * h * mean[c] as f64));
    }
}

/// The point's radiance from its terms' sums and (where the lighting has
/// a residual) their corrections; without corrections, Σ S.
pub fn combine(terms: &[TermSums], corrections: Option<&[[f64; 3]]>) -> [f64; 3] {
    let mut out = [0.0; 3];
    let Some(corr) = corrections else {
        for t in terms {
            for c in 0..3 {
                out[c] += t.shadowed[c];
            }
        }
        return out;
    };
    // A negative lobe (the SVBRDF's horizon lobe) has U and S of its sign.
    let grey = |u: f64, s: f64, c: f64| {
        (u != 0.0 && u.abs() >= RATIO_FLOOR * (u.abs() + c.abs())).then(|| (s / u).clamp(0.0, 1.0))
    };
    let sum = |x: &[f64; 3]| x[0] + x[1] + x[2];
    let point_u: f64 = terms.iter().map(|t| sum(&t.unshadowed)).sum();
    let point_s: f64 = terms.iter().map(|t| sum(&t.shadowed)).sum();
    let point_c: f64 = corr.iter().map(|c| c.iter().map(|x| x.abs()).sum::<f64>()).sum();
    let point = grey(point_u, point_s, point_c).unwrap_or(1.0);
    for (t, k) in terms.iter().zip(corr) {
        let term = grey(sum(&t.unshadowed), sum(&t.shadowed), k.iter().map(|x| x.abs()).sum()).unwrap_or(point);
        for c in 0..3 {
            let v = grey(t.unshadowed[c], t.shadowed[c], k[c]).unwrap_or(term);
            out[c] += (t.unshadowed[c] + k[c]) * v;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Unshadowed, the term is U + C; shadowed, the lobes' fraction scales
    /// it; where the lobes carry nothing, the point's fraction does.
    #[test]
    fn the_ratio_scales_the_corrected_light() {
        let open = TermSums { unshadowed: [2.0, 1.0, 0.5], shadowed: [2.0, 1.0, 0.5] };
        let got = combine(&[open], Some(&[[0.2, -0.1, 0.0]]));
        assert_eq!(got, [2.2, 0.9, 0.5]);
        let half = TermSums { unshadowed: [2.0, 1.0, 0.5], shadowed: [1.0, 0.25, 0.5] };
        let got = combine(&[half], Some(&[[0.2, 0.2, 0.2]]));
        assert!((got[0] - 1.1).abs() < 1e-12 && (got[1] - 0.3).abs() < 1e-12 && (got[2] - 0.7).abs() < 1e-12);
        let dark = TermSums { unshadowed: [0.0; 3], shadowed: [0.0; 3] };
        let got = combine(&[half, dark], Some(&[[0.0; 3], [1.0, 1.0, 1.0]]));
        // The point's grey fraction: (1 + 0.25 + 0.5) / 3.5 = 0.5.
        assert!((got[0] - (1.0 + 0.5)).abs() < 1e-12, "{got:?}");
        assert_eq!(combine(&[half], None), [1.0, 0.25, 0.5]);
    }
}
