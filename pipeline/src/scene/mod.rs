//! The scene model and its loaders (ARCHITECTURE §7): the TOML file, meshes
//! (OBJ, glTF/GLB), the environment map, textures, transforms and keyframes.
//!
//! [`load_scene`] reads a scene file and everything it references, checks
//! every value, and returns a [`Scene`]: the source artifacts of the DAG
//! (the un-posed [`SceneAsset`] and the [`EnvironmentMap`]) plus the render
//! settings the planner needs. Every error names the file and, for the
//! scene file, the line and key.

mod camera;
pub mod contain;
mod envmap;
mod error;
mod file;
pub mod generate;
pub mod gltf;
mod mesh;
pub mod overrides;
pub mod pose;
mod resources;

pub use camera::{CameraError, CameraKey, CameraSettings};
pub use envmap::load_environment;
pub use error::SceneError;
pub use file::{QualityOverrides, SceneFile};
pub use mesh::{load_obj, load_obj_with, load_ply, smooth_normals};
pub use overrides::{Override, OverrideError};
pub use resources::{EmbeddedResources, FsResources, Resources};

use crate::artifact::{
    Camera, ColorParam, EnvTransform, EnvironmentMap, Fresnel, Keyframe, Material, ObjectDesc, ScalarParam, SceneAsset,
    Texture, Trs,
};
use crate::file_error::FileError;
use file::{ColorValue, KeyLines, ScalarValue};
use glam::Vec3;
use std::collections::HashMap;
use std::path::Path;

/// The quality preset names (ARCHITECTURE §7).
pub use crate::quality::QUALITY_PRESETS;

/// `[render]` after defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderSettings {
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
    /// aa override (None: the preset's).
    pub aa: Option<u32>,
    /// Shadows on.
    pub shadows: bool,
    /// Preset name.
    pub quality: String,
    /// Frame count.
    pub frames: u32,
    /// Frames per second.
    pub fps: f32,
}

/// A loaded scene.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The scene file, for messages and manifests.
    pub file: String,
    /// Render settings.
    pub render: RenderSettings,
    /// `[quality]` overrides.
    pub quality: QualityOverrides,
    /// Camera settings.
    pub camera: CameraSettings,
    /// Meshes, materials, textures, objects.
    pub asset: SceneAsset,
    /// The environment map's texels.
    pub environment: EnvironmentMap,
    /// A rotating map's keys (empty: the map's rotation is
    /// `asset.environment.rotate_y_deg` at every frame).
    pub environment_keys: Vec<EnvironmentKey>,
}

/// One key of a rotating environment map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnvironmentKey {
    /// Time in seconds.
    pub t: f32,
    /// Rotation about +Y in degrees.
    pub rotate_y_deg: f32,
}

impl Scene {
    /// Whether the environment map rotates over time.
    pub fn environment_rotates(&self) -> bool {
        !self.environment_keys.is_empty()
    }

    /// The map's rotation about +Y at time `t`: linear between keys, held
    /// before the first and after the last.
    pub fn environment_rotation_at(&self, t: f32) -> f32 {
        let keys = &self.environment_keys;
        let Some(first) = keys.first() else { return self.asset.environment.rotate_y_deg };
        if t <= first.t {
            return first.rotate_y_deg;
        }
        for w in keys.windows(2) {
            if t <= w[1].t {
                let s = (t - w[0].t) / (w[1].t - w[0].t);
                return w[0].rotate_y_deg + (w[1].rotate_y_deg - w[0].rotate_y_deg) * s;
            }
        }
        keys[keys.len() - 1].rotate_y_deg
    }

    /// The camera of frame `frame` (every frame's is checked on load; a
    /// frame past the scene's falls back to frame 0's).
    pub fn camera_at(&self, frame: u32) -> Camera {
        let (w, h) = (self.render.width, self.render.height);
        self.camera
            .camera(self.frame_time(frame), w, h)
            .or_else(|_| self.camera.camera(0.0, w, h))
            .expect("frame 0's camera is checked on load")
    }

    /// Whether the camera moves (keyframes, or an animated glTF camera node).
    pub fn camera_moves(&self) -> bool {
        self.camera.moves()
    }

    /// The time of frame `frame` in seconds (frame / fps).
    pub fn frame_time(&self, frame: u32) -> f32 {
        frame as f32 / self.render.fps
    }

    /// The scene posed at frame `frame`: the objects at its time and the
    /// map at its rotation (what the planner's `pose_scene` node of that
    /// frame outputs).
    pub fn posed_at(&self, frame: u32) -> crate::artifact::PosedScene {
        let t = self.frame_time(frame);
        let mut posed = pose::pose(&self.asset, t);
        if self.environment_rotates() {
            posed.environment.rotate_y_deg = self.environment_rotation_at(t);
        }
        posed
    }

    /// A digest of what the scene renders — its assets, map texels,
    /// settings and camera — with every name and path left out, so that
    /// the same scene read from another folder or machine has the same
    /// digest (the EXR metadata of shards compared byte for byte).
    pub fn content_digest(&self) -> crate::Digest {
        let mut asset = self.asset.clone();
        asset.meshes.iter_mut().for_each(|m| m.name.clear());
        asset.objects.iter_mut().for_each(|o| o.name.clear());
        asset.textures.iter_mut().for_each(|t| t.name.clear());
        asset.rigs.iter_mut().for_each(|r| r.file.clear());
        for m in &mut asset.materials {
            match m {
                Material::Avis { name, .. } | Material::MetallicRoughness { name, .. } => name.clear(),
            }
        }
        let mut env = self.environment.clone();
        env.source.clear();
        let mut camera = self.camera.clone();
        if let Some(g) = camera.gltf.as_mut() {
            g.rig.file.clear();
        }
        let part = |a: crate::AnyArtifact| crate::codec::digest_of(&a).unwrap_or_default();
        let mut b = crate::digest::DigestBuilder::new("avis.scene-content.v1");
        b.digest(&part(crate::AnyArtifact::SceneAsset(asset)))
            .digest(&part(crate::AnyArtifact::EnvironmentMap(env)))
            .str(&format!("{:?}|{:?}|{camera:?}|{:?}", self.render, self.quality, self.environment_keys));
        b.finish()
    }

    /// Whether any object moves or deforms (keyframes, or a glTF clip).
    pub fn is_animated(&self) -> bool {
        self.asset.objects.iter().any(|o| pose::is_animated(&self.asset, o))
    }
}

/// Loads a scene file from disk.
pub fn load_scene(path: &Path) -> Result<Scene, SceneError> {
    load_scene_with(path, &[])
}

/// Loads a scene file from disk with `--set` overrides applied.
pub fn load_scene_with(path: &Path, overrides: &[Override]) -> Result<Scene, SceneError> {
    let file = path.display().to_string();
    let text =
        std::fs::read_to_string(path).map_err(|e| SceneError::file(&file, format!("cannot read scene file: {e}")))?;
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    load_scene_text(&text, &file, &FsResources { base }, overrides)
}

/// Loads a scene from its text with `--set` overrides applied: the result
/// is checked by the same rules as the file; an error about an overridden
/// key names the override, and one about another key keeps the file's line
/// (the file is read again without the overrides to find it).
pub fn load_scene_text(
    text: &str,
    file: &str,
    resources: &dyn Resources,
    overrides: &[Override],
) -> Result<Scene, SceneError> {
    if overrides.is_empty() {
        return load_scene_from(text, file, resources);
    }
    let edited = overrides::apply(text, file, overrides)?;
    load_scene_from(&edited, file, resources).map_err(|mut e| {
        if let Some(o) = overrides::blame(overrides, e.key.as_deref()) {
            e.line = None;
            e.message = format!("--set {}={}: {}", o.key, o.text, e.message);
        } else {
            // Lines of the edited text are not the file's: the file's own
            // error keeps its line; one the overrides made says so.
            match load_scene_from(text, file, resources) {
                Err(orig) if orig.message == e.message || (orig.key == e.key && orig.key.is_some()) => return orig,
                _ => {
                    let sets: Vec<String> = overrides.iter().map(|o| format!("{}={}", o.key, o.text)).collect();
                    e.line = None;
                    e.message = format!("{} (with --set {})", e.message, sets.join(", --set "));
                }
            }
        }
        e
    })
}

struct Ctx<'a> {
    file: &'a str,
    lines: KeyLines<'a>,
    res: &'a dyn Resources,
}

impl Ctx<'_> {
    fn err(&self, key: &str, message: impl Into<String>) -> SceneError {
        SceneError {
            file: self.file.into(),
            line: self.lines.line(key),
            key: Some(key.into()),
            message: message.into(),
        }
    }

    fn read(&self, key: &str, rel: &str) -> Result<Vec<u8>, SceneError> {
        self.res.read(rel).map_err(|m| self.err(key, format!("{}: {m}", self.res.describe(rel))))
    }

    fn finite3(&self, key: &str, v: [f32; 3]) -> Result<Vec3, SceneError> {
        if v.iter().all(|c| c.is_finite()) {
            Ok(Vec3::from(v))
        } else {
            Err(self.err(key, "values must be finite numbers"))
        }
    }
}

/// Loads a scene from its text; `resources` resolves the files it names.
pub fn load_scene_from(text: &str, file: &str, resources: &dyn Resources) -> Result<Scene, SceneError> {
    let parsed: SceneFile = toml::from_str(text).map_err(|e| {
        let line = e.span().map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
        SceneError { file: file.into(), line, key: None, message: e.message().trim().to_string() }
    })?;
    let cx = Ctx { file, lines: KeyLines::new(text), res: resources };
    let render = check_render(&cx, &parsed)?;
    check_quality(&cx, &parsed.quality)?;
    let camera = check_camera(&cx, &parsed, &render)?;

    let env = &parsed.environment;
    if !(env.scale.is_finite() && env.scale >= 0.0) {
        return Err(cx.err("environment.scale", format!("{} is not a finite value ≥ 0", env.scale)));
    }
    if !env.rotate_y_deg.is_finite() {
        return Err(cx.err("environment.rotate_y_deg", "must be a finite angle in degrees"));
    }
    let mut environment_keys: Vec<EnvironmentKey> = Vec::with_capacity(env.keyframes.len());
    for (k, key) in env.keyframes.iter().enumerate() {
        let field = |f: &str| format!("environment.keyframes[{k}].{f}");
        if !key.t.is_finite() || !key.rotate_y_deg.is_finite() {
            return Err(cx.err(&field("t"), "t and rotate_y_deg must be finite (seconds, degrees)"));
        }
        if let Some(prev) = environment_keys.last()
            && key.t <= prev.t
        {
            return Err(cx.err(&field("t"), format!("keyframe times must increase ({} follows {})", key.t, prev.t)));
        }
        environment_keys.push(EnvironmentKey { t: key.t, rotate_y_deg: key.rotate_y_deg });
    }
    let env_bytes = cx.read("environment.path", &env.path)?;
    let environment = load_environment(&env_bytes, &resources.describe(&env.path))?;

    let mut asset = SceneAsset {
        meshes: vec![],
        materials: vec![],
        textures: vec![],
        objects: vec![],
        environment: EnvTransform { scale: env.scale, rotate_y_deg: env.rotate_y_deg },
        rigs: vec![],
    };
    let mut texture_cache: HashMap<(String, bool), u32> = HashMap::new();
    let mut material_ids: HashMap<String, u32> = HashMap::new();
    for (name, m) in &parsed.materials {
        let mat = load_material(&cx, name, m, &mut asset.textures, &mut texture_cache)?;
        material_ids.insert(name.clone(), asset.materials.len() as u32);
        asset.materials.push(mat);
    }
    if parsed.objects.is_empty() {
        return Err(SceneError {
            file: file.into(),
            line: None,
            key: Some("objects".into()),
            message: "the scene needs at least one [[objects]] entry with a mesh".into(),
        });
    }
    let mut default_material: Option<u32> = None;
    for (i, o) in parsed.objects.iter().enumerate() {
        load_object(&cx, i, o, &mut asset, &material_ids, &mut default_material)?;
    }
    Ok(Scene { file: file.into(), render, quality: parsed.quality, camera, asset, environment, environment_keys })
}

fn check_render(cx: &Ctx<'_>, f: &SceneFile) -> Result<RenderSettings, SceneError> {
    let r = &f.render;
    for (key, v) in [("render.width", r.width), ("render.height", r.height)] {
        if !(1..=16384).contains(&v) {
            return Err(cx.err(key, format!("{v} is out of range: use 1 to 16384 pixels")));
        }
    }
    if let Some(aa) = r.aa
        && !crate::quality::AA_RANGE.contains(&aa)
    {
        let (lo, hi) = (crate::quality::AA_RANGE.start(), crate::quality::AA_RANGE.end());
        return Err(cx.err("render.aa", format!("{aa} is out of range: use {lo} to {hi} (aa × aa rays per pixel)")));
    }
    if !QUALITY_PRESETS.contains(&r.quality.as_str()) {
        return Err(cx.err(
            "render.quality",
            format!("unknown preset \"{}\": use one of {}", r.quality, QUALITY_PRESETS.join(", ")),
        ));
    }
    if r.frames == 0 {
        return Err(cx.err("render.frames", "must be at least 1"));
    }
    if !(r.fps.is_finite() && r.fps > 0.0) {
        return Err(cx.err("render.fps", format!("{} must be a positive number", r.fps)));
    }
    Ok(RenderSettings {
        width: r.width,
        height: r.height,
        aa: r.aa,
        shadows: r.shadows,
        quality: r.quality.clone(),
        frames: r.frames,
        fps: r.fps,
    })
}

fn check_quality(cx: &Ctx<'_>, q: &QualityOverrides) -> Result<(), SceneError> {
    // Each knob against its range in the knob table (crate::quality).
    q.check().map_err(|(key, e)| cx.err(&key, e.to_string()))?;
    // The one rule between two knobs: the subdivision's grid is 2^8 deep.
    if let (Some(c), Some(l)) = (q.cell_depth, q.lighting_depth)
        && c + l > 8
    {
        return Err(cx.err("quality.lighting_depth", format!("cell_depth {c} + lighting_depth {l} must be at most 8")));
    }
    Ok(())
}

fn check_camera(cx: &Ctx<'_>, f: &SceneFile, render: &RenderSettings) -> Result<CameraSettings, SceneError> {
    let c = &f.camera;
    let up = cx.finite3("camera.up", c.up)?;
    let check_fov = |key: &str, fov: f32| {
        if fov.is_finite() && fov > 0.0 && fov < 180.0 {
            Ok(fov)
        } else {
            Err(cx.err(key, format!("{fov} must be between 0 and 180 degrees (horizontal field of view)")))
        }
    };
    let fov_deg = check_fov("camera.fov_deg", c.fov_deg)?;
    let mut keys: Vec<CameraKey> = Vec::with_capacity(c.keyframes.len());
    for (k, key) in c.keyframes.iter().enumerate() {
        let kk = |f: &str| format!("camera.keyframes[{k}].{f}");
        if !key.t.is_finite() {
            return Err(cx.err(&kk("t"), "time must be finite"));
        }
        if let Some(prev) = keys.last()
            && key.t <= prev.t
        {
            return Err(cx.err(&kk("t"), format!("keyframe times must increase ({} follows {})", key.t, prev.t)));
        }
        keys.push(CameraKey {
            t: key.t,
            origin: key.origin.map(|v| cx.finite3(&kk("origin"), v)).transpose()?,
            target: key.target.map(|v| cx.finite3(&kk("target"), v)).transpose()?,
            up: key.up.map(|v| cx.finite3(&kk("up"), v)).transpose()?,
            fov_deg: key.fov_deg.map(|v| check_fov(&kk("fov_deg"), v)).transpose()?,
        });
    }
    let gltf = match (&c.gltf, &c.node) {
        (Some(file), Some(node)) => {
            if !keys.is_empty() {
                return Err(
                    cx.err("camera.keyframes", "a glTF camera moves with its node: give gltf or keyframes, not both")
                );
            }
            let g = import_gltf(cx, "camera.gltf", file)?;
            let speed = check_speed(cx, "camera.animation_speed", c.animation.is_some(), c.animation_speed)?;
            let described = cx.res.describe(file);
            Some(gltf::load_camera(&g, &described, node, c.animation.as_ref().map(|a| (a, speed)))?)
        }
        (Some(_), None) => return Err(cx.err("camera.gltf", "give the camera's node too: node = \"name\"")),
        (None, Some(_)) => return Err(cx.err("camera.node", "node names a node of camera.gltf, which is not given")),
        (None, None) => {
            if c.animation.is_some() || c.animation_speed.is_some() {
                return Err(cx.err("camera.animation", "animation plays a clip of camera.gltf, which is not given"));
            }
            None
        }
    };
    let set_by_keys = |get: &dyn Fn(&CameraKey) -> bool| !keys.is_empty() && keys.iter().any(get);
    let needed = |key: &str, v: Option<[f32; 3]>, keyed: bool| -> Result<Vec3, SceneError> {
        match v {
            Some(v) => cx.finite3(key, v),
            None if gltf.is_some() || keyed => Ok(Vec3::ZERO),
            None => Err(cx.err(
                key,
                format!("missing: give {key} (or camera keyframes that set it, or a glTF camera: gltf and node)"),
            )),
        }
    };
    let origin = needed("camera.origin", c.origin, set_by_keys(&|k| k.origin.is_some()))?;
    let target = needed("camera.target", c.target, set_by_keys(&|k| k.target.is_some()))?;
    let settings = CameraSettings { origin, target, up, fov_deg, keys, gltf };
    // Every frame's camera must exist: report the first that does not.
    for frame in 0..render.frames {
        let t = frame as f32 / render.fps;
        if let Err(m) = settings.camera(t, render.width, render.height) {
            let key = if settings.gltf.is_some() {
                "camera.node"
            } else if settings.keys.is_empty() {
                match m {
                    CameraError::FieldOfView(_) => "camera.fov_deg",
                    CameraError::NotFinite | CameraError::UpAlongView => "camera.up",
                    CameraError::NoDirection => "camera.target",
                }
            } else {
                "camera.keyframes"
            };
            let when = if render.frames > 1 { format!("frame {frame} (t = {t} s): ") } else { String::new() };
            return Err(cx.err(key, format!("{when}{m}")));
        }
    }
    Ok(settings)
}

/// `animation_speed`, checked: finite, and only with an `animation`.
fn check_speed(cx: &Ctx<'_>, key: &str, has_clip: bool, speed: Option<f32>) -> Result<f32, SceneError> {
    match speed {
        Some(_) if !has_clip => Err(cx.err(key, "animation_speed scales a clip: give animation too")),
        Some(s) if !s.is_finite() => Err(cx.err(key, format!("{s} must be a finite number (1: the clip's own pace)"))),
        Some(s) => Ok(s),
        None => Ok(1.0),
    }
}

/// Decodes the glTF/GLB at `rel` (from its path where it has one, so that
/// external buffers resolve).
fn import_gltf(cx: &Ctx<'_>, key: &str, rel: &str) -> Result<gltf::GltfFile, SceneError> {
    let described = cx.res.describe(rel);
    match cx.res.path(rel) {
        Some(p) if p.exists() => {
            let bytes = std::fs::read(&p).map_err(|e| cx.err(key, format!("{described}: cannot read: {e}")))?;
            gltf::import(&bytes, Some(&p), &described)
        }
        Some(_) => Err(cx.err(key, format!("{described}: file not found (paths are relative to the scene file)"))),
        None => gltf::import(&cx.read(key, rel)?, None, &described),
    }
}

fn load_texture(
    cx: &Ctx<'_>,
    key: &str,
    rel: &str,
    srgb: bool,
    textures: &mut Vec<Texture>,
    cache: &mut HashMap<(String, bool), u32>,
) -> Result<u32, SceneError> {
    if let Some(&id) = cache.get(&(rel.to_string(), srgb)) {
        return Ok(id);
    }
    let bytes = cx.read(key, rel)?;
    let lower = rel.to_ascii_lowercase();
    let decoded = if lower.ends_with(".png") {
        crate::image_io::decode_png(&bytes, srgb)
    } else if lower.ends_with(".exr") {
        crate::image_io::decode_exr(&bytes)
    } else {
        Err(crate::file_error::FileError::UnknownExtension {
            what: "texture",
            expected: "PNG (sRGB for colours, linear for alpha) or EXR",
        })
    }
    .map_err(|m| cx.err(key, format!("{}: {m}", cx.res.describe(rel))))?;
    textures.push(Texture { name: rel.into(), width: decoded.width, height: decoded.height, texels: decoded.pixels });
    let id = textures.len() as u32 - 1;
    cache.insert((rel.to_string(), srgb), id);
    Ok(id)
}

fn load_material(
    cx: &Ctx<'_>,
    name: &str,
    m: &file::MaterialSection,
    textures: &mut Vec<Texture>,
    cache: &mut HashMap<(String, bool), u32>,
) -> Result<Material, SceneError> {
    let mut color = |field: &str, v: &Option<ColorValue>, default: f32, max: f32| -> Result<ColorParam, SceneError> {
        let key = format!("materials.{name}.{field}");
        let check = |c: [f32; 3]| {
            if c.iter().all(|x| x.is_finite() && *x >= 0.0 && *x <= max) {
                Ok(ColorParam::Constant(c))
            } else {
                Err(cx.err(&key, format!("{c:?} is out of range: each channel must lie in [0, {max}]")))
            }
        };
        match v {
            None => Ok(ColorParam::Constant([default; 3])),
            Some(ColorValue::Grey(g)) => check([*g; 3]),
            Some(ColorValue::Rgb(c)) => check(*c),
            Some(ColorValue::Texture(p)) => Ok(ColorParam::Texture(load_texture(cx, &key, p, true, textures, cache)?)),
        }
    };
    let diffuse = color("diffuse", &m.diffuse, 0.5, 1.0)?;
    let specular = color("specular", &m.specular, 0.0, 1.0)?;
    let akey = format!("materials.{name}.alpha");
    let alpha = match &m.alpha {
        None => ScalarParam::Constant(0.5),
        Some(ScalarValue::Value(a)) if a.is_finite() && *a > 0.0 && *a <= 1.0 => ScalarParam::Constant(*a),
        Some(ScalarValue::Value(a)) => {
            return Err(cx.err(
                &akey,
                format!("{a} is out of range: GGX alpha must lie in (0, 1] (values below 0.001 are clamped)"),
            ));
        }
        Some(ScalarValue::Texture(p)) => {
            ScalarParam::Texture { texture: load_texture(cx, &akey, p, false, textures, cache)?, channel: 0 }
        }
    };
    let fresnel = match m.fresnel.as_deref() {
        None | Some("none") => Fresnel::None,
        Some("schlick") => Fresnel::Schlick,
        Some(other) => {
            return Err(cx.err(
                &format!("materials.{name}.fresnel"),
                format!("\"{other}\" is not a Fresnel mode: use \"none\" or \"schlick\""),
            ));
        }
    };
    Ok(Material::Avis { name: name.into(), diffuse, specular, alpha, fresnel })
}

fn load_object(
    cx: &Ctx<'_>,
    i: usize,
    o: &file::ObjectSection,
    asset: &mut SceneAsset,
    material_ids: &HashMap<String, u32>,
    default_material: &mut Option<u32>,
) -> Result<(), SceneError> {
    let key = |k: &str| format!("objects[{i}].{k}");
    let translate = cx.finite3(&key("translate"), o.translate)?;
    let rotate_deg = cx.finite3(&key("rotate_deg"), o.rotate_deg)?;
    let check_scale = |k: &str, s: Vec3| {
        if s.is_finite() && s.abs().min_element() > 0.0 {
            Ok(s)
        } else {
            Err(cx.err(k, "scale must be finite and non-zero on every axis"))
        }
    };
    let scale = check_scale(&key("scale"), o.scale.map(|s| s.vec()).unwrap_or(Vec3::ONE))?;
    let mut keyframes = Vec::with_capacity(o.keyframes.len());
    for (k, kf) in o.keyframes.iter().enumerate() {
        let kk = |f: &str| format!("objects[{i}].keyframes[{k}].{f}");
        if !kf.t.is_finite() {
            return Err(cx.err(&kk("t"), "time must be finite"));
        }
        if let Some(prev) = keyframes.last().map(|p: &Keyframe| p.t)
            && kf.t <= prev
        {
            return Err(cx.err(&kk("t"), format!("keyframe times must increase ({} follows {prev})", kf.t)));
        }
        keyframes.push(Keyframe {
            t: kf.t,
            translate: kf.translate.map(|v| cx.finite3(&kk("translate"), v)).transpose()?,
            rotate_deg: kf.rotate_deg.map(|v| cx.finite3(&kk("rotate_deg"), v)).transpose()?,
            scale: kf.scale.map(|s| check_scale(&kk("scale"), s.vec())).transpose()?,
        });
    }
    let material = match &o.material {
        Some(name) => Some(*material_ids.get(name).ok_or_else(|| {
            let known: Vec<&str> = material_ids.keys().map(String::as_str).collect();
            cx.err(
                &key("material"),
                format!(
                    "no material named \"{name}\" (defined: {})",
                    if known.is_empty() { "none".into() } else { known.join(", ") }
                ),
            )
        })?),
        None => None,
    };
    let lower = o.mesh.to_ascii_lowercase();
    let described = cx.res.describe(&o.mesh);
    if o.animation.is_some() && !(lower.ends_with(".gltf") || lower.ends_with(".glb")) {
        return Err(cx.err(&key("animation"), "animation plays a clip of a glTF file: this mesh is not one"));
    }
    let meshes = if lower.ends_with(".obj") {
        let bytes = cx.read(&key("mesh"), &o.mesh)?;
        // A mtllib and its textures are relative to the OBJ.
        let dir = Path::new(&o.mesh).parent().map(Path::to_path_buf).unwrap_or_default();
        let beside = |rel: &str| dir.join(rel).to_string_lossy().into_owned();
        let read_mtl = |rel: &str| cx.res.read(&beside(rel)).ok();
        let (mut meshes, mtls) = mesh::load_obj_with(&bytes, &described, &read_mtl)?;
        let base = asset.materials.len() as u32;
        let mut cache = HashMap::new();
        for m in &mtls {
            let mat = mtl_material(cx, &key("mesh"), &described, m, &beside, &mut asset.textures, &mut cache)?;
            asset.materials.push(mat);
        }
        for m in &mut meshes {
            m.material = m.material.map(|i| base + i);
        }
        meshes
    } else if lower.ends_with(".ply") {
        let bytes = cx.read(&key("mesh"), &o.mesh)?;
        vec![mesh::load_ply(&bytes, &described)?]
    } else if lower.ends_with(".gltf") || lower.ends_with(".glb") {
        let g = import_gltf(cx, &key("mesh"), &o.mesh)?;
        let speed = check_speed(cx, &key("animation_speed"), o.animation.is_some(), o.animation_speed)?;
        let base = asset.materials.len() as u32;
        let rig_index = asset.rigs.len() as u32;
        let textures = &mut asset.textures;
        let mut push = |img: &::gltf::image::Data, name: String, srgb: bool| -> Result<u32, SceneError> {
            textures.push(gltf_texture(img, name, srgb).map_err(|e| SceneError::file(&described, e.to_string()))?);
            Ok(textures.len() as u32 - 1)
        };
        let clip = o.animation.as_ref().map(|a| (a, speed));
        let loaded = gltf::load(&g, &described, base, clip, rig_index, &mut push)?;
        asset.materials.extend(loaded.materials);
        asset.rigs.extend(loaded.rig);
        loaded.meshes
    } else {
        return Err(
            cx.err(&key("mesh"), format!("\"{}\": unsupported mesh format (use .obj, .ply, .gltf or .glb)", o.mesh))
        );
    };
    for (mi, mut m) in meshes.into_iter().enumerate() {
        if o.face_normals {
            mesh::flatten(&mut m);
        }
        let mat = match material.or(m.material) {
            Some(id) => id,
            None => *default_material.get_or_insert_with(|| {
                asset.materials.push(Material::Avis {
                    name: "default".into(),
                    diffuse: ColorParam::Constant([0.5; 3]),
                    specular: ColorParam::Constant([0.0; 3]),
                    alpha: ScalarParam::Constant(0.5),
                    fresnel: Fresnel::None,
                });
                asset.materials.len() as u32 - 1
            }),
        };
        asset.objects.push(ObjectDesc {
            name: if mi == 0 { format!("objects[{i}] {}", o.mesh) } else { format!("objects[{i}] {} #{mi}", o.mesh) },
            mesh: asset.meshes.len() as u32,
            material: mat,
            transform: Trs { translate, rotate_deg, scale },
            keyframes: keyframes.clone(),
            two_sided: o.two_sided,
        });
        asset.meshes.push(m);
    }
    Ok(())
}

/// An OBJ `.mtl` material as avis's (README "Meshes"): Kd → ρd, Ks → ρs
/// (each clamped to [0, 1]), α = Pr² from a PBR roughness `Pr`, else
/// √(2 / (Ns + 2)) from the Phong exponent `Ns` (the Beckmann–Phong
/// correspondence), else 0.5, clamped to avis's α range; `map_Kd` (relative
/// to the OBJ) → an sRGB diffuse texture; no Fresnel.
fn mtl_material(
    cx: &Ctx<'_>,
    key: &str,
    file: &str,
    m: &tobj::Material,
    beside: &dyn Fn(&str) -> String,
    textures: &mut Vec<Texture>,
    cache: &mut HashMap<(String, bool), u32>,
) -> Result<Material, SceneError> {
    let rgb =
        |c: Option<[f32; 3]>, d: f32| c.unwrap_or([d; 3]).map(|x| if x.is_finite() { x.clamp(0.0, 1.0) } else { d });
    let roughness = m.unknown_param.get("Pr").and_then(|v| v.trim().parse::<f32>().ok()).filter(|r| r.is_finite());
    let alpha = match (roughness, m.shininess.filter(|n| n.is_finite() && *n >= 0.0)) {
        (Some(r), _) => r * r,
        (None, Some(ns)) => (2.0 / (ns + 2.0)).sqrt(),
        (None, None) => 0.5,
    }
    .clamp(crate::artifact::ALPHA_RANGE.0, crate::artifact::ALPHA_RANGE.1);
    let diffuse = match &m.diffuse_texture {
        Some(t) => ColorParam::Texture(load_texture(cx, key, &beside(t), true, textures, cache)?),
        None => ColorParam::Constant(rgb(m.diffuse, 0.5)),
    };
    Ok(Material::Avis {
        name: format!("{file}#{}", m.name),
        diffuse,
        specular: ColorParam::Constant(rgb(m.specular, 0.0)),
        alpha: ScalarParam::Constant(alpha),
        fresnel: Fresnel::None,
    })
}

fn gltf_texture(img: &::gltf::image::Data, name: String, srgb: bool) -> Result<Texture, FileError> {
    use ::gltf::image::Format;
    let channels = match img.format {
        Format::R8 => 1,
        Format::R8G8 => 2,
        Format::R8G8B8 => 3,
        Format::R8G8B8A8 => 4,
        other => return Err(FileError::Unsupported(format!("texture {name}: unsupported pixel format {other:?}"))),
    };
    let conv = |c: u8, is_color: bool| {
        let v = c as f32 / 255.0;
        if srgb && is_color { crate::artifact::image::srgb_to_linear(v) } else { v }
    };
    let texels = img
        .pixels
        .chunks_exact(channels)
        .map(|p| {
            let g = |k: usize| {
                if k < channels {
                    p[k]
                } else if k == 3 {
                    255
                } else {
                    p[0]
                }
            };
            [conv(g(0), true), conv(g(1), true), conv(g(2), true), conv(g(3), false)]
        })
        .collect();
    Ok(Texture { name, width: img.width, height: img.height, texels })
}
