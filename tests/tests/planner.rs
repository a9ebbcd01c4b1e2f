//! The planner: which stages run, are reused or skipped, and why.

use avis_pipeline::scene::load_scene;
use avis_stages::plan::{Decision, PlanOptions, plan};
use avis_tests::fixtures;

fn entry<'a>(p: &'a avis_stages::plan::Plan, stage: &str) -> &'a avis_stages::plan::PlanEntry {
    p.entries.iter().find(|e| e.stage == stage).unwrap()
}

#[test]
fn diffuse_scenes_skip_the_brdf_fit() {
    let scene = load_scene(&fixtures().join("conventions/furnace/scene.toml")).unwrap();
    let p = plan(&scene, &PlanOptions::default()).unwrap();
    assert_eq!(entry(&p, "svbrdf_sg_fit").decision, Decision::Skip);
    assert!(p.dag.find("svbrdf_sg_fit").is_none());
    let glossy = load_scene(&fixtures().join("conventions/ggx_spheres/scene.toml")).unwrap();
    let p = plan(&glossy, &PlanOptions::default()).unwrap();
    assert_eq!(entry(&p, "svbrdf_sg_fit").decision, Decision::Run);
    assert!(p.dag.find("svbrdf_sg_fit").is_some());
}

#[test]
fn static_scenes_pose_once_and_fit_lighting_once() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(fixtures().join("conventions/furnace/scene.toml")).unwrap();
    let text = text
        .replace("aa = 4", "aa = 4\nframes = 10")
        .replace("../env/", &format!("{}/", fixtures().join("conventions/env").display()))
        .replace("../meshes/", &format!("{}/", fixtures().join("conventions/meshes").display()));
    std::fs::write(dir.path().join("s.toml"), text).unwrap();
    let scene = load_scene(&dir.path().join("s.toml")).unwrap();
    let p = plan(&scene, &PlanOptions::default()).unwrap();
    let poses = p.dag.nodes().iter().filter(|n| n.stage_name() == "pose_scene").count();
    assert_eq!(poses, 1);
    assert_eq!(p.frames.len(), 10);
    assert!(p.frames.iter().all(|f| f.posed == p.frames[0].posed));
    assert_eq!(entry(&p, "pose_scene").decision, Decision::Reuse);
    assert_eq!(entry(&p, "sg_lighting_fit").decision, Decision::Reuse);
    let sub =
        plan(&scene, &PlanOptions { frames: Some(2..5), quality: Some("draft".into()), ..Default::default() }).unwrap();
    assert_eq!(sub.frames.iter().map(|f| f.frame).collect::<Vec<_>>(), vec![2, 3, 4]);
    assert_eq!(sub.quality.sg_lobes, 16);
}

#[test]
fn quality_overrides_and_shadows_off() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(fixtures().join("conventions/furnace/scene.toml")).unwrap();
    let text = text
        .replace("aa = 4", "aa = 3\nshadows = false\nquality = \"high\"\n\n[quality]\nsg_lobes = 24")
        .replace("../env/", &format!("{}/", fixtures().join("conventions/env").display()))
        .replace("../meshes/", &format!("{}/", fixtures().join("conventions/meshes").display()));
    std::fs::write(dir.path().join("s.toml"), text).unwrap();
    let scene = load_scene(&dir.path().join("s.toml")).unwrap();
    let p = plan(&scene, &PlanOptions::default()).unwrap();
    assert_eq!((p.quality.preset.as_str(), p.quality.sg_lobes, p.quality.aa, p.quality.map_phi), ("high", 24, 3, 128));
    for stage in ["spatial_sampling", "visibility_maps", "distance_transform", "interpolation"] {
        assert_eq!(entry(&p, stage).decision, Decision::Skip, "{stage}");
    }
}

fn small(path: &str, w: u32, h: u32) -> avis_pipeline::scene::Scene {
    let mut s = load_scene(&fixtures().join(path)).unwrap();
    s.render.width = w;
    s.render.height = h;
    s
}

fn image_of(scene: &avis_pipeline::scene::Scene, opts: &PlanOptions) -> (avis_pipeline::artifact::Image, Vec<String>) {
    let mut exec = avis_pipeline::Executor::new(avis_pipeline::BackendChoice::Cpu);
    let r = avis_stages::render::render_frame(scene, opts, &mut exec, &mut |_| {}).unwrap();
    (r.image, r.plan.dag.nodes().iter().map(|n| n.stage_name().to_string()).collect())
}

#[test]
fn one_convex_object_skips_visibility_within_its_tolerance() {
    let scene = load_scene(&fixtures().join("conventions/furnace/scene.toml")).unwrap();
    let p = plan(&scene, &PlanOptions::default()).unwrap();
    assert_eq!(entry(&p, "visibility_maps").decision, Decision::Skip);
    assert!(avis_stages::plan::single_convex_object(&scene));
    let shortcut = image_of(&scene, &avis_stages::render::frame_options(0, Some("draft")));
    let full =
        image_of(&scene, &PlanOptions { no_shortcuts: true, ..avis_stages::render::frame_options(0, Some("draft")) });
    assert!(!shortcut.1.iter().any(|s| s == "visibility_maps") && full.1.iter().any(|s| s == "visibility_maps"));
    let err = avis_pipeline::metrics::compare(&shortcut.0, &full.0, None).rel_rmse;
    println!("one convex object, V = 1 against traced visibility: rel. RMSE {err:.2e}");
    // The tessellated sphere's smooth normals see a sliver of its own facets near the horizon.
    assert!(err <= 0.01, "{err}");
    // The default scene is not one convex object.
    let default = load_scene(&fixtures().join("scenes/default.toml")).unwrap();
    assert!(!avis_stages::plan::single_convex_object(&default));
}

#[test]
fn rules_that_only_reuse_give_the_same_bits_as_a_full_run() {
    // All diffuse: no BRDF fit; the forced run fits one and shades ρs = 0 with it.
    let scene = small("scenes/diffuse.toml", 48, 36);
    let shortcut = image_of(&scene, &avis_stages::render::frame_options(0, Some("draft")));
    let full =
        image_of(&scene, &PlanOptions { no_shortcuts: true, ..avis_stages::render::frame_options(0, Some("draft")) });
    assert!(!shortcut.1.iter().any(|s| s == "svbrdf_sg_fit") && full.1.iter().any(|s| s == "svbrdf_sg_fit"));
    assert_eq!(shortcut.0, full.0, "diffuse rule changed the image");
    // Static scene over 3 frames: one pose, one image, the same bits as frame 2 planned alone.
    let mut s = small("scenes/default.toml", 32, 24);
    s.render.frames = 3;
    let p = plan(&s, &PlanOptions { quality: Some("draft".into()), ..Default::default() }).unwrap();
    assert_eq!(p.dag.nodes().iter().filter(|n| n.stage_name() == "shading").count(), 1);
    let mut exec = avis_pipeline::Executor::new(avis_pipeline::BackendChoice::Cpu);
    let run = exec.run(&p.dag, &mut |_| {}).unwrap();
    let alone = image_of(&s, &avis_stages::render::frame_options(2, Some("draft")));
    let avis_pipeline::AnyArtifact::Image(frame2) = run.outputs[p.frames[2].image].as_ref() else { panic!("image") };
    assert_eq!(frame2, &alone.0);
}

/// The `rays` stat of node `name` in `run`.
fn rays_of(run: &avis_pipeline::executor::RunOutput, name: &str) -> f64 {
    let r = run.reports.iter().find(|r| r.name == name).unwrap_or_else(|| panic!("node {name}"));
    r.stats.iter().find(|(n, _)| n == "rays").expect("the maps node counts its rays").1
}

/// Map count and bits of the visibility maps node `name` of plan `p` in `run`.
fn maps_of(p: &avis_stages::plan::Plan, run: &avis_pipeline::executor::RunOutput, name: &str) -> (u32, Vec<u32>) {
    match run.outputs[p.dag.find(name).unwrap_or_else(|| panic!("node {name}"))].as_ref() {
        avis_pipeline::AnyArtifact::VisibilityMaps(m) => (m.map_count, m.bits.clone()),
        _ => unreachable!("{name} makes maps"),
    }
}

#[test]
fn animated_frames_retrace_fewer_rays_than_texels() {
    let scene = small("scenes/animated.toml", 32, 24);
    let p =
        plan(&scene, &PlanOptions { frames: Some(0..3), quality: Some("draft".into()), ..Default::default() }).unwrap();
    let mut exec = avis_pipeline::Executor::new(avis_pipeline::BackendChoice::Cpu);
    let run = exec.run(&p.dag, &mut |_| {}).unwrap();
    for f in 0..3 {
        for level in 1..=2 {
            let r = run.reports.iter().find(|r| r.name == format!("visibility_maps.l{level}.f{f:04}")).unwrap();
            let stat = |k: &str| r.stats.iter().find(|(n, _)| n == k).unwrap().1;
            println!("frame {f}: level-{level} rays {} of {} texels", stat("rays"), stat("texels"));
            if f == 0 {
                assert_eq!(stat("rays"), stat("texels"));
            } else {
                assert!(stat("rays") < stat("texels"), "frame {f}, level {level}");
            }
        }
    }
    // The reuse is exact: frame 2's maps and image equal frame 2 planned alone (no previous frame).
    let alone_plan =
        plan(&scene, &PlanOptions { frames: Some(2..3), quality: Some("draft".into()), ..Default::default() }).unwrap();
    let alone =
        avis_pipeline::Executor::new(avis_pipeline::BackendChoice::Cpu).run(&alone_plan.dag, &mut |_| {}).unwrap();
    let l2 = "visibility_maps.l2.f0002";
    assert_eq!(maps_of(&p, &run, l2), maps_of(&alone_plan, &alone, l2), "frame 2's maps, incremental vs alone");
    use avis_pipeline::AnyArtifact as A;
    let (A::Image(seq), A::Image(one)) =
        (run.outputs[p.frames[2].image].as_ref(), alone.outputs[alone_plan.frames[0].image].as_ref())
    else {
        unreachable!("images")
    };
    assert_eq!(seq.pixels, one.pixels);
}

/// The GPU twin of the incremental maps at every level: on the animated
/// scene (draft: two levels), frames 0–2 planned together on the GPU
/// backend re-trace exactly the texels the CPU run does, level by level, and
/// frame 2's level-2 maps equal frame 2 planned alone on the GPU, bit for
/// bit (the reuse is exact on the GPU too, not only at level 1).
#[test]
fn gpu_incremental_maps_are_exact_at_every_level() {
    if avis_pipeline::gpu::GpuContext::for_test("gpu_incremental_maps_are_exact_at_every_level").is_none() {
        return;
    }
    let scene = small("scenes/animated.toml", 32, 24);
    let opts = |frames| PlanOptions { frames: Some(frames), quality: Some("draft".into()), ..Default::default() };
    let p = plan(&scene, &opts(0..3)).unwrap();
    let run_on = |b, p: &avis_stages::plan::Plan| avis_pipeline::Executor::new(b).run(&p.dag, &mut |_| {}).unwrap();
    let (cpu, gpu) = (run_on(avis_pipeline::BackendChoice::Cpu, &p), run_on(avis_pipeline::BackendChoice::Gpu, &p));
    for f in 0..3 {
        for level in 1..=2 {
            let name = format!("visibility_maps.l{level}.f{f:04}");
            println!("{name}: rays CPU {} GPU {}", rays_of(&cpu, &name), rays_of(&gpu, &name));
            assert_eq!(rays_of(&cpu, &name), rays_of(&gpu, &name), "{name}: the same re-trace plan");
        }
    }
    let alone_plan = plan(&scene, &opts(2..3)).unwrap();
    let alone = run_on(avis_pipeline::BackendChoice::Gpu, &alone_plan);
    let l2 = "visibility_maps.l2.f0002";
    assert_eq!(
        maps_of(&p, &gpu, l2),
        maps_of(&alone_plan, &alone, l2),
        "GPU: frame 2's level-2 maps, incremental vs alone"
    );
}

/// A rotating map (`[environment] keyframes`): the lighting is fitted once
/// and the visibility sampled once, each frame shades with its own pose of
/// the same geometry; reusing them gives the same bits as rendering that
/// frame's rotation as a static scene from scratch.
#[test]
fn a_rotating_map_fits_once_and_turns_the_lobes() {
    let scene = small("scenes/rotating_sky.toml", 48, 36);
    assert!(scene.environment_rotates());
    let opts = PlanOptions { frames: Some(0..3), quality: Some("draft".into()), ..Default::default() };
    let p = plan(&scene, &opts).unwrap();
    let count = |stage: &str| p.dag.nodes().iter().filter(|n| n.stage_name() == stage).count();
    assert_eq!(count("sg_lighting_fit"), 1);
    assert_eq!(count("distance_transform"), 1, "static geometry: visibility once");
    assert_eq!(count("shading"), 3);
    assert!(entry(&p, "sg_lighting_fit").reason.contains("turns the lobes"));
    assert!(p.frames.iter().all(|f| f.posed == p.frames[0].posed));
    assert!(p.frames[1].lit != p.frames[2].lit);

    let mut exec = avis_pipeline::Executor::new(avis_pipeline::BackendChoice::Cpu);
    let run = exec.run(&p.dag, &mut |_| {}).unwrap();
    let frame_image = |k: usize| match run.outputs[p.frames[k].image].as_ref() {
        avis_pipeline::artifact::AnyArtifact::Image(img) => img.clone(),
        _ => unreachable!("shading makes images"),
    };
    for k in [0usize, 2] {
        let mut alone = scene.clone();
        alone.environment_keys.clear();
        alone.asset.environment.rotate_y_deg = scene.environment_rotation_at(k as f32 / scene.render.fps);
        alone.render.frames = 1;
        let (want, _) = image_of(&alone, &PlanOptions { quality: Some("draft".into()), ..Default::default() });
        assert_eq!(frame_image(k).pixels, want.pixels, "frame {k}");
    }
    assert_ne!(frame_image(0).pixels, frame_image(2).pixels, "the map turned 15° between them");
}

/// The rule's approximation: turning the fitted lobes instead of refitting
/// the turned map. The map is turned by a whole number of its columns, so
/// the turned map's texels are the original's, exactly; the two renders
/// then differ only by how the fit depends on the map's orientation.
/// Stated tolerance: 1 % relative RMSE over the image (measured below).
#[test]
fn turning_the_lobes_instead_of_refitting_holds_its_tolerance() {
    use avis_pipeline::artifact::EnvTransform;
    let base = small("scenes/glossy_park.toml", 48, 36);
    let map = &base.environment;
    let columns = map.width / 16;
    let angle = 360.0 * columns as f32 / map.width as f32;
    let turn = EnvTransform { scale: 1.0, rotate_y_deg: angle };
    let mut turned_map = map.clone();
    for j in 0..map.height {
        for i in 0..map.width {
            turned_map.texels[(j * map.width + i) as usize] = map.lookup(&turn, map.texel_direction(i, j));
        }
    }
    let mut lobes_turned = base.clone();
    lobes_turned.asset.environment.rotate_y_deg = angle;
    let mut refitted = base.clone();
    refitted.environment = turned_map;
    refitted.asset.environment.rotate_y_deg = 0.0;
    let opts = PlanOptions { quality: Some("default".into()), ..Default::default() };
    let (a, _) = image_of(&lobes_turned, &opts);
    let (b, _) = image_of(&refitted, &opts);
    let diff = avis_pipeline::metrics::compare(&a, &b, None).rel_rmse;
    println!("turned lobes vs a refit of the map turned by {angle}°: rel. RMSE {diff:.4}");
    assert!(diff > 0.0, "two fits of differently oriented maps are not identical");
    assert!(diff < 0.01, "{diff}");
}

/// The interpolation reads the SG lighting only where a rule of it asks:
/// `default` (lighting_depth 3, highlight_contrast 0.5, share_contrast
/// 0.125, bright_pixels 100) connects `sg_lighting_fit`; a scene that turns
/// one rule on alone still does, and one that turns all four off does not
/// (the DAG, and so every digest, as before the rules); the plan's reason says so.
#[test]
fn the_interpolation_reads_the_lighting_only_for_its_rules() {
    let lit_input = |p: &avis_stages::plan::Plan| {
        let node = &p.dag.nodes()[p.dag.find("interpolation").expect("one interpolation node")];
        node.inputs.iter().find(|(slot, _)| *slot == "lighting").map(|(_, id)| p.dag.nodes()[*id].name.clone())
    };
    let scene = load_scene(&fixtures().join("scenes/glossy_studio.toml")).unwrap();
    let p = plan(&scene, &PlanOptions::default()).unwrap();
    assert_eq!((p.quality.lighting_depth, p.quality.lighting_split), (3, 0.3));
    assert_eq!((p.quality.highlight_contrast, p.quality.share_contrast, p.quality.bright_pixels), (0.5, 0.125, 100.0));
    assert_eq!(lit_input(&p).as_deref(), Some("sg_lighting_fit"));
    let reason = &entry(&p, "interpolation").reason;
    assert!(
        reason.contains("reads sg_lighting_fit")
            && reason.contains("highlights")
            && reason.contains("within 20°")
            && reason.contains("sub-samples"),
        "{reason}"
    );
    let mut none = scene.clone();
    none.quality.lighting_depth = Some(0);
    none.quality.highlight_contrast = Some(0.0);
    none.quality.share_contrast = Some(0.0);
    none.quality.bright_pixels = Some(0.0);
    let p = plan(&none, &PlanOptions::default()).unwrap();
    assert_eq!(lit_input(&p), None);
    assert!(!entry(&p, "interpolation").reason.contains("sg_lighting_fit"));
    for one in 0..4 {
        let mut s = none.clone();
        match one {
            0 => s.quality.lighting_depth = Some(3),
            1 => s.quality.highlight_contrast = Some(0.25),
            2 => s.quality.share_contrast = Some(0.125),
            _ => s.quality.bright_pixels = Some(100.0),
        }
        let p = plan(&s, &PlanOptions::default()).unwrap();
        assert_eq!(lit_input(&p).as_deref(), Some("sg_lighting_fit"), "rule {one} alone");
    }
}

/// The image of frame `k` of `p`'s run.
fn frame_image<'a>(
    p: &avis_stages::plan::Plan,
    run: &'a avis_pipeline::executor::RunOutput,
    k: usize,
) -> &'a avis_pipeline::artifact::Image {
    match run.outputs[p.frames[k].image].as_ref() {
        avis_pipeline::AnyArtifact::Image(i) => i,
        _ => unreachable!("shading makes images"),
    }
}

#[test]
fn a_deforming_glb_frame_equals_that_frame_rendered_alone() {
    // The fox's Walk clip skins it anew each frame; the plane is static.
    let scene = small("scenes/fox_walk.toml", 32, 24);
    assert!(scene.is_animated());
    let opts = |frames| PlanOptions { frames: Some(frames), quality: Some("draft".into()), ..Default::default() };
    let p = plan(&scene, &opts(0..3)).unwrap();
    let run = avis_pipeline::Executor::new(avis_pipeline::BackendChoice::Cpu).run(&p.dag, &mut |_| {}).unwrap();
    let l1 = |f: u32| format!("visibility_maps.l1.f{f:04}");
    let texels = |name: &str| {
        let r = run.reports.iter().find(|r| r.name == name).unwrap();
        r.stats.iter().find(|(n, _)| n == "texels").unwrap().1
    };
    // Frame 1 re-traces the fox's samples and the plane's rays toward it, not all.
    assert!(rays_of(&run, &l1(1)) < texels(&l1(1)), "{} of {}", rays_of(&run, &l1(1)), texels(&l1(1)));
    let alone_plan = plan(&scene, &opts(2..3)).unwrap();
    let alone =
        avis_pipeline::Executor::new(avis_pipeline::BackendChoice::Cpu).run(&alone_plan.dag, &mut |_| {}).unwrap();
    assert_eq!(frame_image(&p, &run, 2).pixels, frame_image(&alone_plan, &alone, 0).pixels);
    assert_ne!(frame_image(&p, &run, 0).pixels, frame_image(&p, &run, 2).pixels, "the fox walks");
}

#[test]
fn a_moving_camera_reuses_the_visibility_and_reinterpolates_per_frame() {
    let mut scene = small("scenes/default.toml", 32, 24);
    scene.render.frames = 3;
    avis_tests::swing_the_camera(&mut scene);
    assert!(scene.camera_moves());
    let opts = |frames| PlanOptions { frames: Some(frames), quality: Some("draft".into()), ..Default::default() };
    let p = plan(&scene, &opts(0..3)).unwrap();
    let count = |stage: &str| p.dag.nodes().iter().filter(|n| n.stage_name() == stage).count();
    assert_eq!(count("distance_transform"), 1, "static geometry: one visibility");
    assert_eq!((count("interpolation"), count("shading")), (3, 3), "one per camera");
    let run = avis_pipeline::Executor::new(avis_pipeline::BackendChoice::Cpu).run(&p.dag, &mut |_| {}).unwrap();
    for k in [1u32, 2] {
        let alone_plan = plan(&scene, &opts(k..k + 1)).unwrap();
        let alone =
            avis_pipeline::Executor::new(avis_pipeline::BackendChoice::Cpu).run(&alone_plan.dag, &mut |_| {}).unwrap();
        assert_eq!(frame_image(&p, &run, k as usize).pixels, frame_image(&alone_plan, &alone, 0).pixels, "frame {k}");
    }
    assert_ne!(frame_image(&p, &run, 0).pixels, frame_image(&p, &run, 2).pixels, "the camera moved");
}
