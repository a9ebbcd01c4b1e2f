//! The inspector's dump graph: a real dump opens with every node
//! decodable; a corrupt or missing artifact becomes a node status carrying
//! the decoder's message, never a panic.

use avis_inspector::graph::{DumpGraph, NodeStatus};
use avis_pipeline::dump::write_dump;
use avis_pipeline::scene::load_scene;
use avis_pipeline::{ArtifactKind, BackendChoice, Executor};
use avis_stages::plan::{PlanOptions, plan};
use avis_tests::fixtures;

fn dump(dir: &std::path::Path) {
    let scene = load_scene(&fixtures().join("conventions/furnace/scene.toml")).unwrap();
    // Every stage (the furnace is one convex object, which the planner would trace no visibility for).
    let opts = PlanOptions { quality: Some("draft".into()), no_shortcuts: true, ..Default::default() };
    let p = plan(&scene, &opts).unwrap();
    let run = Executor::new(BackendChoice::Cpu).run(&p.dag, &mut |_| {}).unwrap();
    write_dump(dir, &p.dag, &run, &scene.file).unwrap();
}

#[test]
fn a_dump_opens_with_its_graph() {
    let dir = tempfile::tempdir().unwrap();
    dump(dir.path());
    let g = DumpGraph::open(dir.path()).unwrap();
    assert!(g.nodes.iter().all(|n| matches!(n.status, NodeStatus::Ok { .. })));
    let dt = g.nodes.iter().position(|n| n.manifest.stage == "distance_transform").unwrap();
    assert!(matches!(g.nodes[dt].status, NodeStatus::Ok { kind: ArtifactKind::Ssdf, .. }));
    let inputs = g.inputs_of(dt);
    assert_eq!(inputs.len(), 1);
    assert_eq!(g.nodes[inputs[0]].manifest.stage, "visibility_maps");
    assert!(g.output(dt).is_ok());
}

#[test]
fn corrupt_and_missing_artifacts_are_node_states() {
    let dir = tempfile::tempdir().unwrap();
    dump(dir.path());
    let bytes = std::fs::read(dir.path().join("camera.avis")).unwrap();
    let mut bad = bytes.clone();
    let last = bad.len() - 1;
    bad[last] ^= 0xff;
    std::fs::write(dir.path().join("camera.avis"), bad).unwrap();
    std::fs::remove_file(dir.path().join("pose_scene.avis")).unwrap();
    let g = DumpGraph::open(dir.path()).unwrap();
    let status = |name: &str| g.nodes.iter().find(|n| n.manifest.name == name).unwrap().status.clone();
    match status("camera") {
        NodeStatus::Corrupt(m) => assert!(m.contains("camera.avis") && m.contains("digest"), "{m}"),
        s => panic!("{s:?}"),
    }
    assert!(matches!(status("pose_scene"), NodeStatus::Missing(_)));
    let cam = g.nodes.iter().position(|n| n.manifest.name == "camera").unwrap();
    assert!(g.output(cam).unwrap_err().to_string().contains("digest"));
    // The other nodes are still there to inspect.
    assert!(matches!(status("environment"), NodeStatus::Ok { .. }));
    // Not a dump: a clear error naming manifest.json.
    let empty = tempfile::tempdir().unwrap();
    assert!(DumpGraph::open(empty.path()).err().unwrap().to_string().contains("manifest.json"));
}

/// A moving camera's dump: each frame's image and camera are found by the
/// frame (what the samples viewer draws over), and frame k's camera is the
/// scene's own camera at frame k.
#[test]
fn each_frame_of_a_moving_camera_has_its_camera_and_image() {
    let mut scene = load_scene(&fixtures().join("scenes/default.toml")).unwrap();
    (scene.render.width, scene.render.height, scene.render.frames) = (16, 12, 3);
    avis_tests::swing_the_camera(&mut scene);
    let opts = PlanOptions { quality: Some("draft".into()), frames: Some(1..3), ..Default::default() };
    let p = plan(&scene, &opts).unwrap();
    let run = Executor::new(BackendChoice::Cpu).run(&p.dag, &mut |_| {}).unwrap();
    let dir = tempfile::tempdir().unwrap();
    write_dump(dir.path(), &p.dag, &run, &scene.file).unwrap();
    let g = DumpGraph::open(dir.path()).unwrap();
    assert_eq!(g.frames(), [1, 2]);
    for f in [1u32, 2] {
        let cam = g.camera_of(Some(f)).expect("a camera per frame");
        assert_eq!(g.nodes[cam].manifest.name, format!("camera.f{f:04}"));
        assert_eq!(g.frame_of(cam), Some(f));
        match g.output(cam).unwrap() {
            avis_pipeline::AnyArtifact::Camera(c) => assert_eq!(c, scene.camera_at(f)),
            other => panic!("{:?}", other.kind()),
        }
        let img = g.image_of(Some(f)).expect("an image per frame");
        assert_eq!((g.nodes[img].manifest.stage.as_str(), g.frame_of(img)), ("shading", Some(f)));
    }
    // What every frame shares belongs to none.
    let fit = g.nodes.iter().position(|n| n.manifest.name == "sg_lighting_fit").unwrap();
    assert_eq!(g.frame_of(fit), None);
    // A static camera is one node that every frame is seen through.
    let dir = tempfile::tempdir().unwrap();
    dump(dir.path());
    let g = DumpGraph::open(dir.path()).unwrap();
    let shared = g.nodes.iter().position(|n| n.manifest.name == "camera");
    assert!(shared.is_some());
    assert_eq!((g.camera_of(None), g.camera_of(Some(0))), (shared, shared));
    assert_eq!(g.frames(), [] as [u32; 0], "a still scene's image belongs to no frame");
    let img = g.image_of(None).expect("its one image");
    assert_eq!(g.nodes[img].manifest.stage, "shading");
}
