//! `svbrdf_sg_fit` (stage 2): the GGX specular lobe times the cosine as M
//! positive SGs and one negative horizon lobe, tabulated over α
//! (log-spaced, 1e-3 to 1) and θo, and the per-point lookup that turns a
//! point's (α, ρs, Fresnel, n, ωo) into world lobes.
//!
//! Wang 2009 fits the NDF with SGs, warps them into the reflected direction
//! and evaluates F·G·cos at the lobe centre; past θo = 60° that errs by
//! 30–90 % even at α = 0.1 (ARCHITECTURE §3 note 2). Here each (α, θo) entry is
//! fitted to f·cos itself ([`fit`]), so G, the cosine and the off-specular
//! shift of the lobe are all in the fit, with the energy ∫ f·cos dω as one
//! of the fit's residuals (energy is what a glossy highlight must not lose)
//! and a negative lobe that lets a broad lobe fall to zero at the horizon.
//! Each entry records the relative L2 error of f·cos and the error of its
//! energy, which is then made exact by scaling the amplitudes.
//!
//! Lookup interpolates each lobe's axis angle and ln λ bilinearly in
//! (ln α, θo), and its mass over the hemisphere linearly, so it keeps the
//! blended energy of the four entries. That blend is a fit only where a
//! slot holds the same lobe in all four entries, so the table is fitted by
//! continuation in α and θo, the lobes keep their slots
//! ([`fit::fit_table`]; the horizon lobe last), and the entries are then
//! refined for the lookup between them ([`joint`]):
//! `avis fit-brdf` reports the error midway between entries beside the
//! entries' own.

pub mod embedded;
pub mod fit;
pub mod joint;

use crate::sg::{Sg, Weight, hemisphere_integral_per_row};
use avis_pipeline::artifact::{BrdfLobe, BrdfParams, BrdfSgTable, Fresnel};
use avis_pipeline::{Inputs, RunContext, Slot, Stage, StageError};
use glam::DVec3;
use serde::{Deserialize, Serialize};

/// Params of the BRDF fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BrdfFitParams {
    /// M, positive lobes per entry (1 to 4).
    pub lobes: u32,
    /// Entries in α (log-spaced over [1e-3, 1]).
    pub n_alpha: u32,
    /// Entries in θo (uniform over [0, 87°]).
    pub n_theta: u32,
    /// Quadrature points per axis of the half-vector grid.
    pub samples: u32,
    /// Adds one negative lobe per entry, its axis free in the plane of n and
    /// ωo (usually under the horizon): f·cos of a broad lobe falls linearly
    /// to zero at the horizon, which no sum of positive SGs can follow
    /// (α = 1: relative L2 error 0.14 without it, under 0.01 with it).
    #[serde(default = "yes")]
    pub horizon_lobe: bool,
}

fn yes() -> bool {
    true
}

impl BrdfFitParams {
    /// The knobs' params: M = `brdf_lobes` over `brdf_alpha_entries` × `brdf_theta_entries`.
    pub fn from_quality(q: &avis_pipeline::quality::Quality) -> Self {
        BrdfFitParams {
            lobes: q.brdf_lobes,
            n_alpha: q.brdf_alpha_entries,
            n_theta: q.brdf_theta_entries,
            ..Default::default()
        }
    }
}

impl Default for BrdfFitParams {
    fn default() -> Self {
        BrdfFitParams { lobes: 4, n_alpha: 16, n_theta: 12, samples: 32, horizon_lobe: true }
    }
}

/// Largest θo in the table; beyond it the last entry's lobes are used, their
/// energy scaled to the exact lobe's ([`GRAZING_DEG`]).
pub const THETA_O_MAX: f64 = 87.0 * std::f64::consts::PI / 180.0;

/// θo (degrees) past [`THETA_O_MAX`] where a lookup knows the exact energy
/// of each α entry relative to its 87° entry's; between them it
/// interpolates linearly, and holds the last past it. Without it a view
/// at 89° got the 87° entry's energy.
pub const GRAZING_DEG: [f64; 5] = [87.0, 88.0, 89.0, 89.5, 89.8];

/// Quadrature points per axis of those energies (the fit's default).
const GRAZING_SAMPLES: u32 = 32;

/// Steps per cell, in ln α and in θo, of the grid on which a lookup knows
/// the exact energy ∫ f·cos dω between entries. The blend of the four
/// entries' exact energies errs by up to −1.6 % between α entries (α 0.5,
/// θo 8°) and −2.3 % between θo entries (α 0.025, θo 83°) on the 16 × 12
/// table, always too dark at its worst; interpolating on a grid of a
/// quarter of a cell's steps takes that to the bound
/// `tests/tests/brdf_fit.rs` holds.
pub const ENERGY_STEPS: usize = 4;

/// The stage (no inputs: the table depends on its params only).
pub struct SvbrdfSgFit;

impl Stage for SvbrdfSgFit {
    type Params = BrdfFitParams;
    type Output = BrdfSgTable;
    const NAME: &'static str = "svbrdf_sg_fit";
    // 3: continuation in α and θo, lobes kept in their slots (lookups between entries).
    // 4: the entries refined jointly for the lookup between them.
    const VERSION: u32 = 4;
    const INPUTS: &'static [Slot] = &[];

    fn run_cpu(p: &BrdfFitParams, _inputs: &Inputs<'_>, ctx: &RunContext) -> Result<BrdfSgTable, StageError> {
        crate::quality::check_params(
            Self::NAME,
            &[
                ("brdf_lobes", p.lobes as f64),
                ("brdf_alpha_entries", p.n_alpha as f64),
                ("brdf_theta_entries", p.n_theta as f64),
            ],
        )?;
        if p.samples < 8 {
            return Err(StageError::Params {
                stage: Self::NAME,
                message: format!("samples {} must be ≥ 8", p.samples),
            });
        }
        let (table, shipped) = embedded::table_for(p);
        ctx.record("entries", table.entries.len() as f64);
        // 1: the table shipped with the binary for these params ([`embedded`]), 0: fitted now.
        ctx.record("embedded", f64::from(u8::from(shipped)));
        Ok(table.into_owned())
    }
}

/// A lobe whose mass in an entry is under this fraction of the same slot's
/// largest among the four entries a lookup blends has a proportionally
/// smaller say in the blended lobe's axis and λ ([`BrdfLookup::lobes_at`]).
const MASSLESS: f64 = 0.1;

fn bracket(grid: &[f32], x: f64) -> (usize, f64) {
    let n = grid.len();
    if x <= grid[0] as f64 {
        return (0, 0.0);
    }
    if x >= grid[n - 1] as f64 {
        return (n - 2, 1.0);
    }
    let i = grid.iter().position(|&g| g as f64 > x).unwrap_or(n - 1) - 1;
    (i, (x - grid[i] as f64) / (grid[i + 1] - grid[i]) as f64)
}

/// ∫ f·cos dω of stored lobes, by the closed form the shading uses.
fn energy(lobes: &[BrdfLobe]) -> f64 {
    lobes
        .iter()
        .map(|l| l.amplitude as f64 * hemisphere_integral_per_row(l.sharpness as f64, l.axis.z as f64, Weight::Flat))
        .sum()
}

/// A table ready for per-point lookups: the ln α grid, every entry's
/// energy and every lobe's blended coordinates computed once. A lookup
/// blends four entries' energies; computing them per call made it 5.6 µs,
/// a tenth of the default scene's shading. The coordinates (axis angle,
/// ln λ, ln |a|) were 40 logarithms and 20 atan2 per glossy point.
pub struct BrdfLookup<'a> {
    /// The table.
    pub table: &'a BrdfSgTable,
    ln_alphas: Vec<f32>,
    energies: Vec<f64>,
    /// Per entry, per lobe: what [`BrdfLookup::lobes_at`] blends.
    coords: Vec<Vec<LobeCoords>>,
    /// Per α entry, the exact energy at each of [`GRAZING_DEG`] over its
    /// energy at the first: computed at the first lookup past
    /// [`THETA_O_MAX`] that needs the row (five quadratures), so that a
    /// lookup made for a few points (the inspector's, per repaint) pays
    /// nothing for it.
    grazing: Vec<std::sync::OnceLock<[f64; GRAZING_DEG.len()]>>,
    /// Per α interval, the exact energy on its [`ENERGY_STEPS`]-finer grid
    /// ((S + 1) α rows × ((nθ − 1) S + 1) θo), computed at the first lookup
    /// inside the interval (225 quadratures for the 16 × 12 table) for the
    /// reason of `grazing`.
    fine: Vec<std::sync::OnceLock<Vec<f64>>>,
}

/// A stored lobe as [`BrdfLookup::lobes_at`] blends it: its axis angle from
/// +Z toward +X, ln λ (λ at least 1e-6), the sign of a and its mass
/// |a| ∫_H² G dω over the upper hemisphere, where the shading sees it (the
/// fit may park a massive negative lobe under the horizon, where it does
/// nothing).
#[derive(Clone, Copy, Debug)]
pub(crate) struct LobeCoords {
    beta: f64,
    ln_lambda: f64,
    negative: bool,
    mass: f64,
}

impl LobeCoords {
    fn of(l: &BrdfLobe) -> Self {
        Self::of_f64((l.axis.x as f64).atan2(l.axis.z as f64), l.sharpness as f64, l.amplitude as f64)
    }

    /// The coordinates of the lobe at angle `beta` with λ `lambda` and signed amplitude `amplitude`.
    pub(crate) fn of_f64(beta: f64, lambda: f64, amplitude: f64) -> Self {
        let lambda = lambda.max(1e-6);
        LobeCoords {
            beta,
            ln_lambda: lambda.ln(),
            negative: amplitude < 0.0,
            mass: amplitude.abs() * hemisphere_integral_per_row(lambda, beta.cos(), Weight::Flat),
        }
    }
}

impl<'a> BrdfLookup<'a> {
    /// Prepares `table`.
    pub fn new(table: &'a BrdfSgTable) -> Self {
        BrdfLookup {
            table,
            ln_alphas: table.alphas.iter().map(|a| a.ln()).collect(),
            energies: table.entries.iter().map(|e| energy(&e.lobes)).collect(),
            coords: table.entries.iter().map(|e| e.lobes.iter().map(LobeCoords::of).collect()).collect(),
            grazing: table.alphas.iter().map(|_| std::sync::OnceLock::new()).collect(),
            fine: table.alphas.iter().skip(1).map(|_| std::sync::OnceLock::new()).collect(),
        }
    }

    /// The exact energy at fractions (`fa`, `ft`) of the cell (`ia`, `it`),
    /// interpolated bilinearly on the interval's finer grid, over the
    /// bilinear blend of its values at the cell's corners.
    fn fine_energy(&self, ia: usize, fa: f64, it: usize, ft: f64) -> f64 {
        let table = self.table;
        let nt = table.theta_o.len();
        let columns = (nt - 1) * ENERGY_STEPS + 1;
        let grid = self.fine[ia].get_or_init(|| {
            use rayon::prelude::*;
            let (l0, l1) = (self.ln_alphas[ia] as f64, self.ln_alphas[ia + 1] as f64);
            (0..(ENERGY_STEPS + 1) * columns)
                .into_par_iter()
                .map(|k| {
                    let (row, col) = (k / columns, k % columns);
                    let alpha = (l0 + (l1 - l0) * row as f64 / ENERGY_STEPS as f64).exp();
                    let (j, l) =
                        ((col / ENERGY_STEPS).min(nt - 2), col - (col / ENERGY_STEPS).min(nt - 2) * ENERGY_STEPS);
                    let (t0, t1) = (table.theta_o[j] as f64, table.theta_o[j + 1] as f64);
                    fit::exact_energy(alpha, t0 + (t1 - t0) * l as f64 / ENERGY_STEPS as f64, GRAZING_SAMPLES)
                })
                .collect()
        });
        let steps = ENERGY_STEPS as f64;
        let (x, y) = (fa * steps, (it as f64 + ft) * steps);
        let (r, c) = ((x.floor() as usize).min(ENERGY_STEPS - 1), (y.floor() as usize).min(columns - 2));
        let (u, v) = (x - r as f64, y - c as f64);
        let at = |r: usize, c: usize| grid[r * columns + c];
        let fine = (at(r, c) * (1.0 - v) + at(r, c + 1) * v) * (1.0 - u)
            + (at(r + 1, c) * (1.0 - v) + at(r + 1, c + 1) * v) * u;
        // Over the same grid's bilinear blend of the cell's corners: a
        // ratio, so that a table fitted on another quadrature keeps its
        // entries' energies and only the shape between them changes.
        let (c0, c1) = (it * ENERGY_STEPS, (it + 1) * ENERGY_STEPS);
        let coarse = (at(0, c0) * (1.0 - ft) + at(0, c1) * ft) * (1.0 - fa)
            + (at(ENERGY_STEPS, c0) * (1.0 - ft) + at(ENERGY_STEPS, c1) * ft) * fa;
        if coarse > 0.0 { fine / coarse } else { 1.0 }
    }

    /// The exact energy at (α, θo ≥ [`THETA_O_MAX`]) over the last θo entry's.
    fn grazing_scale(&self, alpha: f64, theta_o: f64) -> f64 {
        let deg = theta_o.to_degrees();
        let at = |row: &[f64; GRAZING_DEG.len()]| {
            let last = GRAZING_DEG.len() - 1;
            if deg >= GRAZING_DEG[last] {
                return row[last];
            }
            let k = GRAZING_DEG.iter().rposition(|&d| d <= deg).unwrap_or(0);
            let f = (deg - GRAZING_DEG[k]) / (GRAZING_DEG[k + 1] - GRAZING_DEG[k]);
            row[k] * (1.0 - f) + row[k + 1] * f
        };
        let row = |i: usize| {
            self.grazing[i].get_or_init(|| {
                let a = self.table.alphas[i] as f64;
                let e = GRAZING_DEG.map(|d| fit::exact_energy(a, d.to_radians(), GRAZING_SAMPLES));
                e.map(|x| if e[0] > 0.0 { x / e[0] } else { 1.0 })
            })
        };
        let (ia, fa) = bracket(&self.ln_alphas, alpha.max(1e-3).ln());
        at(row(ia)) * (1.0 - fa) + at(row(ia + 1)) * fa
    }

    /// The table's lobes at (α, θo), in the local frame (n = +Z, ωo in the
    /// x–z plane with x ≥ 0), for ρs = 1 and S = 1.
    ///
    /// Each slot interpolates its axis angle and ln λ bilinearly (with a
    /// massless corner's weight taken away) and its mass over the hemisphere
    /// linearly (`blend`); a slot's sign is the same in every entry
    /// (positive lobes, then the negative horizon lobe), and its angles are
    /// unwrapped against the first corner's (the horizon lobe sits near
    /// β = ±π). The lobes' energy is then the bilinear blend of the four
    /// entries' (exact) energies.
    pub fn lobes_at(&self, alpha: f64, theta_o: f64) -> Vec<BrdfLobe> {
        let mut lobes = Vec::new();
        self.lobes_into(alpha, theta_o, &mut lobes);
        lobes
    }

    /// [`BrdfLookup::lobes_at`] into `lobes` (cleared first), a buffer the
    /// caller reuses from point to point.
    pub fn lobes_into(&self, alpha: f64, theta_o: f64, lobes: &mut Vec<BrdfLobe>) {
        let table = self.table;
        let (ia, fa) = bracket(&self.ln_alphas, alpha.max(1e-3).ln());
        let (it, ft) = bracket(&table.theta_o, theta_o);
        let m = table.lobes_per_entry as usize;
        // (coordinates of the lobes, energy, weight) of the corners that count (at most four).
        let mut corners: [(&[LobeCoords], f64, f64); 4] = [(&[], 0.0, 0.0); 4];
        let mut count = 0;
        for (da, wa) in [(0, 1.0 - fa), (1, fa)] {
            for (dt, wt) in [(0, 1.0 - ft), (1, ft)] {
                let w = wa * wt;
                if w > 0.0 {
                    let k = (ia + da) * table.theta_o.len() + it + dt;
                    corners[count] = (&self.coords[k], self.energies[k], w);
                    count += 1;
                }
            }
        }
        lobes.clear();
        let (mut blended, n) = blend(&corners[..count], m);
        if count > 1 {
            // The blend keeps the blend of the corners' energies; the finer grid knows the exact shape between them.
            let ratio = self.fine_energy(ia, fa, it, ft);
            for l in &mut blended[..n] {
                l.amplitude *= ratio;
            }
        }
        lobes.extend(blended[..n].iter().map(Blended::stored));
        if theta_o > THETA_O_MAX {
            let s = self.grazing_scale(alpha, theta_o) as f32;
            for l in lobes.iter_mut() {
                l.amplitude *= s;
            }
        }
    }

    /// The specular lobes of a point in world space, per channel of ρs:
    /// `(lobe with μ = 1, [S_r, S_g, S_b])`. `n` is the shading normal, `wo`
    /// the unit view direction (n·ωo > 0). With Schlick, S is evaluated at the
    /// half vector of the lobe axis and ωo.
    pub fn world_lobes(&self, p: &BrdfParams, n: DVec3, wo: DVec3) -> Vec<(Sg, [f64; 3])> {
        let mut out = Vec::new();
        self.world_lobes_into(p, n, wo, &mut Vec::new(), &mut out);
        out
    }

    /// [`BrdfLookup::world_lobes`] into `out` (cleared first), with `lobes`
    /// for the table's own: buffers the caller reuses from point to point
    /// (two allocations per glossy point in the shading's loop before).
    pub fn world_lobes_into(
        &self,
        p: &BrdfParams,
        n: DVec3,
        wo: DVec3,
        lobes: &mut Vec<BrdfLobe>,
        out: &mut Vec<(Sg, [f64; 3])>,
    ) {
        out.clear();
        let cos_o = n.dot(wo).clamp(-1.0, 1.0);
        if cos_o <= 0.0 {
            return;
        }
        let tangent = wo - n * cos_o;
        let x = if tangent.length_squared() > 1e-20 {
            tangent.normalize()
        } else {
            crate::frame::onb(n.as_vec3()).0.as_dvec3()
        };
        let theta_o = tangent.length().atan2(cos_o);
        self.lobes_into(p.alpha as f64, theta_o, lobes);
        // A horizon lobe carries the Fresnel weight of the broadest positive lobe
        // (the one whose tail it cancels), and is dropped where it is negligible
        // (sharp α: under 1e-5 of the positive lobes' sphere integral).
        let mass = |l: &BrdfLobe| l.amplitude.abs() as f64 * crate::sg::sphere_integral(l.sharpness as f64);
        let positive_mass: f64 = lobes.iter().filter(|l| l.amplitude > 0.0).map(mass).sum();
        for l in lobes.iter() {
            let axis = (x * l.axis.x as f64 + n * l.axis.z as f64).normalize();
            let s: [f64; 3] = if l.amplitude < 0.0 {
                if mass(l) < 1e-5 * positive_mass {
                    continue;
                }
                // Slots are not ordered by λ: the broadest positive lobe by search.
                out.iter()
                    .min_by(|a, b| a.0.lambda.total_cmp(&b.0.lambda))
                    .map_or(p.rho_s.map(|r| r as f64), |(_, s)| *s)
            } else {
                std::array::from_fn(|c| match p.fresnel {
                    Fresnel::None => p.rho_s[c] as f64,
                    Fresnel::Schlick => {
                        let h = (axis + wo).normalize();
                        crate::brdf::schlick(p.rho_s[c] as f64, h.dot(axis))
                    }
                })
            };
            out.push((Sg { axis, lambda: l.sharpness as f64, mu: l.amplitude as f64 }, s));
        }
    }
}

/// A blended lobe in f64 (the joint fit differentiates through the blend
/// by differences, which f32 lobes would drown): axis angle β from +Z
/// toward +X, λ and the signed amplitude.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Blended {
    pub beta: f64,
    pub lambda: f64,
    pub amplitude: f64,
}

impl Blended {
    /// The lobe as a table stores it.
    fn stored(&self) -> BrdfLobe {
        BrdfLobe {
            axis: glam::Vec3::new(self.beta.sin() as f32, 0.0, self.beta.cos() as f32),
            sharpness: self.lambda as f32,
            amplitude: self.amplitude as f32,
        }
    }
}

/// The lookup's blend of `m` slots over `corners` ((coordinates of the
/// lobes, energy, weight), weights summing to 1): what
/// [`BrdfLookup::lobes_at`] returns inside the table, and what the joint
/// fit ([`joint`]) fits through.
///
/// Each slot's shape (axis angle, ln λ) is blended with each corner's
/// weight, scaled down where its mass there is under [`MASSLESS`] of the
/// slot's heaviest, and its mass over the hemisphere is blended linearly;
/// the amplitude is the mass over the blended shape's hemisphere integral.
/// So the blend is continuous, reproduces each entry, and its energy is the
/// blend of the corners' (their masses add with their signs): the lookup
/// never rescales by more than the hemisphere table's error. A lobe the fit
/// left with no mass in one entry (its λ and axis then arbitrary: the
/// horizon lobe at λ = 0 or 1e5 with |a| ≈ 1e-3, or parked under the
/// horizon) has no say in its shape between entries. Blending such a
/// lobe's λ once made a broad negative lobe that cancelled the positive
/// ones' energy, and a rescale then multiplied every lobe by hundreds
/// (fireflies on an α = 0.2 sphere with the 32 × 24 table); blending ln |a|
/// of a horizon lobe parked under the horizon at one corner (|a| 1e5) and
/// broad at the next made lookups err by 40 at α 0.006, θo 86°.
pub(crate) fn blend(corners: &[(&[LobeCoords], f64, f64)], m: usize) -> ([Blended; MAX_SLOTS], usize) {
    let mut out = [Blended { beta: 0.0, lambda: 0.0, amplitude: 0.0 }; MAX_SLOTS];
    let lobes = &mut out[..m];
    let mut got = 0.0;
    for (k, slot) in lobes.iter_mut().enumerate() {
        let first = &corners[0].0[k];
        let (beta0, sign) = (first.beta, if first.negative { -1.0 } else { 1.0 });
        let heaviest = corners.iter().map(|(c, _, _)| c[k].mass).fold(0.0, f64::max);
        let say = |l: &LobeCoords| if heaviest > 0.0 { (l.mass / (MASSLESS * heaviest)).min(1.0) } else { 1.0 };
        let total: f64 = corners.iter().map(|(c, _, w)| w * say(&c[k])).sum();
        let (mut beta, mut ln_l, mut mass) = (0.0, 0.0, 0.0);
        for (coords, _, w) in corners {
            let l = &coords[k];
            let turn = l.beta - beta0;
            let u = w * say(l) / total;
            beta += u * (beta0 + turn - std::f64::consts::TAU * (turn / std::f64::consts::TAU).round());
            ln_l += u * l.ln_lambda;
            mass += w * l.mass;
        }
        let lambda = ln_l.exp();
        let h = hemisphere_integral_per_row(lambda, beta.cos(), Weight::Flat);
        let amplitude = if h > 1e-300 { sign * mass / h } else { 0.0 };
        got += sign * mass;
        *slot = Blended { beta, lambda, amplitude };
    }
    if corners.len() > 1 {
        let want: f64 = corners.iter().map(|(_, e, w)| w * e).sum();
        if got > 0.0 && want > 0.0 {
            let s = want / got;
            for l in lobes.iter_mut() {
                l.amplitude *= s;
            }
        }
    }
    (out, m)
}

/// The most slots an entry has: four positive lobes (`brdf_lobes`' range) and the horizon lobe.
pub(crate) const MAX_SLOTS: usize = 5;

/// [`BrdfLookup::lobes_at`] for a one-off lookup (prepares the table each call).
pub fn lobes_at(table: &BrdfSgTable, alpha: f64, theta_o: f64) -> Vec<BrdfLobe> {
    BrdfLookup::new(table).lobes_at(alpha, theta_o)
}
