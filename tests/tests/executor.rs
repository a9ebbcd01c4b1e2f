//! The executor and its caches: nothing recomputed on an unchanged DAG,
//! exactly the downstream nodes on a changed param, disk reuse across runs,
//! and corrupt cache entries recomputed rather than trusted.

use avis_pipeline::cache::DiskCache;
use avis_pipeline::dag::{Dag, DagError};
use avis_pipeline::stage::configure;
use avis_pipeline::{AnyArtifact, BackendChoice, CacheStatus, Executor};
use avis_tests::{AddImages, AddParams, ScaleImage, ScaleParams, gradient};

/// src → scale_a, src → scale_b, (scale_a, scale_b) → add.
fn diamond(factor_a: f32, offset: f32) -> Dag {
    let mut dag = Dag::new();
    let src = dag.add_source("src", AnyArtifact::Image(gradient(8, 4)), "test").unwrap();
    let a = dag
        .add_stage("scale_a", configure::<ScaleImage>(ScaleParams { factor: factor_a }), &[("image", src)], None)
        .unwrap();
    let b = dag
        .add_stage("scale_b", configure::<ScaleImage>(ScaleParams { factor: 3.0 }), &[("image", src)], None)
        .unwrap();
    dag.add_stage("add", configure::<AddImages>(AddParams { offset }), &[("a", a), ("b", b)], None).unwrap();
    dag
}

fn statuses(exec: &mut Executor, dag: &Dag) -> Vec<CacheStatus> {
    exec.run(dag, &mut |_| {}).unwrap().reports.iter().map(|r| r.cache).collect()
}

#[test]
fn unchanged_dag_recomputes_nothing() {
    let mut exec = Executor::new(BackendChoice::Cpu);
    let dag = diamond(2.0, 0.0);
    let first = exec.run(&dag, &mut |_| {}).unwrap();
    assert_eq!(first.computed_count(), 3);
    let second = exec.run(&dag, &mut |_| {}).unwrap();
    assert_eq!(second.computed_count(), 0);
    for (a, b) in first.reports.iter().zip(&second.reports) {
        assert_eq!(a.digest, b.digest);
    }
}

#[test]
fn changing_one_param_recomputes_exactly_downstream() {
    let mut exec = Executor::new(BackendChoice::Cpu);
    exec.run(&diamond(2.0, 0.0), &mut |_| {}).unwrap();
    let dag = diamond(5.0, 0.0);
    let changed = dag.find("scale_a").unwrap();
    let expected: Vec<usize> = std::iter::once(changed).chain(dag.downstream_of(changed)).collect();
    let run = exec.run(&dag, &mut |_| {}).unwrap();
    let computed: Vec<usize> = run.reports.iter().filter(|r| r.cache == CacheStatus::Computed).map(|r| r.id).collect();
    assert_eq!(computed, expected);
    assert_eq!(computed.len(), 2, "scale_a and add, not scale_b");
    // Changing only the last node recomputes only it.
    let run = exec.run(&diamond(5.0, 1.0), &mut |_| {}).unwrap();
    assert_eq!(run.computed_count(), 1);
}

#[test]
fn identical_nodes_in_one_dag_are_computed_once() {
    // Two nodes with the same stage, params and inputs have the same key: the second is a memory hit.
    let mut dag = Dag::new();
    let src = dag.add_source("src", AnyArtifact::Image(gradient(4, 4)), "test").unwrap();
    dag.add_stage("x1", configure::<ScaleImage>(ScaleParams { factor: 2.0 }), &[("image", src)], Some(0)).unwrap();
    dag.add_stage("x2", configure::<ScaleImage>(ScaleParams { factor: 2.0 }), &[("image", src)], Some(1)).unwrap();
    let mut exec = Executor::new(BackendChoice::Cpu);
    assert_eq!(statuses(&mut exec, &dag), [CacheStatus::Source, CacheStatus::Computed, CacheStatus::Memory]);
}

#[test]
fn disk_cache_reuses_across_runs_and_survives_corruption() {
    let dir = tempfile::tempdir().unwrap();
    let dag = diamond(2.0, 0.5);
    let first = {
        let mut exec = Executor::new(BackendChoice::Cpu).with_disk_cache(DiskCache::open(dir.path()).unwrap());
        exec.run(&dag, &mut |_| {}).unwrap()
    };
    let mut exec = Executor::new(BackendChoice::Cpu).with_disk_cache(DiskCache::open(dir.path()).unwrap());
    let second = exec.run(&dag, &mut |_| {}).unwrap();
    assert_eq!(second.computed_count(), 0);
    assert!(second.reports[1..].iter().all(|r| r.cache == CacheStatus::Disk));
    assert_eq!(first.reports[3].digest, second.reports[3].digest);

    // Truncate one entry: it is recomputed (and rewritten), the others still hit.
    let victim = dir.path().join(format!("{}.avis", first.reports[3].key.hex()));
    let bytes = std::fs::read(&victim).unwrap();
    std::fs::write(&victim, &bytes[..bytes.len() / 2]).unwrap();
    let mut exec = Executor::new(BackendChoice::Cpu).with_disk_cache(DiskCache::open(dir.path()).unwrap());
    let third = exec.run(&dag, &mut |_| {}).unwrap();
    assert_eq!(third.computed_count(), 1);
    assert_eq!(third.reports[3].digest, first.reports[3].digest);
    assert_eq!(std::fs::read(&victim).unwrap(), bytes, "the corrupt entry was rewritten");
}

#[test]
fn backend_is_part_of_the_key() {
    let d = avis_pipeline::Digest::of(b"p");
    let cpu = Executor::node_key("s", 1, &d, avis_pipeline::Backend::Cpu, &[]);
    let gpu = Executor::node_key("s", 1, &d, avis_pipeline::Backend::Gpu, &[]);
    assert_ne!(cpu, gpu);
    let v2 = Executor::node_key("s", 2, &d, avis_pipeline::Backend::Cpu, &[]);
    assert_ne!(cpu, v2);
}

#[test]
fn wiring_mistakes_are_errors() {
    let mut dag = Dag::new();
    let src = dag.add_source("src", AnyArtifact::Image(gradient(2, 2)), "t").unwrap();
    let cam = dag.add_source("cam", one_camera(), "t").unwrap();
    let e = dag
        .add_stage("s", configure::<ScaleImage>(ScaleParams { factor: 1.0 }), &[("image", cam)], None)
        .err()
        .unwrap();
    assert!(matches!(e, DagError::KindMismatch { .. }), "{e}");
    let e =
        dag.add_stage("s", configure::<ScaleImage>(ScaleParams { factor: 1.0 }), &[("img", src)], None).err().unwrap();
    assert!(matches!(e, DagError::UnknownSlot { .. }));
    let e = dag.add_stage("s", configure::<AddImages>(AddParams { offset: 0.0 }), &[("a", src)], None).err().unwrap();
    assert!(matches!(e, DagError::Unconnected { .. }));
    let e = dag
        .add_stage("src", configure::<ScaleImage>(ScaleParams { factor: 1.0 }), &[("image", src)], None)
        .err()
        .unwrap();
    assert!(matches!(e, DagError::DuplicateName(_)));
    let e = dag
        .add_stage("a/b", configure::<ScaleImage>(ScaleParams { factor: 1.0 }), &[("image", src)], None)
        .err()
        .unwrap();
    assert!(matches!(e, DagError::BadName(_)));
    let e =
        dag.add_stage("s", configure::<ScaleImage>(ScaleParams { factor: 1.0 }), &[("image", 99)], None).err().unwrap();
    assert!(matches!(e, DagError::MissingInput { .. }));
}

fn one_camera() -> AnyArtifact {
    avis_tests::one_of_each().into_iter().find(|a| a.kind() == avis_pipeline::ArtifactKind::Camera).unwrap()
}

#[test]
fn stage_failures_name_the_node() {
    let mut dag = Dag::new();
    let a = dag.add_source("a", AnyArtifact::Image(gradient(2, 2)), "t").unwrap();
    let b = dag.add_source("b", AnyArtifact::Image(gradient(3, 2)), "t").unwrap();
    dag.add_stage("sum", configure::<AddImages>(AddParams { offset: 0.0 }), &[("a", a), ("b", b)], None).unwrap();
    let e = Executor::new(BackendChoice::Cpu).run(&dag, &mut |_| {}).err().unwrap();
    assert!(e.to_string().contains("node `sum`") && e.to_string().contains("sizes differ"), "{e}");
}

/// Per frame f: src → scale.f → add.f (add also reads a shared node), as an
/// animation's DAG is laid out: all scales first, then all adds.
fn frames_dag(n: u32) -> (Dag, Vec<usize>) {
    let mut dag = Dag::new();
    let src = dag.add_source("src", AnyArtifact::Image(gradient(8, 4)), "test").unwrap();
    let shared =
        dag.add_stage("shared", configure::<ScaleImage>(ScaleParams { factor: 0.5 }), &[("image", src)], None).unwrap();
    let scales: Vec<usize> = (0..n)
        .map(|f| {
            let p = ScaleParams { factor: 1.0 + f as f32 };
            dag.add_stage(&format!("scale.f{f}"), configure::<ScaleImage>(p), &[("image", src)], Some(f)).unwrap()
        })
        .collect();
    let images = (0..n)
        .map(|f| {
            let wiring = [("a", scales[f as usize]), ("b", shared)];
            dag.add_stage(&format!("add.f{f}"), configure::<AddImages>(AddParams { offset: 0.0 }), &wiring, Some(f))
                .unwrap()
        })
        .collect();
    (dag, images)
}

#[test]
fn a_streamed_run_finishes_frames_in_turn_and_keeps_nothing() {
    let (dag, images) = frames_dag(4);
    let full = Executor::new(BackendChoice::Cpu).run(&dag, &mut |_| {}).unwrap();
    let mut got: Vec<(usize, AnyArtifact)> = Vec::new();
    let mut started: Vec<String> = Vec::new();
    let mut sink = |id: usize, a: &AnyArtifact| {
        got.push((id, a.clone()));
        Ok(())
    };
    let streaming = avis_pipeline::Streaming { targets: &images, keep_all: false, sink: &mut sink };
    let run = Executor::new(BackendChoice::Cpu)
        .run_streaming(&dag, streaming, &mut |e| {
            if let avis_pipeline::executor::Event::Started { name, .. } = e {
                started.push(name.to_string());
            }
        })
        .unwrap();
    // Each frame's nodes run just before its image, frame after frame.
    assert_eq!(
        started,
        ["src", "shared", "scale.f0", "add.f0", "scale.f1", "add.f1", "scale.f2", "add.f2", "scale.f3", "add.f3"]
    );
    // The images are the full run's, in frame order.
    assert_eq!(got.iter().map(|(id, _)| *id).collect::<Vec<_>>(), images);
    for (id, a) in &got {
        assert_eq!(avis_pipeline::codec::digest_of(a).unwrap(), full.reports[*id].digest);
    }
    // Nothing is held at the end but what no node reads (none here).
    assert!(run.outputs.iter().all(Option::is_none), "every output dropped after its last reader");
    assert_eq!(run.reports.iter().map(|r| r.id).collect::<Vec<_>>(), (0..dag.nodes().len()).collect::<Vec<_>>());
    // keep_all keeps them, and the result is the plain run's.
    let mut sink = |_: usize, _: &AnyArtifact| Ok(());
    let kept = Executor::new(BackendChoice::Cpu)
        .run_streaming(
            &dag,
            avis_pipeline::Streaming { targets: &images, keep_all: true, sink: &mut sink },
            &mut |_| {},
        )
        .unwrap()
        .into_run_output()
        .expect("all kept");
    for (a, b) in kept.reports.iter().zip(&full.reports) {
        assert_eq!((a.id, a.digest), (b.id, b.digest));
    }
    // A sink that fails stops the run with the node's name.
    let mut refuse = |_: usize, _: &AnyArtifact| Err("disk full".into());
    let err = Executor::new(BackendChoice::Cpu)
        .run_streaming(
            &dag,
            avis_pipeline::Streaming { targets: &images, keep_all: false, sink: &mut refuse },
            &mut |_| {},
        )
        .err()
        .expect("an error");
    assert!(err.to_string().contains("add.f0") && err.to_string().contains("disk full"), "{err}");
}

#[test]
fn concurrent_writers_of_one_cache_entry_leave_one_valid_entry() {
    let dir = tempfile::tempdir().unwrap();
    let dag = diamond(2.0, 0.5);
    // Eight executors on eight threads fill one cache with the same keys at once.
    let digests: Vec<Vec<avis_pipeline::Digest>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..8)
            .map(|_| {
                s.spawn(|| {
                    let mut exec =
                        Executor::new(BackendChoice::Cpu).with_disk_cache(DiskCache::open(dir.path()).unwrap());
                    exec.run(&dag, &mut |_| {}).unwrap().reports.iter().map(|r| r.digest).collect()
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert!(digests.windows(2).all(|w| w[0] == w[1]));
    // Three entries, each whole, and no temporary file left behind.
    let names: Vec<String> =
        std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert_eq!(names.len(), 3, "{names:?}");
    let mut exec = Executor::new(BackendChoice::Cpu).with_disk_cache(DiskCache::open(dir.path()).unwrap());
    let again = exec.run(&dag, &mut |_| {}).unwrap();
    assert_eq!(again.computed_count(), 0, "every entry decodes");
}

#[test]
fn concurrent_atomic_writes_of_one_path_never_mix() {
    // Writers of one path with different bytes (a cache entry's writers
    // write equal bytes; different ones show any mixing): every write
    // succeeds, and the file is always one writer's whole content.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("entry.avis");
    std::thread::scope(|s| {
        for w in 0..12u8 {
            let path = &path;
            s.spawn(move || {
                let bytes = vec![w; 1 << 20];
                for _ in 0..8 {
                    avis_pipeline::fsutil::write_atomic(path, &bytes).expect("every write succeeds");
                    let now = std::fs::read(path).unwrap();
                    assert!(now.len() == 1 << 20 && now.iter().all(|&b| b == now[0]), "a mixed or partial file");
                }
            });
        }
    });
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(left.len(), 1, "no temporary file is left");
}

#[test]
fn the_reference_reports_its_pixels_as_it_goes() {
    let mut scene = avis_pipeline::scene::load_scene(&avis_tests::fixtures().join("scenes/default.toml")).unwrap();
    scene.render.width = 12;
    scene.render.height = 9;
    let req = avis_stages::render::ReferenceRequest {
        frame: 0,
        quality: Some("draft"),
        spp: 2,
        seed: 1,
        switches: Default::default(),
    };
    let (dag, id) = avis_stages::render::reference_dag(&scene, &req).unwrap();
    let mut seen = None;
    Executor::new(BackendChoice::Cpu)
        .run(&dag, &mut |e| {
            if let avis_pipeline::executor::Event::Started { index, progress, .. } = e
                && dag.nodes()[id].name == dag.nodes()[index].name
            {
                seen = Some(progress.clone());
            }
        })
        .unwrap();
    assert_eq!(seen.expect("the reference node started").get(), (108, 108), "every pixel counted, of 12 × 9");
}

/// Params whose serialisation fails (as a map with non-string keys fails
/// JSON, or a custom impl fails bincode).
#[derive(Clone, Debug)]
struct Unencodable;

impl serde::Serialize for Unencodable {
    fn serialize<S: serde::Serializer>(&self, _: S) -> Result<S::Ok, S::Error> {
        Err(serde::ser::Error::custom("this value refuses to be written"))
    }
}

impl<'de> serde::Deserialize<'de> for Unencodable {
    fn deserialize<D: serde::Deserializer<'de>>(_: D) -> Result<Self, D::Error> {
        Ok(Unencodable)
    }
}

struct Opaque;

impl avis_pipeline::Stage for Opaque {
    type Params = Unencodable;
    type Output = avis_pipeline::artifact::Image;
    const NAME: &'static str = "test_opaque";
    const VERSION: u32 = 1;
    const INPUTS: &'static [avis_pipeline::stage::Slot] =
        &[avis_pipeline::stage::Slot::required("image", avis_pipeline::ArtifactKind::Image)];
    fn run_cpu(
        _: &Unencodable,
        inputs: &avis_pipeline::stage::Inputs<'_>,
        _: &avis_pipeline::stage::RunContext,
    ) -> Result<avis_pipeline::artifact::Image, avis_pipeline::stage::StageError> {
        Ok(inputs.get::<avis_pipeline::artifact::Image>("image")?.clone())
    }
}

/// A stage whose params do not serialise is an error naming the node and
/// the stage, not a key made from the digest of nothing (two such stages'
/// keys would collide and one would read the other's output); a dump of it
/// fails the same way instead of writing `null` params no replay can read.
#[test]
fn params_that_do_not_serialise_are_an_error_not_an_empty_digest() {
    let stage = configure::<Opaque>(Unencodable);
    let e = stage.params_digest().unwrap_err().to_string();
    assert!(e.contains("test_opaque") && e.contains("do not encode") && e.contains("refuses"), "{e}");
    let e = stage.params_json().unwrap_err().to_string();
    assert!(e.contains("test_opaque") && e.contains("JSON"), "{e}");
    let mut dag = Dag::new();
    let src = dag.add_source("src", AnyArtifact::Image(gradient(2, 2)), "t").unwrap();
    dag.add_stage("opaque", stage, &[("image", src)], None).unwrap();
    let e = Executor::new(BackendChoice::Cpu).run(&dag, &mut |_| {}).err().expect("an error").to_string();
    assert!(e.contains("opaque") && e.contains("do not encode"), "{e}");
}

/// A cancelled run stops before the next node, keeps what finished, and a
/// later run reuses that and gives the plain run's bits; `retain_memory`
/// keeps only the keys asked for.
#[test]
fn a_cancelled_run_stops_at_the_next_node_and_keeps_what_finished() {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    let dag = diamond(2.0, 0.5);
    let plain = Executor::new(BackendChoice::Cpu).run(&dag, &mut |_| {}).unwrap();
    let flag = Arc::new(AtomicBool::new(false));
    let mut exec = Executor::new(BackendChoice::Cpu).cancelled_by(flag.clone());
    // Cancelled when scale_a finishes: scale_b never starts.
    let err = exec
        .run(&dag, &mut |e| {
            if let avis_pipeline::executor::Event::Finished(r) = e
                && r.name == "scale_a"
            {
                flag.store(true, Ordering::Relaxed);
            }
        })
        .err()
        .expect("cancelled");
    match &err {
        avis_pipeline::executor::ExecError::Cancelled { node } => assert_eq!(node, "scale_b"),
        other => panic!("{other}"),
    }
    flag.store(false, Ordering::Relaxed);
    let again = exec.run(&dag, &mut |_| {}).unwrap();
    let cache: Vec<CacheStatus> = again.reports.iter().map(|r| r.cache).collect();
    assert_eq!(cache, [CacheStatus::Source, CacheStatus::Memory, CacheStatus::Computed, CacheStatus::Computed]);
    for (a, b) in again.reports.iter().zip(&plain.reports) {
        assert_eq!(a.digest, b.digest, "{}", a.name);
    }
    // Only the kept keys stay in memory.
    let keep: std::collections::HashSet<_> = again.reports.iter().filter(|r| r.name == "add").map(|r| r.key).collect();
    exec.retain_memory(&keep);
    let third = exec.run(&dag, &mut |_| {}).unwrap();
    let cache: Vec<CacheStatus> = third.reports.iter().map(|r| r.cache).collect();
    assert_eq!(cache, [CacheStatus::Source, CacheStatus::Computed, CacheStatus::Computed, CacheStatus::Memory]);
    // Set before the run: nothing runs.
    flag.store(true, Ordering::Relaxed);
    assert!(matches!(exec.run(&dag, &mut |_| {}), Err(avis_pipeline::executor::ExecError::Cancelled { .. })));
}

/// Cancelling while a long stage runs ends it from inside its loops: the
/// interpolation and the shading each see the flag set as they start and
/// stop with the run cancelled at their node, not after finishing.
#[test]
fn interpolation_and_shading_stop_inside_their_loops() {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    let mut scene = avis_pipeline::scene::load_scene(&avis_tests::fixtures().join("scenes/default.toml")).unwrap();
    (scene.render.width, scene.render.height) = (24, 18);
    let opts = avis_stages::plan::PlanOptions { quality: Some("draft".into()), ..Default::default() };
    let p = avis_stages::plan::plan(&scene, &opts).unwrap();
    for stage in ["interpolation", "shading"] {
        let flag = Arc::new(AtomicBool::new(false));
        let mut exec = Executor::new(BackendChoice::Cpu).cancelled_by(flag.clone());
        let mut started = None;
        let err = exec
            .run(&p.dag, &mut |e| {
                if let avis_pipeline::executor::Event::Started { name, .. } = e
                    && name.starts_with(stage)
                {
                    started = Some(name.to_string());
                    flag.store(true, Ordering::Relaxed);
                }
            })
            .err()
            .expect("cancelled");
        match err {
            avis_pipeline::executor::ExecError::Cancelled { node } => assert_eq!(Some(node), started, "{stage}"),
            other => panic!("{stage}: {other}"),
        }
        // Without the flag the same executor finishes, reusing what it kept.
        flag.store(false, Ordering::Relaxed);
        let run = exec.run(&p.dag, &mut |_| {}).unwrap();
        assert!(run.reports.iter().any(|r| r.cache == CacheStatus::Memory), "{stage}: earlier nodes reused");
    }
}
