//! `spatial_sampling` (stage 3): where visibility is sampled.
//!
//! **Level 1** spreads points over every surface with area-uniform density
//! at a spacing relative to the geometry, never absolute metres: for each
//! object, `base_spacing` × the smaller of the scene's bounds diagonal and
//! the object's own (object-space bounds at its scale, so rigid motion
//! keeps it). A head on a wide floor has detail at its own scale; at the
//! scene's it would get a few dozen samples, too far apart for any two to
//! have normals within β, and nothing between them could be blended or
//! refined. Each triangle gets ⌊A/s² + ξ⌋ points (ξ a hash of the seed and
//! the triangle, so the expected count is exact and the result is
//! deterministic), placed by the R2 low-discrepancy sequence folded into
//! the triangle. Area-uniform rather than per vertex, because tessellation
//! density says nothing about where shadows are (Suzanne's 15 744 triangles
//! would otherwise outweigh a 2-triangle floor); low-discrepancy rather
//! than random, so large triangles are not clumpy.
//!
//! **Level k ≥ 2** looks at each pair of nearby samples of level k−1 (same
//! object, within twice the larger spacing) and samples the region around
//! it again at half the spacing when
//! - the normals are within 2° and the fraction of differing texels,
//!   texel for texel, exceeds `refine_threshold`;
//! - the normals are within β and the fraction of differing directions,
//!   compared in world directions above both horizons, exceeds it;
//! - the normals are further apart than β but less than
//!   [`CURVATURE_LIMIT_DEG`]: at level 2, the surface curves faster than
//!   the spacing resolves (a fold — a crease, a box edge — is left alone);
//!   past level 2, when the world-direction comparison exceeds it.
//!
//! Only pairs of two level k−1 samples: a pair with a coarser sample
//! would take its spacing, and half of that is level k−1's again.
//!
//! New points are kept at least half their spacing from every sample, up
//! to `sample_budget` in all.
//!
//! Samples on animated objects keep their object-space position and
//! normal, so a later frame can re-pose them.

mod place;

use avis_pipeline::artifact::{ArtifactKind, PosedScene, SampleSet, VisibilityMaps};
use avis_pipeline::{Inputs, RunContext, Slot, Stage, StageError};
use serde::{Deserialize, Serialize};

pub use place::{CURVATURE_LIMIT_DEG, level_one, neighbours, object_spacings, refine};

/// Params of one sampling node.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SamplingParams {
    /// The level this node produces (1, or 2 and up for refinement).
    pub level: u8,
    /// Level-1 spacing as a fraction of each object's bounds diagonal (at most the scene's).
    pub base_spacing: f32,
    /// Fraction of differing texels between neighbours that triggers refinement.
    pub refine_threshold: f32,
    /// Most samples in all.
    pub sample_budget: u32,
    /// β: neighbours must have normals within this angle (degrees).
    pub normal_tolerance_deg: f32,
    /// Seed.
    pub seed: u64,
}

impl SamplingParams {
    /// The knobs' params of the node that makes `level`.
    pub fn from_quality(q: &avis_pipeline::quality::Quality, level: u8) -> Self {
        SamplingParams {
            level,
            base_spacing: q.base_spacing,
            refine_threshold: q.refine_threshold,
            sample_budget: q.sample_budget,
            normal_tolerance_deg: q.normal_tolerance_deg,
            seed: q.seed,
        }
    }
}

/// The stage: level 1 from the scene alone; level k from level k−1's samples and maps.
pub struct SpatialSampling;

impl Stage for SpatialSampling {
    type Params = SamplingParams;
    type Output = SampleSet;
    const NAME: &'static str = "spatial_sampling";
    // 2: per-object level-1 spacing; refinement compares curved neighbours in world directions.
    // 3: the world-direction comparison reads about 256 directions.
    // 4: level k pairs only level k−1 samples (level 3 sampled at level 2's spacing), the curvature rule at level 2.
    const VERSION: u32 = 4;
    const INPUTS: &'static [Slot] = &[
        Slot::required("scene", ArtifactKind::PosedScene),
        Slot::optional("samples", ArtifactKind::SampleSet),
        Slot::optional("maps", ArtifactKind::VisibilityMaps),
    ];

    fn run_cpu(p: &SamplingParams, inputs: &Inputs<'_>, ctx: &RunContext) -> Result<SampleSet, StageError> {
        if p.level == 0 {
            return Err(StageError::Params { stage: Self::NAME, message: "level 0: levels start at 1".into() });
        }
        crate::quality::check_params(
            Self::NAME,
            &[
                ("base_spacing", p.base_spacing as f64),
                ("refine_threshold", p.refine_threshold as f64),
                ("sample_budget", p.sample_budget as f64),
                ("normal_tolerance_deg", p.normal_tolerance_deg as f64),
            ],
        )?;
        let scene: &PosedScene = inputs.get("scene")?;
        let out = if p.level == 1 {
            level_one(scene, p)
        } else {
            let prev: &SampleSet = inputs.get("samples")?;
            let maps: &VisibilityMaps = inputs.get("maps")?;
            if maps.map_count as usize != prev.samples.len() {
                return Err(StageError::Input {
                    stage: Self::NAME,
                    slot: "maps",
                    message: format!("{} maps for {} samples", maps.map_count, prev.samples.len()),
                });
            }
            refine(scene, prev, maps, p)
        };
        let per_level = out.count_per_level();
        ctx.record("samples", out.samples.len() as f64);
        ctx.record(&format!("samples_level_{}", p.level), per_level.get(p.level as usize).copied().unwrap_or(0) as f64);
        Ok(out)
    }
}
