//! Fitting one table entry: M SGs to f·cos(θi) for given (α, θo).
//!
//! **Quadrature.** Points come from the GGX distribution of half vectors,
//! stratified in (u, φ) with tan θh = α √(u/(1 − u)) and reflected about h,
//! so that they crowd where the lobe is for every α down to 1e-3. Each has
//! weight 1/(N · pdf(ωi)), pdf(ωi) = D(h) cos θh / (4 |ωo·h|). Points whose
//! ωi is under the horizon carry f = 0 and are left out of the objective
//! (the shading integral stops at the horizon).
//!
//! **Fit.** Each lobe has an axis in the plane of n and ωo (angle β from n),
//! ln λ and ln a, so λ and a stay positive. Levenberg–Marquardt on the
//! weighted squared error with the analytic Jacobian (at most 12
//! parameters), from two starts per entry, keeping the better: Wang 2009's
//! warped NDF lobe (λ = 1/(2α² cos θo), at the mirror direction) and the
//! previous θo's solution moved with the mirror direction (continuation).

use super::{BrdfFitParams, THETA_O_MAX};
use crate::brdf::{ggx_d, specular_cos};
use crate::sg::{LAMBDA_MAX, Weight, hemisphere_integral};
use avis_pipeline::artifact::{BrdfFitEntry, BrdfLobe, BrdfSgTable};
use glam::DVec3;
use rayon::prelude::*;
use std::f64::consts::FRAC_PI_2;

struct Quadrature {
    dirs: Vec<DVec3>,
    weights: Vec<f64>,
    target: Vec<f64>,
}

fn quadrature(alpha: f64, theta_o: f64, n: u32) -> Quadrature {
    let wo = DVec3::new(theta_o.sin(), 0.0, theta_o.cos());
    let mut q = Quadrature { dirs: vec![], weights: vec![], target: vec![] };
    let total = (n * n) as f64;
    for a in 0..n {
        let u = (a as f64 + 0.5) / n as f64;
        let tan_h = alpha * (u / (1.0 - u)).sqrt();
        let cos_h = 1.0 / (1.0 + tan_h * tan_h).sqrt();
        let sin_h = tan_h * cos_h;
        for b in 0..n {
            let phi = (b as f64 + 0.5) / n as f64 * std::f64::consts::TAU;
            let h = DVec3::new(sin_h * phi.cos(), sin_h * phi.sin(), cos_h);
            let oh = wo.dot(h);
            if oh <= 0.0 {
                continue;
            }
            let wi = h * (2.0 * oh) - wo;
            if wi.z <= 0.0 {
                continue;
            }
            let pdf = ggx_d(cos_h, alpha) * cos_h / (4.0 * oh);
            q.dirs.push(wi);
            q.weights.push(1.0 / (total * pdf));
            q.target.push(specular_cos(wi, wo, alpha));
        }
    }
    q
}

const MAX_LN_LAMBDA: f64 = 11.512_925_464_970_229; // ln 1e5
const MIN_LN_LAMBDA: f64 = -9.210_340_371_976_184; // ln 1e-4
/// Caps amplitudes (f·cos peaks near 1/(π α²) ≈ 3e5 at α = 1e-3) so no step overflows.
const MAX_LN_AMPLITUDE: f64 = 30.0;

fn model(params: &[f64], w: DVec3) -> f64 {
    params
        .chunks_exact(3)
        .map(|p| {
            // Axes stay on or above the horizon: a lobe below it shades nothing.
            let beta = p[0].clamp(-FRAC_PI_2, FRAC_PI_2);
            let axis = DVec3::new(beta.sin(), 0.0, beta.cos());
            let lambda = p[1].clamp(MIN_LN_LAMBDA, MAX_LN_LAMBDA).exp();
            p[2].min(MAX_LN_AMPLITUDE).exp() * (-0.5 * lambda * (w - axis).length_squared()).exp()
        })
        .sum()
}

fn residuals(q: &Quadrature, params: &[f64]) -> Vec<f64> {
    q.dirs.iter().zip(&q.weights).zip(&q.target).map(|((d, w), t)| w.sqrt() * (model(params, *d) - t)).collect()
}

/// Analytic Jacobian of the residuals: with g = exp(λ (p·ω − 1)),
/// ∂S/∂ln a = a g, ∂S/∂ln λ = a g λ (p·ω − 1), ∂S/∂β = a g λ (∂p/∂β · ω),
/// ∂p/∂β = (cos β, 0, −sin β); zero where β or λ sit on their clamps.
fn jacobian(q: &Quadrature, params: &[f64]) -> Vec<Vec<f64>> {
    let n = params.len();
    let mut jac = vec![vec![0.0; q.dirs.len()]; n];
    for (m, p) in params.chunks_exact(3).enumerate() {
        let beta = p[0].clamp(-FRAC_PI_2, FRAC_PI_2);
        let beta_free = (p[0] - beta).abs() == 0.0;
        let ln_l = p[1].clamp(MIN_LN_LAMBDA, MAX_LN_LAMBDA);
        let l_free = ln_l == p[1];
        let (lambda, a) = (ln_l.exp(), p[2].min(MAX_LN_AMPLITUDE).exp());
        let axis = DVec3::new(beta.sin(), 0.0, beta.cos());
        let dp = DVec3::new(beta.cos(), 0.0, -beta.sin());
        for (i, (d, w)) in q.dirs.iter().zip(&q.weights).enumerate() {
            let x = 0.5 * (*d - axis).length_squared();
            let ag = w.sqrt() * a * (-lambda * x).exp();
            if beta_free {
                jac[3 * m][i] = ag * lambda * dp.dot(*d);
            }
            if l_free {
                jac[3 * m + 1][i] = -ag * lambda * x;
            }
            jac[3 * m + 2][i] = if p[2] <= MAX_LN_AMPLITUDE { ag } else { 0.0 };
        }
    }
    jac
}

fn cost(r: &[f64]) -> f64 {
    r.iter().map(|x| x * x).sum()
}

/// Solves (A + μ diag A) x = b in place by Gaussian elimination with partial pivoting.
fn solve(mut a: Vec<f64>, mut b: Vec<f64>, n: usize) -> Option<Vec<f64>> {
    for col in 0..n {
        let piv = (col..n).max_by(|&i, &j| a[i * n + col].abs().total_cmp(&a[j * n + col].abs()))?;
        if a[piv * n + col].abs() < 1e-300 {
            return None;
        }
        for k in 0..n {
            a.swap(col * n + k, piv * n + k);
        }
        b.swap(col, piv);
        for row in col + 1..n {
            let f = a[row * n + col] / a[col * n + col];
            for k in col..n {
                a[row * n + k] -= f * a[col * n + k];
            }
            b[row] -= f * b[col];
        }
    }
    let mut x = vec![0.0; n];
    for row in (0..n).rev() {
        let s: f64 = (row + 1..n).map(|k| a[row * n + k] * x[k]).sum();
        x[row] = (b[row] - s) / a[row * n + row];
    }
    Some(x)
}

fn levenberg_marquardt(q: &Quadrature, mut p: Vec<f64>, iterations: usize) -> Vec<f64> {
    let n = p.len();
    let mut r = residuals(q, &p);
    let mut c = cost(&r);
    let mut mu = 1e-3;
    for _ in 0..iterations {
        let jac = jacobian(q, &p);
        let mut jtj = vec![0.0; n * n];
        let mut jtr = vec![0.0; n];
        for i in 0..n {
            for j in 0..n {
                jtj[i * n + j] = jac[i].iter().zip(&jac[j]).map(|(a, b)| a * b).sum();
            }
            jtr[i] = -jac[i].iter().zip(&r).map(|(a, b)| a * b).sum::<f64>();
        }
        let mut improved = false;
        for _ in 0..8 {
            let mut a = jtj.clone();
            for i in 0..n {
                a[i * n + i] += mu * jtj[i * n + i].max(1e-30);
            }
            let Some(step) = solve(a, jtr.clone(), n) else { break };
            let trial: Vec<f64> = p.iter().zip(&step).map(|(x, s)| x + s).collect();
            let rt = residuals(q, &trial);
            let ct = cost(&rt);
            if ct.is_finite() && ct < c {
                p = trial;
                r = rt;
                improved = c - ct > 1e-10 * c;
                c = ct;
                mu = (mu * 0.3).max(1e-9);
                break;
            }
            mu *= 10.0;
        }
        if !improved {
            break;
        }
    }
    p
}

/// Splits of λ and of the peak value for M lobes at the first θo of an α.
fn initial(m: usize, alpha: f64, theta_o: f64, peak: f64) -> Vec<f64> {
    let (scales, shares): (&[f64], &[f64]) = match m {
        1 => (&[1.0], &[1.0]),
        2 => (&[1.6, 0.35], &[0.7, 0.3]),
        3 => (&[2.0, 0.7, 0.15], &[0.5, 0.35, 0.15]),
        _ => (&[2.5, 1.0, 0.35, 0.1], &[0.4, 0.3, 0.2, 0.1]),
    };
    let lambda = 1.0 / (2.0 * alpha * alpha * theta_o.cos().max(0.05));
    (0..m)
        .flat_map(|k| [-theta_o, (lambda * scales[k]).min(LAMBDA_MAX).ln(), (peak * shares[k]).max(1e-30).ln()])
        .collect()
}

fn entry(q: &Quadrature, params: &[f64]) -> BrdfFitEntry {
    let mut lobes: Vec<BrdfLobe> = params
        .chunks_exact(3)
        .map(|p| {
            let beta = p[0].clamp(-FRAC_PI_2, FRAC_PI_2);
            BrdfLobe {
                axis: glam::Vec3::new(beta.sin() as f32, 0.0, beta.cos() as f32),
                sharpness: p[1].clamp(MIN_LN_LAMBDA, MAX_LN_LAMBDA).exp() as f32,
                amplitude: p[2].min(MAX_LN_AMPLITUDE).exp() as f32,
            }
        })
        .collect();
    let exact: f64 = q.weights.iter().zip(&q.target).map(|(w, t)| w * t).sum();
    let energy = |lobes: &[BrdfLobe]| -> f64 {
        lobes
            .iter()
            .map(|l| l.amplitude as f64 * hemisphere_integral(l.sharpness as f64, l.axis.z as f64, Weight::Flat))
            .sum()
    };
    let fitted = energy(&lobes);
    // Keep the energy exact: scale the amplitudes by exact / fitted.
    if fitted > 1e-12 * exact && exact > 0.0 {
        let s = (exact / fitted) as f32;
        for l in &mut lobes {
            l.amplitude *= s;
        }
    }
    lobes.sort_by(|a, b| b.sharpness.total_cmp(&a.sharpness));
    let flat: Vec<f64> = lobes
        .iter()
        .flat_map(|l| [(l.axis.x as f64).atan2(l.axis.z as f64), (l.sharpness as f64).ln(), (l.amplitude as f64).ln()])
        .collect();
    let (mut num, mut den) = (0.0, 0.0);
    for ((d, w), t) in q.dirs.iter().zip(&q.weights).zip(&q.target) {
        num += w * (model(&flat, *d) - t).powi(2);
        den += w * t * t;
    }
    let energy_error = if exact > 0.0 { ((energy(&lobes) - exact) / exact) as f32 } else { 0.0 };
    BrdfFitEntry { lobes, rel_l2_error: if den > 0.0 { (num / den).sqrt() as f32 } else { 0.0 }, energy_error }
}

/// The α and θo grids of a table.
pub fn grids(p: &BrdfFitParams) -> (Vec<f32>, Vec<f32>) {
    let alphas =
        (0..p.n_alpha).map(|i| (1e-3f64.ln() * (1.0 - i as f64 / (p.n_alpha - 1) as f64)).exp() as f32).collect();
    let thetas = (0..p.n_theta).map(|i| (THETA_O_MAX * i as f64 / (p.n_theta - 1) as f64) as f32).collect();
    (alphas, thetas)
}

/// Fits the whole table: α values in parallel, θo by continuation within each.
pub fn fit_table(p: &BrdfFitParams) -> BrdfSgTable {
    let (alphas, thetas) = grids(p);
    let m = p.lobes as usize;
    crate::sg::hemisphere::warm_tables();
    let rows: Vec<Vec<BrdfFitEntry>> = alphas
        .par_iter()
        .map(|&alpha| {
            let alpha = alpha as f64;
            let mut prev: Option<(Vec<f64>, f64)> = None;
            thetas
                .iter()
                .map(|&t| {
                    let t = t as f64;
                    let q = quadrature(alpha, t, p.samples);
                    // Two starts: the previous θo's lobes moved with the mirror
                    // direction (continuation), and Wang's warped lobe; keep the better.
                    let peak = q.target.iter().copied().fold(0.0, f64::max);
                    let mut starts = vec![initial(m, alpha, t, peak)];
                    if let Some((x, t_prev)) = &prev {
                        let moved: Vec<f64> =
                            x.chunks_exact(3).flat_map(|l| [l[0] - (t - t_prev), l[1], l[2]]).collect();
                        starts.push(moved);
                    }
                    let params = starts
                        .into_iter()
                        .map(|s0| levenberg_marquardt(&q, s0, 60))
                        .min_by(|a, b| cost(&residuals(&q, a)).total_cmp(&cost(&residuals(&q, b))))
                        .expect("one start at least");
                    prev = Some((params.clone(), t));
                    entry(&q, &params)
                })
                .collect()
        })
        .collect();
    BrdfSgTable { lobes_per_entry: p.lobes, alphas, theta_o: thetas, entries: rows.into_iter().flatten().collect() }
}

/// Fits one (α, θo) entry on its own (for studies and tests).
pub fn fit_entry(alpha: f64, theta_o: f64, lobes: u32, samples: u32) -> BrdfFitEntry {
    let q = quadrature(alpha, theta_o, samples);
    let peak = q.target.iter().copied().fold(0.0, f64::max);
    let params = levenberg_marquardt(&q, initial(lobes as usize, alpha, 0.0f64.max(theta_o), peak), 80);
    entry(&q, &params)
}
