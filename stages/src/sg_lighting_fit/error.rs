//! Errors of a lighting fit: raw, cosine-prefiltered, gloss-prefiltered.

use super::fit::downsample;
use crate::sg::{Weight, hemisphere_integral, product, sphere_integral};
use avis_pipeline::artifact::{EnvironmentMap, SgLobe};
use glam::DVec3;
use rayon::prelude::*;

/// Sharpness of the gloss prefilter kernel exp(λg (n·ω − 1)): about 10° wide,
/// a GGX α ≈ 0.25 lobe.
pub const GLOSS_LAMBDA: f64 = 32.0;

/// The three relative L2 errors.
#[derive(Clone, Copy, Debug)]
pub struct FitErrors {
    /// On the full-resolution texels.
    pub raw: f64,
    /// Of the irradiance maps ∫ L max(n·ω, 0) dω, over 32 × 16 normals.
    pub cosine: f64,
    /// Of the maps ∫ L exp(λg (n·ω − 1)) dω, over 32 × 16 directions.
    pub gloss: f64,
}

fn lobe_f64(l: &SgLobe) -> (DVec3, f64, [f64; 3]) {
    (
        DVec3::new(l.axis.x as f64, l.axis.y as f64, l.axis.z as f64).normalize(),
        l.sharpness as f64,
        l.amplitude.map(|m| m as f64),
    )
}

fn rel_l2(pairs: &[([f64; 3], [f64; 3], f64)]) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for (a, b, w) in pairs {
        for c in 0..3 {
            num += w * (a[c] - b[c]).powi(2);
            den += w * b[c] * b[c];
        }
    }
    if den > 0.0 { (num / den).sqrt() } else { 0.0 }
}

/// Evaluates the three errors of `lobes` against `map`.
pub fn fit_errors(map: &EnvironmentMap, lobes: &[SgLobe]) -> FitErrors {
    crate::sg::hemisphere::warm_tables();
    let lobes: Vec<_> = lobes.iter().map(lobe_f64).collect();
    let (w, h) = (map.width as usize, map.height as usize);
    // Raw: texel centres of the full map, reduced row by row in order.
    let rows: Vec<(f64, f64)> = (0..h)
        .into_par_iter()
        .map(|j| {
            let om = map.texel_solid_angle(j as u32);
            let (mut num, mut den) = (0.0, 0.0);
            for i in 0..w {
                let d = map.texel_direction(i as u32, j as u32);
                let d = DVec3::new(d.x as f64, d.y as f64, d.z as f64);
                let mut s = [0.0; 3];
                for (p, l, mu) in &lobes {
                    // Below e^−30 of its peak a lobe adds under 1e-13 of its
                    // amplitude: skipped (most of a sharp lobe's sphere).
                    let x = 0.5 * l * (d - *p).length_squared();
                    if x < 30.0 {
                        let e = (-x).exp();
                        for c in 0..3 {
                            s[c] += mu[c] * e;
                        }
                    }
                }
                let t = map.texels[j * w + i];
                for c in 0..3 {
                    num += om * (s[c] - t[c] as f64).powi(2);
                    den += om * (t[c] as f64).powi(2);
                }
            }
            (num, den)
        })
        .collect();
    let (num, den) = rows.iter().fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
    let raw = if den > 0.0 { (num / den).sqrt() } else { 0.0 };

    // The prefiltered maps of the source are summed over its full-resolution
    // texels: at 128 × 64 a sun's energy would sit up to half a texel (1.4°)
    // from where it is, and a 10° gloss kernel changes by ~40 % over that.
    let samples = downsample(map, map.width);
    let probe = EnvironmentMap { width: 32, height: 16, texels: vec![], source: String::new(), clamped_texels: 0 };
    let normals: Vec<(DVec3, f64)> = (0..16u32)
        .flat_map(|j| (0..32u32).map(move |i| (i, j)))
        .map(|(i, j)| {
            let d = probe.texel_direction(i, j);
            (DVec3::new(d.x as f64, d.y as f64, d.z as f64), probe.texel_solid_angle(j))
        })
        .collect();
    // Both prefilters of the map in one pass over its texels, per normal:
    // the clamped cosine is zero behind the normal, and the gloss kernel
    // exp(λg (n·ω − 1)) is below e^−30 of its peak where n·ω < 1 − 30/λg,
    // so those texels are skipped (an absolute error under 1e-13 of the kernel's peak).
    let gloss_cut = 1.0 - 30.0 / GLOSS_LAMBDA;
    type Prefiltered = ([f64; 3], [f64; 3]);
    let maps: Vec<Prefiltered> = normals
        .par_iter()
        .map(|&(n, _)| {
            let (mut cos, mut gloss) = ([0.0; 3], [0.0; 3]);
            for ((d, o), v) in samples.dirs.iter().zip(&samples.omega).zip(&samples.values) {
                let dot = n.dot(*d);
                if dot > 0.0 {
                    for c in 0..3 {
                        cos[c] += v[c] * dot * o;
                    }
                }
                if dot > gloss_cut {
                    let k = (-0.5 * GLOSS_LAMBDA * (n - *d).length_squared()).exp() * o;
                    for c in 0..3 {
                        gloss[c] += v[c] * k;
                    }
                }
            }
            (cos, gloss)
        })
        .collect();
    let sg_cosine = |n: DVec3| {
        let mut s = [0.0; 3];
        for (p, l, mu) in &lobes {
            let hi = hemisphere_integral(*l, n.dot(*p), Weight::Cosine);
            for c in 0..3 {
                s[c] += mu[c] * hi;
            }
        }
        s
    };
    let sg_gloss = |n: DVec3| {
        let mut s = [0.0; 3];
        for (p, l, mu) in &lobes {
            let (_, lm, e) = product(*p, *l, n, GLOSS_LAMBDA);
            let v = e.exp() * sphere_integral(lm);
            for c in 0..3 {
                s[c] += mu[c] * v;
            }
        }
        s
    };
    let pairs =
        |sg: &dyn Fn(DVec3) -> [f64; 3], pick: fn(&Prefiltered) -> [f64; 3]| -> Vec<([f64; 3], [f64; 3], f64)> {
            normals.iter().zip(&maps).map(|(&(n, om), m)| (sg(n), pick(m), om)).collect()
        };
    let cosine = rel_l2(&pairs(&sg_cosine, |m| m.0));
    let gloss = rel_l2(&pairs(&sg_gloss, |m| m.1));
    FitErrors { raw, cosine, gloss }
}
