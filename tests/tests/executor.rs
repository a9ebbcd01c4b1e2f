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
