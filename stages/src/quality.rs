//! Quality presets (ARCHITECTURE §7): each a set of the pipeline's knobs, with the
//! scene's `[quality]` keys and `[render] aa` overriding them.
//!
//! The values come from the accuracy-vs-time study (`avis bench`; the
//! study in docs/accuracy.md tabulates each knob's cost and gain). The
//! reasons, knob by knob (errors are relative RMSE over geometry pixels,
//! times the default scene's at 512 × 384; `docs/history/presets.md` has
//! each session's study with its figures):
//!
//! - **Sampling and maps.** A level-1 spacing of 0.02 of the bounds
//!   diagonal and 64 × 16 maps were the cheapest steps down in error on
//!   the default scene; `high` and `ultra` halve the spacing and take
//!   128 × 32 maps, which glossy_studio needs (its floor's error is the
//!   SSDF's visibility: 2.94 → 1.83 % with the finer maps). `default`
//!   refines where 3 % of two maps' texels differ, `high` and `ultra` 2 %.
//! - **Lobes.** `default`'s L = 32: 64 cost a quarter more shading for
//!   0.2 % on the default scene and glossy_city and nothing on
//!   glossy_studio. M = 4 everywhere but `draft`: 3 or 2 took
//!   glossy_studio 6.61 → 6.94 / 8.07 %.
//! - **BRDF table.** 16 × 12 entries; `high` and `ultra` 32 × 24, since
//!   the blend between entries was glossy_studio's BRDF error (the BRDF
//!   switch alone 1.17 → 0.90 %).
//! - **Cells.** `default` has no ordinary split but up to three lighting
//!   levels: a cut cell is split where the SG lighting over it can carry
//!   τ = 0.3 of the sky's mean irradiance (`lighting_split`), so a bright
//!   sky's cells are split and the rest stay whole (40 % fewer cells than
//!   one ordinary split and two lighting levels, for 0.02–0.09 % more
//!   error on the four glossy scenes).
//!   `high` takes 2 + 2, `ultra` 3 + 1 (the GPU twin's deepest grid).
//! - **Quadrature.** The wide lobes are integrated over an occluded cell
//!   at its midpoint in `draft` and `default` (`cell_quadrature` 1):
//!   against 2 × 2 nodes the default scene reads 2.55 %
//!   against 2.41 % at 160 × 120, glossy_city 2.89 against 2.76 %,
//!   glossy_park and glossy_studio the same, for 59 % fewer nodes and
//!   18 % less shading. `high` and `ultra`
//!   keep 3 × 3. Each rule's bound is [`crate::shading::cells::cell_quadrature_max_error`].
//! - **Pixels.** Every preset traces silhouettes and object borders again
//!   at (aa + 2)²; `high` and `ultra` also every pixel whose normals spread
//!   past 5° (`refine_spread_deg`), which would cost `default` 1.7–1.9 ×
//!   its warm time. `default` instead refines a spread pixel whose
//!   sub-samples' prefiltered highlights differ by half the sky's mean
//!   luminance (`highlight_contrast` 0.5), shades one within 20° whose
//!   highlights differ by at most an eighth at one point
//!   (`share_contrast` 0.125: nearly all of Suzanne's spread pixels, the
//!   costliest to shade), and shades a one-point pixel at its aa²
//!   sub-samples where its cells hold a shadow boundary under a light of
//!   100 × the sky's mean radiance (`bright_pixels`, glossy_studio's
//!   softboxes). aa is 1 / 2 / 4 / 4: aa = 1 doubles `default`'s error on
//!   the default scene (edges), and aa 4 with the 32 × 24 table and the
//!   2 % refinement took `high` under 2 % on glossy_studio (2.29 → 1.85 %).
//! - **Sharp-lookup budget.** A point's sharp terms each under ε/N of its
//!   unshadowed radiance skip the cell-edge search, an error of at most ε/2
//!   of that radiance (`lookup_tolerance`): 1e-2 in `draft` and `default`
//!   (a fifth of the default scene's lookups skipped, every preset's error
//!   on every fixture scene unchanged to three digits), 1e-3 in `high`,
//!   1e-4 in `ultra`.

use avis_pipeline::scene::{QualityOverrides, Scene};
use serde::{Deserialize, Serialize};

/// Every knob, resolved.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quality {
    /// Preset name.
    pub preset: String,
    /// L, lighting lobes.
    pub sg_lobes: u32,
    /// M, positive BRDF lobes per table entry (every table adds the negative
    /// horizon lobe, see [`crate::svbrdf_sg_fit::BrdfFitParams::horizon_lobe`]).
    pub brdf_lobes: u32,
    /// Entries of the BRDF table in α and in θo
    /// ([`crate::svbrdf_sg_fit::BrdfFitParams::n_alpha`], `n_theta`): a
    /// point between entries gets their blend, which errs more than the
    /// entries do (`avis fit-brdf --grid`).
    pub brdf_alpha_entries: u32,
    /// See [`Quality::brdf_alpha_entries`].
    pub brdf_theta_entries: u32,
    /// Nφ.
    pub map_phi: u32,
    /// Nθ.
    pub map_theta: u32,
    /// Level-1 spacing relative to each object's bounds diagonal (at most the scene's).
    pub base_spacing: f32,
    /// Level-2 threshold (fraction of differing texels).
    pub refine_threshold: f32,
    /// Deepest level.
    pub max_level: u32,
    /// Most samples.
    pub sample_budget: u32,
    /// β in degrees.
    pub normal_tolerance_deg: f32,
    /// Cell subdivision depth.
    pub cell_depth: u32,
    /// τ of the cells' splits past `cell_depth` where the lighting is bright
    /// (see [`crate::interpolation::importance`]; 0: none).
    pub lighting_split: f32,
    /// Most splits past `cell_depth` where the lighting is bright.
    pub lighting_depth: u32,
    /// A spread pixel is refined where its sub-samples' prefiltered
    /// highlights differ by more than this times the sky's mean luminance
    /// (see [`crate::interpolation::highlight`]; 0: off).
    pub highlight_contrast: f32,
    /// A pixel whose normals spread past the material's tolerance but within
    /// 20° shares one shading point where its sub-samples' prefiltered
    /// highlights differ by at most this times the sky's mean luminance
    /// (see [`crate::interpolation::points::Sampling::share_contrast`]; 0: off).
    pub share_contrast: f32,
    /// κ: a pixel shaded at one point is shaded at its aa² sub-samples where
    /// a cut cell of its point lies under a light of κ times the sky's mean
    /// radiance (see [`crate::interpolation::bright_pixels`]; 0: off).
    pub bright_pixels: f32,
    /// λₛ of the shading (see [`crate::shading::ShadingParams::lambda_split`]).
    pub lambda_split: f32,
    /// Gauss–Legendre nodes per axis of an occluded base cell (one fewer per split).
    pub cell_quadrature: u32,
    /// ε of the shading's sharp-lookup budget (see
    /// [`crate::shading::ShadingParams::lookup_tolerance`]).
    pub lookup_tolerance: f32,
    /// Seed.
    pub seed: u64,
    /// aa × aa primary rays per pixel.
    pub aa: u32,
    /// Normal spread (degrees) within a pixel past which it is traced again
    /// at (aa + 2)² sub-samples; silhouettes and object borders always are
    /// (see [`crate::interpolation::points::Sampling`]).
    pub refine_spread_deg: f32,
}

/// The preset's knobs.
pub fn preset(name: &str) -> Option<Quality> {
    // What every preset shares; each preset below names what it changes.
    let base = Quality {
        preset: name.to_string(),
        sg_lobes: 32,
        brdf_lobes: 4,
        brdf_alpha_entries: 16,
        brdf_theta_entries: 12,
        map_phi: 64,
        map_theta: 16,
        base_spacing: 0.02,
        refine_threshold: 0.1,
        max_level: 3,
        sample_budget: 100_000,
        normal_tolerance_deg: 25.0,
        cell_depth: 1,
        lighting_split: 0.0,
        lighting_depth: 0,
        highlight_contrast: 0.0,
        share_contrast: 0.0,
        bright_pixels: 0.0,
        lambda_split: 16.0,
        cell_quadrature: 1,
        lookup_tolerance: 1e-2,
        seed: 1,
        aa: 2,
        refine_spread_deg: 180.0,
    };
    Some(match name {
        "draft" => Quality {
            sg_lobes: 16,
            brdf_lobes: 2,
            map_phi: 16,
            map_theta: 4,
            base_spacing: 0.08,
            max_level: 2,
            sample_budget: 20_000,
            cell_depth: 0,
            aa: 1,
            ..base
        },
        "default" => Quality {
            cell_depth: 0,
            lighting_split: 0.3,
            lighting_depth: 3,
            refine_threshold: 0.03,
            highlight_contrast: 0.5,
            share_contrast: 0.125,
            bright_pixels: 100.0,
            ..base
        },
        "high" => Quality {
            sg_lobes: 128,
            brdf_alpha_entries: 32,
            brdf_theta_entries: 24,
            map_phi: 128,
            map_theta: 32,
            base_spacing: 0.01,
            sample_budget: 400_000,
            cell_depth: 2,
            lighting_split: 0.3,
            lighting_depth: 2,
            refine_threshold: 0.02,
            highlight_contrast: 0.25,
            bright_pixels: 100.0,
            cell_quadrature: 3,
            // With 3² nodes per base cell, fewer per split, the quadrature
            // integrates lobes up to λ = 64 where the edge lookup over-
            // occludes them: at 16, high read a −1.1 % bias against the
            // exact lighting with the SSDF's visibility (glossy_city, the
            // default scene), at 64 +0.1 %, and no scene of ten (fixtures,
            // corpus variants, generated) read worse (docs/shading.md).
            lambda_split: 64.0,
            lookup_tolerance: 1e-3,
            aa: 4,
            refine_spread_deg: 5.0,
            ..base
        },
        "ultra" => Quality {
            sg_lobes: 256,
            brdf_alpha_entries: 32,
            brdf_theta_entries: 24,
            map_phi: 128,
            map_theta: 32,
            base_spacing: 0.01,
            max_level: 4,
            sample_budget: 1_600_000,
            cell_depth: 3,
            lighting_split: 0.3,
            lighting_depth: 1,
            refine_threshold: 0.02,
            highlight_contrast: 0.25,
            bright_pixels: 100.0,
            cell_quadrature: 3,
            // As `high`'s.
            lambda_split: 64.0,
            lookup_tolerance: 1e-4,
            aa: 4,
            refine_spread_deg: 5.0,
            ..base
        },
        _ => return None,
    })
}

/// The knobs for `scene` under `preset_name` (the scene's own preset when None).
pub fn resolve(scene: &Scene, preset_name: Option<&str>) -> Option<Quality> {
    let mut q = preset(preset_name.unwrap_or(&scene.render.quality))?;
    let o: &QualityOverrides = &scene.quality;
    macro_rules! over {
        ($($k:ident),*) => { $( if let Some(v) = o.$k { q.$k = v; } )* };
    }
    over!(
        sg_lobes,
        brdf_lobes,
        brdf_alpha_entries,
        brdf_theta_entries,
        map_phi,
        map_theta,
        base_spacing,
        refine_threshold,
        max_level,
        sample_budget,
        normal_tolerance_deg,
        cell_depth,
        lighting_split,
        lighting_depth,
        highlight_contrast,
        share_contrast,
        bright_pixels,
        lambda_split,
        cell_quadrature,
        lookup_tolerance,
        seed,
        refine_spread_deg
    );
    if let Some(aa) = scene.render.aa {
        q.aa = aa;
    }
    Some(q)
}
