//! Criterion benchmarks of the visibility stages on the default scene
//! (plane, box, Suzanne: 15 758 triangles).
//!
//! `cargo bench -p avis-stages --bench visibility` prints rays/s of the map
//! stage (BVH build + watertight any-hit, rayon) beside raw obvhs any-hit
//! throughput on the same rays (obvhs's own triangle test, same BVH), and
//! maps/s of the distance transform at 32×8 and 64×16 (CPU, and GPU when an
//! adapter exists), and shading points/s of the interpolation.

use avis_pipeline::artifact::{MapLayout, PosedScene, VisibilityMaps};
use avis_pipeline::gpu::GpuContext;
use avis_pipeline::scene::{load_scene, pose::pose};
use avis_stages::distance_transform;
use avis_stages::spatial_sampling::{SamplingParams, level_one};
use avis_stages::trace::TraceScene;
use avis_stages::visibility_maps::{VisibilityParams, cpu, frames, local_directions, world_direction};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use obvhs::ray::{Ray, RayHit};
use rayon::prelude::*;
use std::hint::black_box;

fn default_scene() -> PosedScene {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../fixtures/scenes/default.toml");
    pose(&load_scene(std::path::Path::new(path)).expect("fixtures/scenes/default.toml").asset, 0.0)
}

/// The default preset's level-1 samples.
fn default_samples(scene: &PosedScene) -> avis_pipeline::artifact::SampleSet {
    let q = avis_stages::quality::preset("default").expect("the default preset");
    let p = SamplingParams {
        level: 1,
        base_spacing: q.base_spacing,
        refine_threshold: q.refine_threshold,
        sample_budget: q.sample_budget,
        normal_tolerance_deg: q.normal_tolerance_deg,
        seed: q.seed,
    };
    level_one(scene, &p)
}

fn maps(c: &mut Criterion) {
    let scene = default_scene();
    let samples = default_samples(&scene);
    let layout = VisibilityParams { n_phi: 32, n_theta: 8, normal_tolerance_deg: 25.0 }.layout();
    let rays = (samples.samples.len() * layout.texels()) as u64;
    let mut g = c.benchmark_group("visibility_maps");
    g.sample_size(10);
    g.throughput(Throughput::Elements(rays));
    g.bench_function(format!("map stage, {} samples × 32×8", samples.samples.len()), |b| {
        b.iter(|| cpu::trace(black_box(&scene), &samples.samples, &layout))
    });
    // The same rays through obvhs's own any-hit with its own triangle test.
    let ts = TraceScene::build(&scene);
    let tris: Vec<obvhs::triangle::Triangle> = ts
        .triangles
        .iter()
        .map(|t| {
            let v = |k: usize| glam::Vec3A::new(t[k][0], t[k][1], t[k][2]);
            obvhs::triangle::Triangle { v0: v(0), v1: v(1), v2: v(2) }
        })
        .collect();
    let dirs = local_directions(&layout);
    let fr = frames(&samples.samples);
    let all: Vec<([f32; 3], [f32; 3])> = fr
        .iter()
        .flat_map(|f| dirs.iter().map(move |l| ([f.origin[0], f.origin[1], f.origin[2]], world_direction(f, l))))
        .collect();
    g.bench_function("raw obvhs any-hit, same rays", |b| {
        b.iter(|| {
            all.par_iter()
                .filter(|(o, d)| {
                    let ray = Ray::new(glam::Vec3A::from(*o), glam::Vec3A::from(*d), 0.0, f32::INFINITY);
                    let mut found = false;
                    let mut stack = Vec::with_capacity(64);
                    ts.bvh.ray_traverse_dynamic(&mut stack, ray, &mut RayHit::none(), |node, r, _| {
                        for p in node.first_index..node.first_index + node.prim_count {
                            if tris[p as usize].intersect(r) < f32::INFINITY {
                                found = true;
                                return false;
                            }
                        }
                        true
                    });
                    found
                })
                .count()
        })
    });
    g.finish();
}

fn random_maps(layout: MapLayout, count: u32) -> VisibilityMaps {
    let mut m = VisibilityMaps::new(layout, count);
    let mut s = 0x1234_5678u32;
    for w in &mut m.bits {
        s ^= s << 13;
        s ^= s >> 17;
        s ^= s << 5;
        // Mostly visible with occluded runs: like real maps, not noise.
        *w = if s.is_multiple_of(4) { s } else { u32::MAX };
    }
    m
}

fn dt(c: &mut Criterion) {
    let mut g = c.benchmark_group("distance_transform");
    g.sample_size(10);
    let theta_max = (115f32).to_radians();
    let gpu = GpuContext::shared().ok();
    for (np, nt) in [(32u32, 8u32), (64, 16)] {
        let maps = random_maps(MapLayout { n_phi: np, n_theta: nt, theta_max }, 2000);
        g.throughput(Throughput::Elements(2000));
        g.bench_function(format!("cpu {np}×{nt}"), |b| {
            b.iter(|| distance_transform::cpu::transform(black_box(&maps), 0.39))
        });
        if let Some(gpu) = gpu {
            g.bench_function(format!("gpu {np}×{nt} ({})", gpu.adapter_info.name), |b| {
                b.iter(|| distance_transform::gpu::transform(gpu, black_box(&maps), 0.39).expect("gpu dt"))
            });
        }
    }
    g.finish();
}

fn interpolation(c: &mut Criterion) {
    use avis_stages::interpolation::{InterpolationParams, interpolate};
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../fixtures/scenes/default.toml");
    let loaded = load_scene(std::path::Path::new(path)).expect("fixtures/scenes/default.toml");
    let scene = pose(&loaded.asset, 0.0);
    let mut camera = loaded.camera_at(0);
    // A quarter of the default resolution per axis keeps a sample run short.
    camera.width = 128;
    camera.height = 96;
    let samples = default_samples(&scene);
    let layout = VisibilityParams { n_phi: 64, n_theta: 16, normal_tolerance_deg: 25.0 }.layout();
    let ssdf = distance_transform::cpu::transform(&cpu::trace(&scene, &samples.samples, &layout), 0.39);
    let p = InterpolationParams::unlit(2, 1);
    let points = interpolate(&scene, &camera, &samples, &ssdf, None, &p).points.len() as u64;
    let mut g = c.benchmark_group("interpolation");
    g.sample_size(10);
    g.throughput(Throughput::Elements(points));
    g.bench_function(format!("cpu, default scene 128×96, aa 2, 64×16 maps, {points} points"), |b| {
        b.iter(|| interpolate(black_box(&scene), &camera, &samples, &ssdf, None, &p))
    });
    if let Ok(gpu) = avis_pipeline::gpu::GpuContext::shared() {
        g.bench_function(format!("gpu ({}), same points", gpu.adapter_info.name), |b| {
            b.iter(|| {
                avis_stages::interpolation::gpu::interpolate(gpu, black_box(&scene), &camera, &samples, &ssdf, None, &p)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, maps, dt, interpolation);
criterion_main!(benches);
