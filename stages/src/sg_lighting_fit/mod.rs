//! `sg_lighting_fit` (stage 1): environment map → `LightingSg`, L lobes.
//!
//! The fit has two parts (ARCHITECTURE §3 note 1):
//!
//! 1. **Bright sources** ([`bright`]): a small source holding a large share
//!    of the map's energy (park.hdr's sun: 64 % within 0.5°) gets its own
//!    lobe, measured rather than fitted: axis = the energy centroid, power
//!    = the background-subtracted energy of its window (so the energy is
//!    right by construction), λ from the second moment E[1 − p·ω] = 1/λ
//!    (up to 1e5 for sources smaller than a texel). The window is then
//!    filled with its background.
//! 2. **The rest** ([`fit`]): the remaining L′ lobes continue the fit of
//!    L/2 lobes (computed the same way) with the new ones placed at the
//!    largest residuals, or, below 8 smooth lobes at L/2, start on a
//!    Fibonacci sphere; they are fitted by solid-angle weighted least squares on a
//!    box-downsampled copy of the map (first at a quarter of the working
//!    width, then at it; near the poles a row's texels merged in runs so
//!    that none is much wider than tall, [`fit::downsample_equal_area`]):
//!    Adam on (axis, ln λ, ln μ) — positivity by
//!    parameterisation — alternating with non-negative least squares for
//!    the RGB amplitudes, the best state kept, so that L lobes never fit
//!    the working map worse than L/2. Sums are reduced in a fixed chunk
//!    order, so the fit is deterministic whatever the thread count.
//!
//! The artifact reports the relative L2 error of the reconstruction on the
//! full-resolution texels, and of the cosine- and gloss-prefiltered maps
//! ([`error`]), where the raw figure is ruled by a few sun texels.

pub mod bright;
pub mod error;
pub mod fit;
pub mod residual;

use avis_pipeline::artifact::{ArtifactKind, EnvironmentMap, LightingSg, SgLobe};
use avis_pipeline::{Inputs, RunContext, Slot, Stage, StageError};
use serde::{Deserialize, Serialize};

/// Params of the lighting fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LightingFitParams {
    /// L, lobes in all (8 to 256).
    pub lobes: u32,
    /// Width of the working map (height = width / 2).
    pub fit_width: u32,
    /// Adam iterations at the working resolution (a quarter of them at the coarse level).
    pub iterations: u32,
    /// Most lobes given to bright sources.
    pub max_bright_sources: u32,
    /// Whether the artifact carries the fit's residual, prefiltered
    /// ([`residual`]), for the shading's unshadowed terms.
    #[serde(default)]
    pub residual: bool,
}

impl LightingFitParams {
    /// The knobs' params: L = `sg_lobes`.
    pub fn from_quality(q: &avis_pipeline::quality::Quality) -> Self {
        Self::with_lobes(q.sg_lobes)
    }

    /// Provisional defaults for L lobes (the shading issue's study settles L).
    pub fn with_lobes(lobes: u32) -> Self {
        LightingFitParams {
            lobes,
            fit_width: 128,
            iterations: 160,
            max_bright_sources: (lobes / 4).clamp(1, 4),
            residual: true,
        }
    }
}

impl Default for LightingFitParams {
    fn default() -> Self {
        Self::with_lobes(64)
    }
}

/// The stage.
pub struct SgLightingFit;

impl Stage for SgLightingFit {
    type Params = LightingFitParams;
    type Output = LightingSg;
    const NAME: &'static str = "sg_lighting_fit";
    // 2: the working map's polar rows merged (`fit::downsample_equal_area`);
    //    the gloss error's kernel cut at e^−20.
    // 3: the gradient's lobes cut at e^−16 (`fit::GRAD_CULL`).
    // 4: each lobe's texels by row windows (`fit::Row::window`), the
    //    gradient reduced in row order.
    // 5: the prefiltered residual (`residual`).
    // 6: levels nested from L/2 (`fit::fit_smooth`), the best state kept;
    //    a bright source's window ends where its fall-off does
    //    (`bright::TAIL`); up to 4 bright sources from L = 16.
    const VERSION: u32 = 6;
    const INPUTS: &'static [Slot] = &[Slot::required("environment", ArtifactKind::EnvironmentMap)];

    fn run_cpu(p: &LightingFitParams, inputs: &Inputs<'_>, ctx: &RunContext) -> Result<LightingSg, StageError> {
        let map: &EnvironmentMap = inputs.get("environment")?;
        crate::quality::check_params(Self::NAME, &[("sg_lobes", p.lobes as f64)])?;
        if p.fit_width < 16 || !p.fit_width.is_multiple_of(2) {
            return Err(StageError::Params {
                stage: Self::NAME,
                message: format!("fit_width {} must be even and ≥ 16", p.fit_width),
            });
        }
        let out = fit_environment(map, p);
        ctx.record("lobes", out.lobes.len() as f64);
        ctx.record("rel_l2_error", out.rel_l2_error as f64);
        Ok(out)
    }
}

/// The lobes alone (bright sources, then the smooth part), without the error evaluation.
pub fn fit_lobes(map: &EnvironmentMap, p: &LightingFitParams) -> Vec<SgLobe> {
    let max_sources = p.max_bright_sources.min(p.lobes.saturating_sub(1)) as usize;
    let (sources, residual) = bright::extract(map, max_sources);
    let (total, bright) = (p.lobes as usize, sources.len());
    let smooth =
        if total > bright { fit::fit_smooth(&residual, total, bright, p.fit_width, p.iterations) } else { vec![] };
    sources.into_iter().chain(smooth).collect()
}

/// The artifact for given lobes: the lobes, their three errors against
/// `map` (whose probes are `probes`) and, if asked, their residual
/// prefiltered (with the errors of the lobes plus it, [`error::errors`]).
/// The lobes are reconstructed at the map's texels once for both.
pub fn with_errors(
    map: &EnvironmentMap,
    probes: &error::Probes,
    lobes: Vec<SgLobe>,
    with_residual: bool,
) -> (LightingSg, Option<error::FitErrors>) {
    let recon = error::reconstruct(map, &lobes);
    let residual = with_residual.then(|| residual::fit_residual(map, &recon));
    let (errors, corrected) = error::errors(map, probes, &lobes, &recon, residual.as_ref());
    let fit = LightingSg {
        residual,
        lobes,
        source_width: map.width,
        source_height: map.height,
        rel_l2_error: errors.raw as f32,
        rel_l2_error_cosine: errors.cosine as f32,
        rel_l2_error_gloss: errors.gloss as f32,
    };
    (fit, corrected)
}

/// The whole fit (the stage without the DAG plumbing), for `avis fit-env` and benchmarks.
pub fn fit_environment(map: &EnvironmentMap, p: &LightingFitParams) -> LightingSg {
    let probes = error::Probes::of(map);
    with_errors(map, &probes, fit_lobes(map, p), p.residual).0
}

/// A `w` × `h` map of uniform random radiance in [0, 1) (the tests' input).
#[cfg(test)]
fn random_map(w: u32, h: u32, seed: u64) -> EnvironmentMap {
    let mut s = seed;
    let texels: Vec<[f32; 3]> = (0..w * h)
        .map(|_| {
            std::array::from_fn(|_| {
                s = crate::random::splitmix64(s);
                (s >> 40) as f32 / (1u64 << 24) as f32
            })
        })
        .collect();
    EnvironmentMap { width: w, height: h, texels, source: String::new(), clamped_texels: 0 }
}
