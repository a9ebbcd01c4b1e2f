//! `reference`: Monte Carlo direct lighting, the ground truth the pipeline
//! is measured against (DESIGN §3 "Reference").
//!
//! Exact BRDF ([`crate::brdf`]), the exact environment map with the same
//! bilinear lookup as everything else, exact ray-traced visibility. Each
//! path is one primary ray through a jittered position of the pixel (the
//! positions stratified over a √N × √N grid, so the pixel's box filter is
//! resolved, not just aa² points of it) and two light estimates combined by
//! the power heuristic: one direction from the environment's importance
//! sampler ([`env_sampling`]) and one from the BRDF (GGX visible normals,
//! Heitz 2018, or cosine for the diffuse part, chosen by the ratio of
//! max ρs to max ρd, as Mitsuba's blend does). Random numbers are a hash of
//! (seed, pixel, sample, dimension), so the image does not depend on the
//! thread count.
//!
//! Switches for SG lighting, SG BRDF and SSDF visibility (to measure each
//! stage's error alone) come with the shading stage.

pub mod env_sampling;
mod integrator;

pub use integrator::render;

use avis_pipeline::artifact::{ArtifactKind, Camera, EnvironmentMap, Image, PosedScene};
use avis_pipeline::{Inputs, RunContext, Slot, Stage, StageError};
use serde::{Deserialize, Serialize};

/// Params of the reference.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReferenceParams {
    /// Paths per pixel.
    pub spp: u32,
    /// Seed.
    pub seed: u64,
}

/// The stage.
pub struct Reference;

impl Stage for Reference {
    type Params = ReferenceParams;
    type Output = Image;
    const NAME: &'static str = "reference";
    const VERSION: u32 = 1;
    const INPUTS: &'static [Slot] = &[
        Slot::required("scene", ArtifactKind::PosedScene),
        Slot::required("camera", ArtifactKind::Camera),
        Slot::required("environment", ArtifactKind::EnvironmentMap),
    ];

    fn run_cpu(p: &ReferenceParams, inputs: &Inputs<'_>, ctx: &RunContext) -> Result<Image, StageError> {
        if p.spp == 0 {
            return Err(StageError::Params { stage: Self::NAME, message: "spp must be at least 1".into() });
        }
        let scene: &PosedScene = inputs.get("scene")?;
        let camera: &Camera = inputs.get("camera")?;
        let env: &EnvironmentMap = inputs.get("environment")?;
        let img = render(scene, camera, env, p);
        ctx.record("paths", (camera.width as u64 * camera.height as u64 * p.spp as u64) as f64);
        Ok(img)
    }
}
