//! `interpolation` (stage 6): for each shading point, an SSDF blended from
//! the nearby samples' SSDFs, and the cells of its hemisphere (paper Eq. 5).
//!
//! 1. **Shading points** ([`crate::primary`], shared with the shading): aa × aa primary rays per pixel at the
//!    stratum centres; when they all hit one object with normals within 5°
//!    the pixel has one shading point (the pixel-centre hit: the mean of the
//!    hits would lie inside a convex surface), otherwise each hit is a
//!    point weighted 1/aa² (ARCHITECTURE §3, shading rate). A pixel whose value
//!    varies within it — on a silhouette or between two objects, with
//!    normals spread past `refine_spread_deg`, or inside one object of
//!    α < 1/6 whose normals spread past 30°·α (a glint), or whose
//!    sub-samples' prefiltered highlights differ by more than
//!    `highlight_contrast` of the sky's mean luminance ([`highlight`]) — is
//!    traced again at (aa + 2)² sub-samples, each hit a point of weight
//!    1/(aa + 2)²; so is a pixel whose aa² sub-samples all miss beside one
//!    whose did not (an edge they stepped over). A pixel inside one object
//!    whose normals spread past its tolerance but within 20° and whose
//!    highlights differ by at most `share_contrast` shares one point; any
//!    other spread pixel is a point per sub-sample.
//! 2. **Blending** ([`blend`]): samples found through a spatial hash that lie
//!    on the same object, within twice their own spacing of the point and
//!    with normals within β, and that see the point (no triangle between
//!    them: a sample across an occluder has other visibility). Of those,
//!    only the ones within r = twice the finest such spacing are blended:
//!    level 2 put the fine samples there because the coarse ones disagree,
//!    and a coarse sample's wider reach would otherwise outweigh them.
//!    Weights `(1 − d/r)² · (n·nₛ − cos β)/(1 − cos β)`, the four largest,
//!    made linear-precision by a moving-least-squares fit over the tangent
//!    plane (a field varying linearly along the surface is reproduced
//!    exactly; the weights sum to 1 and may be negative); a
//!    sample closer than 1e-6 of the scene takes the point alone, so a point
//!    at a sample's position reproduces that sample's SSDF. Each sample's
//!    SSDF is read in the same world direction, in that sample's frame
//!    (bilinear, periodic in φ, clamped in θ). Where no sample qualifies,
//!    the point traces its own map and transforms it (and is counted).
//! 3. **Cells** ([`cells`]): the hemisphere about the point's normal is a
//!    grid of 12 × 3 cells in (φ, θ), each split in four while |D| at its
//!    centre is below its angular radius, up to `cell_depth` splits. A leaf
//!    whose four corners agree is visible or occluded; otherwise the zero
//!    crossings on its edges give the iso-line θ = kφ + b, or φ = c when
//!    they lie on one meridian. Past `cell_depth` a cut cell is split up to
//!    `lighting_depth` more times where the SG lighting's bound over it,
//!    times its solid angle and best cosine, reaches `lighting_split` of the
//!    sky's mean irradiance ([`importance`]): a straight iso-line misplaces
//!    a curved boundary by a sliver of the cell, and only under a bright
//!    lobe does the sliver weigh (glossy_studio's softboxes: 6.61 → 5.80 %
//!    with 7 % more cells). Only occluded and cut cells are stored: the
//!    rest of the hemisphere is visible, which is also how shading uses them
//!    (integrate the unoccluded lobe once, subtract what the cells block).
//!    At most [`blend::MAX_BLEND`] samples, the best-weighted, are blended.
//! 4. **Bright pixels** ([`bright_pixels`]): a pixel shaded at one point
//!    whose cells hold a shadow boundary under a light of `bright_pixels`
//!    (κ) times the sky's mean radiance is shaded again at its aa²
//!    sub-samples, each point blended and subdivided as above: where the
//!    boundary falls within the pixel moves its value (glossy_studio's
//!    floor by Suzanne's shadow).

pub mod blend;
pub mod bright_pixels;
pub mod cells;
pub mod cpu;
pub mod gpu;
pub mod highlight;
pub mod importance;

pub use cpu::{interpolate, interpolate_with};

use avis_pipeline::artifact::{ArtifactKind, Camera, LightingSg, PosedScene, SampleSet, ShadingVisibility, Ssdf};
use avis_pipeline::gpu::GpuContext;
use avis_pipeline::{Inputs, RunContext, Slot, Stage, StageError};
use serde::{Deserialize, Serialize};

/// Params of the interpolation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InterpolationParams {
    /// aa × aa primary rays per pixel.
    pub aa: u32,
    /// β in degrees.
    pub normal_tolerance_deg: f32,
    /// Most 2 × 2 splits of a base cell.
    pub cell_depth: u32,
    /// Normal spread (degrees) past which a pixel is traced again at
    /// (aa + 2)² sub-samples ([`crate::primary::Sampling`]).
    pub refine_spread_deg: f32,
    /// τ of the lighting's splits past `cell_depth` ([`importance`]; 0: none).
    #[serde(default)]
    pub lighting_split: f32,
    /// Most splits past `cell_depth` where the lighting is bright (needs the `lighting` input).
    #[serde(default)]
    pub lighting_depth: u32,
    /// The highlight rule's contrast ([`crate::primary::Sampling::highlight_contrast`];
    /// 0: off; needs the `lighting` input).
    #[serde(default)]
    pub highlight_contrast: f32,
    /// The share rule's contrast ([`crate::primary::Sampling::share_contrast`]; 0:
    /// off, as a manifest written before the knob means; needs the `lighting` input).
    #[serde(default)]
    pub share_contrast: f32,
    /// κ: a pixel of one point is shaded at its aa² sub-samples where one
    /// of its cut cells lies under a light whose radiance bound reaches κ
    /// times the sky's mean ([`bright_pixels`]; 0: off; needs the `lighting` input).
    #[serde(default)]
    pub bright_pixels: f32,
}

impl InterpolationParams {
    /// The knobs' params.
    pub fn from_quality(q: &avis_pipeline::quality::Quality) -> Self {
        InterpolationParams {
            aa: q.aa,
            normal_tolerance_deg: q.normal_tolerance_deg,
            cell_depth: q.cell_depth,
            refine_spread_deg: q.refine_spread_deg,
            lighting_split: q.lighting_split,
            lighting_depth: q.lighting_depth,
            highlight_contrast: q.highlight_contrast,
            share_contrast: q.share_contrast,
            bright_pixels: q.bright_pixels,
        }
    }

    /// aa² rays per pixel and cells of `cell_depth` split by D alone (no
    /// lighting input), β = 25°, only silhouettes and borders refined: the
    /// knobs the tests and benchmarks that call the stage directly start from.
    pub fn unlit(aa: u32, cell_depth: u32) -> Self {
        InterpolationParams {
            aa,
            normal_tolerance_deg: 25.0,
            cell_depth,
            refine_spread_deg: 180.0,
            lighting_split: 0.0,
            lighting_depth: 0,
            highlight_contrast: 0.0,
            share_contrast: 0.0,
            bright_pixels: 0.0,
        }
    }

    /// How the pixels are sampled.
    pub fn sampling(&self) -> crate::primary::Sampling {
        crate::primary::Sampling {
            aa: self.aa,
            refine_spread_deg: self.refine_spread_deg,
            highlight_contrast: self.highlight_contrast,
            share_contrast: self.share_contrast,
        }
    }

    /// Whether the stage reads the SG lighting: for the cells' splits past
    /// `cell_depth`, the highlight rule of the shading points or the bright pixels.
    pub fn reads_lighting(&self) -> bool {
        self.splits_by_lighting() || self.sampling().reads_lighting() || self.bright_pixels > 0.0
    }

    /// Whether the cells split past `cell_depth` where the lighting is bright.
    pub fn splits_by_lighting(&self) -> bool {
        self.lighting_depth > 0 && self.lighting_split > 0.0
    }

    /// The lighting's bound, for the splits past `cell_depth` and the bright
    /// pixels (None where neither is on or no lighting is given).
    pub fn importance(&self, lighting: Option<&LightingSg>, scene: &PosedScene) -> Option<importance::Importance> {
        let l = lighting.filter(|_| self.splits_by_lighting() || self.bright_pixels > 0.0)?;
        Some(importance::Importance::new(l, &scene.environment, cells::max_radius(self.cell_depth)))
    }

    /// The splits past `cell_depth` by `importance`: None where they are off
    /// or no cell can reach τ ([`importance::Importance::can_split`]).
    pub fn lighting_split<'a>(
        &self,
        importance: Option<&'a importance::Importance>,
    ) -> Option<cells::LightingSplit<'a>> {
        importance
            .filter(|imp| {
                self.splits_by_lighting() && imp.can_split(cells::leaf_side(self.cell_depth), self.lighting_split)
            })
            .map(|importance| cells::LightingSplit {
                importance,
                tau: self.lighting_split,
                levels: self.lighting_depth,
            })
    }
}

/// The stage.
pub struct Interpolation;

impl Stage for Interpolation {
    type Params = InterpolationParams;
    type Output = ShadingVisibility;
    const NAME: &'static str = "interpolation";
    // 5: only samples within twice the local (finest) spacing are blended.
    // 6: hits whose interpolated normal faces away from the viewer shade with the geometric one.
    // 7: highlight pixels (one object, normals past the tolerance) sampled at aa + 2.
    // 8: linear-precision (moving least squares) blend weights.
    // 9: polynomial atan2 in the map lookups (error ≤ 4e-7 rad).
    // 10: silhouettes, object borders and spreads past `refine_spread_deg` refined at (aa + 2)².
    // 11: a flat-shaded triangle's hits keep its vertex normal's bits.
    // 12: cut cells split past `cell_depth` where the lighting is bright.
    // 13: pixels whose centres all miss beside a hit refined; the highlight rule; the bright pixels.
    // 14: the share rule (a gentle curve whose highlight varies little shares one point);
    //     the point-to-sample segments by the watertight test over the CWBVH.
    // 15: the lighting bound's texel by the polynomial atan2 (its cones 1e-5 rad wider).
    // 16: a pixel whose corner rays see another object or none is refined.
    // 17: a pixel whose sub-samples' materials differ is refined; each point's mirror-direction footprint.
    // 18: a pixel whose centres all miss but a corner ray hits is traced at MAX_REFINED_AA².
    const VERSION: u32 = 18;
    const INPUTS: &'static [Slot] = &[
        Slot::required("scene", ArtifactKind::PosedScene),
        Slot::required("camera", ArtifactKind::Camera),
        Slot::required("samples", ArtifactKind::SampleSet),
        Slot::required("ssdf", ArtifactKind::Ssdf),
        // The SG lighting, read by the splits past `cell_depth`, the highlight rule and the bright pixels alone.
        Slot::optional("lighting", ArtifactKind::LightingSg),
    ];
    const HAS_GPU: bool = true;

    fn run_cpu(
        p: &InterpolationParams,
        inputs: &Inputs<'_>,
        ctx: &RunContext,
    ) -> Result<ShadingVisibility, StageError> {
        let (scene, camera, samples, ssdf) = checked(p, inputs)?;
        let lighting = inputs.optional::<LightingSg>("lighting")?;
        let reuse = crate::frame::FrameReuse::Shared;
        let stop = || ctx.cancelled();
        let out = cpu::interpolate_until(scene, camera, samples, ssdf, lighting, p, reuse, &stop)
            .ok_or(StageError::Cancelled(Self::NAME))?;
        record(ctx, &out, p.aa);
        Ok(out)
    }

    fn run_gpu(
        p: &InterpolationParams,
        inputs: &Inputs<'_>,
        g: &GpuContext,
        ctx: &RunContext,
    ) -> Result<ShadingVisibility, StageError> {
        let (scene, camera, samples, ssdf) = checked(p, inputs)?;
        if p.cell_depth > gpu::MAX_GPU_DEPTH {
            // A limit of the twin's params, not a failure of the device.
            return Err(StageError::Params {
                stage: Self::NAME,
                message: format!(
                    "cell_depth {} > {}: the GPU twin evaluates the full grid of corners; lower it in [quality], or use --backend cpu",
                    p.cell_depth,
                    gpu::MAX_GPU_DEPTH
                ),
            });
        }
        let lighting = inputs.optional::<LightingSg>("lighting")?;
        let out = gpu::interpolate(g, scene, camera, samples, ssdf, lighting, p)?;
        record(ctx, &out, p.aa);
        Ok(out)
    }
}

fn record(ctx: &RunContext, out: &ShadingVisibility, aa: u32) {
    ctx.record("shading_points", out.points.len() as f64);
    // The shading rate: pixels shaded at one point, at their aa² sub-samples
    // and at a refined grid (the grid their points' weights come from).
    let mut rates = [0u64; 3];
    let mut last = None;
    for sp in &out.points {
        if last != Some(sp.pixel) {
            last = Some(sp.pixel);
            let n = crate::primary::grid_of_weight(sp.weight);
            rates[if n == 1 {
                0
            } else if n <= aa {
                1
            } else {
                2
            }] += 1;
        }
    }
    ctx.record("one_point_pixels", rates[0] as f64);
    ctx.record("sub_sample_pixels", rates[1] as f64);
    ctx.record("refined_pixels", rates[2] as f64);
    ctx.record("cells", out.cells.len() as f64);
    ctx.record("own_maps", out.own_map_count() as f64);
}

/// The inputs, checked against each other and the params.
fn checked<'a>(
    p: &InterpolationParams,
    inputs: &Inputs<'a>,
) -> Result<(&'a PosedScene, &'a Camera, &'a SampleSet, &'a Ssdf), StageError> {
    let scene: &PosedScene = inputs.get("scene")?;
    let camera: &Camera = inputs.get("camera")?;
    let samples: &SampleSet = inputs.get("samples")?;
    let ssdf: &Ssdf = inputs.get("ssdf")?;
    if ssdf.map_count as usize != samples.samples.len() {
        return Err(StageError::Input {
            stage: Interpolation::NAME,
            slot: "ssdf",
            message: format!("{} SSDF maps for {} samples", ssdf.map_count, samples.samples.len()),
        });
    }
    let bad = |message: String| Err(StageError::Params { stage: Interpolation::NAME, message });
    p.sampling().check(Interpolation::NAME)?;
    crate::quality::check_params(
        Interpolation::NAME,
        &[
            ("normal_tolerance_deg", p.normal_tolerance_deg as f64),
            ("cell_depth", p.cell_depth as f64),
            ("lighting_depth", p.lighting_depth as f64),
            ("lighting_split", p.lighting_split as f64),
            ("bright_pixels", p.bright_pixels as f64),
        ],
    )?;
    if p.cell_depth + p.lighting_depth > 8 {
        return bad(format!(
            "cell_depth {} + lighting_depth {} must be at most 8: lower either in [quality]",
            p.cell_depth, p.lighting_depth
        ));
    }
    if p.reads_lighting() && inputs.optional::<LightingSg>("lighting")?.is_none() {
        let message = if p.splits_by_lighting() {
            format!(
                "lighting_depth {} and lighting_split {} split cells by the lighting: connect the SG lighting",
                p.lighting_depth, p.lighting_split
            )
        } else if p.highlight_contrast > 0.0 {
            format!(
                "highlight_contrast {} refines pixels by their highlight: connect the SG lighting",
                p.highlight_contrast
            )
        } else if p.share_contrast > 0.0 {
            format!(
                "share_contrast {} shades pixels once by their highlight: connect the SG lighting",
                p.share_contrast
            )
        } else {
            format!("bright_pixels {} finds pixels under bright lights: connect the SG lighting", p.bright_pixels)
        };
        return Err(StageError::Input { stage: Interpolation::NAME, slot: "lighting", message });
    }
    Ok((scene, camera, samples, ssdf))
}
