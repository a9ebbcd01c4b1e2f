//! The GPU twin: `visibility_maps.wgsl` over the flat copy of the BVH.

use super::{cpu, frames, local_directions};
use crate::trace::{GpuNode, MAX_STACK, TraceScene};
use crate::wgsl::{Prelude, workgroups};
use avis_pipeline::artifact::{MapLayout, PosedScene, Sample, VisibilityMaps};
use avis_pipeline::gpu::{Binding, ComputeKernel, GpuContext, GpuError};

/// The shader: the prelude's constants (`MAX_STACK` from Rust), then
/// `visibility_maps.wgsl`.
static SOURCE: std::sync::LazyLock<String> = std::sync::LazyLock::new(|| {
    Prelude::new().u32("MAX_STACK", MAX_STACK as u32).source(include_str!("visibility_maps.wgsl"))
});

fn kernel() -> ComputeKernel {
    ComputeKernel { label: "visibility_maps", source: SOURCE.as_str(), entry: "main" }
}

/// Mirrors `Config` in the WGSL.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Config {
    sample_count: u32,
    texels: u32,
    words_per_map: u32,
    node_count: u32,
}

/// Most (sample, word) invocations per dispatch.
const MAX_INVOCATIONS: usize = 1 << 20;

/// Traces every texel of every sample on the GPU.
pub fn trace(
    gpu: &GpuContext,
    scene: &PosedScene,
    samples: &[Sample],
    layout: &MapLayout,
) -> Result<VisibilityMaps, GpuError> {
    trace_planned(gpu, scene, samples, layout, None)
}

/// Incremental maps on the GPU: the CPU's [`cpu::retrace_plan`] says which
/// texels to trace and what the others keep; equal to a full trace bit for
/// bit, like the CPU twin.
pub fn trace_incremental(
    gpu: &GpuContext,
    scene: &PosedScene,
    samples: &[Sample],
    layout: &MapLayout,
    prev: &cpu::PreviousFrame<'_>,
) -> Result<VisibilityMaps, GpuError> {
    let plan = cpu::retrace_plan(scene, samples, layout, prev);
    trace_planned(gpu, scene, samples, layout, Some(&plan))
}

fn trace_planned(
    gpu: &GpuContext,
    scene: &PosedScene,
    samples: &[Sample],
    layout: &MapLayout,
    plan: Option<&cpu::RetracePlan>,
) -> Result<VisibilityMaps, GpuError> {
    let ts = TraceScene::shared(scene);
    // The traversal pushes both children of each inner node: depth + 1 entries at most.
    if ts.depth + 2 > MAX_STACK {
        return Err(GpuError::Dispatch {
            kernel: "visibility_maps".into(),
            message: format!("BVH depth {} exceeds the shader's stack of {MAX_STACK}", ts.depth),
        });
    }
    let dirs = local_directions(layout);
    let fr = frames(samples);
    let words = layout.words_per_map();
    // An empty scene still needs non-empty bindings (node_count = 0 skips them).
    let (empty_node, empty_tri) = ([<GpuNode as bytemuck::Zeroable>::zeroed()], [[[0.0f32; 4]; 3]]);
    let nodes: &[GpuNode] = if ts.nodes.is_empty() { &empty_node } else { &ts.nodes };
    let tris: &[[[f32; 4]; 3]] = if ts.triangles.is_empty() { &empty_tri } else { &ts.triangles };
    let mut maps = VisibilityMaps::new(*layout, samples.len() as u32);
    let batch = (MAX_INVOCATIONS / words.max(1)).max(1);
    let mut start = 0;
    while start < fr.len() {
        let count = batch.min(fr.len() - start);
        let cfg = Config {
            sample_count: count as u32,
            texels: layout.texels() as u32,
            words_per_map: words as u32,
            node_count: ts.nodes.len() as u32,
        };
        let out = vec![0u32; count * words];
        let (mask, kept) = match plan {
            Some(pl) => (
                pl.trace[start * words..(start + count) * words].to_vec(),
                pl.kept[start * words..(start + count) * words].to_vec(),
            ),
            None => (vec![u32::MAX; count * words], vec![0u32; count * words]),
        };
        let result = gpu.dispatch(
            &kernel(),
            &[
                Binding::Uniform(bytemuck::bytes_of(&cfg)),
                Binding::Storage(bytemuck::cast_slice(nodes)),
                Binding::Storage(bytemuck::cast_slice(tris)),
                Binding::Storage(bytemuck::cast_slice(&fr[start..start + count])),
                Binding::Storage(bytemuck::cast_slice(&dirs)),
                Binding::ReadWrite(bytemuck::cast_slice(&out)),
                Binding::Storage(bytemuck::cast_slice(&mask)),
                Binding::Storage(bytemuck::cast_slice(&kept)),
            ],
            workgroups(count * words),
        )?;
        let bits: Vec<u32> = bytemuck::pod_collect_to_vec(&result[0]);
        maps.bits[start * words..(start + count) * words].copy_from_slice(&bits);
        start += count;
    }
    maps.rays_traced = plan.map_or((samples.len() * layout.texels()) as u64, |p| p.rays());
    Ok(maps)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::visibility_maps::Frame;
    use crate::wgsl::{check_layout, rust_layout};

    /// Every buffer the shader reads is laid out as Rust writes it.
    #[test]
    fn buffers_match_their_rust_twins() {
        check_layout(&SOURCE, "Config", rust_layout!(Config { sample_count, texels, words_per_map, node_count }));
        check_layout(&SOURCE, "GpuNode", rust_layout!(GpuNode { min, prim_count, max, first_index }));
        check_layout(&SOURCE, "Frame", rust_layout!(Frame { origin, t, b, n }));
        // A triangle is `[[f32; 4]; 3]` in Rust: three corners of 16 bytes.
        let corner = std::mem::size_of::<[f32; 4]>();
        check_layout(
            &SOURCE,
            "Tri",
            (std::mem::size_of::<[[f32; 4]; 3]>(), vec![("v0", 0), ("v1", corner), ("v2", 2 * corner)]),
        );
    }
}
