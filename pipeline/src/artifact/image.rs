//! `Image`: a linear HDR RGB image (the output of shading and of the reference).

use serde::{Deserialize, Serialize};

/// Linear RGB radiance, f32, row-major, row 0 at the top (ARCHITECTURE §2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` pixels, row 0 first (packed in binary formats:
    /// [`super::packed::floats`]).
    #[serde(with = "super::packed::floats")]
    pub pixels: Vec<[f32; 3]>,
}

impl Image {
    /// A black image.
    pub fn new(width: u32, height: u32) -> Self {
        Image { width, height, pixels: vec![[0.0; 3]; width as usize * height as usize] }
    }

    /// The pixel at column `x`, row `y`.
    pub fn get(&self, x: u32, y: u32) -> [f32; 3] {
        self.pixels[(y * self.width + x) as usize]
    }

    /// Sets the pixel at column `x`, row `y`.
    pub fn set(&mut self, x: u32, y: u32, rgb: [f32; 3]) {
        let w = self.width;
        self.pixels[(y * w + x) as usize] = rgb;
    }

    /// Number of pixels with a NaN or infinite channel.
    pub fn non_finite_count(&self) -> usize {
        self.pixels.iter().filter(|p| p.iter().any(|c| !c.is_finite())).count()
    }

    /// 8-bit sRGB preview (ARCHITECTURE §8): `exposure`, then the sRGB transfer, clamped.
    pub fn to_srgb8(&self, exposure: f32) -> Vec<u8> {
        self.pixels.iter().flat_map(|p| p.map(|c| (linear_to_srgb(c * exposure) * 255.0 + 0.5) as u8)).collect()
    }
}

/// The sRGB transfer function of a linear value, clamped to [0, 1]; NaN maps to 0.
pub fn linear_to_srgb(c: f32) -> f32 {
    let c = if c.is_nan() { 0.0 } else { c.clamp(0.0, 1.0) };
    if c <= 0.003_130_8 { 12.92 * c } else { 1.055 * c.powf(1.0 / 2.4) - 0.055 }
}

/// Rec. 709 luminance of a linear RGB value (importance and energy weights).
pub fn luminance(c: [f32; 3]) -> f64 {
    0.2126 * c[0] as f64 + 0.7152 * c[1] as f64 + 0.0722 * c[2] as f64
}

/// The inverse sRGB transfer function (8-bit texture colours to linear).
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.040_45 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_round_trip() {
        for i in 0..=255 {
            let c = i as f32 / 255.0;
            assert!((linear_to_srgb(srgb_to_linear(c)) - c).abs() < 1e-5);
        }
        assert_eq!(linear_to_srgb(f32::NAN), 0.0);
        assert!((linear_to_srgb(7.0) - 1.0).abs() < 1e-6, "clamped to 1 (up to f32 rounding of 1.055 − 0.055)");
    }
}
