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
    let sub = plan(&scene, &PlanOptions { frames: Some(2..5), quality: Some("draft".into()) }).unwrap();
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
    assert_eq!((p.quality.preset.as_str(), p.quality.sg_lobes, p.quality.aa, p.quality.map_phi), ("high", 24, 3, 64));
    for stage in ["spatial_sampling", "visibility_maps", "distance_transform", "interpolation"] {
        assert_eq!(entry(&p, stage).decision, Decision::Skip, "{stage}");
    }
}
