//! The GPU context, the dispatch helper and the CPU/GPU parity harness.
//! Without an adapter each test prints "skipped: no GPU adapter" and passes,
//! unless `AVIS_REQUIRE_GPU` is set: CI sets it and installs lavapipe, a
//! real Vulkan adapter, so there they run or fail.

use avis_pipeline::gpu::GpuContext;
use avis_pipeline::parity::{Parity, cpu_gpu_parity};
use avis_pipeline::stage::configure;
use avis_pipeline::{AnyArtifact, BackendChoice, Dag, Executor};
use avis_tests::{ScaleImage, ScaleParams, gradient};

#[test]
fn parity_of_a_stage_with_both_twins() {
    let stage = configure::<ScaleImage>(ScaleParams { factor: 1.5 });
    // 1000 pixels: not a multiple of the workgroup size, so the bounds check is exercised.
    let input = AnyArtifact::Image(gradient(40, 25));
    match cpu_gpu_parity(stage.as_ref(), &[Some(&input)], 0.0, 0.0).unwrap() {
        Parity::Skipped(why) => println!("{why}"),
        Parity::Compared { diff, adapter, .. } => {
            println!("compared on {adapter}");
            // x · 1.5 is one correctly rounded f32 multiply on both sides: bit-identical.
            assert_eq!(diff.values, 3002, "3 channels per pixel plus width and height");
            assert!(diff.within_tolerance(), "{diff:?}");
            assert_eq!(diff.differing, 0);
        }
    }
}

#[test]
fn backend_gpu_without_adapter_is_a_clear_error() {
    let mut dag = Dag::new();
    let src = dag.add_source("src", AnyArtifact::Image(gradient(4, 4)), "t").unwrap();
    dag.add_stage("scale", configure::<ScaleImage>(ScaleParams { factor: 2.0 }), &[("image", src)], None).unwrap();
    let result = Executor::new(BackendChoice::Gpu).run(&dag, &mut |_| {});
    match GpuContext::shared() {
        Err(e) => {
            assert!(!avis_pipeline::gpu::gpu_required(), "AVIS_REQUIRE_GPU is set and no GPU adapter loads: {e}");
            println!("skipped: no GPU adapter ({e}); checking the error instead");
            let msg = result.err().unwrap().to_string();
            assert!(msg.contains("--backend gpu") && msg.contains("no GPU adapter"), "{msg}");
        }
        Ok(gpu) => {
            println!("adapter: {}", gpu.describe());
            let run = result.unwrap();
            assert_eq!(run.reports[1].backend, Some(avis_pipeline::Backend::Gpu));
            // Auto picks the GPU twin on a hardware adapter and the CPU twin on
            // a software one (lavapipe runs the twins slower than rayon does).
            let auto = Executor::new(BackendChoice::Auto).run(&dag, &mut |_| {}).unwrap();
            if gpu.is_software() {
                println!("{} is a software adapter: auto runs the CPU twin", gpu.adapter_info.name);
                let cpu = Executor::new(BackendChoice::Cpu).run(&dag, &mut |_| {}).unwrap();
                assert_eq!(auto.reports[1].backend, Some(avis_pipeline::Backend::Cpu));
                assert_eq!(auto.reports[1].digest, cpu.reports[1].digest);
            } else {
                assert_eq!(auto.reports[1].backend, Some(avis_pipeline::Backend::Gpu));
                assert_eq!(auto.reports[1].digest, run.reports[1].digest);
            }
        }
    }
}

#[test]
fn auto_falls_back_to_cpu_for_cpu_only_stages() {
    let mut dag = Dag::new();
    let a = dag.add_source("a", AnyArtifact::Image(gradient(4, 4)), "t").unwrap();
    dag.add_stage(
        "sum",
        configure::<avis_tests::AddImages>(avis_tests::AddParams { offset: 1.0 }),
        &[("a", a), ("b", a)],
        None,
    )
    .unwrap();
    let run = Executor::new(BackendChoice::Auto).run(&dag, &mut |_| {}).unwrap();
    assert_eq!(run.reports[1].backend, Some(avis_pipeline::Backend::Cpu));
}
