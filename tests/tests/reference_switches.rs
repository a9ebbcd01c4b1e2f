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
use avis_stages::svbrdf_sg_fit::{BrdfFitParams, fit::fit_table};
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
    let table = fit_table(&BrdfFitParams::default());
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
