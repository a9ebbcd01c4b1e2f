//! Primary rays to shading points.

use crate::visibility_maps::geometry::TraceScene;
use avis_pipeline::artifact::{Camera, PosedScene};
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
}

/// Sub-samples whose normals differ by more than this make a pixel an edge pixel.
pub const SHARE_COS: f32 = 0.996_194_7; // cos 5°

fn hit_point(scene: &PosedScene, ts: &TraceScene, o: Vec3, d: Vec3) -> Option<(u32, Vec3, Vec3, Vec3)> {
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
    Some((h.object, o + d * h.t, n, g))
}

/// The shading points of an image (pixels in row order).
pub fn shading_points(scene: &PosedScene, ts: &TraceScene, camera: &Camera, aa: u32) -> Vec<ShadingPointIn> {
    let (w, h) = (camera.width, camera.height);
    (0..w * h)
        .into_par_iter()
        .map(|pixel| {
            let (x, y) = ((pixel % w) as f32, (pixel / w) as f32);
            let hits: Vec<Option<(u32, Vec3, Vec3, Vec3)>> = (0..aa * aa)
                .map(|s| {
                    let (sx, sy) = ((s % aa) as f32 + 0.5, (s / aa) as f32 + 0.5);
                    let d = camera.ray_direction(x + sx / aa as f32, y + sy / aa as f32);
                    hit_point(scene, ts, camera.origin, d)
                })
                .collect();
            let first = hits.iter().flatten().next().copied();
            let shared = first
                .is_some_and(|f| hits.iter().all(|hh| hh.is_some_and(|q| q.0 == f.0 && q.2.dot(f.2) >= SHARE_COS)));
            if shared {
                let n = hits.len() as f32;
                let (p, nn, g) = hits
                    .iter()
                    .flatten()
                    .fold((Vec3::ZERO, Vec3::ZERO, Vec3::ZERO), |a, q| (a.0 + q.1, a.1 + q.2, a.2 + q.3));
                vec![ShadingPointIn {
                    pixel,
                    weight: 1.0,
                    object: first.map(|f| f.0).unwrap_or(0),
                    position: p / n,
                    normal: nn.normalize_or(Vec3::Y),
                    geometric: g.normalize_or(Vec3::Y),
                }]
            } else {
                let wgt = 1.0 / (aa * aa) as f32;
                hits.into_iter()
                    .flatten()
                    .map(|(object, position, normal, geometric)| ShadingPointIn {
                        pixel,
                        weight: wgt,
                        object,
                        position,
                        normal,
                        geometric,
                    })
                    .collect()
            }
        })
        .flatten()
        .collect()
}
