//! The stage contract (ARCHITECTURE §4): a name, a version, typed params, typed
//! input slots and output, `run_cpu` always and `run_gpu` where a GPU twin
//! exists. Like a Falcor pass, a stage declares its inputs and output; the
//! DAG wires them and the executor, the dumps and the inspector need nothing
//! else.

use crate::artifact::{AnyArtifact, Artifact, ArtifactKind};
use crate::digest::Digest;
use crate::gpu::{GpuContext, GpuError};
use serde::{Serialize, de::DeserializeOwned};
use std::fmt::Debug;
use std::sync::{Arc, Mutex};

/// One named input of a stage.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Slot {
    /// Slot name, e.g. `"scene"`.
    pub name: &'static str,
    /// The artifact kind it accepts.
    pub kind: ArtifactKind,
    /// Whether the slot may be left unconnected (e.g. the previous frame's maps).
    pub optional: bool,
}

impl Slot {
    /// A required slot.
    pub const fn required(name: &'static str, kind: ArtifactKind) -> Self {
        Slot { name, kind, optional: false }
    }

    /// An optional slot.
    pub const fn optional(name: &'static str, kind: ArtifactKind) -> Self {
        Slot { name, kind, optional: true }
    }
}

/// Which implementation runs a node.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Backend {
    /// The CPU twin (rayon).
    Cpu,
    /// The GPU twin (wgpu compute).
    Gpu,
}

impl Backend {
    /// `"cpu"` or `"gpu"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Backend::Cpu => "cpu",
            Backend::Gpu => "gpu",
        }
    }
}

/// The user's backend request (`--backend auto|cpu|gpu`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BackendChoice {
    /// GPU where the stage has a twin and a hardware adapter exists, else
    /// CPU (see [`crate::gpu::GpuContext::hardware_available`]).
    #[default]
    Auto,
    /// CPU everywhere.
    Cpu,
    /// GPU for every stage with a twin (CPU for the others); an error without an adapter.
    Gpu,
}

/// Why a stage failed.
#[derive(Debug, thiserror::Error)]
pub enum StageError {
    /// A required input was not connected or has the wrong kind.
    #[error("stage {stage}: input `{slot}`: {message}")]
    Input {
        /// The stage.
        stage: &'static str,
        /// The slot.
        slot: &'static str,
        /// What is wrong.
        message: String,
    },
    /// The params are invalid.
    #[error("stage {stage}: bad params: {message}")]
    Params {
        /// The stage.
        stage: &'static str,
        /// What is wrong.
        message: String,
    },
    /// The run was cancelled while the stage ran (nothing is kept).
    #[error("stage {0}: cancelled")]
    Cancelled(&'static str),
    /// The GPU backend was asked of a stage that has no GPU twin.
    #[error("stage {0} has no GPU implementation")]
    NoGpuTwin(&'static str),
    /// The GPU failed.
    #[error(transparent)]
    Gpu(#[from] GpuError),
    /// The computation itself failed (bad data, degenerate input).
    #[error("stage {stage}: {message}")]
    Failed {
        /// The stage.
        stage: &'static str,
        /// What went wrong.
        message: String,
    },
}

/// The inputs handed to a stage, by slot.
pub struct Inputs<'a> {
    stage: &'static str,
    slots: &'static [Slot],
    values: Vec<Option<&'a AnyArtifact>>,
}

impl<'a> Inputs<'a> {
    /// Binds values to slots (same order; `None` for an unconnected optional slot).
    pub fn new(stage: &'static str, slots: &'static [Slot], values: Vec<Option<&'a AnyArtifact>>) -> Self {
        Inputs { stage, slots, values }
    }

    fn index(&self, name: &'static str) -> Result<usize, StageError> {
        self.slots.iter().position(|s| s.name == name).ok_or(StageError::Input {
            stage: self.stage,
            slot: name,
            message: "no such slot".into(),
        })
    }

    /// The value of an optional slot, `None` when unconnected.
    pub fn optional<T: Artifact>(&self, name: &'static str) -> Result<Option<&'a T>, StageError> {
        let i = self.index(name)?;
        match self.values.get(i).copied().flatten() {
            None => Ok(None),
            Some(any) => T::from_any(any).map(Some).ok_or_else(|| StageError::Input {
                stage: self.stage,
                slot: name,
                message: format!("expected {}, got {}", T::KIND.name(), any.kind().name()),
            }),
        }
    }

    /// The value of a required slot.
    pub fn get<T: Artifact>(&self, name: &'static str) -> Result<&'a T, StageError> {
        self.optional(name)?.ok_or(StageError::Input { stage: self.stage, slot: name, message: "not connected".into() })
    }
}

/// How far a running stage is: units done of a total, set from any thread
/// (a long stage such as the reference reports its pixels), read by a
/// progress display on another.
#[derive(Default, Debug)]
pub struct Progress {
    done: std::sync::atomic::AtomicU64,
    total: std::sync::atomic::AtomicU64,
}

impl Progress {
    /// Sets the total (0: unknown) and restarts the count.
    pub fn start(&self, total: u64) {
        self.done.store(0, std::sync::atomic::Ordering::Relaxed);
        self.total.store(total, std::sync::atomic::Ordering::Relaxed);
    }

    /// Adds `n` units done.
    pub fn add(&self, n: u64) {
        self.done.fetch_add(n, std::sync::atomic::Ordering::Relaxed);
    }

    /// (done, total); total 0 while unknown.
    pub fn get(&self) -> (u64, u64) {
        (self.done.load(std::sync::atomic::Ordering::Relaxed), self.total.load(std::sync::atomic::Ordering::Relaxed))
    }
}

/// Per-run side channel: counters a stage reports (rays cast, points shaded)
/// that end up in the manifest and the benchmark tables, and its progress.
#[derive(Default)]
pub struct RunContext {
    stats: Mutex<Vec<(String, f64)>>,
    progress: std::sync::Arc<Progress>,
    cancel: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

impl RunContext {
    /// A context whose progress a display reads.
    pub fn with_progress(progress: std::sync::Arc<Progress>) -> Self {
        RunContext { stats: Mutex::default(), progress, cancel: None }
    }

    /// The same context, cancelled once `flag` is set (by a newer request
    /// of an interactive view): a stage that checks [`Self::cancelled`]
    /// in its long loops then returns [`StageError::Cancelled`].
    pub fn cancelled_by(mut self, flag: std::sync::Arc<std::sync::atomic::AtomicBool>) -> Self {
        self.cancel = Some(flag);
        self
    }

    /// Whether the run this stage belongs to was cancelled: a long loop
    /// stops and returns [`StageError::Cancelled`] (its output would be
    /// thrown away).
    pub fn cancelled(&self) -> bool {
        self.cancel.as_ref().is_some_and(|f| f.load(std::sync::atomic::Ordering::Relaxed))
    }

    /// The stage's progress counter.
    pub fn progress(&self) -> &Progress {
        &self.progress
    }

    /// Records a named figure (summed if recorded twice).
    pub fn record(&self, name: &str, value: f64) {
        let mut s = self.stats.lock().unwrap_or_else(|p| p.into_inner());
        match s.iter_mut().find(|(n, _)| n == name) {
            Some((_, v)) => *v += value,
            None => s.push((name.to_string(), value)),
        }
    }

    /// The recorded figures, in first-recorded order.
    pub fn stats(&self) -> Vec<(String, f64)> {
        self.stats.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }
}

/// A stage, statically typed. Stages are stateless: everything they depend
/// on is in `Params` and the inputs, which is what makes node keys sound.
pub trait Stage: Send + Sync + 'static {
    /// Parameters (serialised into the manifest; digested into the node key).
    type Params: Serialize + DeserializeOwned + Clone + Debug + Send + Sync + 'static;
    /// The output artifact.
    type Output: Artifact;
    /// Stage name, e.g. `"visibility_maps"`.
    const NAME: &'static str;
    /// Bumped whenever the output for the same inputs can change.
    const VERSION: u32;
    /// Input slots.
    const INPUTS: &'static [Slot];
    /// Whether [`Stage::run_gpu`] is implemented.
    const HAS_GPU: bool = false;

    /// The CPU implementation.
    fn run_cpu(params: &Self::Params, inputs: &Inputs<'_>, ctx: &RunContext) -> Result<Self::Output, StageError>;

    /// The GPU implementation (only called when `HAS_GPU`).
    fn run_gpu(
        _params: &Self::Params,
        _inputs: &Inputs<'_>,
        _gpu: &GpuContext,
        _ctx: &RunContext,
    ) -> Result<Self::Output, StageError> {
        Err(StageError::NoGpuTwin(Self::NAME))
    }
}

/// A stage with its params bound: what a DAG node holds. Object-safe, so
/// the executor handles every stage alike.
pub trait DynStage: Send + Sync {
    /// Stage name.
    fn name(&self) -> &'static str;
    /// Stage version.
    fn version(&self) -> u32;
    /// Input slots.
    fn inputs(&self) -> &'static [Slot];
    /// Output kind.
    fn output_kind(&self) -> ArtifactKind;
    /// Whether a GPU twin exists.
    fn has_gpu(&self) -> bool;
    /// The params as JSON (manifest, replay); an error where they do not
    /// serialise (a manifest with `null` params could not be replayed).
    fn params_json(&self) -> Result<serde_json::Value, StageError>;
    /// Digest of the params' canonical (bincode) encoding; an error where
    /// they do not encode, never the digest of nothing (two stages' keys
    /// would then collide).
    fn params_digest(&self) -> Result<Digest, StageError>;
    /// Runs on the given backend.
    fn run(&self, backend: Backend, inputs: &Inputs<'_>, ctx: &RunContext) -> Result<AnyArtifact, StageError>;
}

/// A stage type with its params.
pub struct Configured<S: Stage> {
    params: S::Params,
}

/// Binds params to a stage, giving a DAG node operation.
pub fn configure<S: Stage>(params: S::Params) -> Arc<dyn DynStage> {
    Arc::new(Configured::<S> { params })
}

impl<S: Stage> DynStage for Configured<S> {
    fn name(&self) -> &'static str {
        S::NAME
    }
    fn version(&self) -> u32 {
        S::VERSION
    }
    fn inputs(&self) -> &'static [Slot] {
        S::INPUTS
    }
    fn output_kind(&self) -> ArtifactKind {
        <S::Output as Artifact>::KIND
    }
    fn has_gpu(&self) -> bool {
        S::HAS_GPU
    }
    fn params_json(&self) -> Result<serde_json::Value, StageError> {
        serde_json::to_value(&self.params).map_err(|e| StageError::Params {
            stage: S::NAME,
            message: format!("the params do not serialise to JSON: {e}"),
        })
    }
    fn params_digest(&self) -> Result<Digest, StageError> {
        let bytes = bincode::serde::encode_to_vec(&self.params, bincode::config::standard())
            .map_err(|e| StageError::Params { stage: S::NAME, message: format!("the params do not encode: {e}") })?;
        Ok(Digest::of(&bytes))
    }
    fn run(&self, backend: Backend, inputs: &Inputs<'_>, ctx: &RunContext) -> Result<AnyArtifact, StageError> {
        let out = match backend {
            Backend::Cpu => S::run_cpu(&self.params, inputs, ctx)?,
            Backend::Gpu => {
                if !S::HAS_GPU {
                    return Err(StageError::NoGpuTwin(S::NAME));
                }
                S::run_gpu(&self.params, inputs, GpuContext::shared()?, ctx)?
            }
        };
        Ok(out.into_any())
    }
}

type Factory = fn(serde_json::Value) -> Result<Arc<dyn DynStage>, String>;

/// Every stage by name, so that replay can rebuild a node from a manifest.
#[derive(Default, Clone)]
pub struct StageRegistry {
    entries: std::collections::BTreeMap<&'static str, Factory>,
}

impl StageRegistry {
    /// Registers a stage type.
    pub fn register<S: Stage>(&mut self) -> &mut Self {
        self.entries.insert(S::NAME, |json| {
            let params: S::Params = serde_json::from_value(json).map_err(|e| format!("params of {}: {e}", S::NAME))?;
            Ok(configure::<S>(params))
        });
        self
    }

    /// Rebuilds a configured stage from its name and JSON params.
    pub fn configure(&self, name: &str, params: serde_json::Value) -> Result<Arc<dyn DynStage>, String> {
        let f = self
            .entries
            .get(name)
            .ok_or_else(|| format!("unknown stage `{name}` (known: {})", self.names().join(", ")))?;
        f(params)
    }

    /// Registered names.
    pub fn names(&self) -> Vec<&'static str> {
        self.entries.keys().copied().collect()
    }
}
