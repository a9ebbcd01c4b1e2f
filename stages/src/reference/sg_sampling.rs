//! Importance sampling of the SG lighting (`lighting = sg`): the lobes are
//! the light, so the reference samples them rather than the map they were
//! fitted to.
//!
//! The map's sampler would leave the `lighting = sg` estimate unbiased, but
//! a measured lobe's Gaussian tail reaches past the disc it stands for
//! (studio.hdr's key light: λ ≈ 10³, a 4° disc), where the map's density is
//! small: at 1024 paths the switched reference was visibly noisier than the
//! exact one, and the noise read as lighting error. Here a lobe is picked
//! with probability ∝ luminance(μ) · ∫G (its share of the luminance), then a
//! direction about its axis from the SG's own distribution, whose CDF in
//! cos θ inverts in closed form: cos θ = 1 + ln(1 + ξ (e^{−2λ} − 1)) / λ.
//! The density of the mixture is then proportional to the lighting's
//! luminance, so the luminance of radiance / pdf is the same for every
//! direction (the unit test's closed form).

use avis_pipeline::artifact::image::luminance;
use glam::DVec3;
use std::f64::consts::TAU;

/// The sampler: world-space lobes (axis, λ) and their pick probabilities.
pub struct SgSampler {
    lobes: Vec<(DVec3, f64)>,
    cdf: Vec<f64>,
    prob: Vec<f64>,
}

/// λ / (2π (1 − e^{−2λ})): the peak of a unit-integral lobe, stable near 0.
fn normaliser(lambda: f64) -> f64 {
    if lambda < 1e-8 { 1.0 / (2.0 * TAU) } else { lambda / (TAU * -(-2.0 * lambda).exp_m1()) }
}

impl SgSampler {
    /// Builds the sampler of world-space lobes (axis, λ, RGB μ).
    pub fn new(lobes: &[(DVec3, f64, [f64; 3])]) -> Self {
        let weights: Vec<f64> = lobes
            .iter()
            .map(|(_, l, mu)| {
                let w = luminance(mu.map(|m| m as f32)) * crate::sg::sphere_integral(*l);
                if w.is_finite() { w.max(0.0) } else { 0.0 }
            })
            .collect();
        let total: f64 = weights.iter().sum();
        let prob: Vec<f64> = if total > 0.0 {
            weights.iter().map(|w| w / total).collect()
        } else {
            // No light at all: spread the samples over the lobes (any density is right for zero radiance).
            vec![1.0 / lobes.len().max(1) as f64; lobes.len()]
        };
        let mut acc = 0.0;
        let cdf = prob
            .iter()
            .map(|p| {
                acc += p;
                acc
            })
            .collect();
        SgSampler { lobes: lobes.iter().map(|(a, l, _)| (*a, *l)).collect(), cdf, prob }
    }

    /// A world direction and its solid-angle density, from three uniform numbers.
    pub fn sample(&self, r: [f64; 3]) -> (DVec3, f64) {
        if self.lobes.is_empty() {
            return (DVec3::Y, 0.0);
        }
        let k = self.cdf.partition_point(|&c| c <= r[0] * self.cdf[self.cdf.len() - 1]).min(self.lobes.len() - 1);
        let (axis, lambda) = self.lobes[k];
        let cos = if lambda < 1e-8 {
            1.0 - 2.0 * r[1]
        } else {
            (1.0 + (r[1] * (-2.0 * lambda).exp_m1()).ln_1p() / lambda).clamp(-1.0, 1.0)
        };
        let sin = (1.0 - cos * cos).max(0.0).sqrt();
        let phi = TAU * r[2];
        let (t, b) = axis.any_orthonormal_pair();
        let d = (t * (sin * phi.cos()) + b * (sin * phi.sin()) + axis * cos).normalize();
        (d, self.pdf(d))
    }

    /// The solid-angle density of sampling world direction `d`.
    pub fn pdf(&self, d: DVec3) -> f64 {
        self.lobes
            .iter()
            .zip(&self.prob)
            .filter(|(_, p)| **p > 0.0)
            .map(|((a, l), p)| p * normaliser(*l) * (-0.5 * l * (d - *a).length_squared()).exp())
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lobes() -> Vec<(DVec3, f64, [f64; 3])> {
        vec![
            (DVec3::new(0.3, 0.9, 0.1).normalize(), 1016.0, [2877.0, 3314.0, 3794.0]),
            (DVec3::new(-0.5, 0.2, 0.8).normalize(), 12.0, [0.3, 0.2, 0.1]),
            (DVec3::new(0.0, -1.0, 0.0), 0.5, [0.05, 0.05, 0.06]),
            (DVec3::X, 4.0e4, [0.0, 0.0, 0.0]),
        ]
    }

    #[test]
    fn luminance_over_pdf_is_the_total_luminance_for_every_sample() {
        let l = lobes();
        let s = SgSampler::new(&l);
        let total: f64 =
            l.iter().map(|(_, lam, mu)| luminance(mu.map(|m| m as f32)) * crate::sg::sphere_integral(*lam)).sum();
        let mut rng = 0x1234_5678u64;
        let mut next = || {
            rng = crate::random::splitmix64(rng);
            (rng >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..2000 {
            let (d, pdf) = s.sample([next(), next(), next()]);
            let radiance: [f64; 3] = std::array::from_fn(|c| {
                l.iter().map(|(a, lam, mu)| mu[c] * (-0.5 * lam * (d - *a).length_squared()).exp()).sum::<f64>()
            });
            let lum = luminance(radiance.map(|x| x as f32));
            assert!((lum / pdf / total - 1.0).abs() < 1e-5, "{lum} / {pdf} vs {total}");
        }
    }

    #[test]
    fn the_density_integrates_to_one() {
        let s = SgSampler::new(&lobes()[1..3]);
        // Midpoint rule over (cos θ, φ): the broad lobes are smooth enough for 400 × 400.
        let n = 400;
        let mut sum = 0.0;
        for i in 0..n {
            let z = -1.0 + 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            for j in 0..n {
                let phi = TAU * (j as f64 + 0.5) / n as f64;
                sum += s.pdf(DVec3::new(r * phi.cos(), z, r * phi.sin()));
            }
        }
        let integral = sum * 2.0 / n as f64 * TAU / n as f64;
        assert!((integral - 1.0).abs() < 1e-4, "{integral}");
    }
}
