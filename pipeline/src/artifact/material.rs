//! Materials and textures: the one BRDF model of ARCHITECTURE §2 and its inputs.

use serde::{Deserialize, Serialize};

/// Fresnel term S of the specular lobe.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Fresnel {
    /// S = ρs (Mitsuba `roughconductor` with `material = "none"`).
    #[default]
    None,
    /// Schlick with F0 = ρs: S = ρs + (1 − ρs)(1 − h·ωi)⁵.
    Schlick,
}

/// An RGB material input: a constant or a texture.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ColorParam {
    /// A constant linear RGB value.
    Constant([f32; 3]),
    /// Index into the scene's textures (RGB channels).
    Texture(u32),
}

/// A scalar material input: a constant or one channel of a texture.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ScalarParam {
    /// A constant.
    Constant(f32),
    /// Channel `channel` of texture `texture`.
    Texture {
        /// Index into the scene's textures.
        texture: u32,
        /// Channel 0..4.
        channel: u8,
    },
}

/// A material, as written in a scene file or read from glTF.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Material {
    /// avis's own parameters: ρd, ρs, α (not squared), Fresnel.
    Avis {
        /// Name (the `[materials.NAME]` table).
        name: String,
        /// ρd.
        diffuse: ColorParam,
        /// ρs.
        specular: ColorParam,
        /// GGX α.
        alpha: ScalarParam,
        /// Fresnel mode.
        fresnel: Fresnel,
    },
    /// glTF metallic-roughness: ρd = base·(1 − metal), ρs = lerp(0.04, base, metal),
    /// α = roughness², Schlick (ARCHITECTURE §2).
    MetallicRoughness {
        /// Name from the glTF file.
        name: String,
        /// Base colour factor (linear).
        base_color: [f32; 3],
        /// Base colour texture (sRGB decoded to linear), multiplied by the factor.
        base_texture: Option<u32>,
        /// Metallic factor.
        metallic: f32,
        /// Roughness factor.
        roughness: f32,
        /// Metallic-roughness texture (G = roughness, B = metallic, linear).
        mr_texture: Option<u32>,
    },
}

/// The BRDF parameters at one surface point.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BrdfParams {
    /// ρd.
    pub rho_d: [f32; 3],
    /// ρs.
    pub rho_s: [f32; 3],
    /// GGX α, clamped to [1e-3, 1].
    pub alpha: f32,
    /// Fresnel mode.
    pub fresnel: Fresnel,
}

/// The smallest and largest α the pipeline handles (the BRDF table's range).
pub const ALPHA_RANGE: (f32, f32) = (1e-3, 1.0);

/// A decoded texture: linear RGBA f32, row 0 at the top (v = 0 at the top,
/// as glTF and OBJ-with-flipped-v both agree once loaded).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Texture {
    /// Where it came from.
    pub name: String,
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// `width * height` RGBA texels.
    pub texels: Vec<[f32; 4]>,
}

impl Texture {
    /// Bilinear lookup with repeat wrap at UV (u right, v down), of `f` applied
    /// to each texel before filtering (e.g. `ln` for α, ARCHITECTURE §2).
    pub fn sample_with(&self, uv: [f32; 2], f: impl Fn([f32; 4]) -> [f32; 4]) -> [f32; 4] {
        let (w, h) = (self.width as i64, self.height as i64);
        let x = uv[0] * w as f32 - 0.5;
        let y = uv[1] * h as f32 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let i0 = (x0 as i64).rem_euclid(w);
        let j0 = (y0 as i64).rem_euclid(h);
        let (i1, j1) = ((i0 + 1) % w, (j0 + 1) % h);
        let t = |i: i64, j: i64| f(self.texels[(j * w + i) as usize]);
        let (a, b, c, d) = (t(i0, j0), t(i1, j0), t(i0, j1), t(i1, j1));
        std::array::from_fn(|k| {
            let top = a[k] + (b[k] - a[k]) * fx;
            let bottom = c[k] + (d[k] - c[k]) * fx;
            top + (bottom - top) * fy
        })
    }

    /// Plain bilinear lookup.
    pub fn sample(&self, uv: [f32; 2]) -> [f32; 4] {
        self.sample_with(uv, |t| t)
    }
}

fn color(p: &ColorParam, uv: [f32; 2], textures: &[Texture]) -> [f32; 3] {
    match *p {
        ColorParam::Constant(c) => c,
        ColorParam::Texture(t) => {
            let s = textures[t as usize].sample(uv);
            [s[0], s[1], s[2]]
        }
    }
}

impl ScalarParam {
    /// α at texture coordinate `uv`, before the clamp to [`ALPHA_RANGE`]:
    /// a texture is filtered in log α (ARCHITECTURE §2), so that a checker of
    /// 0.01 and 0.5 blends to a geometric, not arithmetic, mean at the edges.
    pub fn alpha_at(&self, uv: [f32; 2], textures: &[Texture]) -> f32 {
        match *self {
            ScalarParam::Constant(a) => a,
            ScalarParam::Texture { texture, channel } => {
                let c = channel as usize;
                let ln = textures[texture as usize].sample_with(uv, |t| {
                    let mut o = t;
                    o[c] = t[c].max(ALPHA_RANGE.0).ln();
                    o
                });
                ln[c].exp()
            }
        }
    }
}

impl Material {
    /// The material's name.
    pub fn name(&self) -> &str {
        match self {
            Material::Avis { name, .. } | Material::MetallicRoughness { name, .. } => name,
        }
    }

    /// The BRDF parameters at texture coordinate `uv`.
    pub fn eval(&self, uv: [f32; 2], textures: &[Texture]) -> BrdfParams {
        let (rho_d, rho_s, a, fresnel) = match self {
            Material::Avis { diffuse, specular, alpha: a, fresnel, .. } => {
                (color(diffuse, uv, textures), color(specular, uv, textures), a.alpha_at(uv, textures), *fresnel)
            }
            Material::MetallicRoughness { base_color, base_texture, metallic, roughness, mr_texture, .. } => {
                let mut base = *base_color;
                if let Some(t) = base_texture {
                    let s = textures[*t as usize].sample(uv);
                    base = [base[0] * s[0], base[1] * s[1], base[2] * s[2]];
                }
                let (mut metal, mut rough) = (*metallic, *roughness);
                if let Some(t) = mr_texture {
                    let s = textures[*t as usize].sample(uv);
                    rough *= s[1];
                    metal *= s[2];
                }
                let rho_d = base.map(|b| b * (1.0 - metal));
                let rho_s = base.map(|b| 0.04 + (b - 0.04) * metal);
                (rho_d, rho_s, rough * rough, Fresnel::Schlick)
            }
        };
        BrdfParams { rho_d, rho_s, alpha: a.clamp(ALPHA_RANGE.0, ALPHA_RANGE.1), fresnel }
    }

    /// True when ρs is identically zero (the planner skips the BRDF fit when
    /// every material is diffuse).
    pub fn is_diffuse_only(&self) -> bool {
        match self {
            Material::Avis { specular: ColorParam::Constant(s), .. } => s.iter().all(|&c| c == 0.0),
            _ => false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alpha_filters_in_log_space() {
        let tex = Texture { name: "a".into(), width: 2, height: 1, texels: vec![[0.01; 4], [1.0; 4]] };
        let m = Material::Avis {
            name: "m".into(),
            diffuse: ColorParam::Constant([0.5; 3]),
            specular: ColorParam::Constant([0.5; 3]),
            alpha: ScalarParam::Texture { texture: 0, channel: 0 },
            fresnel: Fresnel::None,
        };
        // Halfway between the two texel centres (u = 0.5): the geometric mean 0.1.
        let a = m.eval([0.5, 0.5], &[tex]).alpha;
        assert!((a - 0.1).abs() < 1e-5, "{a}");
    }

    #[test]
    fn metallic_roughness_mapping() {
        let m = Material::MetallicRoughness {
            name: "g".into(),
            base_color: [1.0, 0.5, 0.0],
            base_texture: None,
            metallic: 0.5,
            roughness: 0.6,
            mr_texture: None,
        };
        let p = m.eval([0.0, 0.0], &[]);
        assert_eq!(p.rho_d, [0.5, 0.25, 0.0]);
        assert!((p.rho_s[0] - 0.52).abs() < 1e-6 && (p.rho_s[2] - 0.02).abs() < 1e-6);
        assert!((p.alpha - 0.36).abs() < 1e-6);
        assert_eq!(p.fresnel, Fresnel::Schlick);
    }
}
