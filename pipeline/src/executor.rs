//! The executor: runs a DAG in order, picks each node's backend, times it,
//! and caches by node key.
//!
//! Node key = blake3(stage name, version, params digest, backend, input
//! digests in slot order). A node whose key is in the in-memory cache (same
//! run, e.g. a later frame) or the disk cache (`--cache DIR`, across runs)
//! is not recomputed. Outputs are identified by their content digest, so a
//! node recomputed with new params but the same output leaves everything
//! downstream cached.

use crate::artifact::AnyArtifact;
use crate::cache::DiskCache;
use crate::codec::{self, CodecError, Provenance};
use crate::dag::{Dag, NodeId, NodeOp};
use crate::digest::{Digest, DigestBuilder};
use crate::gpu::{GpuContext, GpuError};
use crate::stage::{Backend, BackendChoice, Inputs, RunContext, StageError};
use std::collections::HashMap;
use std::sync::Arc;
use std::time::Instant;

/// How a node's output was obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CacheStatus {
    /// A source value (loaded, not computed).
    Source,
    /// Computed in this run.
    Computed,
    /// Reused from earlier in this run (same key).
    Memory,
    /// Read from the disk cache.
    Disk,
}

/// What happened at one node.
#[derive(Clone, Debug)]
pub struct NodeReport {
    /// Node id.
    pub id: NodeId,
    /// Node name.
    pub name: String,
    /// Stage name (`"source"` for sources).
    pub stage: &'static str,
    /// Backend used (None for sources and cache hits' original backend alike: see `cache`).
    pub backend: Option<Backend>,
    /// Node key.
    pub key: Digest,
    /// Content digest of the output.
    pub digest: Digest,
    /// Wall time spent on the node, seconds (lookup time for cache hits).
    pub wall_s: f64,
    /// Where the output came from.
    pub cache: CacheStatus,
    /// Figures the stage recorded.
    pub stats: Vec<(String, f64)>,
}

/// Events for progress display.
pub enum Event<'a> {
    /// A node is about to run.
    Started {
        /// Its name.
        name: &'a str,
        /// Index in run order.
        index: usize,
        /// Total nodes.
        total: usize,
    },
    /// A node finished.
    Finished(&'a NodeReport),
}

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum ExecError {
    /// A node's stage failed.
    #[error("node `{node}`: {source}")]
    Stage {
        /// The node.
        node: String,
        /// The failure.
        source: StageError,
    },
    /// `--backend gpu` without an adapter.
    #[error("--backend gpu: {0}")]
    NoGpu(GpuError),
    /// Encoding an output failed.
    #[error("node `{node}`: {source}")]
    Codec {
        /// The node.
        node: String,
        /// The failure.
        source: CodecError,
    },
}

/// The outputs of a run.
pub struct RunOutput {
    /// One report per node, in run order.
    pub reports: Vec<NodeReport>,
    /// One output per node (by node id).
    pub outputs: Vec<Arc<AnyArtifact>>,
}

impl RunOutput {
    /// Nodes actually computed (not sources, not cache hits).
    pub fn computed_count(&self) -> usize {
        self.reports.iter().filter(|r| r.cache == CacheStatus::Computed).count()
    }
}

/// Runs DAGs; keeps an in-memory cache across runs of the same executor.
pub struct Executor {
    backend: BackendChoice,
    memory: HashMap<Digest, (Arc<AnyArtifact>, Digest)>,
    disk: Option<DiskCache>,
}

impl Executor {
    /// An executor with the given backend choice and no disk cache.
    pub fn new(backend: BackendChoice) -> Self {
        Executor { backend, memory: HashMap::new(), disk: None }
    }

    /// Adds a disk cache.
    pub fn with_disk_cache(mut self, cache: DiskCache) -> Self {
        self.disk = Some(cache);
        self
    }

    /// The backend a node with/without a GPU twin runs on under this executor's choice.
    pub fn resolve_backend(&self, has_gpu: bool) -> Result<Backend, GpuError> {
        Ok(match self.backend {
            BackendChoice::Cpu => Backend::Cpu,
            BackendChoice::Gpu => {
                GpuContext::shared()?;
                if has_gpu { Backend::Gpu } else { Backend::Cpu }
            }
            BackendChoice::Auto => {
                if has_gpu && GpuContext::hardware_available() {
                    Backend::Gpu
                } else {
                    Backend::Cpu
                }
            }
        })
    }

    /// The key of a stage node.
    pub fn node_key(stage: &str, version: u32, params: &Digest, backend: Backend, inputs: &[(&str, Digest)]) -> Digest {
        let mut b = DigestBuilder::new("avis.node-key.v1");
        b.str(stage).u64(version as u64).digest(params).str(backend.as_str());
        for (slot, d) in inputs {
            b.str(slot).digest(d);
        }
        b.finish()
    }

    /// Runs every node of `dag` in order.
    pub fn run(&mut self, dag: &Dag, observer: &mut dyn FnMut(Event<'_>)) -> Result<RunOutput, ExecError> {
        if self.backend == BackendChoice::Gpu {
            GpuContext::shared().map_err(ExecError::NoGpu)?;
        }
        let total = dag.nodes().len();
        let mut outputs: Vec<Arc<AnyArtifact>> = Vec::with_capacity(total);
        let mut digests: Vec<Digest> = Vec::with_capacity(total);
        let mut reports = Vec::with_capacity(total);
        for (id, node) in dag.nodes().iter().enumerate() {
            observer(Event::Started { name: &node.name, index: id, total });
            let start = Instant::now();
            let codec_err = |source| ExecError::Codec { node: node.name.clone(), source };
            let report = match &node.op {
                NodeOp::Source { artifact, .. } => {
                    let digest = codec::digest_of(artifact).map_err(codec_err)?;
                    outputs.push(artifact.clone());
                    digests.push(digest);
                    NodeReport {
                        id,
                        name: node.name.clone(),
                        stage: "source",
                        backend: None,
                        key: digest,
                        digest,
                        wall_s: start.elapsed().as_secs_f64(),
                        cache: CacheStatus::Source,
                        stats: vec![],
                    }
                }
                NodeOp::Stage(stage) => {
                    let backend = self.resolve_backend(stage.has_gpu()).map_err(ExecError::NoGpu)?;
                    let input_digests: Vec<(&str, Digest)> =
                        node.inputs.iter().map(|(s, i)| (*s, digests[*i])).collect();
                    let key =
                        Self::node_key(stage.name(), stage.version(), &stage.params_digest(), backend, &input_digests);
                    let (artifact, digest, cache, stats) = if let Some((a, d)) = self.memory.get(&key) {
                        (a.clone(), *d, CacheStatus::Memory, vec![])
                    } else if let Some((a, d)) = self.disk.as_ref().and_then(|c| c.load(&key)) {
                        (Arc::new(a), d, CacheStatus::Disk, vec![])
                    } else {
                        let values: Vec<Option<&AnyArtifact>> = stage
                            .inputs()
                            .iter()
                            .map(|slot| {
                                node.inputs.iter().find(|(s, _)| *s == slot.name).map(|(_, i)| outputs[*i].as_ref())
                            })
                            .collect();
                        let inputs = Inputs::new(stage.name(), stage.inputs(), values);
                        let ctx = RunContext::default();
                        let out = stage
                            .run(backend, &inputs, &ctx)
                            .map_err(|source| ExecError::Stage { node: node.name.clone(), source })?;
                        let digest = codec::digest_of(&out).map_err(codec_err)?;
                        if let Some(disk) = &self.disk {
                            let prov = Provenance {
                                stage: stage.name().into(),
                                stage_version: stage.version(),
                                params_digest: stage.params_digest(),
                                input_digests: input_digests.iter().map(|(s, d)| (s.to_string(), *d)).collect(),
                            };
                            disk.store(&key, &out, &prov);
                        }
                        (Arc::new(out), digest, CacheStatus::Computed, ctx.stats())
                    };
                    self.memory.insert(key, (artifact.clone(), digest));
                    outputs.push(artifact);
                    digests.push(digest);
                    NodeReport {
                        id,
                        name: node.name.clone(),
                        stage: stage.name(),
                        backend: Some(backend),
                        key,
                        digest,
                        wall_s: start.elapsed().as_secs_f64(),
                        cache,
                        stats,
                    }
                }
            };
            observer(Event::Finished(&report));
            reports.push(report);
        }
        Ok(RunOutput { reports, outputs })
    }
}
