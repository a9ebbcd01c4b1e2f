//! Interpolation: a point at a sample reproduces its SSDF; an unoccluded
//! point lists no cells; the visible solid angle of the cells matches
//! the point's own traced map within the texel quantisation.

use avis_pipeline::artifact::{CellBoundary, EnvTransform, LightingSg, PosedScene, SampleSet, SgLobe, Ssdf};
use avis_stages::distance_transform::cpu as dt;
use avis_stages::interpolation::importance::Importance;
use avis_stages::interpolation::{blend, cells};
use avis_stages::primary::ShadingPointIn;
use avis_stages::trace::TraceScene;
use avis_stages::visibility_maps::{VisibilityParams, cpu, onb};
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
    ShadingPointIn {
        pixel: 0,
        weight: 1.0,
        object: 0,
        position: p,
        normal: Vec3::Y,
        geometric: Vec3::Y,
        uv: [0.0; 2],
        footprint: 0.0,
    }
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

/// The blend's samples against a search over every sample, point by point
/// along two scan lines (one thread's buffers reused from point to point,
/// as the stage does): the same object, normals within β, within twice
/// their own spacing and within twice the finest such spacing, seeing the
/// point (the segment between them, lifted by half the sample's spacing,
/// meets no triangle), the four of largest weight. Two spacings (a finer
/// patch by the box, as level 2 places) and samples under the box, which
/// the points outside must not blend.
#[test]
fn the_blend_takes_the_four_best_weighted_samples_that_see_the_point() {
    let s = scene("[[objects]]\nmesh = \"PLANE\"\n[[objects]]\nmesh = \"BOX\"\ntranslate = [0.6, 0.5, 0.0]\n");
    let mut set = grid_samples(0.15);
    for i in 0..8 {
        for k in -4..4 {
            let p = Vec3::new(-0.05 + 0.075 * i as f32 + 0.0375, 0.0, 0.075 * k as f32 + 0.0375);
            set.samples.push(sample_at(p, Vec3::Y, 0.075));
        }
    }
    set.neighbour_offsets = vec![0; set.samples.len() + 1];
    let ssdf = dt::transform(&cpu::trace(&s, &set.samples, &PARAMS.layout()), 0.39);
    let ts = TraceScene::build(&s);
    let index = blend::SampleIndex::new(&set);
    let beta = 25f32.to_radians();
    let mut scratch = blend::Scratch::default();
    let (mut points, mut blocked) = (0, 0);
    for z in [0.02f32, 0.31] {
        for step in 0..240 {
            let p = point(Vec3::new(-1.1 + 0.01 * step as f32, 0.0, z));
            // Inside the box's footprint a point is not on the visible floor.
            if (p.position.x - 0.6).abs() < 0.55 && p.position.z.abs() < 0.55 {
                continue;
            }
            let got: Vec<u32> = {
                let f = blend::field_with(&mut scratch, &index, &set, &ssdf, &ts, &p, beta);
                let mut v: Vec<u32> = f.blend().iter().map(|&(i, _)| i).collect();
                v.sort_unstable();
                v
            };
            let near: Vec<(usize, f32)> = set
                .samples
                .iter()
                .enumerate()
                .map(|(i, q)| (i, (q.position - p.position).length()))
                .filter(|&(i, d)| {
                    set.samples[i].normal.dot(p.geometric) >= beta.cos() && d <= 2.0 * set.samples[i].spacing
                })
                .collect();
            let r = 2.0 * near.iter().map(|&(i, _)| set.samples[i].spacing).fold(f32::INFINITY, f32::min);
            let mut want: Vec<(usize, f32)> = near
                .iter()
                .filter(|&&(i, d)| {
                    let q = &set.samples[i];
                    let a = p.position + p.geometric * (0.5 * q.spacing);
                    let b = q.position + q.normal * (0.5 * q.spacing);
                    // Möller–Trumbore's closest hit over the binary tree, not the blend's own test.
                    let sees = ts.closest(a, (b - a).normalize()).is_none_or(|h| h.t >= (b - a).length());
                    blocked += usize::from(d <= r && !sees);
                    d <= r && sees
                })
                .map(|&(i, d)| {
                    let agree = (set.samples[i].normal.dot(p.geometric) - beta.cos()) / (1.0 - beta.cos());
                    (i, (1.0 - d / r).powi(2) * agree.max(1e-6))
                })
                .collect();
            want.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
            let mut want: Vec<u32> = want.iter().take(blend::MAX_BLEND).map(|&(i, _)| i as u32).collect();
            want.sort_unstable();
            assert_eq!(got, want, "point {:?}", p.position);
            points += 1;
        }
    }
    println!("{points} points, {blocked} samples within reach but behind the box");
    assert!(points > 200 && blocked > 0, "{points} points, {blocked} blocked: the case is exercised");
}

/// A thread's buffers reused with another sample set (the same spacing,
/// so a point falls in the same hash cells, but the samples moved and
/// renumbered) blend that set's samples, as fresh buffers would.
#[test]
fn reused_buffers_serve_a_new_sample_set() {
    let s = scene("[[objects]]\nmesh = \"PLANE\"\n");
    let ts = TraceScene::build(&s);
    let a = grid_samples(0.15);
    let mut b = grid_samples(0.15);
    for q in &mut b.samples {
        q.position.x += 0.01;
    }
    b.samples.rotate_left(40);
    b.neighbour_offsets = vec![0; b.samples.len() + 1];
    let layout = PARAMS.layout();
    let (ssdf_a, ssdf_b) = (
        dt::transform(&cpu::trace(&s, &a.samples, &layout), 0.39),
        dt::transform(&cpu::trace(&s, &b.samples, &layout), 0.39),
    );
    let (index_a, index_b) = (blend::SampleIndex::new(&a), blend::SampleIndex::new(&b));
    let beta = 25f32.to_radians();
    let p = point(Vec3::new(0.07, 0.0, 0.05));
    let mut scratch = blend::Scratch::default();
    let first = blend::field_with(&mut scratch, &index_a, &a, &ssdf_a, &ts, &p, beta).blend();
    assert_eq!(first, blend::field(&index_a, &a, &ssdf_a, &ts, &p, beta).blend());
    let again = blend::field_with(&mut scratch, &index_b, &b, &ssdf_b, &ts, &p, beta).blend();
    let fresh = blend::field(&index_b, &b, &ssdf_b, &ts, &p, beta).blend();
    assert_eq!(again, fresh);
    assert_ne!(again, first, "the two sets blend different samples here");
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
    // The memoised subdivision (one value for the whole pole row, rounded node indices) against
    // the field evaluated at every node of the grid, each direction by the same f32 expressions:
    // the same cells, to the bit, at every depth a preset uses, on a tilted normal too.
    for normal in [Vec3::Y, Vec3::new(0.3, 0.9, -0.2)] {
        let n = normal.normalize_or(Vec3::Y);
        let (t, b) = onb(n);
        // D at every node of the grid of `depth`.
        let grid_values = |depth: u32| {
            let grid = cells::Grid::new(depth);
            let values: Vec<f32> = grid
                .theta
                .iter()
                .flat_map(|&th| grid.phi.iter().map(move |&ph| (ph, th)))
                .map(|(ph, th)| {
                    let ((sp, cp), (st, ct)) = (ph.sin_cos(), th.sin_cos());
                    field.d(t * (st * cp) + b * (st * sp) + n * ct)
                })
                .collect();
            (grid, values)
        };
        for depth in 0..=3 {
            let (grid, values) = grid_values(depth);
            assert_eq!(
                cells::build(&field, normal, depth),
                cells::build_from_grid(&grid, &values, depth, normal, None),
                "depth {depth}, normal {normal}"
            );
        }
        // With the lighting's splits past the ordinary depth: a bright lobe
        // by the box's top edge (the memo and the grid's reader both evaluate
        // the deeper nodes from the field, outside their grids).
        let lobe = SgLobe { axis: Vec3::new(0.34, 0.94, 0.0).normalize(), sharpness: 80.0, amplitude: [40.0; 3] };
        let sky = SgLobe { axis: Vec3::Y, sharpness: 0.0, amplitude: [0.2; 3] };
        let lighting = LightingSg::synthetic(vec![lobe, sky]);
        for (depth, levels) in [(1, 1), (1, 2), (0, 3)] {
            let imp = Importance::new(&lighting, &EnvTransform::default(), cells::max_radius(depth));
            let split = cells::LightingSplit { importance: &imp, tau: 0.05, levels };
            let (grid, values) = grid_values(depth);
            let mut memoised = Vec::new();
            cells::build_shared(&field, normal, (depth, Some(&split)), &mut Vec::new(), None, &mut memoised);
            assert_eq!(
                memoised,
                cells::build_from_grid(&grid, &values, depth, normal, Some((&split, &field))),
                "depth {depth} + {levels}, normal {normal}"
            );
            if normal == Vec3::Y {
                assert!(memoised.len() > cells::build(&field, normal, depth).len(), "the lobe splits cells");
            }
        }
    }
}

/// glossy_studio's stage inputs at `w` × `h` under `default`: the posed
/// scene, camera, last sample set, SSDF and SG lighting of a real render.
fn studio_inputs(w: u32, h: u32) -> (PosedScene, avis_pipeline::artifact::Camera, SampleSet, Ssdf, LightingSg) {
    use avis_pipeline::{AnyArtifact, BackendChoice, Executor};
    use avis_stages::render::{frame_options, render_frame};
    let mut scene =
        avis_pipeline::scene::load_scene(&avis_tests::fixtures().join("scenes/glossy_studio.toml")).unwrap();
    scene.render.width = w;
    scene.render.height = h;
    let mut exec = Executor::new(BackendChoice::Cpu);
    let r = render_frame(&scene, &frame_options(0, Some("default")), &mut exec, &mut |_| {}).unwrap();
    let art = |n: &str| r.run.outputs[r.plan.dag.find(n).unwrap()].clone();
    let (s, c, d, l) = (art("pose_scene"), art("camera"), art("distance_transform"), art("sg_lighting_fit"));
    let last = r.plan.dag.nodes().iter().rposition(|n| n.stage_name() == "spatial_sampling").unwrap();
    let set = r.run.outputs[last].clone();
    let (
        AnyArtifact::PosedScene(s),
        AnyArtifact::Camera(c),
        AnyArtifact::SampleSet(set),
        AnyArtifact::Ssdf(d),
        AnyArtifact::LightingSg(l),
    ) = (s.as_ref(), c.as_ref(), set.as_ref(), d.as_ref(), l.as_ref())
    else {
        panic!("unexpected artifact kinds")
    };
    (s.clone(), c.clone(), set.clone(), d.clone(), l.clone())
}

/// The GPU twin against the CPU on a glossy scene's real samples and SSDF:
/// the same points, the same cells (an iso-line may differ in its last
/// bits, and a corner's D near zero may round across it on one side only)
/// and the same visible solid angle to rounding.
#[test]
fn cpu_and_gpu_interpolation_agree() {
    use avis_stages::interpolation::{InterpolationParams, gpu, interpolate};
    let Some(g) = avis_pipeline::gpu::GpuContext::for_test("cpu_and_gpu_interpolation_agree") else {
        return;
    };
    let (s, c, set, d, l) = studio_inputs(48, 36);
    let (s, c, set, d, l) = (&s, &c, &set, &d, &l);
    // Depths 0 to 2, and split two / three more times where the softboxes
    // are (`default` is 0 + 3): the deeper corners on the CPU in both twins;
    // then 0 + 3 with the highlight rule and the bright pixels' second pass.
    for (depth, lighting_depth, rules) in
        [(0, 0, false), (1, 0, false), (2, 0, false), (1, 2, false), (0, 3, false), (0, 3, true)]
    {
        let p = InterpolationParams {
            lighting_split: 0.3,
            lighting_depth,
            highlight_contrast: if rules { 0.25 } else { 0.0 },
            bright_pixels: if rules { 220.0 } else { 0.0 },
            ..InterpolationParams::unlit(2, depth)
        };
        let cpu = interpolate(s, c, set, d, Some(l), &p);
        let gpu = gpu::interpolate(g, s, c, set, d, Some(l), &p).unwrap();
        let depth = format!("{depth} + {lighting_depth}{}", if rules { " with the pixel rules" } else { "" });
        assert_eq!(cpu.points.len(), gpu.points.len());
        assert!(
            cpu.points
                .iter()
                .zip(&gpu.points)
                .all(|(a, b)| (a.pixel, a.position, a.traced_own_map) == (b.pixel, b.position, b.traced_own_map)),
            "depth {depth}: the same points"
        );
        let (mut same, mut worst, mut sum, mut off) = (0usize, 0.0f64, 0.0f64, 0usize);
        for i in 0..cpu.points.len() {
            let (a, b) = (cpu.cells_of(i), gpu.cells_of(i));
            // The same cells and kinds of boundary; iso-lines may differ in their last bits.
            let kind = |c: &avis_pipeline::artifact::Cell| (c.phi, c.theta, std::mem::discriminant(&c.boundary));
            if a.len() == b.len() && a.iter().zip(b).all(|(x, y)| kind(x) == kind(y)) {
                same += 1;
            }
            let e = (cells::point_visible_solid_angle(a) - cells::point_visible_solid_angle(b)).abs();
            worst = worst.max(e);
            sum += e;
            off += (e > 1e-3) as usize;
        }
        let n = cpu.points.len();
        println!(
            "depth {depth}: {same} of {n} points with the same cells; visible solid angle |GPU − CPU| mean {:.2e} sr, max {worst:.2e} sr ({off} points off by > 1e-3 sr); cells {} / {}",
            sum / n as f64,
            gpu.cells.len(),
            cpu.cells.len()
        );
        assert!(same as f64 >= 0.99 * n as f64, "depth {depth}: {same} of {n}");
        // A corner's D within ~1e-5 of zero on both sides of an edge makes the
        // crossing, and the iso-line, sensitive to its last bits: a few points.
        assert!(
            sum / (n as f64) < 2e-4 && off * 200 <= n,
            "depth {depth}: mean {} max {worst}, {off} points off by > 1e-3 sr",
            sum / n as f64
        );
    }
}

/// Shading points per pixel: one where the sub-samples share a surface;
/// (aa + 2)² on a silhouette, inside a glossy object (α < 1/6) whose
/// normals spread past 30°·α (a highlight that varies within the pixel),
/// and where normals spread past `refine_spread_deg`; aa² elsewhere
/// (a pixel refined inside one object because its corners see another is
/// an edge, not counted as refined inside). Each pixel's points come from one grid (weights all 1, 1/aa²,
/// 1/(aa + 2)² or, beside a silhouette whose centres all miss, 1/64) and sum to at most 1 (less where sub-samples miss every
/// object); a pixel refined inside one object sums to exactly 1.
#[test]
fn highlight_pixels_are_sampled_finer_and_weights_cover_the_pixel() {
    use avis_stages::primary::{Sampling, shading_points};
    use std::collections::BTreeMap;
    // (refined inside one object, refined with misses, at aa², well formed)
    let count = |path: &str, refine_spread_deg: f32| {
        let (posed, ts, camera) = posed_fixture(path, 64, 48);
        let sampling = Sampling { refine_spread_deg, ..Sampling::edges(2) };
        let pts = shading_points(&posed, &ts, &camera, sampling, None);
        // Per pixel: point count, weight sum, weights, objects.
        let mut per: BTreeMap<u32, (usize, f32, Vec<f32>, Vec<u32>)> = BTreeMap::new();
        for p in &pts {
            let e = per.entry(p.pixel).or_default();
            e.0 += 1;
            e.1 += p.weight;
            e.2.push(p.weight);
            e.3.push(p.object);
        }
        let one_grid = per.values().all(|(_, w, ws, _)| {
            *w <= 1.0 + 1e-5 && [1.0, 0.25, 1.0 / 16.0, 1.0 / 64.0].iter().any(|&g| ws.iter().all(|&x| x == g))
        });
        let one_object = |objs: &[u32]| objs.iter().all(|&o| o == objs[0]);
        // Pixels whose corner rays see another object (or none) are refined as edges.
        let corners = avis_stages::primary::Corners::trace(&posed, &ts, &camera);
        let corner_edge = |pixel: u32, obj: u32| !corners.all_see(pixel, obj);
        let fine = per
            .iter()
            .filter(|(p, (n, w, _, o))| *n == 16 && (w - 1.0).abs() < 1e-5 && one_object(o) && !corner_edge(**p, o[0]))
            .count();
        let edge = per.values().filter(|(_, w, ws, o)| ws[0] == 1.0 / 16.0 && (*w < 1.0 || !one_object(o))).count();
        let split = per.values().filter(|(n, _, ws, _)| *n > 1 && ws[0] == 0.25).count();
        (fine, edge, split, one_grid)
    };
    // glossy_park: the bunny is α = 0.1 under a sun.
    let (fine, edge, _, ok) = count("scenes/glossy_park.toml", 180.0);
    assert!(fine > 10 && edge > 10 && ok, "{fine} {edge}");
    // glossy_studio: Suzanne is α = 0.3, split at the 5° limit and refined
    // inside only once its spread passes refine_spread_deg.
    let (fine, edge, split, ok) = count("scenes/glossy_studio.toml", 180.0);
    assert!(fine == 0 && edge > 10 && split > 10 && ok, "{fine} {edge} {split}");
    let (fine5, _, split5, ok) = count("scenes/glossy_studio.toml", 5.0);
    assert!(fine5 > 10 && split5 < split && ok, "{fine5} {split5}");
}

/// A texture edge inside a pixel refines it as a silhouette does: on
/// corpus seed 13's floor at 192 × 144 (α a checker of 8 × 8 squares, 0.05 and 0.5, on
/// a plane) every pixel whose 2 × 2 stratum centres fall in squares of
/// both kinds, each a texel clear of the squares' edges, is traced at
/// 4 × 4; every pixel whose centres fall in one square, clear of its edges
/// (and whose corners see the floor), keeps its one point (the floor's
/// albedo made constant). The squares are read from the texture
/// coordinates alone, not from the material.
#[test]
fn a_texture_edge_inside_a_pixel_refines_it() {
    use avis_stages::primary::{Corners, Sampling, hit_point, shading_points, sub_sample_direction};
    use std::collections::BTreeMap;
    let (mut posed, ts, camera) = posed_fixture("corpus/13/scene.toml", 192, 144);
    // The floor's albedo (a gradient) made constant: α alone varies.
    let floor = posed.objects[0].material as usize;
    let avis_pipeline::artifact::Material::Avis { diffuse, .. } = &mut posed.materials[floor] else {
        panic!("an avis material")
    };
    *diffuse = avis_pipeline::artifact::ColorParam::Constant([0.4; 3]);
    let mut per: BTreeMap<u32, usize> = BTreeMap::new();
    for p in shading_points(&posed, &ts, &camera, Sampling::edges(2), None) {
        *per.entry(p.pixel).or_default() += 1;
    }
    let corners = Corners::trace(&posed, &ts, &camera);
    // (square parity, whether a texel clear of its edges) of a uv.
    let square = |uv: [f32; 2]| {
        let (u, v) = (uv[0] * 8.0, uv[1] * 8.0);
        let clear = [u, v].iter().all(|x| (x - x.round()).abs() > 8.0 / 64.0);
        ((u.floor() + v.floor()).rem_euclid(2.0) as u8, clear)
    };
    let (mut straddle, mut inside) = (0, 0);
    for pixel in 0..camera.width * camera.height {
        let hits: Vec<_> =
            (0..4).map(|k| hit_point(&posed, &ts, camera.origin, sub_sample_direction(&camera, pixel, k, 2))).collect();
        if !hits.iter().all(|h| h.is_some_and(|h| h.0 == 0)) || !corners.all_see(pixel, 0) {
            continue;
        }
        let squares: Vec<(u8, bool)> = hits.iter().map(|h| square(h.unwrap().4)).collect();
        if !squares.iter().all(|s| s.1) {
            continue;
        }
        let n = per[&pixel];
        if squares.iter().any(|s| s.0 != squares[0].0) {
            assert_eq!(n, 16, "pixel {pixel} straddles the checker: {n} points");
            straddle += 1;
        } else {
            assert_eq!(n, 1, "pixel {pixel} lies in one square: {n} points");
            inside += 1;
        }
    }
    println!("{straddle} pixels straddle a square's edge, {inside} lie inside one");
    assert!(straddle > 20 && inside > 100, "{straddle} straddle, {inside} inside");
}

/// The highlight rule (`highlight_contrast`): under a constant sky it
/// refines nothing (the same points, to the bit, as with the rule off);
/// under a bright lobe that Suzanne (α = 0.3) mirrors toward the camera it
/// refines spread pixels inside her at (aa + 2)², each such pixel one that
/// the rule off shades at its aa² sub-samples, and every pixel's weights
/// still cover it. The stage refuses the rule without the lighting input.
#[test]
fn the_highlight_rule_refines_only_where_the_highlight_varies() {
    use avis_pipeline::artifact::Camera;
    use avis_stages::interpolation::InterpolationParams;
    use avis_stages::primary::{Sampling, shading_points};
    use std::collections::BTreeMap;
    let s = scene(
        "[[objects]]\nmesh = \"PLANE\"\n[[objects]]\nmesh = \"SUZANNE\"\ntranslate = [0.0, 0.6, 0.0]\nmaterial = \"glossy\"\n[materials.glossy]\ndiffuse = 0.2\nspecular = 0.5\nalpha = 0.3\n",
    );
    let eye = Vec3::new(0.0, 1.4, 3.0);
    let camera = Camera::look_at(eye, Vec3::new(0.0, 0.55, 0.0), Vec3::Y, 40.0, 64, 48).unwrap();
    let ts = TraceScene::build(&s);
    let lit = LightingSg::synthetic;
    let sky = SgLobe { axis: Vec3::Y, sharpness: 0.0, amplitude: [1.0; 3] };
    // A softbox behind and above the camera: Suzanne's face mirrors it.
    let softbox = SgLobe { axis: (eye - Vec3::new(0.0, 0.6, 0.0)).normalize(), sharpness: 60.0, amplitude: [80.0; 3] };
    let off = Sampling::edges(2);
    let on = Sampling { highlight_contrast: 0.25, ..off };
    let per_pixel = |pts: &[avis_stages::primary::ShadingPointIn]| {
        let mut per: BTreeMap<u32, (usize, f32)> = BTreeMap::new();
        for p in pts {
            let e = per.entry(p.pixel).or_default();
            e.0 += 1;
            e.1 += p.weight;
        }
        per
    };
    let base = shading_points(&s, &ts, &camera, off, None);
    let flat = shading_points(&s, &ts, &camera, on, Some(&lit(vec![sky])));
    let same = |a: &[avis_stages::primary::ShadingPointIn], b: &[avis_stages::primary::ShadingPointIn]| {
        a.len() == b.len() && a.iter().zip(b).all(|(p, q)| p.pixel == q.pixel && p.position == q.position)
    };
    assert!(same(&base, &flat), "a constant sky changed the points ({} → {})", base.len(), flat.len());
    let bright = shading_points(&s, &ts, &camera, on, Some(&lit(vec![sky, softbox])));
    let (before, after) = (per_pixel(&base), per_pixel(&bright));
    let refined: Vec<u32> = after.iter().filter(|(p, (n, _))| *n == 16 && before[p].0 == 4).map(|(p, _)| *p).collect();
    assert!(refined.len() > 10, "{} pixels refined by the highlight", refined.len());
    for (p, &(n, w)) in &after {
        let (n0, w0) = before[p];
        // Only 4-point pixels change, to points of the 4 × 4 grid (a sub-sample
        // of the finer grid may miss by Suzanne's edge); the rest keep their weight.
        if n != n0 {
            assert!(n0 == 4 && n > 4 && n <= 16 && w <= 1.0 + 1e-5, "pixel {p}: {n0} → {n} points, weight {w}");
        } else {
            assert!((w - w0).abs() < 1e-5, "pixel {p}: weight {w0} → {w}");
        }
    }

    // The stage itself, without the lighting it reads.
    let p = InterpolationParams { highlight_contrast: 0.25, ..InterpolationParams::unlit(2, 0) };
    refused_without_the_lighting(&s, camera, &p, "highlight_contrast");
}

/// The share rule (`share_contrast`): under a constant sky (no highlight
/// contrast anywhere) every pixel the rule off shades at its aa² points
/// whose normals spread within [`SHARE_SPREAD_MAX_DEG`] of its first hit's
/// has one point of weight 1, the pixel-centre hit as a pixel within the
/// material's tolerance has; a pixel across the box's crease (90°) keeps
/// its aa² points; every other pixel is unchanged to the bit. Under a
/// softbox Suzanne mirrors, fewer pixels share (their highlight varies),
/// and with the highlight rule on too a pixel it refines stays refined.
/// The stage refuses the rule without the lighting input.
#[test]
fn the_share_rule_shades_a_gentle_curve_once_where_its_highlight_agrees() {
    use avis_pipeline::artifact::Camera;
    use avis_stages::interpolation::InterpolationParams;
    use avis_stages::primary::{
        SHARE_SPREAD_MAX_DEG, Sampling, ShadingPointIn, hit_point, shading_points, sub_sample_direction,
    };
    use std::collections::BTreeMap;
    let s = scene(
        "[[objects]]\nmesh = \"PLANE\"\n[[objects]]\nmesh = \"SUZANNE\"\ntranslate = [-0.5, 0.6, 0.0]\nmaterial = \"glossy\"\n[[objects]]\nmesh = \"BOX\"\ntranslate = [0.7, 0.3, 0.0]\nrotate_deg = [0.0, 30.0, 0.0]\nscale = 0.6\n[materials.glossy]\ndiffuse = 0.2\nspecular = 0.5\nalpha = 0.3\n",
    );
    let eye = Vec3::new(0.0, 1.4, 3.0);
    let camera = Camera::look_at(eye, Vec3::new(0.0, 0.45, 0.0), Vec3::Y, 45.0, 96, 72).unwrap();
    let ts = TraceScene::build(&s);
    let lit = LightingSg::synthetic;
    let sky = SgLobe { axis: Vec3::Y, sharpness: 0.0, amplitude: [1.0; 3] };
    let softbox = SgLobe { axis: (eye - Vec3::new(-0.5, 0.6, 0.0)).normalize(), sharpness: 60.0, amplitude: [80.0; 3] };
    let by_pixel = |pts: &[ShadingPointIn]| {
        let mut per: BTreeMap<u32, Vec<ShadingPointIn>> = BTreeMap::new();
        for p in pts {
            per.entry(p.pixel).or_default().push(*p);
        }
        per
    };
    let off = Sampling::edges(2);
    let share = Sampling { share_contrast: 0.125, ..off };
    let before = by_pixel(&shading_points(&s, &ts, &camera, off, None));
    let after = by_pixel(&shading_points(&s, &ts, &camera, share, Some(&lit(vec![sky]))));
    assert_eq!(before.keys().collect::<Vec<_>>(), after.keys().collect::<Vec<_>>());
    let gentle_cos = SHARE_SPREAD_MAX_DEG.to_radians().cos();
    let (mut shared, mut crease) = (0, 0);
    for (pixel, was) in &before {
        let now = &after[pixel];
        let sub_samples = was.len() == 4 && was.iter().all(|p| p.weight == 0.25 && p.object == was[0].object);
        let gentle = sub_samples && was.iter().all(|p| p.normal.dot(was[0].normal) >= gentle_cos);
        if gentle {
            let centre = hit_point(&s, &ts, camera.origin, sub_sample_direction(&camera, *pixel, 0, 1)).unwrap();
            assert!(now.len() == 1 && now[0].weight == 1.0, "pixel {pixel}: {} points", now.len());
            assert!(centre.0 == now[0].object && centre.1 == now[0].position, "pixel {pixel}: not the centre hit");
            shared += 1;
        } else {
            let same = was.len() == now.len()
                && was.iter().zip(now).all(|(p, q)| p.position == q.position && p.weight == q.weight);
            assert!(same, "pixel {pixel}: {} → {} points", was.len(), now.len());
            crease += usize::from(sub_samples && was[0].object == 2);
        }
    }
    println!("{shared} pixels share one point, {crease} on the box's crease keep four");
    assert!(shared > 20 && crease > 5, "{shared} shared, {crease} on the crease");

    // Under the softbox some of those pixels' highlights differ: fewer share.
    let bright = lit(vec![sky, softbox]);
    let shared_under = |sampling: Sampling| {
        let per = by_pixel(&shading_points(&s, &ts, &camera, sampling, Some(&bright)));
        let gentle = before.iter().filter(|(_, was)| {
            was.len() == 4 && was.iter().all(|p| p.weight == 0.25 && p.normal.dot(was[0].normal) >= gentle_cos)
        });
        let counts: Vec<usize> = gentle.map(|(px, _)| per[px].len()).collect();
        (counts.iter().filter(|&&n| n == 1).count(), counts.iter().filter(|&&n| n > 4).count())
    };
    let (lit_shared, _) = shared_under(share);
    assert!(lit_shared + 5 < shared, "{lit_shared} share under the softbox, {shared} under the sky");
    // The highlight rule takes precedence: what it refines alone stays refined with both.
    let (_, refined) = shared_under(Sampling { highlight_contrast: 0.25, ..off });
    let (both_shared, both_refined) = shared_under(Sampling { highlight_contrast: 0.25, ..share });
    assert!(refined > 5 && both_refined == refined, "refined {refined} alone, {both_refined} with both");
    assert!(both_shared <= lit_shared, "{both_shared} vs {lit_shared}");

    // The stage itself, without the lighting it reads.
    let p = InterpolationParams { share_contrast: 0.125, ..InterpolationParams::unlit(2, 0) };
    refused_without_the_lighting(&s, camera, &p, "share_contrast");
}

/// The interpolation run on the CPU with params `p` and no lighting input
/// is an input error on the `lighting` slot whose message names `knob`.
fn refused_without_the_lighting(
    s: &PosedScene,
    camera: avis_pipeline::artifact::Camera,
    p: &avis_stages::interpolation::InterpolationParams,
    knob: &str,
) {
    use avis_pipeline::{AnyArtifact, Inputs, RunContext, Stage, StageError};
    use avis_stages::interpolation::Interpolation;
    let set = grid_samples(0.15);
    let ssdf = dt::transform(&cpu::trace(s, &set.samples, &PARAMS.layout()), 0.39);
    let arts = [
        AnyArtifact::PosedScene(s.clone()),
        AnyArtifact::Camera(camera),
        AnyArtifact::SampleSet(set),
        AnyArtifact::Ssdf(ssdf),
    ];
    let mut values: Vec<Option<&AnyArtifact>> = arts.iter().map(Some).collect();
    values.push(None);
    let inputs = Inputs::new(Interpolation::NAME, Interpolation::INPUTS, values);
    match Interpolation::run_cpu(p, &inputs, &RunContext::default()) {
        Err(StageError::Input { slot: "lighting", message, .. }) => assert!(message.contains(knob), "{message}"),
        other => panic!("expected a missing-lighting error, got {:?}", other.map(|v| v.points.len())),
    }
}

/// A pixel whose aa² stratum centres all miss beside one whose did not is
/// traced again at (aa + 2)², or at 8 × 8 where a ray through one of its
/// corners sees an object: on glossy_studio (the floor's far edge,
/// Suzanne's ears) such pixels get points, each from the grid its corners
/// call for, and the points' weights (the pixel's coverage they claim)
/// come closer to its coverage by a 32 × 32 grid of rays than the aa²
/// centres' zero; no pixel far from every hit gets any.
#[test]
fn pixels_whose_centres_all_miss_beside_a_hit_are_refined() {
    use avis_stages::primary::{Sampling, hit_point, shading_points, sub_sample_direction};
    let (posed, ts, camera) = posed_fixture("scenes/glossy_studio.toml", 96, 72);
    let pts = shading_points(&posed, &ts, &camera, Sampling::edges(2), None);
    let n = (camera.width * camera.height) as usize;
    let mut claimed = vec![0.0f32; n];
    for p in &pts {
        claimed[p.pixel as usize] += p.weight;
    }
    let misses = |pixel: u32, g: u32| {
        (0..g * g).all(|k| hit_point(&posed, &ts, camera.origin, sub_sample_direction(&camera, pixel, k, g)).is_none())
    };
    let missed: Vec<bool> = (0..n as u32).map(|p| misses(p, 2)).collect();
    let (w, h) = (camera.width as i64, camera.height as i64);
    let beside_a_hit = |p: usize| {
        let (x, y) = (p as i64 % w, p as i64 / w);
        (-1..=1).any(|dy| {
            (-1..=1).any(|dx| {
                let (u, v) = (x + dx, y + dy);
                (0..w).contains(&u) && (0..h).contains(&v) && !missed[(v * w + u) as usize]
            })
        })
    };
    let corners = avis_stages::primary::Corners::trace(&posed, &ts, &camera);
    for p in &pts {
        if missed[p.pixel as usize] {
            let want = if corners.any_sees(p.pixel) { 1.0 / 64.0 } else { 1.0 / 16.0 };
            assert_eq!(p.weight, want, "pixel {}", p.pixel);
        }
    }
    let (mut refined, mut err_rule, mut err_centres) = (0, 0.0f64, 0.0f64);
    for p in 0..n {
        if !missed[p] {
            continue;
        }
        if !beside_a_hit(p) {
            assert_eq!(claimed[p], 0.0, "pixel {p}, far from every hit, has points");
            continue;
        }
        let covered = (0..32 * 32)
            .filter(|&k| {
                hit_point(&posed, &ts, camera.origin, sub_sample_direction(&camera, p as u32, k, 32)).is_some()
            })
            .count() as f64
            / 1024.0;
        refined += usize::from(claimed[p] > 0.0);
        err_rule += (claimed[p] as f64 - covered).abs();
        err_centres += covered;
    }
    println!("{refined} pixels refined, coverage error {err_rule:.2} with the rule, {err_centres:.2} without");
    assert!(
        refined > 10,
        "{refined} pixels refined, coverage error {err_rule:.2} with the rule, {err_centres:.2} without"
    );
    assert!(err_rule < 0.5 * err_centres, "coverage error {err_rule:.2} with the rule, {err_centres:.2} without");
}

/// `bright_pixels` on glossy_studio (softboxes over Suzanne's shadow): some
/// one-point pixels are shaded again at their aa² sub-samples, each of
/// weight 1/aa², every one of them hitting the pixel's object; every other
/// pixel keeps its points and cells to the bit; the pass is deterministic;
/// and a lighting too dim for any leaf to run out of levels flags nothing.
#[test]
fn bright_pixels_are_shaded_at_their_sub_samples() {
    use avis_stages::interpolation::{InterpolationParams, interpolate};
    use std::collections::BTreeMap;
    let (s, c, set, d, l) = studio_inputs(48, 36);
    let off = InterpolationParams { lighting_split: 0.3, lighting_depth: 3, ..InterpolationParams::unlit(2, 0) };
    let on = InterpolationParams { bright_pixels: 220.0, ..off.clone() };
    let (a, b) = (interpolate(&s, &c, &set, &d, Some(&l), &off), interpolate(&s, &c, &set, &d, Some(&l), &on));
    assert_eq!(b, interpolate(&s, &c, &set, &d, Some(&l), &on), "the same output twice");
    let by_pixel = |v: &avis_pipeline::artifact::ShadingVisibility| {
        let mut m: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
        for (i, p) in v.points.iter().enumerate() {
            m.entry(p.pixel).or_default().push(i);
        }
        m
    };
    let (pa, pb) = (by_pixel(&a), by_pixel(&b));
    assert_eq!(pa.keys().collect::<Vec<_>>(), pb.keys().collect::<Vec<_>>(), "the same pixels have points");
    let mut again = 0;
    for (pixel, ia) in &pa {
        let ib = &pb[pixel];
        let same = ia.len() == ib.len()
            && ia.iter().zip(ib).all(|(&i, &j)| {
                let (x, y) = (&a.points[i], &b.points[j]);
                (x.position, x.weight, x.cell_count) == (y.position, y.weight, y.cell_count)
                    && a.cells_of(i) == b.cells_of(j)
            });
        if !same {
            again += 1;
            let one = &a.points[ia[0]];
            assert!(ia.len() == 1 && one.weight == 1.0, "pixel {pixel}: only one-point pixels are shaded again");
            assert_eq!(ib.len(), 4, "pixel {pixel}: its 2 × 2 sub-samples");
            assert!(
                ib.iter().all(|&j| b.points[j].weight == 0.25 && b.points[j].object == one.object),
                "pixel {pixel}"
            );
        }
    }
    println!("{again} of {} pixels shaded again at their sub-samples", pa.len());
    assert!(again > 10, "{again} pixels shaded again");
    // The same lobes widened to λ ≤ 1: a smooth sky, no leaf bright at the last level.
    let dim = LightingSg {
        lobes: l
            .lobes
            .iter()
            .map(|g| avis_pipeline::artifact::SgLobe { sharpness: g.sharpness.min(1.0), ..*g })
            .collect(),
        ..l.clone()
    };
    assert_eq!(
        interpolate(&s, &c, &set, &d, Some(&dim), &off),
        interpolate(&s, &c, &set, &d, Some(&dim), &on),
        "nothing is bright enough to shade again under a smooth sky"
    );
}

/// A silhouette that crosses a pixel beyond its aa² stratum centres (the
/// floor behind the box's edge in diffuse.toml, under a quarter of the
/// pixel at aa 2) is seen by the rays through the pixel's corners: every
/// pixel whose centres all hit one object but whose corners see another
/// (or nothing) is refined, and the share of its points on the centres'
/// object comes closer to that object's coverage by a 32 × 32 grid of rays
/// than the centres' 1.
#[test]
fn pixels_whose_corners_see_another_object_are_refined() {
    use avis_stages::primary::{Corners, Sampling, hit_point, shading_points, sub_sample_direction};
    let (posed, ts, camera) = posed_fixture("scenes/diffuse.toml", 96, 72);
    let pts = shading_points(&posed, &ts, &camera, Sampling::edges(2), None);
    let corners = Corners::trace(&posed, &ts, &camera);
    let hit = |pixel: u32, k: u32, g: u32| {
        hit_point(&posed, &ts, camera.origin, sub_sample_direction(&camera, pixel, k, g)).map(|q| q.0)
    };
    let (mut seen, mut err_rule, mut err_centres) = (0, 0.0f64, 0.0f64);
    for pixel in 0..camera.width * camera.height {
        let Some(obj) = hit(pixel, 0, 2) else { continue };
        if !(0..4).all(|k| hit(pixel, k, 2) == Some(obj)) {
            continue;
        }
        if corners.all_see(pixel, obj) {
            continue;
        }
        seen += 1;
        let mine: Vec<_> = pts.iter().filter(|p| p.pixel == pixel).collect();
        assert!(mine.iter().all(|p| p.weight == 1.0 / 16.0), "pixel {pixel}: not refined");
        let claimed: f32 = mine.iter().filter(|p| p.object == obj).map(|p| p.weight).sum();
        let covered = (0..32 * 32).filter(|&k| hit(pixel, k, 32) == Some(obj)).count() as f64 / 1024.0;
        err_rule += (claimed as f64 - covered).abs();
        err_centres += 1.0 - covered;
    }
    println!("{seen} pixels; coverage error: refined {err_rule:.2}, centres alone {err_centres:.2}");
    assert!(seen > 5, "the box's edges cross some pixels beyond their centres");
    assert!(err_rule < 0.5 * err_centres, "refined {err_rule}, centres {err_centres}");
}

/// Fixture scene `path` at `width` × `height`: its frame-0 pose, the
/// trace scene over it and its camera.
fn posed_fixture(
    path: &str,
    width: u32,
    height: u32,
) -> (avis_pipeline::artifact::PosedScene, TraceScene, avis_pipeline::artifact::Camera) {
    let mut s = avis_pipeline::scene::load_scene(&avis_tests::fixtures().join(path)).unwrap();
    s.render.width = width;
    s.render.height = height;
    let posed = avis_pipeline::scene::pose::pose(&s.asset, 0.0);
    let ts = TraceScene::build(&posed);
    (posed, ts, s.camera_at(0))
}

/// A `cell_depth` past what the GPU twin evaluates is a params error
/// naming the knob and the way out, not a dispatch failure of the device.
#[test]
fn gpu_twin_refuses_a_deep_cell_depth_as_a_params_error() {
    use avis_pipeline::stage::{Backend, Inputs, RunContext, StageError, configure};
    use avis_pipeline::{AnyArtifact, Stage};
    use avis_stages::interpolation::{Interpolation, InterpolationParams, gpu::MAX_GPU_DEPTH};
    if avis_pipeline::gpu::GpuContext::for_test("gpu_twin_refuses_a_deep_cell_depth_as_a_params_error").is_none() {
        return;
    }
    let (s, c, set, d, _) = studio_inputs(16, 12);
    let values =
        [AnyArtifact::PosedScene(s), AnyArtifact::Camera(c), AnyArtifact::SampleSet(set), AnyArtifact::Ssdf(d)];
    let stage = configure::<Interpolation>(InterpolationParams::unlit(2, MAX_GPU_DEPTH + 1));
    let inputs =
        Inputs::new(Interpolation::NAME, Interpolation::INPUTS, values.iter().map(Some).chain([None]).collect());
    match stage.run(Backend::Gpu, &inputs, &RunContext::default()) {
        Err(e @ StageError::Params { .. }) => {
            let msg = e.to_string();
            assert!(msg.contains("cell_depth") && msg.contains("--backend cpu"), "{msg}");
        }
        other => panic!("expected a params error, got {:?}", other.map(|_| ()).map_err(|e| e.to_string())),
    }
}
