//! avis's BRDF (ARCHITECTURE §2) as Mitsuba 3 BSDFs.
//!
//! With `fresnel = "none"`, f = ρd/π + ρs · D · G1 · G1 / (4 cos cos). Mitsuba's
//! `diffuse(R)` is R/π and its `roughconductor` with `material = "none"`
//! and `distribution = "ggx"` is S · D · G1 · G1 / (4 cos cos) with the
//! same α (not squared) and uncorrelated Smith terms. `blendbsdf` of the
//! two with weight w is (1 − w) · diffuse + w · conductor, so R = ρd / (1 − w)
//! and S = ρs / w give back f exactly, for any w in (0, 1). w = max ρs /
//! (max ρs + max ρd) (maxima over channels and texels) keeps R and S ≤ 1,
//! as Mitsuba requires, where max ρd + max ρs ≤ 1 (else an error), and makes
//! Mitsuba's choice between its two lobes when sampling the one avis's
//! reference makes (its lobe pick is the same ratio), so both renderers'
//! noise is alike. ρs = 0 everywhere is a plain `diffuse`, ρd = 0 a plain
//! `roughconductor`.
//!
//! Not expressible, so an error: Schlick Fresnel (no Mitsuba conductor
//! takes F0 in Schlick's form; its conductors use the complex-IOR Fresnel),
//! which glTF metallic-roughness materials use too.

use crate::artifact::{ColorParam, Fresnel, Material, ScalarParam, Texture};

/// One input of a Mitsuba BSDF: a constant or an exported texture.
#[derive(Clone, Debug, PartialEq)]
pub enum Input {
    /// An RGB constant.
    Rgb([f32; 3]),
    /// A scalar constant.
    Float(f32),
    /// Texture `texture` of the scene scaled by `factor` (written as a
    /// linear f32 EXR, avis's decoded texels times the factor).
    Color {
        /// Index into the scene's textures.
        texture: u32,
        /// Multiplier of every texel.
        factor: f32,
    },
    /// α from channel `channel` of texture `texture` (written upsampled,
    /// see [`crate::mitsuba::alpha_texture`]).
    Alpha {
        /// Index into the scene's textures.
        texture: u32,
        /// The channel avis reads.
        channel: u8,
    },
}

/// A Mitsuba BSDF that equals one avis material.
#[derive(Clone, Debug, PartialEq)]
pub enum Bsdf {
    /// `diffuse(reflectance)`.
    Diffuse {
        /// R = ρd.
        reflectance: Input,
    },
    /// `roughconductor(material none, ggx, alpha, specular_reflectance)`.
    Conductor {
        /// GGX α.
        alpha: Input,
        /// S = ρs.
        specular: Input,
    },
    /// `blendbsdf(weight)` of `diffuse(R)` and the conductor.
    Blend {
        /// w.
        weight: f32,
        /// R = ρd / (1 − w).
        reflectance: Input,
        /// GGX α.
        alpha: Input,
        /// S = ρs / w.
        specular: Input,
    },
}

/// A material Mitsuba cannot express exactly.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Unsupported {
    /// The material's name.
    pub material: String,
    /// The feature, as a user would name it.
    pub feature: String,
}

/// The largest value of an RGB input over its channels (and texels).
fn max_of(p: &ColorParam, textures: &[Texture]) -> f32 {
    match *p {
        ColorParam::Constant(c) => c.iter().copied().fold(0.0, f32::max),
        ColorParam::Texture(t) => {
            textures[t as usize].texels.iter().flat_map(|x| x[..3].iter().copied()).fold(0.0, f32::max)
        }
    }
}

fn scaled(p: &ColorParam, factor: f32) -> Input {
    match *p {
        ColorParam::Constant(c) => Input::Rgb(c.map(|x| x * factor)),
        ColorParam::Texture(texture) => Input::Color { texture, factor },
    }
}

/// The Mitsuba BSDF equal to `material` (see the module's doc).
pub fn map(material: &Material, textures: &[Texture]) -> Result<Bsdf, Unsupported> {
    let (name, diffuse, specular, alpha, fresnel) = match material {
        Material::Avis { name, diffuse, specular, alpha, fresnel } => (name, diffuse, specular, alpha, *fresnel),
        Material::MetallicRoughness { name, .. } => {
            return Err(Unsupported {
                material: name.clone(),
                feature: "a glTF metallic-roughness material (its Schlick Fresnel has no Mitsuba 3 equivalent)".into(),
            });
        }
    };
    let (ms, md) = (max_of(specular, textures), max_of(diffuse, textures));
    if ms > 0.0 && fresnel == Fresnel::Schlick {
        return Err(Unsupported {
            material: name.clone(),
            feature: "fresnel = \"schlick\" (Mitsuba 3's conductors take a complex IOR, not Schlick's F0)".into(),
        });
    }
    let alpha = match *alpha {
        ScalarParam::Constant(a) => {
            Input::Float(a.clamp(crate::artifact::ALPHA_RANGE.0, crate::artifact::ALPHA_RANGE.1))
        }
        ScalarParam::Texture { texture, channel } => Input::Alpha { texture, channel },
    };
    Ok(if ms <= 0.0 {
        Bsdf::Diffuse { reflectance: scaled(diffuse, 1.0) }
    } else if md <= 0.0 {
        Bsdf::Conductor { alpha, specular: scaled(specular, 1.0) }
    } else if ms + md > 1.0 + 1e-6 {
        // One weight for the whole material: R ≤ 1 and S ≤ 1 need
        // max ρs ≤ w ≤ 1 − max ρd, and Mitsuba rejects reflectances above 1.
        return Err(Unsupported {
            material: name.clone(),
            feature: format!(
                "max ρd {md} + max ρs {ms} above 1 (over its channels and texels): Mitsuba's blend of a diffuse and a conductor cannot carry it"
            ),
        });
    } else {
        // ≥ ms and 1 − w ≥ md because ms + md ≤ 1: R, S ≤ 1.
        let w = ms / (ms + md);
        Bsdf::Blend {
            weight: w,
            reflectance: scaled(diffuse, 1.0 / (1.0 - w)),
            alpha,
            specular: scaled(specular, 1.0 / w),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn avis(diffuse: ColorParam, specular: ColorParam, fresnel: Fresnel) -> Material {
        Material::Avis { name: "m".into(), diffuse, specular, alpha: ScalarParam::Constant(0.2), fresnel }
    }

    /// The value an input stands for at one texel (constant: itself).
    fn value(i: &Input, textures: &[Texture], texel: usize) -> [f32; 3] {
        match *i {
            Input::Rgb(c) => c,
            Input::Float(a) => [a; 3],
            Input::Color { texture, factor } => {
                let t = textures[texture as usize].texels[texel];
                [t[0] * factor, t[1] * factor, t[2] * factor]
            }
            Input::Alpha { .. } => unreachable!("not a colour"),
        }
    }

    /// (1 − w) · R and w · S give back ρd and ρs for constants and
    /// textures alike: Mitsuba's blend sums to avis's BRDF.
    #[test]
    fn the_blend_gives_back_both_albedos() {
        let tex =
            Texture { name: "t".into(), width: 2, height: 1, texels: vec![[0.1, 0.6, 0.3, 1.0], [0.9, 0.0, 0.2, 1.0]] };
        let textures = std::slice::from_ref(&tex);
        let cases = [
            (ColorParam::Constant([0.6, 0.45, 0.3]), ColorParam::Constant([0.4; 3])),
            (ColorParam::Texture(0), ColorParam::Constant([0.1, 0.05, 0.02])),
            (ColorParam::Constant([0.1; 3]), ColorParam::Texture(0)),
        ];
        for (d, s) in cases {
            let Bsdf::Blend { weight: w, reflectance, specular, .. } =
                map(&avis(d, s, Fresnel::None), textures).expect("expressible")
            else {
                panic!("a blend for ρd, ρs > 0")
            };
            assert!(w > 0.0 && w < 1.0);
            for texel in 0..2 {
                let want_d = match d {
                    ColorParam::Constant(c) => c,
                    ColorParam::Texture(_) => value(&Input::Color { texture: 0, factor: 1.0 }, textures, texel),
                };
                let want_s = match s {
                    ColorParam::Constant(c) => c,
                    ColorParam::Texture(_) => value(&Input::Color { texture: 0, factor: 1.0 }, textures, texel),
                };
                let (r, sp) = (value(&reflectance, textures, texel), value(&specular, textures, texel));
                for c in 0..3 {
                    assert!(((1.0 - w) * r[c] - want_d[c]).abs() < 1e-6, "{d:?} {s:?}");
                    assert!((w * sp[c] - want_s[c]).abs() < 1e-6, "{d:?} {s:?}");
                }
            }
        }
    }

    /// A material whose maxima of ρd and ρs sum above 1 (at different
    /// texels or channels) is an error naming it: one blend weight cannot
    /// keep both of Mitsuba's reflectances within 1.
    #[test]
    fn albedos_summing_above_one_are_named() {
        let tex = Texture { name: "t".into(), width: 1, height: 1, texels: vec![[0.7, 0.2, 0.1, 1.0]] };
        let m = avis(ColorParam::Texture(0), ColorParam::Constant([0.4; 3]), Fresnel::None);
        let e = map(&m, std::slice::from_ref(&tex)).unwrap_err();
        assert!(e.feature.contains("above 1"), "{}", e.feature);
        let ok = avis(ColorParam::Texture(0), ColorParam::Constant([0.3; 3]), Fresnel::None);
        let Ok(Bsdf::Blend { reflectance, specular, weight, .. }) = map(&ok, std::slice::from_ref(&tex)) else {
            panic!("expressible")
        };
        let r = value(&reflectance, std::slice::from_ref(&tex), 0);
        let s = value(&specular, std::slice::from_ref(&tex), 0);
        assert!(r.iter().chain(&s).all(|&x| x <= 1.0 + 1e-6), "{r:?} {s:?} at w {weight}");
    }

    /// The weight is the reference's lobe pick, max ρs / (max ρs + max ρd):
    /// the conventions' ggx_spheres (ρd 0.1, ρs 0.7) read 0.875 there.
    #[test]
    fn the_weight_is_the_specular_share() {
        let m = avis(ColorParam::Constant([0.1; 3]), ColorParam::Constant([0.7; 3]), Fresnel::None);
        let Ok(Bsdf::Blend { weight, reflectance: Input::Rgb(r), specular: Input::Rgb(s), .. }) = map(&m, &[]) else {
            panic!("a blend")
        };
        assert!((weight - 0.875).abs() < 1e-6 && (r[0] - 0.8).abs() < 1e-6 && (s[0] - 0.8).abs() < 1e-6);
    }

    #[test]
    fn one_lobe_materials_are_one_bsdf() {
        let d = avis(ColorParam::Constant([0.5; 3]), ColorParam::Constant([0.0; 3]), Fresnel::Schlick);
        assert_eq!(map(&d, &[]), Ok(Bsdf::Diffuse { reflectance: Input::Rgb([0.5; 3]) }), "Schlick on ρs = 0 is moot");
        let s = avis(ColorParam::Constant([0.0; 3]), ColorParam::Constant([0.9; 3]), Fresnel::None);
        assert_eq!(map(&s, &[]), Ok(Bsdf::Conductor { alpha: Input::Float(0.2), specular: Input::Rgb([0.9; 3]) }));
    }

    #[test]
    fn schlick_and_metallic_roughness_are_named() {
        let m = avis(ColorParam::Constant([0.5; 3]), ColorParam::Constant([0.5; 3]), Fresnel::Schlick);
        let e = map(&m, &[]).expect_err("Schlick has no Mitsuba form");
        assert!(e.feature.contains("schlick"), "{e:?}");
        let g = Material::MetallicRoughness {
            name: "fur".into(),
            base_color: [1.0; 3],
            base_texture: None,
            metallic: 0.0,
            roughness: 0.5,
            mr_texture: None,
        };
        let e = map(&g, &[]).expect_err("metallic-roughness is Schlick");
        assert!(e.material == "fur" && e.feature.contains("metallic-roughness"), "{e:?}");
    }
}
