//! The reference's switches: each replaces one exact term by the
//! pipeline's approximation, and the difference to the exact reference is
//! that stage's error alone (printed; bounded here by what the fits and the
//! SSDF are known to achieve on ggx_spheres).

use avis_pipeline::artifact::Image;
use avis_pipeline::scene::{load_scene, pose::pose};
use avis_stages::distance_transform::cpu as dt;
use avis_stages::reference::{Approximations, BrdfMode, LightingMode, ReferenceParams, VisibilityMode, render};
use avis_stages::sg_lighting_fit::{LightingFitParams, fit_environment};
use avis_stages::spatial_sampling::{SamplingParams, level_one};
use avis_stages::svbrdf_sg_fit::{BrdfFitParams, embedded::table_for};
use avis_stages::visibility_maps::{VisibilityParams, cpu};
use avis_tests::fixtures;

fn rel_rmse(a: &Image, b: &Image) -> f64 {
    avis_tests::rel_rmse(a, b, 0).0
}

#[test]
fn each_switch_measures_one_stage() {
    let scene = load_scene(&fixtures().join("conventions/ggx_spheres/scene.toml")).unwrap();
    let posed = pose(&scene.asset, 0.0);
    let camera = scene.camera_at(0);
    let lighting = fit_environment(&scene.environment, &LightingFitParams::with_lobes(64));
    // The shipped table (`embedded_tables_are_a_fresh_fit` holds it to a fresh fit).
    let table = table_for(&BrdfFitParams::default()).0.into_owned();
    let samples = level_one(
        &posed,
        &SamplingParams {
            level: 1,
            base_spacing: 0.01,
            refine_threshold: 0.1,
            sample_budget: 200_000,
            normal_tolerance_deg: 25.0,
            seed: 1,
        },
    );
    let maps = cpu::trace(
        &posed,
        &samples.samples,
        &VisibilityParams { n_phi: 64, n_theta: 16, normal_tolerance_deg: 25.0 }.layout(),
    );
    let ssdf = dt::transform(&maps, 0.39);
    let spp = 256;
    let exact = render(&posed, &camera, &scene.environment, &ReferenceParams::exact(spp, 1), Approximations::default());
    let noise = rel_rmse(
        &render(&posed, &camera, &scene.environment, &ReferenceParams::exact(spp, 2), Approximations::default()),
        &exact,
    ) / std::f64::consts::SQRT_2;
    let run = |p: ReferenceParams, a: Approximations<'_>| {
        rel_rmse(&render(&posed, &camera, &scene.environment, &p, a), &exact)
    };
    let base = ReferenceParams::exact(spp, 1);
    let e_light = run(
        ReferenceParams { lighting: LightingMode::Sg, ..base.clone() },
        Approximations { lighting: Some(&lighting), ..Default::default() },
    );
    let e_brdf = run(
        ReferenceParams { brdf: BrdfMode::Sg, ..base.clone() },
        Approximations { brdf: Some(&table), ..Default::default() },
    );
    let e_vis = run(
        ReferenceParams { visibility: VisibilityMode::Ssdf, ..base.clone() },
        Approximations { visibility: Some((&samples, &ssdf)), ..Default::default() },
    );
    println!(
        "ggx_spheres, {spp} spp (same seed as the exact reference): lighting SG (L = 64) {e_light:.4}, BRDF SG (M = 4) {e_brdf:.4}, \
         visibility SSDF (64×16, {} samples) {e_vis:.4}; reference noise {noise:.4}",
        samples.samples.len()
    );
    for (name, e) in [("lighting", e_light), ("brdf", e_brdf), ("visibility", e_vis)] {
        assert!(e.is_finite() && e > 0.0, "{name}: the switch must change the image");
        assert!(e < 0.5, "{name}: {e}");
    }
    // A missing approximation is a clear error, not a panic.
    let p = ReferenceParams { lighting: LightingMode::Sg, ..base };
    let stage = avis_pipeline::stage::configure::<avis_stages::reference::Reference>(p);
    let scene_a = avis_pipeline::AnyArtifact::PosedScene(posed.clone());
    let cam_a = avis_pipeline::AnyArtifact::Camera(camera.clone());
    let env_a = avis_pipeline::AnyArtifact::EnvironmentMap(scene.environment.clone());
    let inputs = avis_pipeline::Inputs::new(
        "reference",
        stage.inputs(),
        vec![Some(&scene_a), Some(&cam_a), Some(&env_a), None, None, None, None],
    );
    let e = stage.run(avis_pipeline::Backend::Cpu, &inputs, &Default::default()).err().unwrap();
    assert!(e.to_string().contains("lighting"), "{e}");
}

/// A known occluder's shadow, and the `none` switch that removes it. A
/// diffuse plane (ρd = ½) under the constant map (L = 1) with a 4 × 4 slab
/// 1.4 above it: a plane point (x, 0, z) is lit by ρd L (1 − F), F the
/// cosine-weighted view factor of the slab's underside (its silhouette from
/// below), the sum of the four corner rectangles' closed form
/// F(A, B) = [A/√(1+A²) atan(B/√(1+A²)) + B/√(1+B²) atan(A/√(1+B²))] / 2π.
/// Under `visibility = none` the same pixels read ρd L: nothing blocks.
#[test]
fn a_slab_overhead_shadows_by_its_view_factor_and_none_removes_it() {
    let dir = tempfile::tempdir().unwrap();
    let m = |f: &str| fixtures().join("meshes").join(f).canonicalize().unwrap().display().to_string();
    let env = fixtures().join("conventions/env/constant_16x8.exr").canonicalize().unwrap();
    // A narrow camera under the slab, looking down at the origin: the 8 × 8
    // pixels see plane points within a few centimetres of it.
    let text = format!(
        "[render]\nwidth = 8\nheight = 8\n[camera]\norigin = [0.0, 1.2, 5.0]\ntarget = [0.0, 0.0, 0.0]\nfov_deg = 1.0\n\
         [environment]\npath = \"{}\"\n[materials.floor]\ndiffuse = 0.5\n\
         [[objects]]\nmesh = \"{}\"\nmaterial = \"floor\"\n\
         [[objects]]\nmesh = \"{}\"\nmaterial = \"floor\"\ntranslate = [0.0, 1.5, 0.0]\nscale = [4.0, 0.2, 4.0]\n",
        env.display(),
        m("plane.obj"),
        m("box.obj")
    );
    std::fs::write(dir.path().join("s.toml"), text).unwrap();
    let scene = load_scene(&dir.path().join("s.toml")).unwrap();
    let posed = pose(&scene.asset, 0.0);
    let camera = scene.camera_at(0);
    let corner = |a: f64, b: f64| {
        let (sa, sb) = ((1.0 + a * a).sqrt(), (1.0 + b * b).sqrt());
        (a / sa * (b / sa).atan() + b / sb * (a / sb).atan()) / std::f64::consts::TAU
    };
    let (half, h) = (2.0f64, 1.4f64);
    // Each pixel's expected value from its centre ray's plane point.
    let expected: Vec<f64> = (0..64)
        .map(|i| {
            let d = camera.ray_direction((i % 8) as f32 + 0.5, (i / 8) as f32 + 0.5).as_dvec3();
            let o = camera.origin.as_dvec3();
            let p = o - d * (o.y / d.y);
            let f: f64 = [half - p.x, half + p.x]
                .iter()
                .flat_map(|&a| [half - p.z, half + p.z].map(|b| corner(a / h, b / h)))
                .sum();
            0.5 * (1.0 - f)
        })
        .collect();
    let spp = 1024;
    let run = |visibility| {
        let p = ReferenceParams { visibility, ..ReferenceParams::exact(spp, 1) };
        render(&posed, &camera, &scene.environment, &p, Approximations::default())
    };
    let (shadowed, open) = (run(VisibilityMode::Exact), run(VisibilityMode::None));
    let mean = |img: &Image, f: &dyn Fn(usize) -> f64| {
        img.pixels.iter().enumerate().map(|(i, px)| px[1] as f64 - f(i)).sum::<f64>() / 64.0
    };
    let (bias_shadowed, bias_open) = (mean(&shadowed, &|i| expected[i]), mean(&open, &|_| 0.5));
    println!(
        "slab overhead, {spp} spp: shadowed {:.4} (closed form {:.4}), none {:.4} (0.5)",
        expected[27] + bias_shadowed,
        expected[27],
        0.5 + bias_open
    );
    // 65 536 paths per image: the means' noise is well under 1e-3.
    assert!(bias_shadowed.abs() < 2e-3, "shadowed: mean deviation {bias_shadowed}");
    assert!(bias_open.abs() < 2e-3, "none: mean deviation {bias_open}");
    assert!(expected.iter().all(|&e| (0.13..0.15).contains(&e)), "{:?}", &expected[..4]);
}

/// `primary_aa = n` sends path s through centre s mod n² of the pixel's
/// n × n strata (the pipeline's own primary rays): over the bare map, where
/// a path is one lookup, each pixel is exactly the mean of the map at its
/// n² centre directions, and the jittered reference is not.
#[test]
fn pipeline_primary_rays_go_through_the_stratum_centres() {
    use avis_stages::primary::sub_sample_direction;
    let mut scene = load_scene(&fixtures().join("scenes/default.toml")).unwrap();
    scene.asset.objects.clear();
    (scene.render.width, scene.render.height) = (32, 24);
    let posed = pose(&scene.asset, 0.0);
    let camera = scene.camera_at(0);
    let transform = scene.asset.environment;
    for n in [1u32, 2, 3] {
        let p = ReferenceParams { primary_aa: Some(n), ..ReferenceParams::exact(2 * n * n, 7) };
        let img = render(&posed, &camera, &scene.environment, &p, Approximations::default());
        for (pix, got) in img.pixels.iter().enumerate().step_by(37) {
            let mut want = [0.0f64; 3];
            for s in 0..n * n {
                let l = scene.environment.lookup(&transform, sub_sample_direction(&camera, pix as u32, s, n));
                for c in 0..3 {
                    want[c] += l[c] as f64 / (n * n) as f64;
                }
            }
            for c in 0..3 {
                assert!(
                    (got[c] as f64 - want[c]).abs() <= 1e-5 * want[c].abs().max(1.0),
                    "n {n}, pixel {pix}: {got:?} vs {want:?}"
                );
            }
        }
    }
    let jittered =
        render(&posed, &camera, &scene.environment, &ReferenceParams::exact(4, 7), Approximations::default());
    let centred = render(
        &posed,
        &camera,
        &scene.environment,
        &ReferenceParams { primary_aa: Some(2), ..ReferenceParams::exact(4, 7) },
        Approximations::default(),
    );
    assert!(jittered.pixels != centred.pixels, "jittered rays are not the centres");
}
