//! Pixels shaded at one point that sit under a bright shadow boundary:
//! shaded again at their aa² sub-samples.
//!
//! A pixel whose aa² sub-samples share a surface is shaded once, at its
//! centre (see [`crate::primary`]): its visibility is the centre's. Where a
//! shadow boundary crosses the pixel the reference averages the two sides
//! and the one point takes one of them. Under a dim sky that costs little;
//! under studio.hdr's softboxes a floor pixel by Suzanne's shadow reads the
//! penumbra at one point, and such pixels held a third of glossy_studio's
//! squared error. The point's cells say where its boundaries are: a cut
//! cell (occluded on one side of an iso-line) in a direction where the SG
//! lighting's radiance bound, times the cell's largest cosine, reaches
//! κ (`bright_pixels`) times the sky's mean radiance L̄ is a boundary under
//! a light bright enough that where it falls within the pixel moves the
//! pixel's value. Those pixels are shaded at their aa² stratum centres,
//! each a point of weight 1/aa² with its own blended SSDF and cells (a
//! second pass of the interpolation over them alone). A frame whose
//! lighting's bound nowhere reaches κ L̄ pays one comparison (the default
//! scene's city.hdr, whose bound peaks at 15 L̄, at κ = 100).

use super::importance::Importance;
use crate::primary::{ShadingPointIn, grid_points};
use crate::trace::TraceScene;
use avis_pipeline::artifact::{Camera, Cell, CellBoundary, PosedScene, ShadingVisibility};
use rayon::prelude::*;

/// One pass of the interpolation over a list of points: per point whether
/// it traced its own map and its cell count; the cells, point after point.
#[derive(Debug, Default)]
pub struct PassCells {
    /// Per point: whether it traced its own map.
    pub own: Vec<bool>,
    /// Per point: its cells.
    pub counts: Vec<u32>,
    /// The cells.
    pub cells: Vec<Cell>,
}

/// The points to shade again, by index: those alone in their pixel
/// (weight 1) with a cut cell where `importance`'s bound times the cell's
/// largest cosine reaches `kappa` L̄.
pub fn flagged(points: &[ShadingPointIn], pass: &PassCells, importance: &Importance, kappa: f32) -> Vec<usize> {
    let threshold = kappa * importance.mean_radiance();
    if importance.max_bound() < threshold {
        return Vec::new();
    }
    let starts: Vec<usize> = pass
        .counts
        .iter()
        .scan(0usize, |end, &n| {
            let start = *end;
            *end += n as usize;
            Some(start)
        })
        .collect();
    (0..points.len())
        .into_par_iter()
        .filter(|&i| {
            let sp = &points[i];
            if sp.weight < 1.0 {
                return false;
            }
            let n = sp.normal.normalize_or(glam::Vec3::Y);
            let (t, b) = crate::frame::onb(n);
            let cells = &pass.cells[starts[i]..starts[i] + pass.counts[i] as usize];
            cells.iter().any(|c| {
                if matches!(c.boundary, CellBoundary::Visible | CellBoundary::Occluded) {
                    return false;
                }
                let (phi, theta) = (0.5 * (c.phi[0] + c.phi[1]), 0.5 * (c.theta[0] + c.theta[1]));
                let ((sp, cp), (st, ct)) = (phi.sin_cos(), theta.sin_cos());
                let w = t * (st * cp) + b * (st * sp) + n * ct;
                importance.bound(w) * c.theta[0].cos() >= threshold
            })
        })
        .collect()
}

/// The `aa`² sub-sample points of each flagged point's pixel, in the
/// flagged points' (pixel) order.
pub fn sub_sample_points(
    scene: &PosedScene,
    ts: &TraceScene,
    camera: &Camera,
    points: &[ShadingPointIn],
    flagged: &[usize],
    aa: u32,
) -> Vec<ShadingPointIn> {
    flagged
        .par_iter()
        .map(|&i| {
            let mut out = Vec::with_capacity((aa * aa) as usize);
            grid_points(scene, ts, camera, points[i].pixel, aa, &mut out);
            out
        })
        .flatten()
        .collect()
}

/// The interpolation of `points` in one or two passes, `pass` computing the
/// cells of a list of points (each twin its own): the first over every
/// point, the second over the sub-samples of the pixels `kappa` flags under
/// `importance` (none when either is off), and the two [`assemble`]d.
#[allow(clippy::too_many_arguments)]
pub fn in_passes<E>(
    scene: &PosedScene,
    ts: &TraceScene,
    camera: &Camera,
    points: &[ShadingPointIn],
    (aa, kappa): (u32, f32),
    importance: Option<&Importance>,
    mut pass: impl FnMut(&[ShadingPointIn]) -> Result<PassCells, E>,
) -> Result<ShadingVisibility, E> {
    let first = pass(points)?;
    let marked = match importance {
        Some(imp) if kappa > 0.0 => flagged(points, &first, imp, kappa),
        _ => Vec::new(),
    };
    let subs = sub_sample_points(scene, ts, camera, points, &marked, aa);
    let second = if subs.is_empty() { PassCells::default() } else { pass(&subs)? };
    Ok(assemble(camera, points, first, &marked, &subs, second))
}

/// The frame's shading visibility: the first pass's points and cells, each
/// flagged point replaced by its pixel's sub-sample points and their cells
/// (the second pass, over `subs`). Points stay in pixel order.
pub fn assemble(
    camera: &Camera,
    points: &[ShadingPointIn],
    first: PassCells,
    flagged: &[usize],
    subs: &[ShadingPointIn],
    second: PassCells,
) -> ShadingVisibility {
    let mut out = ShadingVisibility { width: camera.width, height: camera.height, points: vec![], cells: vec![] };
    if flagged.is_empty() {
        // The common case: the first pass is the output, its cells moved, not copied.
        let mut start = 0u32;
        out.points = points
            .iter()
            .zip(first.counts.iter().zip(&first.own))
            .map(|(sp, (&n, &own))| {
                let p = sp.to_point(start, n, own);
                start += n;
                p
            })
            .collect();
        out.cells = first.cells;
        return out;
    }
    let capacity = first.cells.len() + second.cells.len();
    out.cells.reserve(capacity);
    out.points.reserve(points.len() + subs.len());
    let (mut from_first, mut from_second) = (0usize, 0usize);
    let (mut next_flag, mut next_sub) = (flagged.iter().peekable(), 0usize);
    for (i, sp) in points.iter().enumerate() {
        let n = first.counts[i] as usize;
        if next_flag.peek() == Some(&&i) {
            next_flag.next();
            while next_sub < subs.len() && subs[next_sub].pixel == sp.pixel {
                let m = second.counts[next_sub] as usize;
                let start = out.cells.len() as u32;
                out.cells.extend_from_slice(&second.cells[from_second..from_second + m]);
                out.points.push(subs[next_sub].to_point(start, m as u32, second.own[next_sub]));
                from_second += m;
                next_sub += 1;
            }
        } else {
            let start = out.cells.len() as u32;
            out.cells.extend_from_slice(&first.cells[from_first..from_first + n]);
            out.points.push(sp.to_point(start, n as u32, first.own[i]));
        }
        from_first += n;
    }
    out
}
