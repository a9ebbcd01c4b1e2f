//! Primary rays to shading points.

use crate::interpolation::highlight::Highlight;
use crate::trace::TraceScene;
use avis_pipeline::artifact::{Camera, LightingSg, PosedScene, ShadingPoint};
use glam::Vec3;
use rayon::prelude::*;

/// A point to shade.
#[derive(Clone, Copy, Debug)]
pub struct ShadingPointIn {
    /// Pixel index y·W + x.
    pub pixel: u32,
    /// Box-filter weight.
    pub weight: f32,
    /// Object.
    pub object: u32,
    /// World position.
    pub position: Vec3,
    /// Shading normal (toward the viewer for two-sided objects).
    pub normal: Vec3,
    /// Geometric normal of the hit triangle.
    pub geometric: Vec3,
    /// Texture coordinates (zero when the mesh has none).
    pub uv: [f32; 2],
    /// The variance per axis (rad²) of the mirror direction over the part of
    /// the pixel the point stands for ([`footprints`]).
    pub footprint: f32,
}

impl ShadingPointIn {
    /// The artifact's point, with its cells `first_cell..first_cell + cell_count`.
    pub fn to_point(&self, first_cell: u32, cell_count: u32, traced_own_map: bool) -> ShadingPoint {
        ShadingPoint {
            pixel: self.pixel,
            weight: self.weight,
            object: self.object,
            position: self.position,
            normal: self.normal,
            uv: self.uv,
            footprint: self.footprint,
            first_cell,
            cell_count,
            traced_own_map,
        }
    }
}

/// One primary hit: object, position, shading normal, geometric normal, uv.
type PrimaryHit = (u32, Vec3, Vec3, Vec3, [f32; 2]);

/// Below this roughness a material's tolerance (30°·α, [`share_cos`]) is
/// narrower than 5°: a pixel it splits holds a glint and is refined.
pub const GLINT_ALPHA: f32 = 1.0 / 6.0;

/// The cosine of the largest normal spread a pixel of a material of
/// roughness α may have and still be shaded once: 5°, narrowed to 30°·α
/// (at least 0.5°) for glossy materials. A sharp highlight (α = 0.1 under a
/// sun) can be smaller than a pixel; shaded at one point it is the whole
/// pixel's value, where the reference averages it over the pixel.
pub fn share_cos(alpha: f32) -> f32 {
    (30.0 * alpha).clamp(0.5, 5.0).to_radians().cos()
}

/// The closest hit along a primary ray, its normals flipped toward the viewer on two-sided objects.
pub fn hit_point(scene: &PosedScene, ts: &TraceScene, o: Vec3, d: Vec3) -> Option<PrimaryHit> {
    let h = ts.closest(o, d)?;
    let obj = &scene.objects[h.object as usize];
    let [a, b, c] = obj.indices[h.triangle as usize];
    let (u, v) = h.uv;
    let [na, nb, nc] = [a, b, c].map(|i| obj.normals[i as usize]);
    // A flat-shaded triangle (equal vertex normals) keeps that normal's
    // bits: the blend of three equal vectors varies in its last bits from
    // point to point, and a face whose points share one normal shares its
    // frame (the interpolation and shading reuse per-frame work).
    let n = if na == nb && nb == nc { na } else { na * (1.0 - u - v) + nb * u + nc * v }.normalize_or(Vec3::Y);
    let [pa, pb, pc] = [a, b, c].map(|i| obj.positions[i as usize]);
    let g = (pb - pa).cross(pc - pa).normalize_or(n);
    let (mut n, mut g) = (n, g);
    if obj.two_sided && n.dot(d) > 0.0 {
        n = -n;
        g = -g;
    }
    let n = crate::frame::facing_normal(n, g, -d);
    let uv = if obj.uvs.is_empty() {
        [0.0, 0.0]
    } else {
        let t = obj.uvs[a as usize] * (1.0 - u - v) + obj.uvs[b as usize] * u + obj.uvs[c as usize] * v;
        [t.x, t.y]
    };
    Some((h.object, o + d * h.t, n, g, uv))
}

/// How a frame's pixels are sampled (the interpolation's and, without
/// one, the shading's knobs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sampling {
    /// aa × aa primary rays per pixel.
    pub aa: u32,
    /// A pixel whose sub-samples' normals spread past this (degrees) is
    /// traced again at [`refined_aa`]² sub-samples; so is every pixel on a
    /// silhouette or between two objects (180: those alone).
    pub refine_spread_deg: f32,
    /// A pixel whose normals spread within that but past the material's
    /// tolerance is traced again at [`refined_aa`]² sub-samples where its
    /// sub-samples' prefiltered highlights differ by more than this times
    /// the sky's mean luminance ([`Highlight::contrast`]; 0: off). Reads the lighting.
    pub highlight_contrast: f32,
    /// Such a pixel shares one shading point, as one within the tolerance
    /// does, where its normals spread at most [`SHARE_SPREAD_MAX_DEG`] and
    /// its highlights' contrast is at most this (0: off, each of its aa²
    /// sub-samples is a point). Reads the lighting.
    pub share_contrast: f32,
}

/// The widest normal spread (degrees) a pixel past the material's
/// tolerance may have and share one point by its highlights' contrast
/// ([`Sampling::share_contrast`]). The highlight sees the glossy lobe
/// alone; across a crease (a box's edge, 90°) the diffuse shading and the
/// shadows change too, and such a pixel keeps its aa² points. On the
/// default scene at 160 × 120, sharing every pixel the contrast allows
/// took `default` from 2.34 % to 2.67 %, the box's edges being most of it;
/// within 10°, 20° and 30° it read 2.35, 2.37 and 2.37 %.
pub const SHARE_SPREAD_MAX_DEG: f32 = 20.0;

impl Sampling {
    /// aa² rays per pixel, only silhouettes and object borders refined.
    pub fn edges(aa: u32) -> Self {
        Sampling { aa, refine_spread_deg: 180.0, highlight_contrast: 0.0, share_contrast: 0.0 }
    }

    /// Whether the knobs are in range: aa 1..=16, the spread 0..=180°, the
    /// contrasts finite and ≥ 0.
    pub fn is_valid(&self) -> bool {
        self.check("primary rays").is_ok()
    }

    /// The sampling's knobs against the knob table's ranges (aa against
    /// `[render] aa`'s), as a params error of `stage`.
    pub fn check(&self, stage: &'static str) -> Result<(), avis_pipeline::StageError> {
        if !avis_pipeline::quality::AA_RANGE.contains(&self.aa) {
            let (lo, hi) = (avis_pipeline::quality::AA_RANGE.start(), avis_pipeline::quality::AA_RANGE.end());
            return Err(avis_pipeline::StageError::Params {
                stage,
                message: format!("aa {} is out of range {lo}..={hi}", self.aa),
            });
        }
        crate::quality::check_params(
            stage,
            &[
                ("refine_spread_deg", self.refine_spread_deg as f64),
                ("highlight_contrast", self.highlight_contrast as f64),
                ("share_contrast", self.share_contrast as f64),
            ],
        )
    }

    /// Whether the sampling reads the lighting (either highlight rule is on).
    pub fn reads_lighting(&self) -> bool {
        self.highlight_contrast > 0.0 || self.share_contrast > 0.0
    }

    /// The highlights for the frame's `lighting` placed in `scene` (None:
    /// both rules off, or no lighting given).
    pub fn highlight(&self, lighting: Option<&LightingSg>, scene: &PosedScene) -> Option<Highlight> {
        let lighting = lighting.filter(|_| self.reads_lighting())?;
        Some(Highlight::new(lighting, &scene.environment))
    }
}

/// The primary ray direction through sub-sample `s` of pixel (x, y)'s
/// n × n grid of stratum centres (the shading points and the shading's
/// environment reads share it, so a refined pixel's hits and misses
/// partition one grid).
pub fn sub_sample_direction(camera: &Camera, pixel: u32, s: u32, n: u32) -> Vec3 {
    let (x, y) = ((pixel % camera.width) as f32, (pixel / camera.width) as f32);
    let (sx, sy) = ((s % n) as f32 + 0.5, (s / n) as f32 + 0.5);
    camera.ray_direction(x + sx / n as f32, y + sy / n as f32)
}

/// Most sub-samples per side of a refined pixel (see [`shading_points`]).
pub const MAX_REFINED_AA: u32 = 8;

/// Sub-samples per side of a pixel whose aa² sub-samples do not share one
/// surface: aa + 2, at most [`MAX_REFINED_AA`] (and aa itself past it).
pub fn refined_aa(aa: u32) -> u32 {
    (aa + 2).min(MAX_REFINED_AA).max(aa)
}

/// Sub-samples per side of the grid a pixel's points came from: 1/√weight
/// (a shared pixel's one point weighs 1, a refined pixel's each 1/n²).
pub fn grid_of_weight(weight: f32) -> u32 {
    (1.0 / weight.max(1e-6).sqrt()).round() as u32
}

/// Appends a point for each hit of pixel `pixel`'s `n` × `n` grid of
/// stratum centres, each weighing 1/n².
pub fn grid_points(
    scene: &PosedScene,
    ts: &TraceScene,
    camera: &Camera,
    pixel: u32,
    n: u32,
    out: &mut Vec<ShadingPointIn>,
) {
    let grid: Vec<_> =
        (0..n * n).map(|k| hit_point(scene, ts, camera.origin, sub_sample_direction(camera, pixel, k, n))).collect();
    points_of(camera.origin, pixel, &grid, n, out);
}

/// Appends one point per hit of an `n` × `n` sub-sample grid seen from
/// `eye`, each weighing 1/n² and standing for one cell of the grid.
fn points_of(eye: Vec3, pixel: u32, hits: &[Option<PrimaryHit>], n: u32, out: &mut Vec<ShadingPointIn>) {
    let weight = 1.0 / (n * n) as f32;
    let spread = footprints(eye, hits, n);
    out.extend(hits.iter().zip(spread).filter_map(|(h, footprint)| {
        h.map(|(object, position, normal, geometric, uv)| ShadingPointIn {
            pixel,
            weight,
            object,
            position,
            normal,
            geometric,
            uv,
            footprint,
        })
    }));
}

/// The mirror direction of a hit seen from `eye`.
fn mirror(eye: Vec3, hit: &PrimaryHit) -> Vec3 {
    let (p, n) = (hit.1, hit.2);
    let v = (eye - p).normalize_or(n);
    (2.0 * n.dot(v) * n - v).normalize_or(n)
}

/// The largest turn of the normal between two neighbouring sub-samples
/// that [`footprints`] reads as one smooth surface: past it the step
/// crosses a crease (a box's edge) or a fold, where the mirror direction
/// jumps rather than spreads (widening a box's lobes by its 90° edge
/// darkened corpus seed 17's edges by a quarter).
pub const FOOTPRINT_MAX_TURN_DEG: f32 = 20.0;

/// Per cell of an `n` × `n` grid of sub-sample `hits` (row-major), the
/// variance per axis (rad²) of the mirror direction over the cell: each
/// axis's step of the mirror direction to the next sub-sample on the same
/// object and smooth surface ([`FOOTPRINT_MAX_TURN_DEG`]; or the previous
/// one), that step's square over 12 (a direction
/// spread uniformly over a step s has variance s²/12), the two axes
/// averaged; an axis with no neighbour on the object takes the other's, a
/// cell with neither 0. Both the view's change across the cell (a flat
/// mirror) and the normal's (a curved one) are in it.
///
/// The shading widens a glossy lobe by it ([`widen`]): a sharp highlight
/// smaller than the cell (a sun in a near-mirror sphere) is then spread
/// over the cells it falls between with its energy kept, where a point
/// sampled at the cell's centre either hits it, the whole cell at its peak,
/// or misses it (corpus seed 07, a sun glint: 44.0 where the reference
/// reads 63.6).
pub fn footprints(eye: Vec3, hits: &[Option<PrimaryHit>], n: u32) -> Vec<f32> {
    let n = n as usize;
    let smooth = FOOTPRINT_MAX_TURN_DEG.to_radians().cos();
    let dirs: Vec<Option<(u32, Vec3, Vec3)>> =
        hits.iter().map(|h| h.as_ref().map(|h| (h.0, h.2, mirror(eye, h)))).collect();
    let step = |k: usize, a: Option<usize>, b: Option<usize>| -> Option<f32> {
        let (obj, n, r) = dirs[k]?;
        let other = |j: Option<usize>| {
            j.and_then(|j| dirs[j]).filter(|d| d.0 == obj && d.1.dot(n) >= smooth).map(|d| (d.2 - r).length_squared())
        };
        other(a).or_else(|| other(b))
    };
    (0..n * n)
        .map(|k| {
            let (x, y) = (k % n, k / n);
            let dx = step(k, (x + 1 < n).then(|| k + 1), x.checked_sub(1).map(|_| k - 1));
            let dy = step(k, (y + 1 < n).then(|| k + n), y.checked_sub(1).map(|_| k - n));
            let s2 = match (dx, dy) {
                (Some(a), Some(b)) => 0.5 * (a + b),
                (Some(a), None) | (None, Some(a)) => a,
                (None, None) => 0.0,
            };
            s2 / 12.0
        })
        .collect()
}

/// A lobe of sharpness `lambda` and amplitude `mu` convolved with a
/// Gaussian spread of its axis of variance `footprint` per axis (rad²):
/// the variances add, 1/λ' = 1/λ + σ², and μ' = μ λ'/λ keeps the lobe's
/// energy (2πμ/λ for the sharp lobes this changes: a lobe of λ ≤ 1/σ² is
/// widened by at most a factor 2 in width, and for λ σ² ≪ 1, the wide
/// lobes, by nothing that matters). The Gaussian stands for a spread that
/// is really a cell's box: on a near-mirror sphere's glint at aa 2 the
/// widened points read 14 % (relative RMSE over the glint's pixels)
/// against 66 % unwidened, and keep its energy within 2 % of a 16 × 16
/// brute force (`cargo test -p avis-tests --test shading glint`, held at
/// 0.4 × and 5 %).
pub fn widen(lambda: f64, mu: f64, footprint: f64) -> (f64, f64) {
    if footprint <= 0.0 {
        return (lambda, mu);
    }
    let wide = lambda / (1.0 + lambda * footprint);
    (wide, mu * wide / lambda)
}

/// The shading points of an image (pixels in row order): one per pixel
/// whose aa² sub-samples share a surface (one object, normals within the
/// material's tolerance, [`share_cos`]) and whose corners see that object
/// too ([`Corners`]), otherwise one per hit of a finer
/// grid of [`refined_aa`]² sub-samples. The finer grid is where a pixel's
/// value varies within it: a silhouette, a contact, a sun glint on a glossy
/// curve (glossy_park, α = 0.1: 6.7 % at aa 2, 3.6 % refined), Suzanne's
/// ears and eyes under studio.hdr (glossy_studio at 96 × 72: 7.6 → 6.8 %).
/// With [`Sampling::highlight_contrast`] or [`Sampling::share_contrast`]
/// on, `lighting` (the SG fit) also decides which spread pixels are refined
/// and which share one point ([`Highlight::contrast`]).
pub fn shading_points(
    scene: &PosedScene,
    ts: &TraceScene,
    camera: &Camera,
    s: Sampling,
    lighting: Option<&LightingSg>,
) -> Vec<ShadingPointIn> {
    shading_points_until(scene, ts, camera, s, lighting, &|| false).expect("never stopped")
}

/// [`shading_points`], giving up (None) once `stop` returns true: each row
/// of pixels checks it before its rays. `stop` must stay true once it is.
pub fn shading_points_until(
    scene: &PosedScene,
    ts: &TraceScene,
    camera: &Camera,
    s: Sampling,
    lighting: Option<&LightingSg>,
    stop: &(dyn Fn() -> bool + Sync),
) -> Option<Vec<ShadingPointIn>> {
    let (w, h) = (camera.width, camera.height);
    let refine_cos = s.refine_spread_deg.to_radians().cos();
    let highlight = s.highlight(lighting, scene);
    let corners = Corners::trace(scene, ts, camera);
    let rule = Rule {
        aa: s.aa,
        corners: &corners,
        refine_cos,
        highlight: highlight.as_ref(),
        refine_contrast: s.highlight_contrast,
        share_contrast: s.share_contrast,
        share_spread_cos: SHARE_SPREAD_MAX_DEG.to_radians().cos(),
    };
    // Row by row on rayon's threads, each row's points appended to one
    // list and its hits to one reused buffer (a list per pixel made the
    // two threads contend for the allocator); the rows in order, with
    // which pixels' aa² sub-samples all missed.
    let rows: Vec<(Vec<ShadingPointIn>, Vec<bool>)> = (0..h)
        .into_par_iter()
        .map_init(Vec::new, |hits, y| {
            let mut out = Vec::new();
            if stop() {
                return (out, Vec::new()); // thrown away below
            }
            let missed = (y * w..(y + 1) * w)
                .map(|pixel| !pixel_points(scene, ts, camera, &rule, pixel, hits, &mut out))
                .collect();
            (out, missed)
        })
        .collect();
    if stop() {
        return None;
    }
    let fine = refined_aa(s.aa);
    if fine == s.aa {
        return Some(rows.into_iter().flat_map(|(points, _)| points).collect());
    }
    // A pixel whose stratum centres all missed beside one whose did not
    // may still hold an edge they stepped over (the floor's far edge
    // covering a pixel's lower fifth, a thin ear): it is traced again at
    // the refined grid, its hits points of weight 1/(aa + 2)² and its
    // misses the environment on the same grid. glossy_studio at 96 × 72:
    // a fifth of the squared error over all pixels sat in such pixels.
    // Where a ray through one of its corners sees an object, the object
    // does reach into it, by a sliver the (aa + 2)² centres can still step
    // over (a bright floor's far edge under an eighth of the pixel, corpus
    // seed 03): it is traced at MAX_REFINED_AA², which resolves a sixty-
    // fourth of it.
    let missed: Vec<bool> = rows.iter().flat_map(|(_, m)| m.iter().copied()).collect();
    let beside_a_hit = |pixel: u32| {
        let (x, y) = ((pixel % w) as i64, (pixel / w) as i64);
        (-1..=1i64).any(|dy| {
            (-1..=1i64).any(|dx| {
                let (u, v) = (x + dx, y + dy);
                (0..w as i64).contains(&u) && (0..h as i64).contains(&v) && !missed[(v * w as i64 + u) as usize]
            })
        })
    };
    let points: Vec<ShadingPointIn> = rows
        .into_par_iter()
        .enumerate()
        .map(|(y, (points, _))| {
            let row = y as u32 * w..(y as u32 + 1) * w;
            let mut extra = Vec::new();
            if !stop() {
                for pixel in row.filter(|&p| missed[p as usize] && beside_a_hit(p)) {
                    let n = if corners.any_sees(pixel) { MAX_REFINED_AA.max(fine) } else { fine };
                    grid_points(scene, ts, camera, pixel, n, &mut extra);
                }
            }
            merge_by_pixel(points, extra)
        })
        .flatten()
        .collect();
    (!stop()).then_some(points)
}

/// Two lists of points, each grouped by ascending pixel, as one (no pixel is in both).
fn merge_by_pixel(a: Vec<ShadingPointIn>, b: Vec<ShadingPointIn>) -> Vec<ShadingPointIn> {
    if b.is_empty() {
        return a;
    }
    let mut out = Vec::with_capacity(a.len() + b.len());
    let (mut a, mut b) = (a.into_iter().peekable(), b.into_iter().peekable());
    loop {
        let take_a = match (a.peek(), b.peek()) {
            (Some(p), Some(q)) => p.pixel < q.pixel,
            (Some(_), None) => true,
            (None, Some(_)) => false,
            (None, None) => return out,
        };
        out.push(if take_a { a.next() } else { b.next() }.expect("peeked"));
    }
}

/// The object the ray through each pixel corner hits first (None: a miss):
/// one ray per pixel more than the stratum centres, shared by the four
/// pixels at each corner.
pub struct Corners {
    /// Pixels per row (corners per row less one).
    width: u32,
    /// (W + 1) × (H + 1) corners, row by row.
    objects: Vec<Option<u32>>,
}

impl Corners {
    /// The corners of `camera`'s image.
    pub fn trace(scene: &PosedScene, ts: &TraceScene, camera: &Camera) -> Self {
        let (w, h) = (camera.width + 1, camera.height + 1);
        let objects = (0..w * h)
            .into_par_iter()
            .map(|k| {
                let d = camera.ray_direction((k % w) as f32, (k / w) as f32);
                hit_point(scene, ts, camera.origin, d).map(|q| q.0)
            })
            .collect();
        Corners { width: camera.width, objects }
    }

    /// Whether a corner of `pixel` sees an object.
    pub fn any_sees(&self, pixel: u32) -> bool {
        self.corners_of(pixel).iter().any(|c| c.is_some())
    }

    /// What the four corners of `pixel` see.
    fn corners_of(&self, pixel: u32) -> [Option<u32>; 4] {
        let (x, y) = (pixel % self.width, pixel / self.width);
        let stride = self.width + 1;
        [(x, y), (x + 1, y), (x, y + 1), (x + 1, y + 1)].map(|(cx, cy)| self.objects[(cy * stride + cx) as usize])
    }

    /// Whether all four corners of `pixel` see object `obj`.
    pub fn all_see(&self, pixel: u32, obj: u32) -> bool {
        self.corners_of(pixel).iter().all(|&c| c == Some(obj))
    }
}

/// How [`pixel_points`] decides: aa, the cosine of
/// [`Sampling::refine_spread_deg`], the highlights (None: both rules off)
/// and the two rules' contrasts (0: that rule off).
struct Rule<'a> {
    aa: u32,
    /// What the ray through each pixel corner hits first.
    corners: &'a Corners,
    refine_cos: f32,
    highlight: Option<&'a Highlight>,
    refine_contrast: f32,
    share_contrast: f32,
    /// cos [`SHARE_SPREAD_MAX_DEG`].
    share_spread_cos: f32,
}

/// What a spread pixel's highlights ask for.
#[derive(Clone, Copy, PartialEq)]
enum Spread {
    /// (aa + 2)² sub-samples: the highlight varies past `highlight_contrast`.
    Refine,
    /// One point: it varies at most `share_contrast`.
    Share,
    /// Its aa² sub-samples.
    SubSamples,
}

impl Rule<'_> {
    /// What a spread pixel's sub-sample hits (all on one object) ask for by
    /// the contrast of the highlights they see from `eye`; `share_spread`:
    /// whether their normals spread within [`SHARE_SPREAD_MAX_DEG`] (else
    /// the pixel cannot share).
    fn by_highlight(&self, scene: &PosedScene, eye: Vec3, hits: &[Option<PrimaryHit>], share_spread: bool) -> Spread {
        // Neither rule can act: no highlight to evaluate.
        let can_share = share_spread && self.share_contrast > 0.0;
        let Some(h) = self.highlight.filter(|_| self.refine_contrast > 0.0 || can_share) else {
            return Spread::SubSamples;
        };
        let values = hits.iter().flatten().map(|hit| {
            let obj = &scene.objects[hit.0 as usize];
            let brdf = scene.materials[obj.material as usize].eval(hit.4, &scene.textures);
            let rho_s = (brdf.rho_s[0] + brdf.rho_s[1] + brdf.rho_s[2]) / 3.0;
            rho_s * h.prefiltered(mirror(eye, hit), brdf.alpha)
        });
        let contrast = h.contrast(values);
        if self.refine_contrast > 0.0 && contrast > self.refine_contrast {
            Spread::Refine
        } else if can_share && contrast <= self.share_contrast {
            Spread::Share
        } else {
            Spread::SubSamples
        }
    }
}

/// The one point of a pixel whose sub-sample `hits` (all on one object)
/// share a surface. It must lie on the surface: the mean of the hits lies
/// inside a convex surface (and a ray from there is blocked by the surface
/// itself). The pixel-centre ray's hit is used, or, should it land on
/// another object, the sub-sample hit nearest the mean. `hits` is the
/// pixel's aa × aa grid.
fn one_point(
    scene: &PosedScene,
    ts: &TraceScene,
    camera: &Camera,
    pixel: u32,
    aa: u32,
    hits: &[Option<PrimaryHit>],
) -> ShadingPointIn {
    let obj = hits.iter().flatten().next().expect("shared pixels have hits").0;
    let mean = hits.iter().flatten().fold(Vec3::ZERO, |a, q| a + q.1) / hits.len() as f32;
    let centre = hit_point(scene, ts, camera.origin, sub_sample_direction(camera, pixel, 0, 1)).filter(|c| c.0 == obj);
    let at = centre.unwrap_or_else(|| {
        *hits
            .iter()
            .flatten()
            .min_by(|a, b| (a.1 - mean).length_squared().total_cmp(&(b.1 - mean).length_squared()))
            .expect("shared pixels have hits")
    });
    // The point stands for the whole pixel, aa grid steps a side.
    let spread = footprints(camera.origin, hits, aa);
    let footprint = (aa * aa) as f32 * spread.iter().sum::<f32>() / spread.len() as f32;
    ShadingPointIn {
        pixel,
        weight: 1.0,
        object: obj,
        position: at.1,
        normal: at.2,
        geometric: at.3,
        uv: at.4,
        footprint,
    }
}

/// How far a pixel's sub-samples' materials may differ and still be shaded
/// at one point: ρd and ρs per channel by this share of the largest
/// ρd + ρs among them, α by a ratio of 1 + this. A textured material's
/// edge inside a pixel (a checker of near-mirror and rough squares, an
/// albedo's stripe or seam) is a pixel whose value varies within it, as a
/// silhouette is: shaded at its one centre it takes one square's value
/// where the reference averages both (corpus seed 13, an α checker at
/// 96 × 72: 12.0 % shared, 3.3 % with such pixels traced at (aa + 2)²).
/// Sharing where the centre's ρ is merely the sub-samples' mean (a linear
/// albedo gradient) read worse on the corpus's textured floors (13, 14,
/// 20: 4.5, 3.4, 6.6 % against 3.3, 2.8, 5.6 %): one point also misses
/// what the shadows do within the pixel.
pub const MATERIAL_TOLERANCE: f32 = 0.05;

/// The smallest α among a pixel's sub-sample `hits` (the sharpest lobe
/// sets the normal tolerance, [`share_cos`]) and whether their materials
/// differ past [`MATERIAL_TOLERANCE`].
fn material_spread(scene: &PosedScene, hits: &[Option<PrimaryHit>]) -> (f32, bool) {
    let (mut lo, mut hi) = ([f32::INFINITY; 6], [f32::NEG_INFINITY; 6]);
    let (mut amin, mut amax, mut scale) = (f32::INFINITY, 0.0f32, 0.0f32);
    for &(object, _, _, _, uv) in hits.iter().flatten() {
        let obj = &scene.objects[object as usize];
        let b = scene.materials[obj.material as usize].eval(uv, &scene.textures);
        let c = [b.rho_d[0], b.rho_d[1], b.rho_d[2], b.rho_s[0], b.rho_s[1], b.rho_s[2]];
        for k in 0..6 {
            (lo[k], hi[k]) = (lo[k].min(c[k]), hi[k].max(c[k]));
        }
        (0..3).for_each(|k| scale = scale.max(c[k] + c[k + 3]));
        (amin, amax) = (amin.min(b.alpha), amax.max(b.alpha));
    }
    let colour = (0..6).any(|k| hi[k] - lo[k] > MATERIAL_TOLERANCE * scale);
    (amin, colour || amax > amin * (1.0 + MATERIAL_TOLERANCE))
}

/// Appends pixel `pixel`'s points to `out` (see [`shading_points`]) by
/// `rule`; `hits` is a reused buffer. False when its aa² sub-samples all
/// missed (the environment alone, unless [`shading_points`] refines it).
fn pixel_points(
    scene: &PosedScene,
    ts: &TraceScene,
    camera: &Camera,
    rule: &Rule<'_>,
    pixel: u32,
    hits: &mut Vec<Option<PrimaryHit>>,
    out: &mut Vec<ShadingPointIn>,
) -> bool {
    let (aa, refine_cos) = (rule.aa, rule.refine_cos);
    hits.clear();
    hits.extend((0..aa * aa).map(|s| hit_point(scene, ts, camera.origin, sub_sample_direction(camera, pixel, s, aa))));
    let Some(first) = hits.iter().flatten().next().copied() else {
        return false; // The environment alone (`shading::cpu::resolve`).
    };
    let (alpha, texture_edge) = material_spread(scene, hits);
    let within = |cos: f32| hits.iter().all(|hh| hh.is_some_and(|q| q.0 == first.0 && q.2.dot(first.2) >= cos));
    // A silhouette can cross a pixel beyond its stratum centres (a sliver of
    // the floor behind a box's edge, under a quarter of the pixel at aa 2,
    // read 3 × too dark): the rays through its corners see it.
    let corner_edge = !rule.corners.all_see(pixel, first.0);
    if !corner_edge && !texture_edge && within(share_cos(alpha)) {
        out.push(one_point(scene, ts, camera, pixel, aa, hits));
        return true;
    }
    // The sub-samples disagree. Where the pixel straddles a silhouette or
    // two objects, where its normals spread past `refine_spread_deg`, or
    // where a glossy material's own tolerance split it (α < 1/6: a glint),
    // its value varies within it and its aa² stratum centres estimate the
    // box integral with an error of up to a quarter of the contrast at
    // aa = 2: it is traced again at (aa + 2)² sub-samples, each hit a point
    // of weight 1/(aa + 2)², the misses seeing the environment on the same
    // grid (`shading::cpu::resolve`). So is a gentle curve whose
    // sub-samples see a highlight that varies across it by more than the
    // highlight rule allows. A gentle curve (within SHARE_SPREAD_MAX_DEG)
    // whose highlight varies by at most the share rule's contrast shares
    // one point; any other gentle curve past 5° has a point per sub-sample.
    let glint = alpha < GLINT_ALPHA;
    let edge_or_spread = corner_edge
        || texture_edge
        || hits.iter().any(|hh| hh.is_none_or(|q| q.0 != first.0 || q.2.dot(first.2) < refine_cos));
    let spread = if glint || edge_or_spread {
        Spread::Refine
    } else {
        let gentle = within(rule.share_spread_cos);
        rule.by_highlight(scene, camera.origin, hits, gentle)
    };
    let fine = refined_aa(aa);
    match spread {
        Spread::Share => out.push(one_point(scene, ts, camera, pixel, aa, hits)),
        Spread::Refine if fine != aa => grid_points(scene, ts, camera, pixel, fine, out),
        Spread::Refine | Spread::SubSamples => points_of(camera.origin, pixel, hits, aa, out),
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hit on object 0 at `p` with normal `n`.
    fn hit(p: Vec3, n: Vec3) -> Option<PrimaryHit> {
        Some((0, p, n, n, [0.0; 2]))
    }

    /// On a flat mirror the mirror direction turns as the view does (a
    /// reflection is an isometry): each cell's variance is the angle
    /// between neighbouring rays squared over 12. Across a crease (a
    /// neighbour's normal 90° away) an axis takes the other axis's step.
    #[test]
    fn a_flat_mirrors_footprint_is_the_views_step() {
        let eye = Vec3::new(0.0, 2.0, 0.0);
        let ps =
            [Vec3::new(0.0, 0.0, 0.0), Vec3::new(0.1, 0.0, 0.0), Vec3::new(0.0, 0.0, 0.1), Vec3::new(0.1, 0.0, 0.1)];
        let hits: Vec<_> = ps.iter().map(|&p| hit(p, Vec3::Y)).collect();
        let f = footprints(eye, &hits, 2);
        let angle = |a: Vec3, b: Vec3| (a - eye).normalize().angle_between((b - eye).normalize());
        let want0 = 0.5 * (angle(ps[0], ps[1]).powi(2) + angle(ps[0], ps[2]).powi(2)) / 12.0;
        assert!((f[0] - want0).abs() <= 1e-3 * want0, "{} vs {want0}", f[0]);
        // Chords and angles agree to (angle)²/24 of the angle: 4e-4 here.
        let mut creased = hits.clone();
        creased[1] = hit(ps[1], Vec3::X);
        let g = footprints(eye, &creased, 2);
        let want = angle(ps[0], ps[2]).powi(2) / 12.0;
        assert!((g[0] - want).abs() <= 1e-3 * want, "{} vs {want}", g[0]);
        assert_eq!(footprints(eye, &[hit(ps[0], Vec3::Y)], 1), vec![0.0]);
    }

    /// Widening keeps μ/λ (a sharp lobe's energy) and adds the variances.
    #[test]
    fn widening_adds_variances_and_keeps_the_energy() {
        let (l, m) = widen(1e4, 3.0, 1e-4);
        assert!((1.0 / l - (1e-4 + 1e-4)).abs() < 1e-12 && (m / l - 3.0 / 1e4).abs() < 1e-12);
        assert_eq!(widen(50.0, 2.0, 0.0), (50.0, 2.0));
    }
}
