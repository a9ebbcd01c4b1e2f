//! Cells of a shading point's hemisphere (paper Eq. 5).

use super::blend::{Field, MAX_BLEND, NodeCache};
use crate::visibility_maps::onb;
use avis_pipeline::artifact::{Cell, CellBoundary};
use glam::Vec3;
use std::f32::consts::{FRAC_PI_2, TAU};

/// Base grid: 12 cells in φ, 3 in θ over [0, π/2] (30° × 30°). Their
/// angular radius (≤ 0.36 rad) is below D_max = π/8, so a cell deep in
/// visible space is proven visible without splitting.
pub const BASE: (u32, u32) = (12, 3);

struct Frame {
    t: Vec3,
    b: Vec3,
    n: Vec3,
}

/// Where a point's D at a grid node comes from: its field, memoised
/// (neighbouring cells share their corners, and each D costs a bilinear
/// lookup in up to four maps), or a grid of values the GPU twin evaluated
/// at every node the subdivision can ask for ([`Grid`]). Nodes are indexed
/// (i, j) in the [`Grid`] of the subdivision's depth: the recursion halves
/// index ranges, and reads a node's angle from the grid, whose values are
/// the f32 midpoints the recursion on angles computed (the same bits).
trait DSource {
    fn d(&mut self, i: usize, j: usize) -> f32;
}

/// The field's D, memoised by grid node (NaN: not yet evaluated). The
/// nodes' sines and cosines come from [`NodeTrig`].
struct Memo<'a, 'f> {
    field: &'a Field<'f>,
    frame: Frame,
    trig: &'static NodeTrig,
    values: &'a mut Vec<f32>,
    /// The thread's per-map node values and this point's blocks in it,
    /// where the point's frame is one many points share.
    shared: Option<(&'a mut NodeCache, [usize; MAX_BLEND])>,
}

/// sin and cos of every node angle of the [`Grid`] of one depth, computed
/// once per process: the f32 `sin_cos` of the same values the recursion
/// would pass, so the directions keep their bits (and match the GPU twin's
/// uploaded node table).
struct NodeTrig {
    /// (sin φᵢ, cos φᵢ).
    phi: Vec<(f32, f32)>,
    /// (sin θⱼ, cos θⱼ).
    theta: Vec<(f32, f32)>,
    /// sin θⱼ by `f32::sin`, as the subdivision's cell radius takes it.
    theta_sin: Vec<f32>,
    /// The node angles.
    grid: Grid,
}

fn node_trig(depth: u32) -> &'static NodeTrig {
    static TABLES: [std::sync::OnceLock<NodeTrig>; 9] = [const { std::sync::OnceLock::new() }; 9];
    TABLES[depth as usize].get_or_init(|| {
        let g = Grid::new(depth);
        NodeTrig {
            phi: g.phi.iter().map(|p| p.sin_cos()).collect(),
            theta: g.theta.iter().map(|t| t.sin_cos()).collect(),
            theta_sin: g.theta.iter().map(|t| t.sin()).collect(),
            grid: g,
        }
    })
}

impl<'a, 'f> Memo<'a, 'f> {
    /// The memo of `field`, its node values in `values` (reused: cleared and refilled with NaN).
    fn new(field: &'a Field<'f>, frame: Frame, depth: u32, values: &'a mut Vec<f32>) -> Self {
        let trig = node_trig(depth);
        let (n_phi, n_theta) = (trig.phi.len(), trig.theta.len());
        values.clear();
        values.resize(n_phi * n_theta, f32::NAN);
        Memo { field, frame, trig, values, shared: None }
    }
}

impl DSource for Memo<'_, '_> {
    // The hit (a node already evaluated) inlined into the subdivision; the
    // evaluation out of line.
    #[inline]
    fn d(&mut self, i: usize, j: usize) -> f32 {
        // Every node of the pole row is the normal itself (sin θ = 0 zeroes
        // the tangent terms, so the direction has the normal's bits): one
        // slot for the row, the first. A point's base cells alone ask for
        // 13 of them (2.2 M of the default scene's 19.6 M node values).
        let i = if j == 0 { 0 } else { i };
        let v = self.values[j * self.trig.phi.len() + i];
        if v.is_nan() { self.evaluate(i, j) } else { v }
    }
}

impl Memo<'_, '_> {
    /// D at node (i, j), stored in its slot.
    #[inline(never)]
    fn evaluate(&mut self, i: usize, j: usize) -> f32 {
        let node = j * self.trig.phi.len() + i;
        let ((sp, cp), (st, ct)) = (self.trig.phi[i], self.trig.theta[j]);
        let f = &self.frame;
        let w = || f.t * (st * cp) + f.b * (st * sp) + f.n * ct;
        let v = match &mut self.shared {
            // The direction only for the maps whose value at this node is not cached yet.
            Some((cache, blocks)) => cache.d(self.field, blocks, node, w),
            None => self.field.d(w()),
        };
        self.values[node] = v;
        v
    }
}

/// D read from a grid of node values (see [`Grid`]), `values[j·Nφ + i]`.
struct GridSource<'a> {
    n_phi: usize,
    values: &'a [f32],
}

impl DSource for GridSource<'_> {
    fn d(&mut self, i: usize, j: usize) -> f32 {
        self.values[j * self.n_phi + i]
    }
}

/// Every (φ, θ) the subdivision to `depth` can evaluate: the base grid's
/// edges halved `depth + 1` times (the last for the centres of the finest
/// cells), each value by the f32 expressions of a recursion on angles
/// (`k·2π/12`, then midpoints `½(a + b)`). The subdivision halves node
/// index ranges and reads its cells' bounds here.
#[derive(Clone, Debug)]
pub struct Grid {
    /// φ nodes, ascending, 0 to 2π.
    pub phi: Vec<f32>,
    /// θ nodes, ascending, 0 to π/2.
    pub theta: Vec<f32>,
}

impl Grid {
    /// The grid for cell depth `depth`.
    pub fn new(depth: u32) -> Self {
        let halve = |mut v: Vec<f32>| {
            for _ in 0..=depth {
                let mut next = Vec::with_capacity(2 * v.len());
                for w in v.windows(2) {
                    next.push(w[0]);
                    next.push(0.5 * (w[0] + w[1]));
                }
                next.push(*v.last().expect("non-empty"));
                v = next;
            }
            v
        };
        let (np, nt) = BASE;
        Grid {
            phi: halve((0..=np).map(|i| i as f32 * TAU / np as f32).collect()),
            theta: halve((0..=nt).map(|j| j as f32 * FRAC_PI_2 / nt as f32).collect()),
        }
    }

    /// Node count (φ fastest).
    pub fn len(&self) -> usize {
        self.phi.len() * self.theta.len()
    }

    /// Always false: a grid has the base corners at least.
    pub fn is_empty(&self) -> bool {
        false
    }
}

/// |D| below this (radians) counts as on the boundary, and visible: the
/// horizon of a flat sample is exactly D = 0 up to f32 rounding.
pub const ZERO: f32 = 1e-5;

/// The leaf over node ranges `i` (φ) and `j` (θ).
fn leaf<S: DSource>(m: &mut S, trig: &NodeTrig, i: [usize; 2], j: [usize; 2]) -> Cell {
    let g = &trig.grid;
    let (phi, theta) = ([g.phi[i[0]], g.phi[i[1]]], [g.theta[j[0]], g.theta[j[1]]]);
    let nodes = [(i[0], j[0]), (i[1], j[0]), (i[1], j[1]), (i[0], j[1])];
    let corners = [(phi[0], theta[0]), (phi[1], theta[0]), (phi[1], theta[1]), (phi[0], theta[1])];
    let d: [f32; 4] = nodes.map(|(a, b)| m.d(a, b)).map(|x| if x.abs() < ZERO { 0.0 } else { x });
    if d.iter().all(|&x| x >= 0.0) {
        return Cell { phi, theta, boundary: CellBoundary::Visible };
    }
    if d.iter().all(|&x| x < 0.0) {
        return Cell { phi, theta, boundary: CellBoundary::Occluded };
    }
    // At most four crossings (a saddle); no allocation per leaf.
    let mut crossings = [(0.0f32, 0.0f32); 4];
    let mut count = 0;
    for e in 0..4 {
        let (a, b) = (e, (e + 1) % 4);
        if (d[a] >= 0.0) != (d[b] >= 0.0) {
            let s = d[a] / (d[a] - d[b]);
            let (pa, ta) = corners[a];
            let (pb, tb) = corners[b];
            crossings[count] = (pa + (pb - pa) * s, ta + (tb - ta) * s);
            count += 1;
        }
    }
    let vis_corner = corners[d.iter().position(|&x| x >= 0.0).expect("mixed signs")];
    if count != 2 {
        // A saddle (four crossings): the centre decides.
        let c = m.d((i[0] + i[1]) / 2, (j[0] + j[1]) / 2);
        return Cell { phi, theta, boundary: if c >= 0.0 { CellBoundary::Visible } else { CellBoundary::Occluded } };
    }
    let ((p1, t1), (p2, t2)) = (crossings[0], crossings[1]);
    let boundary = if (p2 - p1).abs() <= 1e-6 * (phi[1] - phi[0]) {
        let c = 0.5 * (p1 + p2);
        CellBoundary::Meridian { c, visible_left: vis_corner.0 < c }
    } else {
        let k = (t2 - t1) / (p2 - p1);
        let b = t1 - k * p1;
        CellBoundary::Line { k, b, visible_below: vis_corner.1 < k * vis_corner.0 + b }
    };
    Cell { phi, theta, boundary }
}

/// Splits the cell over node ranges `i` (φ) and `j` (θ) while |D| at its
/// centre is below its angular radius, `depth` more times at most.
fn split<S: DSource>(m: &mut S, trig: &NodeTrig, i: [usize; 2], j: [usize; 2], depth: u32, out: &mut Vec<Cell>) {
    let g = &trig.grid;
    let (ic, jc) = ((i[0] + i[1]) / 2, (j[0] + j[1]) / 2);
    // The radius from the cell's angles and its centre's sine (a node's).
    let radius = || {
        let (dphi, dtheta) = (g.phi[i[1]] - g.phi[i[0]], g.theta[j[1]] - g.theta[j[0]]);
        0.5 * ((dphi * trig.theta_sin[jc]).powi(2) + dtheta.powi(2)).sqrt()
    };
    if depth > 0 && m.d(ic, jc).abs() < radius() {
        for (a, b) in
            [([i[0], ic], [j[0], jc]), ([ic, i[1]], [j[0], jc]), ([i[0], ic], [jc, j[1]]), ([ic, i[1]], [jc, j[1]])]
        {
            split(m, trig, a, b, depth - 1, out);
        }
    } else {
        // Only occluded and cut cells are kept: the rest of the hemisphere is visible.
        let cell = leaf(m, trig, i, j);
        if cell.boundary != CellBoundary::Visible {
            out.push(cell);
        }
    }
}

/// The occluded and cut cells of the hemisphere about `normal` (φ, θ in the
/// Duff ONB of `normal`); every direction outside them is visible.
pub fn build(field: &Field<'_>, normal: Vec3, depth: u32) -> Vec<Cell> {
    let mut out = Vec::new();
    build_into(field, normal, depth, &mut Vec::new(), &mut out);
    out
}

/// [`build`], appending the cells to `out`, with `memo` a buffer the
/// caller reuses from point to point.
pub fn build_into(field: &Field<'_>, normal: Vec3, depth: u32, memo: &mut Vec<f32>, out: &mut Vec<Cell>) {
    build_shared(field, normal, depth, memo, None, out);
}

/// [`build_into`] for a point whose frame (`normal`, by its bits) is one
/// that many points share, numbered `frame`: the blended maps' values at
/// the nodes come from (and go to) the thread's `cache`. The same cells.
pub fn build_shared(
    field: &Field<'_>,
    normal: Vec3,
    depth: u32,
    memo: &mut Vec<f32>,
    shared: Option<(&mut NodeCache, u32)>,
    out: &mut Vec<Cell>,
) {
    let n = normal.normalize_or(Vec3::Y);
    let (t, b) = onb(n);
    let mut memo = Memo::new(field, Frame { t, b, n }, depth, memo);
    if let Some((cache, frame)) = shared
        && let Some(blocks) = cache.blocks_for(field, frame)
    {
        memo.shared = Some((cache, blocks));
    }
    cells_from(&mut memo, depth, out);
}

/// Nodes of the [`Grid`] of `depth` (what a [`NodeCache`] block holds).
pub fn node_count(depth: u32) -> usize {
    let trig = node_trig(depth);
    trig.phi.len() * trig.theta.len()
}

/// The same cells from D at every node of `grid` (`values[j·Nφ + i]`,
/// `grid` built for `depth`).
pub fn build_from_grid(grid: &Grid, values: &[f32], depth: u32) -> Vec<Cell> {
    assert_eq!(grid.len(), node_count(depth), "the grid of depth {depth}");
    let mut out = Vec::new();
    cells_from(&mut GridSource { n_phi: grid.phi.len(), values }, depth, &mut out);
    out
}

/// Appends the occluded and cut leaves to `out`, base cell by base cell
/// (row-major in (θ, φ)), each base cell's leaves together: the order
/// shading's [`crate::shading::cells::CellSet`] buckets them by.
fn cells_from<S: DSource>(m: &mut S, depth: u32, out: &mut Vec<Cell>) {
    let trig = node_trig(depth);
    // A base cell spans 2^(depth + 1) steps of the grid each way.
    let step = 1usize << (depth + 1);
    let (np, nt) = BASE;
    for j in 0..nt as usize {
        for i in 0..np as usize {
            split(m, trig, [i * step, (i + 1) * step], [j * step, (j + 1) * step], depth, out);
        }
    }
}

/// Solid angle of a cell's rectangle.
pub fn solid_angle(c: &Cell) -> f64 {
    (c.phi[1] - c.phi[0]) as f64 * ((c.theta[0] as f64).cos() - (c.theta[1] as f64).cos())
}

/// Visible solid angle of a point's hemisphere: 2π less the occluded parts of its cells.
pub fn point_visible_solid_angle(cells: &[Cell]) -> f64 {
    std::f64::consts::TAU - cells.iter().map(|c| solid_angle(c) - visible_solid_angle(c)).sum::<f64>()
}

/// The visible solid angle of a cell (16-point midpoint rule in φ for cut cells).
pub fn visible_solid_angle(c: &Cell) -> f64 {
    let (p0, p1) = (c.phi[0] as f64, c.phi[1] as f64);
    let (t0, t1) = (c.theta[0] as f64, c.theta[1] as f64);
    let band = |a: f64, b: f64| (a.cos() - b.cos()).max(0.0);
    match c.boundary {
        CellBoundary::Visible => (p1 - p0) * band(t0, t1),
        CellBoundary::Occluded => 0.0,
        CellBoundary::Meridian { c: m, visible_left } => {
            let m = (m as f64).clamp(p0, p1);
            (if visible_left { m - p0 } else { p1 - m }) * band(t0, t1)
        }
        CellBoundary::Line { k, b, visible_below } => {
            let n = 16;
            let dp = (p1 - p0) / n as f64;
            (0..n)
                .map(|s| {
                    let phi = p0 + (s as f64 + 0.5) * dp;
                    let edge = (k as f64 * phi + b as f64).clamp(t0, t1);
                    dp * if visible_below { band(t0, edge) } else { band(edge, t1) }
                })
                .sum()
        }
    }
}
