//! The GPU twin: `distance_transform.wgsl`, two passes in one submission,
//! in batches small enough for one dispatch and the storage-buffer limit.

use super::{DtConfig, angle_table};
use crate::wgsl::{Prelude, workgroups};
use avis_pipeline::artifact::{Ssdf, VisibilityMaps};
use avis_pipeline::gpu::{Binding, ComputeKernel, GpuContext, GpuError};
use std::sync::LazyLock;

/// The shader: the prelude's constants (`NONE` from Rust), then
/// `distance_transform.wgsl`.
static SOURCE: LazyLock<String> =
    LazyLock::new(|| Prelude::new().u32("NONE", super::NONE).source(include_str!("distance_transform.wgsl")));

fn kernel() -> ComputeKernel {
    ComputeKernel { label: "distance_transform", source: SOURCE.as_str(), entry: "texels" }
}

/// Most invocations of one pass in one batch (2-D dispatch of 64-wide groups).
const MAX_INVOCATIONS: usize = 1 << 22;

/// The whole transform on the GPU.
pub fn transform(gpu: &GpuContext, maps: &VisibilityMaps, d_max: f32) -> Result<Ssdf, GpuError> {
    let layout = maps.layout;
    let table = angle_table(&layout);
    let texels = layout.texels();
    let words = layout.words_per_map();
    let batch = (MAX_INVOCATIONS / texels.max(1)).max(1);
    let mut values = Vec::with_capacity(texels * maps.map_count as usize);
    let mut start = 0usize;
    while start < maps.map_count as usize {
        let count = batch.min(maps.map_count as usize - start);
        let cfg = DtConfig::new(&layout, count as u32, d_max);
        let bits = &maps.bits[start * words..(start + count) * words];
        let out = vec![0.0f32; count * texels];
        let rows = count * layout.n_theta as usize;
        let result = gpu.dispatch_passes(
            &kernel(),
            &[("rows", workgroups(rows)), ("texels", workgroups(count * texels))],
            &[
                Binding::Uniform(bytemuck::bytes_of(&cfg)),
                Binding::Storage(bytemuck::cast_slice(bits)),
                Binding::Storage(bytemuck::cast_slice(&table)),
                Binding::Scratch((count * texels * 2 * 4) as u64),
                Binding::ReadWrite(bytemuck::cast_slice(&out)),
            ],
        )?;
        values.extend(bytemuck::pod_collect_to_vec::<u8, f32>(&result[0]));
        start += count;
    }
    Ok(Ssdf { layout, map_count: maps.map_count, d_max, values })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wgsl::{check_layout, rust_layout};

    /// `DtConfig` is laid out alike on both sides.
    #[test]
    fn the_uniform_block_matches_its_rust_twin() {
        let rust = rust_layout!(DtConfig { n_phi, n_theta, map_count, words_per_map, table_stride, d_max, _pad });
        check_layout(&SOURCE, "DtConfig", rust);
    }
}
