//! The graph panel's model: nodes, edges, and each node's artifact status.

use avis_pipeline::codec;
use avis_pipeline::dump::{DumpError, Manifest, ManifestNode};
use avis_pipeline::{AnyArtifact, ArtifactKind};
use std::path::{Path, PathBuf};

/// Whether a node's artifact can be shown.
#[derive(Clone, Debug, PartialEq)]
pub enum NodeStatus {
    /// The file decodes; its kind and payload size.
    Ok {
        /// Artifact kind.
        kind: ArtifactKind,
        /// Payload bytes.
        payload_bytes: u64,
    },
    /// The manifest names a file that is not there.
    Missing(String),
    /// The file does not decode: the decoder's message.
    Corrupt(String),
}

/// One node as the graph panel lists it.
#[derive(Clone, Debug)]
pub struct GraphNode {
    /// Manifest entry (stage, backend, wall time, cache status, digests).
    pub manifest: ManifestNode,
    /// Artifact status.
    pub status: NodeStatus,
}

/// Why a node's artifact cannot be shown (kept by the viewers' cache, so
/// it is `Clone` and holds the decoder's message rather than its error).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum OutputError {
    /// No node of that index.
    #[error("no node {0}")]
    NoNode(usize),
    /// The file is missing or does not decode: why.
    #[error("{0}")]
    Unreadable(String),
}

/// A dump directory opened for inspection.
pub struct DumpGraph {
    /// The directory.
    pub dir: PathBuf,
    /// Nodes in run order.
    pub nodes: Vec<GraphNode>,
    /// Edges (from, to, slot), by node index.
    pub edges: Vec<(usize, usize, String)>,
}

impl DumpGraph {
    /// Opens `dir`: reads the manifest and checks every node's file header
    /// and digest. Fails only when the manifest itself is unreadable.
    pub fn open(dir: &Path) -> Result<Self, DumpError> {
        let manifest = Manifest::read(dir)?;
        let nodes: Vec<GraphNode> = manifest
            .nodes
            .iter()
            .map(|n| {
                let path = dir.join(&n.file);
                let status = if !path.exists() {
                    NodeStatus::Missing(format!("{} is missing", path.display()))
                } else {
                    match codec::read_file(&path) {
                        Ok((a, h)) => NodeStatus::Ok { kind: a.kind(), payload_bytes: h.payload_len },
                        Err(e) => NodeStatus::Corrupt(e.to_string()),
                    }
                };
                GraphNode { manifest: n.clone(), status }
            })
            .collect();
        let index = |name: &str| manifest.nodes.iter().position(|n| n.name == name);
        let edges =
            manifest.edges.iter().filter_map(|e| Some((index(&e.from)?, index(&e.to)?, e.slot.clone()))).collect();
        Ok(DumpGraph { dir: dir.to_path_buf(), nodes, edges })
    }

    /// Decodes node `i`'s artifact (for a viewer), or the reason it cannot be shown.
    pub fn output(&self, i: usize) -> Result<AnyArtifact, OutputError> {
        let n = self.nodes.get(i).ok_or(OutputError::NoNode(i))?;
        match &n.status {
            NodeStatus::Ok { .. } => codec::read_file(&self.dir.join(&n.manifest.file))
                .map(|(a, _)| a)
                .map_err(|e| OutputError::Unreadable(e.to_string())),
            NodeStatus::Missing(m) | NodeStatus::Corrupt(m) => Err(OutputError::Unreadable(m.clone())),
        }
    }

    /// Indices of the nodes feeding node `i`.
    pub fn inputs_of(&self, i: usize) -> Vec<usize> {
        self.edges.iter().filter(|e| e.1 == i).map(|e| e.0).collect()
    }

    /// The frame node `i` belongs to: its manifest's, else (a source, such
    /// as a moving camera's `camera.f0003`) the frame its name ends in;
    /// None for what every frame shares.
    pub fn frame_of(&self, i: usize) -> Option<u32> {
        let m = &self.nodes.get(i)?.manifest;
        m.frame.or_else(|| m.name.rsplit_once(".f").and_then(|(_, f)| f.parse().ok()))
    }

    /// The frames the dump's images show, in order (empty when its one
    /// image belongs to no frame: a still scene's, or none).
    pub fn frames(&self) -> Vec<u32> {
        let mut f: Vec<u32> = (0..self.nodes.len())
            .filter(|&i| self.nodes[i].manifest.stage == "shading")
            .filter_map(|i| self.frame_of(i))
            .collect();
        f.sort_unstable();
        f.dedup();
        f
    }

    /// The camera frame `frame` is seen through: its own source when the
    /// camera moves, else the shared one (None: the shared one, or the
    /// first frame's).
    pub fn camera_of(&self, frame: Option<u32>) -> Option<usize> {
        let named = |name: &str| self.nodes.iter().position(|n| n.manifest.name == name);
        let own = match frame {
            Some(f) => named(&format!("camera.f{f:04}")),
            None => self.nodes.iter().position(|n| n.manifest.name.starts_with("camera.f")),
        };
        named("camera").filter(|_| own.is_none()).or(own)
    }

    /// Frame `frame`'s image, the shading node of that frame (None: the
    /// last shading node, a still scene's one image).
    pub fn image_of(&self, frame: Option<u32>) -> Option<usize> {
        let shading = |i: &usize| self.nodes[*i].manifest.stage == "shading";
        match frame {
            Some(f) => (0..self.nodes.len()).filter(shading).find(|&i| self.frame_of(i) == Some(f)),
            None => (0..self.nodes.len()).rev().find(shading),
        }
    }
}
