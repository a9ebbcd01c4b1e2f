//! The smooth part of the map: L′ lobes by weighted least squares.

use crate::sg::{product, sphere_integral};
use avis_pipeline::artifact::{EnvironmentMap, SgLobe};
use glam::DVec3;
use rayon::prelude::*;

/// Texels of a (downsampled) map as sample points.
pub struct Samples {
    /// Texel directions.
    pub dirs: Vec<DVec3>,
    /// Texel solid angles (summing to 4π).
    pub omega: Vec<f64>,
    /// Texel radiance.
    pub values: Vec<[f64; 3]>,
    /// The texels row by row, in order.
    pub rows: Vec<Row>,
}

/// One row of texels of equal θ, contiguous in [`Samples`]: `len` texels
/// from `start`, their centres at φ = φ₀ + i Δφ (the map's φ, atan2(x, −z)).
/// A row whose texels are not so spaced (a texel without a source) has
/// `regular` false and every window covers it whole.
#[derive(Clone, Copy, Debug)]
pub struct Row {
    /// First texel.
    pub start: usize,
    /// Texels in the row.
    pub len: usize,
    /// The row's (sin θ, cos θ).
    pub sc_theta: (f64, f64),
    /// φ of the first texel's centre.
    pub phi0: f64,
    /// φ step between texel centres.
    pub dphi: f64,
    /// Whether the centres are φ₀ + i Δφ.
    pub regular: bool,
}

/// A lobe axis's (sin θ, cos θ) and φ in the map's angles, for [`Row::window`].
#[derive(Clone, Copy, Debug)]
pub struct AxisAngles {
    sc_theta: (f64, f64),
    phi: f64,
}

impl AxisAngles {
    /// The angles of unit direction `a`.
    pub fn of(a: DVec3) -> Self {
        let ct = a.y.clamp(-1.0, 1.0);
        AxisAngles { sc_theta: ((1.0 - ct * ct).max(0.0).sqrt(), ct), phi: a.x.atan2(-a.z) }
    }
}

/// Slack of [`Row::window`] in φ (radians): far above the f32 rounding of
/// the texel directions (~1e-7) and far below a texel (2π/1024 = 6e-3).
const WINDOW_PAD: f64 = 1e-4;

/// Slack of [`Row::window`] in cos γ: above the f32 rounding of the texel
/// directions' components (~6e-8). Where a lobe's cut only grazes a row
/// the window's half-width is ~√(2 × slack), so the φ pad alone would not
/// cover a rounding there.
const COS_PAD: f64 = 1e-6;

impl Row {
    /// The row of the map's texels `i` = 0..`w` at θ = π v, as
    /// [`avis_pipeline::artifact::direction_of_uv`] places them at
    /// u = (i + ½)/w, in runs of `g` texels (centre u = (i₀ + g/2)/w).
    pub fn of_map(start: usize, w: usize, g: usize, v: f32) -> Self {
        let theta = std::f64::consts::PI * v as f64;
        let dphi = std::f64::consts::TAU * g as f64 / w as f64;
        Row { start, len: w / g, sc_theta: theta.sin_cos(), phi0: 0.5 * dphi, dphi, regular: true }
    }

    /// The texels (indices within the row, at most two runs) whose centres
    /// can lie where a lobe of sharpness λ about `axis` is within e^−cut of
    /// its peak, λ (1 − cos γ) < cut: a superset (the caller applies the
    /// exact per-texel test, so the sums see the same texels as a scan of
    /// the whole row). With cos γ = cos θ cos θₐ + sin θ sin θₐ cos Δφ, the
    /// row's texels within |Δφ| < acos((1 − cut/λ − cos θ cos θₐ)/(sin θ sin θₐ)).
    pub fn window(&self, axis: &AxisAngles, lambda: f64, cut: f64) -> [std::ops::Range<usize>; 2] {
        let all = [0..self.len, 0..0];
        let none = [0..0, 0..0];
        let c = 1.0 - cut / lambda - COS_PAD;
        if !self.regular || c <= -1.0 {
            return all;
        }
        let a = self.sc_theta.1 * axis.sc_theta.1;
        let b = self.sc_theta.0 * axis.sc_theta.0;
        if a + b < c {
            return none;
        }
        if b < 1e-9 {
            return all;
        }
        let q = (c - a) / b;
        if q <= -1.0 {
            return all;
        }
        let half = q.min(1.0).acos() + WINDOW_PAD;
        let lo = ((axis.phi - half - self.phi0) / self.dphi).ceil() as i64;
        let hi = ((axis.phi + half - self.phi0) / self.dphi).floor() as i64;
        let n = self.len as i64;
        if hi - lo + 1 >= n {
            return all;
        }
        if hi < lo {
            return none;
        }
        let (l, h) = (lo.rem_euclid(n) as usize, hi.rem_euclid(n) as usize);
        if l <= h { [l..h + 1, 0..0] } else { [l..self.len, 0..h + 1] }
    }
}

/// Box-downsamples `map` to `width` × `width/2` (never up), preserving energy:
/// each source texel goes to the target texel whose cell holds its centre,
/// and a target texel's solid angle is the sum of its sources'.
pub fn downsample(map: &EnvironmentMap, width: u32) -> Samples {
    let w = width.min(map.width) as usize;
    let h = (w / 2).max(2);
    let (sw, sh) = (map.width as usize, map.height as usize);
    let mut acc = vec![([0.0f64; 3], 0.0f64); w * h];
    for j in 0..sh {
        let om = map.texel_solid_angle(j as u32);
        let tj = ((j as f64 / (sh - 1) as f64) * (h - 1) as f64).round() as usize;
        for i in 0..sw {
            let ti = i * w / sw;
            let t = map.texels[j * sw + i];
            let a = &mut acc[tj * w + ti];
            for c in 0..3 {
                a.0[c] += t[c] as f64 * om;
            }
            a.1 += om;
        }
    }
    let probe =
        EnvironmentMap { width: w as u32, height: h as u32, texels: vec![], source: String::new(), clamped_texels: 0 };
    let mut s = Samples { dirs: vec![], omega: vec![], values: vec![], rows: vec![] };
    for j in 0..h {
        let start = s.dirs.len();
        for i in 0..w {
            let (sum, om) = acc[j * w + i];
            if om > 0.0 {
                let d = probe.texel_direction(i as u32, j as u32);
                s.dirs.push(DVec3::new(d.x as f64, d.y as f64, d.z as f64));
                s.omega.push(om);
                s.values.push(sum.map(|x| x / om));
            }
        }
        let mut row = Row::of_map(start, w, 1, j as f32 / (h - 1) as f32);
        row.regular = s.dirs.len() - start == w;
        row.len = s.dirs.len() - start;
        s.rows.push(row);
    }
    s
}

/// [`downsample`], then each row's texels merged in runs of g, the largest
/// power of two dividing W with g ≤ 1 / sin θ (the whole row on a pole):
/// an equirectangular row near a pole holds W texels over a band of small
/// solid angle, and merged its texels are about as wide as they are tall.
/// Energy and solid angle add; a run's direction is its centre's. At
/// 128 × 64 the fit sees 6 258 texels instead of 8 192 at the same angular
/// resolution, for errors (raw, cosine, gloss) within 1e-4 of the full
/// rows' on city, park and studio (docs/fits.md, "Equal-area rows near the poles"). (Runs of ⌈W sin θ⌉ texels, not
/// powers of two, cut 37 % but moved city's gloss error to 0.0160.)
pub fn downsample_equal_area(map: &EnvironmentMap, width: u32) -> Samples {
    let w = width.min(map.width) as usize;
    let h = (w / 2).max(2);
    let full = downsample(map, width);
    if full.dirs.len() != w * h {
        // A texel with no source (a map narrower than asked for): as is.
        return full;
    }
    let mut s = Samples { dirs: vec![], omega: vec![], values: vec![], rows: vec![] };
    for j in 0..h {
        let v = j as f32 / (h - 1) as f32;
        let sin = (std::f64::consts::PI * j as f64 / (h - 1) as f64).sin();
        let mut g = 1usize;
        while 2 * g <= w && w.is_multiple_of(2 * g) && (2 * g) as f64 * sin <= 1.0 {
            g *= 2;
        }
        s.rows.push(Row::of_map(s.dirs.len(), w, g, v));
        for i0 in (0..w).step_by(g) {
            let (mut sum, mut om) = ([0.0f64; 3], 0.0f64);
            for k in j * w + i0..j * w + i0 + g {
                for c in 0..3 {
                    sum[c] += full.values[k][c] * full.omega[k];
                }
                om += full.omega[k];
            }
            let d = avis_pipeline::artifact::direction_of_uv((i0 as f32 + 0.5 * g as f32) / w as f32, v);
            s.dirs.push(DVec3::new(d.x as f64, d.y as f64, d.z as f64));
            s.omega.push(om);
            s.values.push(sum.map(|x| x / om));
        }
    }
    s
}

#[derive(Clone, Copy)]
struct Lobe {
    axis: DVec3,
    ln_lambda: f64,
    ln_mu: [f64; 3],
}

impl Lobe {
    fn lambda(&self) -> f64 {
        self.ln_lambda.exp()
    }
}

/// Fibonacci-sphere axes, λ chosen so that neighbouring lobes overlap
/// (2π/λ ≈ twice the solid angle per lobe).
fn initial(n: usize, mean: [f64; 3]) -> Vec<Lobe> {
    let lambda = (n as f64 / 4.0).max(0.5);
    // Amplitudes that reproduce the mean radiance; NNLS replaces them at once.
    let mu = mean.map(|m| (m.max(1e-12) * 4.0 * std::f64::consts::PI / (n as f64 * sphere_integral(lambda))).ln());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let phi = i as f64 * std::f64::consts::PI * (3.0 - 5f64.sqrt());
            let r = (1.0 - z * z).max(0.0).sqrt();
            Lobe { axis: DVec3::new(r * phi.cos(), z, r * phi.sin()), ln_lambda: lambda.ln(), ln_mu: mu }
        })
        .collect()
}

/// Lobe values below this exponent are skipped (e^−30 ≈ 1e-13).
const CULL: f64 = 30.0;
/// The gradient's cut: a lobe adds nothing to a texel's model or gradient
/// past e^−16 (1e-7) of its peak: at e^−30 (as [`CULL`]) the Adam steps
/// do more work for the same errors to four digits on city, park and
/// studio; at e^−12 the fourth digit moves.
const GRAD_CULL: f64 = 16.0;

/// Non-negative least squares for the amplitudes (axes and λ fixed), per
/// channel, by projected Gauss–Seidel from the current amplitudes on the
/// analytic Gram matrix ∫ G_k G_l dω (closed form through the product),
/// which stays exact for lobes narrower than a texel.
fn solve_amplitudes(s: &Samples, lobes: &mut [Lobe]) {
    let n = lobes.len();
    let mut gram = vec![0.0f64; n * n];
    for k in 0..n {
        for l in 0..n {
            let (_, lm, e) = product(lobes[k].axis, lobes[k].lambda(), lobes[l].axis, lobes[l].lambda());
            gram[k * n + l] = e.exp() * sphere_integral(lm);
        }
    }
    let b: Vec<[f64; 3]> = lobes
        .par_iter()
        .map(|lobe| {
            let mut acc = [0.0; 3];
            let lambda = lobe.lambda();
            let angles = AxisAngles::of(lobe.axis);
            for row in &s.rows {
                for t in row.window(&angles, lambda, CULL).into_iter().flatten().map(|i| row.start + i) {
                    let x = 0.5 * (s.dirs[t] - lobe.axis).length_squared() * lambda;
                    if x < CULL {
                        let g = (-x).exp() * s.omega[t];
                        for c in 0..3 {
                            acc[c] += g * s.values[t][c];
                        }
                    }
                }
            }
            acc
        })
        .collect();
    for c in 0..3 {
        let mut mu: Vec<f64> = lobes.iter().map(|l| l.ln_mu[c].exp()).collect();
        for _ in 0..400 {
            for k in 0..n {
                let dot: f64 = (0..n).map(|l| gram[k * n + l] * mu[l]).sum();
                let diag = gram[k * n + k];
                if diag > 0.0 {
                    mu[k] = (mu[k] + (b[k][c] - dot) / diag).max(0.0);
                }
            }
        }
        for (lobe, m) in lobes.iter_mut().zip(&mu) {
            lobe.ln_mu[c] = m.max(1e-30).ln();
        }
    }
}

/// What the fit minimises, Σ ω |model − L|² over the texels, the model as
/// the gradient sees it ([`row_model`]); rows summed in order.
fn objective(s: &Samples, lobes: &[Lobe]) -> f64 {
    let pre = Prepared::of(lobes);
    let per_row: Vec<f64> = s
        .rows
        .par_iter()
        .map_init(
            || (Vec::new(), Vec::new()),
            |(model, hits): &mut (Vec<[f64; 3]>, Vec<Hit>), row| {
                row_model(s, row, lobes, &pre, model, hits);
                model
                    .iter()
                    .enumerate()
                    .map(|(i, m)| {
                        let t = row.start + i;
                        s.omega[t] * (0..3).map(|c| (m[c] - s.values[t][c]).powi(2)).sum::<f64>()
                    })
                    .sum()
            },
        )
        .collect();
    per_row.iter().sum()
}

/// Gradient of [`objective`] with respect to (axis, ln λ, ln μ), reduced
/// in row order. Each lobe visits only the texels of each row within its
/// [`GRAD_CULL`] window ([`Row::window`]): with city.hdr's λ (6 to 243,
/// median 30) a lobe reaches about a quarter of the sphere, and testing
/// every lobe at every texel was most of the fit.
fn gradient(s: &Samples, lobes: &[Lobe]) -> Vec<(DVec3, f64, [f64; 3])> {
    let n = lobes.len();
    let pre = Prepared::of(lobes);
    let partials: Vec<Vec<(DVec3, f64, [f64; 3])>> = s
        .rows
        .par_iter()
        .map_init(
            || (Vec::new(), Vec::new()),
            |(residual, hits): &mut (Vec<[f64; 3]>, Vec<Hit>), row| {
                row_model(s, row, lobes, &pre, residual, hits);
                for (i, r) in residual.iter_mut().enumerate() {
                    let t = row.start + i;
                    *r = std::array::from_fn(|c| 2.0 * s.omega[t] * (r[c] - s.values[t][c]));
                }
                let mut g = vec![(DVec3::ZERO, 0.0, [0.0; 3]); n];
                for &(k, i, x, e) in hits.iter() {
                    let (k, r) = (k as usize, residual[i as usize]);
                    let mu = pre.mus[k];
                    let rmu: f64 = (0..3).map(|c| r[c] * mu[c]).sum::<f64>() * e;
                    let lambda = pre.lambdas[k];
                    g[k].0 += s.dirs[row.start + i as usize] * (rmu * lambda);
                    g[k].1 += -rmu * lambda * x;
                    for c in 0..3 {
                        g[k].2[c] += r[c] * mu[c] * e;
                    }
                }
                g
            },
        )
        .collect();
    let mut total = vec![(DVec3::ZERO, 0.0, [0.0; 3]); n];
    for p in partials {
        for (t, q) in total.iter_mut().zip(p) {
            t.0 += q.0;
            t.1 += q.1;
            for c in 0..3 {
                t.2[c] += q.2[c];
            }
        }
    }
    total
}

/// A lobe within the gradient's cut at a texel of a row: (lobe, texel in
/// the row, ½|d − p|², e^(−λ x)).
type Hit = (u32, u32, f64, f64);

/// Every lobe's λ, μ and axis angles, computed once per pass.
struct Prepared {
    lambdas: Vec<f64>,
    mus: Vec<[f64; 3]>,
    angles: Vec<AxisAngles>,
}

impl Prepared {
    fn of(lobes: &[Lobe]) -> Self {
        Prepared {
            lambdas: lobes.iter().map(Lobe::lambda).collect(),
            mus: lobes.iter().map(|l| l.ln_mu.map(f64::exp)).collect(),
            angles: lobes.iter().map(|l| AxisAngles::of(l.axis)).collect(),
        }
    }
}

/// The model at each texel of `row` into `model`, its lobes added in lobe
/// order, each over the texels within its [`GRAD_CULL`] window
/// ([`Row::window`]); every lobe–texel pair it adds into `hits`.
fn row_model(s: &Samples, row: &Row, lobes: &[Lobe], pre: &Prepared, model: &mut Vec<[f64; 3]>, hits: &mut Vec<Hit>) {
    model.clear();
    model.resize(row.len, [0.0; 3]);
    hits.clear();
    for (k, lobe) in lobes.iter().enumerate() {
        for i in row.window(&pre.angles[k], pre.lambdas[k], GRAD_CULL).into_iter().flatten() {
            let x = 0.5 * (s.dirs[row.start + i] - lobe.axis).length_squared();
            let lx = x * pre.lambdas[k];
            if lx < GRAD_CULL {
                let e = (-lx).exp();
                for c in 0..3 {
                    model[i][c] += pre.mus[k][c] * e;
                }
                hits.push((k as u32, i as u32, x, e));
            }
        }
    }
}

/// Adam on all lobe parameters, with the amplitudes re-solved by NNLS every
/// 20 steps; the lobes end as the best state by [`objective`] among the
/// input and every NNLS solve, so that the fit never leaves them worse
/// than it found them (Adam's steps need not descend, and the NNLS's Gram
/// matrix is the exact one, not the texels' sums).
fn optimise(s: &Samples, lobes: &mut [Lobe], iterations: u32) {
    let n = lobes.len();
    let (b1, b2, eps) = (0.9, 0.999, 1e-30);
    let mut m = vec![[0.0f64; 7]; n];
    let mut v = vec![[0.0f64; 7]; n];
    let mut best = (objective(s, lobes), lobes.to_vec());
    let mut keep_best = |lobes: &[Lobe]| {
        let e = objective(s, lobes);
        if e < best.0 {
            best = (e, lobes.to_vec());
        }
    };
    solve_amplitudes(s, lobes);
    keep_best(lobes);
    for it in 0..iterations {
        let g = gradient(s, lobes);
        // Cosine-decayed steps: 0.02 rad for axes, 0.05 for the logs.
        let decay = 0.5 * (1.0 + (std::f64::consts::PI * it as f64 / iterations.max(1) as f64).cos());
        let steps = [0.02 * decay, 0.02 * decay, 0.02 * decay, 0.05 * decay, 0.05 * decay, 0.05 * decay, 0.05 * decay];
        for k in 0..n {
            // Axis gradient projected onto the tangent plane.
            let a = lobes[k].axis;
            let ga = g[k].0 - a * a.dot(g[k].0);
            let grad = [ga.x, ga.y, ga.z, g[k].1, g[k].2[0], g[k].2[1], g[k].2[2]];
            let mut delta = [0.0; 7];
            for p in 0..7 {
                m[k][p] = b1 * m[k][p] + (1.0 - b1) * grad[p];
                v[k][p] = b2 * v[k][p] + (1.0 - b2) * grad[p] * grad[p];
                let mh = m[k][p] / (1.0 - b1.powi(it as i32 + 1));
                let vh = v[k][p] / (1.0 - b2.powi(it as i32 + 1));
                delta[p] = -steps[p] * mh / (vh.sqrt() + eps);
            }
            let lobe = &mut lobes[k];
            lobe.axis = (lobe.axis + DVec3::new(delta[0], delta[1], delta[2])).normalize();
            lobe.ln_lambda = (lobe.ln_lambda + delta[3]).clamp(0.01f64.ln(), 1e4f64.ln());
            for c in 0..3 {
                lobe.ln_mu[c] = (lobe.ln_mu[c] + delta[4 + c]).max(LN_MU_FLOOR);
            }
        }
        if it % 20 == 19 {
            solve_amplitudes(s, lobes);
            keep_best(lobes);
        }
    }
    solve_amplitudes(s, lobes);
    keep_best(lobes);
    lobes.copy_from_slice(&best.1);
}

/// Below this many smooth lobes at half the level, a level is fitted from
/// the Fibonacci start ([`fit_smooth`]).
pub const NEST_BASE: usize = 8;

/// Fits the smooth lobes of an L-lobe fit whose `sources` lobes went to
/// bright sources: L − `sources` lobes to `map`. The levels nest: where
/// L/2 leaves at least [`NEST_BASE`] smooth lobes, the fit continues the
/// L/2 fit's lobes (computed the same way) with the rest placed at the
/// largest residuals, and since the optimiser keeps the best state, L lobes
/// never fit the working map worse than L/2 do.
/// Otherwise a quarter of the iterations run at a quarter of `width`, then
/// all at `width`.
pub fn fit_smooth(map: &EnvironmentMap, lobes: usize, sources: usize, width: u32, iterations: u32) -> Vec<SgLobe> {
    let fine = downsample_equal_area(map, width);
    to_sg(&fit_level(map, &fine, lobes, sources, width, iterations))
}

/// The lobes as the artifact holds them; an amplitude the fit left at its
/// floor (e^−69, a lobe the NNLS gave nothing) is zero.
fn to_sg(lobes: &[Lobe]) -> Vec<SgLobe> {
    lobes
        .iter()
        .map(|l| SgLobe {
            axis: glam::Vec3::new(l.axis.x as f32, l.axis.y as f32, l.axis.z as f32),
            sharpness: l.lambda() as f32,
            amplitude: l.ln_mu.map(|x| if x <= LN_MU_FLOOR { 0.0 } else { x.exp() as f32 }),
        })
        .collect()
}

/// The floor of a lobe's ln μ (e^−69 ≈ 1e-30): a lobe there adds nothing.
const LN_MU_FLOOR: f64 = -69.0;

/// The smooth lobes of level `lobes` ([`fit_smooth`]).
fn fit_level(
    map: &EnvironmentMap,
    fine: &Samples,
    lobes: usize,
    sources: usize,
    width: u32,
    iterations: u32,
) -> Vec<Lobe> {
    let n = lobes - sources;
    let half = lobes / 2;
    if half >= sources + NEST_BASE {
        let mut fitted = fit_level(map, fine, half, sources, width, iterations);
        let placed = at_residual_peaks(fine, &fitted, n - fitted.len(), n);
        fitted.extend(placed);
        optimise(fine, &mut fitted, iterations);
        fitted
    } else {
        let coarse = downsample_equal_area(map, (width / 4).max(16));
        let total_omega: f64 = coarse.omega.iter().sum();
        let mean: [f64; 3] = std::array::from_fn(|c| {
            coarse.values.iter().zip(&coarse.omega).map(|(v, o)| v[c] * o).sum::<f64>() / total_omega
        });
        let mut fitted = initial(n, mean);
        optimise(&coarse, &mut fitted, iterations / 4);
        optimise(fine, &mut fitted, iterations);
        fitted
    }
}

/// `count` new lobes for a fit of `n` at the texels where the map most
/// exceeds the lobes' model (by luminance), at least a lobe's width
/// (√(2/λ), λ as [`initial`] gives n lobes) apart; where too few such
/// peaks remain, the rest on a Fibonacci sphere. Their amplitudes start at
/// zero, so the lobes' model is the fitted one until the NNLS gives them
/// theirs.
fn at_residual_peaks(s: &Samples, fitted: &[Lobe], count: usize, n: usize) -> Vec<Lobe> {
    let pre = Prepared::of(fitted);
    let mut excess = vec![0.0f64; s.dirs.len()];
    let (mut model, mut hits) = (Vec::new(), Vec::new());
    for row in &s.rows {
        row_model(s, row, fitted, &pre, &mut model, &mut hits);
        for (i, m) in model.iter().enumerate() {
            let t = row.start + i;
            let d: [f32; 3] = std::array::from_fn(|c| (s.values[t][c] - m[c]) as f32);
            excess[t] = super::bright::luminance(d);
        }
    }
    let mut order: Vec<usize> = (0..excess.len()).filter(|&t| excess[t] > 0.0).collect();
    order.sort_by(|&a, &b| excess[b].total_cmp(&excess[a]).then(a.cmp(&b)));
    let lambda = (n as f64 / 4.0).max(0.5);
    let min_cos = 1.0 - 1.0 / lambda; // ½|a − b|² > 1/λ: √(2/λ) apart
    let mut axes: Vec<DVec3> = Vec::with_capacity(count);
    for t in order {
        if axes.len() == count {
            break;
        }
        let d = s.dirs[t];
        if axes.iter().all(|a| a.dot(d) < min_cos) {
            axes.push(d);
        }
    }
    let fill = initial(count - axes.len(), [0.0; 3]);
    axes.extend(fill.iter().map(|l| l.axis));
    axes.into_iter().map(|axis| Lobe { axis, ln_lambda: lambda.ln(), ln_mu: [LN_MU_FLOOR; 3] }).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Merging the polar texels keeps every row's energy and solid angle
    /// (so the fit's weighted sums see the same map), keeps the equator's
    /// texels as they are and takes 128 × 64 texels to 6 258.
    #[test]
    fn equal_area_rows_conserve_energy_and_solid_angle() {
        let map = super::super::random_map(256, 128, 9);
        let box_ = downsample(&map, 128);
        let merged = downsample_equal_area(&map, 128);
        let energy = |s: &Samples| -> [f64; 3] {
            std::array::from_fn(|c| s.values.iter().zip(&s.omega).map(|(v, o)| v[c] * o).sum())
        };
        let (eb, em) = (energy(&box_), energy(&merged));
        for c in 0..3 {
            assert!((eb[c] - em[c]).abs() <= 1e-12 * eb[c], "channel {c}: {} vs {}", eb[c], em[c]);
        }
        let om: f64 = merged.omega.iter().sum();
        assert!((om - 4.0 * std::f64::consts::PI).abs() < 1e-9, "solid angle {om}");
        assert_eq!(box_.dirs.len(), 128 * 64);
        assert_eq!(merged.dirs.len(), 6258, "texels after merging");
        // The equator rows keep their 128 texels; every direction is unit.
        assert!(merged.dirs.iter().all(|d| (d.length() - 1.0).abs() < 1e-6));
        let equator: usize = merged.dirs.iter().filter(|d| d.y.abs() < 0.03).count();
        assert_eq!(equator, 2 * 128, "the two rows nearest the equator");
    }

    /// A level continued from half as many lobes never fits the working map
    /// worse than they do, and the added lobes buy something: a random map
    /// with bright texels, levels 8 → 16 → 32 → 64 without bright sources,
    /// each level's objective against the level below it.
    #[test]
    fn more_lobes_never_fit_the_working_map_worse() {
        let mut map = super::super::random_map(128, 64, 12);
        for (k, t) in map.texels.iter_mut().enumerate() {
            if k % 997 < 3 {
                *t = t.map(|v| 40.0 * v + 10.0);
            }
        }
        let samples = downsample_equal_area(&map, 64);
        let mut previous = f64::INFINITY;
        for lobes in [8, 16, 32, 64] {
            let fitted = fit_level(&map, &samples, lobes, 0, 64, 40);
            assert_eq!(fitted.len(), lobes);
            let e = objective(&samples, &fitted);
            println!("L = {lobes}: objective {e:.6e}");
            assert!(e < previous, "L = {lobes}: {e} after {previous}");
            previous = e;
        }
    }

    /// A row's window holds every texel where the lobe passes the cut
    /// (and, for the test to mean something, often few of the others):
    /// random lobes of λ from 0.3 to 3e4 against every row of a 128 × 64
    /// map with polar runs, cuts e^−16 and e^−30.
    #[test]
    fn row_windows_hold_every_texel_the_lobe_reaches() {
        let map = super::super::random_map(256, 128, 4);
        let samples = downsample_equal_area(&map, 128);
        let mut u = crate::random::uniforms(23);
        let (mut inside, mut visited, mut total) = (0usize, 0usize, 0usize);
        for _ in 0..300 {
            let (z, phi) = (2.0 * u() - 1.0, std::f64::consts::TAU * u());
            let r = (1.0 - z * z).sqrt();
            let axis = DVec3::new(r * phi.cos(), z, r * phi.sin());
            let lambda = 0.3 * 1e5f64.powf(u());
            let angles = AxisAngles::of(axis);
            for cut in [GRAD_CULL, CULL] {
                for row in &samples.rows {
                    let window: Vec<usize> = row.window(&angles, lambda, cut).into_iter().flatten().collect();
                    visited += window.len();
                    total += row.len;
                    for i in 0..row.len {
                        let x = 0.5 * (samples.dirs[row.start + i] - axis).length_squared() * lambda;
                        if x < cut {
                            inside += 1;
                            assert!(
                                window.contains(&i),
                                "λ {lambda}, cut {cut}, row θ {:?}: texel {i} left out",
                                row.sc_theta
                            );
                        }
                    }
                }
            }
        }
        println!("windows visited {visited} of {total} texels for {inside} within the cut");
        assert!(visited < total / 2, "the windows cut little: {visited} of {total}");
    }
}
