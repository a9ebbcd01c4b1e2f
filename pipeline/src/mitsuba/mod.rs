//! Mitsuba 3 as the yardstick: any scene avis loads, written as a Mitsuba 3
//! XML scene that renders what `avis reference` renders (ARCHITECTURE §8,
//! "against Mitsuba 3"), and the Mitsuba found on this machine to render it
//! ([`runner`]).
//!
//! What is written, for one frame: every object's mesh as a binary PLY in
//! world space (the frame's posed vertices, the normals avis shades with,
//! its texture coordinates), the environment map as avis decoded it (bad
//! texels already clamped) as an f32 EXR with `to_world` = R_y(rotate_y_deg)
//! (ARCHITECTURE §2, pinned by `fixtures/conventions/env_one_texel_rot90`), the
//! camera (`perspective`, `fov_axis = "x"`, box filter), each material
//! ([`bsdf`]: exact), the `direct` integrator with one emitter and one BSDF
//! sample per path, and `spp` (by default the preset's aa², given by the
//! caller, which resolves presets), `resx`, `resy`, `sampler` and `seed`
//! as `<default>` parameters, so that `mitsuba -D spp=4096 scene.xml`
//! works. Only the materials some object uses are written (and must be
//! expressible).
//!
//! One documented approximation: α textures. avis filters α in log α
//! (ARCHITECTURE §2); Mitsuba's bitmap filters linearly. The exported α texture
//! holds avis's own log-filtered α sampled at [`ALPHA_UPSAMPLE`] × the
//! texture's resolution, which Mitsuba's bilinear filter then follows to
//! within the relative error the export measures and reports
//! ([`Exported::alpha_error`]).

pub mod bsdf;
mod ply;
pub mod runner;
mod xml;

use crate::artifact::{PosedScene, ScalarParam, Texture};
use crate::digest::{Digest, DigestBuilder};
use crate::scene::Scene;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// How much finer than its source an exported α texture is sampled. Odd,
/// so that every source texel's centre, where avis's log-bilinear α has a
/// kink, is a sample: Mitsuba's linear interpolation then errs by about
/// (Δ ln α)² / 8 between samples (Δ ln α: the change from one sample to
/// the next) instead of Δ ln α / 4 at the kinks (16 × read 3.7 % on
/// `svbrdf.toml`'s 0.05 : 0.5 checker). At 15 × a 50 : 1 step between two
/// texels (Δ ln α = ln 50 / 15) that is 0.85 %, on the 10 : 1 checker
/// 0.29 % ([`Exported::alpha_error`] is the measured figure of each export).
pub const ALPHA_UPSAMPLE: u32 = 15;

/// The largest side of an exported α texture (the upsampling is reduced
/// for textures whose 16 × would exceed it).
pub const ALPHA_MAX_SIDE: u32 = 4096;

/// An export failure: nothing is left in the output directory.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// A scene feature Mitsuba 3 cannot express exactly.
    #[error(
        "{scene}: material \"{material}\" uses {feature}, which Mitsuba 3 cannot express exactly: change the material or compare with `avis reference` instead"
    )]
    Unsupported {
        /// The scene file.
        scene: String,
        /// The material.
        material: String,
        /// The feature.
        feature: String,
    },
    /// A bad request (frame out of range, output path without a name).
    #[error("{0}")]
    Request(String),
    /// A file could not be written.
    #[error(transparent)]
    File(#[from] crate::file_error::FileError),
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> ExportError + '_ {
    move |e| ExportError::File(crate::file_error::FileError::io(path, e))
}

/// What an export wrote.
#[derive(Clone, Debug)]
pub struct Exported {
    /// The scene XML.
    pub xml: PathBuf,
    /// The folder beside it holding the meshes, textures and map.
    pub assets: PathBuf,
    /// Shapes written (objects with at least one triangle).
    pub shapes: usize,
    /// Texture files written.
    pub textures: usize,
    /// The digest of what the export renders: the posed scene, the map
    /// and the camera (the artifacts' content digests).
    pub digest: Digest,
    /// The largest relative difference between avis's log-filtered α and
    /// Mitsuba's bilinear filter of the exported α texture, measured at
    /// the points where it peaks (between four samples); 0 without α
    /// textures.
    pub alpha_error: f64,
}

/// Writes frame `frame` of `scene` as a Mitsuba 3 scene at `xml` (its
/// assets in a folder beside it named after the file's stem), with
/// `default_spp` as its `spp` default. Everything is written into a
/// staging folder first and moved into place at the end, so that a
/// failure leaves no half-written export (a previous export of the same
/// name is replaced only when the new one is complete).
pub fn export(scene: &Scene, frame: u32, default_spp: u32, xml: &Path) -> Result<Exported, ExportError> {
    if frame >= scene.render.frames {
        return Err(ExportError::Request(format!(
            "--frame {frame}: {} has frames 0..{}",
            scene.file, scene.render.frames
        )));
    }
    let stem =
        xml.file_stem().map(|s| s.to_string_lossy().into_owned()).filter(|s| !s.is_empty()).ok_or_else(|| {
            ExportError::Request(format!("-o {}: name the scene file, e.g. out/scene.xml", xml.display()))
        })?;
    let posed = scene.posed_at(frame);
    // Every material an object uses, first: an unsupported one fails before
    // anything is written; one that no object uses is neither checked nor written.
    let mut bsdfs = Vec::with_capacity(posed.materials.len());
    for (k, m) in posed.materials.iter().enumerate() {
        if !posed.objects.iter().any(|o| o.material as usize == k) {
            bsdfs.push(None);
            continue;
        }
        bsdfs.push(Some(bsdf::map(m, &posed.textures).map_err(|u| ExportError::Unsupported {
            scene: scene.file.clone(),
            material: u.material,
            feature: u.feature,
        })?));
    }
    let dir = match xml.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&dir).map_err(io(&dir))?;
    let staging = dir.join(format!(".{stem}.export.{}", std::process::id()));
    let result = write_staged(scene, frame, default_spp, &posed, &bsdfs, &staging, &stem);
    let finished = result.and_then(|w| {
        let assets = dir.join(&stem);
        let old = dir.join(format!(".{stem}.old.{}", std::process::id()));
        if assets.exists() {
            std::fs::rename(&assets, &old).map_err(io(&assets))?;
        }
        std::fs::rename(staging.join(&stem), &assets).map_err(io(&assets))?;
        std::fs::rename(staging.join("scene.xml"), xml).map_err(io(xml))?;
        let _ = std::fs::remove_dir_all(&old);
        Ok(Exported {
            xml: xml.to_path_buf(),
            assets,
            shapes: w.shapes,
            textures: w.textures,
            digest: w.digest,
            alpha_error: w.alpha_error,
        })
    });
    let _ = std::fs::remove_dir_all(&staging);
    finished
}

/// The digest of what an export of `posed` at `camera` renders.
fn scene_digest(scene: &Scene, posed: &PosedScene, frame: u32) -> Digest {
    use crate::artifact::AnyArtifact;
    let part = |a: AnyArtifact| crate::codec::digest_of(&a).unwrap_or(Digest([0; 32]));
    DigestBuilder::new("avis.mitsuba-export.v1")
        .digest(&part(AnyArtifact::PosedScene(posed.clone())))
        .digest(&part(AnyArtifact::EnvironmentMap(scene.environment.clone())))
        .digest(&part(AnyArtifact::Camera(scene.camera_at(frame))))
        .finish()
}

/// What [`write_staged`] wrote, before it is moved into place.
struct Staged {
    shapes: usize,
    textures: usize,
    digest: Digest,
    alpha_error: f64,
}

fn write_staged(
    scene: &Scene,
    frame: u32,
    default_spp: u32,
    posed: &PosedScene,
    bsdfs: &[Option<bsdf::Bsdf>],
    staging: &Path,
    stem: &str,
) -> Result<Staged, ExportError> {
    let assets = staging.join(stem);
    std::fs::create_dir_all(&assets).map_err(io(&assets))?;
    let exr = |path: &Path, w: u32, h: u32, px: &(dyn Fn(usize, usize) -> [f32; 3] + Sync)| {
        crate::image_io::write_exr(path, w, h, px).map_err(ExportError::File)
    };
    // The map as avis decoded it.
    let env = &scene.environment;
    let w = env.width as usize;
    exr(&assets.join("environment.exr"), env.width, env.height, &|x, y| env.texels[y * w + x])?;
    // Textures: each (texture, factor) or (texture, channel) once.
    let mut files: Vec<(bsdf::Input, String)> = Vec::new();
    let mut alpha_error = 0.0f64;
    for b in bsdfs.iter().flatten() {
        for input in inputs(b) {
            if files.iter().any(|(i, _)| i == input) {
                continue;
            }
            let name = format!("{stem}/texture_{:03}.exr", files.len());
            let path = staging.join(&name);
            match *input {
                bsdf::Input::Color { texture, factor } => {
                    let t = &posed.textures[texture as usize];
                    let tw = t.width as usize;
                    exr(&path, t.width, t.height, &|x, y| {
                        let p = t.texels[y * tw + x];
                        [p[0] * factor, p[1] * factor, p[2] * factor]
                    })?;
                }
                bsdf::Input::Alpha { texture, channel } => {
                    let t = &posed.textures[texture as usize];
                    let (fine, err) = alpha_texture(t, channel, &posed.textures, texture);
                    alpha_error = alpha_error.max(err);
                    let fw = fine.width as usize;
                    exr(&path, fine.width, fine.height, &|x, y| [fine.texels[y * fw + x][0]; 3])?;
                }
                _ => continue,
            }
            files.push((input.clone(), name));
        }
    }
    let digest = scene_digest(scene, posed, frame);
    let mut doc = xml::Doc::default();
    let cam = scene.camera_at(frame);
    let _ = writeln!(
        doc.text,
        "<!-- avis {} export of {} frame {frame}; scene digest {}.\n     Render: mitsuba -m llvm_ad_rgb -D spp=4096 -o out.exr {stem}.xml -->",
        env!("CARGO_PKG_VERSION"),
        xml::escape(&scene.file),
        digest.hex()
    );
    if alpha_error > 0.0 {
        let _ = writeln!(
            doc.text,
            "<!-- alpha textures: avis's log-filtered alpha sampled at {ALPHA_UPSAMPLE}x; Mitsuba's bilinear filter of them is within {:.2e} (relative) of avis's -->",
            alpha_error
        );
    }
    doc.open("scene", &[("version", "3.0.0")]);
    for (name, value) in [
        ("spp", default_spp.to_string()),
        ("resx", cam.width.to_string()),
        ("resy", cam.height.to_string()),
        ("sampler", "independent".to_string()),
        ("seed", "0".to_string()),
    ] {
        doc.empty("default", &[("name", name), ("value", &value)]);
    }
    doc.open("integrator", &[("type", "direct")]);
    doc.value("integer", "emitter_samples", "1");
    doc.value("integer", "bsdf_samples", "1");
    doc.close("integrator");
    write_sensor(&mut doc, scene, posed, frame);
    doc.open("emitter", &[("type", "envmap")]);
    doc.value("string", "filename", &format!("{stem}/environment.exr"));
    doc.value("float", "scale", &fmt_f(posed.environment.scale));
    doc.value("boolean", "mis_compensation", "true");
    doc.open("transform", &[("name", "to_world")]);
    let (s, c) = (posed.environment.rotate_y_deg as f64).to_radians().sin_cos();
    // R_y(t) = [[c, 0, s], [0, 1, 0], [−s, 0, c]] (ARCHITECTURE §2), row by row.
    doc.empty("matrix", &[("value", &format!("{c} 0 {s} 0 0 1 0 0 {} 0 {c} 0 0 0 0 1", -s))]);
    doc.close("transform");
    doc.close("emitter");
    for (k, b) in bsdfs.iter().enumerate().filter_map(|(k, b)| Some((k, b.as_ref()?))) {
        for two_sided in [false, true] {
            if !posed.objects.iter().any(|o| o.material as usize == k && o.two_sided == two_sided) {
                continue;
            }
            let id = format!("bsdf_{k}{}", if two_sided { "_twosided" } else { "" });
            let _ = writeln!(doc.text, "{}<!-- {} -->", doc.indent(), xml::escape(posed.materials[k].name()));
            if two_sided {
                doc.open("bsdf", &[("type", "twosided"), ("id", &id)]);
                write_bsdf(&mut doc, b, None, &files);
                doc.close("bsdf");
            } else {
                write_bsdf(&mut doc, b, Some(&id), &files);
            }
        }
    }
    let mut shapes = 0;
    for (k, o) in posed.objects.iter().enumerate() {
        if o.indices.is_empty() {
            continue;
        }
        let name = format!("{stem}/mesh_{k:03}.ply");
        let path = staging.join(&name);
        crate::fsutil::write_atomic(&path, &ply::binary(o)).map_err(io(&path))?;
        let _ = writeln!(doc.text, "{}<!-- {} -->", doc.indent(), xml::escape(&o.name));
        doc.open("shape", &[("type", "ply")]);
        doc.value("string", "filename", &name);
        doc.value("boolean", "face_normals", "false");
        let id = format!("bsdf_{}{}", o.material, if o.two_sided { "_twosided" } else { "" });
        doc.empty("ref", &[("id", &id)]);
        doc.close("shape");
        shapes += 1;
    }
    doc.close("scene");
    let xml_path = staging.join("scene.xml");
    crate::fsutil::write_atomic(&xml_path, doc.text.as_bytes()).map_err(io(&xml_path))?;
    Ok(Staged { shapes, textures: files.len(), digest, alpha_error })
}

/// The inputs of a BSDF that are textures.
fn inputs(b: &bsdf::Bsdf) -> Vec<&bsdf::Input> {
    match b {
        bsdf::Bsdf::Diffuse { reflectance } => vec![reflectance],
        bsdf::Bsdf::Conductor { alpha, specular } => vec![alpha, specular],
        bsdf::Bsdf::Blend { reflectance, alpha, specular, .. } => vec![reflectance, alpha, specular],
    }
}

/// A float as XML writes it: the shortest text that reads back the same f32.
fn fmt_f(v: f32) -> String {
    format!("{v:?}")
}

fn write_input(doc: &mut xml::Doc, name: &str, input: &bsdf::Input, files: &[(bsdf::Input, String)]) {
    match input {
        bsdf::Input::Rgb(c) => doc
            .empty("rgb", &[("name", name), ("value", &format!("{}, {}, {}", fmt_f(c[0]), fmt_f(c[1]), fmt_f(c[2])))]),
        bsdf::Input::Float(v) => doc.value("float", name, &fmt_f(*v)),
        texture => {
            let file = &files.iter().find(|(i, _)| i == texture).expect("every texture input was written").1;
            doc.open("texture", &[("type", "bitmap"), ("name", name)]);
            doc.value("string", "filename", file);
            // Linear f32 texels: no colour-space conversion, no spectral upsampling.
            doc.value("boolean", "raw", "true");
            doc.value("string", "filter_type", "bilinear");
            doc.value("string", "wrap_mode", "repeat");
            doc.close("texture");
        }
    }
}

fn write_bsdf(doc: &mut xml::Doc, b: &bsdf::Bsdf, id: Option<&str>, files: &[(bsdf::Input, String)]) {
    let attrs = |ty: &'static str| -> Vec<(&'static str, String)> {
        let mut a = vec![("type", ty.to_string())];
        if let Some(id) = id {
            a.push(("id", id.to_string()));
        }
        a
    };
    let open = |doc: &mut xml::Doc, a: Vec<(&'static str, String)>| {
        let refs: Vec<(&str, &str)> = a.iter().map(|(k, v)| (*k, v.as_str())).collect();
        doc.open("bsdf", &refs);
    };
    let conductor = |doc: &mut xml::Doc, alpha: &bsdf::Input, specular: &bsdf::Input| {
        doc.value("string", "material", "none");
        doc.value("string", "distribution", "ggx");
        write_input(doc, "alpha", alpha, files);
        write_input(doc, "specular_reflectance", specular, files);
    };
    match b {
        bsdf::Bsdf::Diffuse { reflectance } => {
            open(doc, attrs("diffuse"));
            write_input(doc, "reflectance", reflectance, files);
        }
        bsdf::Bsdf::Conductor { alpha, specular } => {
            open(doc, attrs("roughconductor"));
            conductor(doc, alpha, specular);
        }
        bsdf::Bsdf::Blend { weight, reflectance, alpha, specular } => {
            open(doc, attrs("blendbsdf"));
            doc.value("float", "weight", &fmt_f(*weight));
            doc.open("bsdf", &[("type", "diffuse")]);
            write_input(doc, "reflectance", reflectance, files);
            doc.close("bsdf");
            doc.open("bsdf", &[("type", "roughconductor")]);
            conductor(doc, alpha, specular);
            doc.close("bsdf");
        }
    }
    doc.close("bsdf");
}

fn write_sensor(doc: &mut xml::Doc, scene: &Scene, posed: &PosedScene, frame: u32) {
    let cam = scene.camera_at(frame);
    // Clip planes from the scene's extent: Mitsuba's defaults (0.01, 10⁴)
    // would cut small or huge scenes; avis has no clip planes at all.
    let reach = (posed.bounds.min - cam.origin).length().max((posed.bounds.max - cam.origin).length())
        + posed.bounds.diagonal();
    let reach = if reach.is_finite() && reach > 0.0 { reach } else { 1.0 };
    doc.open("sensor", &[("type", "perspective")]);
    doc.value("string", "fov_axis", "x");
    doc.value("float", "fov", &fmt_f(cam.fov_deg));
    doc.value("float", "near_clip", &fmt_f(reach * 1e-6));
    doc.value("float", "far_clip", &fmt_f(reach * 10.0));
    doc.open("transform", &[("name", "to_world")]);
    let v = |p: glam::Vec3| format!("{}, {}, {}", fmt_f(p.x), fmt_f(p.y), fmt_f(p.z));
    // The scene's own look-at (the static values as written, a moving camera's at this frame).
    let (origin, target, up, _) =
        scene.camera.look_at(scene.frame_time(frame), scene.render.width as f32 / scene.render.height as f32);
    doc.empty("lookat", &[("origin", &v(origin)), ("target", &v(target)), ("up", &v(up))]);
    doc.close("transform");
    doc.open("sampler", &[("type", "$sampler")]);
    doc.empty("integer", &[("name", "sample_count"), ("value", "$spp")]);
    doc.empty("integer", &[("name", "seed"), ("value", "$seed")]);
    doc.close("sampler");
    doc.open("film", &[("type", "hdrfilm")]);
    doc.empty("integer", &[("name", "width"), ("value", "$resx")]);
    doc.empty("integer", &[("name", "height"), ("value", "$resy")]);
    doc.value("string", "pixel_format", "rgb");
    doc.value("string", "component_format", "float32");
    doc.empty("rfilter", &[("type", "box")]);
    doc.close("film");
    doc.close("sensor");
}

/// Channel `channel` of `texture` (index `id` in `textures`) as avis filters
/// α (log-bilinear, clamped to the pipeline's range), sampled at the
/// centres of a grid [`ALPHA_UPSAMPLE`] × finer, and the largest relative
/// difference between Mitsuba's bilinear filter of that grid and avis's α,
/// at the centre of every four samples (where linear interpolation errs most).
pub fn alpha_texture(texture: &Texture, channel: u8, textures: &[Texture], id: u32) -> (Texture, f64) {
    // The largest odd factor within both limits (1 at worst: the texture as it is).
    let most = (ALPHA_MAX_SIDE / texture.width.max(texture.height).max(1)).max(1);
    let k = ALPHA_UPSAMPLE.min(if most % 2 == 1 { most } else { most - 1 }).max(1);
    let (fw, fh) = (texture.width * k, texture.height * k);
    let param = ScalarParam::Texture { texture: id, channel };
    let (lo, hi) = crate::artifact::ALPHA_RANGE;
    let at = |u: f32, v: f32| param.alpha_at([u, v], textures).clamp(lo, hi);
    let texels: Vec<[f32; 4]> = (0..fh)
        .flat_map(|j| (0..fw).map(move |i| (i, j)))
        .map(|(i, j)| [at((i as f32 + 0.5) / fw as f32, (j as f32 + 0.5) / fh as f32); 4])
        .collect();
    let fine = Texture { name: format!("{} (alpha, {k}x)", texture.name), width: fw, height: fh, texels };
    let mut worst = 0.0f64;
    for j in 0..fh {
        for i in 0..fw {
            let (u, v) = ((i + 1) as f32 / fw as f32, (j + 1) as f32 / fh as f32);
            let mitsuba = fine.sample([u, v])[0] as f64;
            let avis = at(u, v) as f64;
            worst = worst.max((mitsuba - avis).abs() / avis);
        }
    }
    (fine, worst)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The upsampled α follows avis's log filter: exact at its samples,
    /// and within (Δ ln α)² / 8 between them on a 50 : 1 checker.
    #[test]
    fn the_alpha_texture_follows_the_log_filter() {
        let checker: Vec<[f32; 4]> = (0..16).map(|i| [if (i + i / 4) % 2 == 0 { 0.01 } else { 0.5 }; 4]).collect();
        let t = Texture { name: "c".into(), width: 4, height: 4, texels: checker };
        let (fine, err) = alpha_texture(&t, 0, std::slice::from_ref(&t), 0);
        assert_eq!((fine.width, fine.height), (60, 60));
        let param = ScalarParam::Texture { texture: 0, channel: 0 };
        let uv = [(5.0 + 0.5) / 60.0, (9.0 + 0.5) / 60.0];
        assert_eq!(fine.texels[9 * 60 + 5][0], param.alpha_at(uv, std::slice::from_ref(&t)));
        // Both axes change at a checker's corner: twice one axis's bound.
        let bound = 2.0 * (50f64.ln() / 15.0).powi(2) / 8.0 * 1.05;
        assert!(err > 1e-4 && err <= bound, "{err} against {bound}");
        // A constant texture is exact.
        let flat = Texture { name: "f".into(), width: 2, height: 2, texels: vec![[0.3; 4]; 4] };
        assert!(alpha_texture(&flat, 0, std::slice::from_ref(&flat), 0).1 < 1e-6);
    }
}
