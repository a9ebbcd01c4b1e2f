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
