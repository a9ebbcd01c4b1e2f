//! `avis export-mitsuba` against Mitsuba 3 itself: each exported scene,
//! rendered by Mitsuba (`scalar_rgb`), equals `avis reference` of the same
//! scene to within both images' noise, and a wrong convention (the map's
//! rotation negated) is caught by the same check.
//!
//! Without Mitsuba (`tools/install-mitsuba.sh`) each test says it skipped;
//! under CI (`CI` set), which installs it, a missing Mitsuba fails them.

use avis_pipeline::artifact::Image;
use avis_pipeline::metrics::compare;
use avis_pipeline::mitsuba::{self, runner::Mitsuba};
use avis_pipeline::scene::{Scene, load_scene};
use avis_stages::reference::{Approximations, ReferenceParams, render};
use avis_tests::fixtures;

/// Mitsuba's scalar variant, or None (said) on a machine without it.
fn scalar_mitsuba() -> Option<Mitsuba> {
    match Mitsuba::find(None, "scalar_rgb") {
        Ok(m) => Some(m),
        Err(e) if std::env::var_os("CI").is_some() => panic!("CI installs Mitsuba (tools/install-mitsuba.sh): {e}"),
        Err(e) => {
            println!("skipped: {e}");
            None
        }
    }
}

/// One scene of the check, at a size and sample count (each image the
/// mean of two renders of `spp`) that keep both images' noise under 2 %.
struct Case {
    scene: &'static str,
    size: Option<(u32, u32)>,
    spp: u32,
}

fn load(case: &Case) -> Scene {
    let mut s = load_scene(&fixtures().join(case.scene)).unwrap();
    if let Some((w, h)) = case.size {
        s.render.width = w;
        s.render.height = h;
    }
    s
}

fn avis_reference(scene: &Scene, spp: u32, seed: u64) -> Image {
    let img = render(
        &scene.posed_at(0),
        &scene.camera_at(0),
        &scene.environment,
        &ReferenceParams::exact(spp, seed),
        Approximations::default(),
    );
    assert_eq!(img.non_finite_count(), 0, "{}", scene.file);
    img
}

/// The mean of two renders with different seeds, and its noise: their
/// §8 rel. RMSE over 2 (over √2 for one render's, over √2 again for the
/// mean of two). ggx_spheres' glints of a two-texel sun need the pair: one
/// 8192-spp render of it reads 2.2 % on its own.
fn mean_of(a: &Image, b: &Image) -> (Image, f64) {
    let noise = compare(a, b, None).rel_rmse / 2.0;
    let mut m = a.clone();
    for (p, q) in m.pixels.iter_mut().zip(&b.pixels) {
        *p = std::array::from_fn(|c| 0.5 * (p[c] + q[c]));
    }
    (m, noise)
}

/// What the check measured.
#[derive(Debug)]
struct Agreement {
    /// Mitsuba's own noise.
    sigma_b: f64,
    rel_rmse: f64,
    bias: f64,
    /// 1.5 · √(σa² + σb²).
    bound: f64,
}

impl Agreement {
    fn holds(&self) -> bool {
        self.rel_rmse <= self.bound && self.bias.abs() <= 0.005
    }
}

/// Exports `scene`, renders it with Mitsuba at `spp` (the mean of seeds 0
/// and 1) and compares with the avis reference (a, σa).
fn against(m: &Mitsuba, scene: &Scene, spp: u32, a: &Image, sigma_a: f64, dir: &std::path::Path) -> Agreement {
    let xml = dir.join("scene.xml");
    let ex = mitsuba::export(scene, 0, 16, &xml).expect("the scene is expressible");
    assert!(ex.shapes >= 1);
    let (b, _) = m.render(&xml, spp, "independent", 0, &dir.join("m0.exr")).expect("Mitsuba renders the export");
    let (b2, _) = m.render(&xml, spp, "independent", 1, &dir.join("m1.exr")).expect("a second seed");
    let (b, sigma_b) = mean_of(&b, &b2);
    let c = compare(&b, a, None);
    Agreement {
        sigma_b,
        rel_rmse: c.rel_rmse,
        bias: c.bias.expect("measured"),
        bound: 1.5 * (sigma_a * sigma_a + sigma_b * sigma_b).sqrt(),
    }
}

#[test]
fn exported_scenes_render_what_the_reference_renders() {
    let Some(m) = scalar_mitsuba() else { return };
    println!("Mitsuba {} ({}) at {}", m.version, m.variant, m.python.display());
    let cases = [
        Case { scene: "conventions/env_one_texel/scene.toml", size: None, spp: 1024 },
        Case { scene: "conventions/env_one_texel_rot90/scene.toml", size: None, spp: 1024 },
        Case { scene: "conventions/camera_framing/scene.toml", size: None, spp: 256 },
        Case { scene: "conventions/ggx_spheres/scene.toml", size: None, spp: 4096 },
        Case { scene: "conventions/furnace/scene.toml", size: None, spp: 256 },
        // A textured SVBRDF (albedo and α textures), a glossy and a diffuse scene.
        Case { scene: "scenes/svbrdf.toml", size: Some((80, 60)), spp: 1024 },
        Case { scene: "scenes/glossy_city.toml", size: Some((80, 60)), spp: 1024 },
        Case { scene: "scenes/diffuse.toml", size: Some((80, 60)), spp: 1024 },
    ];
    let mut failed = Vec::new();
    for case in &cases {
        let scene = load(case);
        let (a, sigma_a) = mean_of(&avis_reference(&scene, case.spp, 1), &avis_reference(&scene, case.spp, 2));
        assert!(sigma_a <= 0.02, "{}: the avis reference's own noise {sigma_a:.4}", case.scene);
        let dir = tempfile::tempdir().unwrap();
        let r = against(&m, &scene, case.spp, &a, sigma_a, dir.path());
        assert!(r.sigma_b <= 0.02, "{}: Mitsuba's own noise {:.4}", case.scene, r.sigma_b);
        println!(
            "{}: rel. RMSE {:.4} (bound {:.4}), bias {:+.4}, avis noise {sigma_a:.4}",
            case.scene, r.rel_rmse, r.bound, r.bias
        );
        if !r.holds() {
            failed.push(format!("{}: {r:?}", case.scene));
        }
        // The map turned the wrong way must fail the same check.
        let turn = scene.asset.environment.rotate_y_deg;
        if turn.rem_euclid(180.0) != 0.0 {
            let mut wrong = scene.clone();
            wrong.asset.environment.rotate_y_deg = -turn;
            let w = against(&m, &wrong, case.spp, &a, sigma_a, dir.path());
            println!("{}: with the rotation negated rel. RMSE {:.4}, bias {:+.4}", case.scene, w.rel_rmse, w.bias);
            assert!(!w.holds(), "{}: the check cannot tell a negated rotation: {w:?}", case.scene);
        }
    }
    assert!(failed.is_empty(), "{failed:#?}");
}

/// What Mitsuba cannot express is an error that names the material and
/// the feature, and nothing is written.
#[test]
fn an_inexpressible_material_is_an_error_and_writes_nothing() {
    let scene = load_scene(&fixtures().join("scenes/glossy_studio.toml")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let xml = dir.path().join("out/studio.xml");
    let e = mitsuba::export(&scene, 0, 16, &xml).expect_err("Schlick Fresnel has no Mitsuba form").to_string();
    assert!(e.contains("suzanne") && e.contains("schlick") && e.contains("glossy_studio"), "{e}");
    let left: Vec<_> = std::fs::read_dir(dir.path().join("out")).map(|d| d.flatten().collect()).unwrap_or_default();
    assert!(left.is_empty(), "{left:?}");
    let e = mitsuba::export(&scene, 5, 16, &xml).expect_err("frame 5 of a still").to_string();
    assert!(e.contains("--frame 5"), "{e}");
}

/// An export replaces an earlier one of the same name only when it is
/// complete; the XML names every asset it needs, and they are there.
#[test]
fn an_export_is_complete_and_names_its_assets() {
    let scene = load_scene(&fixtures().join("scenes/svbrdf.toml")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let xml = dir.path().join("svbrdf.xml");
    let first = mitsuba::export(&scene, 0, 16, &xml).unwrap();
    let again = mitsuba::export(&scene, 0, 16, &xml).unwrap();
    assert_eq!(first.digest, again.digest);
    // alpha_checker.png is 13/255 against 128/255: (Δ ln α)² / 8 on each axis at 15 ×.
    let bound = 2.0 * ((128.0f64 / 13.0).ln() / 15.0).powi(2) / 8.0;
    assert!(first.alpha_error > 0.0 && first.alpha_error <= bound, "{} against {bound}", first.alpha_error);
    let text = std::fs::read_to_string(&xml).unwrap();
    for needed in
        ["name=\"spp\"", "name=\"resx\"", "fov_axis", "\"direct\"", "blendbsdf", "\"raw\"", first.digest.hex().as_str()]
    {
        assert!(text.contains(needed), "{needed} missing from the export");
    }
    for line in text.lines().filter(|l| l.contains("name=\"filename\"")) {
        let file = line.split("value=\"").nth(1).and_then(|v| v.split('"').next()).unwrap();
        assert!(dir.path().join(file).is_file(), "{file} is named but not written");
    }
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 2, "the XML and its folder, no staging left: {names:?}");
}

/// Only the materials some object uses are exported: an unused Schlick
/// material is no error, and a used one is. The `spp` default is the one
/// given (the CLI passes the preset's aa²).
#[test]
fn only_used_materials_are_exported() {
    use avis_pipeline::scene::{FsResources, load_scene_from};
    let path = fixtures().join("scenes/glossy_city.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let base = FsResources { base: path.parent().unwrap().to_path_buf() };
    let unused = format!("{text}\n[materials.shiny]\nspecular = 0.5\nfresnel = \"schlick\"\n");
    let scene = load_scene_from(&unused, "city+unused.toml", &base).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let ex = mitsuba::export(&scene, 0, 9, &dir.path().join("a.xml")).expect("the Schlick material is unused");
    let xml = std::fs::read_to_string(&ex.xml).unwrap();
    assert!(!xml.contains("shiny") && xml.contains("<default name=\"spp\" value=\"9\"/>"), "{xml}");
    let used = unused.replacen("material = \"teapot\"", "material = \"shiny\"", 1);
    let scene = load_scene_from(&used, "city+used.toml", &base).unwrap();
    let e = mitsuba::export(&scene, 0, 9, &dir.path().join("b.xml")).expect_err("now an object uses it");
    assert!(e.to_string().contains("shiny"), "{e}");
}

/// Every corpus scene (`avis gen-scene`, seeds 0 to 63) loads from the
/// fixtures and exports to Mitsuba: its materials are expressible there
/// (ρd + ρs ≤ 1 included), so each can be judged against it.
#[test]
fn every_corpus_scene_exports() {
    use avis_pipeline::scene::{FsResources, generate::generate, load_scene_from};
    let base = FsResources { base: fixtures() };
    let dir = tempfile::tempdir().unwrap();
    for seed in 0..64 {
        let g = generate(seed, "", 16, 12, None);
        let scene = load_scene_from(&g.toml, &format!("corpus seed {seed}"), &base)
            .unwrap_or_else(|e| panic!("seed {seed}: {e}\n{}", g.toml));
        mitsuba::export(&scene, 0, 4, &dir.path().join(format!("s{seed}.xml")))
            .unwrap_or_else(|e| panic!("seed {seed}: {e}\n{}", g.toml));
    }
}
