//! The CPU twin: every shading point in parallel (rayon), then the pixels.

use super::cells::{CellSet, Node, PointFrame, occluded_integral, occluded_nodes};
use super::lobes::{WideLightMap, WorldLight, hemisphere_cosine_row, hemisphere_flat, world_lights};
use super::{ShadingParams, ShadingStats};
use crate::interpolation::points::{Sampling, grid_of_weight, hit_point, shading_points, sub_sample_direction};
use crate::sg::Sg;
use crate::sg::hemisphere::LambdaRow;
use crate::svbrdf_sg_fit::BrdfLookup;
use crate::visibility_maps::geometry::TraceScene;
use avis_pipeline::artifact::CellBoundary;
use avis_pipeline::artifact::{
    BrdfSgTable, Camera, Cell, EnvironmentMap, Image, LightingSg, PosedScene, ShadingPoint, ShadingVisibility,
};
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use std::collections::HashMap;
use std::f64::consts::PI;

/// Lobe pairs whose product scale e^(−λ1λ2|p1−p2|²/(λm+λ1+λ2)) is below
/// this are culled: each contributes under 1e-6 of the smaller lobe's
/// energy times the other's peak.
pub const CULL_LOG_SCALE: f64 = -13.815_510_557_964_274; // ln 1e-6

/// Everything one frame shades with.
pub struct FrameInputs<'a> {
    /// The posed scene (materials, textures, environment placement).
    pub scene: &'a PosedScene,
    /// The camera.
    pub camera: &'a Camera,
    /// The environment map, for the pixels whose primary rays miss.
    pub environment: &'a EnvironmentMap,
    /// The lighting lobes.
    pub lighting: &'a LightingSg,
    /// The BRDF table (None: every material is diffuse).
    pub brdf: Option<&'a BrdfSgTable>,
    /// Shading points and cells (None: no shadows, V = 1).
    pub visibility: Option<&'a ShadingVisibility>,
}

struct Shader<'a> {
    scene: &'a PosedScene,
    lights: Vec<WorldLight>,
    /// Each light's H₁ row (its λ is fixed for the frame).
    rows: Vec<LambdaRow>,
    wide_map: WideLightMap,
    table: Option<BrdfLookup<'a>>,
    lambda_split: f64,
    nodes: usize,
}

/// What a point's shading needs that depends on its frame alone, kept by
/// a thread for the frames that many points share
/// ([`crate::frame::SharedFrames`]: a flat floor, a box's faces). The
/// values are the ones each point would compute, so the image is unchanged.
struct FrameTerms {
    /// Per light: its axis's (φ, θ) in the frame.
    angles: Vec<(f64, f64)>,
    /// Per light: H₁ of its cosine lobe about the normal.
    diffuse: Vec<f64>,
    /// Per occluded cell (by its bounds' bits): its quadrature nodes, each
    /// with its direction, weight and the wide lighting there.
    occluded: HashMap<[u32; 4], Vec<WeightedNode>, foldhash::fast::FixedState>,
}

/// A quadrature node, its world direction, its weight and the wide lighting there.
type WeightedNode = (Node, DVec3, f64, [f64; 3]);

/// A thread's [`FrameTerms`], by shared-frame number.
type FrameCache = HashMap<u32, FrameTerms, foldhash::fast::FixedState>;

/// Per-point counters, summed into [`ShadingStats`].
#[derive(Default, Clone, Copy)]
struct Counts {
    pairs: u64,
    culled: u64,
    sharp: u64,
    nodes: u64,
}

impl Counts {
    fn add(self, o: Counts) -> Counts {
        Counts {
            pairs: self.pairs + o.pairs,
            culled: self.culled + o.culled,
            sharp: self.sharp + o.sharp,
            nodes: self.nodes + o.nodes,
        }
    }
}

/// What a point shades with: its normal, ρd/π and world BRDF lobes (the
/// same for both twins; the GPU one uploads it).
pub struct PointSetup {
    /// Unit shading normal.
    pub n: DVec3,
    /// ρd / π.
    pub kd: [f64; 3],
    /// The SVBRDF table's lobes of f·cos at this point and view, with their RGB weights.
    pub brdf: Vec<(Sg, [f64; 3])>,
}

/// The setup of point `sp` seen from `eye`; None when it faces away.
pub fn point_setup(
    scene: &PosedScene,
    table: Option<&BrdfLookup<'_>>,
    sp: &ShadingPoint,
    eye: Vec3,
) -> Option<PointSetup> {
    let n = sp.normal.as_dvec3().normalize();
    let wo = (eye - sp.position).as_dvec3().normalize_or(n);
    if n.dot(wo) <= 0.0 {
        return None;
    }
    let obj = &scene.objects[sp.object as usize];
    let params = scene.materials[obj.material as usize].eval(sp.uv, &scene.textures);
    let kd: [f64; 3] = params.rho_d.map(|r| r as f64 / PI);
    let glossy = params.rho_s.iter().any(|&s| s > 0.0);
    let brdf: Vec<(Sg, [f64; 3])> = match (table, glossy) {
        (Some(t), true) => t.world_lobes(&params, n, wo),
        _ => vec![],
    };
    Some(PointSetup { n, kd, brdf })
}

impl Shader<'_> {
    /// The terms of frame `n` (with tangents `frame`).
    fn frame_terms(&self, n: DVec3, frame: &PointFrame) -> FrameTerms {
        FrameTerms {
            angles: self.lights.iter().map(|l| frame.angles(l.axis)).collect(),
            diffuse: self
                .lights
                .iter()
                .zip(&self.rows)
                .map(|(l, row)| hemisphere_cosine_row(row, n.dot(l.axis)))
                .collect(),
            occluded: HashMap::default(),
        }
    }

    /// Outgoing radiance toward the camera at one point; `shared` is the
    /// thread's cache and the point's frame number where its frame is shared.
    fn shade(
        &self,
        sp: &ShadingPoint,
        cells: &[Cell],
        eye: Vec3,
        shared: Option<(&mut FrameCache, u32)>,
    ) -> ([f64; 3], Counts) {
        let mut counts = Counts::default();
        let Some(PointSetup { n, kd, brdf }) = point_setup(self.scene, self.table.as_ref(), sp, eye) else {
            return ([0.0; 3], counts);
        };
        let occluded = !cells.is_empty();
        let frame = PointFrame::new(sp.normal.normalize_or(Vec3::Y));
        let mut terms = shared.map(|(cache, f)| &mut *cache.entry(f).or_insert_with(|| self.frame_terms(n, &frame)));
        let set = CellSet::new(cells);
        let vis_at = |(phi, theta): (f64, f64), lambda: f64| set.visibility_at(phi, theta, lambda);
        let vis = |axis: DVec3, lambda: f64| set.visibility_of(&frame, axis, lambda);
        let mut out = [0.0f64; 3];
        // Diffuse: ρd/π Σ_l ∫_H G_l (n·ω) dω, sharp lights shadowed at their axis.
        if kd.iter().any(|&k| k > 0.0) {
            for (i, (l, row)) in self.lights.iter().zip(&self.rows).enumerate() {
                let mut h = match &terms {
                    Some(t) => t.diffuse[i],
                    None => hemisphere_cosine_row(row, n.dot(l.axis)),
                };
                if occluded && l.lambda > self.lambda_split && h != 0.0 {
                    h *= match &terms {
                        Some(t) => vis_at(t.angles[i], l.lambda),
                        None => vis(l.axis, l.lambda),
                    };
                    counts.sharp += 1;
                }
                for c in 0..3 {
                    out[c] += kd[c] * l.mu[c] * h;
                }
            }
        }
        // Specular: Σ_l Σ_m ∫_H G_l G_m dω (the BRDF lobes carry f·cos).
        for (m, s) in &brdf {
            for l in &self.lights {
                let (axis, lambda, log_scale) = crate::sg::product(l.axis, l.lambda, m.axis, m.lambda);
                if log_scale < CULL_LOG_SCALE {
                    counts.culled += 1;
                    continue;
                }
                counts.pairs += 1;
                let mut h = m.mu * log_scale.exp() * hemisphere_flat(lambda, n.dot(axis));
                if occluded && (l.lambda > self.lambda_split || m.lambda > self.lambda_split) && h != 0.0 {
                    h *= vis(axis, lambda);
                    counts.sharp += 1;
                }
                for c in 0..3 {
                    out[c] += s[c] * l.mu[c] * h;
                }
            }
        }
        // Wide lobes: subtract ∫ over the occluded parts of the cells of
        // L_wide(ω) (B_wide(ω) + ρd/π cos θ), L_wide from the frame's map.
        if occluded && self.wide_map.any {
            let wide_brdf: Vec<&(Sg, [f64; 3])> = brdf.iter().filter(|(m, _)| m.lambda <= self.lambda_split).collect();
            // The integrand at a node whose direction is `w` and wide lighting `light`.
            let integrand = |node: &Node, w: DVec3, light: [f64; 3]| -> [f64; 3] {
                let mut f = kd.map(|k| k * node.cos_theta());
                for (m, s) in &wide_brdf {
                    let g = m.eval(w);
                    for c in 0..3 {
                        f[c] += s[c] * g;
                    }
                }
                std::array::from_fn(|c| light[c] * f[c])
            };
            for cell in cells {
                let blocked = match terms.as_mut() {
                    // A shared frame's occluded cell: its nodes and their lighting once per frame.
                    Some(t) if cell.boundary == CellBoundary::Occluded => {
                        let key = [cell.phi[0], cell.phi[1], cell.theta[0], cell.theta[1]].map(f32::to_bits);
                        let nodes = t.occluded.entry(key).or_insert_with(|| {
                            let mut v = Vec::new();
                            occluded_nodes(cell, self.nodes, |node, wt| {
                                let w = frame.node_dir(node);
                                v.push((*node, w, wt, self.wide_map.lookup(w)));
                            });
                            v
                        });
                        let mut sum = [0.0; 3];
                        for (node, w, wt, light) in nodes.iter() {
                            counts.nodes += 1;
                            let v = integrand(node, *w, *light);
                            for k in 0..3 {
                                sum[k] += v[k] * wt;
                            }
                        }
                        sum
                    }
                    _ => occluded_integral(cell, self.nodes, |node| {
                        counts.nodes += 1;
                        let w = frame.node_dir(node);
                        integrand(node, w, self.wide_map.lookup(w))
                    }),
                };
                for c in 0..3 {
                    out[c] -= blocked[c];
                }
            }
        }
        (out.map(|v| v.max(0.0)), counts)
    }
}

/// The environment along every missed sub-sample of pixel `pixel` on its
/// aa × aa grid (box-filtered: each sub-sample weighs 1/aa²).
fn background(inp: &FrameInputs<'_>, ts: &TraceScene, pixel: u32, aa: u32, trace: bool) -> [f64; 3] {
    let cam = inp.camera;
    let w = 1.0 / (aa * aa) as f64;
    let mut out = [0.0; 3];
    for s in 0..aa * aa {
        let d = sub_sample_direction(cam, pixel, s, aa);
        if trace && hit_point(inp.scene, ts, cam.origin, d).is_some() {
            continue;
        }
        let l = inp.environment.lookup(&inp.scene.environment, d);
        for c in 0..3 {
            out[c] += w * l[c] as f64;
        }
    }
    out
}

/// The frame's shading points: the interpolation's, or (no `visibility`
/// input) the stage's own, with no cells.
pub fn frame_points<'a>(
    inp: &FrameInputs<'a>,
    ts: &TraceScene,
    sampling: Sampling,
) -> std::borrow::Cow<'a, ShadingVisibility> {
    match inp.visibility {
        Some(v) => std::borrow::Cow::Borrowed(v),
        None => std::borrow::Cow::Owned(unshadowed_points(inp, ts, sampling)),
    }
}

/// Box-filters the points' radiance into pixels and adds the environment
/// along the missed sub-samples.
pub fn resolve(
    inp: &FrameInputs<'_>,
    ts: &TraceScene,
    vis: &ShadingVisibility,
    radiance: &[[f64; 3]],
    aa: u32,
) -> Image {
    let (w, h) = (inp.camera.width, inp.camera.height);
    let mut acc = vec![[0.0f64; 3]; (w * h) as usize];
    let mut weight = vec![0.0f64; (w * h) as usize];
    // Each pixel's sub-sample grid: aa, or the finer one its points came from.
    let mut grid = vec![aa; (w * h) as usize];
    for sp in &vis.points {
        grid[sp.pixel as usize] = grid_of_weight(sp.weight);
    }
    for (sp, l) in vis.points.iter().zip(radiance) {
        let px = sp.pixel as usize;
        for k in 0..3 {
            acc[px][k] += sp.weight as f64 * l[k];
        }
        weight[px] += sp.weight as f64;
    }
    let pixels: Vec<[f32; 3]> = (0..w * h)
        .into_par_iter()
        .map(|px| {
            let (a, wt) = (acc[px as usize], weight[px as usize]);
            let bg = if wt >= 1.0 - 1e-4 { [0.0; 3] } else { background(inp, ts, px, grid[px as usize], wt > 0.0) };
            std::array::from_fn(|c| (a[c] + bg[c]) as f32)
        })
        .collect();
    Image { width: w, height: h, pixels }
}

/// Every light's H₁ row (both twins read these).
pub fn cosine_rows(lights: &[WorldLight]) -> Vec<LambdaRow> {
    lights.par_iter().map(|l| LambdaRow::new(l.lambda, crate::sg::Weight::Cosine)).collect()
}

/// Shades a frame on the CPU.
pub fn shade(inp: &FrameInputs<'_>, p: &ShadingParams) -> (Image, ShadingStats) {
    shade_with(inp, p, crate::frame::FrameReuse::Shared)
}

/// [`shade`], the per-frame terms shared within a flat face's frame or not
/// ([`crate::frame::FrameReuse`]): the same image.
pub fn shade_with(inp: &FrameInputs<'_>, p: &ShadingParams, reuse: crate::frame::FrameReuse) -> (Image, ShadingStats) {
    crate::sg::hemisphere::warm_tables();
    let ts = TraceScene::build(inp.scene);
    let vis = frame_points(inp, &ts, p.sampling());
    let lights = world_lights(inp.lighting, &inp.scene.environment);
    let shader = Shader {
        scene: inp.scene,
        wide_map: WideLightMap::build(&lights, p.lambda_split as f64),
        rows: cosine_rows(&lights),
        lights,
        table: inp.brdf.map(BrdfLookup::new),
        lambda_split: p.lambda_split as f64,
        nodes: p.quadrature as usize,
    };
    let eye = inp.camera.origin;
    let frames = crate::frame::SharedFrames::new(vis.points.iter().map(|sp| sp.normal), reuse);
    let shaded: Vec<([f64; 3], Counts)> = (0..vis.points.len())
        .into_par_iter()
        .map_init(FrameCache::default, |cache, i| {
            let sp = &vis.points[i];
            let shared = frames.id(sp.normal).map(|f| (&mut *cache, f));
            shader.shade(sp, vis.cells_of(i), eye, shared)
        })
        .collect();
    let total = shaded.iter().fold(Counts::default(), |t, (_, c)| t.add(*c));
    let radiance: Vec<[f64; 3]> = shaded.iter().map(|(l, _)| *l).collect();
    let stats = ShadingStats {
        shading_points: vis.points.len() as u64,
        lobe_pairs: total.pairs,
        culled_pairs: total.culled,
        sharp_lookups: total.sharp,
        quadrature_nodes: total.nodes,
    };
    (resolve(inp, &ts, &vis, &radiance, p.aa), stats)
}

/// Shading points with no cells, for scenes shaded without shadows.
pub fn unshadowed_points(inp: &FrameInputs<'_>, ts: &TraceScene, sampling: Sampling) -> ShadingVisibility {
    let pts = shading_points(inp.scene, ts, inp.camera, sampling);
    ShadingVisibility {
        width: inp.camera.width,
        height: inp.camera.height,
        points: pts.iter().map(|sp| sp.to_point(0, 0, false)).collect(),
        cells: vec![],
    }
}
