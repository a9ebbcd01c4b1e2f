//! One viewer per artifact kind (rerun-style): each gets the artifact, the
//! dump it came from (for related artifacts, e.g. the camera that projects
//! samples) and its own persistent state.

pub mod brdf;
pub mod environment;
pub mod image;
pub mod samples;
pub mod shading_visibility;
pub mod ssdf;

use crate::graph::{DumpGraph, OutputError};
use crate::textures::Textures;
use avis_pipeline::AnyArtifact;
use std::sync::Arc;

/// What every viewer may read besides its artifact.
pub struct ViewCtx<'a> {
    /// The dump.
    pub graph: &'a DumpGraph,
    /// The selected node.
    pub node: usize,
    /// Texture cache.
    pub textures: &'a mut Textures,
    /// Decoded artifacts, by node.
    pub artifacts: &'a mut Loaded,
}

/// Decoded artifacts, loaded on first view.
#[derive(Default)]
pub struct Loaded {
    map: std::collections::HashMap<usize, Result<Arc<AnyArtifact>, OutputError>>,
}

impl Loaded {
    /// Node `i`'s artifact, or why it cannot be shown.
    pub fn get(&mut self, graph: &DumpGraph, i: usize) -> Result<Arc<AnyArtifact>, OutputError> {
        self.map.entry(i).or_insert_with(|| graph.output(i).map(Arc::new)).clone()
    }

    /// The last node of `stage` (or named `name`) whose artifact decodes.
    pub fn find(&mut self, graph: &DumpGraph, pred: impl Fn(&str, &str) -> bool) -> Option<(usize, Arc<AnyArtifact>)> {
        let idx: Vec<usize> = (0..graph.nodes.len())
            .rev()
            .filter(|&i| pred(&graph.nodes[i].manifest.stage, &graph.nodes[i].manifest.name))
            .collect();
        idx.into_iter().find_map(|i| self.get(graph, i).ok().map(|a| (i, a)))
    }
}

/// The persistent state of every viewer.
#[derive(Default)]
pub struct ViewerStates {
    /// HDR images.
    pub image: image::ImageState,
    /// Environment maps and lighting lobes.
    pub environment: environment::EnvState,
    /// BRDF tables.
    pub brdf: brdf::BrdfState,
    /// Sample sets.
    pub samples: samples::SamplesState,
    /// Maps and SSDFs.
    pub ssdf: ssdf::SsdfState,
    /// Shading points and cells.
    pub shading: shading_visibility::ShadingState,
}

/// Shows `artifact` with the viewer of its kind.
pub fn show(ui: &mut egui::Ui, artifact: &AnyArtifact, st: &mut ViewerStates, cx: &mut ViewCtx<'_>) {
    match artifact {
        AnyArtifact::Image(img) => image::show(ui, img, &mut st.image, cx),
        AnyArtifact::EnvironmentMap(env) => environment::show_map(ui, env, &mut st.environment, cx),
        AnyArtifact::LightingSg(sg) => environment::show_lobes(ui, sg, &mut st.environment, cx),
        AnyArtifact::BrdfSgTable(t) => brdf::show(ui, t, &mut st.brdf),
        AnyArtifact::SampleSet(s) => samples::show(ui, s, &mut st.samples, cx),
        AnyArtifact::VisibilityMaps(m) => ssdf::show_maps(ui, m, &mut st.ssdf, cx),
        AnyArtifact::Ssdf(s) => ssdf::show_ssdf(ui, s, &mut st.ssdf, cx),
        AnyArtifact::ShadingVisibility(v) => shading_visibility::show(ui, v, &mut st.shading, cx),
        other => summary(ui, other),
    }
}

/// Kinds without a dedicated viewer: their JSON, abridged.
fn summary(ui: &mut egui::Ui, a: &AnyArtifact) {
    let json = a.to_json().to_string();
    let short: String = json.chars().take(4000).collect();
    ui.label(format!("{} ({} bytes of JSON)", a.kind().name(), json.len()));
    egui::ScrollArea::vertical().show(ui, |ui| ui.monospace(short));
}
