//! `avis replay DIR --node NAME`: rerun one node from its dumped inputs and
//! compare the result with the dumped output.

use crate::artifact::AnyArtifact;
use crate::codec::{self, CodecError};
use crate::compare::{self, Diff};
use crate::digest::Digest;
use crate::dump::{DumpError, Manifest};
use crate::executor::Executor;
use crate::stage::{Backend, BackendChoice, Inputs, RunContext, StageError, StageRegistry};
use std::path::Path;
use std::time::Instant;

/// Tolerance of a replay comparison: a value passes when
/// `|replayed − dumped| ≤ abs + rel · |dumped|`.
#[derive(Clone, Copy, Debug)]
pub struct Tolerance {
    /// Absolute part.
    pub abs: f64,
    /// Relative part.
    pub rel: f64,
}

/// The outcome of a replay.
#[derive(Debug)]
pub struct ReplayReport {
    /// The node.
    pub node: String,
    /// Backend it was rerun on.
    pub backend: Backend,
    /// Digest in the manifest.
    pub dumped_digest: Digest,
    /// Digest of the rerun output.
    pub replayed_digest: Digest,
    /// Numeric comparison.
    pub diff: Diff,
    /// Wall time of the rerun.
    pub wall_s: f64,
    /// The rerun output.
    pub output: AnyArtifact,
}

impl ReplayReport {
    /// Same digest, or every value within tolerance.
    pub fn passed(&self) -> bool {
        self.dumped_digest == self.replayed_digest || self.diff.within_tolerance()
    }
}

/// Why a replay could not run.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The manifest is unreadable.
    #[error(transparent)]
    Dump(#[from] DumpError),
    /// No such node.
    #[error("no node `{name}` in {dir} (nodes: {known})")]
    NoSuchNode {
        /// Requested.
        name: String,
        /// Dump dir.
        dir: String,
        /// What exists.
        known: String,
    },
    /// The node is a source: nothing to rerun.
    #[error("node `{0}` is a source (loaded, not computed): there is nothing to replay")]
    Source(String),
    /// The stage cannot be rebuilt.
    #[error("node `{node}`: {message}")]
    Stage {
        /// The node.
        node: String,
        /// What went wrong.
        message: String,
    },
    /// A dumped file is unreadable.
    #[error(transparent)]
    Codec(#[from] CodecError),
    /// The stage failed.
    #[error(transparent)]
    Run(#[from] StageError),
    /// GPU requested without an adapter.
    #[error("--backend gpu: {0}")]
    NoGpu(crate::gpu::GpuError),
}

/// Replays node `name` of the dump in `dir`.
pub fn replay(
    dir: &Path,
    name: &str,
    backend: BackendChoice,
    registry: &StageRegistry,
    tolerance: Tolerance,
) -> Result<ReplayReport, ReplayError> {
    let manifest = Manifest::read(dir)?;
    let node = manifest.node(name).ok_or_else(|| ReplayError::NoSuchNode {
        name: name.into(),
        dir: dir.display().to_string(),
        known: manifest.nodes.iter().map(|n| n.name.as_str()).collect::<Vec<_>>().join(", "),
    })?;
    if node.stage == "source" {
        return Err(ReplayError::Source(name.into()));
    }
    let stage = registry
        .configure(&node.stage, node.params.clone())
        .map_err(|message| ReplayError::Stage { node: name.into(), message })?;
    if stage.version() != node.stage_version {
        return Err(ReplayError::Stage {
            node: name.into(),
            message: format!(
                "dumped by {} version {}, this build has version {}: the outputs are not comparable",
                node.stage,
                node.stage_version,
                stage.version()
            ),
        });
    }
    let mut values = Vec::new();
    for (slot, from) in &node.inputs {
        let file = manifest.node(from).map(|n| n.file.clone()).unwrap_or_else(|| format!("{from}.avis"));
        let (a, _) = codec::read_file(&dir.join(file))?;
        values.push((slot.clone(), a));
    }
    // Checked now (header, length, digest), decoded only if it must be compared.
    let dumped = codec::read_checked(&dir.join(&node.file))?;
    let exec = Executor::new(backend);
    let backend = exec.resolve_backend(stage.has_gpu()).map_err(ReplayError::NoGpu)?;
    let bound: Vec<Option<&AnyArtifact>> =
        stage.inputs().iter().map(|s| values.iter().find(|(n, _)| n == s.name).map(|(_, a)| a)).collect();
    let inputs = Inputs::new(stage.name(), stage.inputs(), bound);
    let start = Instant::now();
    let output = stage.run(backend, &inputs, &RunContext::default())?;
    let wall_s = start.elapsed().as_secs_f64();
    let replayed_digest = codec::digest_of(&output)?;
    // The same digest is the same payload: nothing to compare number by number.
    let diff = if replayed_digest == dumped.header.payload_digest {
        compare::identical(&output)
    } else {
        compare::diff(&output, &dumped.decode()?, tolerance.abs, tolerance.rel)
    };
    Ok(ReplayReport {
        node: name.into(),
        backend,
        dumped_digest: dumped.header.payload_digest,
        replayed_digest,
        diff,
        wall_s,
        output,
    })
}
