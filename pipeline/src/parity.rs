//! The CPU/GPU parity harness: run one configured stage on both backends
//! over the same inputs and compare the outputs.

use crate::artifact::AnyArtifact;
use crate::compare::{self, Diff};
use crate::gpu::GpuContext;
use crate::stage::{Backend, DynStage, Inputs, RunContext, StageError};

/// The outcome of a parity run.
pub enum Parity {
    /// No adapter: the GPU side could not run. Tests print this and pass
    /// (under `AVIS_REQUIRE_GPU` the harness panics instead).
    Skipped(String),
    /// Both ran.
    Compared {
        /// CPU output.
        cpu: Box<AnyArtifact>,
        /// GPU output.
        gpu: Box<AnyArtifact>,
        /// GPU compared against CPU.
        diff: Diff,
        /// Adapter description.
        adapter: String,
    },
}

/// Runs `stage` on both backends; `abs`/`rel` is the documented tolerance.
pub fn cpu_gpu_parity(
    stage: &dyn DynStage,
    inputs: &[Option<&AnyArtifact>],
    abs: f64,
    rel: f64,
) -> Result<Parity, StageError> {
    // A missing adapter skips, or fails under AVIS_REQUIRE_GPU (CI).
    let Some(gpu) = GpuContext::for_test(stage.name()) else {
        return Ok(Parity::Skipped(format!("{}: skipped: no GPU adapter", stage.name())));
    };
    let bind = || Inputs::new(stage.name(), stage.inputs(), inputs.to_vec());
    let cpu_out = stage.run(Backend::Cpu, &bind(), &RunContext::default())?;
    let gpu_out = stage.run(Backend::Gpu, &bind(), &RunContext::default())?;
    let diff = compare::diff(&gpu_out, &cpu_out, abs, rel);
    Ok(Parity::Compared { cpu: Box::new(cpu_out), gpu: Box::new(gpu_out), diff, adapter: gpu.describe() })
}
