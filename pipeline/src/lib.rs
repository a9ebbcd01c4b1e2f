//! avis-pipeline: the stage contract, the DAG and its executor, every
//! artifact type and the one codec that stores them, the disk cache, dumps
//! and replay, the scene model and its loaders, and the shared GPU context.
//!
//! Stages live in `avis-stages`; this crate knows them only through the
//! [`Stage`] trait and the [`StageRegistry`].

pub mod artifact;
pub mod cache;
pub mod codec;
pub mod compare;
pub mod dag;
pub mod digest;
pub mod dump;
pub mod executor;
pub mod export;
pub mod file_error;
pub mod fsutil;
pub mod gpu;
pub mod image_io;
pub mod image_out;
pub mod metrics;
pub mod mitsuba;
pub mod parity;
pub mod quality;
pub mod replay;
pub mod scene;
pub mod stage;

pub use artifact::{AnyArtifact, Artifact, ArtifactKind};
pub use dag::{Dag, NodeId};
pub use digest::Digest;
pub use executor::{CacheStatus, Executor, SinkError, Streaming};
pub use stage::{Backend, BackendChoice, Inputs, RunContext, Slot, Stage, StageError, StageRegistry};
