//! Bright small sources: measured, not fitted, so that their energy is
//! right by construction and their sharpness can exceed what any texel
//! grid resolves.

use crate::sg::{LAMBDA_MAX, sphere_integral};
use avis_pipeline::artifact::{EnvironmentMap, SgLobe};
use glam::DVec3;

pub use avis_pipeline::artifact::image::luminance;

/// A source must hold this share of the map's energy to get its own lobe.
pub const MIN_ENERGY_SHARE: f64 = 0.02;
/// ... and peak at this many times the map's median luminance.
pub const MIN_PEAK_OVER_MEDIAN: f64 = 50.0;
/// A ring this far down from the peak (above the background) is in the
/// source's tail: from there a rising profile is the surroundings, not the
/// source once it rises to [`RISE`] × the lowest ring.
pub const TAIL: f64 = 0.05;
/// See [`TAIL`].
pub const RISE: f64 = 1.5;
/// Largest window radius around a source (radians, 10°).
pub const MAX_WINDOW: f64 = 0.1745;

struct Texel {
    index: usize,
    dir: DVec3,
    omega: f64,
}

/// Finds up to `max_sources` bright small sources; returns their lobes and
/// the map with each source's window filled with its local background.
pub fn extract(map: &EnvironmentMap, max_sources: usize) -> (Vec<SgLobe>, EnvironmentMap) {
    let mut residual = map.clone();
    let (w, h) = (map.width as usize, map.height as usize);
    let omega: Vec<f64> = (0..h as u32).map(|j| map.texel_solid_angle(j)).collect();
    let lum: Vec<f64> = map.texels.iter().map(|&t| luminance(t)).collect();
    let total: f64 = (0..w * h).map(|k| lum[k] * omega[k / w]).sum();
    let mut sorted = lum.clone();
    let mid = sorted.len() / 2;
    let median = *sorted.select_nth_unstable_by(mid, f64::total_cmp).1;
    let texel_angle = std::f64::consts::PI / (h - 1) as f64;
    let mut lobes = Vec::new();
    for _ in 0..max_sources {
        let cur: Vec<f64> = residual.texels.iter().map(|&t| luminance(t)).collect();
        let (peak_idx, &peak) =
            cur.iter().enumerate().fold((0, &f64::NEG_INFINITY), |b, x| if *x.1 > *b.1 { x } else { b });
        if peak.is_nan() || peak <= MIN_PEAK_OVER_MEDIAN * median.max(1e-12) || total <= 0.0 {
            tracing::debug!(peak, median, "no bright source: the peak is under the threshold");
            break;
        }
        let dir_of = |k: usize| {
            let d = map.texel_direction((k % w) as u32, (k / w) as u32);
            DVec3::new(d.x as f64, d.y as f64, d.z as f64)
        };
        let center = dir_of(peak_idx);
        let near: Vec<Texel> = texels_within(map, center, 1.5 * MAX_WINDOW, &omega);
        let angle = |t: &Texel| crate::sg::angle(t.dir, center);
        // Local background: median of the ring between 1 and 1.5 × the largest window.
        let far: Vec<f64> = near.iter().filter(|t| angle(t) > MAX_WINDOW).map(|t| cur[t.index]).collect();
        let bg_guess = median_of(far).unwrap_or(median);
        // Grow the window annulus by annulus until the mean falls to 1e-3 of
        // the peak above background, or until, in the source's tail (under
        // TAIL of the peak), a ring rises to RISE × the lowest so far
        // (above background): a sun in a lit sky (sunrise: 1 083 in one
        // texel, 4.2 at 1.4°, 7.7 at 3.5° where the clouds glow) ends at the
        // lowest ring of its own fall-off, and the glow around it is left to
        // the smooth fit. A ring's noise (studio's light: 52 then 55 on its
        // way down to 3) is not a rise.
        let mut radius = 2.0 * texel_angle;
        let mut lowest = (f64::INFINITY, radius);
        while radius < MAX_WINDOW {
            let ring: Vec<f64> =
                near.iter().filter(|t| (angle(t) - radius).abs() < 0.5 * texel_angle).map(|t| cur[t.index]).collect();
            let mean = if ring.is_empty() { 0.0 } else { ring.iter().sum::<f64>() / ring.len() as f64 } - bg_guess;
            if mean < 1e-3 * (peak - bg_guess) {
                break;
            }
            if lowest.0 < TAIL * (peak - bg_guess) && mean > RISE * lowest.0 {
                radius = lowest.1;
                break;
            }
            if mean < lowest.0 {
                lowest = (mean, radius);
            }
            radius += texel_angle;
        }
        if radius >= MAX_WINDOW {
            // Still bright 10° out: a bright region (a sky around the sun), not a small source.
            tracing::debug!(peak, bg_guess, "no bright source: still bright 10° out");
            break;
        }
        let window: Vec<&Texel> = near.iter().filter(|t| angle(t) <= radius + texel_angle).collect();
        let ring: Vec<&Texel> =
            near.iter().filter(|t| (radius + texel_angle..radius + 3.0 * texel_angle).contains(&angle(t))).collect();
        let bg: [f64; 3] = std::array::from_fn(|c| {
            median_of(ring.iter().map(|t| residual.texels[t.index][c] as f64).collect()).unwrap_or(0.0)
        });
        let mut power = [0.0f64; 3];
        let mut centroid = DVec3::ZERO;
        let mut weight = 0.0;
        for t in &window {
            let v = residual.texels[t.index];
            let s: [f64; 3] = std::array::from_fn(|c| (v[c] as f64 - bg[c]).max(0.0));
            for c in 0..3 {
                power[c] += s[c] * t.omega;
            }
            let wl = luminance(s.map(|x| x as f32)) * t.omega;
            centroid += t.dir * wl;
            weight += wl;
        }
        let share = luminance(power.map(|x| x as f32)) / total;
        let solid: f64 = window.iter().map(|t| t.omega).sum();
        if weight <= 0.0 || share < MIN_ENERGY_SHARE || solid > 0.05 * 4.0 * std::f64::consts::PI {
            tracing::debug!(share, solid, radius_deg = radius.to_degrees(), "no bright source: too faint or too wide");
            break;
        }
        let axis = centroid.normalize();
        // Second moment: E[1 − p·ω] = 1/λ for a sharp SG. Texel quantisation adds
        // (hθ² + hφ²)/24 (Sheppard's correction, both tangent directions).
        let mut m = 0.0;
        for t in &window {
            let v = residual.texels[t.index];
            let s: [f32; 3] = std::array::from_fn(|c| (v[c] as f64 - bg[c]).max(0.0) as f32);
            m += luminance(s) * t.omega * 0.5 * (t.dir - axis).length_squared();
        }
        m /= weight;
        let sin_theta = (1.0 - axis.y * axis.y).max(0.0).sqrt();
        let h_phi = std::f64::consts::TAU / w as f64 * sin_theta;
        let m = m - (texel_angle * texel_angle + h_phi * h_phi) / 24.0;
        let lambda = if m > 1.0 / LAMBDA_MAX { 1.0 / m } else { LAMBDA_MAX };
        let integral = sphere_integral(lambda);
        lobes.push(SgLobe {
            axis: glam::Vec3::new(axis.x as f32, axis.y as f32, axis.z as f32),
            sharpness: lambda as f32,
            amplitude: power.map(|p| (p / integral) as f32),
        });
        tracing::debug!(share, lambda, radius_deg = radius.to_degrees(), "bright source");
        for t in &window {
            residual.texels[t.index] = bg.map(|b| b as f32);
        }
    }
    (lobes, residual)
}

fn median_of(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mid = v.len() / 2;
    Some(*v.select_nth_unstable_by(mid, f64::total_cmp).1)
}

fn texels_within(map: &EnvironmentMap, center: DVec3, radius: f64, omega: &[f64]) -> Vec<Texel> {
    let (w, h) = (map.width as usize, map.height as usize);
    let theta_c = center.x.hypot(center.z).atan2(center.y);
    let mut out = Vec::new();
    for j in 0..h {
        let theta = std::f64::consts::PI * j as f64 / (h - 1) as f64;
        if (theta - theta_c).abs() > radius {
            continue;
        }
        for i in 0..w {
            let d = map.texel_direction(i as u32, j as u32);
            let dir = DVec3::new(d.x as f64, d.y as f64, d.z as f64);
            if crate::sg::angle(dir, center) <= radius {
                out.push(Texel { index: j * w + i, dir, omega: omega[j] });
            }
        }
    }
    out
}
