//! Quality presets (DESIGN §7): each a set of the pipeline's knobs, with the
//! scene's `[quality]` keys and `[render] aa` overriding them.
//!
//! The values come from the accuracy-vs-time study (`avis bench`, README
//! "Accuracy vs time"): on the default scene, halving the level-1 spacing
//! (0.04 → 0.02 of the bounds diagonal) and 64 × 16 maps were the cheapest
//! steps down in error (5.7 % → 4.4 % over geometry pixels at 160 × 120,
//! for 1.7 s more), so `default` takes both; `high` halves the spacing
//! again and adds a cell split and aa 3; more lobes (L) or BRDF lobes (M)
//! past 64 and 4 bought almost nothing there. After the sampling fixes of
//! the same day the default scene reads 8.2 / 2.8 / 2.8 / 2.6 % across the
//! presets; a `high` with L = 256, spacing 0.02 and one cell split was better
//! there (2.6 %) but worse on `glossy_studio` (9.4 % against 7.6 %), whose
//! Suzanne needs the finer spacing, so `high` kept it. Every preset refines
//! silhouettes and object borders at (aa + 2)²; `high` and `ultra` also
//! every pixel whose normals spread past 5° (`refine_spread_deg`): at
//! 96 × 72 that took glossy_studio's `high` from 5.06 % to 4.67 %, where
//! in `default` it would cost the default scene 1.7–1.9 × in warm time.
//! The cell quadrature's nodes per axis of a base cell (`cell_quadrature`)
//! moved little error in the study (default scene 2.28 / 2.29 / 2.30 %
//! with 3, 2 and 1 at 160 × 120; glossy_studio unchanged to four digits),
//! so `draft` and `default` took 2, a third of the nodes and 0.9 s of the
//! default scene's shading at 512 × 384; `high` and `ultra` keep 3. Since
//! 2026-12-24 (the twenty-fifth session) `draft` and `default` take the
//! midpoint (1, bounded by `cell_quadrature_max_error` like the others):
//! measured on the twenty-fourth session's tree it read 2.55 % against
//! 2.41 % with 2 on the default scene at 160 × 120 (glossy_city 2.46 /
//! 2.29 %, glossy_park 2.11 / 2.09 %, glossy_studio 3.74 % both, 96 × 72)
//! for 59 % fewer nodes (5.23 → 2.17 M) and a seventh less shading at
//! 512 × 384 (warm 1.28 → 1.15 s by turns).
//! The sharp-lookup budget (`lookup_tolerance` ε: a point's sharp terms
//! each under ε/N of its unshadowed radiance skip the cell-edge search, an
//! error of at most ε/2 of that radiance) is 1e-2 in `draft` and `default`
//! (2.2 M of the default scene's 11.3 M lookups skipped, the image 9e-5
//! from ε = 0, every preset's error on every fixture scene unchanged to
//! three digits), 1e-3 in `high` and 1e-4 in `ultra`.
//! `default`'s L is 32 (it was 64) since 2026-12-17, the seventeenth
//! session: against 64 it cost 0.2 % on the default
//! scene (2.19 → 2.39 % at 160 × 120) and glossy_city (2.46 → 2.66 % at
//! 96 × 72), 0.04 % on glossy_park (3.42 → 3.46 %) and nothing on
//! glossy_studio (6.61 %), for a quarter less shading at 512 × 384 (means
//! of four interleaved renders: 1.72 → 1.26 s) and a smaller lighting fit
//! (1.00 → 0.76 s). M = 3 or 2 instead of 4 saved nearly as much on the default
//! scene (2.21 / 2.24 %) but took glossy_studio to 6.94 / 8.07 %.
//! Since 2026-12-18 (the nineteenth session) `default`, `high` and `ultra`
//! split a cut cell past `cell_depth` where the SG lighting over it can
//! carry τ = 0.3 of the sky's mean irradiance (`lighting_split`, up to
//! `lighting_depth` more times; ultra's depth 3 + 1 is the GPU twin's
//! deepest grid), and refine the sampling where 5 % of the maps' texels
//! differ (`refine_threshold` 0.05, it was 0.1). At 96 × 72 against the
//! 16 384-spp reference that took glossy_studio's `default` from 6.61 % to
//! 4.89 % (cell depth 1 and two lighting levels; the lighting splits alone
//! 5.80 %, 340 k → 390 k cells, and τ = 1 or 10 the same) and `high` from
//! 3.98 % to 3.77 %. `default` then dropped its ordinary split for a third
//! lighting level (cell depth 0 + 3): a 30° base cell is large enough for
//! city.hdr's bright sky to reach τ, so the lighting splits what it must
//! and leaves the rest whole. Against depth 1 + 2 that reads 2.42 / 2.68 /
//! 3.33 / 4.92 % on the default scene (160 × 120), glossy_city, glossy_park
//! and glossy_studio (96 × 72) where 1 + 2 read 2.40 / 2.59 / 3.25 / 4.89 %,
//! for 40 % fewer cells on the default scene and a warm frame 0.2–0.3 s
//! shorter at 512 × 384 (three interleaved renders each): 1.43 s against
//! 1.68 s at the machine's usual speed, 2.14 s against 2.46 s in its
//! slowest window of that day (README "Speed"). The finer sampling costs
//! the default scene 0.37 s cold (13 691 → 17 514 samples at 160 × 120) and
//! nothing warm, and moves its error by under 0.01 %.
//! Since the twentieth session (2026-12-18) `default`, `high` and `ultra`
//! refine a spread pixel where its sub-samples' prefiltered highlights
//! differ by a quarter of the sky's mean luminance (`highlight_contrast`),
//! shade a one-point pixel at its aa² sub-samples where its point has a
//! shadow boundary under a light of 100 × the sky's mean radiance
//! (`bright_pixels`), and refine the sampling at 3 % of differing texels.
//! On glossy_studio at 96 × 72 (16 384-spp reference) that took `default`
//! 4.92 → 3.64 % (the sampling alone to 0.03: 4.65 %; the highlight rule
//! with it 3.97 %) and `high` 3.77 → 3.00 %; the default scene's city.hdr
//! has no light that bright, so `bright_pixels` changes nothing there, and
//! the highlight rule adds 548 refined pixels (6.5 k points) at 512 × 384.
//! `high` then took `ultra`'s 128 × 32 maps: 3.00 → 2.29 % on glossy_studio
//! (its floor, whose error is the SSDF's visibility, 2.94 → 1.83 %), for
//! about twice its cold time; aa 4 on top read 2.20 %, L = 256 2.27 %,
//! `ultra` 2.08 %.
//! In the twenty-first session the reference's switches at `high`'s
//! settings (1 024 spp, each against the exact render of the same seed, so
//! that the noise mostly cancels; at 256 spp too, to separate what is left
//! of it) put glossy_studio's error in the BRDF table (1.17 % at both spp:
//! Suzanne's 2.06 %, all of it bias), the SSDF (1.56 %) and the lighting
//! fit (1.25 % at 1 024 spp, 2.32 % at 256: 0.54 % of bias, the rest the
//! difference's noise; 256 lobes, a 256-wide working map or 640
//! iterations each moved it under 0.1 %). The table's error is its blend
//! between entries (0.11 worst midway on 16 × 12, 0.095 on 32 × 24), so
//! `high` and `ultra` take a 32 × 24 table (`brdf_alpha_entries`,
//! `brdf_theta_entries`; the BRDF switch 1.17 → 0.90 %, shipped like the
//! others, `super::svbrdf_sg_fit::embedded`), the sampling refined at 2 %
//! of differing texels and `high` aa 4: glossy_studio's `high` 2.29 →
//! 1.85 % (the table alone 2.15 %, with aa 4 2.06 %), `ultra` 2.08 →
//! 1.68 %, for 22 → 36 s of `high`'s cold render at 96 × 72 (release
//! build without LTO).
//! In the twenty-second session `default` took the share rule
//! (`share_contrast` 0.125, half the highlight rule's contrast): a pixel
//! whose normals spread past the material's tolerance but within 20° and
//! whose highlights differ by at most an eighth of the sky's mean luminance
//! is shaded at one point, not at its aa² sub-samples. On the default
//! scene at 512 × 384 that is 2 574 of 3 518 such pixels (149 893 →
//! 142 171 points, nearly all Suzanne's, the costliest to shade) and a warm
//! frame of 1.67 → 1.45 s (means of four interleaved renders, LTO build),
//! for 2.34 → 2.37 % at 160 × 120; glossy_studio 3.64 → 3.65 %, glossy_city
//! and glossy_park unchanged. Sharing every spread pixel the contrast
//! allows, creases included, read 2.67 % on the default scene (the box's
//! edges); within 20° at 0.25 (the highlight rule's own contrast: every
//! spread pixel it does not refine) 2.41 %, glossy_studio 3.69 %. `high`
//! and `ultra` refine every pixel past 5°, so the rule would not change them.
//! In the twenty-third session `default`'s highlight rule took a contrast
//! of half the sky's mean luminance (`highlight_contrast` 0.25 → 0.5): on
//! the default scene at 512 × 384 it refines 314 pixels fewer (142 171 →
//! 138 403 points, 3.11 → 2.65 M lobe pairs, all on Suzanne) and, with two
//! cheaper per-point tests of the same bits, a warm frame of 1.35 → 1.24 s
//! (means of six interleaved renders, LTO build, README "Speed"), for
//! 2.37 → 2.41 % at 160 × 120 (2.39 → 2.54 % at 96 × 72) and glossy_studio
//! 3.67 → 3.74 % (0.35: 2.40 and 3.68 %, with 8 % fewer lobe pairs where
//! 0.5 has 15 %); glossy_city and glossy_park are unchanged (their glints
//! are refined by the glint rule).
//! Shading such pixels with their centre's visibility alone (a ratio
//! estimator: the sub-samples unshadowed, scaled by the centre's shadowed
//! over unshadowed radiance) saved less (their lobe pairs are what costs,
//! with or without cells) and read 4.11 % on glossy_studio.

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
