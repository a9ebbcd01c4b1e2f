//! What the occluded parts of a point's cells take away.
//!
//! Shading integrates each lobe product over the whole hemisphere once
//! (tables) and subtracts what the point's occluded and cut cells block.
//! Two ways, chosen per lobe by its sharpness against [`ShadingParams::lambda_split`](super::ShadingParams):
//!
//! - **Wide lobes** (λ ≤ λₛ, angular width ≥ 1/√λₛ) are smooth over a cell,
//!   so their sum is integrated over each cell's occluded part by an
//!   n × n Gauss–Legendre rule in (φ, θ) with the sin θ measure
//!   ([`occluded_integral`]). A cut cell's occluded part is, per φ node,
//!   the θ interval on the blocked side of its iso-line θ = kφ + b (or the
//!   φ interval beside its meridian φ = c). The rule's error is what
//!   `tests/tests/shading.rs` bounds against an adaptive f64 quadrature.
//! - **Sharp lobes** (a sun, a near-mirror highlight, or a product with
//!   either) are narrow against the cells, so the visibility across one is
//!   a straight edge or nothing: [`visibility_at`] takes the lobe's
//!   Gaussian mass on the visible side of the nearest edge, Φ(d √λ) with d
//!   the signed angular distance from the axis to it (σ = 1/√λ for large
//!   λ): the iso-line of the cut cell under the axis, or, from a cell that
//!   is all visible or all occluded, the nearest iso-line segment (or
//!   occluded cell) within 3σ, so a penumbra runs on past cell borders.

use super::quadrature::gauss_legendre;
use crate::base_grid::{BASE, BASE_CELLS, BASE_DPHI, BASE_DTHETA, PER_DPHI, PER_DTHETA};
use avis_pipeline::artifact::{Cell, CellBoundary};
use glam::DVec3;
use std::f64::consts::{FRAC_PI_2, TAU};

/// The point's tangent frame (the cells' (φ, θ) are in the Duff ONB of the
/// shading normal, as [`crate::interpolation::cells`] builds them).
#[derive(Clone, Copy, Debug)]
pub struct PointFrame {
    /// Tangent.
    pub t: DVec3,
    /// Bitangent.
    pub b: DVec3,
    /// Shading normal.
    pub n: DVec3,
}

impl PointFrame {
    /// The frame of unit normal `n` (f32 ONB, as the cells use).
    pub fn new(n: glam::Vec3) -> Self {
        let (t, b) = crate::frame::onb(n);
        PointFrame { t: t.as_dvec3(), b: b.as_dvec3(), n: n.as_dvec3() }
    }

    /// World direction of (φ, θ).
    pub fn dir(&self, phi: f64, theta: f64) -> DVec3 {
        let (sp, cp) = phi.sin_cos();
        let (st, ct) = theta.sin_cos();
        self.t * (st * cp) + self.b * (st * sp) + self.n * ct
    }

    /// (φ ∈ [0, 2π), θ ∈ [0, π]) of a unit world direction.
    pub fn angles(&self, w: DVec3) -> (f64, f64) {
        (self.phi_of(w), self.theta_of(w))
    }

    /// φ ∈ [0, 2π) of a unit world direction.
    pub fn phi_of(&self, w: DVec3) -> f64 {
        let phi = w.dot(self.b).atan2(w.dot(self.t));
        if phi < 0.0 { phi + TAU } else { phi }
    }

    /// θ ∈ [0, π] of a unit world direction.
    pub fn theta_of(&self, w: DVec3) -> f64 {
        w.dot(self.n).clamp(-1.0, 1.0).acos()
    }
}

/// Bound on the error of [`occluded_integral`] under a rule of `n` × `n`
/// nodes on a base cell (one fewer per axis per split) for one lobe of
/// sharpness λ ≤ `lambda_split` times the cosine, over a base, once- or
/// twice-split cell, relative to the lobe's sphere integral; None for
/// rules whose bound was not measured. Measured by `tests/tests/shading.rs`
/// over 600 random cells and lobes per depth (base / once / twice split):
/// at λₛ = 16, n = 3 1.4e-3 / 4.6e-4 / 9.6e-4, stated 2.5e-3 (an
/// earlier rule with a 3 × 3 on every depth had shown 2.4e-3 on base
/// cells); n = 2 3.8e-3 / 5.4e-3 / 9.6e-4, stated
/// 6e-3; n = 1 (the midpoint, `draft`'s and `default`'s) 6.4e-2 / 5.4e-3 / 9.6e-4,
/// stated 8e-2 — the worst base cell holds the peak of a λ = 16 lobe, and
/// a point's image sums many cells whose errors are mostly far smaller:
/// the default scene at 160 × 120 reads 2.55 % with n = 1 and 2.41 % with
/// n = 2 against its 1 024-spp reference, glossy_city 2.46 / 2.29 %,
/// glossy_park 2.11 / 2.09 %, glossy_studio 3.74 % with both (96 × 72),
/// for 59 % fewer nodes (5.23 → 2.17 M on the default scene at 512 × 384).
/// These are for lobes up to λ = 16 (λₛ of `draft` and `default`); `high`
/// and `ultra` integrate lobes up to λₛ = 64 with n = 3: 9.6e-3 / 2.1e-3 /
/// 4.2e-3, stated 1.2e-2. None for a rule or λₛ not measured.
pub fn cell_quadrature_max_error(n: usize, lambda_split: f64) -> Option<f64> {
    match (n, lambda_split) {
        (1, l) if l <= 16.0 => Some(8e-2),
        (2, l) if l <= 16.0 => Some(6e-3),
        (3, l) if l <= 16.0 => Some(2.5e-3),
        (3, l) if l <= 64.0 => Some(1.2e-2),
        _ => None,
    }
}

/// Gauss–Legendre nodes per axis for cell `c` under a rule of `n` per axis
/// of a base cell: one fewer per split (at least one), so a node covers
/// about the same angle in every cell. A split cell is a quarter of its
/// parent and the integrand (λ ≤ λₛ) is as smooth across it, so fewer
/// nodes reach the base cell's error: 2 × 2 on a 15° cell errs about as a
/// 3 × 3 on a 30° one ([`cell_quadrature_max_error`]), and the default
/// scene's points have two thirds of their cells split.
pub fn nodes_for(c: &Cell, n: usize) -> usize {
    let width = (c.phi[1] - c.phi[0]) as f64;
    // round(log₂(base / width)), the widths being the base's over powers of
    // two: halve the ratio while it is at least √2 (no `log2` call per cell).
    let mut splits = 0;
    if width > 0.0 {
        let mut r = BASE_DPHI / width;
        while r >= std::f64::consts::SQRT_2 && splits < 64 {
            r *= 0.5;
            splits += 1;
        }
    }
    n.saturating_sub(splits).max(1)
}

/// ⌊x⌋ for |x| < 2⁶³ (NaN gives 0), without libm's `floor`: baseline
/// x86-64 has no rounding instruction, and the floors of the edge search
/// were 2.5 % of a floor point's shading.
fn floor_i64(x: f64) -> i64 {
    let i = x as i64;
    if (i as f64) > x { i - 1 } else { i }
}

/// Standard normal CDF.
fn phi_cdf(x: f64) -> f64 {
    0.5 * libm::erfc(-x * std::f64::consts::FRAC_1_SQRT_2)
}

/// How far (in units of the lobe's σ = 1/√λ) [`visibility_at`] looks for
/// the nearest boundary when the axis lies in a cell that is all visible
/// or all occluded: Φ(3) = 0.9987, so a boundary farther away changes the
/// fraction by less than 0.13 %.
pub const EDGE_REACH_SIGMAS: f64 = 3.0;

/// φ difference wrapped to (−π, π].
fn wrap(d: f64) -> f64 {
    if d > std::f64::consts::PI {
        d - TAU
    } else if d <= -std::f64::consts::PI {
        d + TAU
    } else {
        d
    }
}

/// A cell as the edge search (`visibility_in`) reads it: its bounds in
/// f64 and, for a cut cell, its boundary and the ends of its iso-line's
/// segment within the cell, all of which are the same for every lookup of
/// the point (a cut cell on Suzanne is read by tens of sharp lookups, and
/// the segment's ends cost two divisions and four clamps each time).
#[derive(Clone, Copy, Debug)]
pub struct Edge {
    phi: [f64; 2],
    theta: [f64; 2],
    side: Side,
}

/// An [`Edge`]'s boundary: the cell's, in f64, with its segment.
#[derive(Clone, Copy, Debug)]
enum Side {
    Visible,
    Occluded,
    /// θ = kφ + b; `segment` its part within the cell (None: it misses the cell).
    Line {
        k: f64,
        b: f64,
        visible_below: bool,
        segment: Option<[(f64, f64); 2]>,
    },
    /// φ = c (`c` as stored; the segment's φ clamped into the cell).
    Meridian {
        c: f64,
        visible_left: bool,
        segment: [(f64, f64); 2],
    },
}

impl Edge {
    /// The edge search's form of `c`.
    fn of(c: &Cell) -> Self {
        let (p0, p1) = (c.phi[0] as f64, c.phi[1] as f64);
        let (t0, t1) = (c.theta[0] as f64, c.theta[1] as f64);
        let side = match c.boundary {
            CellBoundary::Visible => Side::Visible,
            CellBoundary::Occluded => Side::Occluded,
            CellBoundary::Meridian { c: m, visible_left } => {
                let clamped = (m as f64).clamp(p0, p1);
                Side::Meridian { c: m as f64, visible_left, segment: [(clamped, t0), (clamped, t1)] }
            }
            CellBoundary::Line { k, b, visible_below } => {
                let (k, b) = (k as f64, b as f64);
                // The φ range where t0 ≤ kφ + b ≤ t1, within the cell.
                let (mut lo, mut hi) = (p0, p1);
                if k.abs() > 1e-12 {
                    let (x0, x1) = ((t0 - b) / k, (t1 - b) / k);
                    lo = lo.max(x0.min(x1));
                    hi = hi.min(x0.max(x1));
                }
                let segment = (lo <= hi).then(|| [(lo, (k * lo + b).clamp(t0, t1)), (hi, (k * hi + b).clamp(t0, t1))]);
                Side::Line { k, b, visible_below, segment }
            }
        };
        Edge { phi: [p0, p1], theta: [t0, t1], side }
    }
}

/// A thread's buffer for what a [`CellSet`] builds at its first scanning
/// lookup, reused from point to point: the cells' [`Edge`]s and where each
/// base cell's run of them starts.
#[derive(Default)]
pub struct EdgeBuffer {
    edges: Vec<Edge>,
    /// Where the cells of each base cell (row-major, `j·12 + i`) start in
    /// `edges`, and the end: the interpolation stores them base cell by
    /// base cell. None when they are not so grouped (then every lookup
    /// scans them all).
    starts: Option<[u32; BASE_CELLS + 1]>,
}

/// Squared distance from the axis (φ₀, θ₀) to cell `c`'s box, in the local
/// metric (Δφ sin θ₀, Δθ).
fn box_distance2(c: &Edge, phi: f64, theta: f64, s: f64) -> f64 {
    let ([p0, p1], [t0, t1]) = (c.phi, c.theta);
    let (a, b) = (wrap(p0 - phi), wrap(p1 - phi));
    // Inside the φ range when the wrapped ends straddle 0 (the range is under π wide).
    let dx = if a <= 0.0 && b >= 0.0 { 0.0 } else { a.abs().min(b.abs()) };
    let dy = (t0 - theta).max(theta - t1).max(0.0);
    (dx * s) * (dx * s) + dy * dy
}

/// Squared distance from the axis to the iso-line segment of cut cell `c`,
/// in the same local metric; None for a cell without a boundary.
fn segment_distance2(c: &Edge, phi: f64, theta: f64, s: f64) -> Option<f64> {
    let [a, b] = match c.side {
        Side::Meridian { segment, .. } | Side::Line { segment: Some(segment), .. } => segment,
        _ => return None,
    };
    let to_local = |(p, t): (f64, f64)| (wrap(p - phi) * s, t - theta);
    let ((ax, ay), (bx, by)) = (to_local(a), to_local(b));
    let (ex, ey) = (bx - ax, by - ay);
    let len2 = ex * ex + ey * ey;
    let u = if len2 > 0.0 { (-(ax * ex + ay * ey) / len2).clamp(0.0, 1.0) } else { 0.0 };
    let (x, y) = (ax + u * ex, ay + u * ey);
    Some(x * x + y * y)
}

/// Visible fraction of a sharp lobe of sharpness `lambda` whose axis is at
/// (φ, θ): Φ(d √λ), d the signed angular distance from the axis to the
/// nearest boundary (positive on the visible side). In a cut cell d is the
/// distance to its iso-line; in an occluded cell, minus the distance to
/// the nearest cut cell's iso-line segment; elsewhere (a visible cell, or
/// no stored cell: visible) the distance to the nearest iso-line segment or
/// occluded cell. Only cells within [`EDGE_REACH_SIGMAS`] σ count: beyond
/// that the lobe is wholly on one side (1 or 0). Reading the cell under
/// the axis alone cut a penumbra at every cell border (a finer cell grid
/// was then *less* accurate). Below the horizon the hemisphere integral
/// has already cut the lobe: 1.
pub fn visibility_at(cells: &[Cell], phi: f64, theta: f64, lambda: f64) -> f64 {
    let edges: Vec<Edge> = cells.iter().map(Edge::of).collect();
    let sqrt_l = lambda.sqrt();
    visibility_in(&[&edges], phi, theta, sin_of(theta), (sqrt_l, EDGE_REACH_SIGMAS / sqrt_l))
}

/// sin θ of an axis, kept off zero (the local metric divides by it);
/// by [`crate::trig::sin_cos`], as the quadrature's nodes.
fn sin_of(theta: f64) -> f64 {
    crate::trig::sin_cos(theta).0.max(1e-6)
}

/// [`visibility_at`] over the cells of `groups`, which must hold every
/// cell within [`EDGE_REACH_SIGMAS`] σ of the axis (and the cell under it,
/// if stored); the answer is then the same as over all the point's cells.
/// `s` is [`sin_of`] θ, `sqrt_l` is √λ and `reach` [`EDGE_REACH_SIGMAS`] / √λ.
fn visibility_in(groups: &[&[Edge]], phi: f64, theta: f64, s: f64, (sqrt_l, reach): (f64, f64)) -> f64 {
    if theta > FRAC_PI_2 {
        return 1.0;
    }
    // One pass: the cell under the axis answers at once if it is cut; else
    // the nearest iso-line segment and the nearest occluded cell, kept apart
    // (squared distances, no square root per cell) because the occluded
    // cells count only when the axis's own cell is not occluded. Each is
    // the minimum over the same cells as two passes would take: the same bits.
    let mut occluded = false;
    let (mut segment2, mut occluder2) = (reach * reach, reach * reach);
    for c in groups.iter().flat_map(|g| g.iter()) {
        let ([p0, p1], [t0, t1]) = (c.phi, c.theta);
        if phi >= p0 && phi < p1 && theta >= t0 && theta < t1 {
            match c.side {
                Side::Line { k, b, visible_below, .. } => {
                    // g = θ − kφ − b; |∇g| in the metric dθ² + sin²θ dφ².
                    let d = (theta - k * phi - b) / (1.0 + (k / s).powi(2)).sqrt();
                    return phi_cdf(if visible_below { -d } else { d } * sqrt_l);
                }
                Side::Meridian { c: m, visible_left, .. } => {
                    let d = (phi - m) * s;
                    return phi_cdf(if visible_left { -d } else { d } * sqrt_l);
                }
                Side::Occluded => occluded = true,
                Side::Visible => {}
            }
            continue;
        }
        // Cheap reject first: the θ gap alone (most cells are far in θ or φ).
        let dy = (t0 - theta).max(theta - t1).max(0.0);
        match c.side {
            Side::Occluded if dy * dy < occluder2 => {
                occluder2 = occluder2.min(box_distance2(c, phi, theta, s));
            }
            Side::Line { .. } | Side::Meridian { .. } if dy * dy < segment2 => {
                if box_distance2(c, phi, theta, s) < segment2
                    && let Some(d2) = segment_distance2(c, phi, theta, s)
                {
                    segment2 = segment2.min(d2);
                }
            }
            _ => {}
        }
    }
    let nearest2 = if occluded { segment2 } else { segment2.min(occluder2) };
    if nearest2 >= reach * reach {
        return if occluded { 0.0 } else { 1.0 };
    }
    let nearest = nearest2.sqrt();
    phi_cdf(if occluded { -nearest } else { nearest } * sqrt_l)
}

/// A point's cells with the θ range they cover, so that a sharp lobe whose
/// axis is more than [`EDGE_REACH_SIGMAS`] σ above or below every cell is
/// seen as visible without a scan: [`visibility_at`] would skip every cell
/// by its θ gap and return 1 (a cell exactly at the reach may fall either
/// way by one rounding, a change of under Φ(−3)). On a floor the cells hug
/// the horizon and most lights stand above them, so most sharp lookups
/// end here.
pub struct CellSet<'a> {
    cells: &'a [Cell],
    /// Smallest θ₀ and largest θ₁ of the cells (f64 of their f32 bounds).
    theta: (f64, f64),
    /// The cells' [`Edge`]s, in their order, and their base-cell runs,
    /// built by the first lookup that scans (a floor point's lights mostly
    /// stand above its cells and never need them; building them for every
    /// point was 4.6 % of the default scene's shading instructions).
    scan: &'a mut EdgeBuffer,
    /// Whether `scan` holds this set's cells.
    built: bool,
}

/// The base cell (row-major index) that holds `c`, if it lies within one.
fn base_cell_of(c: &Cell) -> Option<usize> {
    let (pm, tm) = (0.5 * (c.phi[0] + c.phi[1]) as f64, 0.5 * (c.theta[0] + c.theta[1]) as f64);
    let (i, j) = (floor_i64(pm * PER_DPHI) as f64, floor_i64(tm * PER_DTHETA) as f64);
    if !(0.0..BASE.0 as f64).contains(&i) || !(0.0..BASE.1 as f64).contains(&j) {
        return None;
    }
    let tol = 1e-5;
    let inside = c.phi[0] as f64 >= i * BASE_DPHI - tol
        && c.phi[1] as f64 <= (i + 1.0) * BASE_DPHI + tol
        && c.theta[0] as f64 >= j * BASE_DTHETA - tol
        && c.theta[1] as f64 <= (j + 1.0) * BASE_DTHETA + tol;
    inside.then_some(j as usize * BASE.0 as usize + i as usize)
}

impl<'a> CellSet<'a> {
    /// Whether an axis at `theta` lies more than the reach of a lobe of
    /// sharpness λ (`sqrt_l` = √λ) above or below every cell (then it is visible).
    fn outside_band(&self, theta: f64, reach: f64) -> bool {
        theta + reach <= self.theta.0 || theta - reach >= self.theta.1
    }

    /// Whether a sharp lobe at `theta` of sharpness λ (`sqrt_l` = √λ, which
    /// the caller has for the lookup too) sees none of the cells: below the
    /// horizon (the hemisphere integral has cut it) or outside the θ band;
    /// [`CellSet::visibility_at`] is then exactly 1.
    pub fn clear_of_cells(&self, theta: f64, sqrt_l: f64) -> bool {
        theta > FRAC_PI_2 || self.outside_band(theta, EDGE_REACH_SIGMAS / sqrt_l)
    }

    /// The set of `cells` (of one point), its edges to be built in `scan`.
    pub fn new(cells: &'a [Cell], scan: &'a mut EdgeBuffer) -> Self {
        let theta = cells.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), c| {
            (lo.min(c.theta[0] as f64), hi.max(c.theta[1] as f64))
        });
        CellSet { cells, theta, scan, built: false }
    }

    /// Fills `scan` with this set's edges and runs, at the first call.
    fn build(&mut self) {
        if !self.built {
            self.scan.edges.clear();
            self.scan.edges.extend(self.cells.iter().map(Edge::of));
            self.scan.starts = Self::group(self.cells);
            self.built = true;
        }
    }

    /// The start of each base cell's run of cells, if the cells come base
    /// cell by base cell, each inside its base cell.
    fn group(cells: &[Cell]) -> Option<[u32; BASE_CELLS + 1]> {
        let mut counts = [0u32; BASE_CELLS];
        let mut last = 0;
        for c in cells {
            let k = base_cell_of(c)?;
            if k < last {
                return None;
            }
            last = k;
            counts[k] += 1;
        }
        let mut starts = [0u32; BASE_CELLS + 1];
        for k in 0..BASE_CELLS {
            starts[k + 1] = starts[k] + counts[k];
        }
        Some(starts)
    }

    /// [`visibility_at`] of these cells. Only the base cells within
    /// [`EDGE_REACH_SIGMAS`] σ of the axis are scanned (the rows the reach
    /// spans in θ, the columns it spans in φ at the axis's sin θ), which
    /// hold every cell that can answer; a sharp lobe on Suzanne scanned all
    /// of a point's 45 cells twice before.
    pub fn visibility_at(&mut self, phi: f64, theta: f64, lambda: f64) -> f64 {
        self.visibility_at_root(phi, theta, lambda.sqrt())
    }

    /// [`CellSet::visibility_at`] given √λ.
    pub fn visibility_at_root(&mut self, phi: f64, theta: f64, sqrt_l: f64) -> f64 {
        let reach = EDGE_REACH_SIGMAS / sqrt_l;
        if self.outside_band(theta, reach) {
            return 1.0;
        }
        self.build();
        let EdgeBuffer { edges, starts } = &*self.scan;
        let Some(starts) = starts else {
            return visibility_in(&[edges], phi, theta, sin_of(theta), (sqrt_l, reach));
        };
        if theta > FRAC_PI_2 {
            return 1.0;
        }
        let s = sin_of(theta);
        // A margin far above the f32 rounding of the stored bounds.
        let margin = 1e-6;
        let run = |from: usize, to: usize| &edges[starts[from] as usize..starts[to] as usize];
        let (cols, rows) = (BASE.0 as i64, BASE.1 as i64);
        let row_of = |t: f64| floor_i64(t * PER_DTHETA).clamp(0, rows - 1) as usize;
        let (j_lo, j_hi) = (row_of(theta - reach - margin), row_of(theta + reach + margin));
        let half = reach / s + margin;
        let (c_lo, c_hi) = (floor_i64((phi - half) * PER_DPHI), floor_i64((phi + half) * PER_DPHI));
        let mut groups: [&[Edge]; 2 * BASE.1 as usize] = [&[]; 2 * BASE.1 as usize];
        let mut n = 0;
        for j in j_lo..=j_hi {
            let row = j * cols as usize;
            if c_hi - c_lo + 1 >= cols {
                groups[n] = run(row, row + cols as usize);
                n += 1;
            } else {
                // One or two runs of columns (the range may wrap past 2π or below 0).
                let (a, b) = (c_lo.rem_euclid(cols) as usize, c_hi.rem_euclid(cols) as usize);
                if a <= b {
                    groups[n] = run(row + a, row + b + 1);
                    n += 1;
                } else {
                    groups[n] = run(row + a, row + cols as usize);
                    groups[n + 1] = run(row, row + b + 1);
                    n += 2;
                }
            }
        }
        visibility_in(&groups[..n], phi, theta, s, (sqrt_l, reach))
    }
}

/// One node of a cell's quadrature: its angles and their sines and
/// cosines, computed once per φ node and once per (φ, θ) node, so the
/// integrand builds its direction and cosine without more trigonometry
/// (four `sin`/`cos` per node were 9 % of the default scene's shading).
#[derive(Clone, Copy, Debug)]
pub struct Node {
    /// φ (radians).
    pub phi: f64,
    /// θ (radians).
    pub theta: f64,
    /// (sin φ, cos φ).
    pub sc_phi: (f64, f64),
    /// (sin θ, cos θ).
    pub sc_theta: (f64, f64),
}

impl Node {
    /// cos θ: the node's n·ω.
    pub fn cos_theta(&self) -> f64 {
        self.sc_theta.1
    }
}

impl PointFrame {
    /// World direction of a quadrature node (the same as [`PointFrame::dir`] of its angles).
    pub fn node_dir(&self, node: &Node) -> DVec3 {
        let ((sp, cp), (st, ct)) = (node.sc_phi, node.sc_theta);
        self.t * (st * cp) + self.b * (st * sp) + self.n * ct
    }
}

/// ∫ f(ω) sin θ dφ dθ over the occluded part of cell `c` by a
/// Gauss–Legendre rule of [`nodes_for`]`(c, n)` nodes per axis (`n` for a
/// base cell), where `f(node)` gives an RGB value.
pub fn occluded_integral(c: &Cell, n: usize, mut f: impl FnMut(&Node) -> [f64; 3]) -> [f64; 3] {
    let mut out = [0.0; 3];
    occluded_nodes(c, n, |node, w| {
        let v = f(node);
        for k in 0..3 {
            out[k] += v[k] * w;
        }
    });
    out
}

/// The nodes of [`occluded_integral`]'s rule over the occluded part of
/// cell `c`, in its order, each with its weight (the Gauss–Legendre
/// weights times the half-widths times sin θ): `f(node, weight)`.
pub fn occluded_nodes(c: &Cell, n: usize, mut f: impl FnMut(&Node, f64)) {
    let rule = gauss_legendre(nodes_for(c, n));
    let (p0, p1) = (c.phi[0] as f64, c.phi[1] as f64);
    let (t0, t1) = (c.theta[0] as f64, c.theta[1] as f64);
    let mut rect = |pa: f64, pb: f64, theta_of: &dyn Fn(f64) -> (f64, f64)| {
        let (hp, mp) = (0.5 * (pb - pa), 0.5 * (pa + pb));
        if hp <= 0.0 {
            return;
        }
        for &(xp, wp) in rule {
            let phi = mp + hp * xp;
            let (ta, tb) = theta_of(phi);
            let (ht, mt) = (0.5 * (tb - ta), 0.5 * (ta + tb));
            if ht <= 0.0 {
                continue;
            }
            let sc_phi = crate::trig::sin_cos(phi);
            for &(xt, wt) in rule {
                let theta = mt + ht * xt;
                let node = Node { phi, theta, sc_phi, sc_theta: crate::trig::sin_cos(theta) };
                let w = wp * hp * wt * ht * node.sc_theta.0;
                f(&node, w);
            }
        }
    };
    match c.boundary {
        CellBoundary::Visible => {}
        CellBoundary::Occluded => rect(p0, p1, &|_| (t0, t1)),
        CellBoundary::Meridian { c: m, visible_left } => {
            let m = (m as f64).clamp(p0, p1);
            let (a, b) = if visible_left { (m, p1) } else { (p0, m) };
            rect(a, b, &|_| (t0, t1));
        }
        CellBoundary::Line { k, b, visible_below } => {
            let (k, b) = (k as f64, b as f64);
            rect(p0, p1, &|phi| {
                let edge = (k * phi + b).clamp(t0, t1);
                if visible_below { (edge, t1) } else { (t0, edge) }
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lobe_on_a_straight_edge_is_half_visible() {
        let cell = Cell {
            phi: [0.0, 1.0],
            theta: [0.5, 1.0],
            boundary: CellBoundary::Line { k: 0.0, b: 0.75, visible_below: true },
        };
        assert!((visibility_at(&[cell], 0.5, 0.75, 1e4) - 0.5).abs() < 1e-12);
        assert!(visibility_at(&[cell], 0.5, 0.70, 1e4) > 0.999);
        assert!(visibility_at(&[cell], 0.5, 0.80, 1e4) < 0.001);
        assert_eq!(visibility_at(&[cell], 2.0, 0.8, 1e4), 1.0);
    }

    /// A straight edge θ = 0.75 cuts one cell; the cells beside it are all
    /// occluded (below) or not stored (visible, above). A lobe swept across
    /// the edge and past the cut cell's borders sees the half-plane's
    /// closed form Φ(−(θ − 0.75) √λ) throughout, up to the reach cut-off
    /// Φ(−3): before the edge distance came from neighbouring cells the
    /// penumbra stopped at the cut cell's border (0 or 1 past it).
    #[test]
    fn a_penumbra_continues_past_the_cut_cells_border() {
        let cells = [
            Cell {
                phi: [0.0, 0.5],
                theta: [0.6, 0.9],
                boundary: CellBoundary::Line { k: 0.0, b: 0.75, visible_below: true },
            },
            Cell { phi: [0.0, 0.5], theta: [0.9, 1.2], boundary: CellBoundary::Occluded },
        ];
        let lambda = 400.0; // σ = 0.05: the penumbra reaches 0.15 past the edge, beyond both borders
        for i in 0..=60 {
            let theta = 0.55 + 0.01 * i as f64;
            let got = visibility_at(&cells, 0.25, theta, lambda);
            let want = phi_cdf(-(theta - 0.75) * lambda.sqrt());
            assert!((got - want).abs() <= phi_cdf(-EDGE_REACH_SIGMAS) + 1e-9, "θ {theta}: {got} vs {want}");
        }
        // Across φ = 0.5 (the cells' right border, nothing stored past it: visible),
        // the occluded cell's side is an edge too.
        let got = visibility_at(&cells, 0.55, 1.0, lambda);
        let want = phi_cdf(0.05 * 1.0f64.sin() * lambda.sqrt());
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
    }

    /// The θ-band shortcut of [`CellSet`] answers as the full scan does:
    /// random cells in one band of θ (as a floor's hug the horizon), random
    /// axes and sharpness, the same value up to the rounding of a boundary
    /// exactly at the reach (Φ(−3)).
    #[test]
    fn a_cell_set_answers_as_the_full_scan() {
        let mut u = crate::random::uniforms(11);
        let (mut shortcut, mut scanned) = (0, 0);
        for _ in 0..2000 {
            let band = (0.6 + 0.5 * u(), 0.2 + 0.2 * u());
            let cells: Vec<Cell> = (0..1 + (u() * 12.0) as usize)
                .map(|_| {
                    let (p0, t0) = (u() * 5.5, (band.0 + u() * band.1).min(1.5));
                    let (p1, t1) = ((p0 + 0.1 + 0.4 * u()) as f32, (t0 + 0.05 + 0.1 * u()).min(FRAC_PI_2) as f32);
                    let boundary = match (u() * 3.0) as u32 {
                        0 => CellBoundary::Occluded,
                        1 => CellBoundary::Meridian { c: (p0 + 0.05) as f32, visible_left: u() < 0.5 },
                        _ => CellBoundary::Line {
                            k: (u() - 0.5) as f32,
                            b: (t0 + 0.02) as f32,
                            visible_below: u() < 0.5,
                        },
                    };
                    Cell { phi: [p0 as f32, p1], theta: [t0 as f32, t1], boundary }
                })
                .collect();
            let mut buffer = EdgeBuffer::default();
            let mut set = CellSet::new(&cells, &mut buffer);
            for _ in 0..20 {
                let (phi, theta, lambda) = (u() * TAU, u() * FRAC_PI_2, 17.0 * 10f64.powf(3.0 * u()));
                let (a, b) = (set.visibility_at(phi, theta, lambda), visibility_at(&cells, phi, theta, lambda));
                assert!((a - b).abs() <= phi_cdf(-EDGE_REACH_SIGMAS), "φ {phi} θ {theta} λ {lambda}: {a} vs {b}");
                let reach = EDGE_REACH_SIGMAS / lambda.sqrt();
                if theta + reach <= set.theta.0 || theta - reach >= set.theta.1 {
                    shortcut += 1;
                } else {
                    scanned += 1;
                }
            }
        }
        println!("cell sets: {shortcut} lookups by the θ band, {scanned} scanned");
        assert!(shortcut > 1000 && scanned > 1000, "{shortcut} / {scanned}");
    }

    /// The base-cell buckets of [`CellSet`] give the same bits as the scan
    /// over all of a point's cells: cells built as the interpolation builds
    /// them (from D at the grid nodes of depth 1 and 2: a random sum of
    /// occluder caps, so the cells are cut, occluded and split), random
    /// axes (near the pole and the horizon too) and sharpness.
    #[test]
    fn base_cell_buckets_answer_as_the_full_scan() {
        use crate::interpolation::cells::{Grid, build_from_grid};
        let mut u = crate::random::uniforms(5);
        let (mut lookups, mut fractional) = (0, 0);
        for point in 0..300 {
            let depth = 1 + point % 2;
            let grid = Grid::new(depth);
            // Occluders: caps of random centre and radius; D = the largest
            // (radius − angle to centre) taken negative, clamped to ±π/8.
            let caps: Vec<(DVec3, f64)> = (0..1 + (u() * 4.0) as usize)
                .map(|_| {
                    let (p, t) = (u() * TAU, u() * FRAC_PI_2);
                    (DVec3::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos()), 0.1 + 0.5 * u())
                })
                .collect();
            let values: Vec<f32> = (0..grid.len())
                .map(|k| {
                    let (p, t) = (grid.phi[k % grid.phi.len()] as f64, grid.theta[k / grid.phi.len()] as f64);
                    let w = DVec3::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos());
                    let inside =
                        caps.iter().map(|(c, r)| r - w.dot(*c).clamp(-1.0, 1.0).acos()).fold(f64::MIN, f64::max);
                    (-inside).clamp(-0.39, 0.39) as f32
                })
                .collect();
            let cells = build_from_grid(&grid, &values, depth, glam::Vec3::Z, None);
            let mut buffer = EdgeBuffer::default();
            let mut set = CellSet::new(&cells, &mut buffer);
            set.build();
            assert!(set.scan.starts.is_some(), "the interpolation's cells come base cell by base cell");
            for _ in 0..200 {
                let theta = match (u() * 4.0) as u32 {
                    0 => u() * 0.05,
                    1 => FRAC_PI_2 - u() * 0.05,
                    _ => u() * FRAC_PI_2,
                };
                let (phi, lambda) = (u() * TAU, 17.0 * 10f64.powf(4.0 * u()));
                let (a, b) = (set.visibility_at(phi, theta, lambda), visibility_at(&cells, phi, theta, lambda));
                let reach = EDGE_REACH_SIGMAS / lambda.sqrt();
                if theta + reach <= set.theta.0 || theta - reach >= set.theta.1 {
                    continue; // the θ band's shortcut, tested above
                }
                assert_eq!(a.to_bits(), b.to_bits(), "φ {phi} θ {theta} λ {lambda}: {a} vs {b}");
                lookups += 1;
                fractional += usize::from(a > 0.0 && a < 1.0);
            }
        }
        println!("{lookups} bucketed lookups, {fractional} in a penumbra");
        assert!(lookups > 20_000 && fractional > 2_000, "{lookups} / {fractional}");
    }

    #[test]
    fn an_occluded_cell_integrates_its_solid_angle() {
        let cell = Cell { phi: [0.2, 0.9], theta: [0.1, 0.6], boundary: CellBoundary::Occluded };
        let got = occluded_integral(&cell, 4, |_| [1.0; 3])[0];
        let f = |x: f32| x as f64;
        let want = (f(cell.phi[1]) - f(cell.phi[0])) * (f(cell.theta[0]).cos() - f(cell.theta[1]).cos());
        assert!((got - want).abs() < 1e-9, "{got} vs {want}");
    }
}
