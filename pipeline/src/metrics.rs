//! Image error metrics of the accuracy study (ARCHITECTURE §8, "how we measure"):
//! the global relative RMSE (divided by the reference's mean), per-pixel
//! relative error percentiles, the bias (whether an approximation darkens
//! or brightens) and the outlier count, over all pixels or a mask (e.g. the
//! geometry pixels).

use crate::artifact::Image;
use crate::artifact::image::luminance;

/// The errors of an image against a reference.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ErrorMetrics {
    /// Pixels compared.
    pub pixels: usize,
    /// √(mean (x − r)²) / mean(r) over pixels and RGB channels: the global
    /// relative RMSE of ARCHITECTURE §8. Divided by the reference's mean, not its
    /// RMS: the RMS form reads about 0.7 × as much on typical scenes (bench
    /// reports written before this change hold that form; their `metric`
    /// says so).
    pub rel_rmse: f64,
    /// Median of the per-pixel relative error |x − r|_lum / (r_lum + ε).
    pub p50: f64,
    /// 90th percentile of the same.
    pub p90: f64,
    /// 99th percentile of the same.
    pub p99: f64,
    /// mean(x) / mean(r) − 1 over RGB: the mean signed relative difference,
    /// positive where the image is brighter than the reference on average.
    /// An RMSE does not tell a bias from noise; this does. None in reports
    /// written before it was measured.
    #[serde(default)]
    pub bias: Option<f64>,
    /// Pixels whose mean over channels is under ½ or over 2 × the
    /// reference's, counted where the reference's exceeds
    /// [`OUTLIER_FLOOR`] × its mean (ARCHITECTURE §8): isolated black or blown
    /// pixels that an RMSE averages away. None in reports written before
    /// it was measured.
    #[serde(default)]
    pub outliers: Option<usize>,
}

impl ErrorMetrics {
    /// The bias as tables print it: signed, four decimals, "–" where unknown.
    pub fn bias_text(&self) -> String {
        self.bias.map_or_else(|| "–".to_string(), |b| format!("{b:+.4}"))
    }

    /// The outlier count as tables print it, "–" where unknown.
    pub fn outliers_text(&self) -> String {
        self.outliers.map_or_else(|| "–".to_string(), |n| n.to_string())
    }
}

/// Which reference pixels can hold an outlier: those whose mean over
/// channels exceeds this fraction of the reference's mean (ARCHITECTURE §8), so
/// that noise in near-black pixels is not counted.
pub const OUTLIER_FLOOR: f64 = 0.1;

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
    let (mut num, mut signed, mut sum) = (0.0f64, 0.0f64, 0.0f64);
    for &i in &idx {
        for c in 0..3 {
            let (a, b) = (x.pixels[i][c] as f64, r.pixels[i][c] as f64);
            num += (a - b) * (a - b);
            signed += a - b;
            sum += b;
        }
    }
    let values = (3 * idx.len()) as f64;
    let mean = sum / values;
    let rmse = (num / values).sqrt();
    let channel_mean = |p: [f32; 3]| p.iter().map(|&c| c as f64).sum::<f64>() / 3.0;
    let outliers = idx
        .iter()
        .filter(|&&i| {
            let (a, b) = (channel_mean(x.pixels[i]), channel_mean(r.pixels[i]));
            b > OUTLIER_FLOOR * mean && !(a >= 0.5 * b && a <= 2.0 * b)
        })
        .count();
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
        // A black reference has no relative error: the absolute one stands in.
        rel_rmse: if mean != 0.0 { rmse / mean.abs() } else { rmse },
        p50: pct(0.5),
        p90: pct(0.9),
        p99: pct(0.99),
        bias: Some(if sum != 0.0 { signed / sum } else { signed }),
        outliers: Some(outliers),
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
        // √(mean 0.01·r²) / mean r = 0.1 · √(14/3) / 2.
        assert!((m.rel_rmse - 0.1 * (14.0f64 / 3.0).sqrt() / 2.0).abs() < 1e-6, "{}", m.rel_rmse);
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

    /// ARCHITECTURE §8 divides by the reference's mean, not its RMS: on a
    /// reference of 1 and 3 with an error of 1 on the second pixel, the
    /// RMSE is √(½), the mean 2 (the RMS form would divide by √5).
    #[test]
    fn the_rmse_is_divided_by_the_mean() {
        let r = Image { width: 2, height: 1, pixels: vec![[1.0; 3], [3.0; 3]] };
        let x = Image { width: 2, height: 1, pixels: vec![[1.0; 3], [4.0; 3]] };
        let m = compare(&x, &r, None);
        assert!((m.rel_rmse - 0.5f64.sqrt() / 2.0).abs() < 1e-9, "{}", m.rel_rmse);
        assert!((m.bias.unwrap() - 0.25).abs() < 1e-9);
    }

    /// Outliers: under ½ or over 2 × the reference, only where the
    /// reference exceeds a tenth of its mean; a pixel exactly at ½ or 2 ×
    /// is not one.
    #[test]
    fn outliers_are_counted_where_the_reference_is_bright_enough() {
        // The reference's mean is (4 · 10 + 0.01) / 5 ≈ 8: pixel 4 (0.01) is under a tenth of it, not counted.
        let r = Image { width: 5, height: 1, pixels: vec![[10.0; 3], [10.0; 3], [10.0; 3], [10.0; 3], [0.01; 3]] };
        let x = Image { width: 5, height: 1, pixels: vec![[4.9; 3], [20.1; 3], [5.0; 3], [20.0; 3], [1.0; 3]] };
        assert_eq!(compare(&x, &r, None).outliers, Some(2));
        // Per-channel values average first: [0, 0, 30] against [10; 3] has the same mean, no outlier.
        let y =
            Image { width: 5, height: 1, pixels: vec![[0.0, 0.0, 30.0], [10.0; 3], [10.0; 3], [10.0; 3], [0.01; 3]] };
        assert_eq!(compare(&y, &r, None).outliers, Some(0));
        assert_eq!(ErrorMetrics::default().outliers_text(), "–");
    }
}
