//! `shading` (stage 7): the HDR image, from the lighting lobes, the BRDF
//! lobes and each shading point's cells (ARCHITECTURE §3 note 7).
//!
//! For a point with normal n, view ωo, diffuse ρd and specular lobes
//! B_m (the SVBRDF table's fit of f·cos, so they carry the cosine):
//!
//! ```text
//! L(ωo) = Σ_l ρd/π ∫_V G_l (n·ω) dω  +  Σ_l Σ_m ∫_V G_l B_m dω
//! ```
//!
//! over the visible part V of the hemisphere. Each term is integrated over
//! the whole hemisphere once ([`lobes`]: tables with a closed-form fast
//! path), then what the point's occluded and cut cells block is subtracted
//! ([`cells`]): by quadrature for wide lobes, by the distance from the axis
//! to the nearest cell edge for sharp ones. Lobe pairs whose product is negligible are culled
//! ([`cpu::CULL_LOG_SCALE`]). Pixels box-filter their shading points
//! (one per pixel where the aa² primary hits share a surface); the
//! sub-samples that miss every object see the environment map itself,
//! with the same bilinear lookup as the reference.
//!
//! Without a `visibility` input (a scene with `shadows = false` or nothing
//! that casts a shadow) the stage makes its own shading points and V is
//! the whole hemisphere.

pub mod cells;
pub mod cpu;
pub mod gpu;
pub mod lobes;
pub mod quadrature;
pub mod ratio;

use avis_pipeline::artifact::{ArtifactKind, Image};
use avis_pipeline::gpu::GpuContext;
use avis_pipeline::{Inputs, RunContext, Slot, Stage, StageError};
use serde::{Deserialize, Serialize};

/// Params of the shading.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShadingParams {
    /// aa × aa primary rays per pixel (must match the interpolation's).
    pub aa: u32,
    /// λₛ: lobes at most this sharp are integrated over the cells by
    /// quadrature, sharper ones (and products with them) read the edges near
    /// their axis.
    pub lambda_split: f32,
    /// Gauss–Legendre nodes per axis of a base cell (1 to 8); a cell split d
    /// times takes d fewer, at least one ([`cells::nodes_for`]).
    pub quadrature: u32,
    /// The interpolation's `refine_spread_deg`, for the shading points the
    /// stage makes itself when it has no `visibility` input.
    pub refine_spread_deg: f32,
    /// ε of [`cpu::SharpBudget`]: a point's sharp terms each at most ε T / N
    /// of its unshadowed radiance T (N sharp terms) skip the edge search
    /// and take V = ½, an error of at most ε T / 2 at the point. 0 looks
    /// every one up (and is what a manifest written before the knob means).
    #[serde(default)]
    pub lookup_tolerance: f32,
    /// The interpolation's `highlight_contrast`, for the stage's own shading
    /// points (see [`crate::primary::Sampling::highlight_contrast`]).
    #[serde(default)]
    pub highlight_contrast: f32,
    /// The interpolation's `share_contrast`, for the stage's own shading
    /// points (see [`crate::primary::Sampling::share_contrast`]).
    #[serde(default)]
    pub share_contrast: f32,
    /// Whether the unshadowed light comes from the map where the lighting
    /// carries its residual ([`ratio`]); false (what a manifest written
    /// before the knob means): from the lobes alone.
    #[serde(default)]
    pub residual: bool,
}

impl ShadingParams {
    /// The knobs' params (the SG lighting's residual on).
    pub fn from_quality(q: &avis_pipeline::quality::Quality) -> Self {
        ShadingParams {
            aa: q.aa,
            lambda_split: q.lambda_split,
            quadrature: q.cell_quadrature,
            refine_spread_deg: q.refine_spread_deg,
            lookup_tolerance: q.lookup_tolerance,
            highlight_contrast: q.highlight_contrast,
            share_contrast: q.share_contrast,
            residual: true,
        }
    }

    /// How the stage's own shading points sample the pixels.
    pub fn sampling(&self) -> crate::primary::Sampling {
        crate::primary::Sampling {
            aa: self.aa,
            refine_spread_deg: self.refine_spread_deg,
            highlight_contrast: self.highlight_contrast,
            share_contrast: self.share_contrast,
        }
    }
}

impl Default for ShadingParams {
    fn default() -> Self {
        ShadingParams {
            aa: 2,
            lambda_split: 16.0,
            quadrature: 3,
            refine_spread_deg: 180.0,
            lookup_tolerance: 0.0,
            highlight_contrast: 0.0,
            share_contrast: 0.0,
            residual: true,
        }
    }
}

/// What a frame's shading did (recorded as node stats).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ShadingStats {
    /// Shading points shaded.
    pub shading_points: u64,
    /// Lighting × BRDF lobe pairs integrated.
    pub lobe_pairs: u64,
    /// Pairs culled as negligible.
    pub culled_pairs: u64,
    /// Sharp lobes shadowed by the cell edges near their axis.
    pub sharp_lookups: u64,
    /// Sharp lobes too small to look up ([`cpu::SharpBudget`]).
    pub skipped_lookups: u64,
    /// Quadrature nodes evaluated for wide lobes over occluded cells.
    pub quadrature_nodes: u64,
}

/// The stage.
pub struct Shading;

impl Stage for Shading {
    type Params = ShadingParams;
    type Output = Image;
    const NAME: &'static str = "shading";
    // 4: a sharp lobe's edge distance also from the cut cells near its axis.
    // 5: the diffuse H₁ of each light from its λ row (`sg::hemisphere::LambdaRow`).
    // 6: refined pixels: the environment on each pixel's own sub-sample grid.
    // 7: one quadrature node fewer per axis per cell split.
    // 8: its own points (no `visibility` input) keep a flat triangle's normal bits.
    // 9: hemisphere tables read at the query's stretch; the wide-light map Catmull–Rom at N = 52.
    // 10: the wide-light map's lookup in f32, as its texels.
    // 11: its own points refine a pixel whose centres all miss beside a hit (and the highlight rule).
    // 12: its own points take the share rule; the hemisphere tables' stretch k from their rows'.
    // 13: the quadrature nodes' sines and cosines by `trig::sin_cos` (within 3e-14 of libm's).
    // 14: per-term sums and the ratio estimator (`ratio`).
    // 15: its own points refine a pixel whose corners see another object.
    // 16: the BRDF lookup leaves a massless lobe out of its slot's shape.
    // 17: past θo = 87° the lookup scales the last entry's lobes to the exact energy.
    // 18: glossy lobes widened by the point's footprint; its own points refine texture edges.
    // 19: its own points: a pixel whose centres all miss but a corner ray hits is traced at MAX_REFINED_AA².
    // 20: the BRDF lookup blends each slot's mass over the hemisphere linearly.
    // 21: between entries the lookup keeps the exact energy (its finer energy grid).
    const VERSION: u32 = 21;
    const INPUTS: &'static [Slot] = &[
        Slot::required("scene", ArtifactKind::PosedScene),
        Slot::required("camera", ArtifactKind::Camera),
        Slot::required("environment", ArtifactKind::EnvironmentMap),
        Slot::required("lighting", ArtifactKind::LightingSg),
        Slot::optional("brdf", ArtifactKind::BrdfSgTable),
        Slot::optional("visibility", ArtifactKind::ShadingVisibility),
    ];

    const HAS_GPU: bool = true;

    fn run_cpu(p: &ShadingParams, inputs: &Inputs<'_>, ctx: &RunContext) -> Result<Image, StageError> {
        let inp = frame_inputs(p, inputs)?;
        let stop = || ctx.cancelled();
        let (img, stats) = cpu::shade_until(&inp, p, crate::frame::FrameReuse::Shared, &stop)
            .ok_or(StageError::Cancelled(Self::NAME))?;
        record(ctx, &stats);
        Ok(img)
    }

    fn run_gpu(p: &ShadingParams, inputs: &Inputs<'_>, g: &GpuContext, ctx: &RunContext) -> Result<Image, StageError> {
        let inp = frame_inputs(p, inputs)?;
        let (img, stats) = gpu::shade(g, &inp, p)?;
        record(ctx, &stats);
        Ok(img)
    }
}

fn record(ctx: &RunContext, stats: &ShadingStats) {
    ctx.record("shading_points", stats.shading_points as f64);
    ctx.record("lobe_pairs", stats.lobe_pairs as f64);
    ctx.record("culled_pairs", stats.culled_pairs as f64);
    ctx.record("sharp_lookups", stats.sharp_lookups as f64);
    ctx.record("skipped_lookups", stats.skipped_lookups as f64);
    ctx.record("quadrature_nodes", stats.quadrature_nodes as f64);
}

/// The checked params and inputs of one frame.
fn frame_inputs<'a>(p: &ShadingParams, inputs: &Inputs<'a>) -> Result<cpu::FrameInputs<'a>, StageError> {
    p.sampling().check(Shading::NAME)?;
    crate::quality::check_params(
        Shading::NAME,
        &[
            ("cell_quadrature", p.quadrature as f64),
            ("lambda_split", p.lambda_split as f64),
            ("lookup_tolerance", p.lookup_tolerance as f64),
        ],
    )?;
    let inp = cpu::FrameInputs {
        scene: inputs.get("scene")?,
        camera: inputs.get("camera")?,
        environment: inputs.get("environment")?,
        lighting: inputs.get("lighting")?,
        brdf: inputs.optional("brdf")?,
        visibility: inputs.optional("visibility")?,
    };
    if let Some(v) = inp.visibility
        && (v.width, v.height) != (inp.camera.width, inp.camera.height)
    {
        return Err(StageError::Input {
            stage: Shading::NAME,
            slot: "visibility",
            message: format!(
                "shading points for {}×{} but the camera is {}×{}",
                v.width, v.height, inp.camera.width, inp.camera.height
            ),
        });
    }
    Ok(inp)
}
