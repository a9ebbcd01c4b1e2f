//! `pose_scene`: the scene's geometry at time t (DESIGN §2 transforms and
//! keyframes). Every frame's visibility is sampled from its own posed scene
//! (run-time visibility, no precomputation); a static scene is posed once.

use avis_pipeline::artifact::{ArtifactKind, PosedScene, SceneAsset};
use avis_pipeline::scene::pose;
use avis_pipeline::{Inputs, RunContext, Slot, Stage, StageError};
use serde::{Deserialize, Serialize};

/// Params: the instant to pose.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseParams {
    /// Time in seconds (frame / fps).
    pub time: f32,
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
        if !params.time.is_finite() {
            return Err(StageError::Params {
                stage: Self::NAME,
                message: format!("time {} is not finite", params.time),
            });
        }
        let asset: &SceneAsset = inputs.get("scene")?;
        let posed = pose::pose(asset, params.time);
        ctx.record("triangles", posed.triangle_count() as f64);
        Ok(posed)
    }
}
