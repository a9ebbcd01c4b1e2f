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
//!   a straight edge or nothing: [`visibility_at`] reads the cell under the
//!   lobe's axis and, in a cut cell, the lobe's Gaussian mass on the
//!   visible side of the iso-line, Φ(d √λ) with d the signed angular
//!   distance from the axis to the line (σ = 1/√λ for large λ).

use super::quadrature::gauss_legendre;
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
        let phi = w.dot(self.b).atan2(w.dot(self.t));
        (if phi < 0.0 { phi + TAU } else { phi }, w.dot(self.n).clamp(-1.0, 1.0).acos())
    }
}

/// Bound on the error of [`occluded_integral`] with the default 3 × 3 rule
/// for one lobe of sharpness λ ≤ λₛ = 16 times the cosine, over a base or
/// once-split cell, relative to the lobe's sphere integral (measured by
/// `tests/tests/shading.rs` on 400 random cells and lobes: 4.9e-4, so 1e-3).
pub const CELL_QUADRATURE_MAX_ERROR: f64 = 1e-3;

/// Standard normal CDF.
fn phi_cdf(x: f64) -> f64 {
    0.5 * libm::erfc(-x * std::f64::consts::FRAC_1_SQRT_2)
}

/// Visible fraction of a sharp lobe of sharpness `lambda` whose axis is at
/// (φ, θ): 1 outside every stored cell (and below the horizon, where the
/// hemisphere integral has already cut the lobe), 0 in an occluded cell,
/// Φ(d √λ) in a cut cell.
pub fn visibility_at(cells: &[Cell], phi: f64, theta: f64, lambda: f64) -> f64 {
    if theta > FRAC_PI_2 {
        return 1.0;
    }
    for c in cells {
        let (p0, p1) = (c.phi[0] as f64, c.phi[1] as f64);
        let (t0, t1) = (c.theta[0] as f64, c.theta[1] as f64);
        if phi < p0 || phi >= p1 || theta < t0 || theta >= t1 {
            continue;
        }
        let s = theta.sin().max(1e-6);
        let d_visible = match c.boundary {
            CellBoundary::Visible => return 1.0,
            CellBoundary::Occluded => return 0.0,
            CellBoundary::Line { k, b, visible_below } => {
                let (k, b) = (k as f64, b as f64);
                // g = θ − kφ − b; |∇g| in the metric dθ² + sin²θ dφ².
                let d = (theta - k * phi - b) / (1.0 + (k / s).powi(2)).sqrt();
                if visible_below { -d } else { d }
            }
            CellBoundary::Meridian { c: m, visible_left } => {
                let d = (phi - m as f64) * s;
                if visible_left { -d } else { d }
            }
        };
        return phi_cdf(d_visible * lambda.sqrt());
    }
    1.0
}

/// ∫ f(ω) sin θ dφ dθ over the occluded part of cell `c` by an n × n
/// Gauss–Legendre rule, where `f(φ, θ)` accumulates into an RGB sum.
pub fn occluded_integral(c: &Cell, n: usize, mut f: impl FnMut(f64, f64) -> [f64; 3]) -> [f64; 3] {
    let rule = gauss_legendre(n);
    let (p0, p1) = (c.phi[0] as f64, c.phi[1] as f64);
    let (t0, t1) = (c.theta[0] as f64, c.theta[1] as f64);
    let mut out = [0.0; 3];
    let mut add = |phi: f64, theta: f64, w: f64, out: &mut [f64; 3]| {
        let v = f(phi, theta);
        let w = w * theta.sin();
        for k in 0..3 {
            out[k] += v[k] * w;
        }
    };
    let mut rect = |pa: f64, pb: f64, theta_of: &dyn Fn(f64) -> (f64, f64), out: &mut [f64; 3]| {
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
            for &(xt, wt) in rule {
                add(phi, mt + ht * xt, wp * hp * wt * ht, out);
            }
        }
    };
    match c.boundary {
        CellBoundary::Visible => {}
        CellBoundary::Occluded => rect(p0, p1, &|_| (t0, t1), &mut out),
        CellBoundary::Meridian { c: m, visible_left } => {
            let m = (m as f64).clamp(p0, p1);
            let (a, b) = if visible_left { (m, p1) } else { (p0, m) };
            rect(a, b, &|_| (t0, t1), &mut out);
        }
        CellBoundary::Line { k, b, visible_below } => {
            let (k, b) = (k as f64, b as f64);
            rect(
                p0,
                p1,
                &|phi| {
                    let edge = (k * phi + b).clamp(t0, t1);
                    if visible_below { (edge, t1) } else { (t0, edge) }
                },
                &mut out,
            );
        }
    }
    out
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

    #[test]
    fn an_occluded_cell_integrates_its_solid_angle() {
        let cell = Cell { phi: [0.2, 0.9], theta: [0.1, 0.6], boundary: CellBoundary::Occluded };
        let got = occluded_integral(&cell, 4, |_, _| [1.0; 3])[0];
        let f = |x: f32| x as f64;
        let want = (f(cell.phi[1]) - f(cell.phi[0])) * (f(cell.theta[0]).cos() - f(cell.theta[1]).cos());
        assert!((got - want).abs() < 1e-9, "{got} vs {want}");
    }
}
