//! Cells of a shading point's hemisphere (paper Eq. 5).

use super::blend::{Field, MAX_BLEND, NodeCache};
use super::importance::Importance;
use crate::base_grid::BASE;
use crate::visibility_maps::onb;
use avis_pipeline::artifact::{Cell, CellBoundary};
use glam::Vec3;
use std::f32::consts::{FRAC_PI_2, TAU};

#[derive(Clone, Copy)]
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

/// The field's D, memoised by node of the ordinary grid (NaN: not yet
/// evaluated); the nodes only the lighting's splits reach (few: bright cut
/// cells) are evaluated as asked, so the memo stays the ordinary grid's
/// size. The nodes' sines and cosines come from [`NodeTrig`].
struct Memo<'a, 'f> {
    field: &'a Field<'f>,
    frame: Frame,
    trig: &'static NodeTrig,
    /// The lighting's levels: node (i, j) of the full grid is node
    /// (i, j) >> `shift` of the ordinary one where both are multiples of 2^shift.
    shift: u32,
    /// φ nodes of the ordinary grid.
    n_phi: usize,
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
    /// The memo of `field` for the grid of `depth` plus `extra` levels, the
    /// ordinary grid's values in `values` (reused: cleared and refilled with NaN).
    fn new(field: &'a Field<'f>, frame: Frame, (depth, extra): (u32, u32), values: &'a mut Vec<f32>) -> Self {
        let trig = node_trig(depth + extra);
        let ordinary = node_trig(depth);
        let n_phi = ordinary.phi.len();
        values.clear();
        values.resize(n_phi * ordinary.theta.len(), f32::NAN);
        Memo { field, frame, trig, shift: extra, n_phi, values, shared: None }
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
        let mask = (1usize << self.shift) - 1;
        if (i | j) & mask != 0 {
            return self.between(i, j);
        }
        let node = (j >> self.shift) * self.n_phi + (i >> self.shift);
        let v = self.values[node];
        if v.is_nan() { self.evaluate(i, j, node) } else { v }
    }
}

/// The direction of node (i, j) of `trig`'s grid in `f`.
#[inline]
fn direction(trig: &NodeTrig, f: &Frame, i: usize, j: usize) -> Vec3 {
    let ((sp, cp), (st, ct)) = (trig.phi[i], trig.theta[j]);
    f.t * (st * cp) + f.b * (st * sp) + f.n * ct
}

impl Memo<'_, '_> {
    /// D at node (i, j) of the full grid, ordinary node `node`, stored in its slot.
    #[inline(never)]
    fn evaluate(&mut self, i: usize, j: usize, node: usize) -> f32 {
        let (trig, f) = (self.trig, &self.frame);
        let w = || direction(trig, f, i, j);
        let v = match &mut self.shared {
            // The direction only for the maps whose value at this node is not cached yet.
            Some((cache, blocks)) => cache.d(self.field, blocks, node, w),
            None => self.field.d(w()),
        };
        self.values[node] = v;
        v
    }

    /// D at a node only the lighting's splits reach, not memoised.
    #[inline(never)]
    fn between(&self, i: usize, j: usize) -> f32 {
        self.field.d(direction(self.trig, &self.frame, i, j))
    }
}

/// D read from a grid of node values of the ordinary depth (see [`Grid`]),
/// `values[j·Nφ + i]`; the nodes only the lighting's splits reach from the
/// point's field, as the memo evaluates them.
struct GridSource<'a, 'f> {
    n_phi: usize,
    values: &'a [f32],
    /// The lighting's levels (see [`Memo`]).
    shift: u32,
    /// The field, the full grid's angles and the point's frame, for the deeper nodes.
    deeper: Option<(&'a Field<'f>, &'static NodeTrig, Frame)>,
}

impl DSource for GridSource<'_, '_> {
    fn d(&mut self, i: usize, j: usize) -> f32 {
        let mask = (1usize << self.shift) - 1;
        match &self.deeper {
            Some((field, trig, frame)) if (i | j) & mask != 0 => field.d(direction(trig, frame, i, j)),
            _ => self.values[(j >> self.shift) * self.n_phi + (i >> self.shift)],
        }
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

/// Splits past `cell_depth` where the lighting is bright: a cut cell at
/// the last ordinary level is split up to `levels` more times while the
/// lighting's bound over it reaches τ of E_ref ([`Importance`]).
#[derive(Clone, Copy, Debug)]
pub struct LightingSplit<'a> {
    /// The bound of the frame's lighting, built for cells of `cell_depth` ([`max_radius`]).
    pub importance: &'a Importance,
    /// τ.
    pub tau: f32,
    /// Most splits past `cell_depth`.
    pub levels: u32,
}

impl LightingSplit<'_> {
    /// The splits past `depth` a subdivision may take: `levels`, or none without one.
    pub fn levels_of(split: Option<&Self>) -> u32 {
        split.map_or(0, |s| s.levels)
    }
}

/// The side (radians) of a leaf at `depth`: a base cell's 30° halved `depth` times.
pub fn leaf_side(depth: u32) -> f32 {
    (TAU / BASE.0 as f32) / (1u32 << depth) as f32
}

/// The largest angular radius of a leaf at `depth` (its half-diagonal at
/// the equator): what an [`Importance`] built for lighting splits past
/// `depth` must reach.
pub fn max_radius(depth: u32) -> f32 {
    0.5 * std::f32::consts::SQRT_2 * leaf_side(depth)
}

/// What a subdivision splits by besides D: the point's frame, for the
/// lighting's splits past the ordinary depth.
struct Rule<'a> {
    frame: Frame,
    lighting: Option<&'a LightingSplit<'a>>,
}

impl Rule<'_> {
    /// Whether the cell over node ranges `i`, `j` (centre node `ic`, `jc`) may carry τ of E_ref.
    fn bright(&self, trig: &NodeTrig, i: [usize; 2], j: [usize; 2], (ic, jc): (usize, usize)) -> bool {
        let Some(l) = self.lighting else { return false };
        let g = &trig.grid;
        let w = direction(trig, &self.frame, ic, jc);
        let omega = (g.phi[i[1]] - g.phi[i[0]]) * (trig.theta[j[0]].1 - trig.theta[j[1]].1);
        l.importance.worth_splitting(w, omega, trig.theta[j[0]].1, l.tau)
    }
}

/// Splits the cell over node ranges `i` (φ) and `j` (θ) while |D| at its
/// centre is below its angular radius, `depth` more times at most; then a
/// cut leaf `extra` more times where [`Rule::bright`].
#[allow(clippy::too_many_arguments)]
fn split<S: DSource>(
    m: &mut S,
    rule: &Rule<'_>,
    trig: &NodeTrig,
    i: [usize; 2],
    j: [usize; 2],
    depth: u32,
    extra: u32,
    out: &mut Vec<Cell>,
) {
    let g = &trig.grid;
    let (ic, jc) = ((i[0] + i[1]) / 2, (j[0] + j[1]) / 2);
    // The radius from the cell's angles and its centre's sine (a node's).
    let radius = || {
        let (dphi, dtheta) = (g.phi[i[1]] - g.phi[i[0]], g.theta[j[1]] - g.theta[j[0]]);
        0.5 * ((dphi * trig.theta_sin[jc]).powi(2) + dtheta.powi(2)).sqrt()
    };
    if depth > 0 && m.d(ic, jc).abs() < radius() {
        for (a, b) in quarters(i, j, (ic, jc)) {
            split(m, rule, trig, a, b, depth - 1, extra, out);
        }
        return;
    }
    // Only occluded and cut cells are kept: the rest of the hemisphere is visible.
    let cell = leaf(m, trig, i, j);
    match cell.boundary {
        CellBoundary::Visible => {}
        // A cut cell past the ordinary depth: split again where the lighting is bright.
        CellBoundary::Line { .. } | CellBoundary::Meridian { .. }
            if depth == 0 && extra > 0 && rule.bright(trig, i, j, (ic, jc)) =>
        {
            for (a, b) in quarters(i, j, (ic, jc)) {
                split(m, rule, trig, a, b, 0, extra - 1, out);
            }
        }
        _ => out.push(cell),
    }
}

/// The four quarters of the cell over node ranges `i`, `j` whose centre node is `c`.
fn quarters(i: [usize; 2], j: [usize; 2], (ic, jc): (usize, usize)) -> [([usize; 2], [usize; 2]); 4] {
    [([i[0], ic], [j[0], jc]), ([ic, i[1]], [j[0], jc]), ([i[0], ic], [jc, j[1]]), ([ic, i[1]], [jc, j[1]])]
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
    build_shared(field, normal, (depth, None), memo, None, out);
}

/// [`build_into`] for a point whose frame (`normal`, by its bits) is one
/// that many points share, numbered `frame`: the blended maps' values at
/// the nodes come from (and go to) the thread's `cache`, whose blocks hold
/// the ordinary grid of `depth`. The same cells.
pub fn build_shared(
    field: &Field<'_>,
    normal: Vec3,
    (depth, lighting): (u32, Option<&LightingSplit<'_>>),
    memo: &mut Vec<f32>,
    shared: Option<(&mut NodeCache, u32)>,
    out: &mut Vec<Cell>,
) {
    let n = normal.normalize_or(Vec3::Y);
    let (t, b) = onb(n);
    let frame = Frame { t, b, n };
    let extra = LightingSplit::levels_of(lighting);
    let mut memo = Memo::new(field, frame, (depth, extra), memo);
    if let Some((cache, frame)) = shared
        && let Some(blocks) = cache.blocks_for(field, frame)
    {
        memo.shared = Some((cache, blocks));
    }
    let rule = Rule { frame, lighting };
    cells_from(&mut memo, &rule, depth, out);
}

/// Nodes of the [`Grid`] of `depth` (what a [`NodeCache`] block holds).
pub fn node_count(depth: u32) -> usize {
    let trig = node_trig(depth);
    trig.phi.len() * trig.theta.len()
}

/// The same cells from D at every node of `grid` (`values[j·Nφ + i]`,
/// `grid` built for `depth`) for the point of normal `normal`; with the
/// lighting's splits, the nodes past `depth` from the point's `field` (the
/// GPU twin evaluates the ordinary grid, the CPU the few deeper nodes, as
/// the CPU twin does).
pub fn build_from_grid(
    grid: &Grid,
    values: &[f32],
    depth: u32,
    normal: Vec3,
    lighting: Option<(&LightingSplit<'_>, &Field<'_>)>,
) -> Vec<Cell> {
    assert_eq!(grid.len(), node_count(depth), "the grid of depth {depth}");
    let n = normal.normalize_or(Vec3::Y);
    let (t, b) = onb(n);
    let split = lighting.map(|(s, _)| s);
    let shift = LightingSplit::levels_of(split);
    let frame = Frame { t, b, n };
    let deeper = lighting.map(|(_, field)| (field, node_trig(depth + shift), frame));
    let mut out = Vec::new();
    let rule = Rule { frame, lighting: split };
    cells_from(&mut GridSource { n_phi: grid.phi.len(), values, shift, deeper }, &rule, depth, &mut out);
    out
}

/// Appends the occluded and cut leaves to `out`, base cell by base cell
/// (row-major in (θ, φ)), each base cell's leaves together: the order
/// shading's [`crate::shading::cells::CellSet`] buckets them by.
fn cells_from<S: DSource>(m: &mut S, rule: &Rule<'_>, depth: u32, out: &mut Vec<Cell>) {
    let extra = LightingSplit::levels_of(rule.lighting);
    let trig = node_trig(depth + extra);
    // A base cell spans 2^(depth + extra + 1) steps of the grid each way.
    let step = 1usize << (depth + extra + 1);
    let (np, nt) = BASE;
    for j in 0..nt as usize {
        for i in 0..np as usize {
            split(m, rule, trig, [i * step, (i + 1) * step], [j * step, (j + 1) * step], depth, extra, out);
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
