//! `SceneAsset`: the loaded, un-posed scene (meshes in object space,
//! materials, textures, transforms and keyframes). The source of every frame.

use super::{Deform, EnvTransform, Material, Rig, Texture};
use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

/// A triangle mesh in object space with per-vertex shading normals.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Mesh {
    /// Name (file and, for glTF, mesh/primitive).
    pub name: String,
    /// Vertex positions.
    pub positions: Vec<Vec3>,
    /// Unit shading normals, one per vertex.
    pub normals: Vec<Vec3>,
    /// Texture coordinates, one per vertex (empty when the file has none).
    pub uvs: Vec<Vec2>,
    /// Triangles (counter-clockwise seen from the front).
    pub indices: Vec<[u32; 3]>,
    /// The material the file itself assigns (glTF), as an index into the scene's materials.
    pub material: Option<u32>,
    /// A glTF mesh that plays a clip: its skin and morph targets, posed
    /// per frame by its rig (None: a rigid mesh, placed by its object alone).
    pub deform: Option<Deform>,
}

/// Translate, rotate (degrees, X then Y then Z) and scale: x_world = T · R · S · x
/// with R = Rz · Ry · Rx (ARCHITECTURE §2).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Trs {
    /// Translation.
    pub translate: Vec3,
    /// Rotation angles in degrees about X, Y, Z (applied in that order).
    pub rotate_deg: Vec3,
    /// Per-axis scale.
    pub scale: Vec3,
}

impl Default for Trs {
    fn default() -> Self {
        Trs { translate: Vec3::ZERO, rotate_deg: Vec3::ZERO, scale: Vec3::ONE }
    }
}

/// One key of an object's animation; a key may set any subset of the channels.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Keyframe {
    /// Time in seconds.
    pub t: f32,
    /// Translation at `t`.
    pub translate: Option<Vec3>,
    /// Rotation at `t` (degrees, X then Y then Z).
    pub rotate_deg: Option<Vec3>,
    /// Scale at `t`.
    pub scale: Option<Vec3>,
}

/// One object of the scene: a mesh instance with a material and a placement.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectDesc {
    /// Name for messages (`objects[i]` plus the mesh file).
    pub name: String,
    /// Index into [`SceneAsset::meshes`].
    pub mesh: u32,
    /// Index into [`SceneAsset::materials`].
    pub material: u32,
    /// Static placement (used for channels no keyframe sets).
    pub transform: Trs,
    /// Keyframes, sorted by time.
    pub keyframes: Vec<Keyframe>,
    /// Shade both sides (normal flipped toward the viewer).
    pub two_sided: bool,
}

/// The loaded scene, everything but the environment texels and the camera.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneAsset {
    /// Meshes in object space.
    pub meshes: Vec<Mesh>,
    /// Materials (scene-file ones first, then glTF ones).
    pub materials: Vec<Material>,
    /// Decoded textures.
    pub textures: Vec<Texture>,
    /// Objects.
    pub objects: Vec<ObjectDesc>,
    /// Placement of the environment map.
    pub environment: EnvTransform,
    /// The rigs of glTF files whose objects play a clip ([`Mesh::deform`] indexes them).
    pub rigs: Vec<Rig>,
}
