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
///
/// The rows are visited outward from j (j, j − 1, j + 1, j − 2, …) and the
/// walk stops once both sides' rows are at least the best distance away at
/// Δφ = 0: a row's nearest entry `A[j][k][0]` = |θj − θk| grows with |j − k|
/// and each row's entries grow with Δ (weakly, after rounding to f32), so
/// no skipped entry is below the minimum and the value is the full scan's,
/// bit for bit, as the GPU twin's. With D clamped at π/8 and 16 rows of
/// 5.6°, a texel far from every boundary reads at most 9 rows instead of
/// 16, one near a boundary a few.
pub fn texel_value(c: &DtConfig, table: &[f32], bits: &[u32], dist: &[u32], m: usize, j: usize, i: usize) -> f32 {
    let (n, nt) = (c.n_phi as usize, c.n_theta as usize);
    let stride = c.table_stride as usize;
    let visible = bit(bits, c, m, j * n + i);
    let opposite = 1 - visible as usize;
    let mut best = c.d_max;
    // Row k's entry at Δ, if the row holds a texel of the other class.
    let read = |k: usize, best: &mut f32| {
        let base = (j * nt + k) * stride;
        if table[base] >= *best {
            return false;
        }
        let d = dist[(k * n + i) * 2 + opposite];
        if d != NONE {
            *best = best.min(table[base + d as usize]);
        }
        true
    };
    read(j, &mut best);
    for r in 1..nt {
        let below = j >= r && read(j - r, &mut best);
        let above = j + r < nt && read(j + r, &mut best);
        if !below && !above {
            break;
        }
    }
    if visible == 1 { best } else { -best }
}

/// Pass 2 by scanning every row (the GPU twin's loop), for tests.
pub fn texel_value_scan(c: &DtConfig, table: &[f32], bits: &[u32], dist: &[u32], m: usize, j: usize, i: usize) -> f32 {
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
