//! Seeded scenes for tuning and judging on a corpus rather than on the
//! three fixture scenes (`avis gen-scene`, the corpus tests and benches).
//!
//! A scene is a floor (diffuse or glossy, plain or textured) with one to
//! three objects on it (spheres, boxes, the bunny, the teapot, Suzanne),
//! each diffuse-only or glossy with ρs up to 0.9 and GGX α from 0.01 to 1,
//! under one of the twelve maps of [`MAPS`] at a random rotation, seen from
//! a camera between grazing (2° above the floor) and high (60°). Every
//! material uses `fresnel = "none"`, so each scene exports to Mitsuba.
//! The same seed gives the same scene text on every machine (integer
//! random numbers, values printed with fixed digits).

use std::fmt::Write as _;

/// The maps a scene is lit by, relative to the assets folder.
pub const MAPS: [&str; 12] = [
    "env/city.hdr",
    "env/park.hdr",
    "env/studio.hdr",
    "env/corpus/apartment_512x256_dwab.exr",
    "env/corpus/bridge_512x256_dwab.exr",
    "env/corpus/dawn_512x256_dwab.exr",
    "env/corpus/lab_512x256_dwab.exr",
    "env/corpus/lobby_512x256_dwab.exr",
    "env/corpus/night_512x256_dwab.exr",
    "env/corpus/sky_512x256_dwab.exr",
    "env/corpus/sunrise_512x256_dwab.exr",
    "env/corpus/workshop_512x256_dwab.exr",
];

/// A mesh an object can be, relative to the assets folder, with how it
/// stands on the floor: its height and lowest y in its own units.
struct Shape {
    path: &'static str,
    height: f64,
    min_y: f64,
    /// Half its footprint's diagonal per unit height (for spacing).
    radius: f64,
}

const SHAPES: [Shape; 5] = [
    Shape { path: "conventions/meshes/sphere.obj", height: 1.0, min_y: -0.5, radius: 0.5 },
    Shape { path: "meshes/box.obj", height: 1.0, min_y: -0.5, radius: 0.71 },
    Shape { path: "meshes/bunny.obj", height: 9.655, min_y: -0.003, radius: 0.65 },
    Shape { path: "meshes/teapot.obj", height: 15.75, min_y: -7.875, radius: 1.3 },
    Shape { path: "meshes/suzanne.obj", height: 1.338, min_y: -0.67, radius: 0.8 },
];

/// The largest linear texel of [`ALBEDO_TEXTURE`] (sRGB 217 of 255), so
/// that a textured ρd with ρs keeps ρd + ρs ≤ 1 (the corpus test exports
/// every scene to Mitsuba, which checks it).
const ALBEDO_TEXTURE_MAX: f64 = 0.694;

/// The floor meshes and textures.
const FLOOR: &str = "meshes/plane.obj";
const FLOOR_UV: &str = "meshes/plane_uv.obj";
const ALBEDO_TEXTURE: &str = "textures/albedo_gradient.png";
const ALPHA_TEXTURE: &str = "textures/alpha_checker.png";

/// Every asset a generated scene can name (what a build that ships the
/// generator must carry: `avis gen-scene` compiles these in).
pub fn every_asset() -> Vec<&'static str> {
    let mut all: Vec<&'static str> = MAPS.to_vec();
    all.extend(SHAPES.iter().map(|s| s.path));
    all.extend([FLOOR, FLOOR_UV, ALBEDO_TEXTURE, ALPHA_TEXTURE]);
    all
}

/// A generated scene: its TOML and the asset files it names (relative to
/// the assets folder, each once).
#[derive(Clone, Debug, PartialEq)]
pub struct Generated {
    /// The scene file's text.
    pub toml: String,
    /// The assets it reads, relative to the assets folder.
    pub assets: Vec<&'static str>,
}

/// SplitMix64: a small, fixed generator, so a seed's scene never changes
/// with a dependency's version.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }

    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Log-uniform in [lo, hi].
    fn log_range(&mut self, lo: f64, hi: f64) -> f64 {
        (lo.ln() + (hi.ln() - lo.ln()) * self.unit()).exp()
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }

    fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }
}

/// A colour as TOML, three digits.
fn rgb(c: [f64; 3]) -> String {
    format!("[{:.3}, {:.3}, {:.3}]", c[0], c[1], c[2])
}

/// A material section: diffuse-only or glossy (ρd + ρs ≤ 1), maybe textured.
fn material(r: &mut Rng, name: &str, textured: bool, out: &mut String, assets: &mut Vec<&'static str>, at: &str) {
    let _ = writeln!(out, "\n[materials.{name}]");
    let glossy = r.chance(0.7);
    let albedo_texture = textured && r.chance(0.5);
    let max_s = if albedo_texture { 1.0 - ALBEDO_TEXTURE_MAX } else { 0.9 };
    let rho_s = if glossy { r.range(0.05, max_s) } else { 0.0 };
    let budget = 1.0 - rho_s;
    let tint = [r.range(0.2, 1.0), r.range(0.2, 1.0), r.range(0.2, 1.0)];
    let level = r.range(0.05, 0.8).min(budget);
    if albedo_texture {
        assets.push(ALBEDO_TEXTURE);
        let _ = writeln!(out, "diffuse = \"{at}{ALBEDO_TEXTURE}\"");
    } else {
        let _ = writeln!(out, "diffuse = {}", rgb(tint.map(|t| t * level)));
    }
    if glossy {
        let _ = writeln!(out, "specular = {rho_s:.3}");
        if textured && r.chance(0.5) {
            assets.push(ALPHA_TEXTURE);
            let _ = writeln!(out, "alpha = \"{at}{ALPHA_TEXTURE}\"");
        } else {
            let _ = writeln!(out, "alpha = {:.4}", r.log_range(0.01, 1.0));
        }
        let _ = writeln!(out, "fresnel = \"none\"");
    }
}

/// The scene of `seed`, its assets read from `assets` (a folder path
/// ending in `/`, relative to where the scene file will be, or absolute),
/// rendered at `width` × `height`, with `[render] aa` where `aa` is given
/// (else each preset's own).
pub fn generate(seed: u64, assets: &str, width: u32, height: u32, aa: Option<u32>) -> Generated {
    let mut r = Rng(seed ^ 0x6176_6973_5f63_6f72); // "avis_cor"
    let mut used: Vec<&'static str> = Vec::new();
    let mut t = String::new();
    let map = MAPS[r.below(MAPS.len())];
    used.push(map);
    // Objects: sizes and places first, so the camera can frame them.
    let count = 1 + r.below(3);
    let mut objects: Vec<(usize, f64, [f64; 2], f64)> = Vec::new();
    for _ in 0..count {
        let shape = r.below(SHAPES.len());
        let h = r.range(0.4, 1.0);
        let rad = SHAPES[shape].radius * h;
        // A spot clear of the others (a few tries; else beside them).
        let mut spot = [0.0, 0.0];
        for _ in 0..16 {
            spot = [r.range(-1.2, 1.2), r.range(-1.2, 1.2)];
            let clear = objects.iter().all(|o| {
                let d = ((o.2[0] - spot[0]).powi(2) + (o.2[1] - spot[1]).powi(2)).sqrt();
                d > rad + SHAPES[o.0].radius * o.1 + 0.05
            });
            if clear {
                break;
            }
        }
        objects.push((shape, h, spot, r.range(0.0, 360.0)));
    }
    let centre = objects.iter().fold([0.0, 0.0], |a, o| [a[0] + o.2[0], a[1] + o.2[1]]).map(|c| c / count as f64);
    let height_mid = objects.iter().map(|o| o.1).fold(0.0, f64::max) * 0.45;
    let spread = objects
        .iter()
        .map(|o| ((o.2[0] - centre[0]).powi(2) + (o.2[1] - centre[1]).powi(2)).sqrt() + SHAPES[o.0].radius * o.1)
        .fold(0.0, f64::max);
    let elevation = r.log_range(2.0, 60.0).to_radians();
    let azimuth = r.range(0.0, std::f64::consts::TAU);
    let fov = r.range(30.0, 55.0);
    let distance = (spread + 0.3) / (0.5 * fov.to_radians()).tan() * r.range(1.1, 1.6);
    let origin = [
        centre[0] + distance * elevation.cos() * azimuth.sin(),
        // Never under the floor, however grazing.
        (height_mid + distance * elevation.sin()).max(0.03),
        centre[1] + distance * elevation.cos() * azimuth.cos(),
    ];
    let _ = writeln!(t, "# Generated by `avis gen-scene --seed {seed}`: {count} object(s) on a floor under {map}.");
    let _ = writeln!(t, "\n[render]\nwidth = {width}\nheight = {height}\nquality = \"default\"");
    if let Some(aa) = aa {
        let _ = writeln!(t, "aa = {aa}");
    }
    let _ = writeln!(
        t,
        "\n[camera]\norigin = {}\ntarget = {}\nfov_deg = {fov:.2}",
        rgb(origin),
        rgb([centre[0], height_mid, centre[1]])
    );
    let _ = writeln!(t, "\n[environment]\npath = \"{assets}{map}\"\nrotate_y_deg = {:.1}", r.range(0.0, 360.0));
    let textured_floor = r.chance(0.4);
    material(&mut r, "floor", textured_floor, &mut t, &mut used, assets);
    for k in 0..count {
        material(&mut r, &format!("object{k}"), false, &mut t, &mut used, assets);
    }
    let floor = if textured_floor { FLOOR_UV } else { FLOOR };
    used.push(floor);
    let _ = writeln!(t, "\n[[objects]]\nmesh = \"{assets}{floor}\"\nmaterial = \"floor\"");
    for (k, (shape, h, spot, turn)) in objects.iter().enumerate() {
        let s = &SHAPES[*shape];
        let scale = h / s.height;
        used.push(s.path);
        let _ = writeln!(
            t,
            "\n[[objects]]\nmesh = \"{assets}{}\"\nmaterial = \"object{k}\"\ntranslate = {}\nrotate_deg = [0.0, {turn:.1}, 0.0]\nscale = {scale:.5}",
            s.path,
            rgb([spot[0], -s.min_y * scale, spot[1]]),
        );
    }
    let mut assets_used = Vec::new();
    for a in used {
        if !assets_used.contains(&a) {
            assets_used.push(a);
        }
    }
    Generated { toml: t, assets: assets_used }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A seed always gives the same text, different seeds different scenes,
    /// over 48 seeds every asset is used, and none outside [`every_asset`].
    #[test]
    fn seeds_are_stable_and_cover_the_corpus() {
        assert_eq!(generate(7, "a/", 64, 64, None), generate(7, "a/", 64, 64, None));
        assert_ne!(generate(7, "a/", 64, 64, None).toml, generate(8, "a/", 64, 64, None).toml);
        let all: Vec<Generated> = (0..48).map(|s| generate(s, "", 64, 64, None)).collect();
        let every = every_asset();
        for a in &every {
            assert!(all.iter().any(|g| g.assets.contains(a)), "{a} never used");
        }
        assert!(all.iter().flat_map(|g| &g.assets).all(|a| every.contains(a)));
    }
}
