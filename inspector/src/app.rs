//! The inspector window: the graph panel on the left (every node of the
//! dump with its stage, backend, wall time, cache status and digest; click
//! one to view it), the selected node's viewer in the centre, or an error
//! panel when its file is missing or corrupt.

use crate::graph::{DumpGraph, NodeStatus};
use crate::textures::Textures;
use crate::viewers::{self, Loaded, ViewCtx, ViewerStates};

/// The application state.
pub struct InspectorApp {
    /// The dump being inspected.
    pub graph: DumpGraph,
    /// The selected node.
    pub selected: Option<usize>,
    /// Every viewer's state.
    pub states: ViewerStates,
    loaded: Loaded,
    textures: Textures,
}

impl InspectorApp {
    /// An inspector on `graph`, with the final image (the last `shading`
    /// node) selected when there is one.
    pub fn new(graph: DumpGraph) -> Self {
        let selected = graph.nodes.iter().rposition(|n| n.manifest.stage == "shading");
        InspectorApp {
            graph,
            selected,
            states: ViewerStates::default(),
            loaded: Loaded::default(),
            textures: Textures::default(),
        }
    }

    /// Selects the node called `name` (false when there is none).
    pub fn select(&mut self, name: &str) -> bool {
        self.selected = self.graph.nodes.iter().position(|n| n.manifest.name == name);
        self.selected.is_some()
    }

    /// Draws the whole window into `ui`.
    pub fn show(&mut self, ui: &mut egui::Ui) {
        install_fonts(ui.ctx());
        egui::Panel::left("graph").resizable(true).default_size(300.0).show(ui, |ui| self.graph_panel(ui));
        egui::CentralPanel::default().show(ui, |ui| self.central(ui));
    }

    fn graph_panel(&mut self, ui: &mut egui::Ui) {
        // The directory's own name (the full path, machine-specific, on hover).
        let name = self.graph.dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        ui.heading(format!("dump {name}")).on_hover_text(self.graph.dir.display().to_string());
        ui.separator();
        egui::ScrollArea::vertical().show(ui, |ui| {
            for (i, n) in self.graph.nodes.iter().enumerate() {
                let m = &n.manifest;
                let (mark, colour) = match &n.status {
                    NodeStatus::Ok { .. } => ("●", egui::Color32::from_rgb(90, 200, 120)),
                    NodeStatus::Missing(_) => ("○ missing", egui::Color32::from_rgb(230, 170, 60)),
                    NodeStatus::Corrupt(_) => ("✖ corrupt", egui::Color32::from_rgb(240, 80, 80)),
                };
                ui.horizontal(|ui| {
                    ui.colored_label(colour, mark);
                    if ui.selectable_label(self.selected == Some(i), &m.name).clicked() {
                        self.selected = Some(i);
                    }
                });
                ui.small(format!(
                    "{} · {} · {:.1} ms · {:?} · {}",
                    m.stage,
                    m.backend.as_deref().unwrap_or("-"),
                    m.wall_ms,
                    m.cache,
                    &m.digest[..12.min(m.digest.len())]
                ));
                let inputs: Vec<&str> =
                    self.graph.inputs_of(i).iter().map(|&j| self.graph.nodes[j].manifest.name.as_str()).collect();
                if !inputs.is_empty() {
                    ui.small(format!("← {}", inputs.join(", ")));
                }
            }
        });
    }

    fn central(&mut self, ui: &mut egui::Ui) {
        let Some(i) = self.selected else {
            ui.label("select a node on the left");
            return;
        };
        let n = &self.graph.nodes[i];
        ui.heading(format!("{} ({}, {})", n.manifest.name, n.manifest.stage, n.manifest.kind));
        if !n.manifest.stats.is_empty() {
            let s: Vec<String> = n.manifest.stats.iter().map(|(k, v)| format!("{k} {v}")).collect();
            ui.small(s.join(" · "));
        }
        ui.separator();
        match self.loaded.get(&self.graph, i) {
            Ok(a) => {
                if let Some(p) = self.states.samples.picked {
                    self.states.ssdf.sample = p;
                }
                let mut cx =
                    ViewCtx { graph: &self.graph, node: i, textures: &mut self.textures, artifacts: &mut self.loaded };
                viewers::show(ui, &a, &mut self.states, &mut cx);
            }
            Err(e) => {
                egui::Frame::new().fill(egui::Color32::from_rgb(70, 20, 20)).inner_margin(8.0).show(ui, |ui| {
                    ui.colored_label(egui::Color32::from_rgb(255, 160, 160), "cannot show this node's artifact");
                    ui.label(e.to_string());
                });
            }
        }
    }
}

/// DejaVu Sans (`fixtures/fonts`) as the fallback of every family: egui's
/// own fonts lack the symbols the views use (●, ✖, ←, ≥ …).
pub(crate) fn install_fonts(ctx: &egui::Context) {
    static DEJAVU: &[u8] = include_bytes!("../../fixtures/fonts/DejaVuSans.ttf");
    ctx.add_font(egui::epaint::text::FontInsert::new(
        "DejaVuSans",
        egui::FontData::from_static(DEJAVU),
        [egui::FontFamily::Proportional, egui::FontFamily::Monospace]
            .into_iter()
            .map(|family| egui::epaint::text::InsertFontFamily {
                family,
                priority: egui::epaint::text::FontPriority::Lowest,
            })
            .collect(),
    ));
}

impl eframe::App for InspectorApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.show(ui);
    }
}

/// Why the inspector's window did not run.
#[derive(Debug, thiserror::Error)]
pub enum WindowError {
    /// Neither wgpu nor OpenGL could open a window (no display, no driver).
    #[error("no window could be opened: {0}")]
    NoWindow(String),
    /// The dump could not be opened again for the OpenGL attempt.
    #[error(transparent)]
    Dump(#[from] avis_pipeline::dump::DumpError),
}

/// Opens a window on `graph` with node `node` selected (default: the final
/// image), blocking until it is closed. wgpu first, glow (OpenGL) when no
/// wgpu adapter can present.
pub fn run(graph: DumpGraph, node: Option<&str>) -> Result<(), WindowError> {
    let title = format!("avis inspect — {}", graph.dir.display());
    let attempt = |renderer: eframe::Renderer, graph: DumpGraph| {
        let options = eframe::NativeOptions {
            renderer,
            viewport: egui::ViewportBuilder::default().with_inner_size([1280.0, 800.0]),
            ..Default::default()
        };
        let node = node.map(str::to_string);
        eframe::run_native(
            &title,
            options,
            Box::new(move |_cc| {
                let mut app = InspectorApp::new(graph);
                if let Some(n) = &node {
                    app.select(n);
                }
                Ok(Box::new(app))
            }),
        )
    };
    let dir = graph.dir.clone();
    match attempt(eframe::Renderer::Wgpu, graph) {
        Ok(()) => Ok(()),
        Err(e) => {
            eprintln!("warning: the wgpu renderer failed ({e}); trying OpenGL");
            let g = DumpGraph::open(&dir)?;
            attempt(eframe::Renderer::Glow, g).map_err(|e| WindowError::NoWindow(e.to_string()))
        }
    }
}
