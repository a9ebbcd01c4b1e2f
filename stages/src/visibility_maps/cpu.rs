//! The CPU twin: obvhs any-hit traversal with the shared watertight test,
//! rayon over samples.

use super::{frames, local_directions, world_direction};
use crate::trace::{TraceScene, hits, prepare, with_traversal_stack};
use avis_pipeline::artifact::{MapLayout, PosedScene, Sample, VisibilityMaps};
use obvhs::ray::{Ray, RayHit};
use rayon::prelude::*;

/// Whether the ray from `origin` along `dir` meets any triangle (the
/// watertight test, over the scene's CWBVH).
pub fn occluded(scene: &TraceScene, origin: [f32; 3], dir: [f32; 3]) -> bool {
    occluded_from(scene, origin, dir, &mut None)
}

/// [`occluded`], trying first the triangle that blocked the caller's last
/// ray (`last`, updated): a map's neighbouring texels are mostly blocked
/// by the same triangle, and one watertight test then answers for a whole
/// traversal. Any blocking triangle gives the same answer, so the maps
/// are those of [`occluded`] bit for bit.
pub fn occluded_from(scene: &TraceScene, origin: [f32; 3], dir: [f32; 3], last: &mut Option<usize>) -> bool {
    scene.any_hit_wide(origin, dir, f32::INFINITY, last, hits)
}

/// [`occluded`] over the binary BVH (the tree the GPU twin walks), for
/// tests that the two trees answer alike.
pub fn occluded_binary(scene: &TraceScene, origin: [f32; 3], dir: [f32; 3]) -> bool {
    if scene.bvh.nodes.is_empty() {
        return false;
    }
    let pre = prepare(origin, dir);
    let ray = Ray::new(glam::Vec3A::from(origin), glam::Vec3A::from(dir), 0.0, f32::INFINITY);
    let mut found = false;
    let mut hit = RayHit::none();
    with_traversal_stack(|stack| {
        scene.bvh.ray_traverse_dynamic(stack, ray, &mut hit, |node, _ray, _hit| {
            for p in node.first_index..node.first_index + node.prim_count {
                if hits(&pre, &scene.triangles[p as usize]) {
                    found = true;
                    return false;
                }
            }
            true
        })
    });
    found
}

/// Traces every texel of every sample.
pub fn trace(scene: &PosedScene, samples: &[Sample], layout: &MapLayout) -> VisibilityMaps {
    trace_with(&TraceScene::shared(scene), samples, layout)
}

/// [`trace`] with a prebuilt BVH (for callers that trace many small batches).
pub fn trace_with(ts: &TraceScene, samples: &[Sample], layout: &MapLayout) -> VisibilityMaps {
    let dirs = local_directions(layout);
    let fr = frames(samples);
    let words = layout.words_per_map();
    let mut maps = VisibilityMaps::new(*layout, samples.len() as u32);
    maps.bits.par_chunks_mut(words.max(1)).zip(fr.par_iter()).for_each(|(out, f)| {
        let origin = [f.origin[0], f.origin[1], f.origin[2]];
        let mut last = None;
        for (t, l) in dirs.iter().enumerate() {
            if !occluded_from(ts, origin, world_direction(f, l), &mut last) {
                out[t / 32] |= 1 << (t % 32);
            }
        }
    });
    maps.rays_traced = (samples.len() * layout.texels()) as u64;
    maps
}

/// The previous frame, for incremental maps.
pub struct PreviousFrame<'a> {
    /// Its posed scene.
    pub scene: &'a PosedScene,
    /// Its samples.
    pub samples: &'a [Sample],
    /// Their maps (same layout).
    pub maps: &'a VisibilityMaps,
}

fn ray_meets_box(o: [f32; 3], d: [f32; 3], min: glam::Vec3, max: glam::Vec3) -> bool {
    let (mut t0, mut t1) = (0.0f32, f32::INFINITY);
    for k in 0..3 {
        // Pad by a relative epsilon: the test must never miss a box a traced ray could hit.
        let pad = 1e-4 * (max[k] - min[k]).abs().max(1e-3);
        let inv = 1.0 / d[k];
        let (a, b) = ((min[k] - pad - o[k]) * inv, (max[k] + pad - o[k]) * inv);
        let (a, b) = if a <= b { (a, b) } else { (b, a) };
        if a.is_nan() || b.is_nan() {
            // d[k] == 0 and o on a slab face: inside the slab iff o lies within it.
            if o[k] < min[k] - pad || o[k] > max[k] + pad {
                return false;
            }
            continue;
        }
        t0 = t0.max(a);
        t1 = t1.min(b);
    }
    t0 <= t1
}

/// The swept bounds of everything that moved or deformed between two
/// frames: per triangle of a moving object, the box of its corners in both
/// frames, padded (1e-4 of the box's diagonal plus 1e-5 of its distance
/// from the origin and of the scene's size, far above the rounding of any
/// ray–box or ray–triangle test), under a BVH. A ray that meets none of
/// them meets only static geometry; one box per object re-traced every ray
/// toward a walking figure's whole stride.
pub struct SweptBounds {
    boxes: Vec<obvhs::aabb::Aabb>,
    bvh: obvhs::bvh2::Bvh2,
}

impl SweptBounds {
    /// The swept boxes of `moving` objects between `before` and `now`
    /// (an object whose triangles differ in count gets one box of its
    /// bounds in both frames).
    pub fn new(now: &PosedScene, before: &PosedScene, moving: &[bool]) -> SweptBounds {
        use glam::{Vec3, Vec3A};
        let scene_size = now.bounds.diagonal().max(before.bounds.diagonal());
        let padded = |lo: Vec3, hi: Vec3| {
            let pad = 1e-4 * (hi - lo).length() + 1e-5 * (scene_size + lo.abs().max(hi.abs()).max_element()) + 1e-30;
            obvhs::aabb::Aabb::new(Vec3A::from(lo - Vec3::splat(pad)), Vec3A::from(hi + Vec3::splat(pad)))
        };
        let mut boxes = Vec::new();
        for ((a, b), _) in now.objects.iter().zip(&before.objects).zip(moving).filter(|(_, m)| **m) {
            if a.indices == b.indices && a.positions.len() == b.positions.len() {
                for t in &a.indices {
                    let corners = t.iter().flat_map(|&i| [a.positions[i as usize], b.positions[i as usize]]);
                    let (lo, hi) =
                        corners.fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| (lo.min(p), hi.max(p)));
                    boxes.push(padded(lo, hi));
                }
            } else {
                let u = a.bounds.union(b.bounds);
                boxes.push(padded(u.min, u.max));
            }
        }
        let bvh = if boxes.is_empty() {
            obvhs::bvh2::Bvh2::default()
        } else {
            obvhs::ploc::PlocBuilder::new().build(
                obvhs::ploc::PlocSearchDistance::Medium,
                &boxes,
                (0..boxes.len() as u32).collect(),
                obvhs::ploc::SortPrecision::U64,
                1,
            )
        };
        SweptBounds { boxes, bvh }
    }

    /// How many boxes there are.
    pub fn len(&self) -> usize {
        self.boxes.len()
    }

    /// Whether nothing moved.
    pub fn is_empty(&self) -> bool {
        self.boxes.is_empty()
    }

    /// Whether the ray from `o` along `d` (t ≥ 0) meets some swept box.
    pub fn meets(&self, o: [f32; 3], d: [f32; 3]) -> bool {
        if self.boxes.is_empty() {
            return false;
        }
        let ray = obvhs::ray::Ray::new(glam::Vec3A::from_array(o), glam::Vec3A::from_array(d), 0.0, f32::INFINITY);
        let mut hit = obvhs::ray::RayHit::none();
        let mut found = false;
        crate::trace::with_traversal_stack(|stack| {
            self.bvh.ray_traverse_dynamic(stack, ray, &mut hit, |node, _, _| {
                for p in node.first_index..node.first_index + node.prim_count {
                    let b = &self.boxes[self.bvh.primitive_indices[p as usize] as usize];
                    if ray_meets_box(o, d, b.min.into(), b.max.into()) {
                        found = true;
                        return false;
                    }
                }
                true
            })
        });
        found
    }
}

/// Which texels of each sample an incremental frame re-traces, and the
/// values it keeps for the others: a sample that is also in the previous
/// frame, on an object that does not move, keeps every texel whose ray
/// cannot meet the [`SweptBounds`] of what moved or deformed — such a ray
/// meets only static geometry, as it did before — and re-traces the rest.
/// Other samples are traced in full. Both twins follow this plan, so both
/// equal a full trace bit for bit.
pub struct RetracePlan {
    /// Per (sample, word): bit set where the texel is traced.
    pub trace: Vec<u32>,
    /// Per (sample, word): the kept visibility where the texel is not traced.
    pub kept: Vec<u32>,
}

impl RetracePlan {
    /// Texels to trace (bits past the last texel are never set).
    pub fn rays(&self) -> u64 {
        self.trace.iter().map(|w| w.count_ones() as u64).sum()
    }
}

/// The plan for `samples` in `scene` against the previous frame.
pub fn retrace_plan(
    scene: &PosedScene,
    samples: &[Sample],
    layout: &MapLayout,
    prev: &PreviousFrame<'_>,
) -> RetracePlan {
    use std::collections::HashMap;
    let dirs = local_directions(layout);
    let fr = frames(samples);
    let words = layout.words_per_map();
    let moving: Vec<bool> = scene
        .objects
        .iter()
        .zip(&prev.scene.objects)
        .map(|(a, b)| a.animated || a.object_to_world != b.object_to_world)
        .collect();
    let swept = SweptBounds::new(scene, prev.scene, &moving);
    let key = |s: &Sample| (s.object, s.position.to_array().map(f32::to_bits), s.normal.to_array().map(f32::to_bits));
    // Maps of another layout cannot be reused at all.
    let before: HashMap<_, usize> = if prev.maps.layout == *layout {
        prev.samples.iter().enumerate().map(|(i, s)| (key(s), i)).collect()
    } else {
        HashMap::new()
    };
    let mut trace = vec![0u32; samples.len() * words];
    let mut kept = vec![0u32; samples.len() * words];
    trace
        .par_chunks_mut(words.max(1))
        .zip(kept.par_chunks_mut(words.max(1)))
        .zip(fr.par_iter().zip(samples.par_iter()))
        .for_each(|((tr, kp), (f, s))| {
            let origin = [f.origin[0], f.origin[1], f.origin[2]];
            let reuse = if moving[s.object as usize] { None } else { before.get(&key(s)).copied() };
            for (t, l) in dirs.iter().enumerate() {
                let d = world_direction(f, l);
                match reuse {
                    Some(m) if !swept.meets(origin, d) => {
                        if prev.maps.visible(m, t) {
                            kp[t / 32] |= 1 << (t % 32);
                        }
                    }
                    _ => tr[t / 32] |= 1 << (t % 32),
                }
            }
        });
    RetracePlan { trace, kept }
}

/// Incremental maps on the CPU: [`retrace_plan`], then the planned texels
/// traced. The result equals a full trace bit for bit; `rays_traced` counts
/// what was traced.
pub fn trace_incremental(
    scene: &PosedScene,
    samples: &[Sample],
    layout: &MapLayout,
    prev: &PreviousFrame<'_>,
) -> VisibilityMaps {
    let plan = retrace_plan(scene, samples, layout, prev);
    let ts = TraceScene::shared(scene);
    let dirs = local_directions(layout);
    let fr = frames(samples);
    let words = layout.words_per_map();
    let mut maps = VisibilityMaps::new(*layout, samples.len() as u32);
    maps.bits
        .par_chunks_mut(words.max(1))
        .zip(plan.trace.par_chunks(words.max(1)).zip(plan.kept.par_chunks(words.max(1))))
        .zip(fr.par_iter())
        .for_each(|((out, (tr, kp)), f)| {
            let origin = [f.origin[0], f.origin[1], f.origin[2]];
            out.copy_from_slice(kp);
            let mut last = None;
            for (t, l) in dirs.iter().enumerate() {
                if tr[t / 32] >> (t % 32) & 1 == 1 && !occluded_from(&ts, origin, world_direction(f, l), &mut last) {
                    out[t / 32] |= 1 << (t % 32);
                }
            }
        });
    maps.rays_traced = plan.rays();
    maps
}
