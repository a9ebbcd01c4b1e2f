//! Placing, refining and linking samples.

use super::SamplingParams;
use avis_pipeline::artifact::{NO_PARENT, PosedScene, Sample, SampleSet, VisibilityMaps};
use glam::{Mat3, Vec3};
use rayon::prelude::*;
use std::collections::HashMap;

use crate::random::splitmix64 as hash;

fn unit(x: u64) -> f32 {
    (x >> 40) as f32 / (1u64 << 24) as f32
}

/// R2 sequence point k with a per-triangle offset, folded into the triangle.
fn point_in_triangle(a: Vec3, b: Vec3, c: Vec3, k: u32, offset: (f32, f32)) -> Vec3 {
    const G: f64 = 1.324_717_957_244_746;
    let (a1, a2) = (1.0 / G, 1.0 / (G * G));
    let mut u = ((offset.0 as f64 + a1 * (k + 1) as f64).fract()) as f32;
    let mut v = ((offset.1 as f64 + a2 * (k + 1) as f64).fract()) as f32;
    if u + v > 1.0 {
        u = 1.0 - u;
        v = 1.0 - v;
    }
    a + (b - a) * u + (c - a) * v
}

fn make_sample(scene: &PosedScene, object: usize, p: Vec3, n: Vec3, level: u8, parent: u32, spacing: f32) -> Sample {
    let m = scene.objects[object].object_to_world;
    let inv = m.inverse();
    let n_obj = (Mat3::from_mat4(m).transpose() * n).normalize_or(n);
    Sample {
        object: object as u32,
        position_object: inv.transform_point3(p),
        normal_object: n_obj,
        position: p,
        normal: n,
        level,
        parent,
        spacing,
    }
}

/// Points at spacing `spacing[object]` on the triangles `accept` admits, for `level` (its own hash stream).
fn scatter(
    scene: &PosedScene,
    spacing: &[f32],
    seed: u64,
    level: u8,
    accept: &dyn Fn(usize, Vec3, Vec3, Vec3) -> bool,
) -> Vec<(usize, Vec3, Vec3)> {
    let mut out = Vec::new();
    for (oi, o) in scene.objects.iter().enumerate() {
        let s = spacing[oi];
        for (ti, t) in o.indices.iter().enumerate() {
            let [a, b, c] = t.map(|i| o.positions[i as usize]);
            if !accept(oi, a, b, c) {
                continue;
            }
            let cross = (b - a).cross(c - a);
            let area = 0.5 * cross.length();
            let Some(n) = cross.try_normalize() else { continue };
            let h = hash(seed ^ hash((level as u64) << 56 ^ (oi as u64) << 32 ^ ti as u64));
            let count = (area / (s * s) + unit(h)).floor() as u32;
            let offset = (unit(hash(h)), unit(hash(h ^ 1)));
            for k in 0..count {
                out.push((oi, point_in_triangle(a, b, c, k, offset), n));
            }
        }
    }
    out
}

/// The level-1 spacing in world units: `base_spacing` × the scene's
/// bounds diagonal.
pub fn base_spacing(scene: &PosedScene, p: &SamplingParams) -> f32 {
    (p.base_spacing * scene.bounds.diagonal()).max(1e-6)
}

/// The diagonal of object `o`'s own bounds at its own scale: the
/// object-space bounds × the transform's scale, so rigid motion keeps it.
fn object_diagonal(o: &avis_pipeline::artifact::PosedObject) -> f32 {
    let m = o.object_to_world;
    let inv = m.inverse();
    let (lo, hi) = o
        .positions
        .iter()
        .map(|&x| inv.transform_point3(x))
        .fold((Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)), |(lo, hi), x| (lo.min(x), hi.max(x)));
    let scale = Mat3::from_mat4(m).determinant().abs().cbrt();
    if lo.cmple(hi).all() { (hi - lo).length() * scale } else { 0.0 }
}

/// Level-1 spacing per object: `base_spacing` × the smaller of the scene's
/// and the object's own bounds diagonal. A head on a wide floor has detail
/// at its own scale; at the scene's it would get a handful of samples,
/// too few for any two to have normals within β, and then nothing between
/// them can be blended or refined.
pub fn object_spacings(scene: &PosedScene, p: &SamplingParams) -> Vec<f32> {
    let whole = base_spacing(scene, p);
    scene
        .objects
        .iter()
        .map(|o| {
            let own = p.base_spacing * object_diagonal(o);
            if own > 1e-6 { own.min(whole) } else { whole }
        })
        .collect()
}

/// Level 1: area-uniform samples at each object's spacing (all widened by
/// one factor if the budget demands).
pub fn level_one(scene: &PosedScene, p: &SamplingParams) -> SampleSet {
    let mut spacing = object_spacings(scene, p);
    let expected: f32 = scene
        .objects
        .iter()
        .zip(&spacing)
        .map(|(o, s)| {
            let area: f32 = o
                .indices
                .iter()
                .map(|t| {
                    let [a, b, c] = t.map(|i| o.positions[i as usize]);
                    0.5 * (b - a).cross(c - a).length()
                })
                .sum();
            area / (s * s)
        })
        .sum();
    if expected > p.sample_budget as f32 {
        let k = (expected / p.sample_budget as f32).sqrt();
        spacing.iter_mut().for_each(|s| *s *= k);
    }
    let pts = scatter(scene, &spacing, p.seed, 1, &|_, _, _, _| true);
    let samples: Vec<Sample> =
        pts.into_iter().map(|(o, x, n)| make_sample(scene, o, x, n, 1, NO_PARENT, spacing[o])).collect();
    let s = spacing.iter().copied().fold(0.0f32, f32::max);
    let mut set = SampleSet { samples, neighbour_offsets: vec![], neighbours: vec![], base_spacing: s, seed: p.seed };
    neighbours(&mut set, p.normal_tolerance_deg);
    set
}

fn cell(p: Vec3, size: f32) -> (i64, i64, i64) {
    ((p.x / size).floor() as i64, (p.y / size).floor() as i64, (p.z / size).floor() as i64)
}

/// Samples bucketed per object in cells of twice that object's largest
/// spacing: every pair the stage forms (same object, within twice the
/// larger spacing) lies in neighbouring cells. One grid at the scene's
/// largest spacing (the floor's) put all of Suzanne's samples in a few
/// cells, so each of them scanned and sorted all the others.
struct ObjectGrid {
    /// Per object: its cell size.
    size: Vec<f32>,
    cells: HashMap<(u32, i64, i64, i64), Vec<u32>>,
}

impl ObjectGrid {
    fn new(samples: &[Sample]) -> Self {
        let objects = samples.iter().map(|s| s.object as usize + 1).max().unwrap_or(0);
        let mut size = vec![1e-9f32; objects];
        for s in samples {
            size[s.object as usize] = size[s.object as usize].max(2.0 * s.spacing);
        }
        let mut cells: HashMap<(u32, i64, i64, i64), Vec<u32>> = HashMap::new();
        for (i, s) in samples.iter().enumerate() {
            let (x, y, z) = cell(s.position, size[s.object as usize]);
            cells.entry((s.object, x, y, z)).or_default().push(i as u32);
        }
        ObjectGrid { size, cells }
    }

    /// The samples of `s`'s object (and no other's) in the 27 cells around
    /// it, ascending.
    fn near(&self, s: &Sample) -> Vec<u32> {
        let (cx, cy, cz) = cell(s.position, self.size[s.object as usize]);
        let mut near: Vec<u32> = (-1..=1)
            .flat_map(|dx| (-1..=1).flat_map(move |dy| (-1..=1).map(move |dz| (cx + dx, cy + dy, cz + dz))))
            .filter_map(|(x, y, z)| self.cells.get(&(s.object, x, y, z)))
            .flatten()
            .copied()
            .collect();
        near.sort_unstable();
        near
    }
}

/// Neighbour lists (CSR): same object, within twice the larger spacing, normals within β.
pub fn neighbours(set: &mut SampleSet, beta_deg: f32) {
    let grid = ObjectGrid::new(&set.samples);
    let cos_beta = beta_deg.to_radians().cos();
    // Each sample's list in parallel, concatenated in sample order.
    let found: Vec<Vec<u32>> = set
        .samples
        .par_iter()
        .enumerate()
        .map(|(i, s)| {
            let mut found = grid.near(s);
            found.retain(|&j| {
                let o = &set.samples[j as usize];
                let r = 2.0 * s.spacing.max(o.spacing);
                j as usize != i && o.normal.dot(s.normal) >= cos_beta && (o.position - s.position).length() <= r
            });
            found
        })
        .collect();
    let mut offsets = Vec::with_capacity(found.len() + 1);
    offsets.push(0u32);
    let mut list = Vec::with_capacity(found.iter().map(Vec::len).sum());
    for f in found {
        list.extend(f);
        offsets.push(list.len() as u32);
    }
    set.neighbour_offsets = offsets;
    set.neighbours = list;
}

/// Fraction of texels that differ between maps `a` and `b`, texel for
/// texel: right when the two frames are the same (normals within 2°).
pub fn disagreement(maps: &VisibilityMaps, a: usize, b: usize) -> f32 {
    let words = maps.layout.words_per_map();
    let diff: u32 = (0..words).map(|w| (maps.bits[a * words + w] ^ maps.bits[b * words + w]).count_ones()).sum();
    diff as f32 / maps.layout.texels() as f32
}

/// Directions [`disagreement_world`] compares, about.
pub const WORLD_DIRECTIONS: usize = 256;

/// Fraction of directions where the maps of samples `a` and `b` disagree,
/// compared in world directions: every k-th of a's texel centres (about
/// [`WORLD_DIRECTIONS`]) above both horizons, read in b's texel that holds
/// it. Frames that differ by more than a fraction of a texel (a curved
/// surface) make the texel-for-texel count meaningless; this one only sees
/// what differs in the world.
pub fn disagreement_world(maps: &VisibilityMaps, dirs: &[[f32; 4]], a: (usize, &Sample), b: (usize, &Sample)) -> f32 {
    let l = maps.layout;
    let (na, nb) = (a.1.normal.normalize_or(Vec3::Y), b.1.normal.normalize_or(Vec3::Y));
    let ((ta, ba), (tb, bb)) = (crate::frame::onb(na), crate::frame::onb(nb));
    let (np, nt) = (l.n_phi as usize, l.n_theta as usize);
    let (mut compared, mut differ) = (0u32, 0u32);
    // About 256 directions estimate the fraction to a few % of the
    // threshold's scale, at any map size (a 128 × 32 map has 4 096).
    let stride = (dirs.len() / WORLD_DIRECTIONS).max(1);
    for (t, d) in dirs.iter().enumerate().step_by(stride) {
        if d[2] <= 0.0 {
            continue;
        }
        let w = ta * d[0] + ba * d[1] + na * d[2];
        let z = w.dot(nb);
        if z <= 0.0 {
            continue;
        }
        let mut phi = w.dot(bb).atan2(w.dot(tb));
        if phi < 0.0 {
            phi += std::f32::consts::TAU;
        }
        let i = ((phi / std::f32::consts::TAU * np as f32) as usize).min(np - 1);
        let j = ((z.clamp(-1.0, 1.0).acos() / l.theta_max * nt as f32) as usize).min(nt - 1);
        compared += 1;
        if maps.visible(a.0, t) != maps.visible(b.0, j * np + i) {
            differ += 1;
        }
    }
    if compared == 0 { 0.0 } else { differ as f32 / compared as f32 }
}

/// Normals of nearby samples further apart than this are a fold (a crease,
/// a box edge, the two sides of an ear), not unresolved curvature.
pub const CURVATURE_LIMIT_DEG: f32 = 60.0;

/// Level k = `p.level`: refines around the pairs of level k − 1 samples
/// whose maps disagree, at half their spacing, and (at level 2) where the
/// surface curves faster than the spacing resolves.
///
/// Only pairs of two level k − 1 samples: a level-2 sample paired with a
/// level-1 one has the coarser spacing, and half of it is level 2's again,
/// so level 3 sampled at level 2's spacing (it widened level 2's regions
/// instead of refining them: 8 115 samples and 7.22 % on glossy_studio at
/// 96 × 72, against 8 265 samples and 6.82 % now).
pub fn refine(scene: &PosedScene, prev: &SampleSet, maps: &VisibilityMaps, p: &SamplingParams) -> SampleSet {
    let parent_level = p.level - 1;
    let cos_match = 2f32.to_radians().cos();
    let cos_beta = p.normal_tolerance_deg.to_radians().cos();
    let cos_fold = CURVATURE_LIMIT_DEG.to_radians().cos();
    let dirs = crate::visibility_maps::local_directions(&maps.layout);
    let grid = ObjectGrid::new(&prev.samples);
    // Regions: (centre, radius, parent) for each pair that asks for more
    // samples, in sample order (each sample's pairs in parallel: the map
    // comparisons, world-direction ones for curved pairs, were most of the
    // stage, on one core).
    let regions: Vec<(Vec3, f32, u32, usize)> = prev
        .samples
        .par_iter()
        .enumerate()
        .flat_map_iter(|(i, s)| {
            let mut out = Vec::new();
            if s.level != parent_level {
                return out;
            }
            for j in grid.near(s) {
                let o = &prev.samples[j as usize];
                if j as usize <= i || o.level != parent_level {
                    continue;
                }
                let spacing = s.spacing.max(o.spacing);
                if (o.position - s.position).length() > 2.0 * spacing {
                    continue;
                }
                let c = o.normal.dot(s.normal);
                let split = if c >= cos_match {
                    disagreement(maps, i, j as usize) > p.refine_threshold
                } else if c < cos_beta && c < cos_fold {
                    // A fold (a crease or the two sides of a thin part): no
                    // spacing resolves it.
                    false
                } else if c < cos_beta && p.level == 2 {
                    // Normals further apart than β: no point between them can
                    // blend either, so the surface between is unresolved.
                    // Past level 2 such a pair refines for its visibility
                    // alone (below): on Suzanne the curvature rule at level 3
                    // added 3 600 samples to the default scene for no error.
                    true
                } else {
                    disagreement_world(maps, &dirs, (i, s), (j as usize, o)) > p.refine_threshold
                };
                if split {
                    out.push(((s.position + o.position) * 0.5, spacing, i as u32, s.object as usize));
                }
            }
            out
        })
        .collect();
    let mut set = prev.clone();
    if regions.is_empty() || set.samples.len() >= p.sample_budget as usize {
        return set;
    }
    // Each object's new spacing: half its coarsest refined pair's.
    let mut spacing = vec![0.0f32; scene.objects.len()];
    for r in &regions {
        spacing[r.3] = spacing[r.3].max(0.5 * r.1);
    }
    let size = 2.0 * spacing.iter().copied().fold(1e-9f32, f32::max);
    let mut region_grid: HashMap<(i64, i64, i64), Vec<usize>> = HashMap::new();
    for (k, r) in regions.iter().enumerate() {
        region_grid.entry(cell(r.0, size)).or_default().push(k);
    }
    let near_region = |oi: usize, x: Vec3| -> Option<usize> {
        let (cx, cy, cz) = cell(x, size);
        let mut best: Option<usize> = None;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    for &k in region_grid.get(&(cx + dx, cy + dy, cz + dz)).map(Vec::as_slice).unwrap_or(&[]) {
                        let r = &regions[k];
                        if r.3 == oi && (x - r.0).length() <= r.1 && best.is_none_or(|b| k < b) {
                            best = Some(k);
                        }
                    }
                }
            }
        }
        best
    };
    // A triangle is scattered when a region centre lies near its bounds:
    // through the region grid for small triangles, by a scan for large ones.
    let accept = |oi: usize, a: Vec3, b: Vec3, c: Vec3| {
        if spacing[oi] <= 0.0 {
            return false;
        }
        let lo = a.min(b).min(c) - Vec3::splat(2.0 * spacing[oi]);
        let hi = a.max(b).max(c) + Vec3::splat(2.0 * spacing[oi]);
        let inside = |r: &(Vec3, f32, u32, usize)| r.3 == oi && r.0.cmpge(lo).all() && r.0.cmple(hi).all();
        let (l, h) = (cell(lo, size), cell(hi, size));
        let cells = (h.0 - l.0 + 1) * (h.1 - l.1 + 1) * (h.2 - l.2 + 1);
        if cells > 64 {
            return regions.iter().any(inside);
        }
        (l.0..=h.0).any(|x| {
            (l.1..=h.1).any(|y| {
                (l.2..=h.2).any(|z| region_grid.get(&(x, y, z)).is_some_and(|v| v.iter().any(|&k| inside(&regions[k]))))
            })
        })
    };
    let candidates = scatter(scene, &spacing, p.seed, p.level, &accept);
    let mut occupied: HashMap<(i64, i64, i64), Vec<Vec3>> = HashMap::new();
    for x in &set.samples {
        occupied.entry(cell(x.position, size)).or_default().push(x.position);
    }
    for (oi, x, n) in candidates {
        if set.samples.len() >= p.sample_budget as usize {
            break;
        }
        let Some(k) = near_region(oi, x) else { continue };
        let (cx, cy, cz) = cell(x, size);
        let crowded = (-1..=1).any(|dx| {
            (-1..=1).any(|dy| {
                (-1..=1).any(|dz| {
                    occupied
                        .get(&(cx + dx, cy + dy, cz + dz))
                        .is_some_and(|v| v.iter().any(|q| (*q - x).length() < 0.5 * spacing[oi]))
                })
            })
        });
        if crowded {
            continue;
        }
        occupied.entry((cx, cy, cz)).or_default().push(x);
        set.samples.push(make_sample(scene, oi, x, n, p.level, regions[k].2, spacing[oi]));
    }
    neighbours(&mut set, p.normal_tolerance_deg);
    set
}
