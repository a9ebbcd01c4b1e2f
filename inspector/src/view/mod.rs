//! `avis view`: the interactive renderer. A window onto one scene whose
//! camera the user orbits ([`orbit`]), with time to play or scrub; frames
//! render off the UI thread ([`worker`]) through the planner and the
//! executor, so what a camera move or a time step leaves unchanged is
//! reused from memory by its node key, and a refined frame at rest is the
//! image `avis render` writes for the same scene and camera.

pub mod app;
pub mod orbit;
pub mod worker;

pub use app::ViewApp;

use crate::app::WindowError;
use avis_pipeline::BackendChoice;
use avis_pipeline::scene::Scene;

/// Opens the view on `scene` under `quality`, blocking until the window
/// closes (which cancels any frame still rendering and ends its thread);
/// returns the orbit's `[camera]` as TOML at the close (None: the scene's
/// own camera). wgpu first, glow (OpenGL) when no wgpu adapter can present.
pub fn run(scene: Scene, quality: &str, backend: BackendChoice) -> Result<Option<String>, WindowError> {
    let title = format!("avis view — {}", scene.file);
    let exported = std::sync::Arc::new(std::sync::Mutex::new(None));
    let last = || exported.lock().unwrap_or_else(|p| p.into_inner()).clone();
    let attempt = |renderer: eframe::Renderer, scene: Scene| {
        let slot = exported.clone();
        let options = eframe::NativeOptions {
            renderer,
            viewport: egui::ViewportBuilder::default().with_inner_size([1024.0, 640.0]),
            ..Default::default()
        };
        let quality = quality.to_string();
        eframe::run_native(
            &title,
            options,
            Box::new(move |_cc| Ok(Box::new(ViewApp::new(scene, &quality, backend).export_camera_to(slot)))),
        )
    };
    match attempt(eframe::Renderer::Wgpu, scene.clone()) {
        Ok(()) => Ok(last()),
        Err(e) => {
            eprintln!("warning: the wgpu renderer failed ({e}); trying OpenGL");
            attempt(eframe::Renderer::Glow, scene).map_err(|e| WindowError::NoWindow(e.to_string()))?;
            Ok(last())
        }
    }
}
