//! `avis bench --corpus N`: the presets over N generated scenes, each
//! benched as one scene is (its own reference, every preset, optionally
//! Mitsuba), summarised per preset by the median and the worst over the
//! scenes: what a preset can be trusted to do on a scene nobody tuned for.

use crate::bench::BenchReport;
use avis_pipeline::metrics::ErrorMetrics;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::Path;

/// One scene of the corpus: its seed and its bench report (presets only).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CorpusScene {
    /// The `avis gen-scene` seed.
    pub seed: u64,
    /// Its bench.
    pub report: BenchReport,
}

/// The whole study, scene by scene.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct CorpusReport {
    /// The scenes benched so far, in seed order.
    pub scenes: Vec<CorpusScene>,
    /// `[render] aa` of every scene.
    pub aa: u32,
}

/// One preset over the corpus.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PresetSpread {
    /// The preset.
    pub preset: String,
    /// Scenes with a figure for it.
    pub scenes: usize,
    /// Median and worst geometry-pixel rel. RMSE (§8).
    pub geometry: (f64, f64),
    /// Median and worst all-pixel rel. RMSE.
    pub all: (f64, f64),
    /// The largest |bias| over the scenes' geometry pixels.
    pub worst_bias: f64,
    /// The largest fraction of a scene's geometry pixels that are outliers
    /// (under ½ or over 2 × the reference).
    pub worst_outliers: f64,
    /// Median and worst cold wall time (s, all nodes, in process).
    pub seconds: (f64, f64),
    /// Median and worst peak resident memory (MiB).
    pub peak_mib: (f64, f64),
    /// Median Mitsuba time / avis time at equal error, over the scenes
    /// where Mitsuba reached it (None without `--against-mitsuba`).
    pub mitsuba_ratio: Option<f64>,
}

/// The median of `v` (the mean of the two middle values for an even count);
/// None when empty.
pub fn median(v: &[f64]) -> Option<f64> {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(s[n / 2]),
        _ => Some(0.5 * (s[n / 2 - 1] + s[n / 2])),
    }
}

/// (median, worst) of `v`: the worst is the largest.
fn spread(v: &[f64]) -> (f64, f64) {
    (median(v).unwrap_or(f64::NAN), v.iter().copied().fold(f64::NAN, f64::max))
}

/// Each preset's spread over the scenes of `r`.
pub fn summarise(r: &CorpusReport) -> Vec<PresetSpread> {
    avis_pipeline::scene::QUALITY_PRESETS
        .iter()
        .filter_map(|&preset| {
            let rows: Vec<_> = r
                .scenes
                .iter()
                .filter_map(|s| s.report.rows.iter().find(|row| row.sweep == "preset" && row.value == preset))
                .collect();
            if rows.is_empty() {
                return None;
            }
            let of = |f: &dyn Fn(&super::bench::BenchRow) -> f64| rows.iter().map(|r| f(r)).collect::<Vec<_>>();
            let outlier_fraction = |m: &ErrorMetrics| m.outliers.unwrap_or(0) as f64 / m.pixels.max(1) as f64;
            let ratios: Vec<f64> = r
                .scenes
                .iter()
                .filter_map(|s| s.report.mitsuba.as_ref()?.presets.iter().find(|p| p.preset == preset)?.ratio)
                .collect();
            Some(PresetSpread {
                preset: preset.to_string(),
                scenes: rows.len(),
                geometry: spread(&of(&|r| r.geometry.rel_rmse)),
                all: spread(&of(&|r| r.all.rel_rmse)),
                worst_bias: of(&|r| r.geometry.bias.unwrap_or(0.0).abs()).into_iter().fold(0.0, f64::max),
                worst_outliers: of(&|r| outlier_fraction(&r.geometry)).into_iter().fold(0.0, f64::max),
                seconds: spread(&of(&|r| r.total_s)),
                peak_mib: spread(&of(&|r| r.peak_rss_mib)),
                mitsuba_ratio: median(&ratios),
            })
        })
        .collect()
}

/// The summary table and one row per scene and preset, in Markdown.
pub fn markdown(r: &CorpusReport) -> String {
    let Some(first) = r.scenes.first() else {
        return "No scene benched yet.\n".into();
    };
    let mut s = format!(
        "{} corpus scenes (`avis gen-scene` seeds {}) at {}×{}, aa {}; references {} spp; rel. RMSE as ARCHITECTURE §8.\n\n",
        r.scenes.len(),
        seed_list(r),
        first.report.width,
        first.report.height,
        r.aa,
        first.report.reference_spp,
    );
    s.push_str("| preset | geometry rel. RMSE median / worst | all pixels median / worst | worst \\|bias\\| | worst outliers | cold s median / worst | peak MiB median / worst | Mitsuba ÷ avis (median) |\n");
    s.push_str("|---|---|---|---|---|---|---|---|\n");
    for p in summarise(r) {
        let _ = writeln!(
            s,
            "| {} | {:.2} % / {:.2} % | {:.2} % / {:.2} % | {:.2} % | {:.3} % | {:.2} / {:.2} | {:.0} / {:.0} | {} |",
            p.preset,
            100.0 * p.geometry.0,
            100.0 * p.geometry.1,
            100.0 * p.all.0,
            100.0 * p.all.1,
            100.0 * p.worst_bias,
            100.0 * p.worst_outliers,
            p.seconds.0,
            p.seconds.1,
            p.peak_mib.0,
            p.peak_mib.1,
            p.mitsuba_ratio.map_or_else(|| "–".into(), |x| format!("{x:.2}")),
        );
    }
    s.push_str("\n| seed | reference noise | preset | geometry rel. RMSE | bias | outliers | cold s | peak MiB |\n");
    s.push_str("|---|---|---|---|---|---|---|---|\n");
    for sc in &r.scenes {
        for row in sc.report.rows.iter().filter(|row| row.sweep == "preset") {
            let _ = writeln!(
                s,
                "| {} | {:.2} % | {} | {:.2} % | {} | {} | {:.2} | {:.0} |",
                sc.seed,
                100.0 * sc.report.reference_noise,
                row.value,
                100.0 * row.geometry.rel_rmse,
                row.geometry.bias_text(),
                row.geometry.outliers_text(),
                row.total_s,
                row.peak_rss_mib,
            );
        }
    }
    s
}

/// The seeds as ranges ("0–23", "0–3, 7").
fn seed_list(r: &CorpusReport) -> String {
    let mut parts: Vec<String> = Vec::new();
    let seeds: Vec<u64> = r.scenes.iter().map(|s| s.seed).collect();
    let mut i = 0;
    while i < seeds.len() {
        let mut j = i;
        while j + 1 < seeds.len() && seeds[j + 1] == seeds[j] + 1 {
            j += 1;
        }
        parts.push(if j == i { seeds[i].to_string() } else { format!("{}–{}", seeds[i], seeds[j]) });
        i = j + 1;
    }
    parts.join(", ")
}

/// Writes `corpus.json` and `corpus.md` into `dir` (each whole or not at
/// all, so an interrupted study keeps the scenes it finished).
pub fn write_all(r: &CorpusReport, dir: &Path) -> Result<(), avis_pipeline::file_error::FileError> {
    std::fs::create_dir_all(dir).map_err(|e| avis_pipeline::file_error::FileError::io(dir, e))?;
    let put = |name: &str, bytes: &[u8]| avis_pipeline::file_error::write_file(&dir.join(name), bytes);
    put("corpus.json", crate::report::to_json(r)?.as_bytes())?;
    put("corpus.md", markdown(r).as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bench::BenchRow;

    fn row(preset: &str, rel: f64, bias: f64, outliers: usize, s: f64) -> BenchRow {
        let m = ErrorMetrics {
            pixels: 1000,
            rel_rmse: rel,
            bias: Some(bias),
            outliers: Some(outliers),
            ..Default::default()
        };
        BenchRow {
            sweep: "preset".into(),
            value: preset.into(),
            stage_s: Default::default(),
            spread: 1.0,
            total_s: s,
            warm_s: s,
            peak_rss_mib: 100.0 * s,
            all: m,
            geometry: m,
            flip: 0.0,
            flip_geometry: 0.0,
            counters: Default::default(),
        }
    }

    fn scene(seed: u64, rows: Vec<BenchRow>) -> CorpusScene {
        CorpusScene {
            seed,
            report: BenchReport {
                scene: format!("{seed}"),
                width: 8,
                height: 8,
                reference_spp: 4,
                repeat: 1,
                reference_s: 0.0,
                reference_noise: 0.001,
                contributions: vec![],
                rows,
                metric: "mean".into(),
                mitsuba: None,
            },
        }
    }

    /// The median is the middle scene (the mean of the middle two for an
    /// even count), the worst the largest, the bias's worst by magnitude,
    /// and a preset no scene ran is left out.
    #[test]
    fn each_preset_spreads_over_the_scenes_by_median_and_worst() {
        let r = CorpusReport {
            scenes: vec![
                scene(0, vec![row("default", 0.02, -0.004, 0, 1.0), row("high", 0.01, 0.001, 0, 4.0)]),
                scene(1, vec![row("default", 0.05, 0.002, 3, 2.0), row("high", 0.03, -0.006, 1, 6.0)]),
                scene(2, vec![row("default", 0.03, 0.001, 1, 9.0)]),
            ],
            aa: 4,
        };
        let s = summarise(&r);
        assert_eq!(s.iter().map(|p| p.preset.as_str()).collect::<Vec<_>>(), ["default", "high"]);
        let d = &s[0];
        assert_eq!((d.scenes, d.geometry), (3, (0.03, 0.05)));
        assert_eq!((d.worst_bias, d.worst_outliers, d.seconds, d.peak_mib), (0.004, 0.003, (2.0, 9.0), (200.0, 900.0)));
        let h = &s[1];
        assert_eq!((h.scenes, h.geometry.1, h.worst_bias), (2, 0.03, 0.006));
        assert!((h.geometry.0 - 0.02).abs() < 1e-15, "{:?}", h.geometry);
        assert!(h.mitsuba_ratio.is_none());
        assert_eq!(seed_list(&r), "0–2");
        let md = markdown(&r);
        assert!(md.contains("| default | 3.00 % / 5.00 %"), "{md}");
    }
}
