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

/// Below this roughness a material's tolerance (30°·α, [`share_cos`]) is
/// narrower than 5°: a pixel it splits holds a glint and is refined.
pub const GLINT_ALPHA: f32 = 1.0 / 6.0;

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
    let [na, nb, nc] = [a, b, c].map(|i| obj.normals[i as usize]);
    // A flat-shaded triangle (equal vertex normals) keeps that normal's
    // bits: the blend of three equal vectors varies in its last bits from
    // point to point, and a face whose points share one normal shares its
    // frame (the interpolation and shading reuse per-frame work).
    let n = if na == nb && nb == nc { na } else { na * (1.0 - u - v) + nb * u + nc * v }.normalize_or(Vec3::Y);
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

/// How a frame's pixels are sampled (the interpolation's and, without
/// one, the shading's knobs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sampling {
    /// aa × aa primary rays per pixel.
    pub aa: u32,
    /// A pixel whose sub-samples' normals spread past this (degrees) is
    /// traced again at [`refined_aa`]² sub-samples; so is every pixel on a
    /// silhouette or between two objects (180: those alone).
    pub refine_spread_deg: f32,
}

impl Sampling {
    /// Whether the knobs are in range: aa 1..=16, the spread 0..=180°.
    pub fn is_valid(&self) -> bool {
        (1..=16).contains(&self.aa) && (0.0..=180.0).contains(&self.refine_spread_deg)
    }
}

/// The primary ray direction through sub-sample `s` of pixel (x, y)'s
/// n × n grid of stratum centres (the shading points and the shading's
/// environment reads share it, so a refined pixel's hits and misses
/// partition one grid).
pub fn sub_sample_direction(camera: &Camera, pixel: u32, s: u32, n: u32) -> Vec3 {
    let (x, y) = ((pixel % camera.width) as f32, (pixel / camera.width) as f32);
    let (sx, sy) = ((s % n) as f32 + 0.5, (s / n) as f32 + 0.5);
    camera.ray_direction(x + sx / n as f32, y + sy / n as f32)
}

/// Most sub-samples per side of a refined pixel (see [`shading_points`]).
pub const MAX_REFINED_AA: u32 = 8;

/// Sub-samples per side of a pixel whose aa² sub-samples do not share one
/// surface: aa + 2, at most [`MAX_REFINED_AA`] (and aa itself past it).
pub fn refined_aa(aa: u32) -> u32 {
    (aa + 2).min(MAX_REFINED_AA).max(aa)
}

/// Sub-samples per side of the grid a pixel's points came from: 1/√weight
/// (a shared pixel's one point weighs 1, a refined pixel's each 1/n²).
pub fn grid_of_weight(weight: f32) -> u32 {
    (1.0 / weight.max(1e-6).sqrt()).round() as u32
}

/// Appends one point per hit of an `n` × `n` sub-sample grid, each weighing 1/n².
fn points_of(pixel: u32, hits: impl Iterator<Item = Option<PrimaryHit>>, n: u32, out: &mut Vec<ShadingPointIn>) {
    let weight = 1.0 / (n * n) as f32;
    out.extend(hits.flatten().map(|(object, position, normal, geometric, uv)| ShadingPointIn {
        pixel,
        weight,
        object,
        position,
        normal,
        geometric,
        uv,
    }));
}

/// The shading points of an image (pixels in row order): one per pixel
/// whose aa² sub-samples share a surface (one object, normals within the
/// material's tolerance, [`share_cos`]), otherwise one per hit of a finer
/// grid of [`refined_aa`]² sub-samples. The finer grid is where a pixel's
/// value varies within it: a silhouette, a contact, a sun glint on a glossy
/// curve (glossy_park, α = 0.1: 6.7 % at aa 2, 3.6 % refined), Suzanne's
/// ears and eyes under studio.hdr (glossy_studio at 96 × 72: 7.6 → 6.8 %).
pub fn shading_points(scene: &PosedScene, ts: &TraceScene, camera: &Camera, s: Sampling) -> Vec<ShadingPointIn> {
    let (w, h) = (camera.width, camera.height);
    let refine_cos = s.refine_spread_deg.to_radians().cos();
    // Row by row on rayon's threads, each row's points appended to one
    // list and its hits to one reused buffer (a list per pixel made the
    // two threads contend for the allocator); the rows in order.
    let rows: Vec<Vec<ShadingPointIn>> = (0..h)
        .into_par_iter()
        .map_init(Vec::new, |hits, y| {
            let mut out = Vec::new();
            for pixel in y * w..(y + 1) * w {
                pixel_points(scene, ts, camera, (s.aa, refine_cos), pixel, hits, &mut out);
            }
            out
        })
        .collect();
    rows.concat()
}

/// Appends pixel `pixel`'s points to `out` (see [`shading_points`]): `aa`
/// and the cosine of [`Sampling::refine_spread_deg`]; `hits` is a reused buffer.
fn pixel_points(
    scene: &PosedScene,
    ts: &TraceScene,
    camera: &Camera,
    (aa, refine_cos): (u32, f32),
    pixel: u32,
    hits: &mut Vec<Option<PrimaryHit>>,
    out: &mut Vec<ShadingPointIn>,
) {
    let grid = |n: u32| {
        (0..n * n).map(move |s| hit_point(scene, ts, camera.origin, sub_sample_direction(camera, pixel, s, n)))
    };
    hits.clear();
    hits.extend(grid(aa));
    let Some(first) = hits.iter().flatten().next().copied() else {
        return; // The environment alone (`shading::cpu::resolve`).
    };
    let obj = &scene.objects[first.0 as usize];
    let alpha = scene.materials[obj.material as usize].eval(first.4, &scene.textures).alpha;
    let share_cos = share_cos(alpha);
    let shared = hits.iter().all(|hh| hh.is_some_and(|q| q.0 == first.0 && q.2.dot(first.2) >= share_cos));
    if shared {
        // The point must lie on the surface: the mean of the sub-samples' hits lies
        // inside a convex surface (and a ray from there is blocked by the surface
        // itself). The pixel-centre ray's hit is used, or, should it land on another
        // object, the sub-sample hit nearest the mean.
        let obj = first.0;
        let n = hits.len() as f32;
        let mean = hits.iter().flatten().fold(Vec3::ZERO, |a, q| a + q.1) / n;
        let centre =
            hit_point(scene, ts, camera.origin, sub_sample_direction(camera, pixel, 0, 1)).filter(|c| c.0 == obj);
        let at = centre.unwrap_or_else(|| {
            *hits
                .iter()
                .flatten()
                .min_by(|a, b| (a.1 - mean).length_squared().total_cmp(&(b.1 - mean).length_squared()))
                .expect("shared pixels have hits")
        });
        out.push(ShadingPointIn {
            pixel,
            weight: 1.0,
            object: obj,
            position: at.1,
            normal: at.2,
            geometric: at.3,
            uv: at.4,
        });
    } else {
        // The sub-samples disagree. Where the pixel straddles a
        // silhouette or two objects, where its normals spread past
        // `refine_spread_deg`, or where a glossy material's own
        // tolerance split it (α < 1/6: a glint), its value varies
        // within it and its aa² stratum centres estimate the box
        // integral with an error of up to a quarter of the contrast
        // at aa = 2: it is traced again at (aa + 2)² sub-samples,
        // each hit a point of weight 1/(aa + 2)², the misses seeing
        // the environment on the same grid (`shading::cpu::resolve`).
        // Otherwise (a gentle curve past 5°) each sub-sample is a point.
        let glint = alpha < GLINT_ALPHA;
        let edge_or_spread = hits.iter().any(|hh| hh.is_none_or(|q| q.0 != first.0 || q.2.dot(first.2) < refine_cos));
        let fine = refined_aa(aa);
        if !(glint || edge_or_spread) || fine == aa {
            points_of(pixel, hits.iter().copied(), aa, out);
        } else {
            points_of(pixel, grid(fine), fine, out);
        }
    }
}
