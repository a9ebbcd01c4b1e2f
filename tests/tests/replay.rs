//! Dump and replay: a rendered scene's dump replays node by node to the same
//! digest on the CPU; a tampered dump is reported, not trusted.

use avis_pipeline::dump::{Manifest, write_dump};
use avis_pipeline::replay::{ReplayError, Tolerance, replay};
use avis_pipeline::scene::load_scene;
use avis_pipeline::{BackendChoice, Executor, codec};
use avis_stages::plan::{PlanOptions, plan};
use avis_tests::fixtures;

const EXACT: Tolerance = Tolerance { abs: 0.0, rel: 0.0 };

fn dump_animated(dir: &std::path::Path) -> Manifest {
    let scene_dir = tempfile::tempdir().unwrap();
    let plane = fixtures().join("meshes/plane.obj").canonicalize().unwrap();
    let boxm = fixtures().join("meshes/box.obj").canonicalize().unwrap();
    let env = fixtures().join("conventions/env/constant_16x8.exr").canonicalize().unwrap();
    let text = format!(
        "[render]\nwidth = 8\nheight = 8\nframes = 3\nfps = 2.0\n[camera]\norigin = [0.0, 1.0, 3.0]\ntarget = [0.0, 0.0, 0.0]\n\
         [environment]\npath = \"{}\"\n[[objects]]\nmesh = \"{}\"\n[[objects]]\nmesh = \"{}\"\n\
         keyframes = [ {{ t = 0.0, translate = [0.0, 0.5, 0.0] }}, {{ t = 1.0, translate = [1.0, 0.5, 0.0], rotate_deg = [0.0, 45.0, 0.0] }} ]\n",
        env.display(),
        plane.display(),
        boxm.display()
    );
    let path = scene_dir.path().join("anim.toml");
    std::fs::write(&path, text).unwrap();
    let scene = load_scene(&path).unwrap();
    let p = plan(&scene, &PlanOptions::default()).unwrap();
    let run = Executor::new(BackendChoice::Cpu).run(&p.dag, &mut |_| {}).unwrap();
    write_dump(dir, &p.dag, &run, &scene.file).unwrap()
}

#[test]
fn every_dumped_stage_node_replays_to_the_same_digest() {
    let dir = tempfile::tempdir().unwrap();
    let manifest = dump_animated(dir.path());
    let stages: Vec<_> = manifest.nodes.iter().filter(|n| n.stage != "source").collect();
    let poses = stages.iter().filter(|n| n.stage == "pose_scene").count();
    assert_eq!(poses, 3, "one pose per frame of the animated scene");
    assert!(stages.iter().any(|n| n.stage == "sg_lighting_fit"), "the lighting fit replays too");
    assert!(!stages.iter().any(|n| n.stage == "svbrdf_sg_fit"), "all-diffuse scene: no BRDF fit");
    for n in stages {
        let r = replay(dir.path(), &n.name, BackendChoice::Cpu, &avis_stages::registry(), EXACT).unwrap();
        assert_eq!(r.replayed_digest, r.dumped_digest, "{}", n.name);
        assert_eq!(r.replayed_digest.hex(), n.digest);
        assert!(r.passed());
    }
    // The manifest is complete: edges and files.
    assert_eq!(manifest.edges.len(), manifest.nodes.iter().map(|n| n.inputs.len()).sum::<usize>());
    for n in &manifest.nodes {
        let (a, h) = codec::read_file(&dir.path().join(&n.file)).unwrap();
        assert_eq!(a.kind().name(), n.kind);
        assert_eq!(h.payload_digest.hex(), n.digest);
    }
}

#[test]
fn tampered_dumps_are_reported() {
    let dir = tempfile::tempdir().unwrap();
    let manifest = dump_animated(dir.path());
    let node = manifest.nodes.iter().find(|n| n.stage == "pose_scene").unwrap();
    // Truncated input: the codec error names the file.
    let input = dir.path().join("scene.avis");
    let bytes = std::fs::read(&input).unwrap();
    std::fs::write(&input, &bytes[..bytes.len() - 1]).unwrap();
    let e = replay(dir.path(), &node.name, BackendChoice::Cpu, &avis_stages::registry(), EXACT).unwrap_err();
    assert!(matches!(e, ReplayError::Codec(_)) && e.to_string().contains("scene.avis"), "{e}");
    std::fs::write(&input, &bytes).unwrap();
    // A source is not replayable; an unknown node lists the known ones.
    assert!(matches!(
        replay(dir.path(), "scene", BackendChoice::Cpu, &avis_stages::registry(), EXACT),
        Err(ReplayError::Source(_))
    ));
    let e = replay(dir.path(), "nope", BackendChoice::Cpu, &avis_stages::registry(), EXACT).unwrap_err();
    assert!(e.to_string().contains("pose_scene.f0000"), "{e}");
    // A dumped output with one payload byte flipped: its digest no longer
    // matches its header, refused before the run (it is checked, not decoded).
    let output = dir.path().join(&node.file);
    let good = std::fs::read(&output).unwrap();
    let mut bad = good.clone();
    *bad.last_mut().unwrap() ^= 1;
    std::fs::write(&output, &bad).unwrap();
    let e = replay(dir.path(), &node.name, BackendChoice::Cpu, &avis_stages::registry(), EXACT).unwrap_err();
    assert!(matches!(e, ReplayError::Codec(_)) && e.to_string().contains(&node.file), "{e}");
    std::fs::write(&output, &good).unwrap();
    // A dumped output that no longer matches what the stage computes: not passed.
    let other = manifest.nodes.iter().filter(|n| n.stage == "pose_scene").nth(1).unwrap();
    std::fs::copy(dir.path().join(&other.file), dir.path().join(&node.file)).unwrap();
    let r = replay(dir.path(), &node.name, BackendChoice::Cpu, &avis_stages::registry(), EXACT).unwrap();
    assert!(!r.passed());
    assert!(r.diff.max_abs > 0.1, "the box moved by 0.5 between frames: {:?}", r.diff);
}

#[test]
fn missing_manifest_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let e = replay(dir.path(), "x", BackendChoice::Cpu, &avis_stages::registry(), EXACT).unwrap_err();
    assert!(e.to_string().contains("manifest.json"), "{e}");
}
