//! avis-inspector: an egui window onto every stage's output.
//!
//! [`graph::DumpGraph`] reads a dump directory (`avis render --dump DIR`):
//! the DAG of its manifest, and for every node whether its artifact file
//! decodes, with the decoder's error when it does not — a corrupt or
//! missing file is a state to show, never a crash. [`app::InspectorApp`]
//! draws the graph panel and the selected node's viewer, one module per
//! artifact kind in [`viewers`] (rerun-style). Like the stages, the
//! viewers know artifacts, not stage internals; the stages know nothing
//! of egui.
//!
//! [`view`] is `avis view`, the interactive renderer: one scene, a camera
//! to orbit, time to play, frames rendered off the UI thread with what
//! did not change reused.

pub mod app;
pub mod colour;
pub mod graph;
pub mod textures;
pub mod view;
pub mod viewers;

pub use app::{InspectorApp, run};
