//! A polynomial `atan2` for the SSDF lookups of the interpolation stage.
//!
//! Every corner of a shading point's cells reads up to four samples' maps,
//! and each read turns a world direction into (φ, θ) of that sample's frame
//! with two `atan2`: libm's took 40 % of the stage (default scene, 512 × 384).
//! Here the octant is reduced to a ratio a ∈ [0, 1] and atan(a) is
//! a · P(a²), P of degree 7 from a Chebyshev fit of atan(√t)/√t on [0, 1]
//! (coefficients rounded to f32). The error is below [`ATAN2_MAX_ERROR`]
//! radians, a thousandth of a texel of the finest map (2π/256), which a
//! test checks against f64. Crates of approximations (micromath) stop at
//! ~1e-3 rad, the width of a penumbra at the maps' resolution.

use glam::Vec4;
use std::f32::consts::{FRAC_PI_2, PI};

/// Bound on |[`atan2`] − atan2| in radians (measured 3.3e-7 with the f32
/// rounding of the evaluation; the fit alone is 7e-8).
pub const ATAN2_MAX_ERROR: f32 = 4e-7;

/// P(t) from the highest power down: atan(a) ≈ a · P(a²) on [0, 1].
const P: [f32; 8] =
    [-0.004_559_792, 0.023_780_52, -0.058_829_755, 0.098_688_65, -0.140_032_9, 0.199_669_61, -0.333_318_1, 0.999_999_9];

/// atan2(y, x) in (−π, π], with atan2(±0, ±0) = 0 (libm gives ±0 or ±π there).
#[inline]
pub fn atan2(y: f32, x: f32) -> f32 {
    let (ax, ay) = (x.abs(), y.abs());
    let (lo, hi) = if ax < ay { (ax, ay) } else { (ay, ax) };
    if hi == 0.0 {
        return 0.0;
    }
    let a = lo / hi;
    let t = a * a;
    let mut p = P[0];
    for &c in &P[1..] {
        p = p * t + c;
    }
    let mut r = a * p;
    if ay > ax {
        r = FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = PI - r;
    }
    if y < 0.0 { -r } else { r }
}

/// [`atan2`] of four lanes at once (SSE on x86-64), the same operations in
/// the same order per lane, so each lane's bits equal the scalar's: the
/// interpolation reads up to four samples' maps in one direction.
#[inline]
pub fn atan2_4(y: Vec4, x: Vec4) -> Vec4 {
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ax.cmplt(ay);
    let lo = Vec4::select(swap, ax, ay);
    let hi = Vec4::select(swap, ay, ax);
    let a = lo / hi;
    let t = a * a;
    let mut p = Vec4::splat(P[0]);
    for &c in &P[1..] {
        p = p * t + Vec4::splat(c);
    }
    let mut r = a * p;
    r = Vec4::select(ay.cmpgt(ax), Vec4::splat(FRAC_PI_2) - r, r);
    r = Vec4::select(x.cmplt(Vec4::ZERO), Vec4::splat(PI) - r, r);
    r = Vec4::select(y.cmplt(Vec4::ZERO), -r, r);
    Vec4::select(hi.cmpeq(Vec4::ZERO), Vec4::ZERO, r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn four_lanes_give_the_scalar_bits() {
        let mut s = 7u64;
        let mut next = || {
            s = crate::random::splitmix64(s);
            // Mixed magnitudes and signs, zeros included.
            let u = (s >> 40) as f32 / (1u64 << 24) as f32;
            match s % 7 {
                0 => 0.0,
                1 => -0.0,
                _ => (u - 0.5) * 10f32.powi((s % 13) as i32 - 6),
            }
        };
        for _ in 0..50_000 {
            let (y, x) = (Vec4::new(next(), next(), next(), next()), Vec4::new(next(), next(), next(), next()));
            let got = atan2_4(y, x).to_array();
            for k in 0..4 {
                assert_eq!(got[k].to_bits(), atan2(y[k], x[k]).to_bits(), "atan2({}, {})", y[k], x[k]);
            }
        }
    }

    #[test]
    fn atan2_is_within_its_bound_everywhere() {
        let mut worst = 0.0f64;
        let n = 200_000;
        for k in 0..n {
            // Every direction of the circle, and radii from 1e-30 to 1e30.
            let phi = -std::f64::consts::PI + std::f64::consts::TAU * (k as f64 + 0.37) / n as f64;
            let r = 10f64.powi((k % 61) - 30);
            let (y, x) = ((r * phi.sin()) as f32, (r * phi.cos()) as f32);
            let want = (y as f64).atan2(x as f64);
            let got = atan2(y, x) as f64;
            // ±π are the same angle.
            let d = (got - want).abs();
            worst = worst.max(d.min((d - std::f64::consts::TAU).abs()));
        }
        println!("atan2: worst {worst:.2e} rad (bound {ATAN2_MAX_ERROR:.1e})");
        assert!(worst < ATAN2_MAX_ERROR as f64, "worst {worst}");
        // The axes and the diagonals exactly where f32 allows.
        assert_eq!(atan2(0.0, 1.0), 0.0);
        assert_eq!(atan2(0.0, 0.0), 0.0);
        assert!((atan2(1.0, 0.0) - FRAC_PI_2).abs() < 1e-7);
        assert!((atan2(0.0, -1.0) - PI).abs() < 1e-7);
        assert!((atan2(-1.0, -1.0) + 0.75 * PI).abs() < 3e-7);
    }
}
