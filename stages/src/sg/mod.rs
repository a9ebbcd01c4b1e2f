//! Spherical Gaussians: `G(ω; p, λ, μ) = μ · exp(λ (p·ω − 1))` (ARCHITECTURE §1).
//!
//! Everything here works for λ from 1e-4 (almost constant) to 1e5 (a sun a
//! few hundredths of a degree wide), in the stable forms of ARCHITECTURE §8:
//! - evaluation as `μ exp(−½ λ |ω − p|²)`, which equals the definition for
//!   unit vectors without the cancellation in `p·ω − 1` near the axis;
//! - products with the exponent `−λ1 λ2 |p1 − p2|² / (λm + λ1 + λ2)`,
//!   finite even when opposite axes with equal λ give λm = 0;
//! - the sphere integral `2π (1 − e^(−2λ)) / λ` through `expm1`, with a
//!   series for tiny λ.
//!
//! The integrals over a hemisphere, plain and cosine-weighted, have no
//! elementary closed form; [`hemisphere`] reduces them exactly to 1-D
//! integrals (used as the oracle) and tabulates them with a tested bound.

pub mod hemisphere;
mod quadrature;

pub use hemisphere::{
    HEMISPHERE_TABLE_MAX_ERROR, Weight, hemisphere_integral, hemisphere_integral_exact, hemisphere_integral_per_row,
};
pub use quadrature::integrate;

use glam::{DQuat, DVec3};

/// The smallest sharpness the math is specified for.
pub const LAMBDA_MIN: f64 = 1e-4;
/// The largest sharpness the math is specified for (a 0.2°-wide sun).
pub const LAMBDA_MAX: f64 = 1e5;

/// A spherical Gaussian with a scalar amplitude, in f64.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sg {
    /// Unit axis p.
    pub axis: DVec3,
    /// Sharpness λ ≥ 0.
    pub lambda: f64,
    /// Amplitude μ.
    pub mu: f64,
}

impl Sg {
    /// A lobe (the axis is normalised).
    pub fn new(axis: DVec3, lambda: f64, mu: f64) -> Self {
        Sg { axis: axis.normalize(), lambda, mu }
    }

    /// Value at unit direction `w`, stable form `μ exp(−½ λ |ω − p|²)`.
    pub fn eval(&self, w: DVec3) -> f64 {
        self.mu * (-0.5 * self.lambda * (w - self.axis).length_squared()).exp()
    }

    /// Integral over the whole sphere (closed form).
    pub fn integral(&self) -> f64 {
        self.mu * sphere_integral(self.lambda)
    }

    /// The product of two lobes, itself a lobe.
    pub fn product(&self, other: &Sg) -> Sg {
        let (axis, lambda, log_scale) = product(self.axis, self.lambda, other.axis, other.lambda);
        Sg { axis, lambda, mu: self.mu * other.mu * log_scale.exp() }
    }

    /// The lobe rotated by `q`.
    pub fn rotated(&self, q: DQuat) -> Sg {
        Sg { axis: (q * self.axis).normalize(), ..*self }
    }

    /// Integral over the hemisphere about unit `n`, plain or cosine-weighted (tabulated).
    pub fn hemisphere_integral(&self, n: DVec3, weight: Weight) -> f64 {
        self.mu * hemisphere_integral(self.lambda, n.dot(self.axis), weight)
    }
}

/// `∫_S² exp(λ (p·ω − 1)) dω = 2π (1 − e^(−2λ)) / λ`, stable for all λ ≥ 0.
///
/// `−expm1(−2λ)/λ` keeps full precision down to tiny λ; below 1e-8 the
/// two-term series `2 − 2λ` is exact to f64 rounding.
pub fn sphere_integral(lambda: f64) -> f64 {
    // Past λ = 19, e^(−2λ) < 2⁻⁵⁴ and 1 − e^(−2λ) rounds to 1: the same
    // bits without the `expm1` call (every lobe pair the shading meets).
    let ratio = if lambda < 1e-8 {
        2.0 - 2.0 * lambda
    } else if lambda > 19.0 {
        1.0 / lambda
    } else {
        -(-2.0 * lambda).exp_m1() / lambda
    };
    std::f64::consts::TAU * ratio
}

/// Product of two unit-amplitude lobes: `G1 · G2 = exp(s) · G(p, λm)`,
/// returned as `(p, λm, s)` with `s = λm − λ1 − λ2 ≤ 0` in the stable form
/// `−λ1 λ2 |p1 − p2|² / (λm + λ1 + λ2)`. When λm = 0 (opposite axes, equal
/// λ) the axis is arbitrary and `p1` is returned; when all λ are 0, s = 0.
pub fn product(p1: DVec3, l1: f64, p2: DVec3, l2: f64) -> (DVec3, f64, f64) {
    let v = p1 * l1 + p2 * l2;
    let lm = v.length();
    let axis = if lm > 0.0 { v / lm } else { p1 };
    let denom = lm + l1 + l2;
    let s = if denom > 0.0 { -l1 * l2 * (p1 - p2).length_squared() / denom } else { 0.0 };
    (axis, lm, s)
}

/// The sample a table lookup starts from: ⌊t⌋ (truncation, for t ≥ 0)
/// clamped to `lo..=hi`. Through i32: baseline x86-64 has no f64 →
/// unsigned conversion, and `t as usize` costs a dozen instructions more
/// (31 a lookup of the wide-light map, 11 % of it). `hi` must fit an i32.
#[inline]
pub fn table_index(t: f64, lo: usize, hi: usize) -> usize {
    (t as i32).clamp(lo as i32, hi as i32) as usize
}

/// The Catmull–Rom weights of the four samples around fraction `f` ∈ [0, 1]
/// (samples at −1, 0, 1, 2): cubic, interpolating, exact for quadratics.
pub fn catmull_rom_weights(f: f64) -> [f64; 4] {
    let (f2, f3) = (f * f, f * f * f);
    [0.5 * (2.0 * f2 - f - f3), 0.5 * (2.0 - 5.0 * f2 + 3.0 * f3), 0.5 * (f + 4.0 * f2 - 3.0 * f3), 0.5 * (f3 - f2)]
}

/// Angle between unit vectors, `atan2(|a × b|, a·b)` (never `acos`).
pub fn angle(a: DVec3, b: DVec3) -> f64 {
    a.cross(b).length().atan2(a.dot(b))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn product_of_opposite_equal_lobes_is_finite() {
        for l in [1e-4, 1.0, 1e5] {
            let (p, lm, s) = product(DVec3::Z, l, -DVec3::Z, l);
            assert!(p.is_finite() && lm.abs() < 1e-9 * l && s.is_finite());
            // exp(−2λ): the product is constant e^(−λ)·e^(−λ) everywhere.
            assert!((s + 2.0 * l).abs() <= 1e-9 * l, "{s}");
        }
        let (_, lm, s) = product(DVec3::Z, 0.0, DVec3::X, 0.0);
        assert_eq!((lm, s), (0.0, 0.0));
    }

    #[test]
    fn product_matches_pointwise() {
        let a = Sg::new(DVec3::new(0.3, 0.9, -0.2), 12.0, 2.0);
        let b = Sg::new(DVec3::new(-0.5, 0.7, 0.4), 30.0, 0.5);
        let ab = a.product(&b);
        for w in [DVec3::Y, DVec3::new(0.1, 0.8, 0.1).normalize(), DVec3::new(-0.4, 0.6, 0.3).normalize()] {
            let (x, y) = (a.eval(w) * b.eval(w), ab.eval(w));
            assert!((x - y).abs() <= 1e-12 * x.abs().max(1e-300), "{x} vs {y}");
        }
    }

    #[test]
    fn rotation_moves_the_axis_and_keeps_the_integral() {
        let sg = Sg::new(DVec3::Z, 30.0, 2.0);
        let q = DQuat::from_rotation_y(std::f64::consts::FRAC_PI_2);
        let r = sg.rotated(q);
        assert!((r.axis - DVec3::X).length() < 1e-12, "{}", r.axis);
        assert_eq!((r.lambda, r.mu), (sg.lambda, sg.mu));
        let w = DVec3::new(0.9, 0.1, 0.2).normalize();
        assert!((r.eval(q * w) - sg.eval(w)).abs() < 1e-12);
    }

    #[test]
    fn sphere_integral_limits() {
        assert!((sphere_integral(0.0) - 4.0 * std::f64::consts::PI).abs() < 1e-15);
        assert!((sphere_integral(1e5) - std::f64::consts::TAU / 1e5).abs() < 1e-15);
    }
}
