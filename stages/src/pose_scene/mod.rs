//! `pose_scene`: the scene's geometry at time t (ARCHITECTURE §2 transforms and
//! keyframes). Every frame's visibility is sampled from its own posed scene
//! (run-time visibility, no precomputation); a static scene is posed once.
//! A rotating environment map is posed too: the frame's `rotate_y_deg`
//! lands in the posed scene's environment transform, which turns the
//! lighting lobes at shading (the fit itself is done once, in map space).

use avis_pipeline::artifact::{ArtifactKind, PosedScene, SceneAsset};
use avis_pipeline::scene::pose;
use avis_pipeline::{Inputs, RunContext, Slot, Stage, StageError};
use serde::{Deserialize, Serialize};

/// Params: the instant to pose.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseParams {
    /// Time in seconds (frame / fps).
    pub time: f32,
    /// The environment map's rotation at `time`, where the map rotates
    /// (absent from the serialized params otherwise, so a static scene's
    /// cache keys are what they were).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotate_y_deg: Option<f32>,
}

/// The stage.
pub struct PoseScene;

impl Stage for PoseScene {
    type Params = PoseParams;
    type Output = PosedScene;
    const NAME: &'static str = "pose_scene";
    const VERSION: u32 = 1;
    const INPUTS: &'static [Slot] = &[Slot::required("scene", ArtifactKind::SceneAsset)];

    fn run_cpu(params: &PoseParams, inputs: &Inputs<'_>, ctx: &RunContext) -> Result<PosedScene, StageError> {
        if !params.time.is_finite() || params.rotate_y_deg.is_some_and(|r| !r.is_finite()) {
            return Err(StageError::Params {
                stage: Self::NAME,
                message: format!("time {} and rotate_y_deg {:?} must be finite", params.time, params.rotate_y_deg),
            });
        }
        let asset: &SceneAsset = inputs.get("scene")?;
        let mut posed = pose::pose(asset, params.time);
        if let Some(r) = params.rotate_y_deg {
            posed.environment.rotate_y_deg = r;
        }
        ctx.record("triangles", posed.triangle_count() as f64);
        Ok(posed)
    }
}
