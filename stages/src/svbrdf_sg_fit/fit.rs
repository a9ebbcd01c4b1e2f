//! Fitting one table entry: M positive SGs and one negative horizon lobe to
//! f·cos(θi) for given (α, θo).
//!
//! **Quadrature.** N points come from the GGX distribution of half vectors,
//! stratified in (u, φ) with tan θh = α √(u/(1 − u)) and reflected about h,
//! so that they crowd where the lobe is for every α down to 1e-3, and N/4
//! are stratified uniformly over the hemisphere, so that the objective also
//! sees what a lobe puts far from the GGX peak (without them a fit could
//! hide a faint negative floor there). Each point weighs 1/(N pdf_GGX(ωi) +
//! N/4 pdf_uniform) (the balance heuristic), pdf_GGX(ωi) = D(h) cos θh /
//! (4 |ωo·h|). GGX points whose ωi is under the horizon are left out (the
//! shading integral stops there).
//!
//! **Fit.** Each lobe has an axis in the plane of n and ωo (angle β from n),
//! ln λ and ln |a| (the horizon lobe: ln of its sphere integral, bounded by
//! `HORIZON_MASS` × the entry's energy), so λ stays positive and each
//! lobe keeps its sign. Levenberg–Marquardt on the weighted squared error
//! (negative model values weighted 1 + `NEGATIVE_WEIGHT`) plus the energy
//! residual, with the analytic Jacobian (the energy row by differences of the
//! tabulated hemisphere integral), from up to three starts per entry: Wang
//! 2009's warped NDF lobe (λ = 1/(2α² cos θo), at the mirror direction)
//! with a horizon lobe at −n, the previous θo's solution moved with the
//! mirror direction and the previous α's rescaled, a continued one kept
//! where it is nearly the best ([`fit_table`]).

use super::{BrdfFitParams, THETA_O_MAX};
use crate::brdf::{ggx_d, specular_cos};
use crate::sg::{LAMBDA_MAX, Weight, hemisphere_integral_per_row};
use avis_pipeline::artifact::{BrdfFitEntry, BrdfLobe, BrdfSgTable};
use glam::DVec3;
use rayon::prelude::*;
use std::f64::consts::FRAC_PI_2;

pub(super) struct Quadrature {
    pub(super) dirs: Vec<DVec3>,
    pub(super) weights: Vec<f64>,
    /// √weights, which the residuals use.
    pub(super) sqrt_weights: Vec<f64>,
    pub(super) target: Vec<f64>,
    /// ∫ f·cos dω over the points: the energy every fit must keep.
    pub(super) energy: f64,
    /// Weight of the energy residual: √(Σ w t²) · ENERGY_WEIGHT / energy, so
    /// a relative energy error ε costs like a relative L2 error of ENERGY_WEIGHT·ε.
    pub(super) energy_scale: f64,
    /// Where the horizon lobe is and how large it may be.
    pub(super) layout: Layout,
}

/// How much an energy error weighs against the shape error (see [`Quadrature::energy_scale`]).
const ENERGY_WEIGHT: f64 = 10.0;

/// Density of the GGX-reflected directions at ωi (0 where none land).
fn ggx_pdf(wi: DVec3, wo: DVec3, alpha: f64) -> f64 {
    let h = (wi + wo).normalize_or_zero();
    let oh = wo.dot(h);
    if oh <= 0.0 || h.z <= 0.0 { 0.0 } else { ggx_d(h.z, alpha) * h.z / (4.0 * oh) }
}

pub(super) fn quadrature(alpha: f64, theta_o: f64, n: u32, horizon: bool) -> Quadrature {
    let wo = DVec3::new(theta_o.sin(), 0.0, theta_o.cos());
    let mut q = Quadrature {
        dirs: vec![],
        weights: vec![],
        sqrt_weights: vec![],
        target: vec![],
        energy: 0.0,
        energy_scale: 0.0,
        layout: Layout { horizon, max_ln_mass: 0.0 },
    };
    let nu = (n / 2).max(4);
    let (n_ggx, n_uniform) = ((n * n) as f64, (nu * nu) as f64);
    let uniform_pdf = 1.0 / std::f64::consts::TAU;
    let mut push = |wi: DVec3| {
        let pdf = n_ggx * ggx_pdf(wi, wo, alpha) + n_uniform * uniform_pdf;
        q.dirs.push(wi);
        q.weights.push(1.0 / pdf);
        q.target.push(specular_cos(wi, wo, alpha));
    };
    for a in 0..n {
        let u = (a as f64 + 0.5) / n as f64;
        let tan_h = alpha * (u / (1.0 - u)).sqrt();
        let cos_h = 1.0 / (1.0 + tan_h * tan_h).sqrt();
        let sin_h = tan_h * cos_h;
        for b in 0..n {
            let phi = (b as f64 + 0.5) / n as f64 * std::f64::consts::TAU;
            let h = DVec3::new(sin_h * phi.cos(), sin_h * phi.sin(), cos_h);
            let oh = wo.dot(h);
            let wi = h * (2.0 * oh) - wo;
            if oh > 0.0 && wi.z > 0.0 {
                push(wi);
            }
        }
    }
    // The uniform strata, and one more ring on the horizon itself, where a
    // horizon lobe would otherwise be free to dip below zero unseen.
    for a in std::iter::once(-0.5).chain((0..nu).map(|a| a as f64)) {
        let z = ((a + 0.5) / nu as f64).max(1e-4);
        let r = (1.0 - z * z).sqrt();
        for b in 0..nu {
            let phi = (b as f64 + 0.5) / nu as f64 * std::f64::consts::TAU;
            push(DVec3::new(r * phi.cos(), r * phi.sin(), z));
        }
    }
    q.sqrt_weights = q.weights.iter().map(|w| w.sqrt()).collect();
    q.energy = q.weights.iter().zip(&q.target).map(|(w, t)| w * t).sum();
    let norm = q.weights.iter().zip(&q.target).map(|(w, t)| w * t * t).sum::<f64>().sqrt();
    q.energy_scale = if q.energy > 0.0 { ENERGY_WEIGHT * norm / q.energy } else { 0.0 };
    q.layout.max_ln_mass = (HORIZON_MASS * q.energy).max(1e-300).ln();
    q
}

const MAX_LN_LAMBDA: f64 = 11.512_925_464_970_229; // ln 1e5
const MIN_LN_LAMBDA: f64 = -9.210_340_371_976_184; // ln 1e-4
/// Caps amplitudes (f·cos peaks near 1/(π α²) ≈ 3e5 at α = 1e-3) so no step overflows.
const MAX_LN_AMPLITUDE: f64 = 30.0;

/// How the parameter vector is laid out.
#[derive(Clone, Copy)]
pub(super) struct Layout {
    /// Whether the last lobe is the negative horizon lobe.
    horizon: bool,
    /// ln of the largest sphere integral |a| · 2π(1 − e^(−2λ))/λ the horizon
    /// lobe may have: `HORIZON_MASS` × the entry's energy.
    max_ln_mass: f64,
}

/// The horizon lobe's sphere integral is at most this many times the
/// entry's energy. Most of a horizon lobe lies under the horizon; the
/// shading's hemisphere table errs by up to 2e-4 of a lobe's sphere
/// integral, so an unbounded lobe (the fit found 430× at α = 0.25) would
/// turn that into percent-level errors.
const HORIZON_MASS: f64 = 8.0;

/// One lobe decoded from its three parameters: (β, ln λ, ln |a|) for a
/// positive lobe, (β, ln λ, ln of its sphere integral) for the horizon lobe.
pub(super) struct Decoded {
    pub(super) axis: DVec3,
    /// ∂axis/∂β.
    d_axis: DVec3,
    pub(super) lambda: f64,
    /// Signed amplitude.
    pub(super) amplitude: f64,
    /// ∂ln|a|/∂ln λ: 0, or for the horizon lobe −∂ln S/∂ln λ = 1 − 2λ/(e^(2λ) − 1).
    d_ln_amplitude: f64,
    beta_free: bool,
    lambda_free: bool,
    amplitude_free: bool,
}

/// Decodes lobe `k` of `params`. The positive lobes keep their axes on or
/// above the horizon (a lobe below it would only shade through its tail);
/// the horizon lobe (the last one, where the layout has it) is negative,
/// its axis may sit anywhere in the plane of n and ωo (usually under the
/// horizon) and its sphere integral is bounded.
fn decode(params: &[f64], k: usize, layout: Layout) -> Decoded {
    let p = &params[3 * k..3 * k + 3];
    let is_horizon = layout.horizon && k == params.len() / 3 - 1;
    let beta = if is_horizon { p[0] } else { p[0].clamp(-FRAC_PI_2, FRAC_PI_2) };
    let ln_l = p[1].clamp(MIN_LN_LAMBDA, MAX_LN_LAMBDA);
    let lambda = ln_l.exp();
    let (amplitude, d_ln_amplitude, amplitude_free) = if is_horizon {
        let ln_mass = p[2].min(layout.max_ln_mass);
        let a = -ln_mass.exp() / crate::sg::sphere_integral(lambda);
        (a, 1.0 - 2.0 * lambda / (2.0 * lambda).exp_m1(), p[2] <= layout.max_ln_mass)
    } else {
        (p[2].min(MAX_LN_AMPLITUDE).exp(), 0.0, p[2] <= MAX_LN_AMPLITUDE)
    };
    Decoded {
        axis: DVec3::new(beta.sin(), 0.0, beta.cos()),
        d_axis: DVec3::new(beta.cos(), 0.0, -beta.sin()),
        lambda,
        amplitude,
        d_ln_amplitude,
        beta_free: beta == p[0],
        lambda_free: ln_l == p[1],
        amplitude_free,
    }
}

/// Every lobe of `params`, decoded once.
pub(super) fn decode_all(params: &[f64], layout: Layout) -> Vec<Decoded> {
    (0..params.len() / 3).map(|k| decode(params, k, layout)).collect()
}

fn model(lobes: &[Decoded], w: DVec3) -> f64 {
    lobes.iter().map(|l| l.amplitude * (-0.5 * l.lambda * (w - l.axis).length_squared()).exp()).sum()
}

/// The model's energy over the upper hemisphere, from the hemisphere table
/// (its per-row lookup: the shading's reads agree within the table's bound).
pub(super) fn model_energy(params: &[f64], layout: Layout) -> f64 {
    decode_all(params, layout)
        .iter()
        .map(|l| l.amplitude * hemisphere_integral_per_row(l.lambda, l.axis.z, Weight::Flat))
        .sum()
}

/// How much more a negative model value costs than a positive error of the
/// same size: the horizon lobe may cancel the positive lobes' tails, not
/// subtract light (f·cos stays ≥ −1 % of its peak; `tests/tests/brdf_fit.rs`).
pub(super) const NEGATIVE_WEIGHT: f64 = 10.0;

/// The model at the quadrature points for one parameter vector: each
/// lobe's Gaussian factor exp(−λ|ω − p|²/2) per point (lobe-major), and
/// the model's value per point. The Jacobian at accepted parameters reuses
/// them: recomputing them there was two thirds of the fit's `exp` calls.
struct Evaluation {
    /// `gauss[k · points + i]`.
    gauss: Vec<f64>,
    /// Σₖ aₖ gₖ per point.
    model: Vec<f64>,
    /// The residuals ([`residuals`]).
    r: Vec<f64>,
}

/// Residuals at the points (a negative model value weighs 1 +
/// [`NEGATIVE_WEIGHT`] times), then the energy residual: a least-squares fit
/// alone loses 5–15 % of the energy at grazing θo (it trades the GGX tail for
/// the peak), and scaling that back afterwards doubled the shape error.
fn residuals(q: &Quadrature, params: &[f64]) -> Evaluation {
    let lobes = decode_all(params, q.layout);
    let points = q.dirs.len();
    let mut gauss = vec![0.0; lobes.len() * points];
    let mut model = vec![0.0; points];
    for (k, l) in lobes.iter().enumerate() {
        for (i, d) in q.dirs.iter().enumerate() {
            // The same bits as `model`'s factor (halving is exact).
            let g = (-0.5 * l.lambda * (*d - l.axis).length_squared()).exp();
            gauss[k * points + i] = g;
            model[i] += l.amplitude * g;
        }
    }
    let mut r: Vec<f64> = model
        .iter()
        .zip(&q.sqrt_weights)
        .zip(&q.target)
        .map(|((&m, w), t)| w * (m - t + NEGATIVE_WEIGHT * m.min(0.0)))
        .collect();
    r.push(q.energy_scale * (model_energy(params, q.layout) - q.energy));
    Evaluation { gauss, model, r }
}

/// Analytic Jacobian of the point residuals: with g = exp(λ (p·ω − 1)),
/// ∂S/∂ln|a| = a g, ∂S/∂ln λ = a g (λ (p·ω − 1) + ∂ln|a|/∂ln λ) (the last
/// term nonzero for the horizon lobe only), ∂S/∂β = a g λ (∂p/∂β · ω),
/// ∂p/∂β = (cos β, 0, −sin β), each times the hinge's slope; zero where a
/// parameter sits on its clamp. The energy row by central differences (the
/// hemisphere integral is tabulated). `eval` is [`residuals`] at `params`.
fn jacobian(q: &Quadrature, params: &[f64], eval: &Evaluation) -> Vec<Vec<f64>> {
    let n = params.len();
    let points = q.dirs.len();
    let mut jac = vec![vec![0.0; points + 1]; n];
    let lobes = decode_all(params, q.layout);
    // The hinge's slope per point: 1, or 1 + NEGATIVE_WEIGHT where the model is negative.
    let slope: Vec<f64> = eval
        .model
        .iter()
        .zip(&q.sqrt_weights)
        .map(|(&m, w)| w * if m < 0.0 { 1.0 + NEGATIVE_WEIGHT } else { 1.0 })
        .collect();
    for (m, l) in lobes.iter().enumerate() {
        let gauss = &eval.gauss[m * points..(m + 1) * points];
        for (i, ((d, w), g)) in q.dirs.iter().zip(&slope).zip(gauss).enumerate() {
            let x = 0.5 * (*d - l.axis).length_squared();
            let ag = w * l.amplitude * g;
            if l.beta_free {
                jac[3 * m][i] = ag * l.lambda * l.d_axis.dot(*d);
            }
            if l.lambda_free {
                jac[3 * m + 1][i] = ag * (l.d_ln_amplitude - l.lambda * x);
            }
            if l.amplitude_free {
                jac[3 * m + 2][i] = ag;
            }
        }
    }
    // Each lobe's energy depends on its own three parameters only:
    // ∂E/∂ln|a| = E_k exactly, β and ln λ by central differences.
    let last = q.dirs.len();
    let lobe_energy = |p: &[f64], k: usize| {
        let l = decode(p, k, q.layout);
        l.amplitude * hemisphere_integral_per_row(l.lambda, l.axis.z, Weight::Flat)
    };
    for k in 0..n / 3 {
        let h = 1e-6;
        for j in [3 * k, 3 * k + 1] {
            let (mut up, mut down) = (params.to_vec(), params.to_vec());
            up[j] += h;
            down[j] -= h;
            jac[j][last] = q.energy_scale * (lobe_energy(&up, k) - lobe_energy(&down, k)) / (2.0 * h);
        }
        if lobes[k].amplitude_free {
            jac[3 * k + 2][last] = q.energy_scale * lobe_energy(params, k);
        }
    }
    jac
}

fn cost(r: &[f64]) -> f64 {
    r.iter().map(|x| x * x).sum()
}

/// Solves A x = b (A n × n, row-major, consumed) by Gaussian elimination
/// with partial pivoting; `None` where a pivot falls below 1e-300 (A
/// singular to working precision). The Levenberg–Marquardt damping μ diag A
/// is the caller's: it adds it to A's diagonal before the call.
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

/// Σ aᵢbᵢ in four interleaved partial sums (one sequential sum is a chain
/// of dependent adds the CPU cannot overlap: the normal equations of the
/// 15-parameter fit over ~1300 points were a quarter of the fit's time).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = ca.remainder().iter().zip(cb.remainder()).map(|(x, y)| x * y).sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..4 {
            acc[k] += x[k] * y[k];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// The normal equations JᵀJ (n × n, row-major) and −Jᵀr of a Jacobian
/// given per parameter (`jac[i]` over the residuals).
fn normal_equations(jac: &[Vec<f64>], r: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let n = jac.len();
    let mut jtj = vec![0.0; n * n];
    let mut jtr = vec![0.0; n];
    for i in 0..n {
        for j in 0..=i {
            let v = dot(&jac[i], &jac[j]);
            jtj[i * n + j] = v;
            jtj[j * n + i] = v;
        }
        jtr[i] = -dot(&jac[i], r);
    }
    (jtj, jtr)
}

/// One Levenberg–Marquardt step from `p` (cost `c`, damping `mu`): raises
/// the damping until a step lowers the cost (at most 12 tries) and returns
/// the step's parameters, what `eval` made of them and their cost, or None.
/// Marquardt's scaling is floored so a parameter the residuals barely see
/// (a faint lobe's) cannot take unbounded steps.
fn damped_step<E>(
    p: &[f64],
    (jtj, jtr): (&[f64], &[f64]),
    c: f64,
    mu: &mut f64,
    eval: impl Fn(&[f64]) -> (E, f64),
) -> Option<(Vec<f64>, E, f64)> {
    let n = p.len();
    let floor = 1e-8 * (0..n).map(|i| jtj[i * n + i]).fold(1e-300, f64::max);
    for _ in 0..12 {
        let mut a = jtj.to_vec();
        for i in 0..n {
            a[i * n + i] += *mu * jtj[i * n + i].max(floor);
        }
        let step = solve(a, jtr.to_vec(), n)?;
        let trial: Vec<f64> = p.iter().zip(&step).map(|(x, s)| x + s).collect();
        let (e, ct) = eval(&trial);
        if ct.is_finite() && ct < c {
            *mu = (*mu * 0.3).max(1e-9);
            return Some((trial, e, ct));
        }
        *mu *= 10.0;
    }
    None
}

/// The parameters and their cost.
fn levenberg_marquardt(q: &Quadrature, mut p: Vec<f64>, iterations: usize) -> (Vec<f64>, f64) {
    let mut eval = residuals(q, &p);
    let mut c = cost(&eval.r);
    let mut mu = 1e-3;
    for _ in 0..iterations {
        let (jtj, jtr) = normal_equations(&jacobian(q, &p, &eval), &eval.r);
        let step = damped_step(&p, (&jtj, &jtr), c, &mut mu, |x| {
            let e = residuals(q, x);
            let ct = cost(&e.r);
            (e, ct)
        });
        let Some((trial, et, ct)) = step else { break };
        let improved = c - ct > 1e-10 * c;
        (p, eval, c) = (trial, et, ct);
        if !improved {
            break;
        }
    }
    (p, c)
}

/// Levenberg–Marquardt on residuals `f` whose Jacobian is taken by forward
/// differences (step 1e-6 in each parameter: β, ln λ and ln |a| are all of
/// order one), from `p` for at most `iterations` steps: the parameters and
/// their cost. For objectives whose residuals go through a blend that has
/// no analytic Jacobian ([`super::joint`]).
pub(super) fn lm_numeric(f: &dyn Fn(&[f64]) -> Vec<f64>, mut p: Vec<f64>, iterations: usize) -> (Vec<f64>, f64) {
    const STEP: f64 = 1e-6;
    let n = p.len();
    let mut r = f(&p);
    let mut c = cost(&r);
    let mut mu = 1e-3;
    for _ in 0..iterations {
        let jac: Vec<Vec<f64>> = (0..n)
            .map(|j| {
                let mut x = p.clone();
                x[j] += STEP;
                f(&x).iter().zip(&r).map(|(a, b)| (a - b) / STEP).collect()
            })
            .collect();
        let (jtj, jtr) = normal_equations(&jac, &r);
        let step = damped_step(&p, (&jtj, &jtr), c, &mut mu, |x| {
            let rt = f(x);
            let ct = cost(&rt);
            (rt, ct)
        });
        let Some((trial, rt, ct)) = step else { break };
        let improved = c - ct > 1e-8 * c;
        (p, r, c) = (trial, rt, ct);
        if !improved {
            break;
        }
    }
    (p, c)
}

/// Splits of λ and of the peak value for M lobes at the first θo of an α,
/// then (with `horizon_ln_mass`) the horizon lobe at −n, λ = 2, with that ln
/// of its sphere integral.
fn initial(m: usize, alpha: f64, theta_o: f64, peak: f64, horizon_ln_mass: Option<f64>) -> Vec<f64> {
    let (scales, shares): (&[f64], &[f64]) = match m {
        1 => (&[1.0], &[1.0]),
        2 => (&[1.6, 0.35], &[0.7, 0.3]),
        3 => (&[2.0, 0.7, 0.15], &[0.5, 0.35, 0.15]),
        _ => (&[2.5, 1.0, 0.35, 0.1], &[0.4, 0.3, 0.2, 0.1]),
    };
    let lambda = 1.0 / (2.0 * alpha * alpha * theta_o.cos().max(0.05));
    let mut p: Vec<f64> = (0..m)
        .flat_map(|k| [-theta_o, (lambda * scales[k]).min(LAMBDA_MAX).ln(), (peak * shares[k]).max(1e-30).ln()])
        .collect();
    if let Some(ln_mass) = horizon_ln_mass {
        p.extend([std::f64::consts::PI, 2f64.ln(), ln_mass]);
    }
    p
}

/// The parameters of stored lobes (the inverse of [`decode`]).
fn encode(lobes: &[BrdfLobe], layout: Layout) -> Vec<f64> {
    let last = lobes.len().wrapping_sub(1);
    lobes
        .iter()
        .enumerate()
        .flat_map(|(k, l)| {
            let lambda = l.sharpness as f64;
            let magnitude = l.amplitude.abs() as f64;
            let p2 = if layout.horizon && k == last {
                (magnitude * crate::sg::sphere_integral(lambda)).ln()
            } else {
                magnitude.ln()
            };
            [(l.axis.x as f64).atan2(l.axis.z as f64), lambda.ln(), p2]
        })
        .collect()
}

fn entry(q: &Quadrature, params: &[f64]) -> BrdfFitEntry {
    let mut lobes: Vec<BrdfLobe> = (0..params.len() / 3)
        .map(|k| {
            let l = decode(params, k, q.layout);
            BrdfLobe { axis: l.axis.as_vec3(), sharpness: l.lambda as f32, amplitude: l.amplitude as f32 }
        })
        .collect();
    let exact = q.energy;
    let fitted = model_energy(&encode(&lobes, q.layout), q.layout);
    // Keep the energy exact: scale the amplitudes by exact / fitted.
    if fitted > 1e-12 * exact && exact > 0.0 {
        let s = (exact / fitted) as f32;
        for l in &mut lobes {
            l.amplitude *= s;
        }
    }
    // The lobes stay in their slots (the horizon lobe, if any, last): see [`fit_table`].
    let flat = encode(&lobes, q.layout);
    let decoded = decode_all(&flat, q.layout);
    let rel_l2_error = rel_l2(q, |d| model(&decoded, d)) as f32;
    let energy_error = if exact > 0.0 { ((model_energy(&flat, q.layout) - exact) / exact) as f32 } else { 0.0 };
    BrdfFitEntry { lobes, rel_l2_error, energy_error }
}

/// Relative L2 error of `g` against the target f·cos on `q`'s nodes.
fn rel_l2(q: &Quadrature, g: impl Fn(DVec3) -> f64) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for ((d, w), t) in q.dirs.iter().zip(&q.weights).zip(&q.target) {
        num += w * (g(*d) - t).powi(2);
        den += w * t * t;
    }
    if den > 0.0 { (num / den).sqrt() } else { 0.0 }
}

/// Fits one entry from several starts and keeps the best.
fn best_fit(q: &Quadrature, starts: Vec<Vec<f64>>, iterations: usize) -> Vec<f64> {
    starts
        .into_iter()
        .map(|s0| levenberg_marquardt(q, s0, iterations))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .expect("one start at least")
        .0
}

/// Where the horizon lobe starts strong (its sphere integral the entry's energy) rather than
/// faint: below it the fit never wants one (measured on the default table).
const BROAD_ALPHA: f64 = 0.2;

/// The starts of one entry: Wang's warped lobe with a horizon lobe (strong
/// from α = [`BROAD_ALPHA`], faint below), and
/// the previous θo's solution with its positive lobes moved with the mirror
/// direction (continuation).
fn starts(m: usize, q: &Quadrature, alpha: f64, theta_o: f64, prev: Option<(&[f64], f64)>) -> Vec<Vec<f64>> {
    let peak = q.target.iter().copied().fold(0.0, f64::max);
    let mut out = if q.layout.horizon {
        let share = if alpha < BROAD_ALPHA { 1e-6 } else { 1.0 };
        vec![initial(m, alpha, theta_o, peak, Some((share * q.energy).max(1e-300).ln()))]
    } else {
        vec![initial(m, alpha, theta_o, peak, None)]
    };
    if let Some((x, t_prev)) = prev {
        let moved = x
            .chunks_exact(3)
            .enumerate()
            .flat_map(|(k, l)| [if k < m { l[0] - (theta_o - t_prev) } else { l[0] }, l[1], l[2]])
            .collect();
        out.push(moved);
    }
    out
}

/// The α and θo grids of a table.
pub fn grids(p: &BrdfFitParams) -> (Vec<f32>, Vec<f32>) {
    let alphas =
        (0..p.n_alpha).map(|i| (1e-3f64.ln() * (1.0 - i as f64 / (p.n_alpha - 1) as f64)).exp() as f32).collect();
    let thetas = (0..p.n_theta).map(|i| (THETA_O_MAX * i as f64 / (p.n_theta - 1) as f64) as f32).collect();
    (alphas, thetas)
}

/// A continued start whose fit costs at most this × the best start's is
/// taken over the best, so that neighbouring entries keep one solution
/// branch (1.1 / 1.2 / 1.5 measured 0.137 / 0.110 / 0.103 worst error midway
/// between M = 4 entries; 1.0 gave 0.440).
pub const CONTINUITY_SLACK: f64 = 1.2;

/// Fits the whole table, α rows from the sharpest up and θo by continuation
/// within each. Every entry tries Wang's start, the previous θo's solution
/// moved with the mirror direction and the previous α's solution at the
/// same θo with its lobes rescaled (`continued_in_alpha`); the previous
/// α's is kept where its cost is within [`CONTINUITY_SLACK`] of the best,
/// else the previous θo's, else the best; and the lobes keep their slots
/// (never re-sorted). A lookup blends the four entries around (α, θo) slot by
/// slot, which is a fit only where the entries' slots hold the same lobes:
/// with rows fitted independently, the best start taken and the positive
/// lobes sorted by λ, the lookup midway between M = 4 entries erred by up
/// to 0.53 (mean 0.057 for α ≥ 0.05, θo ≤ 60°) where the entries themselves
/// err at most 0.078; kept on one branch, 0.110 (mean 0.031). The branch
/// is then refined for the lookup itself ([`super::joint::refine`]: 0.103,
/// and at most 0.056 where α 0.79 read 0.223). Sequential (each entry's
/// starts in parallel), which is slower than rows in parallel but paid
/// once, since the presets' tables ship ([`super::embedded`]).
pub fn fit_table(p: &BrdfFitParams) -> BrdfSgTable {
    let (alphas, thetas) = grids(p);
    let m = p.lobes as usize;
    crate::sg::hemisphere::warm_tables();
    let mut entries = Vec::with_capacity(alphas.len() * thetas.len());
    let mut prev_row: Option<Vec<Vec<f64>>> = None;
    let mut all: Vec<Vec<f64>> = Vec::with_capacity(alphas.len() * thetas.len());
    for (i, &alpha) in alphas.iter().enumerate() {
        let alpha = alpha as f64;
        let mut row: Vec<Vec<f64>> = Vec::with_capacity(thetas.len());
        for (j, &t) in thetas.iter().enumerate() {
            let t = t as f64;
            let q = quadrature(alpha, t, p.samples, p.horizon_lobe);
            let prev_theta = j.checked_sub(1).map(|k| (row[k].as_slice(), thetas[k] as f64));
            let mut s = starts(m, &q, alpha, t, prev_theta);
            if let Some(pr) = &prev_row {
                s.push(continued_in_alpha(&pr[j], m, alphas[i - 1] as f64, alpha));
            }
            let fits: Vec<(Vec<f64>, f64)> = s.into_par_iter().map(|s0| levenberg_marquardt(&q, s0, 30)).collect();
            let best = fits.iter().map(|f| f.1).fold(f64::INFINITY, f64::min);
            let pick = (1..fits.len()).rev().find(|&k| fits[k].1 <= CONTINUITY_SLACK * best).unwrap_or_else(|| {
                fits.iter().enumerate().min_by(|a, b| a.1.1.total_cmp(&b.1.1)).map(|(k, _)| k).expect("one start")
            });
            row.push(fits[pick].0.clone());
        }
        all.extend(row.iter().cloned());
        prev_row = Some(row);
    }
    super::joint::refine(p, &alphas, &thetas, &mut all);
    for (k, params) in all.iter().enumerate() {
        let q = quadrature(alphas[k / thetas.len()] as f64, thetas[k % thetas.len()] as f64, p.samples, p.horizon_lobe);
        entries.push(entry(&q, params));
    }
    let lobes_per_entry = p.lobes + u32::from(p.horizon_lobe);
    BrdfSgTable { lobes_per_entry, alphas, theta_o: thetas, entries }
}

/// An α entry's solution as the start of the next α at the same θo: the
/// positive lobes' λ and amplitudes scaled by (α_prev / α)² (a GGX peak's
/// sharpness and height both go as 1/α²), the horizon lobe as it was.
fn continued_in_alpha(x: &[f64], m: usize, alpha_prev: f64, alpha: f64) -> Vec<f64> {
    let shift = 2.0 * (alpha_prev / alpha).ln();
    x.chunks_exact(3)
        .enumerate()
        .flat_map(
            |(k, l)| if k < m { [l[0], (l[1] + shift).min(LAMBDA_MAX.ln()), l[2] + shift] } else { [l[0], l[1], l[2]] },
        )
        .collect()
}

/// Relative L2 error of stored `lobes` (local frame, ρs = S = 1) against
/// f·cos at (α, θo), on the fit's own quadrature of `samples` per axis:
/// at a table entry its lobes give the entry's `rel_l2_error`; between
/// entries, [`crate::svbrdf_sg_fit::BrdfLookup::lobes_at`]'s blend gives
/// the error a shading point there sees.
pub fn lobes_error(lobes: &[BrdfLobe], alpha: f64, theta_o: f64, samples: u32, horizon: bool) -> f64 {
    let q = quadrature(alpha, theta_o, samples, horizon);
    rel_l2(&q, |d| {
        lobes
            .iter()
            .map(|l| l.amplitude as f64 * (-0.5 * l.sharpness as f64 * (d - l.axis.as_dvec3()).length_squared()).exp())
            .sum()
    })
}

/// The lookup's error midway between entries: at the centre (ln α and θo
/// halfway) of every cell of the grid of `table` (fitted with `p`), `(α, θo, error)`.
pub fn midway_errors(table: &BrdfSgTable, p: &BrdfFitParams) -> Vec<(f64, f64, f64)> {
    let look = crate::svbrdf_sg_fit::BrdfLookup::new(table);
    let cells: Vec<(f64, f64)> = table
        .alphas
        .windows(2)
        .flat_map(|a| {
            let alpha = (a[0] as f64 * a[1] as f64).sqrt();
            table.theta_o.windows(2).map(move |t| (alpha, 0.5 * (t[0] + t[1]) as f64))
        })
        .collect();
    cells
        .into_par_iter()
        .map(|(a, t)| (a, t, lobes_error(&look.lobes_at(a, t), a, t, p.samples, p.horizon_lobe)))
        .collect()
}

/// ∫ f·cos dω of the exact GGX lobe at (α, θo), on the fit's quadrature of
/// `samples` per axis (what each entry's energy is made equal to).
pub fn exact_energy(alpha: f64, theta_o: f64, samples: u32) -> f64 {
    quadrature(alpha, theta_o, samples, false).energy
}

/// Fits one (α, θo) entry on its own (for studies and tests).
pub fn fit_entry(alpha: f64, theta_o: f64, lobes: u32, horizon_lobe: bool, samples: u32) -> BrdfFitEntry {
    let q = quadrature(alpha, theta_o, samples, horizon_lobe);
    let params = best_fit(&q, starts(lobes as usize, &q, alpha, theta_o, None), 80);
    entry(&q, &params)
}

#[cfg(test)]
mod tests {
    use super::solve;

    /// Against a system with a known solution that needs a row swap (a
    /// zero first pivot), and a singular one.
    #[test]
    fn solve_pivots_and_refuses_singular_systems() {
        let a = vec![0.0, 2.0, 1.0, 1.0, 1.0, 1.0, 2.0, 1.0, 3.0];
        let x = [1.0, -2.0, 3.0];
        let b: Vec<f64> = (0..3).map(|r| (0..3).map(|c| a[r * 3 + c] * x[c]).sum()).collect();
        let got = solve(a, b, 3).expect("regular");
        for (g, w) in got.iter().zip(x) {
            assert!((g - w).abs() < 1e-12, "{got:?}");
        }
        assert!(solve(vec![1.0, 2.0, 2.0, 4.0], vec![1.0, 2.0], 2).is_none());
    }
}
