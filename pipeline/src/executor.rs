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
use std::sync::{Arc, Weak};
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
        /// Its progress, where the stage reports one (the reference's pixels).
        progress: &'a Arc<crate::stage::Progress>,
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
    /// The sink of a streamed run refused an output (a frame could not be written).
    #[error("node `{node}`: {source}")]
    Sink {
        /// The node.
        node: String,
        /// Why, in the sink's own error type.
        source: SinkError,
    },
    /// The run was cancelled ([`Executor::cancelled_by`]) before or
    /// while `node` ran; nothing of that node was kept.
    #[error("cancelled at node `{node}`")]
    Cancelled {
        /// The node that did not finish.
        node: String,
    },
    /// Encoding an output failed.
    #[error("node `{node}`: {source}")]
    Codec {
        /// The node.
        node: String,
        /// The failure.
        source: CodecError,
    },
}

/// What a streamed run's sink may fail with: the caller's own error (a
/// file it could not write), carried through [`ExecError::Sink`].
pub type SinkError = Box<dyn std::error::Error + Send + Sync>;

/// Outputs by node id, `None` where dropped.
type HeldOutputs = Vec<Option<Arc<AnyArtifact>>>;

/// What [`Executor::run_streaming`] is asked to do.
pub struct Streaming<'a> {
    /// The nodes to finish one after another (an animation's images).
    pub targets: &'a [NodeId],
    /// Keep every output to the end (a dump needs them all).
    pub keep_all: bool,
    /// Receives each target's output as soon as it is made; an error stops the run.
    pub sink: &'a mut dyn FnMut(NodeId, &AnyArtifact) -> Result<(), SinkError>,
}

/// The result of [`Executor::run_streaming`].
pub struct StreamedRun {
    /// One report per node, by node id.
    pub reports: Vec<NodeReport>,
    /// Outputs still held (all of them with `keep_all`), by node id.
    pub outputs: Vec<Option<Arc<AnyArtifact>>>,
}

impl StreamedRun {
    /// As a [`RunOutput`], when every output was kept.
    pub fn into_run_output(self) -> Option<RunOutput> {
        let outputs = self.outputs.into_iter().collect::<Option<Vec<_>>>()?;
        Some(RunOutput { reports: self.reports, outputs })
    }
}

/// The outputs of a run.
pub struct RunOutput {
    /// One report per node, by node id.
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
    cancel: Option<Arc<std::sync::atomic::AtomicBool>>,
}

impl Executor {
    /// An executor with the given backend choice and no disk cache.
    pub fn new(backend: BackendChoice) -> Self {
        Executor { backend, memory: HashMap::new(), disk: None, cancel: None }
    }

    /// Runs end with [`ExecError::Cancelled`] once `flag` is set: checked
    /// before every node and, through [`RunContext::cancelled`], inside the
    /// long loops of the stages that check it. An interactive view sets it
    /// when a newer request makes the running one pointless.
    pub fn cancelled_by(mut self, flag: Arc<std::sync::atomic::AtomicBool>) -> Self {
        self.cancel = Some(flag);
        self
    }

    /// Keeps in memory only the outputs whose node keys are in `keys` (the
    /// latest run's, say), so that a long-running interactive view holds one
    /// scene's worth of artifacts rather than every camera it ever had.
    pub fn retain_memory(&mut self, keys: &std::collections::HashSet<Digest>) {
        self.memory.retain(|k, _| keys.contains(k));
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

    /// Runs every node of `dag` in order, keeping every output (and, in
    /// this executor's memory, for later runs).
    pub fn run(&mut self, dag: &Dag, observer: &mut dyn FnMut(Event<'_>)) -> Result<RunOutput, ExecError> {
        let order: Vec<NodeId> = (0..dag.nodes().len()).collect();
        let (reports, outputs) = self.run_in(dag, &order, true, true, &mut |_, _| Ok(()), observer)?;
        Ok(RunOutput { reports, outputs: outputs.into_iter().map(|o| o.expect("every output kept")).collect() })
    }

    /// Runs `dag` so that `s.targets` (an animation's frame images) finish
    /// one after another ([`Dag::order_for`]): each target's output goes to
    /// `s.sink` as soon as it is made, and, unless `s.keep_all`, every
    /// output is dropped once the last node that reads it has run (and a
    /// target's once the sink has it), so peak memory does not grow with
    /// the number of frames. Within the run, nodes with equal keys share
    /// one output while it is alive; nothing is kept in the executor.
    pub fn run_streaming(
        &mut self,
        dag: &Dag,
        s: Streaming<'_>,
        observer: &mut dyn FnMut(Event<'_>),
    ) -> Result<StreamedRun, ExecError> {
        let order = dag.order_for(s.targets);
        let mut is_target = vec![false; dag.nodes().len()];
        for &t in s.targets {
            is_target[t] = true;
        }
        let sink = s.sink;
        let mut on_output = |id: NodeId, a: &AnyArtifact| if is_target[id] { sink(id, a) } else { Ok(()) };
        let (reports, outputs) = self.run_in(dag, &order, s.keep_all, false, &mut on_output, observer)?;
        Ok(StreamedRun { reports, outputs })
    }

    fn run_in(
        &mut self,
        dag: &Dag,
        order: &[NodeId],
        keep_all: bool,
        remember: bool,
        on_output: &mut dyn FnMut(NodeId, &AnyArtifact) -> Result<(), SinkError>,
        observer: &mut dyn FnMut(Event<'_>),
    ) -> Result<(Vec<NodeReport>, HeldOutputs), ExecError> {
        if self.backend == BackendChoice::Gpu {
            // A GPU asked for: what its drivers say is for the user to see.
            GpuContext::set_quiet_probe(false);
            GpuContext::shared().map_err(ExecError::NoGpu)?;
        }
        let total = dag.nodes().len();
        let mut outputs: Vec<Option<Arc<AnyArtifact>>> = vec![None; total];
        let mut digests: Vec<Digest> = vec![Digest::default(); total];
        let mut readers_left = dag.consumer_counts();
        let mut alive: HashMap<Digest, (Weak<AnyArtifact>, Digest)> = HashMap::new();
        let mut reports = Vec::with_capacity(total);
        let cancelled = || self.cancel.as_ref().is_some_and(|f| f.load(std::sync::atomic::Ordering::Relaxed));
        for (index, &id) in order.iter().enumerate() {
            let node = &dag.nodes()[id];
            if cancelled() {
                return Err(ExecError::Cancelled { node: node.name.clone() });
            }
            let progress = Arc::new(crate::stage::Progress::default());
            observer(Event::Started { name: &node.name, index, total, progress: &progress });
            let start = Instant::now();
            let codec_err = |source| ExecError::Codec { node: node.name.clone(), source };
            let (report, artifact) = match &node.op {
                NodeOp::Source { artifact, .. } => {
                    let digest = codec::digest_of(artifact).map_err(codec_err)?;
                    let report = NodeReport {
                        id,
                        name: node.name.clone(),
                        stage: "source",
                        backend: None,
                        key: digest,
                        digest,
                        wall_s: start.elapsed().as_secs_f64(),
                        cache: CacheStatus::Source,
                        stats: vec![],
                    };
                    (report, artifact.clone())
                }
                NodeOp::Stage(stage) => {
                    let backend = self.resolve_backend(stage.has_gpu()).map_err(ExecError::NoGpu)?;
                    let input_digests: Vec<(&str, Digest)> =
                        node.inputs.iter().map(|(s, i)| (*s, digests[*i])).collect();
                    let stage_err = |source| match source {
                        StageError::Cancelled(_) => ExecError::Cancelled { node: node.name.clone() },
                        source => ExecError::Stage { node: node.name.clone(), source },
                    };
                    let params_digest = stage.params_digest().map_err(stage_err)?;
                    let key = Self::node_key(stage.name(), stage.version(), &params_digest, backend, &input_digests);
                    let in_run = alive.get(&key).and_then(|(w, d)| w.upgrade().map(|a| (a, *d)));
                    let (artifact, digest, cache, stats) =
                        if let Some((a, d)) = in_run.or_else(|| self.memory.get(&key).cloned()) {
                            (a, d, CacheStatus::Memory, vec![])
                        } else if let Some((a, d)) = self.disk.as_ref().and_then(|c| c.load(&key)) {
                            (Arc::new(a), d, CacheStatus::Disk, vec![])
                        } else {
                            let values: Vec<Option<&AnyArtifact>> = stage
                                .inputs()
                                .iter()
                                .map(|slot| {
                                    node.inputs
                                        .iter()
                                        .find(|(s, _)| *s == slot.name)
                                        .and_then(|(_, i)| outputs[*i].as_deref())
                                })
                                .collect();
                            let inputs = Inputs::new(stage.name(), stage.inputs(), values);
                            let mut ctx = RunContext::with_progress(progress.clone());
                            if let Some(flag) = &self.cancel {
                                ctx = ctx.cancelled_by(flag.clone());
                            }
                            let out = stage.run(backend, &inputs, &ctx).map_err(stage_err)?;
                            let digest = codec::digest_of(&out).map_err(codec_err)?;
                            if let Some(disk) = &self.disk {
                                let prov = Provenance {
                                    stage: stage.name().into(),
                                    stage_version: stage.version(),
                                    params_digest,
                                    input_digests: input_digests.iter().map(|(s, d)| (s.to_string(), *d)).collect(),
                                };
                                disk.store(&key, &out, &prov);
                            }
                            (Arc::new(out), digest, CacheStatus::Computed, ctx.stats())
                        };
                    if remember {
                        self.memory.insert(key, (artifact.clone(), digest));
                    }
                    alive.insert(key, (Arc::downgrade(&artifact), digest));
                    let report = NodeReport {
                        id,
                        name: node.name.clone(),
                        stage: stage.name(),
                        backend: Some(backend),
                        key,
                        digest,
                        wall_s: start.elapsed().as_secs_f64(),
                        cache,
                        stats,
                    };
                    (report, artifact)
                }
            };
            digests[id] = report.digest;
            observer(Event::Finished(&report));
            on_output(id, &artifact).map_err(|source| ExecError::Sink { node: node.name.clone(), source })?;
            reports.push(report);
            outputs[id] = Some(artifact);
            if !keep_all {
                for (_, j) in &node.inputs {
                    readers_left[*j] -= 1;
                    if readers_left[*j] == 0 {
                        outputs[*j] = None;
                    }
                }
                if readers_left[id] == 0 {
                    outputs[id] = None;
                }
            }
        }
        reports.sort_by_key(|r| r.id);
        Ok((reports, outputs))
    }
}
