//! sin and cos of the shading quadrature's node angles (and of the sharp
//! lookups' axes), without libm.
//!
//! Shading's wide-lobe quadrature builds every node's direction from the
//! sines and cosines of its φ and θ: some 7.8 M `sin_cos` calls on the
//! default scene at 512 × 384, each about 100 instructions in glibc (which
//! is correctly rounded over all of f64, huge arguments included): 9 % of
//! the stage's instructions. The angles here are a hemisphere's (|x| of a
//! few π at most), and the quadrature they feed errs by 1e-3 of a lobe, so
//! a short form does: x = kπ/2 + r with |r| ≤ π/4 (π/2 in two parts, so r
//! keeps its bits for |x| up to 2¹⁹), then the Taylor series of sin r to
//! r¹³ and of cos r to r¹⁴ (their remainders are under 2e-14 and 1e-15 on
//! |r| ≤ π/4), and k's quadrant. [`SIN_COS_MAX_ERROR`] bounds the result
//! and a test checks it against libm.

use std::f64::consts::FRAC_2_PI;

/// Bound on |[`sin_cos`] − libm| for |x| ≤ 64 (measured 1.1e-15 with the
/// rounding of the evaluation; the series' remainders are 2e-14 at worst).
pub const SIN_COS_MAX_ERROR: f64 = 3e-14;

/// π/2 = `PI_2_HI` + `PI_2_LO`: the high part has 33 significant bits, so
/// k · `PI_2_HI` is exact for k < 2²⁰.
const PI_2_HI: f64 = 1.570_796_326_734_125_6;
const PI_2_LO: f64 = 6.077_100_506_506_192e-11;

/// (sin x, cos x) for |x| ≤ 2¹⁹ (past that the reduction loses bits).
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    // k = round(x · 2/π), by truncation of x · 2/π ± ½ (no rounding
    // instruction on baseline x86-64, and `round` is a libm call there).
    let t = x * FRAC_2_PI;
    let k = (if t >= 0.0 { t + 0.5 } else { t - 0.5 }) as i64;
    let kf = k as f64;
    let r = (x - kf * PI_2_HI) - kf * PI_2_LO;
    let r2 = r * r;
    // sin r = r − r³/3! + … + r¹³/13!, cos r = 1 − r²/2! + … + r¹⁴/14!.
    let s = r + r
        * r2
        * (-1.0 / 6.0
            + r2 * (1.0 / 120.0
                + r2 * (-1.0 / 5040.0
                    + r2 * (1.0 / 362_880.0 + r2 * (-1.0 / 39_916_800.0 + r2 * (1.0 / 6_227_020_800.0))))));
    let c = 1.0
        + r2 * (-0.5
            + r2 * (1.0 / 24.0
                + r2 * (-1.0 / 720.0
                    + r2 * (1.0 / 40_320.0
                        + r2 * (-1.0 / 3_628_800.0 + r2 * (1.0 / 479_001_600.0 + r2 * (-1.0 / 87_178_291_200.0)))))));
    match k & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against libm over the angles shading meets (and past them), dense
    /// near the quadrant boundaries where the reduction switches.
    #[test]
    fn sin_cos_matches_libm() {
        let mut u = crate::random::uniforms(17);
        let mut worst = 0.0f64;
        for k in 0..400_000 {
            let x = if k % 2 == 0 {
                (u() * 2.0 - 1.0) * 64.0
            } else {
                // Within 1e-9 of a multiple of π/4.
                ((u() * 160.0) as i64 - 80) as f64 * std::f64::consts::FRAC_PI_4 + (u() - 0.5) * 2e-9
            };
            let (s, c) = sin_cos(x);
            let (ws, wc) = x.sin_cos();
            worst = worst.max((s - ws).abs()).max((c - wc).abs());
        }
        for x in [0.0, -0.0, std::f64::consts::FRAC_PI_2, std::f64::consts::PI, std::f64::consts::TAU, 1e-300] {
            let (s, c) = sin_cos(x);
            worst = worst.max((s - x.sin()).abs()).max((c - x.cos()).abs());
        }
        println!("sin_cos: worst |error| {worst:.2e} (bound {SIN_COS_MAX_ERROR:.0e})");
        assert!(worst < SIN_COS_MAX_ERROR, "{worst}");
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
    }
}
