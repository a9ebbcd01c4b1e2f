//! The GPU twin: `shading.wgsl`, one invocation per shading point and
//! chunk of lighting lobes.
//!
//! The CPU prepares what is per point and cheap — the normal, ρd/π and the
//! BRDF lobes of the SVBRDF table at that point and view
//! ([`super::cpu::point_setup`], the same code the CPU twin runs), the
//! lighting lobes in world space, the hemisphere tables and the frame's
//! wide-light map as f32 — and the GPU does the L × M lobe pairs, the
//! sharp-lobe cell lookups and the wide lobes' quadrature over the cells
//! (in the chunk that holds the first wide light), each of a point's terms
//! apart. The CPU sums a point's chunks and combines its terms with their
//! corrections ([`super::ratio`]), as the CPU twin does; the pixels are
//! box-filtered on the CPU ([`super::cpu::resolve`]), as are the missed
//! sub-samples' environment.
//! Points go in batches whose cells fit one storage binding.

use super::cpu::{CULL_LOG_SCALE, FrameInputs, frame_points, point_setup, resolve};
use super::lobes::{WideLightMap, world_lights};
use super::quadrature::gauss_legendre;
use super::ratio::{TermSums, combine, point_radiance, residual_for};
use super::{ShadingParams, ShadingStats};
use crate::sg::Weight;
use crate::trace::TraceScene;
use crate::wgsl::{Prelude, workgroups};
use avis_pipeline::artifact::{CellBoundary, Image};
use avis_pipeline::gpu::{Binding, ComputeKernel, GpuContext, GpuError};

/// The shader: the prelude's constants, each from its Rust source (the
/// hemisphere tables' grid, the lookups' reach and skipped value, the
/// point's most BRDF lobes, the wide-light map's border, the rules' slots,
/// the base cell grid), then `shading.wgsl`.
static SOURCE: std::sync::LazyLock<String> = std::sync::LazyLock::new(|| {
    use crate::sg::{LAMBDA_MAX, LAMBDA_MIN, hemisphere};
    Prelude::new()
        .f32("EDGE_REACH_SIGMAS", super::cells::EDGE_REACH_SIGMAS as f32)
        .f32("SKIPPED_VISIBILITY", super::cpu::SKIPPED_VISIBILITY as f32)
        .u32("N_LAMBDA", hemisphere::N_LAMBDA as u32)
        .u32("N_V", hemisphere::N_V as u32)
        .f32("LN_MIN", hemisphere::LN_MIN as f32)
        .f32("LN_MAX", hemisphere::LN_MAX as f32)
        .f32("LAMBDA_MIN", LAMBDA_MIN as f32)
        .f32("LAMBDA_MAX", LAMBDA_MAX as f32)
        .u32("ROW_ENTRIES", hemisphere::ROW_ENTRIES as u32)
        .u32("MAX_BRDF_LOBES", MAX_BRDF_LOBES as u32)
        .u32("WIDE_BORDER", super::lobes::BORDER as u32)
        .u32("RULE_SLOTS", RULE_SLOTS as u32)
        .u32("BASE_PHI", crate::base_grid::BASE.0)
        .source(include_str!("shading.wgsl"))
});

fn kernel() -> ComputeKernel {
    ComputeKernel { label: "shading", source: SOURCE.as_str(), entry: "shade" }
}

/// Most points in one batch.
const MAX_POINTS: usize = 1 << 20;
/// Most cell bytes in one batch (well under wgpu's default 128 MiB binding limit).
const MAX_CELL_BYTES: usize = 64 << 20;
/// Most bytes of the per-term sums of one batch.
const MAX_OUT_BYTES: usize = 64 << 20;
/// Most BRDF lobes of a point (`MAX_BRDF_LOBES` in the kernel: its private arrays).
pub const MAX_BRDF_LOBES: usize = 8;

/// Mirrors `Config` in `shading.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Config {
    point_count: u32,
    light_count: u32,
    nodes: u32,
    chunk: u32,
    lambda_split: f32,
    cull_log_scale: f32,
    chunks: u32,
    node_chunk: u32,
    map_size: u32,
    map_any: u32,
    lookup_tolerance: f32,
    /// Terms per point: 1 + the most BRDF lobes a point has.
    groups: u32,
    /// The Gauss–Legendre rules of 1 to 8 nodes, the k-node one at
    /// k(k − 1)/2 (a cell split d times takes `nodes − d`, at least 1:
    /// [`super::cells::nodes_for`]).
    rules: [[f32; 4]; RULE_SLOTS],
}

/// (node, weight) slots of the rules of 1 to 8 nodes, packed.
const RULE_SLOTS: usize = 36;

/// Lighting lobes per invocation. One invocation per point ran hundreds of
/// thousands of loop iterations at `ultra` (256 lobes, cells split three
/// times), and on lavapipe such invocations came back with part of their
/// work missing; a point's chunks are summed on the CPU.
const LIGHTS_PER_INVOCATION: usize = 16;

/// Mirrors `GpuPoint` in `shading.wgsl` (checked by `tests`).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct GpuPoint {
    n: [f32; 4],
    t: [f32; 4],
    b: [f32; 4],
    kd: [f32; 4],
    range: [u32; 4],
}

/// Mirrors `GpuLobe`, both the BRDF lobes and the lights: (axis, λ), (RGB, μ or unused).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct GpuLobe {
    axis_lambda: [f32; 4],
    rgb_mu: [f32; 4],
}

/// Mirrors `GpuCell`: (φ0, φ1, θ0, θ1), (kind, k or c, b, visible side).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct GpuCell {
    bounds: [f32; 4],
    line: [f32; 4],
}

fn gpu_cell(c: &avis_pipeline::artifact::Cell) -> GpuCell {
    let side = |b: bool| if b { 1.0 } else { 0.0 };
    let line = match c.boundary {
        CellBoundary::Visible => [0.0; 4],
        CellBoundary::Occluded => [1.0, 0.0, 0.0, 0.0],
        CellBoundary::Line { k, b, visible_below } => [2.0, k, b, side(visible_below)],
        CellBoundary::Meridian { c, visible_left } => [3.0, c, 0.0, side(visible_left)],
    };
    GpuCell { bounds: [c.phi[0], c.phi[1], c.theta[0], c.theta[1]], line }
}

/// Shades a frame on the GPU.
pub fn shade(gpu: &GpuContext, inp: &FrameInputs<'_>, p: &ShadingParams) -> Result<(Image, ShadingStats), GpuError> {
    let ts = TraceScene::shared(inp.scene);
    let vis = frame_points(inp, &ts, p.sampling());
    let world = world_lights(inp.lighting, &inp.scene.environment);
    // The same f32 texels the CPU twin reads.
    let wide_map = WideLightMap::build(&world, p.lambda_split as f64);
    let map_texels: Vec<[f32; 4]> = wide_map.texels.iter().map(|t| t.to_array()).collect();
    let lights: Vec<GpuLobe> = world
        .iter()
        .map(|l| GpuLobe {
            axis_lambda: [l.axis.x as f32, l.axis.y as f32, l.axis.z as f32, l.lambda as f32],
            rgb_mu: [l.mu[0] as f32, l.mu[1] as f32, l.mu[2] as f32, 0.0],
        })
        .collect();
    let mut tables = crate::sg::hemisphere::table_f32(Weight::Flat);
    tables.extend(crate::sg::hemisphere::table_f32(Weight::Cosine));
    // Each light's H₁ row, as the CPU twin reads it (`light_cosine` in the kernel).
    for row in super::cpu::cosine_rows(&world) {
        tables.extend([row.k as f32, row.sinh_k as f32, row.sphere as f32, 0.0]);
        tables.extend(row.ratio.iter().map(|&r| r as f32));
    }
    let mut rules = [[0.0f32; 4]; RULE_SLOTS];
    for k in 1..=8 {
        for (a, (x, w)) in gauss_legendre(k).iter().enumerate() {
            rules[k * (k - 1) / 2 + a] = [*x as f32, *w as f32, 0.0, 0.0];
        }
    }
    let eye = inp.camera.origin;
    let brdf = inp.brdf.map(crate::svbrdf_sg_fit::BrdfLookup::new);
    let max_lobes = inp.brdf.map_or(0, |t| t.lobes_per_entry as usize);
    if max_lobes > MAX_BRDF_LOBES {
        return Err(GpuError::Dispatch {
            kernel: kernel().label.into(),
            message: format!(
                "the BRDF table has {max_lobes} lobes per entry; the shading kernel takes at most {MAX_BRDF_LOBES}"
            ),
        });
    }
    let groups = 1 + max_lobes;
    let chunks = lights.len().div_ceil(LIGHTS_PER_INVOCATION).max(1);
    let max_points = (MAX_OUT_BYTES / (chunks * groups * 2 * 16)).clamp(1, MAX_POINTS);
    let residual = residual_for(p, inp.lighting);
    let n_points = vis.points.len();
    let mut radiance = vec![[0.0f64; 3]; n_points];
    let mut stats = ShadingStats { shading_points: n_points as u64, ..Default::default() };
    let mut start = 0;
    while start < n_points {
        // A batch: as many points as fit the limits (at least one).
        let mut end = start;
        let first_cell = vis.points[start].first_cell as usize;
        while end < n_points && end - start < max_points {
            let last = (vis.points[end].first_cell + vis.points[end].cell_count) as usize;
            if end > start && (last - first_cell) * std::mem::size_of::<GpuCell>() > MAX_CELL_BYTES {
                break;
            }
            end += 1;
        }
        let mut points = Vec::with_capacity(end - start);
        let mut lobes = Vec::new();
        let mut cells = Vec::new();
        let mut setups = Vec::with_capacity(end - start);
        for sp in &vis.points[start..end] {
            let setup = point_setup(inp.scene, brdf.as_ref(), sp, eye);
            debug_assert!(setup.as_ref().is_none_or(|s| s.brdf.len() <= max_lobes));
            let nf = sp.normal.normalize_or(glam::Vec3::Y);
            let (t, b) = crate::frame::onb(nf);
            let c0 = cells.len() as u32;
            let first = sp.first_cell as usize;
            cells.extend(vis.cells[first..first + sp.cell_count as usize].iter().map(gpu_cell));
            let (valid, kd, n) = match &setup {
                Some(s) => (1.0, s.kd.map(|k| k as f32), s.n),
                None => (0.0, [0.0; 3], nf.as_dvec3()),
            };
            let l0 = lobes.len() as u32;
            for (sg, s) in setup.iter().flat_map(|s| s.brdf.iter()) {
                lobes.push(GpuLobe {
                    axis_lambda: [sg.axis.x as f32, sg.axis.y as f32, sg.axis.z as f32, sg.lambda as f32],
                    rgb_mu: [s[0] as f32, s[1] as f32, s[2] as f32, sg.mu as f32],
                });
            }
            points.push(GpuPoint {
                n: [n.x as f32, n.y as f32, n.z as f32, valid],
                t: [t.x, t.y, t.z, 0.0],
                b: [b.x, b.y, b.z, 0.0],
                kd: [kd[0], kd[1], kd[2], 0.0],
                range: [c0, sp.cell_count, lobes.len() as u32 - l0, l0],
            });
            setups.push(setup);
        }
        // A binding must hold one whole element even where none is read.
        if lobes.is_empty() {
            lobes.push(GpuLobe { axis_lambda: [0.0; 4], rgb_mu: [0.0; 4] });
        }
        if cells.is_empty() {
            cells.push(GpuCell { bounds: [0.0; 4], line: [0.0; 4] });
        }
        let first_wide = lights.iter().position(|l| l.axis_lambda[3] <= p.lambda_split).unwrap_or(0);
        let cfg = Config {
            point_count: points.len() as u32,
            light_count: lights.len() as u32,
            nodes: p.quadrature,
            chunk: LIGHTS_PER_INVOCATION as u32,
            lambda_split: p.lambda_split,
            cull_log_scale: CULL_LOG_SCALE as f32,
            chunks: chunks as u32,
            node_chunk: (first_wide / LIGHTS_PER_INVOCATION) as u32,
            map_size: wide_map.size as u32,
            map_any: u32::from(wide_map.any),
            lookup_tolerance: p.lookup_tolerance,
            groups: groups as u32,
            rules,
        };
        let out = vec![[0.0f32; 4]; points.len() * chunks * groups * 2];
        let counts = vec![[0u32; 4]; 2 * points.len() * chunks];
        let result = gpu.dispatch(
            &kernel(),
            &[
                Binding::Uniform(bytemuck::bytes_of(&cfg)),
                Binding::Storage(bytemuck::cast_slice(&points)),
                Binding::Storage(bytemuck::cast_slice(&lobes)),
                Binding::Storage(bytemuck::cast_slice(&lights)),
                Binding::Storage(bytemuck::cast_slice(&cells)),
                Binding::Storage(bytemuck::cast_slice(&tables)),
                Binding::ReadWrite(bytemuck::cast_slice(&out)),
                Binding::ReadWrite(bytemuck::cast_slice(&counts)),
                Binding::Storage(bytemuck::cast_slice(&map_texels)),
            ],
            workgroups(points.len() * chunks),
        )?;
        let got: Vec<[f32; 4]> = bytemuck::pod_collect_to_vec(&result[0]);
        let got_counts: Vec<[u32; 4]> = bytemuck::pod_collect_to_vec(&result[1]);
        let mut sums = vec![TermSums::default(); groups];
        let mut corr = Vec::new();
        for (k, (l, c)) in got.chunks(chunks * groups * 2).zip(got_counts.chunks(2 * chunks)).enumerate() {
            sums.iter_mut().for_each(|s| *s = TermSums::default());
            for chunk in l.chunks(groups * 2) {
                for (g, t) in chunk.chunks(2).zip(sums.iter_mut()) {
                    for ch in 0..3 {
                        t.unshadowed[ch] += g[0][ch] as f64;
                        t.shadowed[ch] += g[1][ch] as f64;
                    }
                }
            }
            let out = match &setups[k] {
                Some(s) => point_radiance(residual, &inp.scene.environment, s.n, s.kd, &s.brdf, &sums, &mut corr),
                // Facing away: the kernel wrote nothing but zeros.
                None => combine(&sums, None),
            };
            radiance[start + k] = out.map(|v| v.max(0.0));
            for c in c.chunks(2) {
                stats.lobe_pairs += c[0][0] as u64;
                stats.culled_pairs += c[0][1] as u64;
                stats.sharp_lookups += c[0][2] as u64;
                stats.quadrature_nodes += c[0][3] as u64;
                stats.skipped_lookups += c[1][0] as u64;
            }
        }
        start = end;
    }
    Ok((resolve(inp, &ts, &vis, &radiance, p.aa), stats))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wgsl::{check_layout, rust_layout};

    /// Every buffer the shader reads is laid out as Rust writes it.
    #[test]
    fn buffers_match_their_rust_twins() {
        let config = rust_layout!(Config {
            point_count,
            light_count,
            nodes,
            chunk,
            lambda_split,
            cull_log_scale,
            chunks,
            node_chunk,
            map_size,
            map_any,
            lookup_tolerance,
            groups,
            rules,
        });
        check_layout(&SOURCE, "Config", config);
        check_layout(&SOURCE, "GpuPoint", rust_layout!(GpuPoint { n, t, b, kd, range }));
        check_layout(&SOURCE, "GpuLobe", rust_layout!(GpuLobe { axis_lambda, rgb_mu }));
        check_layout(&SOURCE, "GpuCell", rust_layout!(GpuCell { bounds, line }));
    }

    /// The prelude carries the Rust values, read back through naga.
    #[test]
    fn the_prelude_carries_the_rust_constants() {
        use crate::wgsl::constant;
        assert_eq!(constant(&SOURCE, "N_LAMBDA"), crate::sg::hemisphere::N_LAMBDA as f64);
        assert_eq!(constant(&SOURCE, "LN_MAX") as f32, crate::sg::hemisphere::LN_MAX as f32);
        assert_eq!(constant(&SOURCE, "BASE_PHI"), crate::base_grid::BASE.0 as f64);
        assert_eq!(constant(&SOURCE, "SKIPPED_VISIBILITY") as f32, crate::shading::cpu::SKIPPED_VISIBILITY as f32);
    }
}
