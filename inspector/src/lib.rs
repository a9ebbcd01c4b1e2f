//! avis-inspector: what the inspector window shows, independent of the GUI.
//!
//! [`graph::DumpGraph`] reads a dump directory (`avis render --dump DIR`):
//! the DAG of its manifest, and for every node whether its artifact file
//! decodes, with the decoder's error when it does not — a corrupt or
//! missing file is a state to show, never a crash. The viewers (one per
//! artifact kind, rerun-style) build on it; like the stages, this crate
//! knows artifacts, not stage internals.

pub mod graph;
