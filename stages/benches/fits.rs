//! Criterion benchmarks of the two fits (stages 1 and 2).
//!
//! `cargo bench -p avis-stages --bench fits`

use avis_pipeline::scene::load_environment;
use avis_stages::sg_lighting_fit::{LightingFitParams, fit_environment};
use avis_stages::svbrdf_sg_fit::{BrdfFitParams, fit::fit_entry, fit::fit_table};
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn lighting(c: &mut Criterion) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../fixtures/env/city.hdr");
    let map = load_environment(&std::fs::read(path).expect("fixtures/env/city.hdr"), "city.hdr").expect("valid map");
    let mut g = c.benchmark_group("sg_lighting_fit");
    g.sample_size(10);
    for lobes in [16u32, 64] {
        g.bench_function(format!("city.hdr L={lobes}"), |b| {
            b.iter(|| fit_environment(black_box(&map), &LightingFitParams::with_lobes(lobes)))
        });
    }
    g.finish();
}

fn brdf(c: &mut Criterion) {
    let mut g = c.benchmark_group("svbrdf_sg_fit");
    g.sample_size(10);
    g.bench_function("one entry α=0.25 θo=45° M=3", |b| {
        b.iter(|| fit_entry(black_box(0.25), 45f64.to_radians(), 3, true, 32))
    });
    g.bench_function("table 4×3 M=2", |b| {
        b.iter(|| fit_table(&BrdfFitParams { lobes: 2, n_alpha: 4, n_theta: 3, samples: 24, horizon_lobe: true }))
    });
    g.finish();
}

criterion_group!(benches, lighting, brdf);
criterion_main!(benches);
