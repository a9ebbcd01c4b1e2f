//! Writing a rendered image by its file's extension: `.exr` (f32 RGB, or
//! f16 with `half`, with avis's metadata), `.png` (an 8-bit sRGB preview at
//! an exposure, through a tone map), `.hdr` (Radiance RGBE). Writes are
//! atomic, and the bytes depend only on the image and the metadata (no
//! time, host or path), so that shards of one animation can be compared
//! byte for byte.

use crate::artifact::Image;
use crate::artifact::image::linear_to_srgb;
use crate::file_error::{FileError, write_file};
use std::io::Cursor;
use std::path::Path;

/// How HDR radiance maps to display values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Tonemap {
    /// Exposure, then clamp to [0, 1].
    #[default]
    Clamp,
    /// Reinhard, x / (1 + x), per channel.
    Reinhard,
    /// The ACES filmic fit of Narkowicz (2015).
    Aces,
}

impl Tonemap {
    /// All choices.
    pub const ALL: [Tonemap; 3] = [Tonemap::Clamp, Tonemap::Reinhard, Tonemap::Aces];

    /// Its display name.
    pub fn name(self) -> &'static str {
        match self {
            Tonemap::Clamp => "clamp",
            Tonemap::Reinhard => "Reinhard",
            Tonemap::Aces => "ACES (fit)",
        }
    }

    /// One linear value, already exposed, to [0, 1] (NaN and negatives to 0).
    pub fn apply(self, x: f32) -> f32 {
        let x = if x.is_finite() { x.max(0.0) } else { 0.0 };
        match self {
            Tonemap::Clamp => x.min(1.0),
            Tonemap::Reinhard => x / (1.0 + x),
            Tonemap::Aces => ((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14)).clamp(0.0, 1.0),
        }
    }
}

/// RGB radiance to sRGB bytes at `exposure_stops` (a factor 2^EV).
pub fn display(rgb: [f32; 3], exposure_stops: f32, tonemap: Tonemap) -> [u8; 3] {
    let k = exposure_stops.exp2();
    rgb.map(|c| (linear_to_srgb(tonemap.apply(c * k)) * 255.0).round() as u8)
}

/// The formats an output path may name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// OpenEXR.
    Exr,
    /// PNG preview.
    Png,
    /// Radiance RGBE.
    Hdr,
}

/// The extensions [`Format::of`] accepts, for messages.
pub const EXTENSIONS: &str = ".exr (linear f32, or f16 with --half), .png (an sRGB preview), .hdr (Radiance RGBE)";

impl Format {
    /// The format `path`'s extension names (case-insensitive), or why none.
    pub fn of(path: &Path) -> Result<Format, FileError> {
        let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase());
        match ext.as_deref() {
            Some("exr") => Ok(Format::Exr),
            Some("png") => Ok(Format::Png),
            Some("hdr") => Ok(Format::Hdr),
            _ => Err(FileError::UnknownExtension { what: "image", expected: EXTENSIONS }.at(path)),
        }
    }
}

/// How an image is written.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WriteOptions {
    /// EXR: f16 channels instead of f32.
    pub half: bool,
    /// PNG: exposure in stops (a factor 2^EV).
    pub exposure_ev: f32,
    /// PNG: the tone map.
    pub tonemap: Tonemap,
    /// EXR: (key, value) pairs stored in one `avis` text attribute, in this order.
    pub metadata: Vec<(String, String)>,
}

/// Writes `image` to `path` in the format its extension names.
pub fn write(path: &Path, image: &Image, opts: &WriteOptions) -> Result<(), FileError> {
    let bytes = match Format::of(path)? {
        Format::Exr => encode_exr(image, opts),
        Format::Png => encode_png(image, opts),
        Format::Hdr => encode_hdr(image),
    }
    .map_err(|e| e.at(path))?;
    write_file(path, &bytes)
}

fn encode_exr(image: &Image, opts: &WriteOptions) -> Result<Vec<u8>, FileError> {
    use exr::prelude::*;
    let w = image.width as usize;
    let px = |pos: Vec2<usize>| image.pixels[pos.y() * w + pos.x()];
    let encoding = Encoding { line_order: LineOrder::Increasing, ..Encoding::FAST_LOSSLESS };
    let size = (image.width as usize, image.height as usize);
    let mut attributes = LayerAttributes {
        software_name: Some(Text::from(format!("avis {}", env!("CARGO_PKG_VERSION")).as_str())),
        ..Default::default()
    };
    if !opts.metadata.is_empty() {
        // One attribute: exr keeps custom attributes in a HashMap, whose order (and so the bytes) varies.
        let text: Vec<String> = opts.metadata.iter().map(|(k, v)| format!("{k}={v}")).collect();
        attributes.other.insert(Text::from("avis"), AttributeValue::Text(Text::from(text.join("; ").as_str())));
    }
    let mut bytes = Vec::new();
    let result = if opts.half {
        let channels = SpecificChannels::rgb(|pos: Vec2<usize>| {
            let p = px(pos);
            (f16::from_f32(p[0]), f16::from_f32(p[1]), f16::from_f32(p[2]))
        });
        let layer = Layer::new(size, attributes, encoding, channels);
        exr::prelude::Image::from_layer(layer).write().to_buffered(Cursor::new(&mut bytes))
    } else {
        let channels = SpecificChannels::rgb(|pos: Vec2<usize>| {
            let p = px(pos);
            (p[0], p[1], p[2])
        });
        let layer = Layer::new(size, attributes, encoding, channels);
        exr::prelude::Image::from_layer(layer).write().to_buffered(Cursor::new(&mut bytes))
    };
    result.map_err(|e| FileError::Encode { format: "OpenEXR", message: e.to_string() })?;
    Ok(bytes)
}

fn encode_png(image: &Image, opts: &WriteOptions) -> Result<Vec<u8>, FileError> {
    use image::ImageEncoder;
    let rgb: Vec<u8> = image.pixels.iter().flat_map(|&p| display(p, opts.exposure_ev, opts.tonemap)).collect();
    let mut bytes = Vec::new();
    image::codecs::png::PngEncoder::new(&mut bytes)
        .write_image(&rgb, image.width, image.height, image::ExtendedColorType::Rgb8)
        .map_err(|e| FileError::Encode { format: "PNG", message: e.to_string() })?;
    Ok(bytes)
}

fn encode_hdr(image: &Image) -> Result<Vec<u8>, FileError> {
    let rgb: Vec<image::Rgb<f32>> =
        image.pixels.iter().map(|p| image::Rgb(p.map(|c| if c.is_finite() { c.max(0.0) } else { 0.0 }))).collect();
    let mut bytes = Vec::new();
    image::codecs::hdr::HdrEncoder::new(&mut bytes)
        .encode(&rgb, image.width as usize, image.height as usize)
        .map_err(|e| FileError::Encode { format: "Radiance HDR", message: e.to_string() })?;
    Ok(bytes)
}

/// The `avis` metadata of an EXR file written by [`write()`], as its pairs.
pub fn read_exr_metadata(bytes: &[u8]) -> Result<Vec<(String, String)>, FileError> {
    let meta = exr::meta::MetaData::read_from_buffered(Cursor::new(bytes), false)
        .map_err(|e| FileError::Decode { format: "OpenEXR", message: format!("header: {e}") })?;
    let Some(header) = meta.headers.first() else { return Ok(vec![]) };
    let Some(exr::meta::attribute::AttributeValue::Text(t)) =
        header.own_attributes.other.get(&exr::meta::attribute::Text::from("avis"))
    else {
        return Ok(vec![]);
    };
    Ok(t.to_string()
        .split("; ")
        .filter_map(|kv| kv.split_once('=').map(|(k, v)| (k.to_string(), v.to_string())))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn img() -> Image {
        Image {
            width: 3,
            height: 2,
            pixels: vec![[0.1, 0.2, 0.3], [1.0, 2.0, 4.0], [0.0; 3], [8.0, 0.5, 0.25], [0.01; 3], [1e-4; 3]],
        }
    }

    #[test]
    fn each_extension_writes_its_format() {
        let dir = tempfile::tempdir().unwrap();
        let opts = WriteOptions {
            metadata: vec![("preset".into(), "draft".into()), ("frame".into(), "3".into())],
            ..Default::default()
        };
        for (name, magic) in [("a.exr", &b"\x76\x2f\x31\x01"[..]), ("a.png", b"\x89PNG"), ("a.hdr", b"#?RADIANCE")] {
            let p = dir.path().join(name);
            write(&p, &img(), &opts).unwrap();
            let bytes = std::fs::read(&p).unwrap();
            assert!(bytes.starts_with(magic), "{name}");
        }
        let exr = std::fs::read(dir.path().join("a.exr")).unwrap();
        assert_eq!(read_exr_metadata(&exr).unwrap(), opts.metadata);
        let back = crate::image_io::read_image_exr(&dir.path().join("a.exr")).unwrap();
        assert_eq!(back.pixels, img().pixels, "f32 EXR is lossless");
        let err = write(&dir.path().join("a.jpg"), &img(), &opts).unwrap_err();
        assert!(matches!(&err, FileError::In { source, .. } if matches!(**source, FileError::UnknownExtension { .. })));
        let err = err.to_string();
        assert!(err.starts_with(&format!("{}: ", dir.path().join("a.jpg").display())), "{err}");
        assert!(err.contains(".exr") && err.contains(".png") && err.contains(".hdr"), "{err}");
    }

    #[test]
    fn half_exr_rounds_to_f16_and_writes_the_same_bytes_twice() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("h.exr");
        let opts = WriteOptions { half: true, ..Default::default() };
        write(&p, &img(), &opts).unwrap();
        let first = std::fs::read(&p).unwrap();
        write(&p, &img(), &opts).unwrap();
        assert_eq!(first, std::fs::read(&p).unwrap(), "deterministic bytes");
        let back = crate::image_io::read_image_exr(&p).unwrap();
        for (a, b) in back.pixels.iter().flatten().zip(img().pixels.iter().flatten()) {
            assert!((a - b).abs() <= b.abs() * 1e-3 + 1e-7, "{a} against {b}");
        }
    }

    #[test]
    fn exposure_is_a_power_of_two_and_tone_maps_bound_the_range() {
        // 0.25 at +2 EV is 1.0: white under clamp.
        assert_eq!(display([0.25; 3], 2.0, Tonemap::Clamp), [255; 3]);
        assert_eq!(display([0.25; 3], 0.0, Tonemap::Clamp), display([1.0; 3], -2.0, Tonemap::Clamp));
        // Reinhard maps 1 to ½ (sRGB 188).
        assert_eq!(display([1.0; 3], 0.0, Tonemap::Reinhard), [188; 3]);
        for t in Tonemap::ALL {
            assert_eq!(display([f32::NAN, -1.0, 0.0], 0.0, t), [0, 0, 0], "{}", t.name());
        }
    }
}
