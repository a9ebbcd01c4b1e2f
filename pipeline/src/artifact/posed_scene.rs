//! `PosedScene`: the scene's geometry at one instant, in world space.

use super::{EnvTransform, Material, Texture};
use glam::{Mat4, Vec2, Vec3};
use serde::{Deserialize, Serialize};

/// An axis-aligned box.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Aabb {
    /// Minimum corner.
    pub min: Vec3,
    /// Maximum corner.
    pub max: Vec3,
}

impl Aabb {
    /// The empty box (min = +∞, max = −∞).
    pub const EMPTY: Aabb = Aabb { min: Vec3::splat(f32::INFINITY), max: Vec3::splat(f32::NEG_INFINITY) };

    /// The box grown to hold `p`.
    pub fn grow(self, p: Vec3) -> Aabb {
        Aabb { min: self.min.min(p), max: self.max.max(p) }
    }

    /// The smallest box holding both.
    pub fn union(self, o: Aabb) -> Aabb {
        Aabb { min: self.min.min(o.min), max: self.max.max(o.max) }
    }

    /// Length of the diagonal (0 for an empty box).
    pub fn diagonal(&self) -> f32 {
        if self.min.x > self.max.x { 0.0 } else { (self.max - self.min).length() }
    }
}

/// One object at this instant: its mesh transformed to world space.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PosedObject {
    /// Name for messages.
    pub name: String,
    /// Index into [`PosedScene::materials`].
    pub material: u32,
    /// World-space positions.
    pub positions: Vec<Vec3>,
    /// World-space unit shading normals (inverse-transpose transformed).
    pub normals: Vec<Vec3>,
    /// Texture coordinates (may be empty).
    pub uvs: Vec<Vec2>,
    /// Triangles.
    pub indices: Vec<[u32; 3]>,
    /// The object-to-world matrix at this instant.
    pub object_to_world: Mat4,
    /// True when the object has keyframes (its samples live in object space).
    pub animated: bool,
    /// Shade both sides.
    pub two_sided: bool,
    /// World bounds at this instant.
    pub bounds: Aabb,
}

/// All geometry and materials at time `t`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PosedScene {
    /// Objects, in scene-file order.
    pub objects: Vec<PosedObject>,
    /// Materials.
    pub materials: Vec<Material>,
    /// Textures.
    pub textures: Vec<Texture>,
    /// Placement of the environment map.
    pub environment: EnvTransform,
    /// World bounds of all objects.
    pub bounds: Aabb,
}

impl PosedScene {
    /// Total triangle count.
    pub fn triangle_count(&self) -> usize {
        self.objects.iter().map(|o| o.indices.len()).sum()
    }
}
