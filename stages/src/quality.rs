//! Quality presets (ARCHITECTURE §7): the knob table lives in
//! [`avis_pipeline::quality`] (the scene file parses `[quality]` by it);
//! here the scene's overrides are resolved against a preset.

pub use avis_pipeline::quality::{KNOBS, Knob, Quality};
use avis_pipeline::scene::Scene;

/// The preset's knobs.
pub fn preset(name: &str) -> Option<Quality> {
    Quality::preset(name)
}

/// The knobs for `scene` under `preset_name` (the scene's own preset when
/// None): the preset's values, the scene's `[quality]` keys over them,
/// and `[render] aa` over the preset's aa.
pub fn resolve(scene: &Scene, preset_name: Option<&str>) -> Option<Quality> {
    let mut q = Quality::preset(preset_name.unwrap_or(&scene.render.quality))?;
    q.apply(&scene.quality);
    if let Some(aa) = scene.render.aa {
        q.aa = aa;
    }
    Some(q)
}

/// Checks a stage's params that are quality knobs against the knob table's
/// ranges (`(knob name, value)` pairs), so that a stage accepts exactly
/// what the scene file does: the first value out of range is a params
/// error naming the knob, its value and its range.
pub fn check_params(stage: &'static str, knobs: &[(&str, f64)]) -> Result<(), avis_pipeline::StageError> {
    for &(name, v) in knobs {
        avis_pipeline::quality::check_knob(name, v)
            .map_err(|e| avis_pipeline::StageError::Params { stage, message: e.to_string() })?;
    }
    Ok(())
}
