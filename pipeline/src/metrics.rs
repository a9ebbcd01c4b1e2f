//! Image error metrics of the accuracy study (DESIGN §8, "how we measure"):
//! global relative RMSE, per-pixel relative error percentiles and the mean
//! signed difference (whether an approximation darkens or brightens), over
//! all pixels or a mask (e.g. the geometry pixels).

use crate::artifact::Image;
use crate::artifact::image::luminance;

/// The errors of an image against a reference.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ErrorMetrics {
    /// Pixels compared.
    pub pixels: usize,
    /// √(Σ |x − r|²) / √(Σ |r|²) over RGB: the global relative RMSE.
    pub rel_rmse: f64,
    /// Median of the per-pixel relative error |x − r|_lum / (r_lum + ε).
    pub p50: f64,
    /// 90th percentile of the same.
    pub p90: f64,
    /// 99th percentile of the same.
    pub p99: f64,
    /// Σ (x − r) / Σ r over RGB: the mean signed relative difference, > 0
    /// where the image is brighter than the reference on average. An RMSE
    /// does not tell a bias from noise; this does. None in reports written
    /// before it was measured.
    #[serde(default)]
    pub bias: Option<f64>,
}

impl ErrorMetrics {
    /// The bias as tables print it: signed, four decimals, "–" where unknown.
    pub fn bias_text(&self) -> String {
        self.bias.map_or_else(|| "–".to_string(), |b| format!("{b:+.4}"))
    }
}

/// ε in the per-pixel relative error, relative to the mean reference
/// luminance: dark pixels do not explode the percentiles.
pub const REL_EPSILON: f64 = 0.01;

/// Errors of `x` against `r` over the pixels where `mask` is true (all when None).
///
/// # Panics
/// When the sizes differ (callers check and report that first).
pub fn compare(x: &Image, r: &Image, mask: Option<&[bool]>) -> ErrorMetrics {
    assert_eq!((x.width, x.height), (r.width, r.height), "image sizes differ");
    let take = |i: usize| mask.is_none_or(|m| m[i]);
    let idx: Vec<usize> = (0..r.pixels.len()).filter(|&i| take(i)).collect();
    if idx.is_empty() {
        return ErrorMetrics::default();
    }
    let (mut num, mut den, mut signed, mut sum) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for &i in &idx {
        for c in 0..3 {
            let (a, b) = (x.pixels[i][c] as f64, r.pixels[i][c] as f64);
            num += (a - b) * (a - b);
            den += b * b;
            signed += a - b;
            sum += b;
        }
    }
    let mean_lum = idx.iter().map(|&i| luminance(r.pixels[i])).sum::<f64>() / idx.len() as f64;
    let eps = REL_EPSILON * mean_lum.max(1e-12);
    let mut rel: Vec<f64> = idx
        .iter()
        .map(|&i| {
            let d: [f32; 3] = std::array::from_fn(|c| (x.pixels[i][c] - r.pixels[i][c]).abs());
            luminance(d) / (luminance(r.pixels[i]).max(0.0) + eps)
        })
        .collect();
    rel.sort_by(f64::total_cmp);
    let pct = |q: f64| rel[((q * (rel.len() - 1) as f64).round() as usize).min(rel.len() - 1)];
    ErrorMetrics {
        pixels: idx.len(),
        rel_rmse: if den > 0.0 { (num / den).sqrt() } else { num.sqrt() },
        p50: pct(0.5),
        p90: pct(0.9),
        p99: pct(0.99),
        bias: Some(if sum != 0.0 { signed / sum } else { signed }),
    }
}

/// Per-pixel relative error (as in [`compare`]), for false-colour views.
pub fn relative_error_map(x: &Image, r: &Image) -> Vec<f64> {
    let mean_lum = r.pixels.iter().map(|&p| luminance(p)).sum::<f64>() / r.pixels.len().max(1) as f64;
    let eps = REL_EPSILON * mean_lum.max(1e-12);
    x.pixels
        .iter()
        .zip(&r.pixels)
        .map(|(a, b)| {
            let d: [f32; 3] = std::array::from_fn(|c| (a[c] - b[c]).abs());
            luminance(d) / (luminance(*b).max(0.0) + eps)
        })
        .collect()
}

/// A false-colour ramp (black → blue → green → yellow → red → white) of
/// `v / max`, as sRGB bytes.
pub fn false_colour(v: f64, max: f64) -> [u8; 3] {
    const STOPS: [[f64; 3]; 6] =
        [[0.0, 0.0, 0.0], [0.0, 0.2, 1.0], [0.0, 0.9, 0.3], [1.0, 0.9, 0.0], [1.0, 0.1, 0.0], [1.0, 1.0, 1.0]];
    let t = (v / max).clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (t.floor() as usize).min(STOPS.len() - 2);
    let f = t - i as f64;
    std::array::from_fn(|c| ((STOPS[i][c] * (1.0 - f) + STOPS[i + 1][c] * f) * 255.0).round() as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_uniform_ten_percent_error() {
        let r = Image { width: 2, height: 2, pixels: vec![[1.0, 2.0, 3.0]; 4] };
        let x = Image { width: 2, height: 2, pixels: vec![[1.1, 2.2, 3.3]; 4] };
        let m = compare(&x, &r, None);
        assert!((m.rel_rmse - 0.1).abs() < 1e-6);
        assert!(m.bias.is_some_and(|b| (b - 0.1).abs() < 1e-6), "{:?}", m.bias);
        assert!((m.p50 - 0.1 / 1.01).abs() < 1e-4 && (m.p99 - m.p50).abs() < 1e-12);
        let masked = compare(&x, &r, Some(&[true, false, false, false]));
        assert_eq!(masked.pixels, 1);
    }

    /// Noise that averages out has an RMSE and no bias; a dimmer image a
    /// negative bias of its own size.
    #[test]
    fn bias_tells_a_shift_from_noise() {
        let r = Image { width: 4, height: 1, pixels: vec![[1.0, 1.0, 1.0]; 4] };
        let noisy = Image { width: 4, height: 1, pixels: vec![[1.2; 3], [0.8; 3], [1.2; 3], [0.8; 3]] };
        let m = compare(&noisy, &r, None);
        assert!((m.rel_rmse - 0.2).abs() < 1e-6 && m.bias.is_some_and(|b| b.abs() < 1e-6), "{m:?}");
        let dim = Image { width: 4, height: 1, pixels: vec![[0.95; 3]; 4] };
        assert!(compare(&dim, &r, None).bias.is_some_and(|b| (b + 0.05).abs() < 1e-6));
        assert_eq!(compare(&dim, &r, None).bias_text(), "-0.0500");
        assert_eq!(ErrorMetrics::default().bias_text(), "–", "a report from before the bias");
    }
}
