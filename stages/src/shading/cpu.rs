//! The CPU twin: every shading point in parallel (rayon), then the pixels.

use super::cells::{CellSet, EdgeBuffer, Node, PointFrame, occluded_nodes};
use super::lobes::{WideLightMap, WorldLight, hemisphere_cosine_row, hemisphere_flat, world_lights};
use super::ratio::{TermSums, point_radiance, residual_for};
use super::{ShadingParams, ShadingStats};
use crate::primary::{Sampling, grid_of_weight, hit_point, shading_points, sub_sample_direction};
use crate::sg::Sg;
use crate::sg::hemisphere::LambdaRow;
use crate::svbrdf_sg_fit::BrdfLookup;
use crate::trace::TraceScene;
use avis_pipeline::artifact::CellBoundary;
use avis_pipeline::artifact::{
    BrdfSgTable, Camera, Cell, EnvironmentMap, FitResidual, Image, LightingSg, PosedScene, ShadingPoint,
    ShadingVisibility,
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
    lookup_tolerance: f64,
    /// The lighting's residual, where the unshadowed light comes from the map ([`super::ratio`]).
    residual: Option<&'a FitResidual>,
}

/// One diffuse or specular term of a point: its unshadowed RGB and, for
/// a sharp one over a point with cells, what its visibility is read at.
#[derive(Clone, Copy, Debug)]
pub struct Term {
    /// The term's radiance with V = 1.
    pub rgb: [f64; 3],
    /// Where its visibility comes from.
    pub lookup: Lookup,
    /// Which of the point's [`TermSums`] it adds to: 0 the diffuse, 1 + m BRDF lobe m.
    pub group: u32,
}

/// Where a term's visibility comes from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Lookup {
    /// Not sharp (or no cells): V = 1 here, the wide lobes' quadrature subtracts.
    None,
    /// Sharp light `i` (a diffuse term), whose axis and λ are the light's.
    Light(u32),
    /// A sharp lobe product: its axis and λ.
    Pair {
        /// Unit world axis.
        axis: DVec3,
        /// Sharpness.
        lambda: f64,
    },
}

/// The visibility given to a sharp term the budget skips: the middle of
/// [0, 1], so its error is at most half its size.
pub const SKIPPED_VISIBILITY: f64 = 0.5;

/// Which of a point's sharp terms are too small to look up: with N sharp
/// terms and T the point's unshadowed radiance summed over RGB, a sharp
/// term whose |RGB| sum is at most ε T / N takes
/// [`SKIPPED_VISIBILITY`] instead of the edge search. The skipped terms
/// together carry at most ε T, so the point's error from skipping is at
/// most ε T / 2 (summed over RGB). A per-term rule, not a sort: the GPU
/// twin decides each term alone from the same T and N. On Suzanne a sharp
/// BRDF lobe times each of the 64 lights makes ~200 lookups per point, and
/// most products of it with a dim light far from its axis weigh nothing.
#[derive(Clone, Copy, Debug)]
pub struct SharpBudget {
    /// ε T / N.
    threshold: f64,
}

impl SharpBudget {
    /// The budget of a point's `terms` at tolerance ε.
    pub fn of(terms: &[Term], tolerance: f64) -> Self {
        let mut total = 0.0;
        let mut sharp = 0usize;
        for t in terms {
            total += t.rgb[0] + t.rgb[1] + t.rgb[2];
            sharp += usize::from(t.lookup != Lookup::None);
        }
        let threshold = if sharp == 0 { 0.0 } else { tolerance * total.max(0.0) / sharp as f64 };
        SharpBudget { threshold }
    }

    /// Whether `term`'s lookup is skipped.
    pub fn skips(&self, term: &Term) -> bool {
        self.threshold > 0.0 && term.rgb.iter().map(|x| x.abs()).sum::<f64>() <= self.threshold
    }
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
    skipped: u64,
    nodes: u64,
}

impl Counts {
    fn add(self, o: Counts) -> Counts {
        Counts {
            pairs: self.pairs + o.pairs,
            culled: self.culled + o.culled,
            sharp: self.sharp + o.sharp,
            skipped: self.skipped + o.skipped,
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
    let mut buffers = SetupBuffers::default();
    let (n, kd) = point_setup_into(scene, table, sp, eye, &mut buffers)?;
    Some(PointSetup { n, kd, brdf: buffers.brdf })
}

/// Buffers a thread reuses from point to point for [`point_setup_into`].
#[derive(Default)]
pub struct SetupBuffers {
    /// The table's lobes at the point's (α, θo).
    lobes: Vec<avis_pipeline::artifact::BrdfLobe>,
    /// [`PointSetup::brdf`].
    pub brdf: Vec<(Sg, [f64; 3])>,
}

/// [`point_setup`] with the BRDF lobes in `buffers.brdf`: the normal and
/// ρd/π, None when the point faces away.
pub fn point_setup_into(
    scene: &PosedScene,
    table: Option<&BrdfLookup<'_>>,
    sp: &ShadingPoint,
    eye: Vec3,
    buffers: &mut SetupBuffers,
) -> Option<(DVec3, [f64; 3])> {
    buffers.brdf.clear();
    let n = sp.normal.as_dvec3().normalize();
    let wo = (eye - sp.position).as_dvec3().normalize_or(n);
    if n.dot(wo) <= 0.0 {
        return None;
    }
    let obj = &scene.objects[sp.object as usize];
    let params = scene.materials[obj.material as usize].eval(sp.uv, &scene.textures);
    let kd: [f64; 3] = params.rho_d.map(|r| r as f64 / PI);
    if let Some(t) = table
        && params.rho_s.iter().any(|&s| s > 0.0)
    {
        t.world_lobes_into(&params, n, wo, &mut buffers.lobes, &mut buffers.brdf);
        // Over the point's share of its pixel the mirror direction spreads: the
        // lobes are that spread's convolution (`primary::footprints`).
        for (sg, _) in &mut buffers.brdf {
            (sg.lambda, sg.mu) = crate::primary::widen(sg.lambda, sg.mu, sp.footprint as f64);
        }
    }
    Some((n, kd))
}

/// What one thread reuses from point to point: the terms and the setup's buffers.
#[derive(Default)]
struct Scratch {
    terms: Vec<Term>,
    setup: SetupBuffers,
    edges: EdgeBuffer,
    sums: Vec<TermSums>,
    corrections: Vec<[f64; 3]>,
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
        scratch: &mut Scratch,
    ) -> ([f64; 3], Counts) {
        let mut counts = Counts::default();
        let Scratch { terms, setup, edges, sums, corrections: corr } = scratch;
        let Some((n, kd)) = point_setup_into(self.scene, self.table.as_ref(), sp, eye, setup) else {
            return ([0.0; 3], counts);
        };
        let brdf = &setup.brdf;
        let occluded = !cells.is_empty();
        let frame = PointFrame::new(sp.normal.normalize_or(Vec3::Y));
        let mut frame_terms =
            shared.map(|(cache, f)| &mut *cache.entry(f).or_insert_with(|| self.frame_terms(n, &frame)));
        let mut set = CellSet::new(cells, edges);
        // The diffuse and specular terms unshadowed first, each with its
        // lookup if it is sharp; then the lookups, but for the sharp terms too
        // small to matter ([`SharpBudget`]); then the sums in the terms' order.
        terms.clear();
        // Diffuse: ρd/π Σ_l ∫_H G_l (n·ω) dω, sharp lights shadowed at their axis.
        if kd.iter().any(|&k| k > 0.0) {
            for (i, (l, row)) in self.lights.iter().zip(&self.rows).enumerate() {
                let h = match &frame_terms {
                    Some(t) => t.diffuse[i],
                    None => hemisphere_cosine_row(row, n.dot(l.axis)),
                };
                let sharp = occluded && l.lambda > self.lambda_split && h != 0.0;
                let lookup = if sharp { Lookup::Light(i as u32) } else { Lookup::None };
                terms.push(Term { rgb: std::array::from_fn(|c| kd[c] * l.mu[c] * h), lookup, group: 0 });
            }
        }
        // Specular: Σ_l Σ_m ∫_H G_l G_m dω (the BRDF lobes carry f·cos).
        for (k, (m, s)) in brdf.iter().enumerate() {
            for l in &self.lights {
                let (axis, lambda, log_scale) = crate::sg::product(l.axis, l.lambda, m.axis, m.lambda);
                if log_scale < CULL_LOG_SCALE {
                    counts.culled += 1;
                    continue;
                }
                counts.pairs += 1;
                let h = m.mu * log_scale.exp() * hemisphere_flat(lambda, n.dot(axis));
                let sharp = occluded && (l.lambda > self.lambda_split || m.lambda > self.lambda_split) && h != 0.0;
                let lookup = if sharp { Lookup::Pair { axis, lambda } } else { Lookup::None };
                let group = 1 + k as u32;
                terms.push(Term { rgb: std::array::from_fn(|c| s[c] * l.mu[c] * h), lookup, group });
            }
        }
        let budget = SharpBudget::of(terms, self.lookup_tolerance);
        sums.clear();
        sums.resize(1 + brdf.len(), TermSums::default());
        for term in terms.iter() {
            let v = match term.lookup {
                Lookup::None => 1.0,
                Lookup::Light(i) => {
                    let l = &self.lights[i as usize];
                    // A shared frame has the light's (φ, θ) already.
                    let cached = frame_terms.as_ref().map(|t| t.angles[i as usize]);
                    let theta = cached.map_or_else(|| frame.theta_of(l.axis), |a| a.1);
                    let phi = || cached.map_or_else(|| frame.phi_of(l.axis), |a| a.0);
                    sharp_visibility(&mut set, &budget, term, theta, phi, l.lambda, &mut counts)
                }
                Lookup::Pair { axis, lambda } => {
                    let phi = || frame.phi_of(axis);
                    sharp_visibility(&mut set, &budget, term, frame.theta_of(axis), phi, lambda, &mut counts)
                }
            };
            sums[term.group as usize].add(term.rgb, v);
        }
        // Wide lobes: subtract ∫ over the occluded parts of the cells of
        // L_wide(ω) (B_wide(ω) + ρd/π cos θ), L_wide from the frame's map,
        // from each term's shadowed sum.
        if occluded && self.wide_map.any {
            let wide = |k: usize| brdf[k].0.lambda <= self.lambda_split;
            // The integrand at a node whose direction is `w` and wide lighting
            // `light`, weighted by `wt`, taken from the terms' sums.
            let block = |sums: &mut [TermSums], node: &Node, w: DVec3, light: [f64; 3], wt: f64| {
                let cos = node.cos_theta();
                sums[0].block(std::array::from_fn(|c| light[c] * kd[c] * cos * wt));
                for (k, (m, s)) in brdf.iter().enumerate() {
                    if wide(k) {
                        let g = m.eval(w);
                        sums[1 + k].block(std::array::from_fn(|c| light[c] * s[c] * g * wt));
                    }
                }
            };
            for cell in cells {
                match frame_terms.as_mut() {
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
                        for (node, w, wt, light) in nodes.iter() {
                            counts.nodes += 1;
                            block(sums, node, *w, *light, *wt);
                        }
                    }
                    _ => occluded_nodes(cell, self.nodes, |node, wt| {
                        counts.nodes += 1;
                        let w = frame.node_dir(node);
                        block(sums, node, w, self.wide_map.lookup(w), wt);
                    }),
                };
            }
        }
        let out = point_radiance(self.residual, &self.scene.environment, n, kd, brdf, sums, corr);
        (out.map(|v| v.max(0.0)), counts)
    }
}

/// The visibility of sharp term `term` whose axis is at θ (φ on demand):
/// exactly 1 where no cell is within its reach, ½ where the budget skips
/// it, else the edge search ([`CellSet::visibility_at`]).
fn sharp_visibility(
    set: &mut CellSet<'_>,
    budget: &SharpBudget,
    term: &Term,
    theta: f64,
    phi: impl FnOnce() -> f64,
    lambda: f64,
    counts: &mut Counts,
) -> f64 {
    let sqrt_l = lambda.sqrt();
    if set.clear_of_cells(theta, sqrt_l) {
        counts.sharp += 1;
        return 1.0;
    }
    if budget.skips(term) {
        counts.skipped += 1;
        return SKIPPED_VISIBILITY;
    }
    counts.sharp += 1;
    set.visibility_at_root(phi(), theta, sqrt_l)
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
    shade_until(inp, p, reuse, &|| false).expect("never stopped")
}

/// [`shade_with`], giving up (None) once `stop` returns true: every point
/// checks it before its work, so a cancelled frame ends within one point
/// per thread. `stop` must stay true once it is.
pub fn shade_until(
    inp: &FrameInputs<'_>,
    p: &ShadingParams,
    reuse: crate::frame::FrameReuse,
    stop: &(dyn Fn() -> bool + Sync),
) -> Option<(Image, ShadingStats)> {
    crate::sg::hemisphere::warm_tables();
    let ts = TraceScene::shared(inp.scene);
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
        lookup_tolerance: p.lookup_tolerance as f64,
        residual: residual_for(p, inp.lighting),
    };
    let eye = inp.camera.origin;
    let frames = crate::frame::SharedFrames::new(vis.points.iter().map(|sp| sp.normal), reuse);
    let shaded: Vec<([f64; 3], Counts)> = (0..vis.points.len())
        .into_par_iter()
        .map_init(
            || (FrameCache::default(), Scratch::default()),
            |(cache, scratch), i| {
                if stop() {
                    return ([0.0; 3], Counts::default()); // thrown away below
                }
                let sp = &vis.points[i];
                let shared = frames.id(sp.normal).map(|f| (&mut *cache, f));
                shader.shade(sp, vis.cells_of(i), eye, shared, scratch)
            },
        )
        .collect();
    if stop() {
        return None;
    }
    let total = shaded.iter().fold(Counts::default(), |t, (_, c)| t.add(*c));
    let radiance: Vec<[f64; 3]> = shaded.iter().map(|(l, _)| *l).collect();
    let stats = ShadingStats {
        shading_points: vis.points.len() as u64,
        lobe_pairs: total.pairs,
        culled_pairs: total.culled,
        sharp_lookups: total.sharp,
        skipped_lookups: total.skipped,
        quadrature_nodes: total.nodes,
    };
    Some((resolve(inp, &ts, &vis, &radiance, p.aa), stats))
}

/// Shading points with no cells, for scenes shaded without shadows.
pub fn unshadowed_points(inp: &FrameInputs<'_>, ts: &TraceScene, sampling: Sampling) -> ShadingVisibility {
    let pts = shading_points(inp.scene, ts, inp.camera, sampling, Some(inp.lighting));
    ShadingVisibility {
        width: inp.camera.width,
        height: inp.camera.height,
        points: pts.iter().map(|sp| sp.to_point(0, 0, false)).collect(),
        cells: vec![],
    }
}
