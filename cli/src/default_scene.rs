//! The built-in default scene, compiled into the binary so that `avis
//! render` works from any directory on a fresh machine.

use avis_pipeline::scene::{EmbeddedResources, Override, Scene, SceneError, load_scene_text};

const TOML: &str = include_str!("../../fixtures/scenes/default.toml");

static FILES: &[(&str, &[u8])] = &[
    ("../env/city.hdr", include_bytes!("../../fixtures/env/city.hdr")),
    ("../meshes/plane.obj", include_bytes!("../../fixtures/meshes/plane.obj")),
    ("../meshes/box.obj", include_bytes!("../../fixtures/meshes/box.obj")),
    ("../meshes/suzanne.obj", include_bytes!("../../fixtures/meshes/suzanne.obj")),
];

/// Loads the built-in scene, with `--set` overrides.
pub fn load(overrides: &[Override]) -> Result<Scene, SceneError> {
    load_scene_text(TOML, "<built-in>/scenes/default.toml", &EmbeddedResources { files: FILES }, overrides)
}
