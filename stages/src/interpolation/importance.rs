//! Where in the sky the cells are worth splitting further: a bound on the
//! lighting's radiance near every world direction.
//!
//! A cut cell's straight iso-line (see [`super::cells`]) misplaces a
//! curved shadow boundary by a fraction of the cell; what that costs a
//! point is the radiance the misplaced sliver carries. Where the sky is
//! dark the sliver weighs nothing, where a softbox or the sun sits it can
//! carry a quarter of the point's light. So past `cell_depth` a cut cell is
//! split `lighting_depth` more times only where the lighting's radiance
//! bound over it, times its solid angle and its best cosine, reaches
//! `lighting_split` (τ) of E_ref = π L̄, the irradiance a surface would get
//! from the sky's mean radiance L̄. The rule spends cells where a bright
//! lobe meets a boundary (`glossy_studio`'s softboxes) and none under a
//! dim, smooth sky; it reads the SG lighting, the pipeline's own model of
//! the light, so the interpolation takes the fit as an input.

use avis_pipeline::artifact::{EnvTransform, LightingSg};
use glam::Vec3;
use std::f32::consts::{PI, TAU};

/// Texels of the bound's world equirectangular grid in φ (θ has half).
const N_PHI: usize = 64;
/// Texels in θ over [0, π].
const N_THETA: usize = 32;

/// How far (radians) past `reach` and a texel's half-diagonal its bound
/// covers: [`Importance::bound`] finds a direction's texel by angles within
/// [`crate::atan::ATAN2_MAX_ERROR`] (and f32 rounding) of the true ones, so
/// a direction that close to a texel's edge may read its neighbour.
const LOOKUP_SLACK: f32 = 1e-5;
const _: () = assert!(LOOKUP_SLACK > 10.0 * crate::atan::ATAN2_MAX_ERROR);

/// A bound on the SG lighting's luminance within `reach` of every world
/// direction, on a 64 × 32 equirectangular grid (θ from +Y, φ = atan2(z, x)),
/// and the frame's E_ref.
#[derive(Clone, Debug)]
pub struct Importance {
    /// Per texel (row-major in θ): the bound over the cone of half-angle
    /// `reach` about every direction in the texel.
    bound: Vec<f32>,
    /// π L̄ (luminance).
    e_ref: f32,
    /// The cone half-angle the bound covers (radians).
    reach: f32,
}

/// One lobe in world space: unit axis, sharpness and luminance amplitude
/// (the importance bound's and the highlight rule's view of the lighting).
pub(crate) struct WorldLobe {
    /// Unit axis, world space.
    pub axis: Vec3,
    /// λ (clamped at 0).
    pub lambda: f32,
    /// The amplitude's luminance (the mean of its channels), times the environment's scale.
    pub amplitude: f32,
}

/// `lighting`'s lobes placed in the world by `t`, as luminance.
pub(crate) fn world_lobes(lighting: &LightingSg, t: &EnvTransform) -> Vec<WorldLobe> {
    lighting
        .lobes
        .iter()
        .map(|l| WorldLobe {
            axis: t.map_to_world(l.axis.normalize_or(Vec3::Y)).normalize_or(Vec3::Y),
            lambda: l.sharpness.max(0.0),
            amplitude: t.scale * (l.amplitude[0] + l.amplitude[1] + l.amplitude[2]).max(0.0) / 3.0,
        })
        .collect()
}

/// L̄, the lobes' mean luminance over the sphere: Σ a ∫ e^(λ(μ·ω − 1)) dω / 4π
/// (the integral [`crate::sg::sphere_integral`]).
pub(crate) fn mean_luminance(lobes: &[WorldLobe]) -> f32 {
    let sum: f64 = lobes.iter().map(|l| l.amplitude as f64 * crate::sg::sphere_integral(l.lambda as f64)).sum();
    (sum / (4.0 * std::f64::consts::PI)) as f32
}

impl Importance {
    /// The bound of `lighting` placed by `t`, for cells of angular radius up to `reach`.
    pub fn new(lighting: &LightingSg, t: &EnvTransform, reach: f32) -> Self {
        let lobes = world_lobes(lighting, t);
        let mean = mean_luminance(&lobes);
        let (dphi, dtheta) = (TAU / N_PHI as f32, PI / N_THETA as f32);
        let mut bound = Vec::with_capacity(N_PHI * N_THETA);
        for j in 0..N_THETA {
            let theta = (j as f32 + 0.5) * dtheta;
            // Every direction of the texel lies within its half-diagonal of
            // the centre (its widest row's φ extent).
            let widest = (j as f32 * dtheta).sin().max(((j + 1) as f32 * dtheta).sin());
            let half_diagonal = 0.5 * ((dphi * widest).powi(2) + dtheta.powi(2)).sqrt();
            let r = reach + half_diagonal + LOOKUP_SLACK;
            for i in 0..N_PHI {
                let phi = (i as f32 + 0.5) * dphi - PI;
                let w = Vec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin());
                // Each lobe at its closest approach to the cone: e^(λ(cos(max(0, δ − r)) − 1)).
                let b: f32 = lobes
                    .iter()
                    .map(|l| {
                        let delta = w.dot(l.axis).clamp(-1.0, 1.0).acos();
                        let near = (delta - r).max(0.0);
                        l.amplitude * (l.lambda * (near.cos() - 1.0)).exp()
                    })
                    .sum();
                bound.push(b);
            }
        }
        Importance { bound, e_ref: PI * mean, reach }
    }

    /// Whether any cell of side at most `side` (radians, in φ and θ; its solid
    /// angle at most side²) can reach τ of E_ref: where none can, the splits
    /// past `cell_depth` are off for the frame, and the subdivision is the
    /// ordinary one (the default scene's city.hdr at τ = 0.3).
    pub fn can_split(&self, side: f32, tau: f32) -> bool {
        self.max_bound() * side * side >= tau * self.e_ref
    }

    /// L̄, the sky's mean luminance (E_ref / π).
    pub fn mean_radiance(&self) -> f32 {
        self.e_ref / PI
    }

    /// The largest bound over the sky.
    pub fn max_bound(&self) -> f32 {
        self.bound.iter().copied().fold(0.0f32, f32::max)
    }

    /// The cone half-angle the bound covers.
    pub fn reach(&self) -> f32 {
        self.reach
    }

    /// The bound at world direction `w` (unit), for a cone of up to [`Self::reach`] about it.
    /// The texel comes from the polynomial [`crate::atan::atan2`] (θ as
    /// atan2(√(x² + z²), y)): libm's `acosf` and `atan2f` were two thirds
    /// of the lighting splits' test, 4 % of the interpolation's
    /// instructions. A direction within its error of a texel's edge may read
    /// the neighbour, whose cones reach it by `LOOKUP_SLACK`.
    pub fn bound(&self, w: Vec3) -> f32 {
        let theta = crate::atan::atan2((w.x * w.x + w.z * w.z).sqrt(), w.y);
        let phi = crate::atan::atan2(w.z, w.x) + PI;
        let j = ((theta / PI * N_THETA as f32) as usize).min(N_THETA - 1);
        let i = ((phi / TAU * N_PHI as f32) as usize).min(N_PHI - 1);
        self.bound[j * N_PHI + i]
    }

    /// Whether a cell about `w` of radius ≤ [`Self::reach`], solid angle
    /// `omega` and largest cosine to the normal `cos_max` may carry τ of E_ref.
    pub fn worth_splitting(&self, w: Vec3, omega: f32, cos_max: f32, tau: f32) -> bool {
        self.bound(w) * omega * cos_max.max(0.0) >= tau * self.e_ref
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use avis_pipeline::artifact::SgLobe;

    /// The bound holds: over random directions and cones of the bound's
    /// reach, no direction within the cone has more luminance than the
    /// bound read at the cone's axis (brute force over the lobes).
    #[test]
    fn the_bound_covers_every_direction_within_reach() {
        let lobes = vec![
            SgLobe { axis: Vec3::new(0.3, 0.8, -0.5).normalize(), sharpness: 240.0, amplitude: [50.0, 40.0, 30.0] },
            SgLobe { axis: Vec3::new(-0.7, 0.2, 0.1).normalize(), sharpness: 20.0, amplitude: [2.0, 2.0, 2.0] },
            SgLobe { axis: Vec3::Y, sharpness: 0.5, amplitude: [0.3, 0.4, 0.5] },
        ];
        let sg = LightingSg::synthetic(lobes);
        let t = EnvTransform { scale: 0.5, rotate_y_deg: 30.0 };
        let reach = 0.19;
        let imp = Importance::new(&sg, &t, reach);
        let u = |k: u64| (crate::random::splitmix64(k) >> 40) as f32 / (1u64 << 24) as f32;
        let sphere = |k: u64| {
            let (z, phi) = (1.0 - 2.0 * u(2 * k), TAU * u(2 * k + 1));
            let s = (1.0 - z * z).max(0.0).sqrt();
            Vec3::new(s * phi.cos(), s * phi.sin(), z)
        };
        let mut tight = 0;
        for k in 0..20_000u64 {
            let axis = sphere(3 * k);
            let off = sphere(3 * k + 1);
            let tangent = (off - axis * off.dot(axis)).normalize_or(Vec3::X);
            let angle = reach * u(7 * k + 1_000_003);
            let w = (axis * angle.cos() + tangent * angle.sin()).normalize();
            let value = t.scale * sg.radiance(t.world_to_map(w)).iter().sum::<f32>() / 3.0;
            let b = imp.bound(axis);
            assert!(value <= b * 1.0001 + 1e-6, "at {w:?} {value} > bound {b} at {axis:?}");
            tight += usize::from(value > 0.5 * b);
        }
        assert!(tight > 100, "the bound is never within 2× of the radiance ({tight})");
    }

    /// E_ref of a constant sky of radiance L (one λ → 0 lobe) is π L.
    #[test]
    fn a_constant_sky_gives_pi_l() {
        let sg = LightingSg::synthetic(vec![SgLobe { axis: Vec3::Y, sharpness: 0.0, amplitude: [2.0, 2.0, 2.0] }]);
        let imp = Importance::new(&sg, &EnvTransform::default(), 0.1);
        assert!((imp.e_ref - 2.0 * PI).abs() < 1e-4, "{}", imp.e_ref);
        // A cell of a hundredth of the hemisphere at the zenith: ω L / (π L) = 0.02 of E_ref.
        let omega = 0.01 * TAU;
        assert!(imp.worth_splitting(Vec3::Y, omega, 1.0, 0.019));
        assert!(!imp.worth_splitting(Vec3::Y, omega, 1.0, 0.021));
    }
}
