//! `avis export`: an artifact file as JSON (any kind, for Python), EXR (the
//! image-like kinds, for an image viewer), NPY (the array-like kinds, for
//! numpy) or PLY (point sets and meshes, for a point-cloud viewer).

use crate::artifact::{AnyArtifact, EnvironmentMap, LightingSg, MapLayout};
use crate::file_error::{FileError, write_file};
use crate::image_io;
use std::path::Path;

/// Export formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// serde JSON of the whole artifact.
    Json,
    /// OpenEXR, float RGB.
    Exr,
    /// numpy `.npy`.
    Npy,
    /// Stanford PLY (ASCII).
    Ply,
}

impl Format {
    /// The usual file extension.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Json => "json",
            Format::Exr => "exr",
            Format::Npy => "npy",
            Format::Ply => "ply",
        }
    }
}

/// What each kind exports to, for error messages and `--help`.
pub const SUPPORT: &str = "json: every artifact; exr: Image, EnvironmentMap, LightingSg (reconstruction at the fitted map's size), \
VisibilityMaps and Ssdf (maps tiled in a grid); npy: Image and EnvironmentMap [H, W, 3] f32, VisibilityMaps [N, Nθ, Nφ] u8, \
Ssdf [N, Nθ, Nφ] f32, SampleSet [N, 9] f32 (x y z nx ny nz level object parent), LightingSg [L, 7] f32 (axis, λ, μ); \
ply: SampleSet (points with normal, level, object, parent), PosedScene (triangle mesh)";

/// Writes `artifact` to `out` in `format`; errors say which formats fit instead.
pub fn export(artifact: &AnyArtifact, format: Format, out: &Path) -> Result<(), FileError> {
    let unsupported = || {
        FileError::Unsupported(format!(
            "a {} artifact has no {} form ({SUPPORT})",
            artifact.kind().name(),
            format.extension()
        ))
    };
    match format {
        Format::Json => {
            let text = serde_json::to_string_pretty(&artifact.to_json())
                .map_err(|e| FileError::Encode { format: "JSON", message: e.to_string() }.at(out))?;
            write_file(out, text.as_bytes())
        }
        Format::Exr => match artifact {
            AnyArtifact::Image(img) => image_io::write_image_exr(out, img),
            AnyArtifact::EnvironmentMap(m) => {
                let w = m.width as usize;
                image_io::write_exr(out, m.width, m.height, |x, y| m.texels[y * w + x])
            }
            AnyArtifact::LightingSg(sg) => write_sg_reconstruction(out, sg),
            AnyArtifact::VisibilityMaps(v) => {
                write_atlas(out, &v.layout, v.map_count, |m, t| if v.visible(m, t) { 1.0 } else { 0.0 })
            }
            AnyArtifact::Ssdf(s) => write_atlas(out, &s.layout, s.map_count, |m, t| s.map(m)[t]),
            _ => Err(unsupported()),
        },
        Format::Npy => {
            let (shape, data): (Vec<u64>, NpyData) = match artifact {
                AnyArtifact::Image(i) => (
                    vec![i.height as u64, i.width as u64, 3],
                    NpyData::F32(i.pixels.iter().flatten().copied().collect()),
                ),
                AnyArtifact::EnvironmentMap(m) => (
                    vec![m.height as u64, m.width as u64, 3],
                    NpyData::F32(m.texels.iter().flatten().copied().collect()),
                ),
                AnyArtifact::Ssdf(s) => (
                    vec![s.map_count as u64, s.layout.n_theta as u64, s.layout.n_phi as u64],
                    NpyData::F32(s.values.clone()),
                ),
                AnyArtifact::VisibilityMaps(v) => {
                    let n = v.layout.texels();
                    let bits =
                        (0..v.map_count as usize).flat_map(|m| (0..n).map(move |t| v.visible(m, t) as u8)).collect();
                    (vec![v.map_count as u64, v.layout.n_theta as u64, v.layout.n_phi as u64], NpyData::U8(bits))
                }
                AnyArtifact::SampleSet(s) => {
                    let rows = s.samples.iter().flat_map(|p| {
                        let parent = if p.parent == crate::artifact::NO_PARENT { -1.0 } else { p.parent as f32 };
                        [
                            p.position.x,
                            p.position.y,
                            p.position.z,
                            p.normal.x,
                            p.normal.y,
                            p.normal.z,
                            p.level as f32,
                            p.object as f32,
                            parent,
                        ]
                    });
                    (vec![s.samples.len() as u64, 9], NpyData::F32(rows.collect()))
                }
                AnyArtifact::LightingSg(sg) => {
                    let rows = sg.lobes.iter().flat_map(|l| {
                        [l.axis.x, l.axis.y, l.axis.z, l.sharpness, l.amplitude[0], l.amplitude[1], l.amplitude[2]]
                    });
                    (vec![sg.lobes.len() as u64, 7], NpyData::F32(rows.collect()))
                }
                _ => return Err(unsupported()),
            };
            write_npy(out, &shape, data)
        }
        Format::Ply => match artifact {
            AnyArtifact::SampleSet(s) => ply::write_samples(out, s),
            AnyArtifact::PosedScene(p) => ply::write_mesh(out, p),
            _ => Err(unsupported()),
        },
    }
}

enum NpyData {
    F32(Vec<f32>),
    U8(Vec<u8>),
}

fn write_npy(out: &Path, shape: &[u64], data: NpyData) -> Result<(), FileError> {
    use npyz::WriterBuilder;
    let mut bytes = Vec::new();
    let res = match data {
        NpyData::F32(v) => {
            npyz::WriteOptions::new().default_dtype().shape(shape).writer(&mut bytes).begin_nd().and_then(|mut w| {
                w.extend(v)?;
                w.finish()
            })
        }
        NpyData::U8(v) => {
            npyz::WriteOptions::new().default_dtype().shape(shape).writer(&mut bytes).begin_nd().and_then(|mut w| {
                w.extend(v)?;
                w.finish()
            })
        }
    };
    res.map_err(|e| FileError::Encode { format: "NPY", message: e.to_string() }.at(out))?;
    write_file(out, &bytes)
}

/// The SG reconstruction, in map space, at the fitted map's size and texel centres.
fn write_sg_reconstruction(out: &Path, sg: &LightingSg) -> Result<(), FileError> {
    let (w, h) = (sg.source_width.max(2), sg.source_height.max(1));
    let probe = EnvironmentMap { width: w, height: h, texels: vec![], source: String::new(), clamped_texels: 0 };
    image_io::write_exr(out, w, h, |x, y| sg.radiance(probe.texel_direction(x as u32, y as u32)))
}

/// Maps tiled in a near-square grid, each Nφ wide and Nθ high (θ = 0 at the top).
fn write_atlas(
    out: &Path,
    layout: &MapLayout,
    count: u32,
    value: impl Fn(usize, usize) -> f32 + Sync,
) -> Result<(), FileError> {
    if count == 0 {
        return Err(FileError::Unsupported("the artifact holds no maps".into()));
    }
    let cols = (count as f64).sqrt().ceil() as u32;
    let rows = count.div_ceil(cols);
    let (nw, nh) = (layout.n_phi, layout.n_theta);
    image_io::write_exr(out, cols * nw, rows * nh, |x, y| {
        let (cx, cy) = (x as u32 / nw, y as u32 / nh);
        let m = cy * cols + cx;
        if m >= count {
            return [0.0; 3];
        }
        let t = ((y as u32 % nh) * nw + x as u32 % nw) as usize;
        [value(m as usize, t); 3]
    })
}

mod ply {
    use crate::artifact::{NO_PARENT, PosedScene, SampleSet};
    use crate::file_error::FileError;
    use ply_rs_bw::ply::{
        Addable, DefaultElement, ElementDef, Encoding, Ply, Property, PropertyDef, PropertyType, ScalarType,
    };
    use std::path::Path;

    fn element(name: &str, props: &[(&str, PropertyType)]) -> ElementDef {
        let mut e = ElementDef::new(name.to_string());
        for (p, t) in props {
            e.properties.add(PropertyDef::new(p.to_string(), t.clone()));
        }
        e
    }

    fn write(out: &Path, ply: &mut Ply<DefaultElement>) -> Result<(), FileError> {
        let mut bytes = Vec::new();
        ply_rs_bw::writer::Writer::new()
            .write_ply(&mut bytes, ply)
            .map_err(|e| FileError::Encode { format: "PLY", message: e.to_string() }.at(out))?;
        crate::file_error::write_file(out, &bytes)
    }

    fn new_ply(comment: &str) -> Ply<DefaultElement> {
        let mut ply = Ply::<DefaultElement>::new();
        ply.header.encoding = Encoding::Ascii;
        ply.header.comments.push(comment.to_string());
        ply
    }

    /// Samples as points with normal, level, object and parent (−1 for level 1).
    pub fn write_samples(out: &Path, s: &SampleSet) -> Result<(), FileError> {
        let f = || PropertyType::Scalar(ScalarType::Float);
        let i = || PropertyType::Scalar(ScalarType::Int);
        let mut ply = new_ply("avis SampleSet");
        ply.header.elements.add(element(
            "vertex",
            &[
                ("x", f()),
                ("y", f()),
                ("z", f()),
                ("nx", f()),
                ("ny", f()),
                ("nz", f()),
                ("level", i()),
                ("object", i()),
                ("parent", i()),
            ],
        ));
        let verts = s
            .samples
            .iter()
            .map(|p| {
                let mut e = DefaultElement::new();
                for (k, v) in [
                    ("x", p.position.x),
                    ("y", p.position.y),
                    ("z", p.position.z),
                    ("nx", p.normal.x),
                    ("ny", p.normal.y),
                    ("nz", p.normal.z),
                ] {
                    e.insert(k.into(), Property::Float(v));
                }
                e.insert("level".into(), Property::Int(p.level as i32));
                e.insert("object".into(), Property::Int(p.object as i32));
                e.insert("parent".into(), Property::Int(if p.parent == NO_PARENT { -1 } else { p.parent as i32 }));
                e
            })
            .collect();
        ply.payload.insert("vertex".into(), verts);
        write(out, &mut ply)
    }

    /// The posed scene's triangles, all objects merged.
    pub fn write_mesh(out: &Path, scene: &PosedScene) -> Result<(), FileError> {
        let f = || PropertyType::Scalar(ScalarType::Float);
        let mut ply = new_ply("avis PosedScene");
        ply.header
            .elements
            .add(element("vertex", &[("x", f()), ("y", f()), ("z", f()), ("nx", f()), ("ny", f()), ("nz", f())]));
        ply.header
            .elements
            .add(element("face", &[("vertex_indices", PropertyType::List(ScalarType::UChar, ScalarType::Int))]));
        let (mut verts, mut faces) = (Vec::new(), Vec::new());
        for o in &scene.objects {
            let base = verts.len() as i32;
            for (p, n) in o.positions.iter().zip(&o.normals) {
                let mut e = DefaultElement::new();
                for (k, v) in [("x", p.x), ("y", p.y), ("z", p.z), ("nx", n.x), ("ny", n.y), ("nz", n.z)] {
                    e.insert(k.into(), Property::Float(v));
                }
                verts.push(e);
            }
            for t in &o.indices {
                let mut e = DefaultElement::new();
                e.insert("vertex_indices".into(), Property::ListInt(t.iter().map(|&i| base + i as i32).collect()));
                faces.push(e);
            }
        }
        ply.payload.insert("vertex".into(), verts);
        ply.payload.insert("face".into(), faces);
        write(out, &mut ply)
    }
}
