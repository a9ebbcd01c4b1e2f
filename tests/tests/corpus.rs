//! The presets on the corpus: 24 generated scenes (`avis gen-scene`, seeds
//! 0–23: the twelve maps, five shapes, diffuse to α 0.01, textured floors,
//! cameras from grazing to high) at 96 × 72, against Mitsuba 3 references
//! committed in `fixtures/corpus/` (`tools/corpus-references.py`; CI only
//! reads them). Errors are ARCHITECTURE §8's rel. RMSE over geometry pixels.
//!
//! The bounds hold what the presets reach today, with the reference's own
//! noise as slack; they are not issue 31's goals (`default` ≤ 2 % on every
//! scene), which the worst scenes miss (docs/shading.md).

use avis_pipeline::artifact::Image;
use avis_pipeline::image_io::read_image_exr;
use avis_pipeline::metrics::{ErrorMetrics, compare};
use avis_pipeline::scene::{Scene, generate, load_scene};
use avis_pipeline::{BackendChoice, Executor};
use avis_stages::render::{ReferenceRequest, Switches, frame_options, geometry_mask, reference_frame, render_frame};
use avis_tests::fixtures;

/// One corpus scene with its reference.
struct Case {
    name: String,
    scene: Scene,
    reference: Image,
    mask: Vec<bool>,
    /// The reference's own noise (§8, geometry pixels).
    noise: f64,
}

/// Every scene of `fixtures/corpus/`, each checked to be what the
/// generator makes of its seed today (a stale reference fails here, not
/// as a mysterious error further down).
fn cases() -> Vec<Case> {
    let dir = fixtures().join("corpus");
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap();
    let size = manifest["settings"]["size"].as_str().unwrap();
    let (w, h) = size.split_once('x').map(|(w, h)| (w.parse().unwrap(), h.parse().unwrap())).unwrap();
    let scenes = manifest["scenes"].as_object().unwrap();
    assert!(scenes.len() >= 24, "the corpus has {} scenes; issue 31 asks for at least 24", scenes.len());
    scenes
        .iter()
        .map(|(name, entry)| {
            let seed = entry["seed"].as_u64().unwrap();
            let path = dir.join(name).join("scene.toml");
            let text = std::fs::read_to_string(&path).unwrap();
            assert_eq!(
                text,
                generate::generate(seed, "../../", w, h, None).toml,
                "{} is not what `avis gen-scene --seed {seed}` writes today: rerun tools/corpus-references.py",
                path.display()
            );
            let scene = load_scene(&path).unwrap();
            let reference = read_image_exr(&dir.join(name).join("ref.exr")).unwrap();
            let diff = read_image_exr(&dir.join(name).join("noise.exr")).unwrap();
            let mask = geometry_mask(&avis_pipeline::scene::pose::pose(&scene.asset, 0.0), &scene.camera_at(0));
            // The halves' half-difference: its RMS is the mean's own error.
            let noise = mean_over(&diff, &mask, |c| c * c).sqrt() / mean_over(&reference, &mask, |c| c);
            Case { name: name.clone(), scene, reference, mask, noise }
        })
        .collect()
}

/// The mean of `f` of `img`'s channels over the pixels of `mask`.
fn mean_over(img: &Image, mask: &[bool], f: impl Fn(f64) -> f64) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for (p, &m) in img.pixels.iter().zip(mask) {
        if m {
            sum += p.iter().map(|&c| f(f64::from(c))).sum::<f64>();
            n += 3;
        }
    }
    sum / n as f64
}

fn render(case: &Case, preset: &str) -> ErrorMetrics {
    let mut exec = Executor::new(BackendChoice::Cpu);
    let r = render_frame(&case.scene, &frame_options(0, Some(preset)), &mut exec, &mut |_| {}).unwrap();
    assert_eq!(r.image.non_finite_count(), 0, "{} {preset}", case.name);
    compare(&r.image, &case.reference, Some(&case.mask))
}

/// `default`'s bounds over the corpus: what it reaches today (measured,
/// 96 × 72: median 4.39 %, |bias| median 0.44 %; on scenes whose floor is
/// under 5 % 1.05–3.30 %), with room for the reference's noise. Issue 31's
/// goals (2 %, |bias| ≤ 0.5 % on every scene) are not met.
const MEDIAN_BOUND: f64 = 0.048;
const SCENE_BOUND: f64 = 0.10;
const BIAS_BOUND: f64 = 0.04;
const MEDIAN_BIAS_BOUND: f64 = 0.006;

/// Scenes known to miss the bounds, with their own (rel. RMSE, |bias|) and why.
const KNOWN: [(&str, f64, f64, &str); 1] = [(
    "19",
    0.23,
    0.065,
    "a glossy floor whose α is a checker (near-mirror squares) seen 7° above it: the SG BRDF \
     at α ≤ 0.03 and grazing θo (issue 31, item 3) darkens the sky's reflection by 8–11 % \
     (18.8 %, bias −4.3 %)",
)];

/// The scene's floor: the exact integrand at `default`'s aa × aa primary
/// rays (`avis reference --primary pipeline`) against the reference. A
/// sub-pixel glint sets it; `default`, which traces edges and bright pixels
/// at more than aa × aa, can read below it (docs/shading.md).
fn floor(case: &Case) -> f64 {
    let req = ReferenceRequest {
        frame: 0,
        quality: Some("default"),
        spp: FLOOR_SPP,
        seed: 1,
        switches: Switches { pipeline_primary: true, ..Default::default() },
    };
    let (img, _) = reference_frame(&case.scene, &req, &mut Executor::new(BackendChoice::Cpu), &mut |_| {}).unwrap();
    compare(&img, &case.reference, Some(&case.mask)).rel_rmse
}

/// Paths per pixel of a floor (its own noise is what a 256-path avis
/// reference has, far under the floors that matter).
const FLOOR_SPP: u32 = 256;

fn median(v: &[f64]) -> f64 {
    avis_study::corpus::median(v).expect("a scene at least")
}

/// `draft` and `default` over the corpus against the committed references:
/// on every scene `default` within its bound (the scene bound, or where the
/// scene's floor exceeds half of it, the floor plus half the bound: issue
/// 31's rule for sub-pixel glints) and below `draft` by more than the
/// reference's noise; over the corpus `default`'s median and its worst
/// |bias|; every reference's noise under a third of the median bound.
/// (`high` and `ultra` cost 10–20 s a scene even at this size: `avis bench
/// --corpus` measures them.)
#[test]
fn default_holds_its_bounds_over_the_corpus() {
    let cases = cases();
    let mut rows = Vec::new();
    println!("| scene | noise | floor | draft | default | bias | outliers |\n|---|---|---|---|---|---|---|");
    for c in &cases {
        let (f, draft, m) = (floor(c), render(c, "draft"), render(c, "default"));
        println!(
            "| {} | {:.2} % | {:.2} % | {:.2} % | {:.2} % | {:+.2} % | {} |",
            c.name,
            100.0 * c.noise,
            100.0 * f,
            100.0 * draft.rel_rmse,
            100.0 * m.rel_rmse,
            100.0 * m.bias.unwrap_or(0.0),
            m.outliers.unwrap_or(0)
        );
        rows.push((c, f, draft, m));
    }
    let rel: Vec<f64> = rows.iter().map(|r| r.3.rel_rmse).collect();
    let bias = rows.iter().map(|r| r.3.bias.unwrap_or(0.0).abs()).fold(0.0, f64::max);
    println!(
        "default over {} scenes: median {:.4}, worst {:.4}, worst |bias| {bias:.4}",
        rel.len(),
        median(&rel),
        rel.iter().copied().fold(0.0, f64::max)
    );
    for (c, f, draft, m) in &rows {
        assert!(c.noise <= MEDIAN_BOUND / 3.0, "{}: the reference's own noise {:.4}", c.name, c.noise);
        let known = KNOWN.iter().find(|k| k.0 == c.name);
        let bound = match known {
            Some(k) => k.1,
            None if *f > SCENE_BOUND / 2.0 => SCENE_BOUND.max(f + SCENE_BOUND / 2.0),
            None => SCENE_BOUND,
        };
        if let Some(k) = known {
            println!("{}: a known miss, held at {:.2} / ±{:.3}: {}", c.name, k.1, k.2, k.3);
        }
        assert!(m.rel_rmse <= bound, "{}: default {:.4} over its bound {bound:.4} (floor {f:.4})", c.name, m.rel_rmse);
        let bias_bound = known.map_or(BIAS_BOUND, |k| k.2);
        let b = m.bias.unwrap_or(0.0);
        assert!(b.abs() <= bias_bound, "{}: default's bias {b:+.4} over ±{bias_bound}", c.name);
        assert!(
            m.rel_rmse + c.noise < draft.rel_rmse,
            "{}: default {:.4} is not below draft {:.4} by the noise {:.4}",
            c.name,
            m.rel_rmse,
            draft.rel_rmse,
            c.noise
        );
    }
    let biases: Vec<f64> = rows.iter().map(|r| r.3.bias.unwrap_or(0.0).abs()).collect();
    assert!(median(&biases) <= MEDIAN_BIAS_BOUND, "median |bias| {:.4}", median(&biases));
    assert!(median(&rel) <= MEDIAN_BOUND, "median {:.4}", median(&rel));
}
