//! The joint fit: every entry refined for what the lookup makes of it
//! between entries, not only at its own (α, θo).
//!
//! A lookup blends the four entries around (α, θo) slot by slot (`blend`
//! in the parent module). Fitted one by one, each entry is the best fit at
//! its own node, but nothing asks the blend of neighbouring entries to be a fit:
//! on the 16 × 12 table the lookup midway between α entries 0.63 and 1 erred
//! by 0.22 at θo 83° where the four entries around erred by 0.03 at most,
//! and a glossy sphere of α 0.8 was 3.6 % too bright (docs/shading.md).
//!
//! The objective is the sum, over the table, of each entry's squared
//! relative L2 error of f·cos and the same error of the lookup at every
//! probe between entries: the middle of each edge of the grid (ln α or θo
//! halfway) and the centre of each cell. Each entry's share of that sum
//! depends on its own parameters and on the entries of the probes it takes
//! part in, so the fit lowers it entry by entry (Gauss–Seidel, a
//! Levenberg–Marquardt step on the entry's 3 (M + 1) parameters through the
//! lookup's own blend, its Jacobian by differences). Entries of one colour
//! of a 2 × 2 colouring share no probe, so they are refined in parallel and
//! the result does not depend on the thread count.

use super::fit::{NEGATIVE_WEIGHT, Quadrature, decode_all, lm_numeric, model_energy, quadrature};
use super::{BrdfFitParams, LobeCoords, blend};
use rayon::prelude::*;

/// Passes over the whole table. The objective (`avis fit-brdf -vv` logs it)
/// on the M = 4 tables, before and after passes 1 and 2: 16 × 12 67.5,
/// 63.5, 63.0; 32 × 24 252, 238, 237. With the blend of ln |a| a third pass
/// bought under 0.3 %.
pub const SWEEPS: usize = 2;

/// Levenberg–Marquardt iterations per entry and pass.
const ITERATIONS: usize = 12;

/// Quadrature points per axis at a probe (the entries' own use the fit's).
const PROBE_SAMPLES: u32 = 24;

/// A point between entries where the lookup is judged.
struct Probe {
    q: Quadrature,
    /// √(Σ w t²): the residuals divided by it make a relative L2 error.
    norm: f64,
    /// The entries it blends and their weights (summing to 1).
    corners: Vec<(usize, f64)>,
}

fn norm(q: &Quadrature) -> f64 {
    q.weights.iter().zip(&q.target).map(|(w, t)| w * t * t).sum::<f64>().sqrt().max(1e-300)
}

/// The lobes `(β, λ, a)` of `params`, scaled to the exact energy of `q`
/// (as a stored entry is).
fn rescaled(q: &Quadrature, params: &[f64]) -> Vec<(f64, f64, f64)> {
    let fitted = model_energy(params, q.layout);
    let s = if fitted > 1e-12 * q.energy && q.energy > 0.0 { q.energy / fitted } else { 1.0 };
    decode_all(params, q.layout).iter().map(|l| (l.axis.x.atan2(l.axis.z), l.lambda, l.amplitude * s)).collect()
}

/// Lobes `(β, λ, a)` as the lookup's coordinates.
fn coords(lobes: &[(f64, f64, f64)]) -> Vec<LobeCoords> {
    lobes.iter().map(|&(b, l, a)| LobeCoords::of_f64(b, l, a)).collect()
}

/// Appends the weighted residuals of lobes `(β, λ, a)` against `q`'s target, divided by `scale`.
fn push_residuals(q: &Quadrature, scale: f64, lobes: &[(f64, f64, f64)], r: &mut Vec<f64>) {
    let axes: Vec<glam::DVec3> = lobes.iter().map(|l| glam::DVec3::new(l.0.sin(), 0.0, l.0.cos())).collect();
    for ((d, sw), t) in q.dirs.iter().zip(&q.sqrt_weights).zip(&q.target) {
        let m: f64 = lobes.iter().zip(&axes).map(|(l, a)| l.2 * (-0.5 * l.1 * (*d - *a).length_squared()).exp()).sum();
        r.push(sw * (m - t + NEGATIVE_WEIGHT * m.min(0.0)) / scale);
    }
}

/// Refines `params` (one parameter vector per entry, α-major over
/// `alphas` × `thetas`, as [`super::fit::fit_table`] fitted them) for the
/// objective of this module.
pub fn refine(p: &BrdfFitParams, alphas: &[f32], thetas: &[f32], params: &mut [Vec<f64>]) {
    let (na, nt) = (alphas.len(), thetas.len());
    let m = params[0].len() / 3;
    let own: Vec<Quadrature> = (0..na * nt)
        .into_par_iter()
        .map(|k| quadrature(alphas[k / nt] as f64, thetas[k % nt] as f64, p.samples, p.horizon_lobe))
        .collect();
    let own_norm: Vec<f64> = own.iter().map(norm).collect();
    // Probes: (first entry (i, j), steps in α and θo) for edges and cells.
    let mut spans = Vec::new();
    for i in 0..na {
        for j in 0..nt {
            for (di, dj) in [(1, 0), (0, 1), (1, 1)] {
                if i + di < na && j + dj < nt {
                    spans.push((i, j, di, dj));
                }
            }
        }
    }
    let probes: Vec<Probe> = spans
        .into_par_iter()
        .map(|(i, j, di, dj)| {
            let alpha = (alphas[i] as f64 * alphas[i + di] as f64).sqrt();
            let theta = 0.5 * (thetas[j] as f64 + thetas[j + dj] as f64);
            let mut corners = vec![];
            for a in [i, i + di] {
                for t in [j, j + dj] {
                    let k = a * nt + t;
                    if !corners.iter().any(|c: &(usize, f64)| c.0 == k) {
                        corners.push((k, 0.0));
                    }
                }
            }
            let w = 1.0 / corners.len() as f64;
            corners.iter_mut().for_each(|c| c.1 = w);
            let q = quadrature(alpha, theta, PROBE_SAMPLES, p.horizon_lobe);
            Probe { norm: norm(&q), q, corners }
        })
        .collect();
    let mut touching: Vec<Vec<usize>> = vec![vec![]; na * nt];
    for (k, probe) in probes.iter().enumerate() {
        for &(e, _) in &probe.corners {
            touching[e].push(k);
        }
    }
    let mut state: Vec<Vec<LobeCoords>> = (0..na * nt).map(|k| coords(&rescaled(&own[k], &params[k]))).collect();
    // The objective: Σ squared relative L2 errors over entries and probes.
    let objective = |params: &[Vec<f64>], state: &[Vec<LobeCoords>]| -> (f64, f64) {
        let entries: f64 = (0..na * nt)
            .into_par_iter()
            .map(|k| {
                let mut r = Vec::new();
                push_residuals(&own[k], own_norm[k], &rescaled(&own[k], &params[k]), &mut r);
                r.iter().map(|x| x * x).sum::<f64>()
            })
            .sum();
        let between: f64 = probes
            .par_iter()
            .map(|probe| {
                let corners: Vec<(&[LobeCoords], f64, f64)> =
                    probe.corners.iter().map(|&(c, w)| (state[c].as_slice(), own[c].energy, w)).collect();
                let (blended, n) = blend(&corners, m);
                let lobes: Vec<(f64, f64, f64)> =
                    blended[..n].iter().map(|b| (b.beta, b.lambda, b.amplitude)).collect();
                let mut r = Vec::new();
                push_residuals(&probe.q, probe.norm, &lobes, &mut r);
                r.iter().map(|x| x * x).sum::<f64>()
            })
            .sum();
        (entries, between)
    };
    let (e0, b0) = objective(params, &state);
    tracing::debug!(entries = e0, between = b0, "joint BRDF fit: the objective before");
    for sweep in 0..SWEEPS {
        for colour in 0..4 {
            let chosen: Vec<usize> = (0..na * nt).filter(|k| (k / nt % 2) * 2 + k % nt % 2 == colour).collect();
            let refined: Vec<(usize, Vec<f64>)> = chosen
                .into_par_iter()
                .map(|e| {
                    let f = |x: &[f64]| {
                        let lobes = rescaled(&own[e], x);
                        let mine = coords(&lobes);
                        let mut r = Vec::new();
                        push_residuals(&own[e], own_norm[e], &lobes, &mut r);
                        // The fit's energy residual: the rescale to the exact
                        // energy stays near 1, so it cannot push the horizon
                        // lobe past its bound.
                        r.push(own[e].energy_scale * (model_energy(x, own[e].layout) - own[e].energy) / own_norm[e]);
                        for &k in &touching[e] {
                            let probe = &probes[k];
                            let corners: Vec<(&[LobeCoords], f64, f64)> = probe
                                .corners
                                .iter()
                                .map(|&(c, w)| {
                                    (if c == e { mine.as_slice() } else { state[c].as_slice() }, own[c].energy, w)
                                })
                                .collect();
                            let (blended, n) = blend(&corners, m);
                            let lobes: Vec<(f64, f64, f64)> =
                                blended[..n].iter().map(|b| (b.beta, b.lambda, b.amplitude)).collect();
                            push_residuals(&probe.q, probe.norm, &lobes, &mut r);
                        }
                        r
                    };
                    (e, lm_numeric(&f, params[e].clone(), ITERATIONS).0)
                })
                .collect();
            for (e, x) in refined {
                state[e] = coords(&rescaled(&own[e], &x));
                params[e] = x;
            }
        }
        let (e, b) = objective(params, &state);
        tracing::debug!(sweep, entries = e, between = b, "joint BRDF fit: the objective");
    }
}
