//! The quality knobs: one table (name, type, range, each preset's value,
//! the bench's sweep, doc) that everything else derives from — the scene
//! file's `[quality]` section and its errors ([`QualityOverrides`]), the
//! presets ([`Quality::preset`]), the stages' parameter checks
//! ([`check_knob`]), `avis bench`'s sweeps ([`Knob::sweep`]) and the knob
//! table of `docs/cli.md` ([`markdown_table`], checked by a test).
//!
//! Adding a knob is one row of the `quality_knobs!` invocation below and
//! the stage that reads it (its params' `from_quality`).
//!
//! Why the presets hold the values they do, knob by knob (errors are
//! relative RMSE over geometry pixels, times the default scene's at
//! 512 × 384; `docs/history/presets.md` has the studies behind them):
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
//!   error on the four glossy scenes). `high` takes 2 + 2, `ultra` 3 + 1
//!   (the GPU twin's deepest grid).
//! - **Quadrature.** The wide lobes are integrated over an occluded cell
//!   at its midpoint in `draft` and `default` (`cell_quadrature` 1):
//!   against 2 × 2 nodes the default scene reads 2.55 % against 2.41 % at
//!   160 × 120, glossy_city 2.89 against 2.76 %, glossy_park and
//!   glossy_studio the same, for 59 % fewer nodes and 18 % less shading.
//!   `high` and `ultra` keep 3 × 3, and integrate lobes up to λ = 64 by
//!   it (`lambda_split`): at 16 the edge lookup over-occluded them, a
//!   −1.1 % bias on glossy_city and the default scene, at 64 +0.1 %, and
//!   no scene of ten read worse (docs/shading.md).
//! - **Pixels.** Every preset traces silhouettes and object borders again
//!   at (aa + 2)²; `high` and `ultra` also every pixel whose normals
//!   spread past 5° (`refine_spread_deg`), which would cost `default`
//!   1.7–1.9 × its warm time. `default` instead refines a spread pixel
//!   whose sub-samples' prefiltered highlights differ by half the sky's
//!   mean luminance (`highlight_contrast` 0.5), shades one within 20°
//!   whose highlights differ by at most an eighth at one point
//!   (`share_contrast` 0.125: nearly all of Suzanne's spread pixels, the
//!   costliest to shade), and shades a one-point pixel at its aa²
//!   sub-samples where its cells hold a shadow boundary under a light of
//!   100 × the sky's mean radiance (`bright_pixels`, glossy_studio's
//!   softboxes). aa is 1 / 2 / 4 / 4: aa = 1 doubles `default`'s error on
//!   the default scene (edges), and aa 4 with the 32 × 24 table and the
//!   2 % refinement took `high` under 2 % on glossy_studio (2.29 → 1.85 %).
//! - **Sharp-lookup budget.** A point's sharp terms each under ε/N of its
//!   unshadowed radiance skip the cell-edge search, an error of at most
//!   ε/2 of that radiance (`lookup_tolerance`): 1e-2 in `draft` and
//!   `default` (a fifth of the default scene's lookups skipped, every
//!   preset's error on every fixture scene unchanged to three digits),
//!   1e-3 in `high`, 1e-4 in `ultra`.

use serde::{Deserialize, Serialize};

/// The presets, cheapest first: the order of every per-preset column.
pub const QUALITY_PRESETS: &[&str] = &["draft", "default", "high", "ultra"];

/// The values `[render] aa` accepts (aa × aa primary rays per pixel).
pub const AA_RANGE: std::ops::RangeInclusive<u32> = 1..=16;

/// `avis bench`'s sweep of `[render] aa` around `default`.
pub const AA_SWEEP: &[&str] = &["1", "3"];

/// aa × aa primary rays per pixel of each preset (a `[render]` key, not a
/// `[quality]` one: the scene's `aa` overrides it).
pub const PRESET_AA: [u32; 4] = [1, 2, 4, 4];

/// The values a knob accepts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum KnobRange {
    /// lo ≤ v ≤ hi.
    Closed(f64, f64),
    /// lo < v ≤ hi (a spacing or a threshold that must be positive).
    LeftOpen(f64, f64),
    /// Any value of the type.
    Any,
}

impl KnobRange {
    /// Whether `v` lies in the range (NaN never does).
    pub fn contains(self, v: f64) -> bool {
        match self {
            KnobRange::Closed(lo, hi) => v.is_finite() && lo <= v && v <= hi,
            KnobRange::LeftOpen(lo, hi) => v.is_finite() && lo < v && v <= hi,
            KnobRange::Any => true,
        }
    }
}

impl std::fmt::Display for KnobRange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            KnobRange::Closed(lo, hi) => write!(f, "{lo}..={hi}"),
            KnobRange::LeftOpen(lo, hi) => write!(f, "({lo}, {hi}]"),
            KnobRange::Any => f.write_str("any"),
        }
    }
}

/// How `avis bench` sweeps a knob around `default`.
#[derive(Clone, Copy, Debug)]
pub struct Sweep {
    /// The sweep's name in the bench's tables (the knob's, or a pair's).
    pub name: &'static str,
    /// The values, as the bench writes them (`AxB` for a pair).
    pub values: &'static [&'static str],
    /// The knob set to B of an `AxB` value (the maps' Nθ, the table's θo entries).
    pub with: Option<&'static str>,
}

/// One row of the table.
#[derive(Clone, Copy, Debug)]
pub struct Knob {
    /// The key under `[quality]`.
    pub name: &'static str,
    /// Its type, as the scene file reads it (`u32`, `f32`, `u64`).
    pub kind: &'static str,
    /// The values it accepts.
    pub range: KnobRange,
    /// What 0 (or the range's end) means, said with an out-of-range error.
    pub note: Option<&'static str>,
    /// Each preset's value, in [`QUALITY_PRESETS`]' order.
    pub presets: [f64; 4],
    /// The bench's sweep of it, if any.
    pub sweep: Option<Sweep>,
    /// What it does.
    pub doc: &'static str,
}

impl Knob {
    /// `v` checked against the range: the scene file's message for it
    /// (`shown` is the value as the file wrote it).
    pub fn check(&self, v: f64, shown: &str) -> Result<(), KnobError> {
        if self.range.contains(v) {
            return Ok(());
        }
        Err(KnobError::OutOfRange { knob: None, value: shown.to_string(), range: self.range, note: self.note })
    }
}

/// A knob's value that the table refuses.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum KnobError {
    /// Outside the knob's range (`knob` is named where the message has no
    /// key of its own, as in a stage's params check).
    #[error("{}{value} is out of range {range}{}", knob.map(|k| format!("{k} ")).unwrap_or_default(), note.map(|n| format!(" ({n})")).unwrap_or_default())]
    OutOfRange {
        /// The knob, when the message must name it.
        knob: Option<&'static str>,
        /// The value as written.
        value: String,
        /// The range it misses.
        range: KnobRange,
        /// What 0 or the range's end means.
        note: Option<&'static str>,
    },
    /// The text does not parse as the knob's type.
    #[error("{knob}: `{value}` is not a {kind}")]
    NotOfType {
        /// The knob.
        knob: String,
        /// The text.
        value: String,
        /// The type it must be.
        kind: &'static str,
    },
    /// No knob has this name.
    #[error("`{0}` is not a quality knob")]
    Unknown(String),
}

/// The knob named `name`.
pub fn knob(name: &str) -> Option<&'static Knob> {
    KNOBS.iter().find(|k| k.name == name)
}

/// `v` checked against the range of the knob `name`: what a stage's
/// parameter check calls for each param that is a knob, so the stage and
/// the scene file accept the same values.
///
/// # Panics
/// On a name that is not a knob: a programming error.
pub fn check_knob(name: &str, v: f64) -> Result<(), KnobError> {
    let k = knob(name).unwrap_or_else(|| panic!("`{name}` is not a quality knob"));
    k.check(v, &v.to_string()).map_err(|e| match e {
        KnobError::OutOfRange { value, range, note, .. } => {
            KnobError::OutOfRange { knob: Some(k.name), value, range, note }
        }
        other => other,
    })
}

/// A value a knob holds.
pub trait KnobValue: Copy + std::fmt::Display + std::str::FromStr {
    /// As f64, for the range check.
    fn as_f64(self) -> f64;
    /// From a preset column's f64 (exact for the table's literals).
    fn from_f64(v: f64) -> Self;
}

impl KnobValue for u32 {
    fn as_f64(self) -> f64 {
        self as f64
    }
    fn from_f64(v: f64) -> Self {
        v as u32
    }
}

impl KnobValue for u64 {
    fn as_f64(self) -> f64 {
        self as f64
    }
    fn from_f64(v: f64) -> Self {
        v as u64
    }
}

impl KnobValue for f32 {
    fn as_f64(self) -> f64 {
        self as f64
    }
    fn from_f64(v: f64) -> Self {
        v as f32
    }
}

macro_rules! quality_knobs {
    ($(
        $(#[doc = $doc:literal])+
        $name:ident: $ty:ty = [$draft:expr, $default:expr, $high:expr, $ultra:expr],
            range $range:expr $(, note $note:literal)? $(, sweep $sname:literal [$($sv:literal),*] $(with $with:literal)?)?;
    )*) => {
        /// `[quality]`: optional overrides of the preset's knobs (one per
        /// row of the knob table, checked by its ranges).
        #[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
        #[serde(deny_unknown_fields)]
        pub struct QualityOverrides {
            $($(#[doc = $doc])+ pub $name: Option<$ty>,)*
        }

        /// Every knob, resolved: a preset's values with the scene's overrides.
        #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
        pub struct Quality {
            /// Preset name.
            pub preset: String,
            $($(#[doc = $doc])+ pub $name: $ty,)*
            /// aa × aa primary rays per pixel (`[render] aa`, else [`PRESET_AA`]).
            pub aa: u32,
        }

        /// The table, in the scene file's order.
        pub const KNOBS: &[Knob] = &[$(Knob {
            name: stringify!($name),
            kind: stringify!($ty),
            range: $range,
            note: quality_knobs!(@opt $($note)?),
            presets: [$draft as f64, $default as f64, $high as f64, $ultra as f64],
            sweep: quality_knobs!(@sweep $($sname [$($sv),*] $(with $with)?)?),
            doc: concat!($($doc),+),
        }),*];

        impl Quality {
            /// The knobs of the preset `name` (one of [`QUALITY_PRESETS`]).
            pub fn preset(name: &str) -> Option<Quality> {
                let i = QUALITY_PRESETS.iter().position(|p| *p == name)?;
                Some(Quality {
                    preset: name.to_string(),
                    $($name: <$ty as KnobValue>::from_f64([$draft as f64, $default as f64, $high as f64, $ultra as f64][i]),)*
                    aa: PRESET_AA[i],
                })
            }

            /// Applies every override the scene sets.
            pub fn apply(&mut self, o: &QualityOverrides) {
                $(if let Some(v) = o.$name { self.$name = v; })*
            }
        }

        impl QualityOverrides {
            /// Each set knob against its range: the key (`quality.NAME`)
            /// and the message of the first that is out of it.
            pub fn check(&self) -> Result<(), (String, KnobError)> {
                $(if let Some(v) = self.$name {
                    let k = knob(stringify!($name)).expect("every field is a row");
                    k.check(KnobValue::as_f64(v), &v.to_string())
                        .map_err(|m| (concat!("quality.", stringify!($name)).to_string(), m))?;
                })*
                Ok(())
            }

            /// The knob `name`'s override, if set (None also for a name
            /// that is no knob).
            pub fn get(&self, name: &str) -> Option<f64> {
                match name {
                    $(stringify!($name) => self.$name.map(KnobValue::as_f64),)*
                    _ => None,
                }
            }

            /// Sets the knob `name` from its text (the bench's sweeps).
            pub fn set(&mut self, name: &str, value: &str) -> Result<(), KnobError> {
                match name {
                    $(stringify!($name) => {
                        self.$name = Some(value.parse::<$ty>().map_err(|_| KnobError::NotOfType {
                            knob: name.to_string(),
                            value: value.to_string(),
                            kind: stringify!($ty),
                        })?);
                    })*
                    _ => return Err(KnobError::Unknown(name.to_string())),
                }
                Ok(())
            }
        }
    };
    (@opt) => { None };
    (@opt $v:literal) => { Some($v) };
    (@sweep) => { None };
    (@sweep $sname:literal [$($sv:literal),*]) => { Some(Sweep { name: $sname, values: &[$($sv),*], with: None }) };
    (@sweep $sname:literal [$($sv:literal),*] with $with:literal) => {
        Some(Sweep { name: $sname, values: &[$($sv),*], with: Some($with) })
    };
}

use KnobRange::{Any, Closed, LeftOpen};

quality_knobs! {
    /// L, lighting lobes.
    sg_lobes: u32 = [16, 32, 128, 256], range Closed(1.0, 512.0), sweep "sg_lobes" ["16", "64", "128", "256"];
    /// M, positive BRDF lobes per table entry (every table adds the negative horizon lobe).
    brdf_lobes: u32 = [2, 4, 4, 4], range Closed(1.0, 4.0), sweep "brdf_lobes" ["1", "2", "3"];
    /// Entries of the BRDF table in α (log-spaced over [1e-3, 1]); a point between entries gets their blend.
    brdf_alpha_entries: u32 = [16, 16, 32, 32], range Closed(2.0, 128.0), sweep "brdf_table" ["8x6", "32x24"] with "brdf_theta_entries";
    /// Entries of the BRDF table in θo (uniform over [0, 87°]).
    brdf_theta_entries: u32 = [12, 12, 24, 24], range Closed(2.0, 128.0);
    /// Nφ, visibility map columns.
    map_phi: u32 = [16, 64, 128, 128], range Closed(4.0, 512.0), sweep "map" ["16x4", "128x32"] with "map_theta";
    /// Nθ, visibility map rows.
    map_theta: u32 = [4, 16, 32, 32], range Closed(2.0, 256.0);
    /// Level-1 spacing, relative to each object's bounds diagonal (at most the scene's).
    base_spacing: f32 = [0.08, 0.02, 0.01, 0.01], range LeftOpen(0.0, 1.0), sweep "base_spacing" ["0.08", "0.01"];
    /// Level-2 refinement threshold (fraction of differing texels).
    refine_threshold: f32 = [0.1, 0.03, 0.02, 0.02], range LeftOpen(0.0, 1.0), sweep "refine_threshold" ["0.05", "0.02"];
    /// Deepest refinement level.
    max_level: u32 = [2, 3, 3, 4], range Closed(1.0, 8.0);
    /// Most samples in all.
    sample_budget: u32 = [20_000, 100_000, 400_000, 1_600_000], range Closed(1.0, 10_000_000.0);
    /// β in degrees: the largest normal difference interpolation accepts.
    normal_tolerance_deg: f32 = [25.0, 25.0, 25.0, 25.0], range LeftOpen(0.0, 60.0);
    /// Cell subdivision depth.
    cell_depth: u32 = [0, 0, 2, 3], range Closed(0.0, 8.0), sweep "cell_depth" ["1", "2"];
    /// τ of the cells' splits past `cell_depth` where the lighting's bound over a cut cell reaches τ of the sky's mean irradiance (0: none).
    lighting_split: f32 = [0.0, 0.3, 0.3, 0.3], range Closed(0.0, 1000.0), note "0: no lighting splits";
    /// Most splits past `cell_depth` where the lighting is bright (cell_depth + this ≤ 8).
    lighting_depth: u32 = [0, 3, 2, 1], range Closed(0.0, 8.0), sweep "lighting_depth" ["0", "1", "2"];
    /// A spread pixel is traced again at (aa + 2)² where its sub-samples' prefiltered highlights differ by more than this times the sky's mean luminance (0: off).
    highlight_contrast: f32 = [0.0, 0.5, 0.25, 0.25], range Closed(0.0, 1000.0), note "0: no pixels refined by their highlight", sweep "highlight_contrast" ["0", "0.25", "1"];
    /// A pixel whose normals spread past the material's tolerance but within 20° shares one shading point where its sub-samples' prefiltered highlights differ by at most this times the sky's mean luminance (0: off).
    share_contrast: f32 = [0.0, 0.125, 0.0, 0.0], range Closed(0.0, 1000.0), note "0: no spread pixel shaded once by its highlight", sweep "share_contrast" ["0", "0.25"];
    /// κ: a one-point pixel is shaded at its aa² sub-samples where a cut cell of its point lies under a light of κ times the sky's mean radiance (0: off).
    bright_pixels: f32 = [0.0, 100.0, 100.0, 100.0], range Closed(0.0, 1_000_000.0), note "0: no pixels shaded again under bright lights", sweep "bright_pixels" ["0", "20"];
    /// λₛ: lobes sharper than this are shadowed by the cell under their axis, wider ones by quadrature.
    lambda_split: f32 = [16.0, 16.0, 64.0, 64.0], range LeftOpen(0.0, 100_000.0), sweep "lambda_split" ["4", "64"];
    /// Gauss–Legendre nodes per axis of an occluded base cell (one fewer per split, at least 1).
    cell_quadrature: u32 = [1, 1, 3, 3], range Closed(1.0, 8.0), sweep "cell_quadrature" ["2", "3"];
    /// Normal spread (degrees) within a pixel past which it is traced again at (aa + 2)²; silhouettes and object borders always are.
    refine_spread_deg: f32 = [180.0, 180.0, 5.0, 5.0], range LeftOpen(0.0, 180.0), sweep "refine_spread_deg" ["5", "20"];
    /// ε: a point's sharp terms each under ε / N of its unshadowed radiance skip the cell-edge search (error at most ε / 2 of it; 0 looks every term up).
    lookup_tolerance: f32 = [1e-2, 1e-2, 1e-3, 1e-4], range Closed(0.0, 1.0), sweep "lookup_tolerance" ["0", "0.1"];
    /// Seed of every random choice.
    seed: u64 = [1, 1, 1, 1], range Any;
}

/// The knob table as Markdown (`docs/cli.md`'s "Quality knobs", which a
/// test keeps equal to this).
pub fn markdown_table() -> String {
    let mut s = String::from("| knob | type | range | draft | default | high | ultra | bench sweep | what it does |\n");
    s += "|---|---|---|---|---|---|---|---|---|\n";
    let aa: Vec<String> = PRESET_AA.iter().map(|v| v.to_string()).collect();
    s += &format!(
        "| `[render] aa` | u32 | {}..={} | {} | aa × aa primary rays per pixel |\n",
        AA_RANGE.start(),
        AA_RANGE.end(),
        [aa.join(" | "), AA_SWEEP.join(", ")].join(" | ")
    );
    for k in KNOBS {
        let presets: Vec<String> = k.presets.iter().map(|v| v.to_string()).collect();
        let sweep = k.sweep.map_or(String::new(), |w| match w.with {
            Some(other) => format!("{} with `{other}`", w.values.join(", ")),
            None => w.values.join(", "),
        });
        let range = match k.note {
            Some(note) => format!("{} ({note})", k.range),
            None => k.range.to_string(),
        };
        s += &format!(
            "| `{}` | {} | {range} | {} | {sweep} | {} |\n",
            k.name,
            k.kind,
            presets.join(" | "),
            k.doc.trim()
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every preset value lies in its knob's range, and the table's order
    /// is the scene file's.
    #[test]
    fn presets_lie_in_their_ranges() {
        for k in KNOBS {
            for (p, v) in QUALITY_PRESETS.iter().zip(k.presets) {
                assert!(k.range.contains(v), "{p}'s {} = {v} is outside {}", k.name, k.range);
            }
        }
        for p in QUALITY_PRESETS {
            let q = Quality::preset(p).unwrap();
            assert_eq!(q.preset, *p);
        }
        assert!(Quality::preset("extreme").is_none());
    }

    /// Ranges: open ends, closed ends, NaN.
    #[test]
    fn ranges_check_their_ends() {
        assert!(LeftOpen(0.0, 1.0).contains(1.0) && !LeftOpen(0.0, 1.0).contains(0.0));
        assert!(Closed(0.0, 1.0).contains(0.0) && !Closed(0.0, 1.0).contains(f64::NAN));
        let e = check_knob("lighting_split", -1.0).unwrap_err();
        assert_eq!(e.to_string(), "lighting_split -1 is out of range 0..=1000 (0: no lighting splits)");
        assert!(matches!(e, KnobError::OutOfRange { knob: Some("lighting_split"), range: Closed(0.0, 1000.0), .. }));
        let mut o = QualityOverrides { sg_lobes: Some(999), ..Default::default() };
        let (key, e) = o.check().unwrap_err();
        assert_eq!((key.as_str(), e.to_string().as_str()), ("quality.sg_lobes", "999 is out of range 1..=512"));
        o.set("sg_lobes", "64").unwrap();
        assert_eq!((o.sg_lobes, o.get("sg_lobes"), o.get("map_phi")), (Some(64), Some(64.0), None));
        assert!(matches!(o.set("sg_lobes", "x"), Err(KnobError::NotOfType { kind: "u32", .. })));
        assert_eq!(o.set("no_such", "1"), Err(KnobError::Unknown("no_such".into())));
    }
}
