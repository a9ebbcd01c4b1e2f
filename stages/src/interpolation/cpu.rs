//! The CPU twin: every shading point's blended field and cells, in
//! parallel over chunks of points, the bright pixels' second pass
//! included ([`super::bright_pixels`]).

use super::{InterpolationParams, blend, bright_pixels, cells};
use avis_pipeline::artifact::{Camera, LightingSg, PosedScene, SampleSet, ShadingVisibility, Ssdf};

/// The whole stage on the CPU.
pub fn interpolate(
    scene: &PosedScene,
    camera: &Camera,
    samples: &SampleSet,
    ssdf: &Ssdf,
    lighting: Option<&LightingSg>,
    p: &InterpolationParams,
) -> ShadingVisibility {
    interpolate_with(scene, camera, samples, ssdf, lighting, p, crate::frame::FrameReuse::Shared)
}

/// [`interpolate`], the maps' node values shared within a flat face's frame
/// or not ([`crate::frame::FrameReuse`]): the same output.
pub fn interpolate_with(
    scene: &PosedScene,
    camera: &Camera,
    samples: &SampleSet,
    ssdf: &Ssdf,
    lighting: Option<&LightingSg>,
    p: &InterpolationParams,
    reuse: crate::frame::FrameReuse,
) -> ShadingVisibility {
    interpolate_until(scene, camera, samples, ssdf, lighting, p, reuse, &|| false).expect("never stopped")
}

/// Asked to stop ([`interpolate_until`]'s `stop` returned true).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Stopped;

/// [`interpolate_with`], giving up (None) once `stop` returns true: each
/// chunk of points checks it before its work, so a cancelled frame ends
/// within one chunk per thread. `stop` must stay true once it is.
#[allow(clippy::too_many_arguments)]
pub fn interpolate_until(
    scene: &PosedScene,
    camera: &Camera,
    samples: &SampleSet,
    ssdf: &Ssdf,
    lighting: Option<&LightingSg>,
    p: &InterpolationParams,
    reuse: crate::frame::FrameReuse,
    stop: &(dyn Fn() -> bool + Sync),
) -> Option<ShadingVisibility> {
    use rayon::prelude::*;
    let ts = crate::trace::TraceScene::shared(scene);
    let pts = crate::primary::shading_points_until(scene, &ts, camera, p.sampling(), lighting, stop)?;
    let index = blend::SampleIndex::new(samples);
    let beta = p.normal_tolerance_deg.to_radians();
    let importance = p.importance(lighting, scene);
    let split = p.lighting_split(importance.as_ref());
    // The shared frames' caches hold the ordinary grid (see `cells::build_shared`).
    let nodes = cells::node_count(p.cell_depth);
    let pass = |pts: &[crate::primary::ShadingPointIn]| {
        let frames = crate::frame::SharedFrames::new(pts.iter().map(|sp| sp.normal), reuse);
        // Chunks of points, each thread reusing its buffers and each chunk
        // appending to one cell list (no allocation per point).
        let chunks: Vec<ChunkCells> = pts
            .par_chunks(POINTS_PER_CHUNK)
            .map_init(
                || (blend::Scratch::default(), Vec::new(), blend::NodeCache::new(nodes)),
                |(scratch, memo, cache), chunk| {
                    let mut cells = Vec::new();
                    if stop() {
                        return (Vec::new(), cells); // thrown away below
                    }
                    let counts = chunk
                        .iter()
                        .map(|sp| {
                            let field = blend::field_with(scratch, &index, samples, ssdf, &ts, sp, beta);
                            let before = cells.len();
                            let shared = frames.id(sp.normal).map(|f| (&mut *cache, f));
                            let depth = (p.cell_depth, split.as_ref());
                            cells::build_shared(&field, sp.normal, depth, memo, shared, &mut cells);
                            (field.own_map(), (cells.len() - before) as u32)
                        })
                        .collect();
                    (counts, cells)
                },
            )
            .collect();
        if stop() {
            return Err(Stopped);
        }
        let per_point = chunks.iter().flat_map(|(c, _)| c.iter());
        Ok(bright_pixels::PassCells {
            own: per_point.clone().map(|c| c.0).collect(),
            counts: per_point.map(|c| c.1).collect(),
            cells: concatenate(&chunks),
        })
    };
    let rule = (p.aa, p.bright_pixels);
    bright_pixels::in_passes(scene, &ts, camera, &pts, rule, importance.as_ref(), pass).ok()
}

/// The chunks' cells in chunk order, copied on every thread: a frame's
/// cells are a hundred megabytes, a copy bound by memory bandwidth that
/// one thread does not saturate.
fn concatenate(chunks: &[ChunkCells]) -> Vec<avis_pipeline::artifact::Cell> {
    use rayon::prelude::*;
    // offsets[c]: the index of chunk c's first cell.
    let offsets: Vec<usize> = std::iter::once(0)
        .chain(chunks.iter().scan(0, |end, (_, c)| {
            *end += c.len();
            Some(*end)
        }))
        .collect();
    let total = *offsets.last().expect("one offset at least");
    let mut cells = Vec::with_capacity(total);
    // Each job copies an ascending run of indices, keeping the chunk it is
    // in and searching the offsets only when it leaves it.
    cells.par_extend((0..total).into_par_iter().with_min_len(1 << 14).map_init(
        || 0usize,
        |c, k| {
            if !(offsets[*c] <= k && k < offsets[*c + 1]) {
                *c = offsets.partition_point(|&o| o <= k) - 1;
            }
            chunks[*c].1[k - offsets[*c]]
        },
    ));
    cells
}

/// One chunk's points as (traced its own map, cell count), and its cells.
type ChunkCells = (Vec<(bool, u32)>, Vec<avis_pipeline::artifact::Cell>);

/// Points per parallel work item of [`interpolate`].
const POINTS_PER_CHUNK: usize = 64;

#[cfg(test)]
mod tests {
    use super::*;
    use avis_pipeline::artifact::{Cell, CellBoundary};

    /// The parallel copy is the serial concatenation, empty chunks and
    /// runs longer than one job included.
    #[test]
    fn concatenation_keeps_the_chunks_order() {
        let cell = |i: usize| Cell { phi: [i as f32, 0.0], theta: [0.0, 1.0], boundary: CellBoundary::Occluded };
        let mut next = 0;
        let chunks: Vec<ChunkCells> = [0, 3, 0, 0, 40_000, 1, 0, 17_000, 5]
            .iter()
            .map(|&n| {
                let c: Vec<Cell> = (next..next + n).map(cell).collect();
                next += n;
                (vec![], c)
            })
            .collect();
        let got = concatenate(&chunks);
        assert_eq!(got.len(), next);
        assert!(got.iter().enumerate().all(|(i, c)| c.phi[0] == i as f32));
        assert!(concatenate(&[]).is_empty());
    }
}
