//! The GPU twin: `distance_transform.wgsl`, two passes in one submission,
//! in batches small enough for one dispatch and the storage-buffer limit.

use super::{DtConfig, angle_table};
use avis_pipeline::artifact::{Ssdf, VisibilityMaps};
use avis_pipeline::gpu::{Binding, ComputeKernel, GpuContext, GpuError};

const KERNEL: ComputeKernel =
    ComputeKernel { label: "distance_transform", source: include_str!("distance_transform.wgsl"), entry: "texels" };

/// Most invocations of one pass in one batch (2-D dispatch of 64-wide groups).
const MAX_INVOCATIONS: usize = 1 << 22;

/// Workgroup counts for `n` invocations: x ≤ 65535, y as needed.
pub fn workgroups(n: usize) -> [u32; 3] {
    let groups = n.div_ceil(64).max(1);
    let x = groups.min(65535);
    [x as u32, groups.div_ceil(x) as u32, 1]
}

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
            &KERNEL,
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
