//! The SG lighting fit against maps whose answer is known (a synthetic SG
//! source, a uniform disk), park.hdr's sun energy, and hard inputs.

use avis_pipeline::artifact::{EnvironmentMap, LightingSg};
use avis_pipeline::scene::load_environment;
use avis_stages::sg::{angle, sphere_integral};
use avis_stages::sg_lighting_fit::{LightingFitParams, fit_environment};
use avis_tests::fixtures;
use glam::DVec3;

fn synthetic(w: u32, f: impl Fn(DVec3) -> [f32; 3]) -> EnvironmentMap {
    let mut map =
        EnvironmentMap { width: w, height: w / 2, texels: vec![], source: "synthetic".into(), clamped_texels: 0 };
    map.texels = (0..w / 2)
        .flat_map(|j| (0..w).map(move |i| (i, j)))
        .map(|(i, j)| {
            let d = map.texel_direction(i, j);
            f(DVec3::new(d.x as f64, d.y as f64, d.z as f64))
        })
        .collect();
    map
}

fn map_energy(map: &EnvironmentMap, inside: impl Fn(DVec3) -> bool) -> [f64; 3] {
    let mut e = [0.0; 3];
    for j in 0..map.height {
        let om = map.texel_solid_angle(j);
        for i in 0..map.width {
            let d = map.texel_direction(i, j);
            if inside(DVec3::new(d.x as f64, d.y as f64, d.z as f64)) {
                let t = map.texel(i, j);
                for c in 0..3 {
                    e[c] += t[c] as f64 * om;
                }
            }
        }
    }
    e
}

fn lobe_axis(l: &avis_pipeline::artifact::SgLobe) -> DVec3 {
    DVec3::new(l.axis.x as f64, l.axis.y as f64, l.axis.z as f64).normalize()
}

fn total_energy(fit: &LightingSg) -> [f64; 3] {
    let mut e = [0.0; 3];
    for l in &fit.lobes {
        for c in 0..3 {
            e[c] += l.amplitude[c] as f64 * sphere_integral(l.sharpness as f64);
        }
    }
    e
}

/// ∫ over the cone of half-angle `r` about `axis` of the fitted radiance, by a
/// polar midpoint rule fine enough for λ = 1e5 (0.18° wide) at r = 0.5°.
fn fit_energy_in_cone(fit: &LightingSg, axis: DVec3, r: f64) -> [f64; 3] {
    let t = if axis.x.abs() < 0.9 { DVec3::X } else { DVec3::Y };
    let t = (t - axis * axis.dot(t)).normalize();
    let b = axis.cross(t);
    let (nr, np) = (200, 64);
    let mut e = [0.0; 3];
    for i in 0..nr {
        let theta = (i as f64 + 0.5) / nr as f64 * r;
        let d_omega = theta.sin() * (r / nr as f64) * (std::f64::consts::TAU / np as f64);
        for k in 0..np {
            let phi = (k as f64 + 0.5) / np as f64 * std::f64::consts::TAU;
            let w = axis * theta.cos() + (t * phi.cos() + b * phi.sin()) * theta.sin();
            let v = fit.radiance(glam::Vec3::new(w.x as f32, w.y as f32, w.z as f32));
            for c in 0..3 {
                e[c] += v[c] as f64 * d_omega;
            }
        }
    }
    e
}

#[test]
fn a_synthetic_sg_source_is_recovered() {
    let p = DVec3::new(0.3, 0.6, -0.74).normalize();
    let (lambda, mu) = (800.0, [2000.0, 1800.0, 1500.0]);
    let map = synthetic(512, |d| {
        let g = (-0.5 * lambda * (d - p).length_squared()).exp();
        std::array::from_fn(|c| (0.5 + mu[c] * g) as f32)
    });
    let fit = fit_environment(&map, &LightingFitParams::with_lobes(8));
    let lobe = fit.lobes.iter().min_by(|a, b| angle(lobe_axis(a), p).total_cmp(&angle(lobe_axis(b), p))).unwrap();
    let err_deg = angle(lobe_axis(lobe), p).to_degrees();
    assert!(err_deg < 0.1, "axis off by {err_deg}°");
    let lrel = (lobe.sharpness as f64 - lambda).abs() / lambda;
    assert!(lrel < 0.05, "λ {} vs {lambda}", lobe.sharpness);
    for c in 0..3 {
        let want = mu[c] * sphere_integral(lambda);
        let got = lobe.amplitude[c] as f64 * sphere_integral(lobe.sharpness as f64);
        assert!((got - want).abs() < 0.01 * want, "power[{c}] {got} vs {want}");
    }
}

#[test]
fn a_uniform_disk_keeps_its_power() {
    let p = DVec3::new(-0.5, 0.4, 0.3).normalize();
    let radius = 2.0f64.to_radians();
    let map = synthetic(512, |d| if angle(d, p) < radius { [5000.0, 4000.0, 3000.0] } else { [0.2, 0.25, 0.3] });
    let fit = fit_environment(&map, &LightingFitParams::with_lobes(16));
    let (want, got) = (map_energy(&map, |_| true), total_energy(&fit));
    for c in 0..3 {
        assert!((got[c] - want[c]).abs() < 0.02 * want[c], "total power[{c}] {got:?} vs {want:?}");
    }
}

#[test]
fn park_sun_energy_and_total_energy() {
    let path = fixtures().join("env/park.hdr");
    let map = load_environment(&std::fs::read(&path).unwrap(), "park.hdr").unwrap();
    let fit = fit_environment(&map, &LightingFitParams::with_lobes(32));
    let sun = fit.lobes.iter().max_by(|a, b| a.sharpness.total_cmp(&b.sharpness)).unwrap();
    assert!(sun.sharpness >= 1e4, "the sun gets its own sharp lobe: λ = {}", sun.sharpness);
    let axis = lobe_axis(sun);
    let r = 0.5f64.to_radians();
    let (map_sun, map_total) = (map_energy(&map, |d| angle(d, axis) <= r), map_energy(&map, |_| true));
    let share = map_sun[1] / map_total[1];
    assert!(
        (0.55..0.75).contains(&share),
        "ARCHITECTURE §3 note 1: 64 % of park's energy within 0.5° of the sun; measured {share}"
    );
    let fit_sun = fit_energy_in_cone(&fit, axis, r);
    let fit_total = total_energy(&fit);
    for c in 0..3 {
        assert!(
            (fit_sun[c] - map_sun[c]).abs() < 0.03 * map_sun[c],
            "sun energy[{c}]: fit {} vs map {}",
            fit_sun[c],
            map_sun[c]
        );
        assert!(
            (fit_total[c] - map_total[c]).abs() < 0.02 * map_total[c],
            "total[{c}]: fit {} vs map {}",
            fit_total[c],
            map_total[c]
        );
    }
}

#[test]
fn error_falls_as_lobes_grow_and_fits_are_deterministic() {
    let path = fixtures().join("env/city.hdr");
    let map = load_environment(&std::fs::read(&path).unwrap(), "city.hdr").unwrap();
    let e8 = fit_environment(&map, &LightingFitParams::with_lobes(8));
    let e32 = fit_environment(&map, &LightingFitParams::with_lobes(32));
    assert!(e32.rel_l2_error < e8.rel_l2_error, "{} vs {}", e32.rel_l2_error, e8.rel_l2_error);
    assert!(e32.rel_l2_error_gloss < e8.rel_l2_error_gloss);
    let again = fit_environment(&map, &LightingFitParams::with_lobes(8));
    assert_eq!(again, e8, "same input, same lobes, bit for bit");
}

#[test]
fn hard_maps_stay_finite() {
    // 20 stops of range: one 1e6 texel among zeros; an all-zero map; NaNs clamped on load.
    let mut spike = synthetic(64, |_| [0.0; 3]);
    spike.texels[20 * 64 + 10] = [1e6; 3];
    let zero = synthetic(64, |_| [0.0; 3]);
    for map in [spike, zero] {
        let fit = fit_environment(&map, &LightingFitParams::with_lobes(8));
        assert_eq!(fit.lobes.len(), 8);
        for l in &fit.lobes {
            assert!(l.axis.is_finite() && l.sharpness.is_finite() && l.sharpness >= 0.0);
            assert!(l.amplitude.iter().all(|a| a.is_finite() && *a >= 0.0), "{l:?}");
        }
        assert!(
            fit.rel_l2_error.is_finite() && fit.rel_l2_error_cosine.is_finite() && fit.rel_l2_error_gloss.is_finite()
        );
    }
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("nan.exr");
    avis_pipeline::image_io::write_exr(
        &p,
        32,
        16,
        |x, y| if (x + y) % 7 == 0 { [f32::NAN, -3.0, 1.0] } else { [1.0; 3] },
    )
    .unwrap();
    let map = load_environment(&std::fs::read(&p).unwrap(), "nan.exr").unwrap();
    let fit = fit_environment(&map, &LightingFitParams::with_lobes(8));
    assert!(fit.lobes.iter().all(|l| l.amplitude.iter().all(|a| a.is_finite())));
}

/// With its prefiltered residual (what the shading's unshadowed terms
/// read), every one of the twelve fixture maps is lit right where the
/// lobes alone are not: the cosine-prefiltered error under 1 % (the lobes
/// alone read up to 25 % at L = 16, on sunrise) and the gloss-prefiltered
/// one under 8 % (measured 7.5 % on sunrise, whose sun at the horizon the
/// lobes leave in the residual: the gloss kernel's λ = 32 falls between
/// the residual's levels 15.6 and 64, read by interpolation in ln λ), at
/// L = 16 where the lobes miss the most.
#[test]
fn the_residual_lights_every_map_right() {
    use avis_stages::sg_lighting_fit::{error::Probes, fit_lobes, with_errors};
    let mut maps: Vec<std::path::PathBuf> =
        ["city.hdr", "park.hdr", "studio.hdr"].iter().map(|m| fixtures().join("env").join(m)).collect();
    let mut corpus: Vec<_> =
        std::fs::read_dir(fixtures().join("env/corpus")).unwrap().map(|e| e.unwrap().path()).collect();
    corpus.sort();
    maps.extend(corpus);
    assert_eq!(maps.len(), 12, "the twelve maps");
    for path in maps {
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        let map = load_environment(&std::fs::read(&path).unwrap(), &name).unwrap();
        let probes = Probes::of(&map);
        let (fit, with) = with_errors(&map, &probes, fit_lobes(&map, &LightingFitParams::with_lobes(16)), true);
        let with = with.expect("the residual was asked for");
        println!(
            "{name}: cosine {:.4} → {:.4}, gloss {:.4} → {:.4}",
            fit.rel_l2_error_cosine, with.cosine, fit.rel_l2_error_gloss, with.gloss
        );
        assert!(with.cosine < 0.01, "{name}: cosine-prefiltered {} with the residual", with.cosine);
        assert!(with.gloss < 0.08, "{name}: gloss-prefiltered {} with the residual", with.gloss);
    }
}

/// A one-texel sun inside a glow that rises around it (sunrise.hdr's: a
/// sun of 1 083 in one texel, 4.2 at 1.4°, 7.7 at 3.5°) gets its own lobe
/// holding the sun's power above the glow, and the glow is left to the
/// smooth lobes: the window ends at the lowest ring of the sun's own
/// fall-off. (The window used to grow while the ring stayed above 1e-3
/// of the peak, into the glow, so the sun was not extracted at all and a
/// smooth fit of 16 lobes left the cosine-prefiltered map 25 % off.)
#[test]
fn a_sun_in_a_glowing_sky_gets_its_own_lobe() {
    let sun = DVec3::new(0.3, 0.2, -0.9).normalize();
    let w = 512u32;
    let probe = synthetic(w, |_| [0.0; 3]);
    // The texel whose centre is nearest the sun holds it.
    let (mut best, mut at) = (f64::INFINITY, (0, 0));
    for j in 0..w / 2 {
        for i in 0..w {
            let d = probe.texel_direction(i, j).as_dvec3();
            if angle(d, sun) < best {
                best = angle(d, sun);
                at = (i, j);
            }
        }
    }
    let sun_dir = probe.texel_direction(at.0, at.1).as_dvec3();
    let glow = |d: DVec3| {
        let deg = angle(d, sun_dir).to_degrees();
        1.0 + 6.0 * (-((deg - 5.0) / 4.0).powi(2)).exp()
    };
    let mut map = synthetic(w, |d| [glow(d) as f32; 3]);
    let excess = 2000.0f32;
    let k = (at.1 * w + at.0) as usize;
    map.texels[k] = map.texels[k].map(|v| v + excess);
    let power = excess as f64 * map.texel_solid_angle(at.1);
    let fit = fit_environment(&map, &LightingFitParams::with_lobes(16));
    let lobe = fit.lobes.iter().find(|l| l.sharpness >= 1e4).expect("a sharp lobe for the sun");
    let off = angle(lobe_axis(lobe), sun_dir).to_degrees();
    assert!(off < 0.5, "the sun's lobe is {off}° off");
    let got = lobe.amplitude[0] as f64 * sphere_integral(lobe.sharpness as f64);
    assert!((got - power).abs() < 0.03 * power, "the sun's lobe holds {got}, the sun {power}");
    assert!(fit.rel_l2_error_cosine < 0.01, "cosine-prefiltered {}", fit.rel_l2_error_cosine);
}
