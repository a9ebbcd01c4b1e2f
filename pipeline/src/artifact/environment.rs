//! `EnvironmentMap`: an equirectangular radiance map with the Mitsuba 3 mapping.
//!
//! The mapping (ARCHITECTURE §2) is pinned by `fixtures/conventions/env_one_texel*`:
//! `d(u, v) = (sin 2πu · sin πv, cos πv, −cos 2πu · sin πv)`, texel (i, j) at
//! `u = (i + ½)/W`, `v = j/(H − 1)` (rows 0 and H−1 on the poles), bilinear
//! lookup periodic in u with rows clamped.

use glam::Vec3;
use serde::{Deserialize, Serialize};
use std::f32::consts::{PI, TAU};

/// Raw map texels as loaded (negative / non-finite texels already clamped to 0).
///
/// The map is stored unrotated and unscaled: [`EnvTransform`] carries
/// `scale` and `rotate_y_deg`, so that a rotating map reuses the same SG fit
/// (the planner rotates the lobes instead).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvironmentMap {
    /// Width W in texels (= 2·H).
    pub width: u32,
    /// Height H in texels.
    pub height: u32,
    /// `W * H` linear RGB texels, row 0 at v = 0 (the +Y pole; packed in
    /// binary formats: [`super::packed::floats`]).
    #[serde(with = "super::packed::floats")]
    pub texels: Vec<[f32; 3]>,
    /// Where the map came from (file name), for messages.
    pub source: String,
    /// How many texels were negative, NaN or infinite and clamped to 0.
    pub clamped_texels: u64,
}

/// How the map is placed in the world: `L(d) = scale · L0(R_y(t)⁻¹ d)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvTransform {
    /// Radiance multiplier.
    pub scale: f32,
    /// Right-handed rotation about +Y in degrees (+Z turns toward +X).
    pub rotate_y_deg: f32,
}

impl Default for EnvTransform {
    fn default() -> Self {
        EnvTransform { scale: 1.0, rotate_y_deg: 0.0 }
    }
}

impl EnvTransform {
    /// Map-space direction of a world direction: `R⁻¹ d`.
    pub fn world_to_map(&self, d: Vec3) -> Vec3 {
        let (s, c) = self.rotate_y_deg.to_radians().sin_cos();
        // R = [[c, 0, s], [0, 1, 0], [−s, 0, c]]; R⁻¹ = Rᵀ.
        Vec3::new(c * d.x - s * d.z, d.y, s * d.x + c * d.z)
    }

    /// World direction of a map-space direction: `R d`.
    pub fn map_to_world(&self, d: Vec3) -> Vec3 {
        let (s, c) = self.rotate_y_deg.to_radians().sin_cos();
        Vec3::new(c * d.x + s * d.z, d.y, -s * d.x + c * d.z)
    }
}

/// Direction of map coordinates (u, v) ∈ [0, 1]².
pub fn direction_of_uv(u: f32, v: f32) -> Vec3 {
    let (sp, cp) = (TAU * u).sin_cos();
    let (st, ct) = (PI * v).sin_cos();
    Vec3::new(sp * st, ct, -cp * st)
}

/// Map coordinates of a unit direction: `u = atan2(d.x, −d.z)/2π mod 1`,
/// `v = θ/π` with θ taken by `atan2` (stable at the poles, unlike `acos`).
pub fn uv_of_direction(d: Vec3) -> (f32, f32) {
    let mut u = d.x.atan2(-d.z) / TAU;
    if u < 0.0 {
        u += 1.0;
    }
    if u >= 1.0 {
        u -= 1.0;
    }
    let theta = (d.x * d.x + d.z * d.z).sqrt().atan2(d.y);
    (u, theta / PI)
}

impl EnvironmentMap {
    /// The texel at column `i`, row `j`.
    pub fn texel(&self, i: u32, j: u32) -> [f32; 3] {
        self.texels[(j * self.width + i) as usize]
    }

    /// Direction of the centre of texel (i, j).
    pub fn texel_direction(&self, i: u32, j: u32) -> Vec3 {
        direction_of_uv((i as f32 + 0.5) / self.width as f32, j as f32 / (self.height - 1) as f32)
    }

    /// Solid angle of texel row `j`'s cell: the band between θ_{j−½} and
    /// θ_{j+½} (clamped to [0, π]) divided into W texels. Sums to 4π.
    pub fn texel_solid_angle(&self, j: u32) -> f64 {
        let dv = std::f64::consts::PI / (self.height - 1) as f64;
        let t0 = ((j as f64 - 0.5) * dv).max(0.0);
        let t1 = ((j as f64 + 0.5) * dv).min(std::f64::consts::PI);
        (t0.cos() - t1.cos()) * std::f64::consts::TAU / self.width as f64
    }

    /// Bilinear lookup in map space (no rotation, no scale).
    pub fn lookup_map(&self, d: Vec3) -> [f32; 3] {
        let (u, v) = uv_of_direction(d);
        self.lookup_uv(u, v)
    }

    /// Bilinear lookup at map coordinates: periodic in u, rows clamped.
    pub fn lookup_uv(&self, u: f32, v: f32) -> [f32; 3] {
        let (w, h) = (self.width as i64, self.height as i64);
        let x = u * w as f32 - 0.5;
        let y = (v * (h - 1) as f32).clamp(0.0, (h - 1) as f32);
        let x0 = x.floor();
        let fx = x - x0;
        let i0 = (x0 as i64).rem_euclid(w);
        let i1 = (i0 + 1) % w;
        let y0 = y.floor().min((h - 1) as f32);
        let fy = y - y0;
        let j0 = y0 as i64;
        let j1 = (j0 + 1).min(h - 1);
        let t = |i: i64, j: i64| self.texels[(j * w + i) as usize];
        let (a, b, c, e) = (t(i0, j0), t(i1, j0), t(i0, j1), t(i1, j1));
        std::array::from_fn(|k| {
            let top = a[k] + (b[k] - a[k]) * fx;
            let bottom = c[k] + (e[k] - c[k]) * fx;
            top + (bottom - top) * fy
        })
    }

    /// World radiance with the map's placement: `scale · L0(R⁻¹ d)`.
    pub fn lookup(&self, transform: &EnvTransform, d: Vec3) -> [f32; 3] {
        self.lookup_map(transform.world_to_map(d)).map(|c| c * transform.scale)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_texel_direction_matches_readme() {
        // fixtures/conventions/README.md: texel (40, 10) of a 64 × 32 map.
        let map = EnvironmentMap {
            width: 64,
            height: 32,
            texels: vec![[0.0; 3]; 64 * 32],
            source: String::new(),
            clamped_texels: 0,
        };
        let d = map.texel_direction(40, 10);
        assert!((d - Vec3::new(-0.628804, 0.528964, 0.569915)).length() < 1e-5, "{d}");
        let rotated = EnvTransform { scale: 1.0, rotate_y_deg: 90.0 }.map_to_world(d);
        assert!((rotated - Vec3::new(0.569915, 0.528964, 0.628804)).length() < 1e-5, "{rotated}");
    }

    #[test]
    fn uv_round_trip_and_poles() {
        for (u, v) in [(0.1, 0.2), (0.75, 0.5), (0.999, 0.9), (0.5, 0.01)] {
            let (u2, v2) = uv_of_direction(direction_of_uv(u, v));
            assert!((u - u2).abs() < 1e-5 && (v - v2).abs() < 1e-5);
        }
        assert_eq!(uv_of_direction(Vec3::Y).1, 0.0);
        assert!((uv_of_direction(-Vec3::Y).1 - 1.0).abs() < 1e-7);
    }

    #[test]
    fn solid_angles_sum_to_four_pi() {
        let map = EnvironmentMap {
            width: 16,
            height: 8,
            texels: vec![[1.0; 3]; 128],
            source: String::new(),
            clamped_texels: 0,
        };
        let total: f64 = (0..8).map(|j| map.texel_solid_angle(j) * 16.0).sum();
        assert!((total - 4.0 * std::f64::consts::PI).abs() < 1e-12);
    }
}
