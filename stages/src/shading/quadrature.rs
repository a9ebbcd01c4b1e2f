//! Gauss–Legendre rules on [−1, 1], computed once by Newton's iteration on
//! the Legendre recurrence (f64, nodes to ~1e-15).

use std::sync::OnceLock;

/// Most nodes per axis a cell quadrature may use.
pub const MAX_NODES: usize = 8;

/// The n-point rule as (node, weight) pairs, 1 ≤ n ≤ [`MAX_NODES`].
pub fn gauss_legendre(n: usize) -> &'static [(f64, f64)] {
    static RULES: OnceLock<Vec<Vec<(f64, f64)>>> = OnceLock::new();
    let rules = RULES.get_or_init(|| (1..=MAX_NODES).map(rule).collect());
    &rules[n.clamp(1, MAX_NODES) - 1]
}

fn rule(n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|i| {
            // Tricomi's initial guess, then Newton on P_n.
            let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
            let mut dp = 1.0;
            for _ in 0..100 {
                let (mut p0, mut p1) = (1.0, x);
                for k in 2..=n {
                    let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                    p0 = p1;
                    p1 = p2;
                }
                // p1 = P_n(x), p0 = P_{n−1}(x).
                dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
                let dx = p1 / dp;
                x -= dx;
                if dx.abs() < 1e-16 {
                    break;
                }
            }
            (x, 2.0 / ((1.0 - x * x) * dp * dp))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rules_integrate_polynomials_exactly() {
        for n in 1..=MAX_NODES {
            let r = gauss_legendre(n);
            assert!((r.iter().map(|w| w.1).sum::<f64>() - 2.0).abs() < 1e-13, "n={n}");
            // Degree 2n − 1 is exact: ∫ x^(2n−2) = 2/(2n − 1).
            let d = 2 * n - 2;
            let got: f64 = r.iter().map(|(x, w)| w * x.powi(d as i32)).sum();
            assert!((got - 2.0 / (d as f64 + 1.0)).abs() < 1e-13, "n={n}: {got}");
        }
    }
}

#[cfg(test)]
mod knob_range {
    /// The `cell_quadrature` knob accepts exactly the rules tabulated here.
    #[test]
    fn the_knob_range_is_the_rules_here() {
        let k = avis_pipeline::quality::knob("cell_quadrature").unwrap();
        assert_eq!(k.range, avis_pipeline::quality::KnobRange::Closed(1.0, super::MAX_NODES as f64));
    }
}
