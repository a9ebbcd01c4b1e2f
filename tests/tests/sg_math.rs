//! SG math against independent f64 quadrature: the closed forms to 1e-4
//! relative, the tabulated hemisphere integrals to their stated bound,
//! products of degenerate axes finite, and no NaN/inf anywhere in range.

use avis_stages::sg::{
    HEMISPHERE_TABLE_MAX_ERROR, Sg, Weight, hemisphere_integral, hemisphere_integral_exact,
    hemisphere_integral_per_row, integrate, product, sphere_integral,
};
use glam::DVec3;
use proptest::prelude::*;
use std::f64::consts::PI;

const LAMBDAS: [f64; 6] = [1e-4, 1e-2, 1.0, 10.0, 1e3, 1e5];

/// Deterministic directions spread over the sphere.
fn axes() -> Vec<DVec3> {
    (0..5)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / 5.0;
            let phi = i as f64 * 2.399_963;
            let r = (1.0 - z * z).sqrt();
            DVec3::new(r * phi.cos(), z, r * phi.sin())
        })
        .collect()
}

fn frame(n: DVec3) -> (DVec3, DVec3) {
    let t = if n.x.abs() < 0.9 { DVec3::X } else { DVec3::Y };
    let t = (t - n * n.dot(t)).normalize();
    (t, n.cross(t))
}

/// ∫ over θ ∈ [0, θmax] (about `n`) of f(ω) dω by nested adaptive
/// Gauss–Kronrod in spherical coordinates, split around the lobe at `p`
/// at the scales of its width 1/√λ. Independent of the 1-D reductions.
fn nested(n: DVec3, theta_max: f64, p: DVec3, lambda: f64, f: impl Fn(DVec3) -> f64) -> f64 {
    let (t, b) = frame(n);
    let tp = n.dot(p).clamp(-1.0, 1.0).acos();
    let pp = b.dot(p).atan2(t.dot(p));
    let w = (1.0 / lambda.max(1e-12)).sqrt();
    let mut tc: Vec<f64> = vec![0.0, theta_max];
    for k in [-16.0, -4.0, -1.0, 0.0, 1.0, 4.0, 16.0] {
        let x = tp + k * w;
        if x > 0.0 && x < theta_max {
            tc.push(x);
        }
    }
    tc.sort_by(f64::total_cmp);
    let inner = |theta: f64| {
        let (st, ct) = theta.sin_cos();
        let g = |phi: f64| {
            let (sp, cp) = phi.sin_cos();
            f(n * ct + (t * cp + b * sp) * st) * st
        };
        let mut pc = vec![pp - PI, pp + PI];
        for k in [-16.0, -4.0, -1.0, 0.0, 1.0, 4.0, 16.0] {
            let x = pp + k * w / st.max(1e-9);
            if x > pp - PI && x < pp + PI {
                pc.push(x);
            }
        }
        pc.sort_by(f64::total_cmp);
        pc.windows(2).map(|s| integrate(g, s[0], s[1], 1e-13)).sum::<f64>()
    };
    tc.windows(2).map(|s| integrate(inner, s[0], s[1], 1e-12)).sum()
}

#[test]
fn sphere_integral_matches_quadrature() {
    for &l in &LAMBDAS {
        for p in axes() {
            let sg = Sg::new(p, l, 1.0);
            let q = nested(DVec3::Y, PI, p, l, |w| sg.eval(w));
            let c = sphere_integral(l);
            assert!((q - c).abs() <= 1e-4 * c, "λ={l} p={p}: quadrature {q} vs closed form {c}");
        }
    }
}

#[test]
fn hemisphere_reductions_match_quadrature() {
    let n = DVec3::new(0.2, 0.9, -0.3).normalize();
    for &l in &LAMBDAS {
        for p in axes() {
            let sg = Sg::new(p, l, 1.0);
            for weight in [Weight::Flat, Weight::Cosine] {
                let q = nested(n, PI / 2.0, p, l, |w| {
                    sg.eval(w) * if weight == Weight::Cosine { n.dot(w).max(0.0) } else { 1.0 }
                });
                let e = hemisphere_integral_exact(l, n.dot(p), weight);
                // Relative 1e-4, or 1e-10 of the lobe's sphere integral for values that vanish.
                let tol = 1e-4 * e.abs() + 1e-10 * sphere_integral(l);
                assert!((q - e).abs() <= tol, "λ={l} c={} {weight:?}: {q} vs {e}", n.dot(p));
            }
        }
    }
}

#[test]
fn table_error_is_within_the_stated_bound() {
    let mut worst: f64 = 0.0;
    let mut s = 12345u64;
    let mut rnd = || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut cases: Vec<(f64, f64)> = Vec::new();
    for &l in &LAMBDAS {
        for c in [-1.0, -0.5, -1e-3, 0.0, 1e-3, 0.01, 0.5, 1.0] {
            cases.push((l, c));
        }
    }
    for _ in 0..3000 {
        let l = (rnd() * (1e5f64.ln() - 1e-4f64.ln()) + 1e-4f64.ln()).exp();
        // Half the samples near the horizon, where sharp lobes are cut.
        let c = if rnd() < 0.5 { 2.0 * rnd() - 1.0 } else { (2.0 * rnd() - 1.0) * 4.0 / l.sqrt().max(1.0) };
        cases.push((l, c.clamp(-1.0, 1.0)));
    }
    // Both lookups of the table: the shading's (every row at the query's
    // stretch) and the fits' (each row at its own).
    let mut worst_per_row: f64 = 0.0;
    for (l, c) in cases {
        for weight in [Weight::Flat, Weight::Cosine] {
            let exact = hemisphere_integral_exact(l, c, weight);
            let err = (hemisphere_integral(l, c, weight) - exact).abs() / sphere_integral(l);
            let err_per_row = (hemisphere_integral_per_row(l, c, weight) - exact).abs() / sphere_integral(l);
            worst = worst.max(err);
            worst_per_row = worst_per_row.max(err_per_row);
            assert!(
                err.max(err_per_row) <= HEMISPHERE_TABLE_MAX_ERROR,
                "λ={l} c={c} {weight:?}: error {err:.2e} / {err_per_row:.2e} (per row) of the sphere integral"
            );
        }
    }
    println!("worst table error per row: {worst_per_row:.3e} of the lobe's sphere integral");
    println!("worst table error: {worst:.3e} of the lobe's sphere integral (bound {HEMISPHERE_TABLE_MAX_ERROR:.0e})");
}

#[test]
fn degenerate_products_are_finite() {
    let z = DVec3::Z;
    let near = DVec3::new(1e-9, 0.0, 1.0).normalize();
    for &l1 in &LAMBDAS {
        for &l2 in &LAMBDAS {
            for (a, b) in [(z, -z), (z, z), (z, near), (near, -z)] {
                let (p, lm, s) = product(a, l1, b, l2);
                assert!(p.is_finite() && (p.length() - 1.0).abs() < 1e-12, "axis {p}");
                assert!(lm.is_finite() && lm >= 0.0 && s.is_finite() && s <= 0.0, "λ1={l1} λ2={l2}: λm={lm} s={s}");
            }
        }
    }
    // Identical axes: sharpnesses add and nothing is lost.
    let (_, lm, s) = product(z, 3.0, z, 4.0);
    assert!((lm - 7.0).abs() < 1e-12 && s.abs() < 1e-12);
}

proptest! {
    #[test]
    fn random_lobes_stay_finite_and_non_negative(
        x in -1.0f64..1.0, y in -1.0f64..1.0, z in -1.0f64..1.0,
        ln_l in (1e-4f64).ln()..(1e5f64).ln(), mu in 0.0f64..1e6,
        nx in -1.0f64..1.0, ny in -1.0f64..1.0, nz in -1.0f64..1.0,
    ) {
        let p = DVec3::new(x, y, z);
        let n = DVec3::new(nx, ny, nz);
        prop_assume!(p.length() > 1e-3 && n.length() > 1e-3);
        let sg = Sg::new(p, ln_l.exp(), mu);
        let n = n.normalize();
        for v in [sg.integral(), sg.hemisphere_integral(n, Weight::Flat), sg.hemisphere_integral(n, Weight::Cosine), sg.eval(n)] {
            prop_assert!(v.is_finite() && v >= 0.0, "{v}");
        }
        let sq = sg.product(&Sg::new(-p, ln_l.exp(), mu));
        prop_assert!(sq.mu.is_finite() && sq.lambda.is_finite() && sq.axis.is_finite());
        prop_assert!(sg.hemisphere_integral(n, Weight::Flat) <= sg.integral() * (1.0 + 1e-9));
    }
}
