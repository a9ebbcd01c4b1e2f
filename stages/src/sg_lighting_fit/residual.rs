//! What the lobes miss of the map, prefiltered for the shading.
//!
//! The lobes G_l leave a signed residual Δ = L − Σ G_l (the cosine-prefiltered
//! error of a 64-lobe fit reads 0.2 % on a clear sky and 5–25 % on maps
//! with wide bright regions). The shading takes a point's *unshadowed*
//! radiance from the map rather than from the lobes and keeps the lobes for
//! what they are good at, the ratio of shadowed to unshadowed light (the
//! ratio estimator of Heitz et al. 2018, `shading::ratio`):
//!
//! ```text
//! diffuse:      ρd/π ∫_H L (n·ω) = ρd/π (Σ_l ∫_H G_l (n·ω) + E_Δ(n))
//! BRDF lobe B:  ∫_H L B          ≈ Σ_l ∫_H G_l B + (∫_H B) · m_Δ(a, λ)
//! ```
//!
//! with E_Δ the clamped-cosine convolution of Δ ([`irradiance`]: exact up
//! to the source grid and the bilinear read) and m_Δ(a, λ) = ∫ Δ G / ∫ G
//! the mean of Δ under an SG of B's axis a and sharpness λ over the sphere
//! ([`level`]). The one approximation of the form is that Δ's mean under B
//! over the hemisphere is its mean over the sphere: exact where Δ is
//! constant over B's support and for any B clear of the horizon.
//!
//! The mean is tabulated on a ladder of λ, each level on an equirectangular
//! grid whose texel is at most σ / [`SIGMAS_PER_TEXEL`] (σ = 1/√λ, the
//! kernel's angular width), a factor 4 in λ apart; the last level is Δ
//! itself at the map's resolution, standing for λ four times the level
//! before it. Between levels the mean is interpolated linearly in ln λ
//! ([`avis_pipeline::artifact::FitResidual::mean`]).

use super::fit::downsample;
use avis_pipeline::artifact::{EnvironmentMap, FitResidual, ResidualLevel};
use rayon::prelude::*;
use std::f64::consts::{PI, TAU};

/// Width of the irradiance grid (height half of it), and of the box-
/// downsampled Δ it is summed over: 1.4° texels, over which a clamped
/// cosine changes by at most 2.5 % of its peak.
pub const IRRADIANCE_WIDTH: u32 = 256;

/// A level's texel is at most σ / 2.5 of its kernel: bilinear interpolation
/// of a σ-wide bump at that spacing errs by about 2 % of its peak (2.5 % at
/// worst on white noise with a bright patch, `levels_match_the_sg_weighted_means`).
pub const SIGMAS_PER_TEXEL: f64 = 2.5;

/// The kernels are cut where they fall below e^−8 (3.4e-4) of their peak:
/// beyond 4σ.
pub const KERNEL_CUT: f64 = 8.0;

/// The coarsest level's grid width.
const MIN_WIDTH: u32 = 32;

/// The residual of lobes against `map`, prefiltered, from their
/// reconstruction at its texels (`error::reconstruct`).
pub fn fit_residual(map: &EnvironmentMap, recon: &[[f64; 3]]) -> FitResidual {
    let delta = EnvironmentMap {
        width: map.width,
        height: map.height,
        texels: map
            .texels
            .iter()
            .zip(recon)
            .map(|(t, r)| std::array::from_fn(|c| (t[c] as f64 - r[c]) as f32))
            .collect(),
        source: format!("{} − lobes", map.source),
        clamped_texels: 0,
    };
    FitResidual { irradiance: irradiance(&delta), levels: levels(&delta) }
}

/// The λ of the level on a `width`-wide grid: σ = [`SIGMAS_PER_TEXEL`] texels.
fn lambda_of_width(width: u32) -> f64 {
    let texel = PI / (width / 2 - 1) as f64;
    1.0 / (SIGMAS_PER_TEXEL * texel).powi(2)
}

/// The ladder: λ a factor 4 apart on the coarsest grid down to λ = 0.25,
/// one level per grid width doubling up to half the map's, then Δ itself.
pub fn levels(delta: &EnvironmentMap) -> Vec<ResidualLevel> {
    // The finest prefiltered level is half the map's width (the map itself
    // is the last level): a full-width one would cost most of the prefilter's time.
    let top = (delta.width / 2).max(MIN_WIDTH);
    let mut plan: Vec<(u32, f64)> = Vec::new();
    let coarse = MIN_WIDTH.min(top);
    let mut l = lambda_of_width(coarse);
    let mut wide = Vec::new();
    while l > 0.25 {
        l /= 4.0;
        wide.push((coarse, l.max(0.25)));
    }
    wide.reverse();
    plan.extend(wide);
    let mut w = coarse;
    while w <= top {
        plan.push((w, lambda_of_width(w)));
        w *= 2;
    }
    let last = plan.last().map_or(1.0, |p| p.1);
    let mut out: Vec<ResidualLevel> = plan
        .par_iter()
        .map(|&(w, lambda)| ResidualLevel { lambda: lambda as f32, map: level(delta, w, lambda) })
        .collect();
    out.push(ResidualLevel { lambda: (4.0 * last) as f32, map: delta.clone() });
    out
}

/// A box-downsampled Δ laid out by rows: `width` texels per row, row j at
/// θ = π j/(h − 1), its (solid angle, RGB) repeated three times over so
/// that a window about any column reads a contiguous run.
struct Rows {
    width: usize,
    theta: Vec<f64>,
    /// Per row: 3·width entries of (ω, ω·RGB).
    weighted: Vec<Vec<[f64; 4]>>,
}

impl Rows {
    fn of(delta: &EnvironmentMap, width: u32) -> Self {
        let s = downsample(delta, width);
        let w = width.min(delta.width) as usize;
        let h = s.rows.len();
        debug_assert_eq!(s.dirs.len(), w * h, "every texel of a downsample no wider than its map has a source");
        let weighted = (0..h)
            .map(|j| {
                let row: Vec<[f64; 4]> = (0..w)
                    .map(|i| {
                        let (o, v) = (s.omega[j * w + i], s.values[j * w + i]);
                        [o, o * v[0], o * v[1], o * v[2]]
                    })
                    .collect();
                row.repeat(3)
            })
            .collect();
        Rows { width: w, theta: (0..h).map(|j| PI * j as f64 / (h - 1) as f64).collect(), weighted }
    }

    /// The column offsets k (source column i = f·io + k for output column
    /// io, Δφ = (k − `off`) Δφₛ) with a + b cos Δφ ≥ c, as an inclusive
    /// range (a whole row: `width` consecutive offsets); None when none has.
    fn window(&self, a: f64, b: f64, c: f64, off: f64) -> Option<(i64, i64)> {
        let w = self.width as i64;
        let all = (-(w / 2 - 1), w / 2);
        if a + b < c {
            return None;
        }
        if b < 1e-12 || a - b >= c {
            return Some(all);
        }
        let half = ((c - a) / b).clamp(-1.0, 1.0).acos() / (TAU / w as f64);
        let (lo, hi) = ((off - half).ceil() as i64, (off + half).floor() as i64);
        if hi - lo + 1 >= w {
            Some(all)
        } else if hi < lo {
            None
        } else {
            Some((lo, hi))
        }
    }
}

/// m_Δ on a `width` × `width/2` grid for sharpness λ, summed over Δ
/// box-downsampled to twice that width up to half the map's (so a bright
/// texel's energy sits at most a quarter of an output texel from where it
/// was: at the grid's own width, 4 % errors beside a bright patch). Per
/// output row and source row the kernel exp(λ (cos θo cos θs + sin θo
/// sin θs cos Δφ − 1)) depends on the column offset alone, so it is
/// tabulated once per row pair. Normalised by the discrete kernel's own
/// sum, so a constant Δ is returned exactly.
pub fn level(delta: &EnvironmentMap, width: u32, lambda: f64) -> EnvironmentMap {
    let w = width.min(delta.width) as usize;
    // Twice the width, but never past half the map's (the finest level
    // reads its own width: σ is 2.5 of its texels there).
    let rows = Rows::of(delta, (2 * width).min((delta.width / 2).max(width)).min(delta.width));
    let f = rows.width / w;
    let h = w / 2;
    let off = 0.5 * (f as f64 - 1.0);
    let dphi = TAU / rows.width as f64;
    let texels: Vec<[f32; 3]> = (0..h)
        .into_par_iter()
        .flat_map_iter(|jo| {
            let (so, co) = (PI * jo as f64 / (h - 1) as f64).sin_cos();
            let mut acc = vec![[0.0f64; 4]; w];
            let mut table: Vec<f64> = Vec::new();
            for (js, ts) in rows.theta.iter().enumerate() {
                let (ss, cs) = ts.sin_cos();
                let (a, b) = (co * cs, so * ss);
                let Some((lo, hi)) = rows.window(a, b, 1.0 - KERNEL_CUT / lambda, off) else { continue };
                table.clear();
                table.extend((lo..=hi).map(|k| (lambda * (a + b * ((k as f64 - off) * dphi).cos() - 1.0)).exp()));
                let src = &rows.weighted[js];
                for (io, out) in acc.iter_mut().enumerate() {
                    // Column f·io + k, read from the middle copy of the row.
                    let start = (rows.width as i64 + (f * io) as i64 + lo) as usize;
                    for (k, s) in table.iter().zip(&src[start..start + table.len()]) {
                        for c in 0..4 {
                            out[c] += k * s[c];
                        }
                    }
                }
            }
            acc.into_iter().map(|s| {
                if s[0] > 0.0 { [(s[1] / s[0]) as f32, (s[2] / s[0]) as f32, (s[3] / s[0]) as f32] } else { [0.0; 3] }
            })
        })
        .collect();
    EnvironmentMap { width: w as u32, height: h as u32, texels, source: String::new(), clamped_texels: 0 }
}

/// E_Δ(n) = ∫ Δ(ω) max(n·ω, 0) dω on a [`IRRADIANCE_WIDTH`]-wide grid,
/// summed over Δ box-downsampled to the same grid. Per output row and
/// source row the texels in front of the normal are a run of columns about
/// its own, and over the run Σ ω Δ (a + b cos(φ − φo)) = a S + b (cos φo
/// S_c + sin φo S_s): three running sums of the source row, O(W) per row
/// pair instead of O(W²).
pub fn irradiance(delta: &EnvironmentMap) -> EnvironmentMap {
    let rows = Rows::of(delta, IRRADIANCE_WIDTH);
    let (w, h) = (rows.width, rows.theta.len());
    let dphi = TAU / w as f64;
    let phi = |i: i64| (i as f64 + 0.5) * dphi;
    // Per source row, prefix sums over the tripled row of ωΔ, ωΔ cos φ, ωΔ sin φ.
    let prefix: Vec<Vec<[[f64; 3]; 3]>> = rows
        .weighted
        .par_iter()
        .map(|row| {
            let mut p = Vec::with_capacity(row.len() + 1);
            let mut s = [[0.0f64; 3]; 3];
            p.push(s);
            for (i, t) in row.iter().enumerate() {
                let (sp, cp) = phi(i as i64).sin_cos();
                for c in 0..3 {
                    s[0][c] += t[c + 1];
                    s[1][c] += t[c + 1] * cp;
                    s[2][c] += t[c + 1] * sp;
                }
                p.push(s);
            }
            p
        })
        .collect();
    let texels: Vec<[f32; 3]> = (0..h)
        .into_par_iter()
        .flat_map_iter(|jo| {
            let (so, co) = rows.theta[jo].sin_cos();
            let mut acc = vec![[0.0f64; 3]; w];
            for (js, ts) in rows.theta.iter().enumerate() {
                let (ss, cs) = ts.sin_cos();
                let (a, b) = (co * cs, so * ss);
                let Some((lo, hi)) = rows.window(a, b, 0.0, 0.0) else { continue };
                let p = &prefix[js];
                for (io, out) in acc.iter_mut().enumerate() {
                    let (i0, i1) = ((w as i64 + io as i64 + lo) as usize, (w as i64 + io as i64 + hi + 1) as usize);
                    let (spo, cpo) = phi(io as i64).sin_cos();
                    for c in 0..3 {
                        let (s0, sc, ss) =
                            (p[i1][0][c] - p[i0][0][c], p[i1][1][c] - p[i0][1][c], p[i1][2][c] - p[i0][2][c]);
                        out[c] += a * s0 + b * (cpo * sc + spo * ss);
                    }
                }
            }
            acc.into_iter().map(|s| s.map(|x| x as f32))
        })
        .collect();
    EnvironmentMap { width: w as u32, height: h as u32, texels, source: String::new(), clamped_texels: 0 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    /// A 256 × 128 map of random radiance with a bright 6 × 4 texel patch.
    fn map() -> EnvironmentMap {
        let mut m = super::super::random_map(256, 128, 11);
        for j in 40..44 {
            for i in 80..86 {
                m.texels[j * 256 + i] = [400.0, 300.0, 200.0];
            }
        }
        m
    }

    fn dirs_of(m: &EnvironmentMap) -> Vec<(DVec3, f64, [f64; 3])> {
        (0..m.height)
            .flat_map(|j| (0..m.width).map(move |i| (i, j)))
            .map(|(i, j)| (m.texel_direction(i, j).as_dvec3(), m.texel_solid_angle(j), m.texel(i, j).map(|x| x as f64)))
            .collect()
    }

    /// The irradiance grid read at random normals against the direct sum
    /// over every texel of the full map: within 1 % of the mean irradiance.
    #[test]
    fn irradiance_matches_the_direct_sum() {
        let m = map();
        let grid = irradiance(&m);
        let texels = dirs_of(&m);
        let mut u = crate::random::uniforms(3);
        let (mut worst, mut mean) = (0.0f64, 0.0f64);
        let n_probe = 200;
        for _ in 0..n_probe {
            let (z, ph) = (2.0 * u() - 1.0, TAU * u());
            let r = (1.0 - z * z).sqrt();
            let n = DVec3::new(r * ph.cos(), z, r * ph.sin());
            let mut e = [0.0; 3];
            for (d, o, v) in &texels {
                let c = n.dot(*d).max(0.0);
                for k in 0..3 {
                    e[k] += v[k] * o * c;
                }
            }
            let got = grid.lookup_map(n.as_vec3());
            for k in 0..3 {
                worst = worst.max((got[k] as f64 - e[k]).abs());
                mean += e[k] / (3 * n_probe) as f64;
            }
        }
        println!("irradiance: worst {:.3e} of the mean {mean:.3}", worst / mean);
        assert!(worst <= 1e-2 * mean, "worst {worst} against a mean irradiance {mean}");
    }

    /// A constant map comes back exactly from every level; read at a
    /// level's own λ between its texels, a level is within 3 % of the
    /// exact mean on the full map (the downsampling to σ/2.5 texels and the
    /// bilinear read), relative to that mean plus the map's mean radiance,
    /// on a map of white noise with a patch 500 × brighter: the worst case
    /// for both. (Between levels the mean is a convex combination of the
    /// two levels' and errs by at most their difference.)
    #[test]
    fn levels_match_the_sg_weighted_means() {
        let flat = EnvironmentMap { texels: vec![[0.7, 0.2, 1.5]; 256 * 128], ..map() };
        for l in levels(&flat) {
            for t in &l.map.texels {
                assert!((t[0] - 0.7).abs() < 1e-5 && (t[2] - 1.5).abs() < 1e-5, "λ {}: {t:?}", l.lambda);
            }
        }
        let m = map();
        let ladder = levels(&m);
        let texels = dirs_of(&m);
        let mean_radiance: f64 =
            texels.iter().map(|(_, o, v)| o * (v[0] + v[1] + v[2]) / 3.0).sum::<f64>() / (4.0 * PI);
        let mut u = crate::random::uniforms(5);
        let mut worst = 0.0f64;
        for level in &ladder[..ladder.len() - 1] {
            let lambda = level.lambda as f64;
            let mut at_level = 0.0f64;
            for _ in 0..60 {
                let (z, ph) = (2.0 * u() - 1.0, TAU * u());
                let r = (1.0 - z * z).sqrt();
                let p = DVec3::new(r * ph.cos(), z, r * ph.sin());
                let (mut num, mut den) = ([0.0; 3], 0.0);
                for (d, o, v) in &texels {
                    let k = (-0.5 * lambda * (*d - p).length_squared()).exp() * o;
                    den += k;
                    for c in 0..3 {
                        num[c] += k * v[c];
                    }
                }
                let got = level.map.lookup_map(p.as_vec3());
                for c in 0..3 {
                    let exact = num[c] / den;
                    at_level = at_level.max((got[c] as f64 - exact).abs() / (mean_radiance + exact.abs()));
                }
            }
            println!("λ {lambda:.2}: worst {at_level:.3e}");
            worst = worst.max(at_level);
        }
        println!("SG means at the levels' λ: worst {worst:.3e} of the local mean plus the map's");
        assert!(worst <= 0.03, "worst {worst}");
    }
}
