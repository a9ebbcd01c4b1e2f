//! Integrals of an SG over the hemisphere about a normal n, plain and
//! cosine-weighted:
//!
//! ```text
//! H₀(λ, c) = ∫_{n·ω>0} exp(λ (p·ω − 1)) dω
//! H₁(λ, c) = ∫_{n·ω>0} exp(λ (p·ω − 1)) (n·ω) dω,     c = n·p
//! ```
//!
//! **Exact reduction.** In the lobe's frame, with x = 1 − p·ω ∈ [0, 2] and
//! ψ the azimuth about p, dω = dx dψ and n·ω = a + b cos ψ with
//! a = (1 − x) c, b = √(x (2 − x)) √(1 − c²). The ψ integral is closed:
//! for H₀ the measure of {a + b cos ψ > 0}, `2 acos(−a/b)`; for H₁,
//! `2 (a acos(−a/b) + √(b² − a²))` (clamped to 0 or 2π·a outside |a| < b).
//! What is left, `∫₀² e^(−λx) K(x) dx`, has kinks at x = 1 ∓ √(1 − c²) and
//! is integrated piecewise by adaptive Gauss–Kronrod: [`hemisphere_integral_exact`].
//!
//! **Table.** [`hemisphere_integral`] interpolates the ratio
//! R = H / (2π (1 − e^(−2λ))/λ) ∈ [0, 1] on a grid of 129 values of ln λ over
//! [1e-4, 1e5] and 257 values of a stretched coordinate v ∈ [−1, 1] with
//! c = sinh(k v) / sinh(k), k = asinh(√λ): for large λ, R changes over a
//! band of width ~1/√λ around c = 0, and the stretch puts about ten grid
//! points across it even at λ = 1e5. Interpolation is cubic (Catmull–Rom) in v
//! and in ln λ. The absolute error of R is below
//! [`HEMISPHERE_TABLE_MAX_ERROR`] (a test checks it on random (λ, c)
//! against the exact integral); relative to the full-sphere integral of
//! the lobe, that is the error of a shaded lobe.

use super::{LAMBDA_MAX, LAMBDA_MIN, catmull_rom_weights, integrate, sphere_integral, table_index};
use std::f64::consts::TAU;
use std::sync::OnceLock;

/// Which hemisphere integral.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Weight {
    /// ∫ G dω over the hemisphere.
    Flat,
    /// ∫ G (n·ω) dω over the hemisphere (clamped cosine).
    Cosine,
}

/// Bound on |R_table − R_exact|, R the ratio to the lobe's sphere integral
/// (measured by `table_error_is_within_the_stated_bound`, with margin).
pub const HEMISPHERE_TABLE_MAX_ERROR: f64 = 2e-4;

fn kernel(x: f64, c: f64, s: f64, weight: Weight) -> f64 {
    let a = (1.0 - x) * c;
    let b = (x * (2.0 - x)).max(0.0).sqrt() * s;
    match weight {
        Weight::Flat => {
            if a >= b {
                TAU
            } else if a <= -b {
                0.0
            } else {
                2.0 * (-a / b).clamp(-1.0, 1.0).acos()
            }
        }
        Weight::Cosine => {
            if a >= b {
                TAU * a
            } else if a <= -b {
                0.0
            } else {
                2.0 * (a * (-a / b).clamp(-1.0, 1.0).acos() + (b * b - a * a).max(0.0).sqrt())
            }
        }
    }
}

/// H(λ, c) by exact reduction to 1-D and adaptive quadrature (f64, absolute
/// error ~1e-11 of the lobe's sphere integral).
pub fn hemisphere_integral_exact(lambda: f64, c: f64, weight: Weight) -> f64 {
    hemisphere_integral_to(lambda, c, weight, 1e-11)
}

/// Tolerance of the table's entries, relative to the lobe's sphere
/// integral: 2·10⁴ times below the interpolation bound
/// [`HEMISPHERE_TABLE_MAX_ERROR`], and looser than 1e-11 because a
/// tighter tolerance buys nothing past that bound and costs build time.
const TABLE_ENTRY_TOLERANCE: f64 = 1e-8;

/// H(λ, c) to absolute tolerance `tol` × the lobe's sphere integral.
fn hemisphere_integral_to(lambda: f64, c: f64, weight: Weight, tol: f64) -> f64 {
    let c = c.clamp(-1.0, 1.0);
    let s = (1.0 - c * c).max(0.0).sqrt();
    // Past x = 60/λ the weight e^(−λx) < 1e-26 of its peak.
    let end = if lambda > 0.0 { (60.0 / lambda).min(2.0) } else { 2.0 };
    let mut cuts = vec![0.0, end];
    for k in [1.0 - s, 1.0 + s] {
        if k > 0.0 && k < end {
            cuts.push(k);
        }
    }
    // Resolve the exponential near 0 for sharp lobes.
    if lambda > 1.0 {
        for m in [1.0, 4.0, 16.0] {
            if m / lambda < end {
                cuts.push(m / lambda);
            }
        }
    }
    cuts.sort_by(f64::total_cmp);
    let scale = sphere_integral(lambda);
    cuts.windows(2).map(|w| integrate(|x| (-lambda * x).exp() * kernel(x, c, s, weight), w[0], w[1], tol * scale)).sum()
}

/// Rows of the tables: λ nodes, log-spaced over [`LN_MIN`, `LN_MAX`] (the
/// shading shader reads the same tables: its prelude takes these).
pub(crate) const N_LAMBDA: usize = 129;
/// Columns of the tables: nodes in v = n·p.
pub(crate) const N_V: usize = 257;
/// ln of the smallest λ tabulated (1e-4, [`super::LAMBDA_MIN`]).
pub(crate) const LN_MIN: f64 = -9.210_340_371_976_184;
/// ln of the largest λ tabulated (1e5, [`super::LAMBDA_MAX`]).
pub(crate) const LN_MAX: f64 = 11.512_925_464_970_229;

struct Table {
    ratio: Vec<f64>, // N_LAMBDA × N_V
    /// `ratio` with ghost rows and columns ([`padded`]).
    padded: Vec<f64>,
    /// Per row: its stretch k and sinh k, for [`Table::lookup_per_row`]
    /// (the f64 values the stretch of `row_lambda(i)` gives).
    row_k: Vec<(f64, f64)>,
    /// The stretch k of rows −1 … N_LAMBDA (a ghost row at each end, at
    /// the λ the grid's spacing puts there), and k/√λ, for
    /// [`Table::lookup`]'s Catmull–Rom of k across the rows it reads.
    padded_k: Vec<(f64, f64)>,
}

fn stretch(lambda: f64) -> f64 {
    lambda.sqrt().asinh()
}

fn row_lambda(i: usize) -> f64 {
    row_lambda_at(i as f64)
}

/// λ at (fractional, possibly negative) row `i` of the grid.
fn row_lambda_at(i: f64) -> f64 {
    (LN_MIN + (LN_MAX - LN_MIN) * i / (N_LAMBDA - 1) as f64).exp()
}

/// Where λ (clamped to the grid) falls among the rows: the row i below it
/// (0 to N_LAMBDA − 2) and the fraction toward row i + 1.
fn row_position(lambda: f64) -> (usize, f64) {
    let l = lambda.clamp(LAMBDA_MIN, LAMBDA_MAX);
    let t = (l.ln() - LN_MIN) / (LN_MAX - LN_MIN) * (N_LAMBDA - 1) as f64;
    let i = table_index(t, 0, N_LAMBDA - 2);
    (i, (t - i as f64).clamp(0.0, 1.0))
}

/// k and k/√λ of rows −1 … N_LAMBDA.
fn padded_stretches() -> Vec<(f64, f64)> {
    (-1..=N_LAMBDA as i64)
        .map(|i| {
            let lambda = row_lambda_at(i as f64);
            let k = stretch(lambda);
            (k, k / lambda.sqrt())
        })
        .collect()
}

/// Every row's stretch k and sinh k.
fn row_stretches() -> Vec<(f64, f64)> {
    (0..N_LAMBDA)
        .map(|i| {
            let k = stretch(row_lambda(i));
            (k, k.sinh())
        })
        .collect()
}

/// asinh x = sign(x) ln(|x| + √(x² + 1)): one logarithm and one square
/// root, where libm's `asinh` (log1p and hypot, for the last ULP near 0)
/// was 13 % of the shading stage. Near 0 the absolute error is a few
/// 1e-16, which is what a table coordinate needs.
fn asinh(x: f64) -> f64 {
    let a = x.abs();
    (a + (a * a + 1.0).sqrt()).ln().copysign(x)
}

/// v = asinh(c sinh k)/k, the inverse of [`c_of_v`], clamped to [−1, 1].
fn v_of_c(c: f64, (k, sinh_k): (f64, f64)) -> f64 {
    (if k < 1e-6 { c } else { asinh(c * sinh_k) / k }).clamp(-1.0, 1.0)
}

fn c_of_v(v: f64, k: f64) -> f64 {
    if k < 1e-6 { v } else { (k * v).sinh() / k.sinh() }
}

impl Table {
    fn build(weight: Weight) -> Table {
        use rayon::prelude::*;
        let ratio = (0..N_LAMBDA * N_V)
            .into_par_iter()
            .map(|idx| {
                let (i, j) = (idx / N_V, idx % N_V);
                let lambda = row_lambda(i);
                let v = -1.0 + 2.0 * j as f64 / (N_V - 1) as f64;
                let c = c_of_v(v, stretch(lambda));
                hemisphere_integral_to(lambda, c, weight, TABLE_ENTRY_TOLERANCE) / sphere_integral(lambda)
            })
            .collect();
        Table::new(ratio)
    }

    /// R(λ, c): bicubic (Catmull–Rom) in (ln λ, v), v in λ's own stretch.
    fn lookup(&self, lambda: f64, c: f64) -> f64 {
        let (i, fl) = row_position(lambda);
        // Every row is read at the query's own stretched coordinate: the
        // stretch makes R a smooth function of (ln λ, v), the table
        // samples it at (ln λᵢ, vⱼ), and reading the four rows at one v
        // costs one asinh where a row each in its own stretch cost four.
        // k = asinh √λ, and sinh k = √λ. On the grid k comes from the four
        // rows' by the same Catmull–Rom in ln λ ([`Table::stretch_of`]:
        // relative error under 3e-6, so v moves by under 3e-6 and R by
        // about as much, a sixtieth of the table's bound): a logarithm
        // fewer per lookup, the lobe pairs' cost on a glossy point.
        let wl = catmull_rom_weights(fl);
        let root = lambda.max(LAMBDA_MIN).sqrt();
        let v = v_of_c(c, (self.stretch_of(lambda, i, &wl), root));
        // t ≥ 0: truncation is the floor.
        let t = (v + 1.0) * 0.5 * (N_V - 1) as f64;
        let j = table_index(t, 0, N_V - 2);
        let wv = catmull_rom_weights(t - j as f64);
        // Rows i − 1 … i + 2 and columns j − 1 … j + 2 of the table are rows
        // i … i + 3 and columns j … j + 3 of the padded one.
        let mut r = 0.0;
        for (a, w) in wl.iter().enumerate() {
            let row = &self.padded[(i + a) * PADDED_V + j..(i + a) * PADDED_V + j + 4];
            r += w * (row[0] * wv[0] + row[1] * wv[1] + row[2] * wv[2] + row[3] * wv[3]);
        }
        r.clamp(0.0, 1.0)
    }

    /// k = asinh √λ (λ at least `LAMBDA_MIN`) for [`Table::lookup`]: past
    /// the grid exactly; on it the Catmull–Rom `wl` of rows i − 1 … i + 2's
    /// k for λ ≥ 1, where k is nearly linear in ln λ (½ ln 4λ), and below
    /// 1 √λ times that of their k/√λ, which is nearly flat there (1 − λ/6).
    fn stretch_of(&self, lambda: f64, i: usize, wl: &[f64; 4]) -> f64 {
        if lambda > LAMBDA_MAX {
            return asinh(lambda.sqrt());
        }
        let pk = &self.padded_k[i..i + 4];
        if lambda >= 1.0 {
            wl[0] * pk[0].0 + wl[1] * pk[1].0 + wl[2] * pk[2].0 + wl[3] * pk[3].0
        } else {
            lambda.max(LAMBDA_MIN).sqrt() * (wl[0] * pk[0].1 + wl[1] * pk[1].1 + wl[2] * pk[2].1 + wl[3] * pk[3].1)
        }
    }

    /// Row `i` read at c with stretch `k` (sinh k given): v = asinh(c sinh k)/k,
    /// the inverse of `c_of_v`, Catmull–Rom in v (ghost points past either end).
    fn row(&self, i: usize, c: f64, stretch: (f64, f64)) -> f64 {
        let v = v_of_c(c, stretch);
        let t = (v + 1.0) * 0.5 * (N_V - 1) as f64;
        let j = table_index(t, 0, N_V - 2);
        let f = t - j as f64;
        let p = &self.padded[(i + 1) * PADDED_V + j..(i + 1) * PADDED_V + j + 4];
        catmull_rom([p[0], p[1], p[2], p[3]], f).clamp(0.0, 1.0)
    }

    /// The fits' lookup: each row read at its own stretch, with the query's
    /// c (past the grid the last row at the query's stretch), Catmull–Rom
    /// across rows in ln λ, each row clamped. As accurate as
    /// [`Table::lookup`] and four times the logarithms; the fits keep it
    /// because the SVBRDF fit's continuation follows the last digits of its
    /// cost: with the other lookup its midway error went 0.110 → 0.358.
    fn lookup_per_row(&self, lambda: f64, c: f64) -> f64 {
        let (i, f) = row_position(lambda);
        let beyond = (lambda > LAMBDA_MAX).then(|| {
            let k = stretch(lambda);
            (k, k.sinh())
        });
        let row = |r: usize| self.row(r, c, beyond.unwrap_or(self.row_k[r]));
        let at = |k: isize| match k {
            -1 => 2.0 * row(0) - row(1),
            k if k >= N_LAMBDA as isize => 2.0 * row(N_LAMBDA - 1) - row(N_LAMBDA - 2),
            k => row(k as usize),
        };
        let i = i as isize;
        catmull_rom([at(i - 1), at(i), at(i + 1), at(i + 2)], f).clamp(0.0, 1.0)
    }

    /// The table of `ratio` with its padding.
    fn new(ratio: Vec<f64>) -> Table {
        Table { padded: padded(&ratio), ratio, row_k: row_stretches(), padded_k: padded_stretches() }
    }
}

/// Catmull–Rom through samples `p` at −1, 0, 1, 2, read at `f` (nested
/// form: the per-row lookup's bits, which the fits were tuned with).
fn catmull_rom([p0, p1, p2, p3]: [f64; 4], f: f64) -> f64 {
    p1 + 0.5 * f * (p2 - p0 + f * (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3 + f * (3.0 * (p1 - p2) + p3 - p0)))
}

/// Columns of the padded table: one ghost column before and one after.
const PADDED_V: usize = N_V + 2;

/// The table with one ghost row and column on every side, each
/// extrapolating linearly (2·first − second): clamping them would make the
/// end intervals only first-order. With them, a Catmull–Rom read is 16
/// loads and no branches.
fn padded(ratio: &[f64]) -> Vec<f64> {
    let at = |i: usize, j: usize| ratio[i * N_V + j];
    // Row i of the padded table, i ∈ 0..N_LAMBDA + 2, as a function of the column.
    let row = |i: usize, j: usize| match i {
        0 => 2.0 * at(0, j) - at(1, j),
        i if i == N_LAMBDA + 1 => 2.0 * at(N_LAMBDA - 1, j) - at(N_LAMBDA - 2, j),
        i => at(i - 1, j),
    };
    let mut out = Vec::with_capacity((N_LAMBDA + 2) * PADDED_V);
    for i in 0..N_LAMBDA + 2 {
        out.push(2.0 * row(i, 0) - row(i, 1));
        out.extend((0..N_V).map(|j| row(i, j)));
        out.push(2.0 * row(i, N_V - 1) - row(i, N_V - 2));
    }
    out
}

static FLAT: OnceLock<Table> = OnceLock::new();
static COSINE: OnceLock<Table> = OnceLock::new();

/// Both tables as [`Table::build`] makes them (H₀ then H₁, row-major, f64
/// little-endian): building them would cost every process's first stage
/// that shades or fits most of a second, for values that never change.
/// `embedded_tables_are_a_fresh_build` checks every bit and rewrites the
/// file when run with `AVIS_WRITE_TABLES=1` (after a change to the
/// quadrature or the grid).
const EMBEDDED: &[u8] = include_bytes!("hemisphere_tables.bin");

/// Bytes of one embedded table.
const TABLE_BYTES: usize = N_LAMBDA * N_V * 8;

impl Table {
    /// The embedded table of `weight`; None when the file does not hold
    /// tables of this shape (then they are built).
    fn embedded(weight: Weight) -> Option<Table> {
        if EMBEDDED.len() != 2 * TABLE_BYTES {
            return None;
        }
        let start = if weight == Weight::Flat { 0 } else { TABLE_BYTES };
        let ratio = EMBEDDED[start..start + TABLE_BYTES]
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")))
            .collect();
        Some(Table::new(ratio))
    }

    fn get(weight: Weight) -> &'static Table {
        let cell = if weight == Weight::Flat { &FLAT } else { &COSINE };
        cell.get_or_init(|| Table::embedded(weight).unwrap_or_else(|| Table::build(weight)))
    }
}

/// Loads both tables now (building them, in parallel, should the embedded
/// file not match). Call before entering a parallel region that uses them.
pub fn warm_tables() {
    Table::get(Weight::Flat);
    Table::get(Weight::Cosine);
}

/// The grid's shape, for twins that read the table elsewhere (the GPU
/// shading): rows of ln λ from ln 1e-4 to ln 1e5, columns of the stretched v.
pub const TABLE_SHAPE: (usize, usize) = (N_LAMBDA, N_V);

/// The table of `weight` as f32, row-major (`TABLE_SHAPE`), R = H / sphere integral.
pub fn table_f32(weight: Weight) -> Vec<f32> {
    Table::get(weight).ratio.iter().map(|&r| r as f32).collect()
}

/// H(λ, c) from the table (built once per process, in parallel): every
/// row read at the query's stretch, the shading's lookup.
/// Below λ = 1e-4 the λ = 1e-4 row is used (R changes by O(λ) there).
pub fn hemisphere_integral(lambda: f64, c: f64, weight: Weight) -> f64 {
    Table::get(weight).lookup(lambda, c.clamp(-1.0, 1.0)) * sphere_integral(lambda)
}

/// [`hemisphere_integral`] with each row read at its own stretch: the
/// lookup the SG fits were tuned with (see `Table::lookup_per_row`); within
/// the same bound [`HEMISPHERE_TABLE_MAX_ERROR`].
pub fn hemisphere_integral_per_row(lambda: f64, c: f64, weight: Weight) -> f64 {
    Table::get(weight).lookup_per_row(lambda, c.clamp(-1.0, 1.0)) * sphere_integral(lambda)
}

/// Entries of a [`LambdaRow`]: linear interpolation over 2049 values of the
/// row's stretched v errs by under 1e-5 of the sphere integral even at
/// λ = 1e5 (`a_lambda_row_matches_the_table`), a twentieth of the table's bound.
pub const ROW_ENTRIES: usize = 2049;

/// H(λ, c) for one fixed λ as a function of c alone: the table read at
/// [`ROW_ENTRIES`] values of v in λ's own stretch (c = sinh(k v)/sinh k,
/// k = asinh √λ), then interpolated linearly in v. A lighting lobe's λ is
/// fixed for a frame, so its diffuse integral H₁(λ, n·p) at every shading
/// point costs one logarithm, where the table's lookup costs four (a row
/// per λ node, each in its own stretch) and a Catmull–Rom pair: lights ×
/// points of these per frame, the shading's inner loop.
#[derive(Clone, Debug)]
pub struct LambdaRow {
    /// λ.
    pub lambda: f64,
    /// The stretch k = asinh √λ (λ clamped to the tables' range).
    pub k: f64,
    /// sinh k.
    pub sinh_k: f64,
    /// The sphere integral of λ (H = R × it).
    pub sphere: f64,
    /// R at v = −1 + 2i/(N − 1).
    pub ratio: Vec<f64>,
}

impl LambdaRow {
    /// The row of `lambda` for `weight`.
    pub fn new(lambda: f64, weight: Weight) -> Self {
        let table = Table::get(weight);
        let l = lambda.clamp(LAMBDA_MIN, LAMBDA_MAX);
        let k = stretch(l);
        let ratio = (0..ROW_ENTRIES)
            .map(|i| {
                let v = -1.0 + 2.0 * i as f64 / (ROW_ENTRIES - 1) as f64;
                table.lookup(lambda, c_of_v(v, k).clamp(-1.0, 1.0))
            })
            .collect();
        LambdaRow { lambda, k, sinh_k: k.sinh(), sphere: sphere_integral(lambda), ratio }
    }

    /// H(λ, c).
    pub fn eval(&self, c: f64) -> f64 {
        let v = v_of_c(c.clamp(-1.0, 1.0), (self.k, self.sinh_k));
        let t = (v + 1.0) * 0.5 * (ROW_ENTRIES - 1) as f64;
        let j = table_index(t, 0, ROW_ENTRIES - 2);
        let f = t - j as f64;
        (self.ratio[j] + (self.ratio[j + 1] - self.ratio[j]) * f) * self.sphere
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// The embedded tables are what a build makes now, bit for bit; with
    /// `AVIS_WRITE_TABLES=1` the test writes them instead.
    #[test]
    fn embedded_tables_are_a_fresh_build() {
        let fresh = [Table::build(Weight::Flat), Table::build(Weight::Cosine)];
        let bytes: Vec<u8> = fresh.iter().flat_map(|t| t.ratio.iter().flat_map(|r| r.to_le_bytes())).collect();
        if std::env::var_os("AVIS_WRITE_TABLES").is_some() {
            let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/sg/hemisphere_tables.bin");
            std::fs::write(&path, &bytes).expect("write the tables");
            println!("wrote {}", path.display());
            return;
        }
        assert!(
            EMBEDDED == bytes.as_slice(),
            "src/sg/hemisphere_tables.bin is stale: rerun this test with AVIS_WRITE_TABLES=1 and commit the file"
        );
        for w in [Weight::Flat, Weight::Cosine] {
            assert_eq!(Table::embedded(w).expect("embedded").row_k, fresh[(w == Weight::Cosine) as usize].row_k);
        }
    }

    /// The lookup's k from the rows' (Catmull–Rom in ln λ) is asinh √λ to
    /// 3e-6 relative over the grid (measured 2.2e-6, near λ = 1.4), and
    /// exactly past it: 4 000 λ from 1e-5 to 1e6, between and on the rows.
    #[test]
    fn the_rows_stretch_is_the_query_s() {
        let table = Table::get(Weight::Flat);
        let mut worst = 0.0f64;
        for n in 0..4000 {
            let lambda = 10f64.powf(-5.0 + 11.0 * n as f64 / 3999.0);
            let (i, f) = row_position(lambda);
            let got = table.stretch_of(lambda, i, &catmull_rom_weights(f));
            let want = stretch(lambda.max(LAMBDA_MIN));
            worst = worst.max((got - want).abs() / want);
        }
        println!("the rows' k: worst relative error {worst:.2e}");
        assert!(worst < 3e-6, "{worst}");
    }

    #[test]
    fn a_lambda_row_matches_the_table() {
        let mut worst = 0.0f64;
        for i in 0..=36 {
            let lambda = 10f64.powf(-4.0 + 9.0 * i as f64 / 36.0);
            for w in [Weight::Flat, Weight::Cosine] {
                let row = LambdaRow::new(lambda, w);
                for j in 0..=4000 {
                    // Dense near the horizon, where sharp lobes change.
                    let u = -1.0 + 2.0 * j as f64 / 4000.0;
                    let c = u * u.abs() * u.abs();
                    let d = (row.eval(c) - hemisphere_integral(lambda, c, w)).abs() / sphere_integral(lambda);
                    worst = worst.max(d);
                }
            }
        }
        println!("λ rows: worst {worst:.2e} of the sphere integral");
        assert!(worst < 1e-5, "worst {worst}");
    }

    #[test]
    fn exact_limits() {
        // Lobe on the normal: H₀ = 2π (1 − e^(−λ))/λ.
        for l in [1e-4f64, 0.5, 10.0, 1e3, 1e5] {
            let want = TAU * -(-l).exp_m1() / l;
            let got = hemisphere_integral_exact(l, 1.0, Weight::Flat);
            assert!((got - want).abs() < 1e-10 * want, "λ={l}: {got} vs {want}");
        }
        // Lobe on the horizon: exactly half the sphere integral, by symmetry.
        for l in [1e-4, 1.0, 1e5] {
            let got = hemisphere_integral_exact(l, 0.0, Weight::Flat);
            assert!((got / sphere_integral(l) - 0.5).abs() < 1e-10);
        }
        assert!((hemisphere_integral_exact(1e-9, 0.3, Weight::Cosine) - PI).abs() < 1e-6);
    }
}
