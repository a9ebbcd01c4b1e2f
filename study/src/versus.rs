//! `avis bench --against-mitsuba`: what avis buys over a path tracer, as
//! the time Mitsuba 3 needs to reach each preset's error (ARCHITECTURE §8,
//! "against Mitsuba 3": the same scene exported, time to equal error, both
//! as whole processes on the same machine).
//!
//! 1. Each preset as `avis render` in its own process (no `--cache`), its
//!    wall time from spawn to exit (the fastest of the bench's repeats), its
//!    image's error against the bench's reference.
//! 2. The scene exported ([`avis_pipeline::mitsuba::export`]) and rendered
//!    by Mitsuba (`llvm_ad_rgb`) at 4, 8, 16, … spp, up to 4096 and past it
//!    until its error is below the best preset's (or `max_spp`), with each
//!    sampler asked for; every timed render follows a discarded one at the
//!    same spp (Dr.Jit compiles and caches its kernels on a first run).
//! 3. For each preset, the time Mitsuba needs for the same error: on the
//!    faster sampler's curve, interpolated in log error – log time between
//!    the two renders that straddle it, never extrapolated. The ratio
//!    Mitsuba time / avis time is > 1 where avis is faster.
//!
//! Errors are the global relative RMSE over all pixels (§8). The reference
//! is avis's own, whose agreement with Mitsuba's longest render is reported.
//!
//! An animation is compared per frame: avis's time is its whole process
//! over the sequence divided by the frame count (where its reuse across
//! frames pays), Mitsuba's the mean over a few frames ([`compared_frames`])
//! of its time to each frame's error, every frame exported and rendered on
//! its own as a path tracer renders a sequence.

use avis_pipeline::artifact::Image;
use avis_pipeline::metrics::{ErrorMetrics, compare};
use avis_pipeline::mitsuba::runner::{Mitsuba, MitsubaError};
use avis_pipeline::scene::Scene;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

/// The fewest paths per pixel Mitsuba is run at.
pub const FIRST_SPP: u32 = 4;

/// Mitsuba runs at least to this many paths per pixel, and past it only
/// while its error is above the best preset's.
pub const MIN_LAST_SPP: u32 = 4096;

/// What to run.
#[derive(Clone, Debug)]
pub struct VersusOptions {
    /// The `avis` binary whose renders are timed.
    pub avis: PathBuf,
    /// The scene file as `avis render` takes it (None: the built-in default scene).
    pub scene_path: Option<PathBuf>,
    /// `--backend` of the timed renders.
    pub backend: String,
    /// Timed runs of each preset (the fastest counts).
    pub repeat: u32,
    /// The presets compared (of [`avis_pipeline::scene::QUALITY_PRESETS`]).
    pub presets: Vec<String>,
    /// Mitsuba's samplers (`independent`, `ldsampler`).
    pub samplers: Vec<String>,
    /// The most paths per pixel Mitsuba is run at.
    pub max_spp: u32,
    /// A scratch folder for the images and the export.
    pub work: PathBuf,
}

/// One Mitsuba render.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct MitsubaPoint {
    /// The frame.
    #[serde(default)]
    pub frame: u32,
    /// The sampler.
    pub sampler: String,
    /// Paths per pixel.
    pub spp: u32,
    /// The process's wall time (s), after a discarded run at the same spp.
    pub seconds: f64,
    /// Errors against the reference over all pixels.
    pub all: ErrorMetrics,
    /// Over geometry pixels.
    pub geometry: ErrorMetrics,
}

/// One preset against Mitsuba.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PresetVersus {
    /// The preset.
    pub preset: String,
    /// `avis render`'s whole-process wall time per frame (s), the fastest
    /// run (an animation's whole sequence over its frame count).
    pub avis_s: f64,
    /// Its errors over all pixels (an animation's: the mean over the
    /// compared frames of each frame's figures).
    pub all: ErrorMetrics,
    /// Over geometry pixels.
    pub geometry: ErrorMetrics,
    /// Mitsuba's time to the same error (s, per frame: the mean over the
    /// compared frames), on the faster sampler: None where a frame's
    /// renders up to the largest spp did not reach it.
    pub mitsuba_s: Option<f64>,
    /// True when even Mitsuba's first render was below the error on some
    /// frame: then `mitsuba_s` is an upper bound.
    pub mitsuba_at_most: bool,
    /// The sampler `mitsuba_s` was read on.
    pub sampler: Option<String>,
    /// Mitsuba time / avis time (> 1: avis is faster).
    pub ratio: Option<f64>,
    /// Each compared frame: (frame, avis's rel. RMSE, Mitsuba's time to it).
    #[serde(default)]
    pub frames: Vec<(u32, f64, Option<f64>)>,
    /// Why `avis render` of this preset failed (killed, out of memory, …):
    /// then it has no figures, and the other presets are still compared.
    #[serde(default)]
    pub failed: Option<String>,
}

/// The comparison.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Versus {
    /// `mitsuba.__version__`.
    pub mitsuba_version: String,
    /// The variant timed.
    pub variant: String,
    /// Every timed Mitsuba render.
    pub points: Vec<MitsubaPoint>,
    /// Each preset.
    pub presets: Vec<PresetVersus>,
    /// Mitsuba's longest render (first sampler) against avis's reference:
    /// the two renderers' agreement, within both images' noise.
    pub agreement: ErrorMetrics,
    /// That render's spp.
    pub agreement_spp: u32,
    /// The frames compared.
    #[serde(default)]
    pub frames: Vec<u32>,
    /// The animation's frame count (1: a still).
    #[serde(default)]
    pub sequence: u32,
}

/// The frames of a `count`-frame sequence that are compared: a still's
/// one, else the first, the middle and the last.
pub fn compared_frames(count: u32) -> Vec<u32> {
    match count {
        0 | 1 => vec![0],
        2 => vec![0, 1],
        n => vec![0, n / 2, n - 1],
    }
}

/// The mean of several frames' error figures (outliers summed).
fn mean_metrics(ms: &[ErrorMetrics]) -> ErrorMetrics {
    let n = ms.len().max(1) as f64;
    let mean = |f: &dyn Fn(&ErrorMetrics) -> f64| ms.iter().map(f).sum::<f64>() / n;
    ErrorMetrics {
        pixels: ms.iter().map(|m| m.pixels).sum(),
        rel_rmse: mean(&|m| m.rel_rmse),
        p50: mean(&|m| m.p50),
        p90: mean(&|m| m.p90),
        p99: mean(&|m| m.p99),
        bias: ms.iter().map(|m| m.bias).sum::<Option<f64>>().map(|b| b / n),
        outliers: ms.iter().map(|m| m.outliers).sum(),
    }
}

/// A failure of the comparison.
#[derive(Debug, thiserror::Error)]
pub enum VersusError {
    /// The export.
    #[error(transparent)]
    Export(#[from] avis_pipeline::mitsuba::ExportError),
    /// Mitsuba.
    #[error(transparent)]
    Mitsuba(#[from] MitsubaError),
    /// An avis run.
    #[error("{0}")]
    Avis(String),
    /// An image of an avis run.
    #[error(transparent)]
    Image(#[from] avis_pipeline::file_error::FileError),
    /// A frame's reference.
    #[error("the reference of frame {frame}: {message}")]
    Reference {
        /// The frame.
        frame: u32,
        /// What failed.
        message: String,
    },
}

/// Mitsuba's time to `target` on one sampler's points (sorted by spp):
/// (seconds, whether it is only an upper bound), or None if never reached.
pub fn time_to_error(points: &[(f64, f64)], target: f64) -> Option<(f64, bool)> {
    let i = points.iter().position(|&(_, e)| e <= target)?;
    if i == 0 {
        return Some((points[0].0, true));
    }
    let ((t0, e0), (t1, e1)) = (points[i - 1], points[i]);
    if e1 >= e0 || t0 <= 0.0 || t1 <= 0.0 || e1 <= 0.0 {
        return Some((t1, false));
    }
    let s = (target.ln() - e0.ln()) / (e1.ln() - e0.ln());
    Some(((t0.ln() + s * (t1.ln() - t0.ln())).exp(), false))
}

/// Whether a process was killed by SIGKILL (with nothing said, the
/// kernel's out-of-memory killer's way).
fn killed(status: &std::process::ExitStatus) -> bool {
    #[cfg(unix)]
    {
        std::os::unix::process::ExitStatusExt::signal(status) == Some(9)
    }
    #[cfg(not(unix))]
    {
        let _ = status;
        false
    }
}

/// Runs `avis render` for `preset` as one process over the whole
/// sequence; its wall time and the images of `frames`.
fn avis_render(
    scene: &Scene,
    opts: &VersusOptions,
    preset: &str,
    frames: &[u32],
) -> Result<(f64, Vec<Image>), VersusError> {
    let out = opts.work.join(format!("avis_{preset}.exr"));
    let count = scene.render.frames;
    let path_of = |f: u32| {
        if count <= 1 { out.clone() } else { opts.work.join(format!("avis_{preset}.{f:04}.exr")) }
    };
    for f in frames {
        let _ = std::fs::remove_file(path_of(*f));
    }
    let mut cmd = Command::new(&opts.avis);
    cmd.arg("render");
    if let Some(p) = &opts.scene_path {
        cmd.arg(p);
    }
    cmd.args(["--quality", preset, "--backend", &opts.backend, "-q", "--size"])
        .arg(format!("{}x{}", scene.render.width, scene.render.height))
        .arg("-o")
        .arg(&out);
    let start = Instant::now();
    let output = cmd.output().map_err(|e| VersusError::Avis(format!("cannot run {}: {e}", opts.avis.display())))?;
    let secs = start.elapsed().as_secs_f64();
    if !output.status.success() {
        let killed = killed(&output.status);
        return Err(VersusError::Avis(format!(
            "avis render --quality {preset} failed ({}{}): {}",
            output.status,
            if killed { ", killed: out of memory?" } else { "" },
            String::from_utf8_lossy(&output.stderr).trim()
        )));
    }
    let images = frames
        .iter()
        .map(|&f| avis_pipeline::image_io::read_image_exr(&path_of(f)).map_err(VersusError::Image))
        .collect::<Result<Vec<_>, _>>()?;
    Ok((secs, images))
}

/// Runs the comparison of `scene` (at its render size). `reference`
/// gives the bench's reference of a frame and its geometry mask.
pub fn against_mitsuba(
    scene: &Scene,
    reference: &mut dyn FnMut(u32) -> Result<(Image, Vec<bool>), VersusError>,
    mitsuba: &Mitsuba,
    opts: &VersusOptions,
    log: &mut dyn FnMut(&str),
) -> Result<Versus, VersusError> {
    std::fs::create_dir_all(&opts.work).map_err(|e| VersusError::Avis(format!("{}: {e}", opts.work.display())))?;
    let frames = compared_frames(scene.render.frames);
    let refs = frames.iter().map(|&f| reference(f)).collect::<Result<Vec<_>, _>>()?;
    let per_frame = scene.render.frames.max(1) as f64;
    let mut presets = Vec::new();
    for preset in avis_pipeline::scene::QUALITY_PRESETS.iter().copied().filter(|p| opts.presets.iter().any(|q| q == p))
    {
        let mut best = f64::INFINITY;
        let mut images = None;
        let mut failed = None;
        for _ in 0..opts.repeat.max(1) {
            match avis_render(scene, opts, preset, &frames) {
                Ok((secs, imgs)) => {
                    best = best.min(secs);
                    images.get_or_insert(imgs);
                }
                // A preset the machine cannot run (killed for memory) is reported, not fatal.
                Err(e @ (VersusError::Avis(_) | VersusError::Image(_))) => {
                    let why = e.to_string();
                    log(&format!("avis {preset:<8} failed: {why}"));
                    failed = Some(why);
                    break;
                }
                Err(e) => return Err(e),
            }
        }
        let Some(images) = images.filter(|_| failed.is_none()) else {
            presets.push(PresetVersus {
                preset: preset.into(),
                avis_s: 0.0,
                all: ErrorMetrics::default(),
                geometry: ErrorMetrics::default(),
                mitsuba_s: None,
                mitsuba_at_most: false,
                sampler: None,
                ratio: None,
                frames: Vec::new(),
                failed,
            });
            continue;
        };
        let all: Vec<ErrorMetrics> = images.iter().zip(&refs).map(|(x, (r, _))| compare(x, r, None)).collect();
        let geometry: Vec<ErrorMetrics> = images.iter().zip(&refs).map(|(x, (r, m))| compare(x, r, Some(m))).collect();
        let avis_s = best / per_frame;
        let (all_m, geometry_m) = (mean_metrics(&all), mean_metrics(&geometry));
        log(&format!("avis {preset:<8} {avis_s:>8.2} s a frame (whole process)  rel. RMSE {:.4}", all_m.rel_rmse));
        presets.push(PresetVersus {
            preset: preset.into(),
            avis_s,
            all: all_m,
            geometry: geometry_m,
            mitsuba_s: None,
            mitsuba_at_most: false,
            sampler: None,
            ratio: None,
            frames: frames.iter().zip(&all).map(|(&f, m)| (f, m.rel_rmse, None)).collect(),
            failed: None,
        });
    }
    let ran: Vec<&PresetVersus> = presets.iter().filter(|p| p.failed.is_none()).collect();
    if ran.is_empty() {
        return Err(VersusError::Avis("no preset rendered: nothing to compare with".into()));
    }
    let mut points = Vec::new();
    for (k, &frame) in frames.iter().enumerate() {
        let (r, mask) = &refs[k];
        // The best preset's error on this frame: Mitsuba runs past 4096 spp until below it.
        let target = ran.iter().map(|p| p.frames[k].1).fold(f64::INFINITY, f64::min);
        let xml = opts.work.join(format!("mitsuba_f{frame:04}")).join("scene.xml");
        // Every render names its spp, so the export's default matters not.
        avis_pipeline::mitsuba::export(scene, frame, 1, &xml)?;
        for sampler in &opts.samplers {
            let mut spp = FIRST_SPP;
            while spp <= opts.max_spp {
                let out = opts.work.join(format!("mitsuba_f{frame:04}_{sampler}_{spp}.exr"));
                mitsuba.render(&xml, spp, sampler, 0, &out)?;
                let (image, seconds) = mitsuba.render(&xml, spp, sampler, 0, &out)?;
                let all = compare(&image, r, None);
                log(&format!(
                    "mitsuba frame {frame:>4} {sampler:<11} {spp:>6} spp {seconds:>8.2} s  rel. RMSE {:.4}",
                    all.rel_rmse
                ));
                let done = spp >= MIN_LAST_SPP && all.rel_rmse < target;
                points.push(MitsubaPoint {
                    frame,
                    sampler: sampler.clone(),
                    spp,
                    seconds,
                    all,
                    geometry: compare(&image, r, Some(mask)),
                });
                if done {
                    break;
                }
                spp *= 2;
            }
        }
    }
    for p in presets.iter_mut().filter(|p| p.failed.is_none()) {
        for sampler in &opts.samplers {
            // Every compared frame must reach its error on this sampler.
            let mut times = Vec::new();
            let mut at_most = false;
            for (k, &frame) in frames.iter().enumerate() {
                let curve: Vec<(f64, f64)> = points
                    .iter()
                    .filter(|q| &q.sampler == sampler && q.frame == frame)
                    .map(|q| (q.seconds, q.all.rel_rmse))
                    .collect();
                match time_to_error(&curve, p.frames[k].1) {
                    Some((t, bound)) => {
                        times.push(t);
                        at_most |= bound;
                    }
                    None => break,
                }
            }
            if times.len() < frames.len() {
                continue;
            }
            let t = times.iter().sum::<f64>() / times.len() as f64;
            if p.mitsuba_s.is_none_or(|best| t < best) {
                p.mitsuba_s = Some(t);
                p.mitsuba_at_most = at_most;
                p.sampler = Some(sampler.clone());
                for (entry, t) in p.frames.iter_mut().zip(&times) {
                    entry.2 = Some(*t);
                }
            }
        }
        p.ratio = p.mitsuba_s.map(|t| t / p.avis_s);
    }
    let first = opts.samplers.first().cloned().unwrap_or_default();
    let longest = points.iter().filter(|q| q.sampler == first && q.frame == frames[0]).max_by_key(|q| q.spp);
    let (agreement, agreement_spp) = match longest {
        Some(q) => (q.all, q.spp),
        None => (ErrorMetrics::default(), 0),
    };
    Ok(Versus {
        mitsuba_version: mitsuba.version.clone(),
        variant: mitsuba.variant.clone(),
        points,
        presets,
        agreement,
        agreement_spp,
        frames,
        sequence: scene.render.frames,
    })
}

/// The comparison's Markdown table (README and docs/mitsuba.md, "Against Mitsuba 3").
pub fn markdown(v: &Versus) -> String {
    let mut s = format!(
        "Mitsuba {} ({}, `direct`); Mitsuba at {} spp against avis's reference: rel. RMSE {:.4}, bias {}.{}\n\n",
        v.mitsuba_version,
        v.variant,
        v.agreement_spp,
        v.agreement.rel_rmse,
        v.agreement.bias_text(),
        if v.sequence > 1 {
            format!(
                " Per frame: avis over its {}-frame sequence, Mitsuba the mean over frames {:?}.",
                v.sequence, v.frames
            )
        } else {
            String::new()
        }
    );
    s += "| preset | avis (s, whole process) | rel. RMSE, all | bias | outliers | Mitsuba to the same error (s) | sampler | Mitsuba / avis |\n";
    s += "|---|---|---|---|---|---|---|---|\n";
    for p in &v.presets {
        if let Some(why) = &p.failed {
            s += &format!("| {} | failed: {} | | | | | | |\n", p.preset, why.replace('|', "/"));
            continue;
        }
        let (t, ratio) = match (p.mitsuba_s, p.ratio) {
            (Some(t), Some(r)) if p.mitsuba_at_most => (format!("≤ {t:.2}"), format!("≤ {r:.2}")),
            (Some(t), Some(r)) => (format!("{t:.2}"), format!("{r:.2}")),
            _ => {
                let most = v.points.iter().map(|q| q.spp).max().unwrap_or(0);
                (format!("not reached by {most} spp"), "> all".into())
            }
        };
        s += &format!(
            "| {} | {:.2} | {:.4} | {} | {} | {t} | {} | {ratio} |\n",
            p.preset,
            p.avis_s,
            p.all.rel_rmse,
            p.all.bias_text(),
            p.all.outliers_text(),
            p.sampler.as_deref().unwrap_or("–")
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Between two renders the time follows a power law of the error:
    /// halving the error on a 1/√t curve takes 4 × the time.
    #[test]
    fn time_to_error_interpolates_in_log_log_and_never_extrapolates() {
        let curve = [(1.0, 0.08), (4.0, 0.04), (16.0, 0.02)];
        let (t, bound) = time_to_error(&curve, 0.04 / 2f64.sqrt()).unwrap();
        assert!((t - 8.0).abs() < 1e-9 && !bound, "{t}");
        assert_eq!(time_to_error(&curve, 0.1), Some((1.0, true)), "below the first render: its time, a bound");
        assert_eq!(time_to_error(&curve, 0.01), None, "past the last render: not reached");
        let (t, bound) = time_to_error(&curve, 0.02).unwrap();
        assert!((t - 16.0).abs() < 1e-9 && !bound, "{t}: a render's own error reads its own time");
    }
}
