//! Importance sampling of the environment map in proportion to its
//! bilinear radiance.
//!
//! Cells lie between texel centres: cell (i, j) spans u from (i + ½)/W to
//! (i + 1½)/W (wrapping) and v from j/(H − 1) to (j + 1)/(H − 1), so the
//! radiance inside a cell is exactly the bilinear blend of its four corner
//! texels. A cell is picked in proportion to its mean corner luminance times
//! sin θ at its centre (marginal CDF over rows, conditional per row); inside
//! it, (s, t) is drawn from the bilinear density itself (a linear marginal
//! in t, then a linear conditional in s, each inverted in closed form). A
//! one-texel map is then sampled with almost no variance. A floor of 1 %
//! of the mean keeps every direction samplable. Density in solid angle:
//! p_uv / (2π² sin θ).

use avis_pipeline::artifact::image::luminance as lum;
use avis_pipeline::artifact::{EnvTransform, EnvironmentMap, direction_of_uv, uv_of_direction};
use glam::DVec3;
use std::f64::consts::PI;

/// The sampler.
pub struct EnvSampler {
    w: usize,
    h: usize,
    corners: Vec<[f64; 4]>,
    floor: f64,
    row_cdf: Vec<f64>,
    col_cdf: Vec<f64>,
    weights: Vec<f64>,
    total: f64,
    transform: EnvTransform,
}

fn search(cdf: &[f64], x: f64) -> usize {
    cdf.partition_point(|&c| c <= x).min(cdf.len() - 1)
}

/// Inverts the CDF of the density ∝ a(1 − x) + b x on [0, 1].
fn linear_inverse(a: f64, b: f64, xi: f64) -> f64 {
    if (a - b).abs() < 1e-9 * (a + b) {
        return xi;
    }
    ((a - (a * a + (b * b - a * a) * xi).max(0.0).sqrt()) / (a - b)).clamp(0.0, 1.0)
}

impl EnvSampler {
    /// Builds the sampler of `map` placed by `transform`.
    pub fn new(map: &EnvironmentMap, transform: EnvTransform) -> Self {
        let (w, h) = (map.width as usize, map.height as usize);
        let rows = h - 1;
        let mut corners = Vec::with_capacity(w * rows);
        let mut mean = 0.0f64;
        for j in 0..rows {
            for i in 0..w {
                let t = |ii: usize, jj: usize| lum(map.texels[jj * w + ii % w]);
                let c = [t(i, j), t(i + 1, j), t(i, j + 1), t(i + 1, j + 1)];
                mean += 0.25 * (c[0] + c[1] + c[2] + c[3]);
                corners.push(c);
            }
        }
        mean /= (w * rows) as f64;
        // The floor takes about 1 % of the sampling mass whatever the map's
        // dynamic range. (Relative to the peak, a sun of 6·10⁴ against a sky
        // of 1 made the floor 90 % of the mass: park.hdr's sun, 64 % of the
        // energy, got 6 % of the samples, and a diffuse floor 3.4× the noise.)
        let floor = if mean > 0.0 { 0.01 * mean } else { 1.0 };
        let mut weights = Vec::with_capacity(w * rows);
        for j in 0..rows {
            let sin = (PI * (j as f64 + 0.5) / rows as f64).sin();
            for i in 0..w {
                let c = corners[j * w + i];
                weights.push((0.25 * (c[0] + c[1] + c[2] + c[3]) + floor) * sin);
            }
        }
        let mut row_cdf = Vec::with_capacity(rows);
        let mut col_cdf = Vec::with_capacity(w * rows);
        let mut acc = 0.0;
        for j in 0..rows {
            let mut r = 0.0;
            for i in 0..w {
                r += weights[j * w + i];
                col_cdf.push(r);
            }
            for i in 0..w {
                col_cdf[j * w + i] /= r;
            }
            acc += r;
            row_cdf.push(acc);
        }
        for c in &mut row_cdf {
            *c /= acc;
        }
        EnvSampler { w, h, corners, floor, row_cdf, col_cdf, weights, total: acc, transform }
    }

    /// Density in (u, v) at cell (i, j), local (s, t).
    fn pdf_uv(&self, i: usize, j: usize, s: f64, t: f64) -> f64 {
        let c = self.corners[j * self.w + i];
        let b = (1.0 - s) * (1.0 - t) * c[0] + s * (1.0 - t) * c[1] + (1.0 - s) * t * c[2] + s * t * c[3] + self.floor;
        let mean = 0.25 * (c[0] + c[1] + c[2] + c[3]) + self.floor;
        let p_cell = self.weights[j * self.w + i] / self.total;
        p_cell * (b / mean) * (self.w * (self.h - 1)) as f64
    }

    fn world(&self, u: f64, v: f64) -> DVec3 {
        let d = self.transform.map_to_world(direction_of_uv(u as f32, v as f32));
        DVec3::new(d.x as f64, d.y as f64, d.z as f64).normalize()
    }

    /// A world direction and its solid-angle density, from four uniform numbers.
    pub fn sample(&self, r: [f64; 4]) -> (DVec3, f64) {
        let j = search(&self.row_cdf, r[0]);
        let i = search(&self.col_cdf[j * self.w..(j + 1) * self.w], r[1]);
        let c = self.corners[j * self.w + i];
        let f = self.floor;
        let t = linear_inverse(0.5 * (c[0] + c[1]) + f, 0.5 * (c[2] + c[3]) + f, r[2]);
        let s = linear_inverse(c[0] * (1.0 - t) + c[2] * t + f, c[1] * (1.0 - t) + c[3] * t + f, r[3]);
        let u = ((i as f64 + 0.5 + s) / self.w as f64).rem_euclid(1.0);
        let v = (j as f64 + t) / (self.h - 1) as f64;
        let sin = (PI * v).sin().max(1e-12);
        (self.world(u, v), self.pdf_uv(i, j, s, t) / (2.0 * PI * PI * sin))
    }

    /// The solid-angle density of sampling world direction `d`.
    pub fn pdf(&self, d: DVec3) -> f64 {
        let m = self.transform.world_to_map(glam::Vec3::new(d.x as f32, d.y as f32, d.z as f32));
        let (u, v) = uv_of_direction(m);
        let x = (u as f64 * self.w as f64 - 0.5).rem_euclid(self.w as f64);
        let i = (x.floor() as usize).min(self.w - 1);
        let y = (v as f64 * (self.h - 1) as f64).clamp(0.0, (self.h - 1) as f64);
        let j = (y.floor() as usize).min(self.h - 2);
        let sin = (PI * v as f64).sin().max(1e-12);
        self.pdf_uv(i, j, x - i as f64, y - j as f64) / (2.0 * PI * PI * sin)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn density_integrates_to_one() {
        let mut texels = vec![[0.1f32; 3]; 32 * 16];
        texels[5 * 32 + 7] = [500.0; 3];
        let map = EnvironmentMap { width: 32, height: 16, texels, source: String::new(), clamped_texels: 0 };
        let s = EnvSampler::new(&map, EnvTransform { scale: 1.0, rotate_y_deg: 30.0 });
        // ∫ p dω over a fine (u, v) grid.
        let (nu, nv) = (512, 256);
        let mut sum = 0.0;
        for a in 0..nu {
            for b in 0..nv {
                let (u, v) = ((a as f64 + 0.5) / nu as f64, (b as f64 + 0.5) / nv as f64);
                let d = s.world(u, v);
                sum += s.pdf(d) * 2.0 * PI * PI * (PI * v).sin() / (nu * nv) as f64;
            }
        }
        assert!((sum - 1.0).abs() < 1e-2, "{sum}");
        // Sampled densities equal evaluated ones.
        for k in 0..50 {
            let r = [(k as f64 + 0.3) / 50.0, 0.37, 0.61, (k as f64 * 0.618) % 1.0];
            let (d, p) = s.sample(r);
            assert!((s.pdf(d) - p).abs() < 1e-3 * p, "{} vs {p}", s.pdf(d));
        }
    }
}
