//! `visibility_maps` (stage 4): per sample, a binary Nφ × Nθ map of which
//! directions of its hemisphere (and β beyond it) see the environment.
//!
//! Texel (i, j) is the direction ((i + ½)·2π/Nφ, (j + ½)·θmax/Nθ) in the
//! sample's (t, b, n) frame, θmax ≥ π/2 + β (ARCHITECTURE §3 note 4; see
//! [`VisibilityParams::layout`] for why it is rounded up): a shading
//! point whose normal differs from the sample's by up to β still finds a
//! value for its whole hemisphere. The frame comes from the geometric
//! normal by the branchless ONB of Duff et al. 2017. Rays start at the
//! sample moved off its surface by [`crate::trace::offset_origin`]; directions
//! below the surface therefore hit it and are occluded, which is what a
//! one-sided surface must do to light from behind.
//!
//! The local directions are computed once on the CPU (in f64, rounded to
//! f32) and shared by both twins, which rotate them into each sample's
//! frame with the same f32 multiply-adds and run the same watertight test
//! ([`crate::trace::hits`]). The CPU twin traverses the obvhs BVH (any-hit);
//! the GPU twin traverses a flat copy of the same nodes. They agree except
//! for rays within rounding of a triangle edge (GPU compilers may fuse
//! multiply-adds, and WGSL division is not correctly rounded); the tests
//! count those.
//!
//! With a `previous` input (the maps of the samples before them: the level
//! k − 1 maps when tracing level k), only the samples after those are
//! traced and the previous maps are reused as they are.
//!
//! **Incremental mode** (CPU): given the previous frame's maps, samples and
//! posed scene as explicit inputs, static samples re-trace only the texels
//! whose rays can meet a moving object's swept bounds
//! ([`cpu::trace_incremental`]); the result equals a full trace bit for bit.
//! The GPU twin ([`gpu::trace_incremental`]) follows the same plan: it
//! re-traces the same texels and gives the same bits and the same count.

pub mod cpu;
pub mod gpu;

use avis_pipeline::artifact::{ArtifactKind, MapLayout, PosedScene, Sample, SampleSet, VisibilityMaps};
use avis_pipeline::gpu::GpuContext;
use avis_pipeline::{Inputs, RunContext, Slot, Stage, StageError};
use glam::Vec3;
use serde::{Deserialize, Serialize};

/// Params of the visibility maps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VisibilityParams {
    /// Nφ.
    pub n_phi: u32,
    /// Nθ.
    pub n_theta: u32,
    /// β in degrees: θmax = 90° + β.
    pub normal_tolerance_deg: f32,
}

impl VisibilityParams {
    /// The knobs' params: `map_phi` × `map_theta` texels over 90° + β.
    pub fn from_quality(q: &avis_pipeline::quality::Quality) -> Self {
        VisibilityParams { n_phi: q.map_phi, n_theta: q.map_theta, normal_tolerance_deg: q.normal_tolerance_deg }
    }

    /// The texel grid. θmax is the smallest multiple of a row height that
    /// puts the horizon on a row boundary and reaches 90° + β: with
    /// N↑ = ⌊Nθ · 90/(90 + β)⌋ rows above the horizon, rows are 90°/N↑ high
    /// and θmax = Nθ · 90°/N↑ (120° for Nθ = 8 and β = 25°). Otherwise the
    /// row straddling the horizon would blend a flat sample's own
    /// below-horizon texels into its upper hemisphere, and the SSDF of an
    /// open plane would cross zero a few degrees above the horizon.
    pub fn layout(&self) -> MapLayout {
        let up = ((self.n_theta as f32 * 90.0 / (90.0 + self.normal_tolerance_deg)).floor() as u32).max(1);
        let row = std::f64::consts::FRAC_PI_2 / up as f64;
        MapLayout { n_phi: self.n_phi, n_theta: self.n_theta, theta_max: (row * self.n_theta as f64) as f32 }
    }
}

/// Local texel directions (x, y, z, 0), texel index j·Nφ + i, from f64.
pub fn local_directions(layout: &MapLayout) -> Vec<[f32; 4]> {
    let (np, nt) = (layout.n_phi as usize, layout.n_theta as usize);
    (0..np * nt)
        .map(|t| {
            let phi = ((t % np) as f64 + 0.5) * std::f64::consts::TAU / np as f64;
            let theta = ((t / np) as f64 + 0.5) * layout.theta_max as f64 / nt as f64;
            [(theta.sin() * phi.cos()) as f32, (theta.sin() * phi.sin()) as f32, theta.cos() as f32, 0.0]
        })
        .collect()
}

/// A sample's ray origin and frame, as both twins read it (mirrors `Frame` in WGSL).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Frame {
    /// Offset origin, w unused.
    pub origin: [f32; 4],
    /// Tangent t.
    pub t: [f32; 4],
    /// Bitangent b.
    pub b: [f32; 4],
    /// Normal n.
    pub n: [f32; 4],
}

pub use crate::frame::onb;

/// Frames of the samples.
pub fn frames(samples: &[Sample]) -> Vec<Frame> {
    samples
        .iter()
        .map(|s| {
            let n = s.normal.normalize_or(Vec3::Y);
            let (t, b) = onb(n);
            let o = crate::trace::offset_origin(s.position, n);
            let w = |v: Vec3| [v.x, v.y, v.z, 0.0];
            Frame { origin: w(o), t: w(t), b: w(b), n: w(n) }
        })
        .collect()
}

/// World direction of local direction `l` in `f`: t·x + b·y + n·z, in this order.
pub fn world_direction(f: &Frame, l: &[f32; 4]) -> [f32; 3] {
    std::array::from_fn(|k| f.t[k] * l[0] + f.b[k] * l[1] + f.n[k] * l[2])
}

/// The stage.
pub struct VisibilityMapsStage;

impl Stage for VisibilityMapsStage {
    type Params = VisibilityParams;
    type Output = VisibilityMaps;
    const NAME: &'static str = "visibility_maps";
    const VERSION: u32 = 1;
    const INPUTS: &'static [Slot] = &[
        Slot::required("scene", ArtifactKind::PosedScene),
        Slot::required("samples", ArtifactKind::SampleSet),
        Slot::optional("previous", ArtifactKind::VisibilityMaps),
        Slot::optional("previous_frame", ArtifactKind::VisibilityMaps),
        Slot::optional("previous_frame_samples", ArtifactKind::SampleSet),
        Slot::optional("previous_frame_scene", ArtifactKind::PosedScene),
    ];
    const HAS_GPU: bool = true;

    fn run_cpu(p: &VisibilityParams, inputs: &Inputs<'_>, ctx: &RunContext) -> Result<VisibilityMaps, StageError> {
        let (scene, samples, previous) = check(p, inputs)?;
        let first = previous.map_or(0, |m| m.map_count as usize);
        let new = match previous_frame(inputs)? {
            (Some(maps), Some(s), Some(sc)) if sc.objects.len() == scene.objects.len() => {
                let prev = cpu::PreviousFrame { scene: sc, samples: &s.samples, maps };
                cpu::trace_incremental(scene, &samples.samples[first..], &p.layout(), &prev)
            }
            _ => cpu::trace(scene, &samples.samples[first..], &p.layout()),
        };
        Ok(merge(previous, new, p.layout(), ctx))
    }

    fn run_gpu(
        p: &VisibilityParams,
        inputs: &Inputs<'_>,
        g: &GpuContext,
        ctx: &RunContext,
    ) -> Result<VisibilityMaps, StageError> {
        let (scene, samples, previous) = check(p, inputs)?;
        let first = previous.map_or(0, |m| m.map_count as usize);
        let new = match previous_frame(inputs)? {
            (Some(maps), Some(s), Some(sc)) if sc.objects.len() == scene.objects.len() => {
                let prev = cpu::PreviousFrame { scene: sc, samples: &s.samples, maps };
                gpu::trace_incremental(g, scene, &samples.samples[first..], &p.layout(), &prev)?
            }
            _ => gpu::trace(g, scene, &samples.samples[first..], &p.layout())?,
        };
        Ok(merge(previous, new, p.layout(), ctx))
    }
}

/// The previous frame's maps, samples and posed scene, where wired (animated scenes).
type PreviousFrameInputs<'a> = (Option<&'a VisibilityMaps>, Option<&'a SampleSet>, Option<&'a PosedScene>);

fn previous_frame<'a>(inputs: &Inputs<'a>) -> Result<PreviousFrameInputs<'a>, StageError> {
    Ok((
        inputs.optional("previous_frame")?,
        inputs.optional("previous_frame_samples")?,
        inputs.optional("previous_frame_scene")?,
    ))
}

/// The previous level's maps (reused as they are) followed by the new samples' maps.
fn merge(
    previous: Option<&VisibilityMaps>,
    new: VisibilityMaps,
    layout: MapLayout,
    ctx: &RunContext,
) -> VisibilityMaps {
    ctx.record("rays", new.rays_traced as f64);
    ctx.record("texels", (new.map_count as usize * layout.texels()) as f64);
    let Some(prev) = previous else { return new };
    let mut bits = prev.bits.clone();
    bits.extend_from_slice(&new.bits);
    VisibilityMaps { layout, map_count: prev.map_count + new.map_count, bits, rays_traced: new.rays_traced }
}

type Checked<'a> = (&'a PosedScene, &'a SampleSet, Option<&'a VisibilityMaps>);

fn check<'a>(p: &VisibilityParams, inputs: &Inputs<'a>) -> Result<Checked<'a>, StageError> {
    crate::quality::check_params(
        "visibility_maps",
        &[
            ("map_phi", p.n_phi as f64),
            ("map_theta", p.n_theta as f64),
            ("normal_tolerance_deg", p.normal_tolerance_deg as f64),
        ],
    )?;
    let samples: &SampleSet = inputs.get("samples")?;
    let previous: Option<&VisibilityMaps> = inputs.optional("previous")?;
    if let Some(prev) = previous
        && (prev.layout != p.layout() || prev.map_count as usize > samples.samples.len())
    {
        return Err(StageError::Input {
            stage: "visibility_maps",
            slot: "previous",
            message: format!(
                "{} maps of another layout or more than the {} samples",
                prev.map_count,
                samples.samples.len()
            ),
        });
    }
    Ok((inputs.get("scene")?, samples, previous))
}
