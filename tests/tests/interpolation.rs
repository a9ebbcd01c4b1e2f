//! Interpolation: a point at a sample reproduces its SSDF; an unoccluded
//! point lists no cells; the visible solid angle of the cells matches
//! the point's own traced map within the texel quantisation.

use avis_pipeline::artifact::{CellBoundary, PosedScene, SampleSet};
use avis_stages::distance_transform::cpu as dt;
use avis_stages::interpolation::{blend, cells, points::ShadingPointIn};
use avis_stages::visibility_maps::{VisibilityParams, cpu, geometry::TraceScene, onb};
use avis_tests::sample_at;
use glam::Vec3;

fn scene(objects: &str) -> PosedScene {
    avis_tests::scene_with(objects)
}

fn grid_samples(spacing: f32) -> SampleSet {
    let mut samples = Vec::new();
    for i in -8..=8 {
        for k in -8..=8 {
            samples.push(sample_at(Vec3::new(i as f32 * spacing, 0.0, k as f32 * spacing), Vec3::Y, spacing));
        }
    }
    SampleSet {
        neighbour_offsets: vec![0; samples.len() + 1],
        samples,
        neighbours: vec![],
        base_spacing: spacing,
        seed: 0,
    }
}

fn point(p: Vec3) -> ShadingPointIn {
    ShadingPointIn { pixel: 0, weight: 1.0, object: 0, position: p, normal: Vec3::Y, geometric: Vec3::Y, uv: [0.0; 2] }
}

const PARAMS: VisibilityParams = VisibilityParams { n_phi: 32, n_theta: 8, normal_tolerance_deg: 25.0 };

#[test]
fn a_point_at_a_sample_reproduces_its_ssdf() {
    let s = scene("[[objects]]\nmesh = \"PLANE\"\n[[objects]]\nmesh = \"BOX\"\ntranslate = [0.6, 0.5, 0.0]\n");
    let set = grid_samples(0.15);
    let layout = PARAMS.layout();
    let ssdf = dt::transform(&cpu::trace(&s, &set.samples, &layout), 0.39);
    let ts = TraceScene::build(&s);
    let index = blend::SampleIndex::new(&set);
    let k = 8 * 17 + 10; // the sample at (0.3, 0, 0), next to the box
    let field = blend::field(&index, &set, &ssdf, &ts, &point(set.samples[k].position), 25f32.to_radians());
    assert!(!field.own_map());
    let (t, b) = onb(Vec3::Y);
    let mut worst = 0.0f32;
    for j in 0..layout.n_theta {
        for i in 0..layout.n_phi {
            let (phi, theta) = layout.texel_center(i, j);
            let w = t * (theta.sin() * phi.cos()) + b * (theta.sin() * phi.sin()) + Vec3::Y * theta.cos();
            let want = ssdf.map(k)[(j * layout.n_phi + i) as usize];
            worst = worst.max((field.d(w) - want).abs());
        }
    }
    // Reading back at texel centres: only the f32 round trip of the angles.
    assert!(worst < 1e-4, "max |D − Dₛ| = {worst}");
}

#[test]
fn an_unoccluded_point_is_one_visible_cell() {
    let s = scene("[[objects]]\nmesh = \"PLANE\"\n");
    let set = grid_samples(0.2);
    let ssdf = dt::transform(&cpu::trace(&s, &set.samples, &PARAMS.layout()), 0.39);
    let ts = TraceScene::build(&s);
    let index = blend::SampleIndex::new(&set);
    for p in [Vec3::new(0.05, 0.0, 0.07), Vec3::new(-0.9, 0.0, 0.33)] {
        let field = blend::field(&index, &set, &ssdf, &ts, &point(p), 25f32.to_radians());
        let c = cells::build(&field, Vec3::Y, 2);
        assert!(c.is_empty(), "an unoccluded point lists no cells: {} ({:?})", c.len(), c.first().map(|c| c.boundary));
        assert!((cells::point_visible_solid_angle(&c) - std::f64::consts::TAU).abs() < 1e-9);
    }
}

#[test]
fn cells_keep_the_maps_visible_solid_angle() {
    // A point beside a box: the cells of its own SSDF against its own map's texels.
    let s = scene("[[objects]]\nmesh = \"PLANE\"\n[[objects]]\nmesh = \"BOX\"\ntranslate = [0.7, 0.5, 0.0]\n");
    let p = Vec3::new(0.0, 0.0, 0.0);
    let params = VisibilityParams { n_phi: 64, n_theta: 16, normal_tolerance_deg: 25.0 };
    let layout = params.layout();
    let own = [sample_at(p, Vec3::Y, 0.1)];
    let maps = cpu::trace(&s, &own, &layout);
    let ssdf = dt::transform(&maps, 0.39);
    let set = SampleSet {
        samples: own.to_vec(),
        neighbour_offsets: vec![0, 0],
        neighbours: vec![],
        base_spacing: 0.1,
        seed: 0,
    };
    let ts = TraceScene::build(&s);
    let field = blend::field(&blend::SampleIndex::new(&set), &set, &ssdf, &ts, &point(p), 25f32.to_radians());
    let c = cells::build(&field, Vec3::Y, 3);
    assert!(c.iter().all(|c| c.boundary != CellBoundary::Visible));
    let from_cells = cells::point_visible_solid_angle(&c);
    let (dt_row, dphi) = (layout.theta_max as f64 / layout.n_theta as f64, std::f64::consts::TAU / layout.n_phi as f64);
    let (mut from_map, mut texel_max) = (0.0, 0.0f64);
    for j in 0..layout.n_theta {
        let (t0, t1) = (j as f64 * dt_row, (j + 1) as f64 * dt_row);
        if t1 > std::f64::consts::FRAC_PI_2 + 1e-9 {
            continue;
        }
        let om = dphi * (t0.cos() - t1.cos());
        texel_max = texel_max.max(om);
        from_map += (0..layout.n_phi).filter(|&i| maps.visible(0, (j * layout.n_phi + i) as usize)).count() as f64 * om;
    }
    // The box hides (0.7 − 0.5 = 0.2 m away, 1 m tall) a large part of the sky; the iso-lines move the
    // boundary by up to half a texel, so the error is at most the boundary texels' share.
    let boundary_texels = (layout.n_phi / 2 + 2 * layout.n_theta) as f64;
    assert!(from_cells < std::f64::consts::TAU - 0.5, "the box must occlude: {from_cells}");
    assert!(
        (from_cells - from_map).abs() <= boundary_texels * texel_max,
        "cells {from_cells:.4} sr vs map {from_map:.4} sr"
    );
}
