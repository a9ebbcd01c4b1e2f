//! The GPU twin: `field.wgsl` evaluates each shading point's blended SSDF
//! at every node of the cell grid, where the CPU twin evaluates it on
//! demand — the bulk of the stage's time (up to four bilinear lookups per
//! corner, a few hundred corners per point).
//!
//! What stays on the CPU: the primary rays and shading points, the choice
//! of each point's samples (the spatial hash and the segment tests of
//! [`super::blend::field`]), the own maps of the points no sample
//! qualifies for (rare), and the subdivision into cells, which reads the
//! GPU's grid through [`super::cells::build_from_grid`] with the same
//! decisions as [`super::cells::build`] (and evaluates the few corners
//! past `cell_depth` that the lighting's splits reach from the same
//! fields, as the CPU twin does: the grid stays the ordinary depth's).
//! The bright pixels' second pass ([`super::bright_pixels`]) is a second
//! round of the same dispatches over their sub-sample points. f32 `sin`, `cos` and `atan2` on the
//! device round differently, so a corner's D can differ in the last bits
//! and, rarely, a cell's sign with it (the parity test bounds the effect).

use super::bright_pixels::{self, PassCells};
use super::cells::{Grid, build_from_grid};
use super::{InterpolationParams, blend};

use crate::trace::TraceScene;
use crate::wgsl::{Prelude, workgroups};
use avis_pipeline::artifact::{Camera, Cell, LightingSg, PosedScene, SampleSet, ShadingVisibility, Ssdf};
use avis_pipeline::gpu::{Binding, ComputeKernel, GpuContext, GpuError};
use glam::Vec3;
use rayon::prelude::*;

/// The shader: the prelude's shared constants, then `field.wgsl`.
static SOURCE: std::sync::LazyLock<String> =
    std::sync::LazyLock::new(|| Prelude::new().source(include_str!("field.wgsl")));

fn kernel() -> ComputeKernel {
    ComputeKernel { label: "interpolation", source: SOURCE.as_str(), entry: "main" }
}

/// Deepest cell subdivision the GPU twin takes: its grid is then 385 × 97
/// corners per point (`ultra` uses 3).
pub const MAX_GPU_DEPTH: u32 = 4;

/// Most (point, node) values in one batch: 64 MiB of output.
const MAX_VALUES: usize = 16 << 20;

/// Mirrors `Config` in `field.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Config {
    point_count: u32,
    node_count: u32,
    n_phi: u32,
    n_theta: u32,
    theta_max: f32,
    texels: u32,
    _pad: [u32; 2],
}

/// Mirrors `GpuPoint` in `field.wgsl` (checked by `tests`).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct GpuPoint {
    t: [f32; 4],
    b: [f32; 4],
    n: [f32; 4],
    range: [u32; 4],
}

/// Mirrors `GpuFrame` in `field.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct GpuFrame {
    t: [f32; 4],
    b: [f32; 4],
    n: [f32; 4],
}

fn v4(v: Vec3) -> [f32; 4] {
    [v.x, v.y, v.z, 0.0]
}

/// The whole stage with the field on the GPU.
pub fn interpolate(
    gpu: &GpuContext,
    scene: &PosedScene,
    camera: &Camera,
    samples: &SampleSet,
    ssdf: &Ssdf,
    lighting: Option<&LightingSg>,
    p: &InterpolationParams,
) -> Result<ShadingVisibility, GpuError> {
    let importance = p.importance(lighting, scene);
    let split = p.lighting_split(importance.as_ref());
    debug_assert!(p.cell_depth <= MAX_GPU_DEPTH, "run_gpu checks cell_depth first");
    let ts = TraceScene::shared(scene);
    let pts = crate::primary::shading_points(scene, &ts, camera, p.sampling(), lighting);
    let index = blend::SampleIndex::new(samples);
    let beta = p.normal_tolerance_deg.to_radians();
    // The ordinary grid's corners, the same for both passes.
    let grid = Grid::new(p.cell_depth);
    let nodes: Vec<[f32; 4]> = grid
        .theta
        .iter()
        .flat_map(|&theta| {
            grid.phi.iter().map(move |&phi| {
                let ((sp, cp), (st, ct)) = (phi.sin_cos(), theta.sin_cos());
                [cp, sp, ct, st]
            })
        })
        .collect();
    let layout = ssdf.layout;
    let limit = gpu.device.limits().max_storage_buffer_binding_size as usize;
    let pass = |pts: &[crate::primary::ShadingPointIn]| -> Result<PassCells, GpuError> {
        // Each point's field (each thread's buffers reused from point to point,
        // as the CPU twin does): the GPU evaluates it at the ordinary grid's
        // nodes, the CPU at the few nodes the lighting's splits reach past it.
        let point_fields: Vec<blend::Field<'_>> = pts
            .par_iter()
            .map_init(blend::Scratch::default, |scratch, sp| {
                blend::field_with(scratch, &index, samples, ssdf, &ts, sp, beta)
            })
            .collect();
        // Batches of consecutive points (neighbouring pixels share samples);
        // each uploads only the maps its points read, and is halved until they
        // fit one storage binding.
        let mut cells_of: Vec<Vec<Cell>> = Vec::with_capacity(pts.len());
        let mut start = 0;
        let mut size = (MAX_VALUES / nodes.len()).max(1);
        while start < pts.len() {
            let end = (start + size).min(pts.len());
            let mut local: std::collections::HashMap<u32, u32> = std::collections::HashMap::new();
            let (mut frames, mut values, mut entries, mut batch) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            for (sp, field) in pts[start..end].iter().zip(&point_fields[start..end]) {
                let first = entries.len() as u32;
                // The point's own map and frame, or its (sample, weight) pairs.
                match field.own() {
                    Some((v, [t, b, n])) => {
                        entries.push([frames.len() as u32, 1f32.to_bits()]);
                        frames.push(GpuFrame { t: v4(t), b: v4(b), n: v4(n) });
                        values.extend_from_slice(v);
                    }
                    None => {
                        for (s, w) in field.blend() {
                            let m = *local.entry(s).or_insert_with(|| {
                                let [t, b, n] = blend::sample_frame(&samples.samples[s as usize]);
                                frames.push(GpuFrame { t: v4(t), b: v4(b), n: v4(n) });
                                values.extend_from_slice(ssdf.map(s as usize));
                                frames.len() as u32 - 1
                            });
                            entries.push([m, w.to_bits()]);
                        }
                    }
                }
                let n = sp.normal.normalize_or(Vec3::Y);
                let (t, b) = crate::frame::onb(n);
                batch.push(GpuPoint {
                    t: v4(t),
                    b: v4(b),
                    n: v4(n),
                    range: [first, entries.len() as u32 - first, 0, 0],
                });
            }
            if values.len() * 4 > limit {
                if end - start == 1 {
                    return Err(GpuError::Dispatch {
                        kernel: kernel().label.into(),
                        message: format!(
                            "one point's maps exceed the adapter's {} MiB storage binding; use --backend cpu",
                            limit >> 20
                        ),
                    });
                }
                size = (end - start).div_ceil(2);
                continue;
            }
            let cfg = Config {
                point_count: batch.len() as u32,
                node_count: nodes.len() as u32,
                n_phi: layout.n_phi,
                n_theta: layout.n_theta,
                theta_max: layout.theta_max,
                texels: layout.texels() as u32,
                _pad: [0; 2],
            };
            let out = vec![0.0f32; batch.len() * nodes.len()];
            let result = gpu.dispatch(
                &kernel(),
                &[
                    Binding::Uniform(bytemuck::bytes_of(&cfg)),
                    Binding::Storage(bytemuck::cast_slice(&batch)),
                    Binding::Storage(bytemuck::cast_slice(&entries)),
                    Binding::Storage(bytemuck::cast_slice(&frames)),
                    Binding::Storage(bytemuck::cast_slice(&values)),
                    Binding::Storage(bytemuck::cast_slice(&nodes)),
                    Binding::ReadWrite(bytemuck::cast_slice(&out)),
                ],
                workgroups(batch.len() * nodes.len()),
            )?;
            let d: Vec<f32> = bytemuck::pod_collect_to_vec(&result[0]);
            cells_of.par_extend(d.par_chunks(nodes.len()).zip(&pts[start..end]).zip(&point_fields[start..end]).map(
                |((grid_d, sp), field)| {
                    build_from_grid(&grid, grid_d, p.cell_depth, sp.normal, split.as_ref().map(|s| (s, field)))
                },
            ));
            start = end;
        }
        let mut out = PassCells::default();
        for (field, cells) in point_fields.iter().zip(cells_of) {
            out.own.push(field.own_map());
            out.counts.push(cells.len() as u32);
            out.cells.extend(cells);
        }
        Ok(out)
    };
    bright_pixels::in_passes(scene, &ts, camera, &pts, (p.aa, p.bright_pixels), importance.as_ref(), pass)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wgsl::{check_layout, rust_layout};

    /// Every buffer the shader reads is laid out as Rust writes it.
    #[test]
    fn buffers_match_their_rust_twins() {
        check_layout(
            &SOURCE,
            "Config",
            rust_layout!(Config { point_count, node_count, n_phi, n_theta, theta_max, texels, _pad }),
        );
        check_layout(&SOURCE, "GpuPoint", rust_layout!(GpuPoint { t, b, n, range }));
        check_layout(&SOURCE, "GpuFrame", rust_layout!(GpuFrame { t, b, n }));
    }
}
