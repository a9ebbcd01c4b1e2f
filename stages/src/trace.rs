//! The posed scene as the ray tracers see it: world triangles in BVH
//! order, the obvhs BVH, its flattened copy for the GPU, and the two pieces
//! both backends must compute alike: the watertight ray–triangle test
//! (Woop, Benthin, Wald 2013) and the ray-origin offset (Wächter & Binder,
//! Ray Tracing Gems ch. 6).

use avis_pipeline::artifact::PosedScene;
use glam::{Vec3, Vec3A};
use obvhs::bvh2::Bvh2;

/// A BVH node as the WGSL twin reads it (`GpuNode` in `visibility_maps.wgsl`, checked by `gpu::tests`).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GpuNode {
    /// Box minimum.
    pub min: [f32; 3],
    /// Primitives in a leaf (0 for an inner node).
    pub prim_count: u32,
    /// Box maximum.
    pub max: [f32; 3],
    /// First child (inner) or first primitive (leaf).
    pub first_index: u32,
}

/// Triangles and their BVH.
pub struct TraceScene {
    /// Triangle vertices, in BVH primitive order, padded to vec4 for WGSL.
    pub triangles: Vec<[[f32; 4]; 3]>,
    /// The obvhs BVH (primitive indices already applied to `triangles`).
    pub bvh: Bvh2,
    /// Its nodes, flattened for the GPU.
    pub nodes: Vec<GpuNode>,
    /// Depth of the deepest leaf (root = 0).
    pub depth: usize,
    /// (object, triangle) of each entry of `triangles`.
    pub prim_ids: Vec<(u32, u32)>,
    /// The same BVH as an 8-wide compressed one (obvhs's CWBVH: quantized
    /// child boxes, conservative, tested four at a time), for the CPU's
    /// shadow rays: the watertight test decides each hit, so the answer is
    /// the binary tree's, found with fewer node visits.
    pub wide: obvhs::cwbvh::CwBvh,
    /// Triangle vertices in `wide`'s primitive order.
    pub wide_triangles: Vec<[[f32; 4]; 3]>,
}

/// The closest hit of a primary ray.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    /// Distance along the (unit) ray.
    pub t: f32,
    /// Object index.
    pub object: u32,
    /// Triangle index within the object.
    pub triangle: u32,
    /// Barycentric coordinates (of vertices 1 and 2).
    pub uv: (f32, f32),
}

/// Deepest traversal stack the WGSL twin supports.
pub const MAX_STACK: usize = 128;

/// The triangles' vertices in a tree's primitive order, padded to vec4.
fn in_order(tris: &[obvhs::triangle::Triangle], order: &[u32]) -> Vec<[[f32; 4]; 3]> {
    order
        .iter()
        .map(|&i| {
            let t = &tris[i as usize];
            [t.v0, t.v1, t.v2].map(|v| [v.x, v.y, v.z, 0.0])
        })
        .collect()
}

impl TraceScene {
    /// Gathers every object's world triangles and builds the BVH.
    pub fn build(scene: &PosedScene) -> TraceScene {
        let mut tris = Vec::with_capacity(scene.triangle_count());
        let mut ids = Vec::with_capacity(scene.triangle_count());
        for (oi, o) in scene.objects.iter().enumerate() {
            for (ti, t) in o.indices.iter().enumerate() {
                let [a, b, c] = t.map(|i| Vec3A::from(o.positions[i as usize]));
                tris.push(obvhs::triangle::Triangle { v0: a, v1: b, v2: c });
                ids.push((oi as u32, ti as u32));
            }
        }
        let bvh = if tris.is_empty() {
            Bvh2::default()
        } else {
            obvhs::bvh2::builder::build_bvh2_from_tris(
                &tris,
                obvhs::BvhBuildParams::medium_build(),
                &mut Default::default(),
            )
        };
        let triangles = in_order(&tris, &bvh.primitive_indices);
        let nodes: Vec<GpuNode> = bvh
            .nodes
            .iter()
            .map(|n| GpuNode {
                min: n.aabb.min.to_array(),
                prim_count: n.prim_count,
                max: n.aabb.max.to_array(),
                first_index: n.first_index,
            })
            .collect();
        let depth = tree_depth(&nodes);
        let prim_ids = bvh.primitive_indices.iter().map(|&i| ids[i as usize]).collect();
        let wide = if tris.is_empty() {
            obvhs::cwbvh::CwBvh::default()
        } else {
            obvhs::cwbvh::builder::build_cwbvh_from_tris(
                &tris,
                obvhs::BvhBuildParams::medium_build(),
                &mut Default::default(),
            )
        };
        let wide_triangles = in_order(&tris, &wide.primitive_indices);
        TraceScene { triangles, bvh, nodes, depth, prim_ids, wide, wide_triangles }
    }
}

/// How far behind its origin a shadow ray enters the CWBVH: twice the 1e-4
/// below which obvhs's node test ignores a box.
const WIDE_BACKOFF: f32 = 2e-4;

/// How many scenes' [`TraceScene`]s [`TraceScene::shared`] keeps.
const SHARED_SCENES: usize = 2;

impl TraceScene {
    /// The [`TraceScene`] of `scene`, built once per process for the same
    /// world triangles and shared: a frame's stages (the three levels'
    /// maps, the interpolation, the shading) would each build the same two
    /// BVHs. Keyed by a digest of every object's
    /// world positions and triangles, in order (what [`TraceScene::build`]
    /// reads); the last `SHARED_SCENES` scenes are kept (an animation's
    /// frames each pose another).
    pub fn shared(scene: &PosedScene) -> std::sync::Arc<TraceScene> {
        use std::sync::{Arc, Mutex};
        static CACHE: Mutex<Vec<(avis_pipeline::digest::Digest, Arc<TraceScene>)>> = Mutex::new(Vec::new());
        let mut key = avis_pipeline::digest::DigestBuilder::new("avis.trace-scene.v1");
        key.u64(scene.objects.len() as u64);
        for o in &scene.objects {
            key.u64(o.positions.len() as u64).bytes(bytemuck::cast_slice(&o.positions));
            key.u64(o.indices.len() as u64).bytes(bytemuck::cast_slice(&o.indices));
        }
        let key = key.finish();
        let found = CACHE.lock().map(|c| c.iter().find(|(k, _)| *k == key).map(|(_, t)| t.clone()));
        if let Ok(Some(ts)) = found {
            return ts;
        }
        // Built outside the lock (two stages asking at once build it twice, both the same).
        let ts = Arc::new(TraceScene::build(scene));
        if let Ok(mut c) = CACHE.lock() {
            if c.len() >= SHARED_SCENES {
                c.remove(0);
            }
            c.push((key, ts.clone()));
        }
        ts
    }

    /// The closest hit along a unit-direction ray (Möller–Trumbore for t and
    /// barycentrics; primary rays need no watertightness guarantee).
    pub fn closest(&self, origin: Vec3, dir: Vec3) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        self.traverse(origin, dir, f32::INFINITY, |p, d, u, w, r| {
            r.tmax = d;
            let (object, triangle) = self.prim_ids[p];
            best = Some(Hit { t: d, object, triangle, uv: (u, w) });
            true
        });
        best
    }

    /// Whether some triangle meets the segment from `origin` along the unit
    /// `dir` at 0 < t < `len`: the watertight test of the maps' shadow rays
    /// over the CWBVH ([`crate::visibility_maps::cpu::occluded`]), clipped
    /// at `len`, trying first the triangle that blocked the caller's last
    /// segment (`last`, updated; any blocker gives the same answer). Over
    /// the binary tree with Möller–Trumbore this was a third of the blend's
    /// time on the default scene (four segments per shading point).
    pub fn blocked_within(&self, origin: Vec3, dir: Vec3, len: f32, last: &mut Option<usize>) -> bool {
        self.any_hit_wide(origin.to_array(), dir.to_array(), len, last, |pre, tri| hits_before(pre, tri, len))
    }

    /// Whether `test` (a watertight test of the ray prepared from `origin`
    /// and `dir`) passes for some triangle whose boxes the ray meets within
    /// `reach`: the CWBVH any-hit walk of the maps' shadow rays
    /// ([`crate::visibility_maps::cpu::occluded_from`]) and the blend's
    /// segments. The triangle that passed last (`last`, updated) is tried
    /// first: any passing triangle gives the same answer.
    pub(crate) fn any_hit_wide(
        &self,
        origin: [f32; 3],
        dir: [f32; 3],
        reach: f32,
        last: &mut Option<usize>,
        test: impl Fn(&RayPre, &[[f32; 4]; 3]) -> bool,
    ) -> bool {
        if self.wide.nodes.is_empty() {
            return false;
        }
        let pre = prepare(origin, dir);
        if let Some(p) = *last
            && test(&pre, &self.wide_triangles[p])
        {
            return true;
        }
        // obvhs's CWBVH box test clamps its entry distance to 1e-4 whatever
        // the ray's tmin, so a triangle closer than that along the ray (a
        // sample on a box's underside 8e-5 above the floor, looking down)
        // would be missed. The boxes are walked from a point WIDE_BACKOFF
        // behind the origin, where every t ≥ 0 of the ray lies past that
        // clamp; the watertight test still takes the ray from its own origin.
        let d = Vec3A::from_array(dir);
        let ray = obvhs::ray::Ray::new(Vec3A::from_array(origin) - d * WIDE_BACKOFF, d, 0.0, reach + WIDE_BACKOFF);
        let mut found = None;
        self.wide.ray_traverse_miss(ray, |_, p| {
            if test(&pre, &self.wide_triangles[p]) {
                found = Some(p);
                0.0
            } else {
                f32::INFINITY
            }
        });
        if found.is_some() {
            *last = found;
        }
        found.is_some()
    }

    /// Traverses the BVH along the ray up to `tmax`, calling `on_hit(prim,
    /// t, u, w, ray)` for each triangle met at 0 < t < the ray's current
    /// tmax; `on_hit` may shorten the ray and returns whether to go on.
    fn traverse(
        &self,
        origin: Vec3,
        dir: Vec3,
        tmax: f32,
        mut on_hit: impl FnMut(usize, f32, f32, f32, &mut obvhs::ray::Ray) -> bool,
    ) {
        if self.bvh.nodes.is_empty() {
            return;
        }
        let ray = obvhs::ray::Ray::new(Vec3A::from(origin), Vec3A::from(dir), 0.0, tmax);
        let mut hit = obvhs::ray::RayHit::none();
        with_traversal_stack(|stack| {
            self.bvh.ray_traverse_dynamic(stack, ray, &mut hit, |node, r, _| {
                for p in node.first_index..node.first_index + node.prim_count {
                    let t = &self.triangles[p as usize];
                    let v = |k: usize| Vec3::new(t[k][0], t[k][1], t[k][2]);
                    let (e1, e2) = (v(1) - v(0), v(2) - v(0));
                    let pv = dir.cross(e2);
                    let det = e1.dot(pv);
                    if det.abs() < 1e-20 {
                        continue;
                    }
                    let inv = 1.0 / det;
                    let tv = origin - v(0);
                    let u = tv.dot(pv) * inv;
                    let qv = tv.cross(e1);
                    let w = dir.dot(qv) * inv;
                    let d = e2.dot(qv) * inv;
                    if u >= 0.0 && w >= 0.0 && u + w <= 1.0 && d > 0.0 && d < r.tmax && !on_hit(p as usize, d, u, w, r)
                    {
                        return false;
                    }
                }
                true
            })
        });
    }
}

thread_local! {
    /// Each thread's BVH traversal stack, reused from ray to ray.
    static TRAVERSAL_STACK: std::cell::RefCell<Vec<u32>> = std::cell::RefCell::new(Vec::with_capacity(64));
}

/// Runs `f` with this thread's traversal stack, emptied (a traversal that
/// stops at its first hit leaves nodes on it). A `Vec` per ray made the
/// threads contend for the allocator's lock: 13.7 M rays in the default
/// scene's maps, one `malloc` and `free` each.
pub fn with_traversal_stack<R>(f: impl FnOnce(&mut Vec<u32>) -> R) -> R {
    TRAVERSAL_STACK.with(|cell| match cell.try_borrow_mut() {
        Ok(mut stack) => {
            stack.clear();
            f(&mut stack)
        }
        // A traversal inside another's callback: a stack of its own.
        Err(_) => f(&mut Vec::with_capacity(64)),
    })
}

fn tree_depth(nodes: &[GpuNode]) -> usize {
    let mut deepest = 0;
    let mut stack = if nodes.is_empty() { vec![] } else { vec![(0usize, 0usize)] };
    while let Some((i, d)) = stack.pop() {
        deepest = deepest.max(d);
        if nodes[i].prim_count == 0 {
            let c = nodes[i].first_index as usize;
            stack.push((c, d + 1));
            stack.push((c + 1, d + 1));
        }
    }
    deepest
}

/// Per-ray constants of the watertight test: the dominant axis kz, the
/// other two (swapped to keep the winding), and the shear.
#[derive(Clone, Copy, Debug)]
pub struct RayPre {
    /// Origin.
    pub origin: [f32; 3],
    /// Axis indices kx, ky, kz.
    pub k: [usize; 3],
    /// Shear Sx, Sy, Sz.
    pub s: [f32; 3],
}

/// Prepares a ray with unit (or any non-zero) direction `d`.
pub fn prepare(origin: [f32; 3], d: [f32; 3]) -> RayPre {
    let a = d.map(f32::abs);
    let kz = if a[0] > a[1] {
        if a[0] > a[2] { 0 } else { 2 }
    } else if a[1] > a[2] {
        1
    } else {
        2
    };
    let mut kx = (kz + 1) % 3;
    let mut ky = (kx + 1) % 3;
    if d[kz] < 0.0 {
        std::mem::swap(&mut kx, &mut ky);
    }
    RayPre { origin, k: [kx, ky, kz], s: [d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]] }
}

/// Whether the ray hits the triangle at some t > 0 (watertight: a ray
/// through a shared edge hits exactly one of the two triangles, or both).
/// The paper's double-precision fallback for U = V = W = 0 is left out in
/// both twins, which keeps them computing the same f32 operations.
pub fn hits(r: &RayPre, tri: &[[f32; 4]; 3]) -> bool {
    edge_test(r, tri).is_some_and(|(t, det)| (t > 0.0 && det > 0.0) || (t < 0.0 && det < 0.0))
}

/// Whether the ray hits the triangle at some 0 < t < `len` ([`hits`]'s
/// test, its distance compared unscaled: t·det against len·det).
pub fn hits_before(r: &RayPre, tri: &[[f32; 4]; 3], len: f32) -> bool {
    edge_test(r, tri).is_some_and(
        |(t, det)| {
            if det > 0.0 { t > 0.0 && t < len * det } else { t < 0.0 && t > len * det }
        },
    )
}

/// The watertight test's edge functions: None where the ray misses the
/// triangle (or meets it edge-on), else its distance times the determinant
/// and the determinant.
fn edge_test(r: &RayPre, tri: &[[f32; 4]; 3]) -> Option<(f32, f32)> {
    let [kx, ky, kz] = r.k;
    let sub = |v: &[f32; 4]| [v[0] - r.origin[0], v[1] - r.origin[1], v[2] - r.origin[2]];
    let (a, b, c) = (sub(&tri[0]), sub(&tri[1]), sub(&tri[2]));
    let ax = a[kx] - r.s[0] * a[kz];
    let ay = a[ky] - r.s[1] * a[kz];
    let bx = b[kx] - r.s[0] * b[kz];
    let by = b[ky] - r.s[1] * b[kz];
    let cx = c[kx] - r.s[0] * c[kz];
    let cy = c[ky] - r.s[1] * c[kz];
    let u = cx * by - cy * bx;
    let v = ax * cy - ay * cx;
    let w = bx * ay - by * ax;
    if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
        return None;
    }
    let det = u + v + w;
    if det == 0.0 {
        return None;
    }
    Some((u * (r.s[2] * a[kz]) + v * (r.s[2] * b[kz]) + w * (r.s[2] * c[kz]), det))
}

/// Moves `p` off its surface along the geometric normal `n`, by an amount
/// that scales with the coordinates' magnitude (integer ULP steps), or by a
/// small constant near the origin (Wächter & Binder 2019).
pub fn offset_origin(p: Vec3, n: Vec3) -> Vec3 {
    const ORIGIN: f32 = 1.0 / 32.0;
    const FLOAT_SCALE: f32 = 1.0 / 65536.0;
    const INT_SCALE: f32 = 256.0;
    let step = |p: f32, n: f32| {
        let of = (INT_SCALE * n) as i32;
        let pi = f32::from_bits((p.to_bits() as i32 + if p < 0.0 { -of } else { of }) as u32);
        if p.abs() < ORIGIN { p + FLOAT_SCALE * n } else { pi }
    };
    Vec3::new(step(p.x, n.x), step(p.y, n.y), step(p.z, n.z))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shared_edges_are_watertight() {
        // Two triangles sharing the diagonal of a unit square; rays through points on the diagonal.
        let quad = [
            [[0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0]],
            [[0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]],
        ];
        for k in 1..100 {
            let x = k as f32 / 100.0;
            let r = prepare([x, x, 1.0], [0.0, 0.0, -1.0]);
            assert!(hits(&r, &quad[0]) || hits(&r, &quad[1]), "gap at {x}");
        }
        // Behind the origin: no hit.
        let r = prepare([0.5, 0.25, -1.0], [0.0, 0.0, -1.0]);
        assert!(!hits(&r, &quad[0]));
    }

    #[test]
    fn offsets_leave_the_surface() {
        for p in [Vec3::new(0.0, 0.0, 0.0), Vec3::new(1e4, -3.0, 2.5), Vec3::new(-0.01, 7.0, 1e-6)] {
            let o = offset_origin(p, Vec3::Y);
            assert!(o.y > p.y && o.x == p.x && o.z == p.z, "{p} → {o}");
        }
    }
}
