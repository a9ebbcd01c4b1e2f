//! Placing, refining and linking samples.

use super::SamplingParams;
use avis_pipeline::artifact::{NO_PARENT, PosedScene, Sample, SampleSet, VisibilityMaps};
use glam::{Mat3, Vec3};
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

/// Points of spacing `s` on the triangles `accept` admits, for `level` (its own hash stream).
fn scatter(
    scene: &PosedScene,
    s: f32,
    seed: u64,
    level: u8,
    accept: &dyn Fn(usize, Vec3, Vec3, Vec3) -> bool,
) -> Vec<(usize, Vec3, Vec3)> {
    let mut out = Vec::new();
    for (oi, o) in scene.objects.iter().enumerate() {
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

/// The level-1 spacing in world units.
pub fn base_spacing(scene: &PosedScene, p: &SamplingParams) -> f32 {
    (p.base_spacing * scene.bounds.diagonal()).max(1e-6)
}

/// Level 1: area-uniform samples at the base spacing (widened if the budget demands).
pub fn level_one(scene: &PosedScene, p: &SamplingParams) -> SampleSet {
    let mut s = base_spacing(scene, p);
    let area: f32 = scene
        .objects
        .iter()
        .flat_map(|o| o.indices.iter().map(move |t| (o, t)))
        .map(|(o, t)| {
            let [a, b, c] = t.map(|i| o.positions[i as usize]);
            0.5 * (b - a).cross(c - a).length()
        })
        .sum();
    if area / (s * s) > p.sample_budget as f32 {
        s = (area / p.sample_budget as f32).sqrt();
    }
    let pts = scatter(scene, s, p.seed, 1, &|_, _, _, _| true);
    let samples: Vec<Sample> = pts.into_iter().map(|(o, x, n)| make_sample(scene, o, x, n, 1, NO_PARENT, s)).collect();
    let mut set = SampleSet { samples, neighbour_offsets: vec![], neighbours: vec![], base_spacing: s, seed: p.seed };
    neighbours(&mut set, p.normal_tolerance_deg);
    set
}

fn cell(p: Vec3, size: f32) -> (i64, i64, i64) {
    ((p.x / size).floor() as i64, (p.y / size).floor() as i64, (p.z / size).floor() as i64)
}

/// Neighbour lists (CSR): same object, within twice the larger spacing, normals within β.
pub fn neighbours(set: &mut SampleSet, beta_deg: f32) {
    let max_spacing = set.samples.iter().map(|s| s.spacing).fold(0.0f32, f32::max).max(1e-9);
    let size = 2.0 * max_spacing;
    let mut grid: HashMap<(i64, i64, i64), Vec<u32>> = HashMap::new();
    for (i, s) in set.samples.iter().enumerate() {
        grid.entry(cell(s.position, size)).or_default().push(i as u32);
    }
    let cos_beta = beta_deg.to_radians().cos();
    let mut offsets = vec![0u32];
    let mut list = Vec::new();
    for (i, s) in set.samples.iter().enumerate() {
        let (cx, cy, cz) = cell(s.position, size);
        let mut found = Vec::new();
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(v) = grid.get(&(cx + dx, cy + dy, cz + dz)) {
                        for &j in v {
                            let o = &set.samples[j as usize];
                            let r = 2.0 * s.spacing.max(o.spacing);
                            if j as usize != i
                                && o.object == s.object
                                && o.normal.dot(s.normal) >= cos_beta
                                && (o.position - s.position).length() <= r
                            {
                                found.push(j);
                            }
                        }
                    }
                }
            }
        }
        found.sort_unstable();
        list.extend(found);
        offsets.push(list.len() as u32);
    }
    set.neighbour_offsets = offsets;
    set.neighbours = list;
}

/// Fraction of texels that differ between maps `a` and `b`.
pub fn disagreement(maps: &VisibilityMaps, a: usize, b: usize) -> f32 {
    let words = maps.layout.words_per_map();
    let diff: u32 = (0..words).map(|w| (maps.bits[a * words + w] ^ maps.bits[b * words + w]).count_ones()).sum();
    diff as f32 / maps.layout.texels() as f32
}

/// Level k = `p.level`: refines around disagreeing neighbour pairs of level k − 1.
pub fn refine(scene: &PosedScene, prev: &SampleSet, maps: &VisibilityMaps, p: &SamplingParams) -> SampleSet {
    let parent_level = p.level - 1;
    let cos_match = 2f32.to_radians().cos();
    // Regions: (centre, radius, parent) for each disagreeing pair, in sample order.
    let mut regions: Vec<(Vec3, f32, u32, usize)> = Vec::new();
    for (i, s) in prev.samples.iter().enumerate() {
        if s.level != parent_level {
            continue;
        }
        for &j in prev.neighbours_of(i) {
            let o = &prev.samples[j as usize];
            if (j as usize) < i && o.level == parent_level {
                continue;
            }
            if o.normal.dot(s.normal) >= cos_match && disagreement(maps, i, j as usize) > p.refine_threshold {
                regions.push(((s.position + o.position) * 0.5, s.spacing.max(o.spacing), i as u32, s.object as usize));
            }
        }
    }
    let mut set = prev.clone();
    if regions.is_empty() || set.samples.len() >= p.sample_budget as usize {
        return set;
    }
    let s = regions.iter().map(|r| r.1).fold(0.0f32, f32::max) * 0.5;
    let size = 2.0 * s.max(1e-9);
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
    let accept = |oi: usize, a: Vec3, b: Vec3, c: Vec3| {
        let lo = a.min(b).min(c) - Vec3::splat(2.0 * s);
        let hi = a.max(b).max(c) + Vec3::splat(2.0 * s);
        regions.iter().any(|r| r.3 == oi && r.0.cmpge(lo).all() && r.0.cmple(hi).all())
    };
    let candidates = scatter(scene, s, p.seed, p.level, &accept);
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
                        .is_some_and(|v| v.iter().any(|q| (*q - x).length() < 0.5 * s))
                })
            })
        });
        if crowded {
            continue;
        }
        occupied.entry((cx, cy, cz)).or_default().push(x);
        set.samples.push(make_sample(scene, oi, x, n, p.level, regions[k].2, s));
    }
    neighbours(&mut set, p.normal_tolerance_deg);
    set
}
