//! The path loop: primary hit, then one environment sample and one BRDF
//! sample, each with its shadow ray, weighted by the power heuristic.

use super::env_sampling::EnvSampler;
use super::sg_sampling::SgSampler;
use super::{Approximations, ReferenceParams};
use crate::brdf::{self, g1_over_cos, ggx_d};
use crate::frame::onb;
use crate::random::splitmix64 as mix;
use crate::trace::{TraceScene, offset_origin};
use crate::visibility_maps::cpu::occluded;
use avis_pipeline::artifact::{BrdfParams, Camera, EnvironmentMap, Image, PosedScene};
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use std::f64::consts::PI;

/// Counter-based random numbers: a hash of (seed, pixel, sample, dimension).
struct Rng {
    key: u64,
    counter: u64,
}

impl Rng {
    fn new(seed: u64, pixel: u64, sample: u64) -> Self {
        Rng { key: mix(seed ^ mix(pixel.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ mix(sample))), counter: 0 }
    }

    fn next(&mut self) -> f64 {
        self.counter += 1;
        (mix(self.key ^ mix(self.counter)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// GGX visible-normal sampling (Heitz 2018), isotropic α, local frame.
fn sample_vndf(wo: DVec3, alpha: f64, u1: f64, u2: f64) -> DVec3 {
    let vh = DVec3::new(alpha * wo.x, alpha * wo.y, wo.z).normalize();
    let lensq = vh.x * vh.x + vh.y * vh.y;
    let t1 = if lensq > 0.0 { DVec3::new(-vh.y, vh.x, 0.0) / lensq.sqrt() } else { DVec3::X };
    let t2 = vh.cross(t1);
    let r = u1.sqrt();
    let phi = 2.0 * PI * u2;
    let (p1, mut p2) = (r * phi.cos(), r * phi.sin());
    let s = 0.5 * (1.0 + vh.z);
    p2 = (1.0 - s) * (1.0 - p1 * p1).max(0.0).sqrt() + s * p2;
    let nh = t1 * p1 + t2 * p2 + vh * (1.0 - p1 * p1 - p2 * p2).max(0.0).sqrt();
    DVec3::new(alpha * nh.x, alpha * nh.y, nh.z.max(0.0)).normalize()
}

struct Lobes {
    p_spec: f64,
    alpha: f64,
}

impl Lobes {
    fn new(b: &BrdfParams) -> Self {
        let (s, d) = (
            b.rho_s.iter().copied().fold(0.0f32, f32::max) as f64,
            b.rho_d.iter().copied().fold(0.0f32, f32::max) as f64,
        );
        Lobes { p_spec: if s + d > 0.0 { s / (s + d) } else { 0.0 }, alpha: b.alpha as f64 }
    }

    /// Density of sampling `wi` given `wo` (local frame).
    fn pdf(&self, wi: DVec3, wo: DVec3) -> f64 {
        if wi.z <= 0.0 || wo.z <= 0.0 {
            return 0.0;
        }
        let diffuse = wi.z / PI;
        let h = (wi + wo).normalize();
        let oh = wo.dot(h);
        let spec = if oh > 0.0 {
            let g1 = g1_over_cos(wo.z, self.alpha) * wo.z;
            g1 * oh * ggx_d(h.z, self.alpha) / wo.z / (4.0 * oh)
        } else {
            0.0
        };
        self.p_spec * spec + (1.0 - self.p_spec) * diffuse
    }

    fn sample(&self, wo: DVec3, rng: &mut Rng) -> Option<DVec3> {
        let (pick, u1, u2) = (rng.next(), rng.next(), rng.next());
        let wi = if pick < self.p_spec {
            let h = sample_vndf(wo, self.alpha, u1, u2);
            h * (2.0 * wo.dot(h)) - wo
        } else {
            let r = u1.sqrt();
            let phi = 2.0 * PI * u2;
            DVec3::new(r * phi.cos(), r * phi.sin(), (1.0 - u1).max(0.0).sqrt())
        };
        (wi.z > 0.0).then_some(wi)
    }
}

fn v3(v: DVec3) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

struct Ctx<'a> {
    scene: &'a PosedScene,
    ts: TraceScene,
    env: &'a EnvironmentMap,
    sampler: LightSampler,
    approx: Approximations<'a>,
    /// World-space lighting lobes (axis, λ, scaled RGB μ) for `lighting = sg`.
    lobes: Vec<(DVec3, f64, [f64; 3])>,
    index: Option<crate::interpolation::blend::SampleIndex>,
    /// The SVBRDF table prepared for lookups, for `brdf = sg`.
    brdf: Option<crate::svbrdf_sg_fit::BrdfLookup<'a>>,
    beta: f32,
    /// False under `visibility = none`: nothing blocks a direction.
    shadows: bool,
}

/// The light's importance sampler: the map's, or the lobes' for `lighting = sg`.
enum LightSampler {
    Map(EnvSampler),
    Sg(SgSampler),
}

impl LightSampler {
    fn sample(&self, r: [f64; 4]) -> (DVec3, f64) {
        match self {
            LightSampler::Map(s) => s.sample(r),
            LightSampler::Sg(s) => s.sample([r[0], r[1], r[2]]),
        }
    }

    fn pdf(&self, d: DVec3) -> f64 {
        match self {
            LightSampler::Map(s) => s.pdf(d),
            LightSampler::Sg(s) => s.pdf(d),
        }
    }
}

/// What the BRDF of one hit is, per switch.
enum HitBrdf {
    Exact,
    Sg(Vec<(crate::sg::Sg, [f64; 3])>),
}

impl Ctx<'_> {
    fn radiance(&self, d: DVec3) -> [f64; 3] {
        if self.approx.lighting.is_some() {
            let mut out = [0.0; 3];
            for (p, l, mu) in &self.lobes {
                let e = (-0.5 * l * (d - *p).length_squared()).exp();
                for c in 0..3 {
                    out[c] += mu[c] * e;
                }
            }
            return out;
        }
        self.env.lookup(&self.scene.environment, Vec3::new(d.x as f32, d.y as f32, d.z as f32)).map(|c| c as f64)
    }

    fn visible(&self, p: Vec3, ng: Vec3, d: DVec3, field: Option<&crate::interpolation::blend::Field<'_>>) -> bool {
        if !self.shadows {
            return true;
        }
        if let Some(f) = field {
            return f.d(Vec3::new(d.x as f32, d.y as f32, d.z as f32)) >= 0.0;
        }
        let side = if ng.as_dvec3().dot(d) >= 0.0 { ng } else { -ng };
        let o = offset_origin(p, side);
        !occluded(&self.ts, o.to_array(), v3(d))
    }

    /// f · cos θi for local `wi`, `wo` (world `wi_w` for SG lobes).
    fn fcos(&self, params: &BrdfParams, hb: &HitBrdf, wi: DVec3, wo: DVec3, wi_w: DVec3) -> [f64; 3] {
        if wi.z <= 0.0 || wo.z <= 0.0 {
            return [0.0; 3];
        }
        match hb {
            HitBrdf::Exact => brdf::eval(params, wi, wo).map(|f| f * wi.z),
            HitBrdf::Sg(lobes) => {
                let mut out: [f64; 3] = std::array::from_fn(|c| params.rho_d[c] as f64 / PI * wi.z);
                for (sg, s) in lobes {
                    let g = sg.eval(wi_w);
                    for c in 0..3 {
                        out[c] += s[c] * g;
                    }
                }
                out
            }
        }
    }

    /// Radiance along the primary ray from the camera in direction `d`.
    fn path(&self, origin: Vec3, d: Vec3, rng: &mut Rng) -> [f64; 3] {
        let Some(hit) = self.ts.closest(origin, d) else {
            return self.radiance(d.as_dvec3());
        };
        let obj = &self.scene.objects[hit.object as usize];
        let [a, b, c] = obj.indices[hit.triangle as usize];
        let (u, v) = hit.uv;
        let bary = |x: Vec3, y: Vec3, z: Vec3| x * (1.0 - u - v) + y * u + z * v;
        let p = origin + d * hit.t;
        let mut ns =
            bary(obj.normals[a as usize], obj.normals[b as usize], obj.normals[c as usize]).normalize_or(Vec3::Y);
        let [pa, pb, pc] = [a, b, c].map(|i| obj.positions[i as usize]);
        let mut ng = (pb - pa).cross(pc - pa).normalize_or(ns);
        let wo_w = -d.as_dvec3();
        if obj.two_sided && ns.as_dvec3().dot(wo_w) < 0.0 {
            ns = -ns;
            ng = -ng;
        }
        let ns = crate::frame::facing_normal(ns, ng, -d);
        if ns.as_dvec3().dot(wo_w) <= 0.0 {
            return [0.0; 3];
        }
        let uv = if obj.uvs.is_empty() {
            [0.0, 0.0]
        } else {
            let t = obj.uvs[a as usize] * (1.0 - u - v) + obj.uvs[b as usize] * u + obj.uvs[c as usize] * v;
            [t.x, t.y]
        };
        let params = self.scene.materials[obj.material as usize].eval(uv, &self.scene.textures);
        let n = ns.as_dvec3();
        let hb = match &self.brdf {
            Some(table) => HitBrdf::Sg(table.world_lobes(&params, n, wo_w)),
            None => HitBrdf::Exact,
        };
        let field = match (self.approx.visibility, &self.index) {
            (Some((samples, ssdf)), Some(index)) => {
                let sp = crate::primary::ShadingPointIn {
                    pixel: 0,
                    weight: 1.0,
                    object: hit.object,
                    position: p,
                    normal: ns,
                    geometric: ng,
                    uv,
                    // A path is one point of the pixel: nothing to widen.
                    footprint: 0.0,
                };
                Some(crate::interpolation::blend::field(index, samples, ssdf, &self.ts, &sp, self.beta.to_radians()))
            }
            _ => None,
        };
        let (t, bt) = onb(ns);
        let (t, bt) = (t.as_dvec3(), bt.as_dvec3());
        let to_local = |w: DVec3| DVec3::new(w.dot(t), w.dot(bt), w.dot(n));
        let wo = to_local(wo_w);
        let lobes = Lobes::new(&params);
        let mut out = [0.0; 3];
        // Light sample.
        let (dl, pdf_l) = self.sampler.sample([rng.next(), rng.next(), rng.next(), rng.next()]);
        let wi = to_local(dl);
        if wi.z > 0.0 && pdf_l > 0.0 && self.visible(p, ng, dl, field.as_ref()) {
            let f = self.fcos(&params, &hb, wi, wo, dl);
            let pb = lobes.pdf(wi, wo);
            let w = pdf_l * pdf_l / (pdf_l * pdf_l + pb * pb);
            let l = self.radiance(dl);
            for k in 0..3 {
                out[k] += f[k] * l[k] / pdf_l * w;
            }
        }
        // BRDF sample.
        if let Some(wi) = lobes.sample(wo, rng) {
            let pb = lobes.pdf(wi, wo);
            let dw = t * wi.x + bt * wi.y + n * wi.z;
            if pb > 0.0 && self.visible(p, ng, dw, field.as_ref()) {
                let f = self.fcos(&params, &hb, wi, wo, dw);
                let pl = self.sampler.pdf(dw);
                let w = pb * pb / (pb * pb + pl * pl);
                let l = self.radiance(dw);
                for k in 0..3 {
                    out[k] += f[k] * l[k] / pb * w;
                }
            }
        }
        out
    }
}

/// Renders the reference image (exact, or with the switched approximations).
pub fn render(
    scene: &PosedScene,
    camera: &Camera,
    env: &EnvironmentMap,
    p: &ReferenceParams,
    approx: Approximations<'_>,
) -> Image {
    render_reporting(scene, camera, env, p, approx, &avis_pipeline::stage::Progress::default())
}

/// [`render`], counting finished pixels in `progress` (for a bar with an ETA).
pub fn render_reporting(
    scene: &PosedScene,
    camera: &Camera,
    env: &EnvironmentMap,
    p: &ReferenceParams,
    approx: Approximations<'_>,
    progress: &avis_pipeline::stage::Progress,
) -> Image {
    let t = &scene.environment;
    let lobes: Vec<(DVec3, f64, [f64; 3])> = approx
        .lighting
        .map(|sg| {
            sg.lobes
                .iter()
                .map(|l| {
                    let a = t.map_to_world(l.axis.normalize_or(Vec3::Y));
                    (
                        DVec3::new(a.x as f64, a.y as f64, a.z as f64).normalize(),
                        l.sharpness as f64,
                        l.amplitude.map(|m| m as f64 * t.scale as f64),
                    )
                })
                .collect()
        })
        .unwrap_or_default();
    let index = approx.visibility.map(|(s, _)| crate::interpolation::blend::SampleIndex::new(s));
    let ctx = Ctx {
        scene,
        ts: TraceScene::build(scene),
        env,
        sampler: if approx.lighting.is_some() {
            LightSampler::Sg(SgSampler::new(&lobes))
        } else {
            LightSampler::Map(EnvSampler::new(env, scene.environment))
        },
        brdf: approx.brdf.map(crate::svbrdf_sg_fit::BrdfLookup::new),
        approx,
        lobes,
        index,
        beta: p.normal_tolerance_deg,
        shadows: p.visibility != super::VisibilityMode::None,
    };
    let (w, h) = (camera.width, camera.height);
    progress.start(w as u64 * h as u64);
    let k = (p.spp as f64).sqrt().ceil() as u32;
    let pixels = (0..w * h)
        .into_par_iter()
        .map(|pix| {
            let (x, y) = ((pix % w) as f32, (pix / w) as f32);
            let mut acc = [0.0f64; 3];
            for s in 0..p.spp {
                let mut rng = Rng::new(p.seed, pix as u64, s as u64);
                let d = match p.primary_aa {
                    Some(n) => crate::primary::sub_sample_direction(camera, pix, s % (n * n), n),
                    None => {
                        // Stratum of the √N × √N grid, jittered.
                        let (sx, sy) = ((s % k) as f64, ((s / k) % k) as f64);
                        let jx = ((sx + rng.next()) / k as f64) as f32;
                        let jy = ((sy + rng.next()) / k as f64) as f32;
                        camera.ray_direction(x + jx, y + jy)
                    }
                };
                let l = ctx.path(camera.origin, d, &mut rng);
                for c in 0..3 {
                    acc[c] += l[c];
                }
            }
            progress.add(1);
            acc.map(|c| (c / p.spp as f64) as f32)
        })
        .collect();
    Image { width: w, height: h, pixels }
}
