//! The TOML scene file of ARCHITECTURE §7, as serde types. Unknown keys are
//! rejected (`deny_unknown_fields`) and toml reports them with line and
//! column; semantic checks in `load` locate their key through [`KeyLines`].

use serde::Deserialize;
use std::collections::BTreeMap;

/// The whole file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// `[render]`.
    pub render: RenderSection,
    /// `[quality]` overrides.
    #[serde(default)]
    pub quality: QualityOverrides,
    /// `[camera]`.
    pub camera: CameraSection,
    /// `[environment]`.
    pub environment: EnvironmentSection,
    /// `[materials.NAME]`.
    #[serde(default)]
    pub materials: BTreeMap<String, MaterialSection>,
    /// `[[objects]]`.
    #[serde(default)]
    pub objects: Vec<ObjectSection>,
}

/// `[render]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderSection {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// aa × aa primary rays per pixel (overrides the preset's).
    pub aa: Option<u32>,
    /// false: no visibility stages.
    #[serde(default = "yes")]
    pub shadows: bool,
    /// Preset name.
    #[serde(default = "default_quality")]
    pub quality: String,
    /// Frame count.
    #[serde(default = "one")]
    pub frames: u32,
    /// Frames per second (time t = frame / fps).
    #[serde(default = "default_fps")]
    pub fps: f32,
}

fn yes() -> bool {
    true
}
fn one() -> u32 {
    1
}
fn default_fps() -> f32 {
    24.0
}
fn default_quality() -> String {
    "default".into()
}

pub use crate::quality::QualityOverrides;

/// `[camera]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSection {
    /// Eye (optional with `gltf`, or where every key sets it).
    pub origin: Option<[f32; 3]>,
    /// Look-at point (optional as `origin`).
    pub target: Option<[f32; 3]>,
    /// Up hint.
    #[serde(default = "y_up")]
    pub up: [f32; 3],
    /// Horizontal field of view.
    #[serde(default = "default_fov")]
    pub fov_deg: f32,
    /// A moving camera: keys of origin, target, up and fov over time.
    #[serde(default)]
    pub keyframes: Vec<CameraKeySection>,
    /// A glTF/GLB file whose camera node is the camera.
    pub gltf: Option<String>,
    /// The name of that node.
    pub node: Option<String>,
    /// A clip of that file that moves the node (name or index).
    pub animation: Option<super::gltf::ClipRef>,
    /// Scene time × this is the clip's time.
    pub animation_speed: Option<f32>,
}

/// One key of `[camera] keyframes = [...]`; a key may set any subset.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraKeySection {
    /// Time in seconds.
    pub t: f32,
    /// Eye at `t`.
    pub origin: Option<[f32; 3]>,
    /// Look-at point at `t`.
    pub target: Option<[f32; 3]>,
    /// Up hint at `t`.
    pub up: Option<[f32; 3]>,
    /// Horizontal field of view at `t`.
    pub fov_deg: Option<f32>,
}

fn y_up() -> [f32; 3] {
    [0.0, 1.0, 0.0]
}
fn default_fov() -> f32 {
    40.0
}

/// `[environment]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvironmentSection {
    /// `.hdr` or `.exr`, relative to the scene file.
    pub path: String,
    /// Radiance multiplier.
    #[serde(default = "unit")]
    pub scale: f32,
    /// Rotation about +Y.
    #[serde(default)]
    pub rotate_y_deg: f32,
    /// A rotating map: `rotate_y_deg` over time.
    #[serde(default)]
    pub keyframes: Vec<EnvironmentKeySection>,
}

/// One key of `[environment] keyframes = [...]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvironmentKeySection {
    /// Time in seconds.
    pub t: f32,
    /// The map's rotation about +Y at `t`, in degrees.
    pub rotate_y_deg: f32,
}

fn unit() -> f32 {
    1.0
}

/// An RGB input: grey scalar, RGB triple or texture path.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum ColorValue {
    /// Grey.
    Grey(f32),
    /// RGB.
    Rgb([f32; 3]),
    /// Texture path (sRGB PNG or linear EXR).
    Texture(String),
}

/// A scalar input: value or texture path.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum ScalarValue {
    /// Constant.
    Value(f32),
    /// Texture path (linear PNG or EXR, first channel).
    Texture(String),
}

/// `[materials.NAME]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialSection {
    /// ρd.
    pub diffuse: Option<ColorValue>,
    /// ρs.
    pub specular: Option<ColorValue>,
    /// GGX α.
    pub alpha: Option<ScalarValue>,
    /// `"none"` or `"schlick"`.
    pub fresnel: Option<String>,
}

/// Uniform or per-axis scale.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(untagged)]
pub enum ScaleValue {
    /// Uniform.
    Uniform(f32),
    /// Per axis.
    Axes([f32; 3]),
}

impl ScaleValue {
    /// As a vector.
    pub fn vec(self) -> glam::Vec3 {
        match self {
            ScaleValue::Uniform(s) => glam::Vec3::splat(s),
            ScaleValue::Axes(a) => glam::Vec3::from(a),
        }
    }
}

/// One key of `keyframes = [...]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeyframeSection {
    /// Time in seconds.
    pub t: f32,
    /// Translation.
    pub translate: Option<[f32; 3]>,
    /// Rotation (degrees, X then Y then Z).
    pub rotate_deg: Option<[f32; 3]>,
    /// Scale.
    pub scale: Option<ScaleValue>,
}

/// `[[objects]]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSection {
    /// `.obj`, `.ply`, `.gltf` or `.glb`, relative to the scene file.
    pub mesh: String,
    /// Material name; absent: the glTF's own or the default.
    pub material: Option<String>,
    /// Translation.
    #[serde(default)]
    pub translate: [f32; 3],
    /// Rotation (degrees, X then Y then Z).
    #[serde(default)]
    pub rotate_deg: [f32; 3],
    /// Scale.
    pub scale: Option<ScaleValue>,
    /// Flat normals.
    #[serde(default)]
    pub face_normals: bool,
    /// Shade both sides.
    #[serde(default)]
    pub two_sided: bool,
    /// Animation.
    #[serde(default)]
    pub keyframes: Vec<KeyframeSection>,
    /// A glTF clip the object plays (name or index).
    pub animation: Option<super::gltf::ClipRef>,
    /// Scene time × this is the clip's time (default 1).
    pub animation_speed: Option<f32>,
}

/// Line numbers of keys in the source text, for semantic errors.
pub struct KeyLines<'a> {
    text: &'a str,
    table: Option<toml::Spanned<toml::de::DeTable<'a>>>,
}

impl<'a> KeyLines<'a> {
    /// Parses the document's spans (`None` table if it does not parse; serde reports that).
    pub fn new(text: &'a str) -> Self {
        KeyLines { text, table: toml::de::DeTable::parse(text).ok() }
    }

    /// Line of the value at a dotted path; `[i]` segments index arrays.
    /// Falls back to the deepest existing parent.
    pub fn line(&self, path: &str) -> Option<usize> {
        use toml::de::DeValue;
        let table = self.table.as_ref()?;
        let mut span = table.span();
        let mut current: Option<&DeValue<'_>> = None;
        for seg in path.split('.') {
            let (key, index) = match seg.find('[') {
                Some(p) => (&seg[..p], seg[p + 1..seg.len() - 1].parse::<usize>().ok()),
                None => (seg, None),
            };
            let t = match current {
                None => Some(table.get_ref()),
                Some(DeValue::Table(t)) => Some(t),
                _ => None,
            };
            let Some(v) = t.and_then(|t| t.get(key)) else { break };
            span = v.span();
            current = Some(v.get_ref());
            if let (Some(i), Some(DeValue::Array(a))) = (index, current) {
                let Some(e) = a.get(i) else { break };
                span = e.span();
                current = Some(e.get_ref());
            }
        }
        Some(self.text[..span.start.min(self.text.len())].matches('\n').count() + 1)
    }
}
