//! Environment-map loading: `.hdr` or `.exr`, 2:1 equirectangular, bad
//! texels clamped with one warning (ARCHITECTURE §2).

use crate::artifact::EnvironmentMap;
use crate::image_io;
use crate::scene::error::SceneError;

/// Decodes an environment map from bytes; `file` names it in messages.
pub fn load_environment(bytes: &[u8], file: &str) -> Result<EnvironmentMap, SceneError> {
    let lower = file.to_ascii_lowercase();
    let img = if lower.ends_with(".hdr") {
        image_io::decode_hdr(bytes)
    } else if lower.ends_with(".exr") {
        image_io::decode_exr(bytes)
    } else {
        Err(crate::file_error::FileError::UnknownExtension {
            what: "environment map",
            expected: "a Radiance .hdr or an OpenEXR .exr",
        })
    }
    .map_err(|e| SceneError::file(file, e.to_string()))?;
    if img.height < 2 || img.width != 2 * img.height {
        return Err(SceneError::file(
            file,
            format!(
                "environment map is {}×{}: an equirectangular map must be twice as wide as high (e.g. 1024×512)",
                img.width, img.height
            ),
        ));
    }
    let mut clamped = 0u64;
    let texels = img
        .pixels
        .iter()
        .map(|p| {
            let rgb = [p[0], p[1], p[2]];
            if rgb.iter().all(|c| c.is_finite() && *c >= 0.0) {
                rgb
            } else {
                clamped += 1;
                rgb.map(|c| if c.is_finite() && c >= 0.0 { c } else { 0.0 })
            }
        })
        .collect();
    if clamped > 0 {
        tracing::warn!("{file}: {clamped} negative, NaN or infinite texels clamped to 0");
    }
    Ok(EnvironmentMap {
        width: img.width,
        height: img.height,
        texels,
        source: file.to_string(),
        clamped_texels: clamped,
    })
}
