//! The environment map against the Mitsuba mapping of ARCHITECTURE §2, written
//! out independently here in f64 as the oracle.

use avis_pipeline::artifact::{EnvTransform, EnvironmentMap};
use avis_pipeline::scene::load_environment;
use avis_tests::fixtures;
use glam::Vec3;
use std::f64::consts::PI;

/// d(u, v) = (sin 2πu · sin πv, cos πv, −cos 2πu · sin πv), in f64.
fn formula_direction(u: f64, v: f64) -> [f64; 3] {
    [(2.0 * PI * u).sin() * (PI * v).sin(), (PI * v).cos(), -(2.0 * PI * u).cos() * (PI * v).sin()]
}

/// The bilinear lookup of ARCHITECTURE §2, in f64: periodic in u, rows clamped.
fn formula_lookup(map: &EnvironmentMap, d: [f64; 3]) -> [f64; 3] {
    let (w, h) = (map.width as f64, map.height as f64);
    let u = (d[0].atan2(-d[2]) / (2.0 * PI)).rem_euclid(1.0);
    let v = d[1].clamp(-1.0, 1.0).acos() / PI;
    let x = u * w - 0.5;
    let y = v * (h - 1.0);
    let (x0, y0) = (x.floor(), y.floor().min(h - 1.0));
    let (fx, fy) = (x - x0, y - y0);
    let i0 = (x0 as i64).rem_euclid(w as i64);
    let i1 = (i0 + 1) % w as i64;
    let j0 = y0 as i64;
    let j1 = (j0 + 1).min(h as i64 - 1);
    let t = |i: i64, j: i64| map.texels[(j * map.width as i64 + i) as usize].map(|c| c as f64);
    let (a, b, c, e) = (t(i0, j0), t(i1, j0), t(i0, j1), t(i1, j1));
    std::array::from_fn(|k| (1.0 - fy) * ((1.0 - fx) * a[k] + fx * b[k]) + fy * ((1.0 - fx) * c[k] + fx * e[k]))
}

fn one_texel(w: u32, i: u32, j: u32, value: f32) -> EnvironmentMap {
    let h = w / 2;
    let mut texels = vec![[0.0; 3]; (w * h) as usize];
    texels[(j * w + i) as usize] = [value; 3];
    EnvironmentMap { width: w, height: h, texels, source: "one-texel".into(), clamped_texels: 0 }
}

fn angle(a: Vec3, b: Vec3) -> f32 {
    a.cross(b).length().atan2(a.dot(b))
}

#[test]
fn a_single_bright_texel_lights_the_formula_direction() {
    let w = 64u32;
    let h = w / 2;
    for (i, j) in [(40, 10), (0, 5), (63, 20), (17, 1), (31, 30), (8, 16)] {
        let map = one_texel(w, i, j, 1000.0);
        let expected = formula_direction((i as f64 + 0.5) / w as f64, j as f64 / (h - 1) as f64);
        let expected = Vec3::new(expected[0] as f32, expected[1] as f32, expected[2] as f32);
        // At the texel's own direction the lookup returns the texel.
        let at = map.lookup_map(expected)[0];
        assert!((at - 1000.0).abs() < 0.05, "texel ({i}, {j}): {at}");
        // The brightest direction on a grid 8× finer than the texels is within half a texel of it.
        let mut best = (0.0f32, Vec3::ZERO);
        for a in 0..w * 8 {
            for b in 0..=(h - 1) * 8 {
                let d = formula_direction((a as f64 + 0.5) / (w * 8) as f64, b as f64 / ((h - 1) * 8) as f64);
                let d = Vec3::new(d[0] as f32, d[1] as f32, d[2] as f32);
                let v = map.lookup_map(d)[0];
                if v > best.0 {
                    best = (v, d);
                }
            }
        }
        // Half a texel: the larger of half a column (π/W, shrunk by sin θ) and half a row (π/(2(H−1))).
        let half_texel = (std::f32::consts::PI / w as f32).max(std::f32::consts::PI / (2.0 * (h - 1) as f32));
        assert!(
            angle(best.1, expected) <= half_texel,
            "texel ({i}, {j}): peak {} off by {}",
            best.1,
            angle(best.1, expected)
        );
    }
}

#[test]
fn bilinear_lookup_matches_the_formula() {
    let (w, h) = (32u32, 16u32);
    // A deterministic pseudo-random map with a wide range.
    let mut s = 0x9e37_79b9_u32;
    let mut rnd = || {
        s ^= s << 13;
        s ^= s >> 17;
        s ^= s << 5;
        s as f64 / u32::MAX as f64
    };
    let texels = (0..w * h).map(|_| [rnd() as f32 * 10.0, rnd() as f32, (rnd() * 1e3) as f32]).collect();
    let map = EnvironmentMap { width: w, height: h, texels, source: "random".into(), clamped_texels: 0 };
    for _ in 0..2000 {
        let z = 2.0 * rnd() - 1.0;
        let phi = 2.0 * PI * rnd();
        let r = (1.0 - z * z).sqrt();
        let d = [r * phi.cos(), z, r * phi.sin()];
        let want = formula_lookup(&map, d);
        let got = map.lookup_map(Vec3::new(d[0] as f32, d[1] as f32, d[2] as f32));
        for k in 0..3 {
            // f32 direction rounding moves the lookup by < 1e-6 texel; values reach 1e3.
            let tol = 1e-3 * (1.0 + want[k].abs());
            assert!((got[k] as f64 - want[k]).abs() < tol, "{d:?}: {got:?} vs {want:?}");
        }
    }
}

#[test]
fn rotation_turns_plus_z_toward_plus_x() {
    let map = one_texel(64, 40, 10, 2000.0);
    let d0 = map.texel_direction(40, 10);
    let rot = EnvTransform { scale: 0.5, rotate_y_deg: 90.0 };
    // README: with rotate_y_deg = 90 the texel shines from (d0.z, d0.y, −d0.x).
    let lit = Vec3::new(d0.z, d0.y, -d0.x);
    assert!((map.lookup(&rot, lit)[0] - 1000.0).abs() < 0.05);
    assert!(map.lookup(&rot, d0)[0] < 1.0);
}

#[test]
fn convention_map_is_read_exactly() {
    let path = fixtures().join("conventions/env/one_texel_64x32.exr");
    let map = load_environment(&std::fs::read(&path).unwrap(), &path.display().to_string()).unwrap();
    assert_eq!((map.width, map.height), (64, 32));
    assert_eq!(map.texel(40, 10), [2000.0; 3]);
    // manifest.json envmap_mapping_check: Mitsuba's emitter returns 1999.985 there (f32 rounding of the direction).
    let v = map.lookup_map(Vec3::new(-0.628804, 0.528964, 0.569915))[0];
    assert!((v - 1999.985).abs() < 0.05, "{v}");
}

#[test]
fn bad_texels_are_clamped_and_counted() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.exr");
    let bad = [f32::NAN, -1.0, f32::INFINITY, 5.0];
    avis_pipeline::image_io::write_exr(&path, 4, 2, |x, y| if y == 0 { [bad[x], 1.0, 1.0] } else { [1.0; 3] }).unwrap();
    let map = load_environment(&std::fs::read(&path).unwrap(), "bad.exr").unwrap();
    assert_eq!(map.clamped_texels, 3);
    assert_eq!(&map.texels[..4], &[[0.0, 1.0, 1.0], [0.0, 1.0, 1.0], [0.0, 1.0, 1.0], [5.0, 1.0, 1.0]]);
}

#[test]
fn hdr_maps_load() {
    for name in ["city", "studio", "park"] {
        let path = fixtures().join(format!("env/{name}.hdr"));
        let map = load_environment(&std::fs::read(&path).unwrap(), &format!("{name}.hdr")).unwrap();
        assert_eq!((map.width, map.height), (1024, 512));
        assert!(map.texels.iter().all(|t| t.iter().all(|c| c.is_finite() && *c >= 0.0)));
    }
    // The DWAB EXR has a few negative texels from resampling (fixtures/CREDITS.md).
    let path = fixtures().join("env/city_512x256_dwab.exr");
    let map = load_environment(&std::fs::read(&path).unwrap(), "city_512x256_dwab.exr").unwrap();
    assert_eq!((map.width, map.height), (512, 256));
    assert!(map.clamped_texels > 0);
}
