//! Errors of a lighting fit: raw, cosine-prefiltered, gloss-prefiltered.

use super::fit::{AxisAngles, Row, downsample};
use crate::sg::{Weight, hemisphere_integral_per_row, product, sphere_integral};
use avis_pipeline::artifact::{EnvironmentMap, SgLobe};
use glam::DVec3;
use rayon::prelude::*;

/// Sharpness of the gloss prefilter kernel exp(λg (n·ω − 1)): about 10° wide,
/// a GGX α ≈ 0.25 lobe.
pub const GLOSS_LAMBDA: f64 = 32.0;

/// The gloss prefilter's kernel is skipped where it is below e^−GLOSS_CUT
/// of its peak (2e-9): a cut at e^−30 summed 1.6 × the texels for no
/// digit of the reported error.
pub const GLOSS_CUT: f64 = 20.0;

/// The raw error's cut: a lobe is summed where it is above e^−30 of its peak.
const RAW_CUT: f64 = 30.0;

/// The three relative L2 errors.
#[derive(Clone, Copy, Debug)]
pub struct FitErrors {
    /// On the full-resolution texels.
    pub raw: f64,
    /// Of the irradiance maps ∫ L max(n·ω, 0) dω, over 32 × 16 normals.
    pub cosine: f64,
    /// Of the maps ∫ L exp(λg (n·ω − 1)) dω, over 32 × 16 directions.
    pub gloss: f64,
}

fn lobe_f64(l: &SgLobe) -> (DVec3, f64, [f64; 3]) {
    (
        DVec3::new(l.axis.x as f64, l.axis.y as f64, l.axis.z as f64).normalize(),
        l.sharpness as f64,
        l.amplitude.map(|m| m as f64),
    )
}

fn rel_l2(pairs: &[([f64; 3], [f64; 3], f64)]) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for (a, b, w) in pairs {
        for c in 0..3 {
            num += w * (a[c] - b[c]).powi(2);
            den += w * b[c] * b[c];
        }
    }
    if den > 0.0 { (num / den).sqrt() } else { 0.0 }
}

/// The probe normals of the prefiltered errors: 32 × 16 texel centres.
const PROBE: (u32, u32) = (32, 16);

/// The probe normals (texel centres of a [`PROBE`] map) and their solid angles.
fn probe_normals() -> Vec<(DVec3, f64)> {
    let probe =
        EnvironmentMap { width: PROBE.0, height: PROBE.1, texels: vec![], source: String::new(), clamped_texels: 0 };
    (0..PROBE.1)
        .flat_map(|j| (0..PROBE.0).map(move |i| (i, j)))
        .map(|(i, j)| (probe.texel_direction(i, j).as_dvec3(), probe.texel_solid_angle(j)))
        .collect()
}

/// A normal's cosine- and gloss-prefiltered radiance.
type Prefiltered = ([f64; 3], [f64; 3]);

/// The two prefilters of `map` at every probe normal, summed directly
/// over its texels (any map size): per normal, the clamped cosine is zero
/// behind it and the gloss kernel exp(λg (n·ω − 1)) is below e^−20 of its
/// peak where n·ω < 1 − 20/λg ([`GLOSS_CUT`]), so those texels are
/// skipped (an absolute error under 2e-9 of the kernel's peak).
fn prefiltered_direct(map: &EnvironmentMap, normals: &[(DVec3, f64)]) -> Vec<Prefiltered> {
    let samples = downsample(map, map.width);
    let gloss_cut = 1.0 - GLOSS_CUT / GLOSS_LAMBDA;
    normals
        .par_iter()
        .map(|&(n, _)| {
            let (mut cos, mut gloss) = ([0.0; 3], [0.0; 3]);
            for ((d, o), v) in samples.dirs.iter().zip(&samples.omega).zip(&samples.values) {
                let dot = n.dot(*d);
                if dot > 0.0 {
                    for c in 0..3 {
                        cos[c] += v[c] * dot * o;
                    }
                }
                if dot > gloss_cut {
                    let k = (-0.5 * GLOSS_LAMBDA * (n - *d).length_squared()).exp() * o;
                    for c in 0..3 {
                        gloss[c] += v[c] * k;
                    }
                }
            }
            (cos, gloss)
        })
        .collect()
}

/// The same sums for a 2:1 map whose width is a multiple of the probe's,
/// by rows: for a probe row (θn) and a texel row (θd),
/// n·ω = cos θn cos θd + sin θn sin θd cos Δφ = a + b cos Δφ, and Δφ
/// between texel i and probe column k depends on i − k·W/32 alone.
///
/// - The gloss kernel of the row pair is one table over the Δφ window
///   where it passes [`GLOSS_CUT`], shared by the 32 normals of the probe
///   row (one `exp` per entry instead of one per texel and normal: the
///   direct sum was 60 % of the stage for a 1024 × 512 map).
/// - The clamped cosine needs no table: over the run of texels in front of
///   the normal (a contiguous Δφ window, a + b cos Δφ > 0) its sum is
///   a Σ L + b (cos φk Σ L cos φi + sin φk Σ L sin φi), three running sums
///   of the texel row read at the window's ends: O(W + 32) per row pair
///   instead of O(32 W).
///
/// Equal to the direct sum up to rounding (the f32 texel directions it
/// uses, ≈ 1e-7 in n·ω, and the running sums' differences). None for
/// other sizes.
fn prefiltered_by_rows(map: &EnvironmentMap) -> Option<Vec<Prefiltered>> {
    let (w, h) = (map.width as usize, map.height as usize);
    let (pw, ph) = (PROBE.0 as usize, PROBE.1 as usize);
    if h != w / 2 || h < 2 || w % pw != 0 {
        return None;
    }
    let shift = w / pw;
    let gloss_cut = 1.0 - GLOSS_CUT / GLOSS_LAMBDA;
    // Δφ of table entry m: texel i = k·shift + m against probe column k,
    // 2π((i + ½)/W − (k + ½)/32).
    let cos_dphi: Vec<f64> =
        (0..w).map(|m| (std::f64::consts::TAU * (m as f64 + 0.5 - 0.5 * shift as f64) / w as f64).cos()).collect();
    // φ of texel i and of probe column k on the same scale (only differences matter).
    let texel_sc: Vec<(f64, f64)> =
        (0..w).map(|i| (std::f64::consts::TAU * (i as f64 + 0.5) / w as f64).sin_cos()).collect();
    let probe_sc: Vec<(f64, f64)> =
        (0..pw).map(|k| (std::f64::consts::TAU * (k as f64 + 0.5) / pw as f64).sin_cos()).collect();
    // Rows at θ = π j/(H − 1) (the map's and the probe's texel_direction).
    let theta = |j: usize, rows: usize| std::f64::consts::PI * j as f64 / (rows - 1) as f64;
    let probe_rows: Vec<(f64, f64)> = (0..ph).map(|jn| theta(jn, ph).sin_cos()).collect();
    // The entries m = m′ − W, m′ in lo..hi, where `keep(cos Δφ)` holds: a
    // run about the largest cosine (m = shift/2 and shift/2 − 1), which
    // may wrap past 0.
    let window = |keep: &dyn Fn(f64) -> bool| -> (usize, usize) {
        let at = |m: usize| keep(cos_dphi[m % w]);
        if (0..w).all(at) {
            return (w, 2 * w);
        }
        let (mut lo, mut hi) = (shift / 2 + w, shift / 2 + w);
        while at(lo - 1) {
            lo -= 1;
        }
        while at(hi) {
            hi += 1;
        }
        (lo, hi)
    };
    // Texel rows in chunks, each chunk's sums into all probe normals; the
    // chunks are added in order (deterministic whatever the thread count).
    let texel_rows: Vec<usize> = (0..h).collect();
    let partials: Vec<Vec<Prefiltered>> = texel_rows
        .par_chunks(16)
        .map(|chunk| {
            let mut out = vec![([0.0; 3], [0.0; 3]); pw * ph];
            // Running sums over the row: Σ L, Σ L cos φ, Σ L sin φ per channel.
            let mut sums = vec![[[0.0f64; 3]; 3]; w + 1];
            let mut gloss_table: Vec<(usize, f64)> = Vec::with_capacity(w);
            for &jd in chunk {
                let (sd, cd) = theta(jd, h).sin_cos();
                let o = map.texel_solid_angle(jd as u32);
                let row = &map.texels[jd * w..(jd + 1) * w];
                for i in 0..w {
                    let (v, (sp, cp)) = (row[i], texel_sc[i]);
                    let mut next = sums[i];
                    for c in 0..3 {
                        let x = v[c] as f64;
                        next[0][c] += x;
                        next[1][c] += x * cp;
                        next[2][c] += x * sp;
                    }
                    sums[i + 1] = next;
                }
                // The sums over i′ in i0..i1, i′ read mod W.
                let range = |i0: usize, i1: usize, s: usize, c: usize| {
                    let periods = (i1 / w - i0 / w) as f64;
                    periods * sums[w][s][c] + sums[i1 % w][s][c] - sums[i0 % w][s][c]
                };
                for (jn, &(sn, cn)) in probe_rows.iter().enumerate() {
                    let (a, b) = (cn * cd, sn * sd);
                    if a + b <= 0.0 {
                        continue;
                    }
                    let out_row = &mut out[jn * pw..(jn + 1) * pw];
                    let (lo, hi) = window(&|c| a + b * c > 0.0);
                    if lo < hi {
                        for (k, (cos, _)) in out_row.iter_mut().enumerate() {
                            // Texel k·shift + m is i′ = k·shift + m′ (mod W).
                            let (i0, i1) = (k * shift + lo, k * shift + hi);
                            let (spk, cpk) = probe_sc[k];
                            for c in 0..3 {
                                let (s0, sc, ss) = (range(i0, i1, 0, c), range(i0, i1, 1, c), range(i0, i1, 2, c));
                                cos[c] += o * (a * s0 + b * (cpk * sc + spk * ss));
                            }
                        }
                    }
                    let (lo, hi) = window(&|c| a + b * c > gloss_cut);
                    gloss_table.clear();
                    gloss_table.extend((lo..hi).map(|m| {
                        let m = m % w;
                        (m, (GLOSS_LAMBDA * (a + b * cos_dphi[m] - 1.0)).exp() * o)
                    }));
                    for (k, (_, gloss)) in out_row.iter_mut().enumerate() {
                        let base = k * shift;
                        for &(m, kg) in &gloss_table {
                            let i = if base + m >= w { base + m - w } else { base + m };
                            let v = row[i];
                            for c in 0..3 {
                                gloss[c] += v[c] as f64 * kg;
                            }
                        }
                    }
                }
            }
            out
        })
        .collect();
    let mut total = vec![([0.0; 3], [0.0; 3]); pw * ph];
    for p in partials {
        for (t, (pc, pg)) in total.iter_mut().zip(p) {
            for c in 0..3 {
                t.0[c] += pc[c];
                t.1[c] += pg[c];
            }
        }
    }
    Some(total)
}

/// Σ_l G_l at every texel centre of `map` (row-major): below e^−30 of its
/// peak a lobe adds under 1e-13 of its amplitude and is skipped (most of a
/// sharp lobe's sphere), each lobe visiting only the texels of its window
/// in the row ([`Row::window`]) and adding to each texel's sum in lobe
/// order: the same sums as every lobe at every texel.
pub fn reconstruct(map: &EnvironmentMap, lobes: &[SgLobe]) -> Vec<[f64; 3]> {
    let lobes: Vec<_> = lobes.iter().map(lobe_f64).collect();
    let (w, h) = (map.width as usize, map.height as usize);
    let angles: Vec<AxisAngles> = lobes.iter().map(|(p, _, _)| AxisAngles::of(*p)).collect();
    let rows: Vec<Vec<[f64; 3]>> = (0..h)
        .into_par_iter()
        .map(|j| {
            let dirs: Vec<DVec3> = (0..w)
                .map(|i| {
                    let d = map.texel_direction(i as u32, j as u32);
                    DVec3::new(d.x as f64, d.y as f64, d.z as f64)
                })
                .collect();
            let row = Row::of_map(0, w, 1, j as f32 / (h - 1) as f32);
            let mut sums = vec![[0.0f64; 3]; w];
            for ((p, l, mu), a) in lobes.iter().zip(&angles) {
                for i in row.window(a, *l, RAW_CUT).into_iter().flatten() {
                    let x = 0.5 * l * (dirs[i] - *p).length_squared();
                    if x < RAW_CUT {
                        let e = (-x).exp();
                        for c in 0..3 {
                            sums[i][c] += mu[c] * e;
                        }
                    }
                }
            }
            sums
        })
        .collect();
    rows.concat()
}

/// Evaluates the three errors of `lobes` against `map`.
pub fn fit_errors(map: &EnvironmentMap, lobes: &[SgLobe]) -> FitErrors {
    errors(map, &Probes::of(map), lobes, &reconstruct(map, lobes), None).0
}

/// A map's cosine- and gloss-prefiltered radiance at the probe normals
/// (32 × 16 texel centres), summed over its full-resolution texels once,
/// for every lobe set judged against it: at 128 × 64 a sun's energy would
/// sit up to half a texel (1.4°) from where it is, and a 10° gloss kernel
/// changes by ~40 % over that.
pub struct Probes {
    normals: Vec<(DVec3, f64)>,
    maps: Vec<Prefiltered>,
}

impl Probes {
    /// The probes of `map`.
    pub fn of(map: &EnvironmentMap) -> Self {
        let normals = probe_normals();
        let maps = prefiltered_by_rows(map).unwrap_or_else(|| prefiltered_direct(map, &normals));
        Probes { normals, maps }
    }

    /// The cosine- and gloss-prefiltered relative L2 errors of `lobes`
    /// (and, given it, their prefiltered residual added), in closed form
    /// per lobe and probe.
    pub fn prefiltered_errors(
        &self,
        lobes: &[SgLobe],
        residual: Option<&avis_pipeline::artifact::FitResidual>,
    ) -> [f64; 2] {
        crate::sg::hemisphere::warm_tables();
        let lobes: Vec<_> = lobes.iter().map(lobe_f64).collect();
        let sg_cosine = |n: DVec3| {
            let mut s = match residual {
                Some(r) => r.irradiance(n.as_vec3()).map(|x| x as f64),
                None => [0.0; 3],
            };
            for (p, l, mu) in &lobes {
                let hi = hemisphere_integral_per_row(*l, n.dot(*p), Weight::Cosine);
                for c in 0..3 {
                    s[c] += mu[c] * hi;
                }
            }
            s
        };
        let sg_gloss = |n: DVec3| {
            let mut s = match residual {
                Some(r) => r.mean(n.as_vec3(), GLOSS_LAMBDA as f32).map(|x| x as f64 * sphere_integral(GLOSS_LAMBDA)),
                None => [0.0; 3],
            };
            for (p, l, mu) in &lobes {
                let (_, lm, e) = product(*p, *l, n, GLOSS_LAMBDA);
                let v = e.exp() * sphere_integral(lm);
                for c in 0..3 {
                    s[c] += mu[c] * v;
                }
            }
            s
        };
        let pairs = |sg: &dyn Fn(DVec3) -> [f64; 3], pick: fn(&Prefiltered) -> [f64; 3]| {
            rel_l2(&self.normals.iter().zip(&self.maps).map(|(&(n, om), m)| (sg(n), pick(m), om)).collect::<Vec<_>>())
        };
        [pairs(&sg_cosine, |m| m.0), pairs(&sg_gloss, |m| m.1)]
    }
}

/// The three errors of `lobes` against `map` (whose [`Probes`] are
/// `probes`) from their reconstruction `recon` ([`reconstruct`]) and,
/// given their prefiltered `residual`, the errors of the lighting the
/// shading's unshadowed terms see: the lobes plus the residual (E_Δ for
/// the cosine, ∫ G_g · m_Δ for the gloss kernel G_g; the raw error the
/// lobes').
pub fn errors(
    map: &EnvironmentMap,
    probes: &Probes,
    lobes: &[SgLobe],
    recon: &[[f64; 3]],
    residual: Option<&avis_pipeline::artifact::FitResidual>,
) -> (FitErrors, Option<FitErrors>) {
    let (w, h) = (map.width as usize, map.height as usize);
    // Raw: texel centres of the full map ([`reconstruct`]), reduced row by row in order.
    let rows: Vec<(f64, f64)> = (0..h)
        .into_par_iter()
        .map(|j| {
            let om = map.texel_solid_angle(j as u32);
            let (mut num, mut den) = (0.0, 0.0);
            for (s, t) in recon[j * w..(j + 1) * w].iter().zip(&map.texels[j * w..(j + 1) * w]) {
                for c in 0..3 {
                    num += om * (s[c] - t[c] as f64).powi(2);
                    den += om * (t[c] as f64).powi(2);
                }
            }
            (num, den)
        })
        .collect();
    let (num, den) = rows.iter().fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
    let raw = if den > 0.0 { (num / den).sqrt() } else { 0.0 };
    let with = |r| {
        let [cosine, gloss] = probes.prefiltered_errors(lobes, r);
        FitErrors { raw, cosine, gloss }
    };
    (with(None), residual.map(|r| with(Some(r))))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The row-table sums equal the direct sums over every texel: a 64 × 32
    /// map of random radiance with a one-texel sun, at all 512 probe normals.
    #[test]
    fn prefilters_by_rows_match_the_direct_sums() {
        let (w, h) = (64u32, 32u32);
        let mut map = super::super::random_map(w, h, 3);
        map.texels[(9 * w + 17) as usize] = [5e4, 4e4, 3e4];
        let normals = probe_normals();
        let rows = prefiltered_by_rows(&map).expect("a 2:1 map, width a multiple of 32");
        let direct = prefiltered_direct(&map, &normals);
        let peak = direct.iter().flat_map(|(c, g)| c.iter().chain(g)).fold(0.0f64, |m, v| m.max(*v));
        let mut worst = 0.0f64;
        for ((rc, rg), (dc, dg)) in rows.iter().zip(&direct) {
            for c in 0..3 {
                worst = worst.max((rc[c] - dc[c]).abs()).max((rg[c] - dg[c]).abs());
            }
        }
        println!("worst difference {:.2e} of the largest prefiltered value", worst / peak);
        assert!(worst <= 1e-5 * peak, "worst {worst}, peak {peak}");
        assert!(prefiltered_by_rows(&EnvironmentMap { width: 48, height: 24, ..map.clone() }).is_none());
    }

    /// The raw error with each lobe's row windows is the scan of every lobe
    /// at every texel, bit for bit: a 256 × 128 map of random radiance and
    /// 48 random lobes of λ from 0.5 to 2e4 (a pole-hugging one too).
    #[test]
    fn windowed_raw_error_is_the_full_scan() {
        let (w, h) = (256u32, 128u32);
        let map = super::super::random_map(w, h, 5);
        let mut u = crate::random::uniforms(17);
        let mut lobes: Vec<SgLobe> = (0..48)
            .map(|_| {
                let (z, phi) = (2.0 * u() - 1.0, std::f64::consts::TAU * u());
                let r = (1.0 - z * z).sqrt();
                SgLobe {
                    axis: glam::Vec3::new((r * phi.cos()) as f32, z as f32, (r * phi.sin()) as f32),
                    sharpness: (0.5 * 4e4f64.powf(u())) as f32,
                    amplitude: [u() as f32, u() as f32, u() as f32],
                }
            })
            .collect();
        lobes[0].axis = glam::Vec3::new(1e-4, 1.0, 0.0).normalize();
        let windowed = fit_errors(&map, &lobes).raw;
        let (mut num, mut den) = (0.0, 0.0);
        for j in 0..h as usize {
            let om = map.texel_solid_angle(j as u32);
            let (mut rn, mut rd) = (0.0, 0.0);
            for i in 0..w as usize {
                let d = map.texel_direction(i as u32, j as u32).as_dvec3();
                let mut sum = [0.0; 3];
                for (p, l, mu) in lobes.iter().map(lobe_f64) {
                    let x = 0.5 * l * (d - p).length_squared();
                    if x < RAW_CUT {
                        let e = (-x).exp();
                        for c in 0..3 {
                            sum[c] += mu[c] * e;
                        }
                    }
                }
                let t = map.texels[j * w as usize + i];
                for c in 0..3 {
                    rn += om * (sum[c] - t[c] as f64).powi(2);
                    rd += om * (t[c] as f64).powi(2);
                }
            }
            num += rn;
            den += rd;
        }
        assert_eq!(windowed.to_bits(), (num / den).sqrt().to_bits(), "{windowed} vs {}", (num / den).sqrt());
    }
}
