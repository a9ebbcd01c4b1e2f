//! Reading and writing images: Radiance `.hdr` (`image`), OpenEXR (`exr`),
//! PNG previews (`image`). Writes are atomic.

use crate::artifact::Image;
use crate::file_error::{FileError, read_file, write_file};
use std::io::Cursor;
use std::path::Path;

/// Decoded float RGBA pixels, row 0 at the top.
pub struct RgbaF32 {
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
    /// Pixels.
    pub pixels: Vec<[f32; 4]>,
}

/// Most pixels an OpenEXR layer may declare (8192 × 4096; RGBA f32: 512 MiB):
/// checked from the header before the decoder allocates anything, so a
/// corrupt size field cannot claim gigabytes.
pub const MAX_EXR_PIXELS: u64 = 8192 * 4096;

/// Decodes the first RGB(A) layer of an OpenEXR file held in memory.
pub fn decode_exr(bytes: &[u8]) -> Result<RgbaF32, FileError> {
    use exr::prelude::*;
    let meta = exr::meta::MetaData::read_from_buffered(Cursor::new(bytes), false)
        .map_err(|e| FileError::Decode { format: "OpenEXR", message: e.to_string() })?;
    for h in &meta.headers {
        let (w, ht) = (h.layer_size.width() as u64, h.layer_size.height() as u64);
        if w.saturating_mul(ht) > MAX_EXR_PIXELS {
            return Err(FileError::TooLarge {
                format: "OpenEXR",
                what: format!("layer of {w} × {ht} pixels"),
                limit: format!("{MAX_EXR_PIXELS} pixels"),
            });
        }
    }
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .rgba_channels(
            |resolution, _| RgbaF32 {
                width: resolution.width() as u32,
                height: resolution.height() as u32,
                pixels: vec![[0.0; 4]; resolution.area()],
            },
            |img: &mut RgbaF32, pos, (r, g, b, a): (f32, f32, f32, f32)| {
                let w = img.width as usize;
                img.pixels[pos.y() * w + pos.x()] = [r, g, b, a];
            },
        )
        .first_valid_layer()
        .all_attributes()
        .from_buffered(Cursor::new(bytes))
        .map_err(|e| FileError::Decode { format: "OpenEXR", message: e.to_string() })?;
    Ok(image.layer_data.channel_data.pixels)
}

/// Decodes a Radiance `.hdr`.
pub fn decode_hdr(bytes: &[u8]) -> Result<RgbaF32, FileError> {
    let img = image::load_from_memory_with_format(bytes, image::ImageFormat::Hdr)
        .map_err(|e| FileError::Decode { format: "Radiance HDR", message: e.to_string() })?;
    let rgb = img.to_rgb32f();
    Ok(RgbaF32 {
        width: rgb.width(),
        height: rgb.height(),
        pixels: rgb.pixels().map(|p| [p[0], p[1], p[2], 1.0]).collect(),
    })
}

/// Decodes an 8/16-bit PNG; with `srgb`, colour channels are converted to linear.
pub fn decode_png(bytes: &[u8], srgb: bool) -> Result<RgbaF32, FileError> {
    let img = image::load_from_memory_with_format(bytes, image::ImageFormat::Png)
        .map_err(|e| FileError::Decode { format: "PNG", message: e.to_string() })?;
    let rgba = img.to_rgba32f();
    let conv = |c: f32| if srgb { crate::artifact::image::srgb_to_linear(c) } else { c };
    Ok(RgbaF32 {
        width: rgba.width(),
        height: rgba.height(),
        pixels: rgba.pixels().map(|p| [conv(p[0]), conv(p[1]), conv(p[2]), p[3]]).collect(),
    })
}

/// Writes an RGB float image as OpenEXR (channels R, G, B as f32), atomically.
///
/// The blocks go to the file in increasing order: with exr's default
/// (line order "unspecified") they were written as the compression
/// threads finished them, so the same image gave different bytes from
/// run to run.
pub fn write_exr(
    path: &Path,
    width: u32,
    height: u32,
    pixel: impl Fn(usize, usize) -> [f32; 3] + Sync,
) -> Result<(), FileError> {
    use exr::prelude::*;
    let channels = SpecificChannels::rgb(|pos: Vec2<usize>| {
        let p = pixel(pos.x(), pos.y());
        (p[0], p[1], p[2])
    });
    let encoding = Encoding { line_order: LineOrder::Increasing, ..Encoding::FAST_LOSSLESS };
    let image = exr::prelude::Image::from_encoded_channels((width as usize, height as usize), encoding, channels);
    let mut bytes = Vec::new();
    image
        .write()
        .to_buffered(Cursor::new(&mut bytes))
        .map_err(|e| FileError::Encode { format: "OpenEXR", message: e.to_string() }.at(path))?;
    write_file(path, &bytes)
}

/// Writes an [`Image`] as OpenEXR.
pub fn write_image_exr(path: &Path, image: &Image) -> Result<(), FileError> {
    let w = image.width as usize;
    write_exr(path, image.width, image.height, |x, y| image.pixels[y * w + x])
}

/// Reads an OpenEXR file into an [`Image`] (first three channels).
pub fn read_image_exr(path: &Path) -> Result<Image, FileError> {
    let img = decode_exr(&read_file(path)?).map_err(|e| e.at(path))?;
    Ok(Image { width: img.width, height: img.height, pixels: img.pixels.iter().map(|p| [p[0], p[1], p[2]]).collect() })
}

/// Writes an 8-bit sRGB PNG preview (exposure, sRGB transfer, clamp; ARCHITECTURE §8).
pub fn write_png(path: &Path, image: &Image, exposure: f32) -> Result<(), FileError> {
    let data = image.to_srgb8(exposure);
    write_png_rgb8(path, image.width, image.height, &data)
}

/// Writes raw 8-bit RGB as PNG, atomically.
pub fn write_png_rgb8(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<(), FileError> {
    use image::ImageEncoder;
    let mut bytes = Vec::new();
    image::codecs::png::PngEncoder::new(&mut bytes)
        .write_image(rgb, width, height, image::ExtendedColorType::Rgb8)
        .map_err(|e| FileError::Encode { format: "PNG", message: e.to_string() }.at(path))?;
    write_file(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The same image gives the same bytes however the compression threads
    /// finish, and reads back bit for bit.
    #[test]
    fn exr_files_are_deterministic_and_exact() {
        let dir = std::env::temp_dir().join(format!("avis-exr-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let (w, h) = (300u32, 200u32);
        let image = Image {
            width: w,
            height: h,
            pixels: (0..w * h).map(|k| [k as f32 * 0.37, (k % 97) as f32, 1.0 / (k + 1) as f32]).collect(),
        };
        let files: Vec<Vec<u8>> = (0..4)
            .map(|i| {
                let path = dir.join(format!("{i}.exr"));
                write_image_exr(&path, &image).expect("write");
                std::fs::read(&path).expect("read")
            })
            .collect();
        assert!(files.windows(2).all(|f| f[0] == f[1]), "the same image wrote different bytes");
        let back = read_image_exr(&dir.join("0.exr")).expect("read back");
        assert_eq!(back, image);
        std::fs::remove_dir_all(&dir).ok();
    }
}
