//! `distance_transform` (stage 5): binary visibility maps → SSDF, exact
//! paper Eq. 4 on the texel grid:
//! `D(v) = +min_{V(t)=0} ∠(t, v)` where v is visible, `−min_{V(t)=1} ∠(t, v)`
//! where it is occluded, t and v texel centres, |D| clamped to `d_max`.
//!
//! **Method** (ARCHITECTURE §3 note 5). For texel (θj, φi) and another row θk,
//! cos∠ = cos θj cos θk + sin θj sin θk cos Δφ falls as |Δφ| grows (sin θ > 0
//! at every texel centre), so the nearest texel of a class in row k is the
//! one with the smallest circular column distance. Pass 1, per row: the
//! circular distance (in columns) from each column to the nearest texel of
//! each class, by two sweeps around the row. Pass 2, per texel: the minimum
//! over rows k of `A[j][k][Δ]`. O(Nφ·Nθ²) per map, every texel independent.
//!
//! **Precision.** The angles come from a table `A[j][k][Δ]` computed once in
//! f64 (with the stable `atan2(|a×b|, a·b)`) and rounded to f32: both passes
//! then only compare integers and take minima of table entries, so the CPU
//! and GPU twins agree bit for bit, and the result is within f32 rounding
//! (< 1e-6 rad) of an f64 brute force.
//!
//! **Clamp.** |D| ≤ `d_max`; a map with no texel of the other class is all
//! ±`d_max`, so that blending it with a neighbour's small value cannot flip
//! the sign over wide regions.

pub mod cpu;
pub mod gpu;

use avis_pipeline::artifact::{ArtifactKind, MapLayout, Ssdf, VisibilityMaps};
use avis_pipeline::gpu::GpuContext;
use avis_pipeline::{Inputs, RunContext, Slot, Stage, StageError};
use serde::{Deserialize, Serialize};

/// Params of the distance transform.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DistanceTransformParams {
    /// The clamp D_max in radians.
    pub d_max: f32,
}

/// D_max by default: π/8 (22.5°), a few cell radii of a default map.
pub const DEFAULT_D_MAX: f32 = std::f32::consts::FRAC_PI_8;

impl DistanceTransformParams {
    /// The knobs' params (none of the knobs is the transform's today: D_max
    /// is fixed at [`DEFAULT_D_MAX`]).
    pub fn from_quality(_q: &avis_pipeline::quality::Quality) -> Self {
        Self::default()
    }
}

impl Default for DistanceTransformParams {
    fn default() -> Self {
        DistanceTransformParams { d_max: DEFAULT_D_MAX }
    }
}

/// "No texel of this class in the row."
pub const NONE: u32 = u32::MAX;

/// The uniform block shared by both twins (mirrored in `distance_transform.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct DtConfig {
    /// Nφ.
    pub n_phi: u32,
    /// Nθ.
    pub n_theta: u32,
    /// Maps in this batch.
    pub map_count: u32,
    /// u32 words per packed map.
    pub words_per_map: u32,
    /// Nφ/2 + 1: entries per (j, k) in the angle table.
    pub table_stride: u32,
    /// D_max.
    pub d_max: f32,
    /// Padding to 32 bytes.
    pub _pad: [u32; 2],
}

impl DtConfig {
    /// The config of `map_count` maps of `layout`.
    pub fn new(layout: &MapLayout, map_count: u32, d_max: f32) -> Self {
        DtConfig {
            n_phi: layout.n_phi,
            n_theta: layout.n_theta,
            map_count,
            words_per_map: layout.words_per_map() as u32,
            table_stride: layout.n_phi / 2 + 1,
            d_max,
            _pad: [0; 2],
        }
    }
}

/// `A[j][k][Δ]`: the angle between the centres of texel (i, j) and texel
/// (i + Δ, k), in f64 rounded to f32; index (j·Nθ + k)·(Nφ/2 + 1) + Δ.
pub fn angle_table(layout: &MapLayout) -> Vec<f32> {
    let (np, nt) = (layout.n_phi as usize, layout.n_theta as usize);
    let stride = np / 2 + 1;
    let theta = |j: usize| (j as f64 + 0.5) * layout.theta_max as f64 / nt as f64;
    let mut out = vec![0.0f32; nt * nt * stride];
    for j in 0..nt {
        for k in 0..nt {
            for d in 0..stride {
                let dphi = d as f64 * std::f64::consts::TAU / np as f64;
                let a = glam::DVec3::new(theta(j).sin(), 0.0, theta(j).cos());
                let b = glam::DVec3::new(theta(k).sin() * dphi.cos(), theta(k).sin() * dphi.sin(), theta(k).cos());
                out[(j * nt + k) * stride + d] = a.cross(b).length().atan2(a.dot(b)) as f32;
            }
        }
    }
    out
}

/// The stage.
pub struct DistanceTransform;

impl Stage for DistanceTransform {
    type Params = DistanceTransformParams;
    type Output = Ssdf;
    const NAME: &'static str = "distance_transform";
    const VERSION: u32 = 1;
    const INPUTS: &'static [Slot] = &[Slot::required("maps", ArtifactKind::VisibilityMaps)];
    const HAS_GPU: bool = true;

    fn run_cpu(p: &DistanceTransformParams, inputs: &Inputs<'_>, ctx: &RunContext) -> Result<Ssdf, StageError> {
        let maps: &VisibilityMaps = inputs.get("maps")?;
        check(p, maps)?;
        ctx.record("maps", maps.map_count as f64);
        Ok(cpu::transform(maps, p.d_max))
    }

    fn run_gpu(
        p: &DistanceTransformParams,
        inputs: &Inputs<'_>,
        g: &GpuContext,
        ctx: &RunContext,
    ) -> Result<Ssdf, StageError> {
        let maps: &VisibilityMaps = inputs.get("maps")?;
        check(p, maps)?;
        ctx.record("maps", maps.map_count as f64);
        Ok(gpu::transform(g, maps, p.d_max)?)
    }
}

fn check(p: &DistanceTransformParams, maps: &VisibilityMaps) -> Result<(), StageError> {
    let l = &maps.layout;
    if !(p.d_max.is_finite() && p.d_max > 0.0) {
        return Err(StageError::Params {
            stage: "distance_transform",
            message: format!("d_max {} must be positive", p.d_max),
        });
    }
    if l.n_phi < 2 || l.n_theta < 1 || !(l.theta_max > 0.0 && l.theta_max < std::f32::consts::PI) {
        return Err(StageError::Input {
            stage: "distance_transform",
            slot: "maps",
            message: format!(
                "layout {}×{} with θmax {} (need Nφ ≥ 2, Nθ ≥ 1, 0 < θmax < π)",
                l.n_phi, l.n_theta, l.theta_max
            ),
        });
    }
    if maps.bits.len() != l.words_per_map() * maps.map_count as usize {
        return Err(StageError::Input {
            stage: "distance_transform",
            slot: "maps",
            message: "bit buffer size does not match the layout".into(),
        });
    }
    Ok(())
}
