//! Primary rays to shading points.

use crate::visibility_maps::geometry::TraceScene;
use avis_pipeline::artifact::{Camera, PosedScene, ShadingPoint};
use glam::Vec3;
use rayon::prelude::*;

/// A point to shade.
#[derive(Clone, Copy, Debug)]
pub struct ShadingPointIn {
    /// Pixel index y·W + x.
    pub pixel: u32,
    /// Box-filter weight.
    pub weight: f32,
    /// Object.
    pub object: u32,
    /// World position.
    pub position: Vec3,
    /// Shading normal (toward the viewer for two-sided objects).
    pub normal: Vec3,
    /// Geometric normal of the hit triangle.
    pub geometric: Vec3,
    /// Texture coordinates (zero when the mesh has none).
    pub uv: [f32; 2],
}

impl ShadingPointIn {
    /// The artifact's point, with its cells `first_cell..first_cell + cell_count`.
    pub fn to_point(&self, first_cell: u32, cell_count: u32, traced_own_map: bool) -> ShadingPoint {
        ShadingPoint {
            pixel: self.pixel,
            weight: self.weight,
            object: self.object,
            position: self.position,
            normal: self.normal,
            uv: self.uv,
            first_cell,
            cell_count,
            traced_own_map,
        }
    }
}

/// One primary hit: object, position, shading normal, geometric normal, uv.
type PrimaryHit = (u32, Vec3, Vec3, Vec3, [f32; 2]);

/// Sub-samples whose normals differ by more than this make a pixel an edge pixel.
pub const SHARE_COS: f32 = 0.996_194_7; // cos 5°

/// The cosine of the largest normal spread a pixel of a material of
/// roughness α may have and still be shaded once: 5°, narrowed to 30°·α
/// (at least 0.5°) for glossy materials. A sharp highlight (α = 0.1 under a
/// sun) can be smaller than a pixel; shaded at one point it is the whole
/// pixel's value, where the reference averages it over the pixel.
pub fn share_cos(alpha: f32) -> f32 {
    (30.0 * alpha).clamp(0.5, 5.0).to_radians().cos()
}

/// The closest hit along a primary ray, its normals flipped toward the viewer on two-sided objects.
pub fn hit_point(scene: &PosedScene, ts: &TraceScene, o: Vec3, d: Vec3) -> Option<PrimaryHit> {
    let h = ts.closest(o, d)?;
    let obj = &scene.objects[h.object as usize];
    let [a, b, c] = obj.indices[h.triangle as usize];
    let (u, v) = h.uv;
    let n = (obj.normals[a as usize] * (1.0 - u - v) + obj.normals[b as usize] * u + obj.normals[c as usize] * v)
        .normalize_or(Vec3::Y);
    let [pa, pb, pc] = [a, b, c].map(|i| obj.positions[i as usize]);
    let g = (pb - pa).cross(pc - pa).normalize_or(n);
    let (mut n, mut g) = (n, g);
    if obj.two_sided && n.dot(d) > 0.0 {
        n = -n;
        g = -g;
    }
    let n = crate::frame::facing_normal(n, g, -d);
    let uv = if obj.uvs.is_empty() {
        [0.0, 0.0]
    } else {
        let t = obj.uvs[a as usize] * (1.0 - u - v) + obj.uvs[b as usize] * u + obj.uvs[c as usize] * v;
        [t.x, t.y]
    };
    Some((h.object, o + d * h.t, n, g, uv))
}

/// Most sub-samples per side of a pixel refined for a highlight (see
/// [`shading_points`]).
pub const MAX_GLINT_AA: u32 = 8;

/// One point per hit of an `n` × `n` sub-sample grid, each weighing 1/n².
fn points_of(pixel: u32, hits: impl Iterator<Item = Option<PrimaryHit>>, n: u32) -> Vec<ShadingPointIn> {
    let weight = 1.0 / (n * n) as f32;
    hits.flatten()
        .map(|(object, position, normal, geometric, uv)| ShadingPointIn {
            pixel,
            weight,
            object,
            position,
            normal,
            geometric,
            uv,
        })
        .collect()
}

/// The shading points of an image (pixels in row order): one per pixel
/// whose aa² sub-samples share a surface, one per sub-sample otherwise, and
/// (aa + 2)² (at most [`MAX_GLINT_AA`]²) for a pixel inside one object of
/// α < 1/6 whose normals spread past that material's tolerance 30°·α
/// ([`share_cos`]): a sun glint on a glossy curve, which aa = 2
/// undersampled (glossy_park, α = 0.1: 6.7 % at aa 2, 3.6 % with this).
pub fn shading_points(scene: &PosedScene, ts: &TraceScene, camera: &Camera, aa: u32) -> Vec<ShadingPointIn> {
    let (w, h) = (camera.width, camera.height);
    (0..w * h)
        .into_par_iter()
        .map(|pixel| {
            let (x, y) = ((pixel % w) as f32, (pixel / w) as f32);
            let hits: Vec<Option<PrimaryHit>> = (0..aa * aa)
                .map(|s| {
                    let (sx, sy) = ((s % aa) as f32 + 0.5, (s / aa) as f32 + 0.5);
                    let d = camera.ray_direction(x + sx / aa as f32, y + sy / aa as f32);
                    hit_point(scene, ts, camera.origin, d)
                })
                .collect();
            let first = hits.iter().flatten().next().copied();
            let share_cos = first.map_or(SHARE_COS, |f| {
                let obj = &scene.objects[f.0 as usize];
                share_cos(scene.materials[obj.material as usize].eval(f.4, &scene.textures).alpha)
            });
            let shared = first
                .is_some_and(|f| hits.iter().all(|hh| hh.is_some_and(|q| q.0 == f.0 && q.2.dot(f.2) >= share_cos)));
            if shared {
                // The point must lie on the surface: the mean of the sub-samples' hits lies
                // inside a convex surface (and a ray from there is blocked by the surface
                // itself). The pixel-centre ray's hit is used, or, should it land on another
                // object, the sub-sample hit nearest the mean.
                let obj = first.map(|f| f.0).unwrap_or(0);
                let n = hits.len() as f32;
                let mean = hits.iter().flatten().fold(Vec3::ZERO, |a, q| a + q.1) / n;
                let centre =
                    hit_point(scene, ts, camera.origin, camera.ray_direction(x + 0.5, y + 0.5)).filter(|c| c.0 == obj);
                let at = centre.unwrap_or_else(|| {
                    *hits
                        .iter()
                        .flatten()
                        .min_by(|a, b| (a.1 - mean).length_squared().total_cmp(&(b.1 - mean).length_squared()))
                        .expect("shared pixels have hits")
                });
                vec![ShadingPointIn {
                    pixel,
                    weight: 1.0,
                    object: obj,
                    position: at.1,
                    normal: at.2,
                    geometric: at.3,
                    uv: at.4,
                }]
            } else {
                // A pixel inside one object whose normals spread past its
                // material's tolerance holds a highlight that varies within
                // the pixel: sampled with two more sub-samples per side. Kept
                // only where every finer ray hits that object too, so the
                // weights still cover the pixel (an edge keeps its aa² points).
                // Only where the material's own tolerance (30°·α) is what
                // split the pixel, that is α < 1/6: rougher materials split
                // at the 5° geometric limit, and their highlights are wider
                // than the spread.
                let one_object = first.is_some_and(|f| hits.iter().all(|hh| hh.is_some_and(|q| q.0 == f.0)));
                let fine = (aa + 2).min(MAX_GLINT_AA);
                if one_object && share_cos > SHARE_COS && fine > aa {
                    let obj = first.map(|f| f.0).unwrap_or(0);
                    let finer: Option<Vec<PrimaryHit>> = (0..fine * fine)
                        .map(|s| {
                            let (sx, sy) = ((s % fine) as f32 + 0.5, (s / fine) as f32 + 0.5);
                            let d = camera.ray_direction(x + sx / fine as f32, y + sy / fine as f32);
                            hit_point(scene, ts, camera.origin, d).filter(|q| q.0 == obj)
                        })
                        .collect();
                    if let Some(finer) = finer {
                        return points_of(pixel, finer.into_iter().map(Some), fine);
                    }
                }
                points_of(pixel, hits.into_iter(), aa)
            }
        })
        .flatten()
        .collect()
}
