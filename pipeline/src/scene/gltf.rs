//! glTF/GLB loading: every triangle primitive of the default scene with its
//! metallic-roughness material, and, for an object that plays a clip, the
//! [`Rig`] (hierarchy, skins, the clip) and each mesh's [`Deform`] (skin
//! influences, morph targets) that pose it per frame; a glTF camera.
//!
//! Rules (README, "Meshes"): a primitive without normals gets flat normals
//! from its (posed) triangles, as the glTF specification requires; a
//! mesh that plays no clip is posed once at the rest pose (skins at their
//! rest joints, morph targets at their default weights); skin weights are
//! normalised to sum 1 per vertex, and a vertex whose weights sum to 0
//! keeps its bind position.

use crate::artifact::{Channel, ChannelPath, Clip, Deform, Interpolation, Material, Mesh, ROOT, Rig, RigNode, Skin};
use crate::scene::error::SceneError;
use crate::scene::mesh::{flatten, validate};
use glam::{Mat4, Quat, Vec2, Vec3};
use std::collections::HashMap;

/// A clip chosen by name or by index (`animation = "Walk"` or `animation = 1`).
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(untagged)]
pub enum ClipRef {
    /// By index into the file's animations.
    Index(usize),
    /// By name.
    Name(String),
}

/// A decoded glTF file.
pub struct GltfFile {
    /// The document.
    pub doc: gltf::Document,
    /// Its buffers.
    pub buffers: Vec<gltf::buffer::Data>,
    /// Its images.
    pub images: Vec<gltf::image::Data>,
}

/// Decodes a glTF/GLB from bytes, or, with `path`, from the file (so that
/// relative buffers resolve). An `extensionsRequired` avis does not
/// implement is named in the error.
pub fn import(bytes: &[u8], path: Option<&std::path::Path>, file: &str) -> Result<GltfFile, SceneError> {
    let imported = super::contain::contain(|| match path {
        Some(p) => gltf::import(p),
        None => gltf::import_slice(bytes),
    })
    .map_err(|m| {
        SceneError::file(file, format!("cannot load glTF (the decoder failed: {m}): the file is malformed"))
    })?;
    match imported {
        Ok((doc, buffers, images)) => Ok(GltfFile { doc, buffers, images }),
        Err(e) => {
            let required = required_extensions(bytes);
            if !required.is_empty() && matches!(e, gltf::Error::Validation(_)) {
                return Err(SceneError::file(
                    file,
                    format!(
                        "the file requires the glTF extension(s) {}, which avis does not implement (it reads core glTF 2.0): export it without them",
                        required.join(", ")
                    ),
                ));
            }
            Err(SceneError::file(file, format!("cannot load glTF: {e}")))
        }
    }
}

/// The `extensionsRequired` of a glTF or GLB's JSON (empty when unreadable).
fn required_extensions(bytes: &[u8]) -> Vec<String> {
    let json: &[u8] = if bytes.starts_with(b"glTF") {
        match gltf::Glb::from_slice(bytes) {
            Ok(glb) => return required_in(&glb.json),
            Err(_) => return vec![],
        }
    } else {
        bytes
    };
    required_in(json)
}

fn required_in(json: &[u8]) -> Vec<String> {
    let Ok(v) = serde_json::from_slice::<serde_json::Value>(json) else { return vec![] };
    v.get("extensionsRequired")
        .and_then(|r| r.as_array())
        .map(|a| a.iter().filter_map(|x| x.as_str().map(str::to_string)).collect())
        .unwrap_or_default()
}

/// What [`load`] returns.
pub struct Loaded {
    /// One mesh per triangle primitive instance.
    pub meshes: Vec<Mesh>,
    /// The file's materials.
    pub materials: Vec<Material>,
    /// The rig, when a clip was chosen (meshes' `deform` refer to it as `rig_index`).
    pub rig: Option<Rig>,
}

/// Loads the meshes of `g`'s default scene. With `clip`, they keep their
/// [`Deform`] (index `rig_index` into the scene's rigs) and the rig plays
/// the clip at `speed`; without, they are posed once at the rest pose.
pub fn load(
    g: &GltfFile,
    file: &str,
    material_base: u32,
    clip: Option<(&ClipRef, f32)>,
    rig_index: u32,
    push_texture: &mut dyn FnMut(&gltf::image::Data, String, bool) -> Result<u32, SceneError>,
) -> Result<Loaded, SceneError> {
    // The gltf crate's readers panic on some malformed files: contained.
    super::contain::contain(|| load_unguarded(g, file, material_base, clip, rig_index, push_texture)).map_err(|m| {
        SceneError::file(file, format!("cannot read glTF (the decoder failed: {m}): the file is malformed"))
    })?
}

fn load_unguarded(
    g: &GltfFile,
    file: &str,
    material_base: u32,
    clip: Option<(&ClipRef, f32)>,
    rig_index: u32,
    push_texture: &mut dyn FnMut(&gltf::image::Data, String, bool) -> Result<u32, SceneError>,
) -> Result<Loaded, SceneError> {
    let materials = load_materials(g, file, push_texture)?;
    let mut rig = rig_of(g, file)?;
    if let Some((c, speed)) = clip {
        rig.clip = Some(load_clip(g, file, &rig, c, speed)?);
    }
    let scene = g
        .doc
        .default_scene()
        .or_else(|| g.doc.scenes().next())
        .ok_or_else(|| SceneError::file(file, "the glTF file has no scene"))?;
    let mut meshes = Vec::new();
    let mut stack: Vec<gltf::Node<'_>> = scene.nodes().collect();
    let mut order = Vec::new();
    while let Some(node) = stack.pop() {
        order.push(node.clone());
        stack.extend(node.children());
    }
    let rest_rig = Rig { clip: None, ..rig.clone() };
    let rest_pose = rest_rig.pose(0.0);
    for node in order {
        let Some(gm) = node.mesh() else { continue };
        for (pi, prim) in gm.primitives().enumerate() {
            if prim.mode() != gltf::mesh::Mode::Triangles {
                continue;
            }
            let name = format!("{file}#mesh{}.{pi}", gm.index());
            let (mut mesh, mut deform) = load_primitive(g, file, &name, &node, &prim, material_base, rig_index)?;
            if clip.is_none() {
                // Posed once at rest: the mesh becomes rigid.
                let (p, n) = deform.apply(&rest_rig, &rest_pose, &mesh.positions, &mesh.normals, &mesh.indices);
                mesh.positions = p;
                mesh.normals = n;
                if deform.flat {
                    flatten(&mut mesh);
                }
                mesh.deform = None;
            } else {
                if deform.flat {
                    split_deform(&mut mesh, &mut deform);
                }
                mesh.deform = Some(deform);
            }
            validate(&mesh, file)?;
            meshes.push(mesh);
        }
    }
    if meshes.is_empty() {
        return Err(SceneError::file(file, "the glTF file has no triangle meshes"));
    }
    Ok(Loaded { meshes, materials, rig: clip.is_some().then_some(rig) })
}

fn load_materials(
    g: &GltfFile,
    file: &str,
    push_texture: &mut dyn FnMut(&gltf::image::Data, String, bool) -> Result<u32, SceneError>,
) -> Result<Vec<Material>, SceneError> {
    let mut materials = Vec::new();
    let mut texture_ids: HashMap<(usize, bool), u32> = HashMap::new();
    for (mi, m) in g.doc.materials().enumerate() {
        let pbr = m.pbr_metallic_roughness();
        let mut tex = |index: usize, srgb: bool| -> Result<u32, SceneError> {
            if let Some(&id) = texture_ids.get(&(index, srgb)) {
                return Ok(id);
            }
            let data = g
                .images
                .get(index)
                .ok_or_else(|| SceneError::file(file, format!("material {mi}: image {index} is missing")))?;
            let id = push_texture(data, format!("{file}#image{index}"), srgb)?;
            texture_ids.insert((index, srgb), id);
            Ok(id)
        };
        let base_texture = match pbr.base_color_texture() {
            Some(t) => Some(tex(t.texture().source().index(), true)?),
            None => None,
        };
        let mr_texture = match pbr.metallic_roughness_texture() {
            Some(t) => Some(tex(t.texture().source().index(), false)?),
            None => None,
        };
        let b = pbr.base_color_factor();
        materials.push(Material::MetallicRoughness {
            name: m.name().map(str::to_string).unwrap_or_else(|| format!("{file}#material{mi}")),
            base_color: [b[0], b[1], b[2]],
            base_texture,
            metallic: pbr.metallic_factor(),
            roughness: pbr.roughness_factor(),
            mr_texture,
        });
    }
    Ok(materials)
}

/// The file's node hierarchy and skins (no clip yet).
fn rig_of(g: &GltfFile, file: &str) -> Result<Rig, SceneError> {
    let count = g.doc.nodes().len();
    let mut parent = vec![ROOT; count];
    for n in g.doc.nodes() {
        for c in n.children() {
            if parent[c.index()] != ROOT || c.index() == n.index() {
                return Err(SceneError::file(
                    file,
                    format!("node {} has two parents (or is its own child): glTF nodes form a tree", c.index()),
                ));
            }
            parent[c.index()] = n.index() as u32;
        }
    }
    // A cycle has no root: walking up from any of its nodes never ends.
    for start in 0..count {
        let (mut at, mut steps) = (start, 0);
        while parent[at] != ROOT {
            at = parent[at] as usize;
            steps += 1;
            if steps > count {
                return Err(SceneError::file(file, format!("the node hierarchy has a cycle through node {start}")));
            }
        }
    }
    let nodes = g
        .doc
        .nodes()
        .map(|n| {
            let (t, r, s) = n.transform().decomposed();
            let weights = n
                .weights()
                .map(<[f32]>::to_vec)
                .or_else(|| n.mesh().and_then(|m| m.weights().map(<[f32]>::to_vec)))
                .unwrap_or_default();
            RigNode {
                name: n.name().map(str::to_string).unwrap_or_else(|| format!("node {}", n.index())),
                parent: parent[n.index()],
                matrix: Mat4::from_cols_array_2d(&n.transform().matrix()),
                translation: Vec3::from(t),
                rotation: Quat::from_array(r).normalize(),
                scale: Vec3::from(s),
                weights,
            }
        })
        .collect();
    let mut skins = Vec::new();
    for skin in g.doc.skins() {
        let joints: Vec<u32> = skin.joints().map(|j| j.index() as u32).collect();
        let reader = skin.reader(|b| g.buffers.get(b.index()).map(|d| &d.0[..]));
        let inverse_bind: Vec<Mat4> = match reader.read_inverse_bind_matrices() {
            Some(m) => m.map(|m| Mat4::from_cols_array_2d(&m)).collect(),
            None => vec![Mat4::IDENTITY; joints.len()],
        };
        if inverse_bind.len() != joints.len() {
            return Err(SceneError::file(
                file,
                format!(
                    "skin {}: {} inverse bind matrices for {} joints (they must match)",
                    skin.index(),
                    inverse_bind.len(),
                    joints.len()
                ),
            ));
        }
        if inverse_bind.iter().any(|m| !m.is_finite()) {
            return Err(SceneError::file(file, format!("skin {}: a non-finite inverse bind matrix", skin.index())));
        }
        skins.push(Skin { joints, inverse_bind });
    }
    Ok(Rig { file: file.into(), nodes, skins, clip: None })
}

/// The names of a file's clips, for messages.
fn clip_names(g: &GltfFile) -> String {
    let names: Vec<String> =
        g.doc.animations().map(|a| format!("{} \"{}\"", a.index(), a.name().unwrap_or(""))).collect();
    if names.is_empty() { "the file has no animations".into() } else { format!("the file has {}", names.join(", ")) }
}

fn load_clip(g: &GltfFile, file: &str, rig: &Rig, c: &ClipRef, speed: f32) -> Result<Clip, SceneError> {
    let anim = match c {
        ClipRef::Index(i) => g.doc.animations().nth(*i),
        ClipRef::Name(n) => g.doc.animations().find(|a| a.name() == Some(n.as_str())),
    }
    .ok_or_else(|| {
        let what = match c {
            ClipRef::Index(i) => format!("animation {i}"),
            ClipRef::Name(n) => format!("animation \"{n}\""),
        };
        SceneError::file(file, format!("no {what}: {}", clip_names(g)))
    })?;
    let name = anim.name().map(str::to_string).unwrap_or_else(|| format!("animation {}", anim.index()));
    // The gltf crate does not check a channel's target node and sampler
    // indices (and panics on a bad one): check them in the JSON first.
    let raw = &g.doc.as_json().animations[anim.index()];
    for (ci, c) in raw.channels.iter().enumerate() {
        if c.target.node.value() >= g.doc.nodes().len() || c.sampler.value() >= raw.samplers.len() {
            return Err(SceneError::file(
                file,
                format!(
                    "{name}, channel {ci}: target node {} or sampler {} does not exist ({} nodes, {} samplers)",
                    c.target.node.value(),
                    c.sampler.value(),
                    g.doc.nodes().len(),
                    raw.samplers.len()
                ),
            ));
        }
    }
    let mut channels = Vec::new();
    let mut duration = 0.0f32;
    for (ci, ch) in anim.channels().enumerate() {
        let at = |m: String| SceneError::file(file, format!("{name}, channel {ci}: {m}"));
        let reader = ch.reader(|b| g.buffers.get(b.index()).map(|d| &d.0[..]));
        let times: Vec<f32> =
            reader.read_inputs().ok_or_else(|| at("its input times cannot be read".into()))?.collect();
        if times.is_empty() || times.iter().any(|t| !t.is_finite()) || times.windows(2).any(|w| w[1] <= w[0]) {
            return Err(at("its key times must be finite and strictly increasing".into()));
        }
        use gltf::animation::util::ReadOutputs;
        let (path, values): (ChannelPath, Vec<f32>) =
            match reader.read_outputs().ok_or_else(|| at("its output values cannot be read".into()))? {
                ReadOutputs::Translations(v) => (ChannelPath::Translation, v.flatten().collect()),
                ReadOutputs::Rotations(v) => (ChannelPath::Rotation, v.into_f32().flatten().collect()),
                ReadOutputs::Scales(v) => (ChannelPath::Scale, v.flatten().collect()),
                ReadOutputs::MorphTargetWeights(v) => (ChannelPath::Weights, v.into_f32().collect()),
            };
        let interpolation = match ch.sampler().interpolation() {
            gltf::animation::Interpolation::Step => Interpolation::Step,
            gltf::animation::Interpolation::Linear => Interpolation::Linear,
            gltf::animation::Interpolation::CubicSpline => Interpolation::CubicSpline,
        };
        let per_key = times.len() * if interpolation == Interpolation::CubicSpline { 3 } else { 1 };
        let node = ch.target().node().index();
        let width = match path {
            ChannelPath::Translation | ChannelPath::Scale => 3,
            ChannelPath::Rotation => 4,
            ChannelPath::Weights => {
                let targets = g
                    .doc
                    .nodes()
                    .nth(node)
                    .and_then(|n| n.mesh())
                    .map_or(0, |m| m.primitives().map(|p| p.morph_targets().len()).max().unwrap_or(0));
                if targets == 0 {
                    return Err(at(format!(
                        "animates the morph weights of {}, whose mesh has no morph targets",
                        rig.nodes[node].name
                    )));
                }
                targets
            }
        };
        if values.len() != per_key * width {
            return Err(at(format!(
                "{} output values for {} keys of {width} component(s){}: they must match",
                values.len(),
                times.len(),
                if interpolation == Interpolation::CubicSpline { " (× 3 for CUBICSPLINE)" } else { "" }
            )));
        }
        if values.iter().any(|v| !v.is_finite()) {
            return Err(at("a non-finite output value".into()));
        }
        duration = duration.max(*times.last().unwrap_or(&0.0));
        channels.push(Channel { node: node as u32, path, interpolation, times, values, width: width as u32 });
    }
    Ok(Clip { name, channels, duration, speed })
}

fn load_primitive(
    g: &GltfFile,
    file: &str,
    name: &str,
    node: &gltf::Node<'_>,
    prim: &gltf::Primitive<'_>,
    material_base: u32,
    rig_index: u32,
) -> Result<(Mesh, Deform), SceneError> {
    let at = |m: String| SceneError::file(file, format!("{name}: {m}"));
    let reader = prim.reader(|b| g.buffers.get(b.index()).map(|d| &d.0[..]));
    let positions: Vec<Vec3> = reader
        .read_positions()
        .ok_or_else(|| at("no POSITION attribute (or its accessor cannot be read)".into()))?
        .map(Vec3::from)
        .collect();
    let count = positions.len();
    let indices: Vec<u32> = match reader.read_indices() {
        Some(i) => i.into_u32().collect(),
        None => (0..count as u32).collect(),
    };
    if !indices.len().is_multiple_of(3) {
        return Err(at(format!("index count {} is not a multiple of 3", indices.len())));
    }
    let indices: Vec<[u32; 3]> = indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect();
    let uvs: Vec<Vec2> = reader.read_tex_coords(0).map(|t| t.into_f32().map(Vec2::from).collect()).unwrap_or_default();
    let normals: Option<Vec<Vec3>> = reader.read_normals().map(|n| n.map(Vec3::from).collect());
    let flat = !matches!(&normals, Some(n) if n.len() == count);
    let mut mesh = Mesh {
        name: name.into(),
        normals: if flat { vec![Vec3::Y; count] } else { normals.unwrap_or_default() },
        positions,
        uvs: if uvs.len() == count { uvs } else { vec![] },
        indices,
        material: prim.material().index().map(|i| material_base + i as u32),
        deform: None,
    };
    validate(&mesh, file)?;
    // Morph targets.
    let mut morph_positions = Vec::new();
    let mut morph_normals = Vec::new();
    for (k, (p, n, _)) in reader.read_morph_targets().enumerate() {
        let p: Vec<Vec3> = p.map(|p| p.map(Vec3::from).collect()).unwrap_or_else(|| vec![Vec3::ZERO; count]);
        let n: Vec<Vec3> = n.map(|n| n.map(Vec3::from).collect()).unwrap_or_default();
        if p.len() != count || (!n.is_empty() && n.len() != count) {
            return Err(at(format!(
                "morph target {k} has {} positions and {} normals for {count} vertices (each must have one per vertex)",
                p.len(),
                n.len()
            )));
        }
        if p.iter().chain(&n).any(|v| !v.is_finite()) {
            return Err(at(format!("morph target {k} has a non-finite delta")));
        }
        morph_positions.push(p);
        morph_normals.push(if flat { vec![] } else { n });
    }
    // Skin influences, all JOINTS_n / WEIGHTS_n sets.
    let skin = node.skin();
    let mut joints: Vec<Vec<[u16; 4]>> = Vec::new();
    let mut weights: Vec<Vec<[f32; 4]>> = Vec::new();
    if skin.is_some() {
        for set in 0.. {
            match (reader.read_joints(set), reader.read_weights(set)) {
                (None, None) => break,
                (Some(j), Some(w)) => {
                    joints.push(j.into_u16().collect());
                    weights.push(w.into_f32().collect());
                }
                _ => return Err(at(format!("JOINTS_{set} and WEIGHTS_{set} must come together"))),
            }
        }
        if joints.is_empty() {
            return Err(at("its node has a skin but the primitive has no JOINTS_0 / WEIGHTS_0".into()));
        }
    }
    let sets = joints.len();
    let joint_count = skin.as_ref().map_or(0, |s| s.joints().len());
    let mut flat_joints = Vec::with_capacity(count * 4 * sets);
    let mut flat_weights = Vec::with_capacity(count * 4 * sets);
    for v in 0..count {
        let mut sum = 0.0f32;
        let start = flat_weights.len();
        for s in 0..sets {
            let (j, w) = (joints[s].get(v), weights[s].get(v));
            let (Some(j), Some(w)) = (j, w) else {
                return Err(at(format!("JOINTS_{s} / WEIGHTS_{s} have fewer entries than the {count} vertices")));
            };
            for c in 0..4 {
                if !(w[c].is_finite() && w[c] >= 0.0) {
                    return Err(at(format!("vertex {v}: weight {} of WEIGHTS_{s} is negative or not finite", w[c])));
                }
                if w[c] > 0.0 && j[c] as usize >= joint_count {
                    return Err(at(format!(
                        "vertex {v}: joint {} of JOINTS_{s} is past the skin's {joint_count} joints",
                        j[c]
                    )));
                }
                sum += w[c];
                flat_joints.push(if (j[c] as usize) < joint_count { j[c] } else { 0 });
                flat_weights.push(w[c]);
            }
        }
        let scale = if sum > 0.0 { 1.0 / sum } else { 0.0 };
        flat_weights[start..].iter_mut().for_each(|w| *w *= scale);
    }
    let deform = Deform {
        rig: rig_index,
        node: node.index() as u32,
        skin: skin.map(|s| s.index() as u32),
        influences: 4 * sets as u32,
        joints: flat_joints,
        weights: flat_weights,
        morph_positions,
        morph_normals,
        flat,
    };
    mesh.deform = None;
    Ok((mesh, deform))
}

/// Splits a flat-shaded deforming mesh so that no vertex is shared (each
/// triangle's normal is its own), copying the per-vertex deform data.
fn split_deform(mesh: &mut Mesh, d: &mut Deform) {
    let order: Vec<usize> = mesh.indices.iter().flat_map(|t| t.map(|i| i as usize)).collect();
    let pick = |v: &Vec<Vec3>| order.iter().map(|&i| v[i]).collect::<Vec<_>>();
    d.morph_positions = d.morph_positions.iter().map(pick).collect();
    let k = d.influences as usize;
    d.joints = order.iter().flat_map(|&i| d.joints[i * k..(i + 1) * k].to_vec()).collect();
    d.weights = order.iter().flat_map(|&i| d.weights[i * k..(i + 1) * k].to_vec()).collect();
    flatten(mesh);
}

/// A camera taken from a glTF node: its rig (playing the node's clip, if
/// one was chosen) and its vertical field of view.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GltfCamera {
    /// The file's hierarchy and clip.
    pub rig: Rig,
    /// The camera's node.
    pub node: u32,
    /// Vertical field of view in radians (`perspective.yfov`).
    pub yfov: f32,
}

impl GltfCamera {
    /// Origin, forward, up and horizontal fov (degrees) at scene time `t`
    /// for an image of aspect `width / height`: glTF cameras look down
    /// their node's −Z with +Y up.
    pub fn at(&self, t: f32, aspect: f32) -> (Vec3, Vec3, Vec3, f32) {
        let m = self.rig.pose(t).world[self.node as usize];
        let origin = m.transform_point3(Vec3::ZERO);
        let forward = m.transform_vector3(-Vec3::Z).normalize_or(-Vec3::Z);
        let up = m.transform_vector3(Vec3::Y).normalize_or(Vec3::Y);
        let hfov = 2.0 * ((0.5 * self.yfov).tan() * aspect).atan();
        (origin, forward, up, hfov.to_degrees())
    }
}

/// The camera of node `node_name` in `g`.
pub fn load_camera(
    g: &GltfFile,
    file: &str,
    node_name: &str,
    clip: Option<(&ClipRef, f32)>,
) -> Result<GltfCamera, SceneError> {
    super::contain::contain(|| load_camera_unguarded(g, file, node_name, clip)).map_err(|m| {
        SceneError::file(file, format!("cannot read glTF (the decoder failed: {m}): the file is malformed"))
    })?
}

fn load_camera_unguarded(
    g: &GltfFile,
    file: &str,
    node_name: &str,
    clip: Option<(&ClipRef, f32)>,
) -> Result<GltfCamera, SceneError> {
    let cameras: Vec<String> =
        g.doc.nodes().filter(|n| n.camera().is_some()).map(|n| format!("\"{}\"", n.name().unwrap_or(""))).collect();
    let node = g.doc.nodes().find(|n| n.name() == Some(node_name)).ok_or_else(|| {
        SceneError::file(
            file,
            format!(
                "no node named \"{node_name}\" (nodes with a camera: {})",
                if cameras.is_empty() { "none".into() } else { cameras.join(", ") }
            ),
        )
    })?;
    let cam = node.camera().ok_or_else(|| SceneError::file(file, format!("node \"{node_name}\" has no camera")))?;
    let yfov = match cam.projection() {
        gltf::camera::Projection::Perspective(p) => p.yfov(),
        gltf::camera::Projection::Orthographic(_) => {
            return Err(SceneError::file(
                file,
                format!(
                    "node \"{node_name}\"'s camera is orthographic: avis renders pinhole (perspective) cameras only"
                ),
            ));
        }
    };
    if !(yfov.is_finite() && yfov > 0.0 && yfov < std::f32::consts::PI) {
        return Err(SceneError::file(file, format!("node \"{node_name}\": yfov {yfov} must lie in (0, π)")));
    }
    let mut rig = rig_of(g, file)?;
    if let Some((c, speed)) = clip {
        rig.clip = Some(load_clip(g, file, &rig, c, speed)?);
    }
    Ok(GltfCamera { rig, node: node.index() as u32, yfov })
}
