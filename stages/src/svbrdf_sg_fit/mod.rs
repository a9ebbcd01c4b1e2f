//! `svbrdf_sg_fit` (stage 2): the GGX specular lobe times the cosine as M
//! SGs, tabulated over α (log-spaced, 1e-3 to 1) and θo, and the per-point
//! lookup that turns a point's (α, ρs, Fresnel, n, ωo) into world lobes.
//!
//! Wang 2009 fits the NDF with SGs, warps them into the reflected direction
//! and evaluates F·G·cos at the lobe centre; past θo = 60° that errs by
//! 30–90 % even at α = 0.1 (DESIGN §3 note 2). Here each (α, θo) entry is
//! fitted to f·cos itself ([`fit`]), so G, the cosine and the off-specular
//! shift of the lobe are all in the fit. Each entry records the relative L2
//! error of f·cos and the error of its energy ∫ f·cos dω, which is then made
//! exact by scaling the amplitudes (energy is what a glossy highlight must
//! not lose).
//!
//! Lookup interpolates each lobe's (axis angle, ln λ, ln amplitude)
//! bilinearly in (ln α, θo); lobes are stored sharpest first and fitted by
//! continuation in θo, so neighbouring entries' lobes correspond.

pub mod fit;

use crate::sg::Sg;
use avis_pipeline::artifact::{BrdfLobe, BrdfParams, BrdfSgTable, Fresnel};
use avis_pipeline::{Inputs, RunContext, Slot, Stage, StageError};
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// Params of the BRDF fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BrdfFitParams {
    /// M, lobes per entry (1 to 4).
    pub lobes: u32,
    /// Entries in α (log-spaced over [1e-3, 1]).
    pub n_alpha: u32,
    /// Entries in θo (uniform over [0, 87°]).
    pub n_theta: u32,
    /// Quadrature points per axis of the half-vector grid.
    pub samples: u32,
}

impl Default for BrdfFitParams {
    fn default() -> Self {
        BrdfFitParams { lobes: 4, n_alpha: 16, n_theta: 12, samples: 32 }
    }
}

/// Largest θo in the table; beyond it the last entry is used.
pub const THETA_O_MAX: f64 = 87.0 * std::f64::consts::PI / 180.0;

/// The stage (no inputs: the table depends on its params only).
pub struct SvbrdfSgFit;

impl Stage for SvbrdfSgFit {
    type Params = BrdfFitParams;
    type Output = BrdfSgTable;
    const NAME: &'static str = "svbrdf_sg_fit";
    const VERSION: u32 = 1;
    const INPUTS: &'static [Slot] = &[];

    fn run_cpu(p: &BrdfFitParams, _inputs: &Inputs<'_>, ctx: &RunContext) -> Result<BrdfSgTable, StageError> {
        if !(1..=4).contains(&p.lobes) || p.n_alpha < 2 || p.n_theta < 2 || p.samples < 8 {
            return Err(StageError::Params {
                stage: Self::NAME,
                message: format!("lobes {} must be 1..=4, n_alpha and n_theta ≥ 2, samples ≥ 8", p.lobes),
            });
        }
        let table = fit::fit_table(p);
        ctx.record("entries", table.entries.len() as f64);
        Ok(table)
    }
}

fn bracket(grid: &[f32], x: f64) -> (usize, f64) {
    let n = grid.len();
    if x <= grid[0] as f64 {
        return (0, 0.0);
    }
    if x >= grid[n - 1] as f64 {
        return (n - 2, 1.0);
    }
    let i = grid.iter().position(|&g| g as f64 > x).unwrap_or(n - 1) - 1;
    (i, (x - grid[i] as f64) / (grid[i + 1] - grid[i]) as f64)
}

/// The table's lobes at (α, θo), in the local frame (n = +Z, ωo in the x–z
/// plane with x ≥ 0), for ρs = 1 and S = 1.
pub fn lobes_at(table: &BrdfSgTable, alpha: f64, theta_o: f64) -> Vec<BrdfLobe> {
    let ln_alphas: Vec<f32> = table.alphas.iter().map(|a| a.ln()).collect();
    let (ia, fa) = bracket(&ln_alphas, alpha.max(1e-3).ln());
    let (it, ft) = bracket(&table.theta_o, theta_o);
    let m = table.lobes_per_entry as usize;
    (0..m)
        .map(|k| {
            let mut beta = 0.0;
            let mut ln_l = 0.0;
            let mut ln_a = 0.0;
            for (da, wa) in [(0, 1.0 - fa), (1, fa)] {
                for (dt, wt) in [(0, 1.0 - ft), (1, ft)] {
                    let w = wa * wt;
                    if w == 0.0 {
                        continue;
                    }
                    let l = &table.entry(ia + da, it + dt).lobes[k];
                    beta += w * (l.axis.x as f64).atan2(l.axis.z as f64);
                    ln_l += w * (l.sharpness as f64).ln();
                    ln_a += w * (l.amplitude as f64).max(1e-30).ln();
                }
            }
            BrdfLobe {
                axis: glam::Vec3::new(beta.sin() as f32, 0.0, beta.cos() as f32),
                sharpness: ln_l.exp() as f32,
                amplitude: ln_a.exp() as f32,
            }
        })
        .collect()
}

/// The specular lobes of a point in world space, per channel of ρs:
/// `(lobe with μ = 1, [S_r, S_g, S_b])`. `n` is the shading normal, `wo`
/// the unit view direction (n·ωo > 0). With Schlick, S is evaluated at the
/// half vector of the lobe axis and ωo.
pub fn world_lobes(table: &BrdfSgTable, p: &BrdfParams, n: DVec3, wo: DVec3) -> Vec<(Sg, [f64; 3])> {
    let cos_o = n.dot(wo).clamp(-1.0, 1.0);
    if cos_o <= 0.0 {
        return vec![];
    }
    let tangent = wo - n * cos_o;
    let x = if tangent.length_squared() > 1e-20 {
        tangent.normalize()
    } else {
        crate::frame::onb(n.as_vec3()).0.as_dvec3()
    };
    let theta_o = tangent.length().atan2(cos_o);
    lobes_at(table, p.alpha as f64, theta_o)
        .iter()
        .map(|l| {
            let axis = (x * l.axis.x as f64 + n * l.axis.z as f64).normalize();
            let s: [f64; 3] = std::array::from_fn(|c| match p.fresnel {
                Fresnel::None => p.rho_s[c] as f64,
                Fresnel::Schlick => {
                    let h = (axis + wo).normalize();
                    crate::brdf::schlick(p.rho_s[c] as f64, h.dot(axis))
                }
            });
            (Sg { axis, lambda: l.sharpness as f64, mu: l.amplitude as f64 }, s)
        })
        .collect()
}
