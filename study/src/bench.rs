//! `avis bench`: the accuracy-vs-time study of one scene.
//!
//! 1. The exact reference, once (cached by content digest with `--cache`),
//!    and a second one with another seed: their difference over √2 is the
//!    reference's own noise, which bounds what the study can resolve.
//! 2. Each approximation alone: the reference with one switch flipped
//!    (SG lighting, SG BRDF, SSDF visibility) against the exact one is the
//!    error that stage contributes.
//! 3. The pipeline under every preset and under each knob swept around
//!    the `default` preset, each run cold (a fresh executor, no cache), with
//!    wall time per stage, the warm time (what a moving camera re-runs:
//!    interpolation and shading), peak memory, errors over all pixels and
//!    over geometry pixels, and ꟻLIP.

use crate::StudyError;
use avis_pipeline::artifact::Image;
use avis_pipeline::metrics::{ErrorMetrics, compare};
use avis_pipeline::scene::{QUALITY_PRESETS, Scene};
use avis_pipeline::{BackendChoice, Executor};
use avis_stages::reference::VisibilityMode;
use avis_stages::render::geometry_mask;
use avis_stages::render::{ReferenceRequest, RenderError, Switches, frame_options, reference_frame, render_frame};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// What to run.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    /// Reference paths per pixel.
    pub spp: u32,
    /// Presets only (no knob sweeps).
    pub presets_only: bool,
    /// The presets run, in [`QUALITY_PRESETS`]' order (the sweeps are
    /// around `default` whichever are named).
    pub presets: Vec<String>,
    /// Also measure each approximation alone (three more references).
    pub contributions: bool,
    /// Backend of the pipeline runs.
    pub backend: BackendChoice,
    /// Runs of each configuration (≥ 1): its times are each stage's
    /// fastest, so that a disturbance on a shared machine (another process,
    /// a noisy neighbour of a virtual machine) shows as a spread rather than
    /// as a slower configuration. The image is the first run's; every
    /// repeat must give the same bits (the pipeline is deterministic).
    pub repeat: u32,
    /// `--against-mitsuba`: the Mitsuba to compare with and how.
    pub against_mitsuba: Option<(avis_pipeline::mitsuba::runner::Mitsuba, super::versus::VersusOptions)>,
}

/// One run of the pipeline.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BenchRow {
    /// "preset" or the knob swept.
    pub sweep: String,
    /// The preset or the knob's value.
    pub value: String,
    /// Wall seconds per stage (summed over its nodes; the fastest of the repeats).
    pub stage_s: BTreeMap<String, f64>,
    /// The slowest repeat's total over the fastest's (1 with one run): the
    /// machine's noise during this row.
    pub spread: f64,
    /// Wall seconds of all nodes (cold: nothing cached).
    pub total_s: f64,
    /// Wall seconds of interpolation and shading (warm: static geometry, maps reused).
    pub warm_s: f64,
    /// Peak resident memory of the process during the run, MiB.
    pub peak_rss_mib: f64,
    /// Errors over all pixels.
    pub all: ErrorMetrics,
    /// Errors over geometry pixels.
    pub geometry: ErrorMetrics,
    /// Mean LDR ꟻLIP (sRGB, exposure 1) over all pixels.
    pub flip: f64,
    /// Mean LDR ꟻLIP over geometry pixels.
    pub flip_geometry: f64,
    /// Counters the nodes recorded (rays, shading points, lobe pairs, …), summed by name.
    pub counters: BTreeMap<String, f64>,
}

/// The error one approximation contributes alone.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Contribution {
    /// "lighting", "brdf" or "visibility".
    pub stage: String,
    /// Over all pixels.
    pub all: ErrorMetrics,
    /// Over geometry pixels.
    pub geometry: ErrorMetrics,
}

/// The whole study.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BenchReport {
    /// Scene file.
    pub scene: String,
    /// Image size.
    pub width: u32,
    /// Image size.
    pub height: u32,
    /// Reference paths per pixel.
    pub reference_spp: u32,
    /// Runs per configuration (the times are each stage's fastest).
    pub repeat: u32,
    /// Seconds the exact reference took (0 when it came from the cache).
    pub reference_s: f64,
    /// The reference's own noise (relative RMSE over geometry pixels).
    pub reference_noise: f64,
    /// Each approximation alone, under the default preset.
    pub contributions: Vec<Contribution>,
    /// The pipeline runs.
    pub rows: Vec<BenchRow>,
    /// How `rel_rmse` was normalised: "mean" (ARCHITECTURE §8); reports written
    /// before it was, which divided by the reference's RMS, read "rms".
    #[serde(default = "rms")]
    pub metric: String,
    /// The comparison with Mitsuba 3 (`--against-mitsuba`).
    #[serde(default)]
    pub mitsuba: Option<super::versus::Versus>,
}

/// The normalisation of reports that do not name theirs.
fn rms() -> String {
    "rms".into()
}

/// The normalisation this avis writes.
pub const METRIC: &str = "mean";

/// Peak RSS (VmHWM) in MiB, and a reset of it (Linux; 0 elsewhere).
fn peak_rss_mib(reset: bool) -> f64 {
    if reset {
        let _ = std::fs::write("/proc/self/clear_refs", "5");
        return 0.0;
    }
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map(|kib| kib / 1024.0)
        .unwrap_or(0.0)
}

/// Mean LDR ꟻLIP of `x` against `r` (all pixels, and over `mask`).
pub fn flip(x: &Image, r: &Image, mask: &[bool]) -> (f64, f64) {
    let to8 = |i: &Image| nv_flip::FlipImageRgb8::with_data(i.width, i.height, &i.to_srgb8(1.0));
    let map = nv_flip::flip(to8(r), to8(x), nv_flip::DEFAULT_PIXELS_PER_DEGREE).to_vec();
    let all = map.iter().map(|&v| v as f64).sum::<f64>() / map.len().max(1) as f64;
    let (s, n) = map.iter().zip(mask).filter(|(_, m)| **m).fold((0.0, 0usize), |(s, n), (v, _)| (s + *v as f64, n + 1));
    (all, if n > 0 { s / n as f64 } else { 0.0 })
}

/// The knobs swept around the default preset: every row of the knob
/// table with a sweep ([`avis_pipeline::quality::KNOBS`]), then `[render] aa`.
fn sweeps() -> Vec<(&'static str, Vec<&'static str>)> {
    use avis_pipeline::quality::{AA_SWEEP, KNOBS};
    let mut v: Vec<_> = KNOBS.iter().filter_map(|k| k.sweep).map(|w| (w.name, w.values.to_vec())).collect();
    v.push(("aa", AA_SWEEP.to_vec()));
    v
}

/// `scene` with the sweep `sweep` at `value` (`AxB` for a pair of knobs).
fn with_knob(scene: &Scene, sweep: &str, value: &str) -> Scene {
    let mut s = scene.clone();
    if sweep == "aa" {
        s.render.aa = Some(value.parse().expect("aa sweep values are numbers"));
        return s;
    }
    let knob = avis_pipeline::quality::KNOBS
        .iter()
        .find(|k| k.sweep.is_some_and(|w| w.name == sweep))
        .unwrap_or_else(|| unreachable!("unknown sweep {sweep}"));
    let set = |q: &mut avis_pipeline::scene::QualityOverrides, name: &str, v: &str| {
        q.set(name, v).unwrap_or_else(|e| unreachable!("the table's sweep values parse: {e}"))
    };
    match knob.sweep.and_then(|w| w.with) {
        Some(other) => {
            let (a, b) = value.split_once('x').expect("an AxB sweep value");
            set(&mut s.quality, knob.name, a);
            set(&mut s.quality, other, b);
        }
        None => set(&mut s.quality, knob.name, value),
    }
    s
}

/// Runs the study. `reference_cache` keeps references across runs; `log`
/// gets one line per finished run.
pub fn bench(
    scene: &Scene,
    opts: &BenchOptions,
    reference_exec: &mut Executor,
    log: &mut dyn FnMut(&str),
) -> Result<BenchReport, StudyError> {
    let none = &mut |_: avis_pipeline::executor::Event<'_>| {};
    let t0 = std::time::Instant::now();
    let req = |seed: u64, quality: Option<&'static str>, switches: Switches| ReferenceRequest {
        frame: 0,
        quality,
        spp: opts.spp,
        seed,
        switches,
    };
    let (reference, run) = reference_frame(scene, &req(1, None, Switches::default()), reference_exec, none)?;
    let reference_s = if run.computed_count() > 0 { t0.elapsed().as_secs_f64() } else { 0.0 };
    let posed = avis_pipeline::scene::pose::pose(&scene.asset, 0.0);
    let camera = scene.camera_at(0);
    let mask = geometry_mask(&posed, &camera);
    let (second, _) = reference_frame(scene, &req(2, None, Switches::default()), reference_exec, none)?;
    let reference_noise = compare(&second, &reference, Some(&mask)).rel_rmse / std::f64::consts::SQRT_2;
    log(&format!("reference: {} spp, own noise {:.4} (geometry rel. RMSE)", opts.spp, reference_noise));

    let mut contributions = Vec::new();
    let glossy = scene.asset.materials.iter().any(|m| !m.is_diffuse_only());
    for (stage, sw) in [
        ("lighting", Switches { lighting: true, ..Default::default() }),
        ("brdf", Switches { brdf: true, ..Default::default() }),
        ("visibility", Switches { visibility: VisibilityMode::Ssdf, ..Default::default() }),
    ] {
        if !opts.contributions || stage == "brdf" && !glossy {
            continue;
        }
        let img = match reference_frame(scene, &req(1, Some("default"), sw), reference_exec, none) {
            Ok((img, _)) => img,
            // The scene has no such stage (no shadows, or nothing that casts one).
            Err(RenderError::Switch(_)) => continue,
            Err(e) => return Err(e.into()),
        };
        let c = Contribution {
            stage: stage.into(),
            all: compare(&img, &reference, None),
            geometry: compare(&img, &reference, Some(&mask)),
        };
        log(&format!("{stage} alone: geometry rel. RMSE {:.4}", c.geometry.rel_rmse));
        contributions.push(c);
    }

    let mut runs: Vec<(String, String, Scene, Option<&str>)> = QUALITY_PRESETS
        .iter()
        .filter(|p| opts.presets.iter().any(|q| q == *p))
        .map(|p| ("preset".to_string(), p.to_string(), scene.clone(), Some(*p)))
        .collect();
    if !opts.presets_only {
        for (knob, values) in sweeps() {
            for v in values {
                runs.push((knob.to_string(), v.to_string(), with_knob(scene, knob, v), Some("default")));
            }
        }
    }
    let mut rows = Vec::new();
    for (sweep, value, s, preset) in runs {
        peak_rss_mib(true);
        // Only the first run's image is kept between repeats (a run's outputs
        // would otherwise stay in memory and count in the next run's peak).
        let mut first: Option<Image> = None;
        let mut stage_s: BTreeMap<String, f64> = BTreeMap::new();
        let mut counters = BTreeMap::new();
        let mut totals = Vec::new();
        for repeat in 0..opts.repeat.max(1) {
            let mut exec = Executor::new(opts.backend);
            let r = render_frame(&s, &frame_options(0, preset), &mut exec, none)?;
            let mut times = BTreeMap::new();
            for rep in &r.run.reports {
                *times.entry(rep.stage.to_string()).or_insert(0.0) += rep.wall_s;
                if repeat == 0 {
                    for (k, v) in &rep.stats {
                        *counters.entry(format!("{}.{k}", rep.stage)).or_insert(0.0) += v;
                    }
                }
            }
            totals.push(times.values().sum::<f64>());
            for (k, t) in times {
                let best = stage_s.entry(k).or_insert(f64::INFINITY);
                *best = best.min(t);
            }
            match &first {
                None => first = Some(r.image),
                Some(f) if f.pixels != r.image.pixels => {
                    return Err(StudyError::Nondeterministic(format!("{sweep} = {value}, repeat {repeat}")));
                }
                Some(_) => {}
            }
        }
        let image = first.expect("at least one run");
        let peak = peak_rss_mib(false);
        let total_s: f64 = stage_s.values().sum();
        let fastest = totals.iter().copied().fold(f64::INFINITY, f64::min);
        let spread = totals.iter().copied().fold(0.0, f64::max) / fastest.max(1e-12);
        let warm_s = ["interpolation", "shading"].iter().filter_map(|k| stage_s.get(*k)).sum();
        let (flip_all, flip_geometry) = flip(&image, &reference, &mask);
        let row = BenchRow {
            sweep,
            value,
            stage_s,
            spread,
            total_s,
            warm_s,
            peak_rss_mib: peak,
            all: compare(&image, &reference, None),
            geometry: compare(&image, &reference, Some(&mask)),
            flip: flip_all,
            flip_geometry,
            counters,
        };
        log(&format!(
            "{:<13} {:<8} {:>8.2} s (warm {:>6.2} s, spread {:.2})  geometry rel. RMSE {:.4}  ꟻLIP {:.4}  peak {:.0} MiB",
            row.sweep,
            row.value,
            row.total_s,
            row.warm_s,
            row.spread,
            row.geometry.rel_rmse,
            row.flip_geometry,
            row.peak_rss_mib
        ));
        rows.push(row);
    }
    let mitsuba = match &opts.against_mitsuba {
        Some((m, v)) => {
            let mut reference_of = |frame: u32| -> Result<(Image, Vec<bool>), super::versus::VersusError> {
                if frame == 0 {
                    return Ok((reference.clone(), mask.clone()));
                }
                let req = ReferenceRequest { frame, ..req(1, None, Switches::default()) };
                let (img, _) = reference_frame(scene, &req, reference_exec, none)
                    .map_err(|e| super::versus::VersusError::Reference { frame, message: e.to_string() })?;
                let m = geometry_mask(&scene.posed_at(frame), &scene.camera_at(frame));
                Ok((img, m))
            };
            Some(super::versus::against_mitsuba(scene, &mut reference_of, m, v, log)?)
        }
        None => None,
    };
    Ok(BenchReport {
        scene: scene.file.clone(),
        width: camera.width,
        height: camera.height,
        reference_spp: opts.spp,
        repeat: opts.repeat.max(1),
        reference_s,
        reference_noise,
        contributions,
        rows,
        metric: METRIC.into(),
        mitsuba,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use avis_stages::quality::resolve;

    /// Every swept value reaches the knob it names: the resolved quality
    /// differs from `default`'s, in that knob alone (a value that failed to
    /// parse, or set another key, would leave a row labelled with a change it
    /// does not make).
    #[test]
    fn every_sweep_value_moves_its_knob() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/scenes/default.toml");
        let scene = avis_pipeline::scene::load_scene(&path).expect("the default fixture scene loads");
        let base = serde_json::to_value(resolve(&scene, Some("default")).unwrap()).unwrap();
        for (knob, values) in sweeps() {
            for v in values {
                let q = serde_json::to_value(resolve(&with_knob(&scene, knob, v), Some("default")).unwrap()).unwrap();
                let changed: Vec<&String> =
                    base.as_object().unwrap().iter().filter(|(k, b)| q[k.as_str()] != **b).map(|(k, _)| k).collect();
                let expected: &[&str] = match knob {
                    "map" => &["map_phi", "map_theta"],
                    "brdf_table" => &["brdf_alpha_entries", "brdf_theta_entries"],
                    k => &[k],
                };
                assert_eq!(changed, expected, "{knob} = {v}");
            }
        }
    }
}
