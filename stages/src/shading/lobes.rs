//! The lobes a frame shades with, and their unoccluded integrals.
//!
//! Lighting lobes are turned into world space once per frame (the map's
//! `rotate_y_deg` turns the axes, `scale` the amplitudes). Integrals over
//! the hemisphere use the tables of [`crate::sg::hemisphere`] (bound
//! [`crate::sg::HEMISPHERE_TABLE_MAX_ERROR`] of the lobe's sphere integral),
//! with a closed-form fast path for lobes that lie wholly above or below
//! the horizon: when the lobe's value on the horizon is below e^(−16)
//! (~1e-7) of its peak, the hemisphere holds all or none of it.

use crate::sg::hemisphere::LambdaRow;
use crate::sg::{Weight, catmull_rom_weights, hemisphere_integral, sphere_integral, table_index};
use avis_pipeline::artifact::{EnvTransform, LightingSg};
use glam::{DVec3, Vec3, Vec4};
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
///
/// λ (1 − √(1 − c²)) > 16 without the root or a division (every lobe pair
/// of a glossy point asks: on Suzanne's points `perf` put a sixth of the
/// per-point loop's own samples, outside the calls it makes, on the two):
/// for λ ≤ 16 it never holds (1 − √(1 − c²) ≤ 1); for λ > 16 it is
/// √(1 − c²) < 1 − 16/λ, both sides in [0, 1), so squared
/// 1 − c² < (1 − 16/λ)², that is λ² c² > 32 λ − 256. Both forms agree but
/// within rounding of the boundary, where the two branches it chooses
/// between differ by e^(−16) of the lobe (`the_horizon_test_is_the_root_form`).
fn clear_of_horizon(lambda: f64, c: f64) -> bool {
    lambda > 16.0 && lambda * lambda * (c * c).min(1.0) > 32.0 * lambda - 256.0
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

/// [`hemisphere_cosine`] of the lobe of a precomputed [`LambdaRow`] (a
/// lighting lobe: one per light and frame): the same fast path, then the
/// row instead of the table.
pub fn hemisphere_cosine_row(row: &LambdaRow, c: f64) -> f64 {
    if clear_of_horizon(row.lambda, c) {
        return hemisphere_cosine(row.lambda, c);
    }
    row.eval(c)
}

/// The wide lighting lobes (λ ≤ λₛ) summed once per frame on a cube map
/// of world directions, so that the quadrature over the occluded cells
/// reads one lookup per node instead of summing every wide lobe
/// (32 M nodes × ~40 lobes on the default scene).
///
/// Face f = 2a + (`d[a] < 0`) holds the directions whose largest component is
/// axis a; its coordinates are `u = d[b]/|d[a]|`, `v = d[c]/|d[a]|` with
/// (b, c) = (a + 1, a + 2) mod 3, on N × N texels of side h = 2/N plus a
/// [`BORDER`]-texel border evaluated past the face's edge (the projection
/// extends beyond ±1), so the 4 × 4 stencil never needs another face. A
/// lookup is a division and a Catmull–Rom (bicubic) read: an
/// equirectangular map needed two atan2 per node, a third of the stage.
/// Catmull–Rom errs by about 0.04 h³ (λ + 1.6 √λ)^1.5 of the lobe's peak
/// (the lobe's third derivative along u, with the projection's curvature;
/// measured 2.3–3.3 h³ for λ = 16 at N = 24 … 300), so N is chosen from λₛ
/// to keep that under [`WIDE_MAP_MAX_ERROR`]: N = 52 for λₛ = 16. The
/// bilinear map it replaced needed N = 300 for the same bound, 6.5 MB that
/// no cache held: two thirds of its lookup's time went to the texel loads
/// (11 % of the default scene's shading); this one is 301 kB (f32 RGB and
/// a zero lane). The GPU twin uploads the same texels and reads them the
/// same way, in f32.
#[derive(Clone, Debug)]
pub struct WideLightMap {
    /// Texels per face side, N (each face stores (N + 2·[`BORDER`])² with the border).
    pub size: usize,
    /// RGB and a zero, face by face, row-major (v rows, u columns): four
    /// lanes, so a lookup's 16 texels are 16 four-wide multiply-adds.
    pub texels: Vec<Vec4>,
    /// Whether any lobe is wide (otherwise the map is all zero and unused).
    pub any: bool,
}

/// Texels of border on each side of a face (the Catmull–Rom stencil
/// reaches one texel before and two after the sample's cell).
pub const BORDER: usize = 2;

/// Bound on the map's interpolation error, relative to the peak of the
/// sharpest wide lobe (the quadrature's own bound is 1e-3 of a lobe's
/// sphere integral; `wide_map_matches_the_lobe_sum` checks this one).
pub const WIDE_MAP_MAX_ERROR: f64 = 2.5e-4;

impl WideLightMap {
    /// Sums the lobes of `lights` with λ ≤ `lambda_split` on the faces.
    pub fn build(lights: &[WorldLight], lambda_split: f64) -> Self {
        use rayon::prelude::*;
        let wide: Vec<&WorldLight> = lights.iter().filter(|l| l.lambda <= lambda_split).collect();
        let sharpest = wide.iter().map(|l| l.lambda).fold(1.0, f64::max);
        // 0.04 h³ (λ + 1.6 √λ)^1.5 ≤ bound, h = 2 / N.
        let h = (WIDE_MAP_MAX_ERROR / (0.04 * (sharpest + 1.6 * sharpest.sqrt()).powf(1.5))).cbrt();
        let size = ((2.0 / h).ceil() as usize).clamp(8, 2048);
        let side = size + 2 * BORDER;
        let texels = if wide.is_empty() {
            vec![Vec4::ZERO; 6 * side * side]
        } else {
            (0..6 * side * side)
                .into_par_iter()
                .map(|k| {
                    let (face, j, i) = (k / (side * side), (k / side) % side, k % side);
                    let d = Self::direction(face, i, j, size);
                    let mut sum = [0.0f64; 3];
                    for l in &wide {
                        let g = (-0.5 * l.lambda * (d - l.axis).length_squared()).exp();
                        for c in 0..3 {
                            sum[c] += l.mu[c] * g;
                        }
                    }
                    Vec4::new(sum[0] as f32, sum[1] as f32, sum[2] as f32, 0.0)
                })
                .collect()
        };
        WideLightMap { size, texels, any: !wide.is_empty() }
    }

    /// The unit direction of texel (i, j) of `face` (border included: i, j ∈ 0..N + 2·BORDER).
    fn direction(face: usize, i: usize, j: usize, size: usize) -> DVec3 {
        let h = 2.0 / size as f64;
        let (a, sign) = (face / 2, if face.is_multiple_of(2) { 1.0 } else { -1.0 });
        let mut d = [0.0; 3];
        d[a] = sign;
        d[(a + 1) % 3] = -1.0 + (i as f64 - BORDER as f64 + 0.5) * h;
        d[(a + 2) % 3] = -1.0 + (j as f64 - BORDER as f64 + 0.5) * h;
        DVec3::from_array(d).normalize()
    }

    /// The wide lighting at unit world direction `d` (Catmull–Rom in u and v).
    pub fn lookup(&self, d: DVec3) -> [f64; 3] {
        // The major axis a and the components a + 1, a + 2 (mod 3) by
        // selection: indexing an array of d's components by a went through
        // the stack, a sixth of the lookup's time.
        let abs = d.abs();
        let (a, major, du, dv) = if abs.x >= abs.y && abs.x >= abs.z {
            (0, d.x, d.y, d.z)
        } else if abs.y >= abs.z {
            (1, d.y, d.z, d.x)
        } else {
            (2, d.z, d.x, d.y)
        };
        let face = 2 * a + usize::from(major < 0.0);
        let inv = 1.0 / major.abs();
        let scale = self.size as f64 / 2.0;
        // Texel i sits at u = −1 + (i − B + ½) h: x = (u + 1)/h + B − ½ ∈ [B − ½, N + B − ½].
        let x = (du * inv + 1.0) * scale + BORDER as f64 - 0.5;
        let y = (dv * inv + 1.0) * scale + BORDER as f64 - 0.5;
        let side = self.size + 2 * BORDER;
        // x, y > 0, so truncation is the floor (and no libm call); the
        // stencil's texels x0 − 1 … x0 + 2 stay within the border.
        let (x0, y0) = (table_index(x, 1, self.size + 1), table_index(y, 1, self.size + 1));
        // The weights and the sum in f32 (the texels' precision; the GPU twin's too).
        let (wx, wy) = (catmull_rom_weights(x - x0 as f64), catmull_rom_weights(y - y0 as f64));
        let base = face * side * side + (y0 - 1) * side + (x0 - 1);
        let mut out = Vec4::ZERO;
        for (j, wyj) in wy.iter().enumerate() {
            let row = &self.texels[base + j * side..base + j * side + 4];
            let r = row[0] * wx[0] as f32 + row[1] * wx[1] as f32 + row[2] * wx[2] as f32 + row[3] * wx[3] as f32;
            out += r * *wyj as f32;
        }
        [out.x as f64, out.y as f64, out.z as f64]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sg::hemisphere_integral_exact;

    /// The root-free horizon test decides as λ (1 − √(1 − c²)) > 16 (the
    /// form it replaced, with 1 − s as c² / (1 + s)) for every (λ, c) but
    /// those within 1e-12 of the boundary: random λ over 1e-3 … 1e7 and c over
    /// [−1, 1], and c on the boundary itself, just inside and outside.
    #[test]
    fn the_horizon_test_is_the_root_form() {
        let root_form = |lambda: f64, c: f64| {
            let s = (1.0 - c * c).max(0.0).sqrt();
            lambda * (c * c / (1.0 + s))
        };
        let mut u = crate::random::uniforms(3);
        let (mut clear, mut checked) = (0, 0);
        for k in 0..400_000 {
            let lambda = 10f64.powf(-3.0 + 10.0 * u());
            let c = if k % 4 == 0 && lambda > 16.0 {
                // On the boundary: 1 − √(1 − c²) = 16/λ, nudged either way.
                let q = 1.0 - 16.0 / lambda;
                let edge = (1.0 - q * q).sqrt() * if u() < 0.5 { 1.0 } else { -1.0 };
                edge * (1.0 + 1e-6 * (2.0 * u() - 1.0))
            } else {
                2.0 * u() - 1.0
            }
            .clamp(-1.0, 1.0);
            let margin = root_form(lambda, c) - 16.0;
            if margin.abs() <= 1e-12 * 16.0 {
                continue;
            }
            assert_eq!(clear_of_horizon(lambda, c), margin > 0.0, "λ {lambda}, c {c}: margin {margin}");
            clear += usize::from(margin > 0.0);
            checked += 1;
        }
        assert!(clear > 50_000 && checked - clear > 50_000, "{clear} of {checked} clear");
    }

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
        println!(
            "wide map: worst Catmull–Rom error {worst:.2e} of the peak (bound {WIDE_MAP_MAX_ERROR:.1e}), {} texels per face side",
            map.size
        );
        assert!(worst < WIDE_MAP_MAX_ERROR, "worst {worst}");
        assert!(worst > 0.0);
    }
}
