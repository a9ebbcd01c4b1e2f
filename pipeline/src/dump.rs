//! `--dump DIR`: every node's output as an artifact file plus `manifest.json`
//! (nodes, edges, backend, wall time, digests), which replay, export and the
//! inspector read.

use crate::codec::{self, CodecError, Provenance};
use crate::dag::{Dag, NodeOp};
use crate::digest::Digest;
use crate::executor::{CacheStatus, RunOutput};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The manifest's format version.
pub const MANIFEST_VERSION: u32 = 1;

/// One node in `manifest.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ManifestNode {
    /// Node name (also the file stem).
    pub name: String,
    /// Stage name, or `"source"`.
    pub stage: String,
    /// Stage version (0 for sources).
    pub stage_version: u32,
    /// Output artifact kind.
    pub kind: String,
    /// Backend used (`"cpu"`/`"gpu"`; absent for sources).
    pub backend: Option<String>,
    /// Frame, if the node belongs to one.
    pub frame: Option<u32>,
    /// Params (JSON), so replay can rebuild the stage.
    pub params: serde_json::Value,
    /// Inputs: slot → producing node name.
    pub inputs: Vec<(String, String)>,
    /// Node key (hex).
    pub key: String,
    /// Output content digest (hex).
    pub digest: String,
    /// Artifact file, relative to the dump directory.
    pub file: String,
    /// Wall time in milliseconds.
    pub wall_ms: f64,
    /// How the output was obtained.
    pub cache: CacheStatus,
    /// Figures the stage recorded.
    pub stats: BTreeMap<String, f64>,
    /// Where a source came from.
    pub origin: Option<String>,
}

/// One edge.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ManifestEdge {
    /// Producing node.
    pub from: String,
    /// Consuming node.
    pub to: String,
    /// Slot of the consumer.
    pub slot: String,
}

/// `manifest.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// [`MANIFEST_VERSION`].
    pub manifest_version: u32,
    /// The avis version that wrote it.
    pub avis_version: String,
    /// What was run (e.g. the scene path).
    pub description: String,
    /// Nodes in run order.
    pub nodes: Vec<ManifestNode>,
    /// Edges.
    pub edges: Vec<ManifestEdge>,
}

/// Why a dump could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum DumpError {
    /// Writing an artifact failed.
    #[error(transparent)]
    Codec(#[from] CodecError),
    /// A node's params do not serialise.
    #[error(transparent)]
    Stage(#[from] crate::stage::StageError),
    /// Manifest I/O.
    #[error("{path}: {message}")]
    Manifest {
        /// The manifest file.
        path: String,
        /// What went wrong.
        message: String,
    },
}

impl Manifest {
    /// The node with this name.
    pub fn node(&self, name: &str) -> Option<&ManifestNode> {
        self.nodes.iter().find(|n| n.name == name)
    }

    /// Reads `DIR/manifest.json`.
    pub fn read(dir: &Path) -> Result<Self, DumpError> {
        let path = dir.join("manifest.json");
        let err = |message: String| DumpError::Manifest { path: path.display().to_string(), message };
        let text = std::fs::read_to_string(&path)
            .map_err(|e| err(format!("{e} (is this an `avis render --dump` directory?)")))?;
        let m: Manifest = serde_json::from_str(&text).map_err(|e| err(format!("not a valid manifest: {e}")))?;
        if m.manifest_version != MANIFEST_VERSION {
            return Err(err(format!(
                "manifest version {} is not supported (expected {MANIFEST_VERSION})",
                m.manifest_version
            )));
        }
        Ok(m)
    }
}

/// Writes every node's output and the manifest into `dir`.
pub fn write_dump(dir: &Path, dag: &Dag, run: &RunOutput, description: &str) -> Result<Manifest, DumpError> {
    let mut nodes = Vec::new();
    let mut edges = Vec::new();
    for (node, report) in dag.nodes().iter().zip(&run.reports) {
        let file = format!("{}.avis", node.name);
        let (stage_version, params, params_digest, origin) = match &node.op {
            NodeOp::Source { origin, .. } => (0, serde_json::Value::Null, Digest::default(), Some(origin.clone())),
            NodeOp::Stage(s) => (s.version(), s.params_json()?, s.params_digest()?, None),
        };
        let inputs: Vec<(String, String)> =
            node.inputs.iter().map(|(slot, id)| (slot.to_string(), dag.nodes()[*id].name.clone())).collect();
        let prov = Provenance {
            stage: node.stage_name().into(),
            stage_version,
            params_digest,
            input_digests: node.inputs.iter().map(|(s, id)| (s.to_string(), run.reports[*id].digest)).collect(),
        };
        codec::write_file(&dir.join(&file), &run.outputs[report.id], &prov)?;
        for (slot, from) in &inputs {
            edges.push(ManifestEdge { from: from.clone(), to: node.name.clone(), slot: slot.clone() });
        }
        nodes.push(ManifestNode {
            name: node.name.clone(),
            stage: node.stage_name().into(),
            stage_version,
            kind: run.outputs[report.id].kind().name().into(),
            backend: report.backend.map(|b| b.as_str().to_string()),
            frame: node.frame,
            params,
            inputs,
            key: report.key.hex(),
            digest: report.digest.hex(),
            file,
            wall_ms: report.wall_s * 1e3,
            cache: report.cache,
            stats: report.stats.iter().cloned().collect(),
            origin,
        });
    }
    let manifest = Manifest {
        manifest_version: MANIFEST_VERSION,
        avis_version: env!("CARGO_PKG_VERSION").into(),
        description: description.into(),
        nodes,
        edges,
    };
    let path = dir.join("manifest.json");
    let text = serde_json::to_string_pretty(&manifest)
        .map_err(|e| DumpError::Manifest { path: path.display().to_string(), message: e.to_string() })?;
    crate::fsutil::write_atomic(&path, text.as_bytes())
        .map_err(|e| DumpError::Manifest { path: path.display().to_string(), message: e.to_string() })?;
    Ok(manifest)
}
