//! `reference`: Monte Carlo direct lighting, the ground truth the pipeline
//! is measured against (ARCHITECTURE §3 "Reference").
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
//! Three independent switches replace one exact term by the pipeline's
//! approximation, so that each stage's error can be measured alone:
//! `lighting = sg` reads radiance from the fitted lobes (rotated and scaled
//! like the map), `brdf = sg` uses the SVBRDF table's lobes for the
//! specular f·cos, `visibility = ssdf` tests D ≥ 0 of the point's
//! interpolated SSDF instead of tracing a shadow ray. Under `lighting = sg`
//! the light samples come from the lobes ([`sg_sampling`]), not the map:
//! the sampler changes only the noise, not the expectation, and the map's
//! density left the switched image noisier than the exact one.

pub mod env_sampling;
mod integrator;
pub mod sg_sampling;

pub use integrator::render;

use avis_pipeline::artifact::{ArtifactKind, Camera, EnvironmentMap, Image, PosedScene};
use avis_pipeline::{Inputs, RunContext, Slot, Stage, StageError};
use serde::{Deserialize, Serialize};

/// Which lighting the reference integrates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum LightingMode {
    /// The environment map itself.
    #[default]
    Exact,
    /// The `LightingSg` lobes.
    Sg,
}

/// Which BRDF the reference integrates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum BrdfMode {
    /// ARCHITECTURE §2's BRDF.
    #[default]
    Exact,
    /// Lambert plus the `BrdfSgTable` lobes.
    Sg,
}

/// Which visibility the reference uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum VisibilityMode {
    /// Shadow rays.
    #[default]
    Exact,
    /// The sign of the interpolated SSDF.
    Ssdf,
    /// None: every direction above the horizon is lit (V = 1). Against the
    /// pipeline of the same scene with `[render] shadows = false` this
    /// measures what the shading itself and its pixel sampling err, with
    /// visibility out of the comparison.
    None,
}

/// Params of the reference.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReferenceParams {
    /// Paths per pixel.
    pub spp: u32,
    /// Seed.
    pub seed: u64,
    /// Lighting switch.
    #[serde(default)]
    pub lighting: LightingMode,
    /// BRDF switch.
    #[serde(default)]
    pub brdf: BrdfMode,
    /// Visibility switch.
    #[serde(default)]
    pub visibility: VisibilityMode,
    /// β for the SSDF blend (degrees), with `visibility = ssdf`.
    #[serde(default = "default_beta")]
    pub normal_tolerance_deg: f32,
    /// Primary rays through the n × n stratum centres the pipeline shades
    /// (`interpolation::points::sub_sample_direction`, path s at centre
    /// s mod n²) instead of jittered over the pixel; None: the pixel's
    /// integral. Left out of the key when None, so that the references
    /// before it keep theirs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub primary_aa: Option<u32>,
}

fn default_beta() -> f32 {
    25.0
}

impl ReferenceParams {
    /// The exact reference.
    pub fn exact(spp: u32, seed: u64) -> Self {
        ReferenceParams {
            spp,
            seed,
            lighting: LightingMode::Exact,
            brdf: BrdfMode::Exact,
            visibility: VisibilityMode::Exact,
            normal_tolerance_deg: 25.0,
            primary_aa: None,
        }
    }
}

/// The approximations a switched reference reads.
#[derive(Default, Clone, Copy)]
pub struct Approximations<'a> {
    /// For `lighting = sg`.
    pub lighting: Option<&'a avis_pipeline::artifact::LightingSg>,
    /// For `brdf = sg`.
    pub brdf: Option<&'a avis_pipeline::artifact::BrdfSgTable>,
    /// For `visibility = ssdf`: the samples and their SSDF.
    pub visibility: Option<(&'a avis_pipeline::artifact::SampleSet, &'a avis_pipeline::artifact::Ssdf)>,
}

/// The stage.
pub struct Reference;

impl Stage for Reference {
    type Params = ReferenceParams;
    type Output = Image;
    const NAME: &'static str = "reference";
    // 2: `visibility = ssdf` blends only samples that see the point (interpolation v4).
    // 3: the environment sampler's floor is 1 % of the mean, not 1e-4 of the peak.
    // 4: hits whose interpolated normal faces away from the viewer shade with the geometric one.
    // 5: `lighting = sg` samples the lobes; `visibility = ssdf` blends with linear precision (interpolation v8).
    // 6: `brdf = sg` through the lookup that leaves a massless lobe out of its slot's shape (shading v16).
    // 7: `brdf = sg` past θo = 87° at the exact energy (shading v17).
    const VERSION: u32 = 7;
    const INPUTS: &'static [Slot] = &[
        Slot::required("scene", ArtifactKind::PosedScene),
        Slot::required("camera", ArtifactKind::Camera),
        Slot::required("environment", ArtifactKind::EnvironmentMap),
        Slot::optional("lighting", ArtifactKind::LightingSg),
        Slot::optional("brdf", ArtifactKind::BrdfSgTable),
        Slot::optional("samples", ArtifactKind::SampleSet),
        Slot::optional("ssdf", ArtifactKind::Ssdf),
    ];

    fn run_cpu(p: &ReferenceParams, inputs: &Inputs<'_>, ctx: &RunContext) -> Result<Image, StageError> {
        if p.spp == 0 {
            return Err(StageError::Params { stage: Self::NAME, message: "spp must be at least 1".into() });
        }
        let scene: &PosedScene = inputs.get("scene")?;
        let camera: &Camera = inputs.get("camera")?;
        let env: &EnvironmentMap = inputs.get("environment")?;
        let need = |name: &'static str, what: &str| StageError::Input {
            stage: Self::NAME,
            slot: name,
            message: format!("{what} needs this input"),
        };
        let approx = Approximations {
            lighting: match p.lighting {
                LightingMode::Sg => {
                    Some(inputs.optional("lighting")?.ok_or_else(|| need("lighting", "lighting = sg"))?)
                }
                LightingMode::Exact => None,
            },
            brdf: match p.brdf {
                BrdfMode::Sg => Some(inputs.optional("brdf")?.ok_or_else(|| need("brdf", "brdf = sg"))?),
                BrdfMode::Exact => None,
            },
            visibility: match p.visibility {
                VisibilityMode::Ssdf => Some((
                    inputs.optional("samples")?.ok_or_else(|| need("samples", "visibility = ssdf"))?,
                    inputs.optional("ssdf")?.ok_or_else(|| need("ssdf", "visibility = ssdf"))?,
                )),
                VisibilityMode::Exact | VisibilityMode::None => None,
            },
        };
        let img = integrator::render_reporting(scene, camera, env, p, approx, ctx.progress());
        ctx.record("paths", (camera.width as u64 * camera.height as u64 * p.spp as u64) as f64);
        Ok(img)
    }
}
