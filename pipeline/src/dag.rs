//! The DAG the planner builds and the executor runs.
//!
//! Nodes are added in dependency order (an input must exist before the
//! node that reads it), so the insertion order is a topological order and
//! cycles cannot be built. A stage may appear as several nodes (the
//! visibility maps of level-1 and of level-2 samples, one pose per frame).

use crate::artifact::AnyArtifact;
use crate::stage::DynStage;
use std::sync::Arc;

/// Index of a node in its DAG.
pub type NodeId = usize;

/// What a node does.
#[derive(Clone)]
pub enum NodeOp {
    /// A value loaded from outside the DAG (scene file, environment map).
    Source {
        /// The value.
        artifact: Arc<AnyArtifact>,
        /// Where it came from, for the manifest.
        origin: String,
    },
    /// A configured stage.
    Stage(Arc<dyn DynStage>),
}

/// One node.
#[derive(Clone)]
pub struct Node {
    /// Unique name, also the dump file stem (letters, digits, `.`, `_`, `-`).
    pub name: String,
    /// Its operation.
    pub op: NodeOp,
    /// Connected inputs: (slot name, producing node).
    pub inputs: Vec<(&'static str, NodeId)>,
    /// Frame the node belongs to, if any.
    pub frame: Option<u32>,
}

impl Node {
    /// The stage name, or `"source"`.
    pub fn stage_name(&self) -> &'static str {
        match &self.op {
            NodeOp::Source { .. } => "source",
            NodeOp::Stage(s) => s.name(),
        }
    }
}

/// A mistake in wiring a DAG (a planner bug or a hand-built DAG's error).
#[derive(Debug, thiserror::Error)]
pub enum DagError {
    /// Two nodes share a name.
    #[error("duplicate node name `{0}`")]
    DuplicateName(String),
    /// A name is unusable as a file stem.
    #[error("node name `{0}` must be non-empty and use only letters, digits, '.', '_' and '-'")]
    BadName(String),
    /// An input refers to a node that does not exist (yet).
    #[error("node `{node}`: input `{slot}` refers to node {input}, which does not exist")]
    MissingInput {
        /// The node.
        node: String,
        /// The slot.
        slot: String,
        /// The bad id.
        input: NodeId,
    },
    /// The slot is not one of the stage's.
    #[error("node `{node}`: stage {stage} has no input slot `{slot}`")]
    UnknownSlot {
        /// The node.
        node: String,
        /// The stage.
        stage: String,
        /// The slot.
        slot: String,
    },
    /// The producing node's kind does not match the slot's.
    #[error("node `{node}`: slot `{slot}` takes {expected}, but `{from}` produces {found}")]
    KindMismatch {
        /// The node.
        node: String,
        /// The slot.
        slot: String,
        /// Wanted kind.
        expected: &'static str,
        /// The producing node.
        from: String,
        /// Produced kind.
        found: &'static str,
    },
    /// A required slot is unconnected.
    #[error("node `{node}`: required input `{slot}` is not connected")]
    Unconnected {
        /// The node.
        node: String,
        /// The slot.
        slot: String,
    },
}

/// A DAG of sources and stages.
#[derive(Clone, Default)]
pub struct Dag {
    nodes: Vec<Node>,
}

fn valid_name(name: &str) -> bool {
    !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))
}

impl Dag {
    /// An empty DAG.
    pub fn new() -> Self {
        Dag::default()
    }

    /// The nodes, in topological (insertion) order.
    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }

    /// The node with this name.
    pub fn find(&self, name: &str) -> Option<NodeId> {
        self.nodes.iter().position(|n| n.name == name)
    }

    fn check_name(&self, name: &str) -> Result<(), DagError> {
        if !valid_name(name) {
            return Err(DagError::BadName(name.to_string()));
        }
        if self.find(name).is_some() {
            return Err(DagError::DuplicateName(name.to_string()));
        }
        Ok(())
    }

    /// Adds a source node holding `artifact`.
    pub fn add_source(&mut self, name: &str, artifact: AnyArtifact, origin: &str) -> Result<NodeId, DagError> {
        self.check_name(name)?;
        self.nodes.push(Node {
            name: name.to_string(),
            op: NodeOp::Source { artifact: Arc::new(artifact), origin: origin.to_string() },
            inputs: vec![],
            frame: None,
        });
        Ok(self.nodes.len() - 1)
    }

    /// Adds a stage node, checking slots and kinds.
    pub fn add_stage(
        &mut self,
        name: &str,
        stage: Arc<dyn DynStage>,
        inputs: &[(&str, NodeId)],
        frame: Option<u32>,
    ) -> Result<NodeId, DagError> {
        self.check_name(name)?;
        let mut wired = Vec::with_capacity(inputs.len());
        for &(slot_name, id) in inputs {
            let slot = stage.inputs().iter().find(|s| s.name == slot_name).ok_or_else(|| DagError::UnknownSlot {
                node: name.into(),
                stage: stage.name().into(),
                slot: slot_name.into(),
            })?;
            let from = self.nodes.get(id).ok_or_else(|| DagError::MissingInput {
                node: name.into(),
                slot: slot_name.into(),
                input: id,
            })?;
            let found = self.output_kind(id);
            if found != slot.kind {
                return Err(DagError::KindMismatch {
                    node: name.into(),
                    slot: slot_name.into(),
                    expected: slot.kind.name(),
                    from: from.name.clone(),
                    found: found.name(),
                });
            }
            wired.push((slot.name, id));
        }
        for slot in stage.inputs() {
            if !slot.optional && !wired.iter().any(|(s, _)| *s == slot.name) {
                return Err(DagError::Unconnected { node: name.into(), slot: slot.name.into() });
            }
        }
        // Keep inputs in slot order: the node key digests them in that order.
        wired.sort_by_key(|(s, _)| stage.inputs().iter().position(|x| x.name == *s));
        self.nodes.push(Node { name: name.to_string(), op: NodeOp::Stage(stage), inputs: wired, frame });
        Ok(self.nodes.len() - 1)
    }

    /// The kind node `id` produces.
    pub fn output_kind(&self, id: NodeId) -> crate::ArtifactKind {
        match &self.nodes[id].op {
            NodeOp::Source { artifact, .. } => artifact.kind(),
            NodeOp::Stage(s) => s.output_kind(),
        }
    }

    /// The DAG of `targets` and everything they depend on, in the same order,
    /// with the ids of `targets` in the new DAG.
    pub fn subgraph(&self, targets: &[NodeId]) -> (Dag, Vec<NodeId>) {
        let mut keep = vec![false; self.nodes.len()];
        for &t in targets {
            keep[t] = true;
        }
        for i in (0..self.nodes.len()).rev() {
            if keep[i] {
                for (_, j) in &self.nodes[i].inputs {
                    keep[*j] = true;
                }
            }
        }
        let mut remap = vec![usize::MAX; self.nodes.len()];
        let mut out = Dag::new();
        for (i, n) in self.nodes.iter().enumerate() {
            if keep[i] {
                let mut node = n.clone();
                node.inputs = n.inputs.iter().map(|(s, j)| (*s, remap[*j])).collect();
                remap[i] = out.nodes.len();
                out.nodes.push(node);
            }
        }
        (out, targets.iter().map(|&t| remap[t]).collect())
    }

    /// Every node that depends on `id`, directly or not (not `id` itself).
    pub fn downstream_of(&self, id: NodeId) -> Vec<NodeId> {
        let mut hit = vec![false; self.nodes.len()];
        hit[id] = true;
        for (i, n) in self.nodes.iter().enumerate().skip(id + 1) {
            if n.inputs.iter().any(|(_, j)| hit[*j]) {
                hit[i] = true;
            }
        }
        (id + 1..self.nodes.len()).filter(|&i| hit[i]).collect()
    }

    /// A topological order that finishes `targets` one after another: each
    /// target's not yet scheduled ancestors (in id order), then the target,
    /// then the next; nodes no target needs come last. An animation's
    /// frames then complete in turn, so each can be written and its
    /// artifacts dropped before the next frame's are made.
    pub fn order_for(&self, targets: &[NodeId]) -> Vec<NodeId> {
        let n = self.nodes.len();
        let mut scheduled = vec![false; n];
        let mut order = Vec::with_capacity(n);
        for &t in targets {
            // Ancestors of t not yet scheduled; ids are topological, so
            // increasing id order is a valid order among them.
            let mut need = vec![false; n];
            need[t] = !scheduled[t];
            for i in (0..=t).rev() {
                if need[i] {
                    for (_, j) in &self.nodes[i].inputs {
                        need[*j] |= !scheduled[*j];
                    }
                }
            }
            for i in 0..=t {
                if need[i] {
                    scheduled[i] = true;
                    order.push(i);
                }
            }
        }
        order.extend((0..n).filter(|&i| !scheduled[i]));
        order
    }

    /// How many nodes read each node's output.
    pub fn consumer_counts(&self) -> Vec<usize> {
        let mut count = vec![0; self.nodes.len()];
        for node in &self.nodes {
            for (_, j) in &node.inputs {
                count[*j] += 1;
            }
        }
        count
    }
}
