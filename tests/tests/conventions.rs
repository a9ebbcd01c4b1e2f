//! The reference renderer against the Mitsuba 3 references of
//! `fixtures/conventions/` (README there: metrics, tolerances, the checks
//! that name the convention a mistake breaks).

use avis_pipeline::artifact::Image;
use avis_pipeline::image_io::read_image_exr;
use avis_pipeline::scene::{load_scene, pose::pose};
use avis_stages::reference::{Approximations, ReferenceParams, render};
use avis_tests::{fixtures, rel_rmse};

fn render_convention(name: &str, spp: u32, seed: u64) -> (Image, Image) {
    let dir = fixtures().join("conventions").join(name);
    let scene = load_scene(&dir.join("scene.toml")).unwrap();
    let img = render(
        &pose(&scene.asset, 0.0),
        &scene.camera_at(0),
        &scene.environment,
        &ReferenceParams::exact(spp, seed),
        Approximations::default(),
    );
    let reference = read_image_exr(&dir.join("ref.exr")).unwrap();
    assert_eq!((img.width, img.height), (reference.width, reference.height));
    assert_eq!(img.non_finite_count(), 0);
    (img, reference)
}

/// n_avis = (rel RMSE between two seeds) / √2 (README "How a test should compare").
fn own_noise(name: &str, spp: u32, a: &Image) -> f64 {
    let (b, _) = render_convention(name, spp, 99);
    rel_rmse(a, &b, 0).0 / std::f64::consts::SQRT_2
}

/// The brightest pixel (by green).
fn brightest(img: &Image) -> (u32, u32) {
    let (mut best, mut at) = (f32::MIN, (0, 0));
    for y in 0..img.height {
        for x in 0..img.width {
            let v = img.get(x, y)[1];
            if v > best {
                best = v;
                at = (x, y);
            }
        }
    }
    at
}

#[test]
fn furnace() {
    let (img, reference) = render_convention("furnace", 256, 1);
    let (err, _) = rel_rmse(&img, &reference, 0);
    let n = own_noise("furnace", 256, &img);
    println!("furnace: rel RMSE {err:.4}, own noise {n:.4}");
    assert!(err <= 0.02 + 2.0 * n, "{err}");
    // Background exactly the map (1.0); a pixel at the sphere's centre at 0.5 (ρd · E/π with E = π).
    assert!((img.get(0, 0)[0] - 1.0).abs() < 1e-5);
    let c = img.get(16, 16)[0];
    assert!((c - 0.5).abs() < 0.02, "{c}");
}

/// Brightness centroid relative to the image centre (pixels; +x right, +y down).
fn centroid(img: &Image) -> (f64, f64) {
    let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
    for y in 0..img.height {
        for x in 0..img.width {
            let v = img.get(x, y)[1] as f64;
            sx += v * (x as f64 + 0.5);
            sy += v * (y as f64 + 0.5);
            sw += v;
        }
    }
    (sx / sw - img.width as f64 / 2.0, sy / sw - img.height as f64 / 2.0)
}

#[test]
fn env_one_texel_and_rotation() {
    // README: centroids (−5.28, −4.43) and (+4.61, −4.27) px; the lit side names the convention broken.
    for (name, lit_left) in [("env_one_texel", true), ("env_one_texel_rot90", false)] {
        let (img, reference) = render_convention(name, 1024, 1);
        let (err, _) = rel_rmse(&img, &reference, 0);
        let n = own_noise(name, 1024, &img);
        println!("{name}: rel RMSE {err:.4}, own noise {n:.4}");
        assert!(err <= 0.05 + 2.0 * n, "{name}: {err}");
        let (c, r) = (centroid(&img), centroid(&reference));
        println!("{name}: centroid ({:.2}, {:.2}) px, reference ({:.2}, {:.2})", c.0, c.1, r.0, r.1);
        // A half-texel slip of the map moves the centroid by ~1.4 px; noise moves it by < 0.1 px.
        assert!((c.0 - r.0).abs() < 0.3 && (c.1 - r.1).abs() < 0.3, "{name}");
        assert_eq!(c.0 < 0.0, lit_left, "{name}");
        assert!(c.1 < 0.0, "{name}: lit from above");
    }
}

#[test]
fn camera_framing() {
    let (img, reference) = render_convention("camera_framing", 512, 1);
    let (err, _) = rel_rmse(&img, &reference, 0);
    let n = own_noise("camera_framing", 512, &img);
    println!("camera_framing: rel RMSE {err:.4}, own noise {n:.4}");
    assert!(err <= 0.03 + 2.0 * n, "{err}");
    // The top face of the red box sees the whole sky: ρd × 1.
    let top = img.get(72, 13);
    assert!((top[0] - 0.8).abs() < 0.05 && (top[1] - 0.2).abs() < 0.02, "{top:?}");
}

#[test]
fn ggx_spheres() {
    let (img, reference) = render_convention("ggx_spheres", 1024, 1);
    let (err, excl) = rel_rmse(&img, &reference, 10);
    let n = own_noise("ggx_spheres", 1024, &img);
    println!("ggx_spheres: rel RMSE {err:.4}, excl. 10 px {excl:.4}, own noise {n:.4}");
    assert!(excl <= 0.04 + 2.0 * n, "excl. 10 px {excl}");
    assert!(err <= 0.15 + 2.0 * n, "global {err}");
    let (bx, by) = brightest(&img);
    assert!((bx as i32 - 27).abs() <= 1 && (by as i32 - 25).abs() <= 1, "sun glint at ({bx}, {by})");
}
