//! Finding a point's samples and blending their SSDFs.

use crate::primary::ShadingPointIn;
use crate::trace::TraceScene;
use crate::visibility_maps::{cpu, onb};
use avis_pipeline::artifact::{MapLayout, NO_PARENT, Sample, SampleSet, Ssdf};
use glam::Vec3;
use std::collections::HashMap;

/// Hash maps keyed by small integers: foldhash's fixed-seed hasher
/// (deterministic, several times faster than SipHash on these keys).
type FastMap<K, V> = HashMap<K, V, foldhash::fast::FixedState>;

/// One spatial hash: cells of `size`, sample indices per cell.
struct Grid {
    size: f32,
    cells: FastMap<(i64, i64, i64), Vec<u32>>,
}

/// A spatial hash of the samples, one per object and spacing (each with
/// cells of twice that spacing), so a query on a finely sampled head
/// beside a coarsely sampled floor sees only its own neighbourhood: a
/// single grid sized by the floor's spacing put thousands of the head's
/// samples in every query.
pub struct SampleIndex {
    /// Per object: its grids, one per distinct spacing.
    objects: FastMap<u32, Vec<Grid>>,
    /// Unique per index built in this process, so a thread's remembered
    /// query ([`Near`]) is never taken for another index's.
    id: u64,
}

fn key(p: Vec3, size: f32) -> (i64, i64, i64) {
    ((p.x / size).floor() as i64, (p.y / size).floor() as i64, (p.z / size).floor() as i64)
}

impl SampleIndex {
    /// Indexes `samples`.
    pub fn new(samples: &SampleSet) -> Self {
        let mut by_spacing: FastMap<(u32, u32), Grid> = FastMap::default();
        for (i, s) in samples.samples.iter().enumerate() {
            let size = 2.0 * s.spacing.max(1e-6);
            let grid = by_spacing
                .entry((s.object, size.to_bits()))
                .or_insert_with(|| Grid { size, cells: FastMap::default() });
            grid.cells.entry(key(s.position, size)).or_default().push(i as u32);
        }
        let mut objects: FastMap<u32, Vec<Grid>> = FastMap::default();
        let mut keys: Vec<(u32, u32)> = by_spacing.keys().copied().collect();
        keys.sort_unstable();
        for k in keys {
            let grid = by_spacing.remove(&k).expect("a key just listed");
            objects.entry(k.0).or_default().push(grid);
        }
        static NEXT_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        SampleIndex { objects, id: NEXT_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed) }
    }

    /// Indices of the samples of `object` in the 27 cells around `p` of
    /// each of its grids (every sample within twice its own spacing of `p`
    /// is among them), ascending, into `near.found`; the last query's list
    /// is kept when `p` falls in the same cell of each grid as it did:
    /// the list depends on those cells alone, and neighbouring pixels'
    /// points mostly share them (a floor sample's cell spans many pixels),
    /// so the 27 hash lookups per grid and the sort run once per change of cell.
    fn near_memo(&self, p: Vec3, object: u32, near: &mut Near) {
        near.keys_now.clear();
        near.keys_now.extend(self.grids(object).map(|g| key(p, g.size)));
        if near.index == Some(self.id) && near.object == object && near.keys_now == near.keys {
            return;
        }
        near.found.clear();
        for (grid, &k) in self.grids(object).zip(&near.keys_now) {
            grid.gather(k, &mut near.found);
        }
        near.found.sort_unstable();
        std::mem::swap(&mut near.keys, &mut near.keys_now);
        near.object = object;
        near.index = Some(self.id);
    }

    fn grids(&self, object: u32) -> impl Iterator<Item = &Grid> {
        self.objects.get(&object).into_iter().flatten()
    }
}

impl Grid {
    /// Appends the indices in the 27 cells around cell `k`.
    fn gather(&self, (x, y, z): (i64, i64, i64), out: &mut Vec<u32>) {
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(v) = self.cells.get(&(x + dx, y + dy, z + dz)) {
                        out.extend_from_slice(v);
                    }
                }
            }
        }
    }
}

/// The last neighbourhood query of a thread ([`SampleIndex::near_memo`]).
#[derive(Default)]
struct Near {
    /// The index (its id) whose query `object`, `keys` and `found`
    /// describe; None before the first.
    index: Option<u64>,
    object: u32,
    /// The query point's cell in each of the object's grids.
    keys: Vec<(i64, i64, i64)>,
    /// The samples in those cells' neighbourhoods, ascending.
    found: Vec<u32>,
    /// The current query's cells (a reused buffer).
    keys_now: Vec<(i64, i64, i64)>,
}

/// One SSDF map and the frame it lives in.
#[derive(Clone, Copy)]
struct MapRef<'a> {
    values: &'a [f32],
    /// The sample whose map this is (unused for a point's own map).
    sample: u32,
    layout: MapLayout,
    /// Where the map was traced (world).
    origin: Vec3,
    t: Vec3,
    b: Vec3,
    n: Vec3,
}

impl MapRef<'_> {
    /// Bilinear lookup in world direction `w`: periodic in φ, clamped in θ.
    fn lookup(&self, w: Vec3) -> f32 {
        let (x, y, z) = self.local(w);
        let mut phi = crate::atan::atan2(y, x);
        if phi < 0.0 {
            phi += std::f32::consts::TAU;
        }
        let theta = crate::atan::atan2((x * x + y * y).sqrt(), z);
        self.bilinear(phi, theta)
    }

    /// `w` in this map's frame.
    fn local(&self, w: Vec3) -> (f32, f32, f32) {
        (self.t.dot(w), self.b.dot(w), self.n.dot(w))
    }

    /// The bilinear read at (φ ∈ [0, 2π], θ ≥ 0).
    fn bilinear(&self, phi: f32, theta: f32) -> f32 {
        let (np, nt) = (self.layout.n_phi as usize, self.layout.n_theta as usize);
        // fx ∈ [−½, Nφ − ½] and fy ≥ 0: floors by truncation of a positive
        // number (libm's floorf is a call on baseline x86-64), the φ wrap by
        // comparison (no integer division).
        let fx = phi / std::f32::consts::TAU * np as f32 - 0.5;
        let i0f = ((fx + 1.0) as i32 - 1) as f32;
        let ax = fx - i0f;
        let i0 = if i0f < 0.0 { np - 1 } else { (i0f as usize).min(np - 1) };
        let i1 = if i0 + 1 == np { 0 } else { i0 + 1 };
        let fy = (theta / self.layout.theta_max * nt as f32 - 0.5).clamp(0.0, (nt - 1) as f32);
        let j0 = (fy as usize).min(nt.saturating_sub(2));
        let ay = if nt > 1 { fy - j0 as f32 } else { 0.0 };
        let j1 = (j0 + 1).min(nt - 1);
        let v = |i: usize, j: usize| self.values[j * np + i];
        let top = v(i0, j0) + (v(i1, j0) - v(i0, j0)) * ax;
        let bottom = v(i0, j1) + (v(i1, j1) - v(i0, j1)) * ax;
        top + (bottom - top) * ay
    }
}

/// The SSDF of one shading point: blended samples, or its own map.
pub struct Field<'a> {
    maps: Vec<(MapRef<'a>, f32)>,
    own: Option<(Vec<f32>, MapRef<'static>)>,
}

impl Field<'_> {
    /// True when no sample qualified and the point traced its own map.
    pub fn own_map(&self) -> bool {
        self.own.is_some()
    }

    /// The blended samples and their weights (summing to 1); empty for a
    /// point that traced its own map.
    pub fn blend(&self) -> Vec<(u32, f32)> {
        self.maps.iter().map(|(m, w)| (m.sample, *w)).collect()
    }

    /// The point's own SSDF map and its frame (t, b, n), if it traced one.
    pub fn own(&self) -> Option<(&[f32], [Vec3; 3])> {
        self.own.as_ref().map(|(v, m)| (&v[..], [m.t, m.b, m.n]))
    }

    /// D(ω) for a world direction.
    pub fn d(&self, w: Vec3) -> f32 {
        if let Some((values, m)) = &self.own {
            return MapRef { values, ..*m }.lookup(w);
        }
        if self.maps.len() == 1 {
            return self.blended(|_, m| m.lookup(w));
        }
        // Up to four maps' angles at once (the same bits as `lookup`'s),
        // then each map's bilinear read.
        let lane = |k: usize| self.maps[k.min(self.maps.len() - 1)].0.local(w);
        let [l0, l1, l2, l3] = [lane(0), lane(1), lane(2), lane(3)];
        let x = glam::Vec4::new(l0.0, l1.0, l2.0, l3.0);
        let y = glam::Vec4::new(l0.1, l1.1, l2.1, l3.1);
        let z = glam::Vec4::new(l0.2, l1.2, l2.2, l3.2);
        let phi = crate::atan::atan2_4(y, x);
        let phi = glam::Vec4::select(phi.cmplt(glam::Vec4::ZERO), phi + std::f32::consts::TAU, phi);
        let theta = crate::atan::atan2_4((x * x + y * y).sqrt(), z);
        let d = self.bilinear_4(phi, theta);
        self.blended(|k, _| d[k])
    }

    /// [`MapRef::bilinear`] of up to four maps (lane k: map k, or the last
    /// map again), each at its own (φ, θ): the maps share one layout, so
    /// the texel coordinates and the lerps run four lanes at once, the same
    /// operations in the same order as the scalar read (the same bits).
    fn bilinear_4(&self, phi: glam::Vec4, theta: glam::Vec4) -> [f32; 4] {
        use glam::Vec4;
        let layout = self.maps[0].0.layout;
        let (np, nt) = (layout.n_phi as usize, layout.n_theta as usize);
        let fx = phi / Vec4::splat(std::f32::consts::TAU) * Vec4::splat(np as f32) - Vec4::splat(0.5);
        let i0f = ((fx + Vec4::ONE).as_ivec4() - glam::IVec4::ONE).as_vec4();
        let ax = fx - i0f;
        let fy = (theta / Vec4::splat(layout.theta_max) * Vec4::splat(nt as f32) - Vec4::splat(0.5))
            .max(Vec4::ZERO)
            .min(Vec4::splat((nt - 1) as f32));
        let (i0f, fy_a) = (i0f.to_array(), fy.to_array());
        let mut j0f = [0.0f32; 4];
        let (mut v00, mut v10, mut v01, mut v11) = ([0.0f32; 4], [0.0f32; 4], [0.0f32; 4], [0.0f32; 4]);
        for k in 0..4 {
            let m = &self.maps[k.min(self.maps.len() - 1)].0;
            let i0 = if i0f[k] < 0.0 { np - 1 } else { (i0f[k] as usize).min(np - 1) };
            let i1 = if i0 + 1 == np { 0 } else { i0 + 1 };
            let j0 = (fy_a[k] as usize).min(nt.saturating_sub(2));
            let j1 = (j0 + 1).min(nt - 1);
            j0f[k] = j0 as f32;
            let v = |i: usize, j: usize| m.values[j * np + i];
            (v00[k], v10[k], v01[k], v11[k]) = (v(i0, j0), v(i1, j0), v(i0, j1), v(i1, j1));
        }
        let ay = if nt > 1 { fy - Vec4::from_array(j0f) } else { Vec4::ZERO };
        let (v00, v10, v01, v11) = (Vec4::from(v00), Vec4::from(v10), Vec4::from(v01), Vec4::from(v11));
        let top = v00 + (v10 - v00) * ax;
        let bottom = v01 + (v11 - v01) * ax;
        (top + (bottom - top) * ay).to_array()
    }

    /// The weighted blend of the maps' values, `value(k, map)` being map
    /// k's D in the direction asked (one expression for every path, so
    /// each gives the same bits).
    fn blended(&self, mut value: impl FnMut(usize, &MapRef<'_>) -> f32) -> f32 {
        let total: f32 = self.maps.iter().map(|(_, wt)| wt).sum();
        if self.maps.len() == 1 {
            return value(0, &self.maps[0].0) * self.maps[0].1 / total;
        }
        self.maps.iter().enumerate().map(|(k, (m, wt))| value(k, m) * wt).sum::<f32>() / total
    }
}

/// Each blended map's D at the cell-grid nodes of one point frame, for
/// the frames that many points share (a flat floor, a box's faces): a
/// neighbouring point on the same face blends mostly the same samples in
/// the same directions, so a map's value at a node is read once per
/// (frame, sample) instead of once per point. Blocks of
/// `node_count` values (NaN: not read yet), filled as the points ask; the
/// values are the bits [`Field::d`] would compute, so a point's field is
/// unchanged. A thread keeps one; past [`NodeCache::MAX_BLOCKS`] it starts
/// afresh (between points).
pub struct NodeCache {
    node_count: usize,
    blocks: FastMap<(u32, u32), usize>,
    values: Vec<f32>,
}

impl NodeCache {
    /// Most (frame, sample) blocks kept: 4 096 × 637 nodes (depth 1) is 10 MB.
    pub const MAX_BLOCKS: usize = 4096;

    /// A cache for a grid of `node_count` nodes.
    pub fn new(node_count: usize) -> Self {
        NodeCache { node_count, blocks: FastMap::default(), values: Vec::new() }
    }

    /// The block of each of `field`'s maps in frame `frame`, added where
    /// new; None for a point that traced its own map.
    pub fn blocks_for(&mut self, field: &Field<'_>, frame: u32) -> Option<[usize; MAX_BLEND]> {
        if field.own.is_some() || field.maps.is_empty() {
            return None;
        }
        if self.blocks.len() + MAX_BLEND > Self::MAX_BLOCKS {
            self.blocks.clear();
            self.values.clear();
        }
        let mut out = [usize::MAX; MAX_BLEND];
        for (k, (m, _)) in field.maps.iter().enumerate() {
            let next = self.blocks.len();
            let b = *self.blocks.entry((frame, m.sample)).or_insert(next);
            if b == next {
                self.values.resize((next + 1) * self.node_count, f32::NAN);
            }
            out[k] = b * self.node_count;
        }
        Some(out)
    }

    /// D(ω) of `field` at grid node `node` (world direction `w()`, computed
    /// only if a map's value there is not cached yet), its maps' values read
    /// from (or stored in) `blocks`: the same bits as `field.d(w())`.
    pub fn d(&mut self, field: &Field<'_>, blocks: &[usize; MAX_BLEND], node: usize, w: impl Fn() -> Vec3) -> f32 {
        let mut dir = None;
        field.blended(|k, m| {
            let slot = &mut self.values[blocks[k] + node];
            if slot.is_nan() {
                *slot = m.lookup(*dir.get_or_insert_with(&w));
            }
            *slot
        })
    }
}

/// Turns the Shepard weights `w` into moving-least-squares weights with
/// linear precision: the blend is the value at the point of the weighted
/// least-squares plane a + b·u through the samples' fields (u: a sample's
/// offset in the point's tangent plane), so a field that varies linearly
/// along the surface is reproduced exactly whatever the samples' layout.
/// Shepard weights alone reproduce only constants: a point off-centre
/// among its samples took their mean, and the parallax of a shadow edge
/// between samples blurred it (glossy_studio's floor, SSDF visibility
/// alone 6.1 % → 4.5 %). The coefficient of sample i is
/// wᵢ (1 − mᵀ C⁻¹ (uᵢ − m)) / Σw, with m, C the weighted mean and
/// covariance of the offsets; they sum to 1 and may be negative. A ridge
/// of (0.1 r)² on C keeps collinear or lone samples near Shepard's weights.
fn linear_precision(maps: &mut [(MapRef<'_>, f32)], p: &ShadingPointIn, r: f32) {
    let (t, b) = onb(p.geometric);
    let uv: Vec<(f64, f64)> = maps
        .iter()
        .map(|(m, _)| {
            let s = m.origin - p.position;
            (t.dot(s) as f64, b.dot(s) as f64)
        })
        .collect();
    let wsum: f64 = maps.iter().map(|(_, w)| *w as f64).sum();
    let mean = maps.iter().zip(&uv).fold((0.0, 0.0), |a, ((_, w), u)| (a.0 + *w as f64 * u.0, a.1 + *w as f64 * u.1));
    let mean = (mean.0 / wsum, mean.1 / wsum);
    let ridge = (RIDGE * r as f64).powi(2);
    let (mut cxx, mut cxy, mut cyy) = (ridge, 0.0, ridge);
    for ((_, w), u) in maps.iter().zip(&uv) {
        let (dx, dy) = (u.0 - mean.0, u.1 - mean.1);
        let w = *w as f64 / wsum;
        cxx += w * dx * dx;
        cxy += w * dx * dy;
        cyy += w * dy * dy;
    }
    let det = cxx * cyy - cxy * cxy;
    // g = C⁻¹ m: the coefficient of sample i is wᵢ (1 − g·(uᵢ − m)).
    let g = ((cyy * mean.0 - cxy * mean.1) / det, (cxx * mean.1 - cxy * mean.0) / det);
    for ((_, w), u) in maps.iter_mut().zip(&uv) {
        let k = 1.0 - g.0 * (u.0 - mean.0) - g.1 * (u.1 - mean.1);
        *w = (*w as f64 / wsum * k) as f32;
    }
}

/// Ridge of the linear fit, as a fraction of the blend radius r (0.05 to
/// 0.1 measured best on glossy_studio; 0.4 gave back half the gain).
const RIDGE: f64 = 0.1;

/// The frame (t, b, n) a sample's SSDF is read in: the frame its map was
/// traced in. The GPU twin uploads the same.
pub fn sample_frame(s: &Sample) -> [Vec3; 3] {
    let n = s.normal.normalize_or(Vec3::Y);
    let (t, b) = onb(n);
    [t, b, n]
}

fn map_of<'a>(ssdf: &'a Ssdf, i: usize, s: &Sample) -> MapRef<'a> {
    let [t, b, n] = sample_frame(s);
    MapRef { values: ssdf.map(i), sample: i as u32, layout: ssdf.layout, origin: s.position, t, b, n }
}

/// Whether the point and the sample see each other: the segment between
/// them, both ends lifted off the surface by half the sample's spacing (so
/// the chord of a convex surface stays outside it), meets no triangle. A
/// sample across an occluder (a floor sample under a box, beside a floor
/// point outside it) has another visibility altogether and is not blended.
/// `last` is the thread's last blocking triangle ([`TraceScene::blocked_within`]).
fn sees(ts: &TraceScene, p: &ShadingPointIn, s: &Sample, last: &mut Option<usize>) -> bool {
    let lift = 0.5 * s.spacing;
    let a = p.position + p.geometric * lift;
    let b = s.position + s.normal * lift;
    let (dir, len) = ((b - a).normalize_or_zero(), (b - a).length());
    if len <= 0.0 || dir == Vec3::ZERO {
        return true;
    }
    !ts.blocked_within(a, dir, len, last)
}

/// Most samples blended into one point's field.
pub const MAX_BLEND: usize = 4;

/// Buffers one thread reuses from point to point (a fresh `Vec` per point
/// and query made the two threads contend for the allocator's lock: a
/// fifth of the stage's time went to `malloc`, `free` and futex wake-ups).
#[derive(Default)]
pub struct Scratch {
    near: Near,
    /// Candidates: (sample, distance, n·nₛ).
    candidates: Vec<(u32, f32, f32)>,
    /// Those within the blend radius: (sample, weight).
    weighted: Vec<(u32, f32)>,
    /// The triangle that blocked the last point-to-sample segment.
    blocker: Option<usize>,
}

/// The field of point `p`.
pub fn field<'a>(
    index: &SampleIndex,
    samples: &'a SampleSet,
    ssdf: &'a Ssdf,
    ts: &TraceScene,
    p: &ShadingPointIn,
    beta: f32,
) -> Field<'a> {
    field_with(&mut Scratch::default(), index, samples, ssdf, ts, p, beta)
}

/// [`field`] with a thread's reused buffers.
pub fn field_with<'a>(
    scratch: &mut Scratch,
    index: &SampleIndex,
    samples: &'a SampleSet,
    ssdf: &'a Ssdf,
    ts: &TraceScene,
    p: &ShadingPointIn,
    beta: f32,
) -> Field<'a> {
    let cos_beta = beta.cos();
    // Candidates: same object, normal within β, within twice their own spacing.
    let Scratch { near, candidates: near_ok, weighted, blocker } = scratch;
    index.near_memo(p.position, p.object, near);
    near_ok.clear();
    for &i in near.found.iter() {
        // The index holds `p.object`'s samples alone. The normal first (no
        // root), then the distance: a squared distance past (2 spacing)²
        // by a margin far above the root's rounding is past 2 spacing, and
        // only the rest take the root (the same decisions, fewer roots).
        let s = &samples.samples[i as usize];
        let agreement = s.normal.dot(p.geometric);
        if agreement < cos_beta {
            continue;
        }
        let (offset, reach) = (s.position - p.position, 2.0 * s.spacing);
        if offset.length_squared() > reach * reach * (1.0 + 1e-4) {
            continue;
        }
        let d = offset.length();
        if d > reach {
            continue;
        }
        if d < 1e-6 {
            // At a sample: that sample alone, so the point reproduces it exactly.
            return Field { maps: vec![(map_of(ssdf, i as usize, s), 1.0)], own: None };
        }
        near_ok.push((i, d, agreement));
    }
    // The local spacing is the finest candidate's: level 2 put those samples
    // here because the coarser ones disagree, so a coarse sample farther than
    // twice the local spacing is not blended (it would outweigh the fine ones).
    let local = near_ok.iter().map(|&(i, _, _)| samples.samples[i as usize].spacing).fold(f32::INFINITY, f32::min);
    let r = 2.0 * local;
    weighted.clear();
    weighted.extend(
        near_ok.iter().filter(|&&(_, d, _)| d <= r).map(|&(i, d, agreement)| {
            (i, (1.0 - d / r).powi(2) * ((agreement - cos_beta) / (1.0 - cos_beta)).max(1e-6))
        }),
    );
    // The four best-weighted samples that see the point carry the blend
    // (ties by index: deterministic). Sorted by weight first (stable, from
    // index order), the visibility test runs only until four pass: the
    // same four as testing every candidate and sorting those that pass.
    weighted.sort_by(|a, b| b.1.total_cmp(&a.1));
    let mut maps = Vec::with_capacity(MAX_BLEND);
    for &(i, w) in weighted.iter() {
        if maps.len() == MAX_BLEND {
            break;
        }
        let s = &samples.samples[i as usize];
        if sees(ts, p, s, blocker) {
            maps.push((map_of(ssdf, i as usize, s), w));
        }
    }
    if !maps.is_empty() {
        linear_precision(&mut maps, p, r);
        return Field { maps, own: None };
    }
    // No sample qualifies: trace this point's own map and transform it.
    let own = Sample {
        object: p.object,
        position_object: p.position,
        normal_object: p.geometric,
        position: p.position,
        normal: p.geometric,
        level: 0,
        parent: NO_PARENT,
        spacing: 0.0,
    };
    let vis = cpu::trace_with(ts, &[own], &ssdf.layout);
    let sd = crate::distance_transform::cpu::transform(&vis, ssdf.d_max);
    let n = p.geometric;
    let (t, b) = onb(n);
    Field {
        maps: vec![],
        own: Some((
            sd.values,
            MapRef { values: &[], sample: u32::MAX, layout: ssdf.layout, origin: p.position, t, b, n },
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The four-lane read (angles and bilinear lerps in lanes) gives the
    /// bits of each map's scalar `lookup`, blended the same way, for one to
    /// four maps in tilted frames and directions all over the sphere
    /// (the φ wrap, the θ clamp at both ends and the pole included).
    #[test]
    fn four_lane_reads_give_the_scalar_bits() {
        let layout = MapLayout { n_phi: 16, n_theta: 6, theta_max: 1.9 };
        let mut s = 11u64;
        let mut next = || {
            s = crate::random::splitmix64(s);
            (s >> 40) as f32 / (1u64 << 24) as f32
        };
        let values: Vec<Vec<f32>> = (0..4).map(|_| (0..16 * 6).map(|_| next() - 0.5).collect()).collect();
        let normals: Vec<Vec3> = (0..4).map(|_| Vec3::new(next() - 0.5, 1.0, next() - 0.5).normalize()).collect();
        let mut checked = 0;
        for count in 1..=4 {
            let maps: Vec<(MapRef<'_>, f32)> = (0..count)
                .map(|k| {
                    let (t, b) = onb(normals[k]);
                    let m = MapRef {
                        values: &values[k],
                        sample: k as u32,
                        layout,
                        origin: Vec3::ZERO,
                        t,
                        b,
                        n: normals[k],
                    };
                    (m, 0.1 + next())
                })
                .collect();
            let field = Field { maps, own: None };
            for i in 0..2000 {
                let w = if i == 0 {
                    normals[0]
                } else {
                    Vec3::new(next() - 0.5, next() - 0.5, next() - 0.5).normalize_or(Vec3::Y)
                };
                let want = field.blended(|_, m| m.lookup(w));
                assert_eq!(field.d(w).to_bits(), want.to_bits(), "{count} maps, direction {w:?}");
                checked += 1;
            }
        }
        assert_eq!(checked, 8000);
    }

    /// Four samples around a point that is off-centre among them, each map
    /// constant at a value linear in the sample's position: the blend gives
    /// the linear function's value at the point (Shepard's weights would
    /// give a weighted mean of the four, 0.13 away here), and the weights
    /// sum to 1.
    #[test]
    fn a_field_linear_along_the_surface_is_reproduced_off_centre() {
        let layout = MapLayout { n_phi: 4, n_theta: 2, theta_max: 2.0 };
        let f = |p: Vec3| 2.0 + 3.0 * p.x - 1.5 * p.z;
        let origins = [Vec3::ZERO, Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.2, 0.0, 0.9)];
        let values: Vec<Vec<f32>> = origins.iter().map(|&o| vec![f(o); 8]).collect();
        let p = ShadingPointIn {
            pixel: 0,
            weight: 1.0,
            object: 0,
            position: Vec3::new(0.25, 0.0, 0.15),
            normal: Vec3::Y,
            geometric: Vec3::Y,
            uv: [0.0; 2],
            footprint: 0.0,
        };
        let r = 2.0;
        let (t, b) = onb(Vec3::Y);
        let mut maps: Vec<(MapRef<'_>, f32)> = origins
            .iter()
            .zip(&values)
            .enumerate()
            .map(|(i, (&o, v))| {
                let w = (1.0 - (o - p.position).length() / r).powi(2);
                (MapRef { values: v, sample: i as u32, layout, origin: o, t, b, n: Vec3::Y }, w)
            })
            .collect();
        let shepard = Field { maps: maps.clone(), own: None }.d(Vec3::Y);
        linear_precision(&mut maps, &p, r);
        let sum: f32 = maps.iter().map(|(_, w)| w).sum();
        assert!((sum - 1.0).abs() < 1e-6, "weights sum to {sum}");
        // The ridge (0.1 r)² flattens the plane a little: measured 0.0099 off here, Shepard 0.128.
        let got = Field { maps, own: None }.d(Vec3::Y);
        let want = f(p.position);
        println!("linear {got}, Shepard {shepard}, exact {want}");
        assert!((got - want).abs() < 0.02, "linear-precision blend {got} vs {want}");
        assert!((shepard - want).abs() > 4.0 * (got - want).abs(), "Shepard {shepard}, linear {got}, want {want}");
    }
}
