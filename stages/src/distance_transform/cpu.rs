//! The CPU twin: the same two passes as `distance_transform.wgsl`, on the
//! same data layout, in parallel over maps.

use super::{DtConfig, NONE, angle_table};
use avis_pipeline::artifact::{Ssdf, VisibilityMaps};
use rayon::prelude::*;

fn bit(bits: &[u32], c: &DtConfig, m: usize, t: usize) -> u32 {
    (bits[m * c.words_per_map as usize + t / 32] >> (t % 32)) & 1
}

/// Pass 1 for row `k` of map `m`: `out[2·i + class]` = circular column
/// distance from column i to the nearest texel of `class` in the row, or
/// [`NONE`].
pub fn row_distances(c: &DtConfig, bits: &[u32], m: usize, k: usize, out: &mut [u32]) {
    let n = c.n_phi as usize;
    for class in 0..2u32 {
        let is = |i: usize| bit(bits, c, m, k * n + i) == class;
        let Some(first) = (0..n).find(|&i| is(i)) else {
            for i in 0..n {
                out[2 * i + class as usize] = NONE;
            }
            continue;
        };
        // Forward sweep, starting just after a texel of the class so the wrap is seen.
        let mut last = first;
        for s in 1..=n {
            let i = (first + s) % n;
            if is(i) {
                last = i;
            }
            out[2 * i + class as usize] = ((i + n - last) % n) as u32;
        }
        // Backward sweep.
        let mut next = first;
        for s in 1..=n {
            let i = (first + n - s) % n;
            if is(i) {
                next = i;
            }
            let d = ((next + n - i) % n) as u32;
            let slot = &mut out[2 * i + class as usize];
            *slot = (*slot).min(d);
        }
    }
}

/// Pass 2 for texel (i, j) of map `m`: the signed, clamped distance;
/// `dist` holds pass 1's output for this map's rows, `[(k·Nφ + i)·2 + class]`.
pub fn texel_value(c: &DtConfig, table: &[f32], bits: &[u32], dist: &[u32], m: usize, j: usize, i: usize) -> f32 {
    let (n, nt) = (c.n_phi as usize, c.n_theta as usize);
    let visible = bit(bits, c, m, j * n + i);
    let opposite = 1 - visible as usize;
    let mut best = c.d_max;
    for k in 0..nt {
        let d = dist[(k * n + i) * 2 + opposite];
        if d != NONE {
            best = best.min(table[(j * nt + k) * c.table_stride as usize + d as usize]);
        }
    }
    if visible == 1 { best } else { -best }
}

/// The whole transform on the CPU.
pub fn transform(maps: &VisibilityMaps, d_max: f32) -> Ssdf {
    let layout = maps.layout;
    let c = DtConfig::new(&layout, maps.map_count, d_max);
    let table = angle_table(&layout);
    let (n, nt) = (layout.n_phi as usize, layout.n_theta as usize);
    let texels = n * nt;
    let mut values = vec![0.0f32; texels * maps.map_count as usize];
    values.par_chunks_mut(texels.max(1)).enumerate().for_each(|(m, out)| {
        let mut dist = vec![0u32; nt * n * 2];
        for k in 0..nt {
            row_distances(&c, &maps.bits, m, k, &mut dist[k * n * 2..(k + 1) * n * 2]);
        }
        for j in 0..nt {
            for i in 0..n {
                out[j * n + i] = texel_value(&c, &table, &maps.bits, &dist, m, j, i);
            }
        }
    });
    Ssdf { layout, map_count: maps.map_count, d_max, values }
}
