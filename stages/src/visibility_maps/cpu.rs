//! The CPU twin: obvhs any-hit traversal with the shared watertight test,
//! rayon over samples.

use super::geometry::{TraceScene, hits, prepare};
use super::{frames, local_directions, world_direction};
use avis_pipeline::artifact::{MapLayout, PosedScene, Sample, VisibilityMaps};
use obvhs::ray::{Ray, RayHit};
use rayon::prelude::*;

/// Whether the ray from `origin` along `dir` meets any triangle.
pub fn occluded(scene: &TraceScene, origin: [f32; 3], dir: [f32; 3]) -> bool {
    if scene.bvh.nodes.is_empty() {
        return false;
    }
    let pre = prepare(origin, dir);
    let ray = Ray::new(glam::Vec3A::from(origin), glam::Vec3A::from(dir), 0.0, f32::INFINITY);
    let mut found = false;
    let mut hit = RayHit::none();
    let mut stack = Vec::with_capacity(64);
    scene.bvh.ray_traverse_dynamic(&mut stack, ray, &mut hit, |node, _ray, _hit| {
        for p in node.first_index..node.first_index + node.prim_count {
            if hits(&pre, &scene.triangles[p as usize]) {
                found = true;
                return false;
            }
        }
        true
    });
    found
}

/// Traces every texel of every sample.
pub fn trace(scene: &PosedScene, samples: &[Sample], layout: &MapLayout) -> VisibilityMaps {
    trace_with(&TraceScene::build(scene), samples, layout)
}

/// [`trace`] with a prebuilt BVH (for callers that trace many small batches).
pub fn trace_with(ts: &TraceScene, samples: &[Sample], layout: &MapLayout) -> VisibilityMaps {
    let dirs = local_directions(layout);
    let fr = frames(samples);
    let words = layout.words_per_map();
    let mut maps = VisibilityMaps::new(*layout, samples.len() as u32);
    maps.bits.par_chunks_mut(words.max(1)).zip(fr.par_iter()).for_each(|(out, f)| {
        let origin = [f.origin[0], f.origin[1], f.origin[2]];
        for (t, l) in dirs.iter().enumerate() {
            if !occluded(ts, origin, world_direction(f, l)) {
                out[t / 32] |= 1 << (t % 32);
            }
        }
    });
    maps.rays_traced = (samples.len() * layout.texels()) as u64;
    maps
}
