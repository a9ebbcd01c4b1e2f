//! The SVBRDF SG table: energy against an independent quadrature of the
//! exact BRDF, the lookup at grid points, and the hard cases (α = 0.001,
//! α = 1, grazing view).

use avis_pipeline::artifact::{BrdfParams, Fresnel};
use avis_stages::brdf::specular_cos;
use avis_stages::sg::{Weight, integrate};
use avis_stages::svbrdf_sg_fit::{
    BrdfFitParams, BrdfLookup, embedded::table_for, fit::fit_entry, fit::fit_table, lobes_at,
};
use glam::DVec3;
use std::f64::consts::PI;

/// ∫ g(ωi) dω over the hemisphere by nested adaptive quadrature in (θi, φi),
/// split around the mirror direction of (α, θo): independent of the fit's
/// GGX sampling. `tol` is the inner rule's absolute tolerance.
fn hemisphere(alpha: f64, theta_o: f64, tol: f64, g: &dyn Fn(DVec3) -> f64) -> f64 {
    let w = (2.0 * alpha).max(1e-3);
    let mut cuts = vec![0.0, PI / 2.0];
    for k in [-8.0, -2.0, -1.0, 0.0, 1.0, 2.0, 8.0] {
        let x = theta_o + k * w;
        if x > 0.0 && x < PI / 2.0 {
            cuts.push(x);
        }
    }
    cuts.sort_by(f64::total_cmp);
    let inner = |theta: f64| {
        let f = |phi: f64| {
            let wi = DVec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos());
            g(wi) * theta.sin()
        };
        // The lobe sits at φ = π (opposite ωo's azimuth).
        let mut pc = vec![0.0, 2.0 * PI];
        for k in [-8.0, -2.0, -1.0, 0.0, 1.0, 2.0, 8.0] {
            let x = PI + k * w / theta.sin().max(1e-6);
            if x > 0.0 && x < 2.0 * PI {
                pc.push(x);
            }
        }
        pc.sort_by(f64::total_cmp);
        pc.windows(2).map(|s| integrate(f, s[0], s[1], tol)).sum::<f64>()
    };
    cuts.windows(2).map(|s| integrate(inner, s[0], s[1], 10.0 * tol)).sum()
}

/// ∫ f·cos dω of the exact GGX lobe.
fn exact_energy(alpha: f64, theta_o: f64) -> f64 {
    let wo = DVec3::new(theta_o.sin(), 0.0, theta_o.cos());
    hemisphere(alpha, theta_o, 1e-11, &|wi| specular_cos(wi, wo, alpha))
}

/// The sum of a table entry's lobes at ωi (local frame).
fn fitted(lobes: &[avis_pipeline::artifact::BrdfLobe], wi: DVec3) -> f64 {
    lobes
        .iter()
        .map(|l| {
            let axis = DVec3::new(l.axis.x as f64, 0.0, l.axis.z as f64);
            l.amplitude as f64 * (-0.5 * l.sharpness as f64 * (wi - axis).length_squared()).exp()
        })
        .sum()
}

fn fitted_energy(lobes: &[avis_pipeline::artifact::BrdfLobe]) -> f64 {
    lobes
        .iter()
        .map(|l| {
            let sg = avis_stages::sg::Sg::new(
                DVec3::new(l.axis.x as f64, 0.0, l.axis.z as f64),
                l.sharpness as f64,
                l.amplitude as f64,
            );
            sg.hemisphere_integral(DVec3::Z, Weight::Flat)
        })
        .sum()
}

/// Relative L2 error of `lobes` against the exact f·cos at (α, θo) by the
/// adaptive quadrature, and the exact lobe's peak (at the mirror direction).
fn rel_l2_against_exact(lobes: &[avis_pipeline::artifact::BrdfLobe], alpha: f64, theta: f64) -> (f64, f64) {
    let wo = DVec3::new(theta.sin(), 0.0, theta.cos());
    let exact = |wi: DVec3| specular_cos(wi, wo, alpha);
    let peak = exact(DVec3::new(-theta.sin(), 0.0, theta.cos()));
    let tol = 1e-9 * peak * peak;
    let den = hemisphere(alpha, theta, tol, &|wi| exact(wi).powi(2));
    let num = hemisphere(alpha, theta, tol, &|wi| (fitted(lobes, wi) - exact(wi)).powi(2));
    ((num / den).sqrt(), peak)
}

#[test]
fn lobe_energy_is_right_within_three_percent() {
    for alpha in [0.05, 0.1, 0.25, 0.5, 1.0] {
        for theta_deg in [0.0f64, 30.0, 60.0, 80.0] {
            let theta = theta_deg.to_radians();
            let e = fit_entry(alpha, theta, 3, true, 32);
            let (want, got) = (exact_energy(alpha, theta), fitted_energy(&e.lobes));
            assert!((got - want).abs() < 0.03 * want, "α={alpha} θo={theta_deg}°: fitted {got} vs exact {want}");
            assert!(e.rel_l2_error.is_finite());
        }
    }
}

#[test]
fn the_fit_beats_a_single_lobe_and_reports_its_error() {
    // θo = 0, α = 0.25: three lobes fit f·cos far better than one.
    let one = fit_entry(0.25, 0.0, 1, false, 32);
    let three = fit_entry(0.25, 0.0, 3, false, 32);
    assert!(three.rel_l2_error < 0.5 * one.rel_l2_error, "{} vs {}", three.rel_l2_error, one.rel_l2_error);
    assert!(three.rel_l2_error < 0.10, "{}", three.rel_l2_error);
}

#[test]
fn table_lookup_reproduces_grid_entries_and_stays_finite() {
    let p = BrdfFitParams { lobes: 2, n_alpha: 4, n_theta: 3, samples: 24, horizon_lobe: true };
    let table = fit_table(&p);
    assert_eq!(table.entries.len(), 12);
    for (a, &alpha) in table.alphas.iter().enumerate() {
        for (t, &theta) in table.theta_o.iter().enumerate() {
            let got = lobes_at(&table, alpha as f64, theta as f64);
            let want = &table.entry(a, t).lobes;
            // Relative to the entry's largest amplitude: a lobe the fit switched off may hold 1e-30,
            // and its shape (what a neighbour's massive lobe in its slot shapes) does not count.
            let scale = want.iter().map(|l| l.amplitude.abs()).fold(0.0f32, f32::max);
            let mass = |l: &avis_pipeline::artifact::BrdfLobe| l.amplitude.abs() / l.sharpness.max(1e-6);
            let heaviest = want.iter().map(mass).fold(0.0f32, f32::max);
            for (g, w) in got.iter().zip(want) {
                if mass(w) > 1e-6 * heaviest {
                    assert!((g.sharpness - w.sharpness).abs() <= 1e-3 * w.sharpness, "{g:?} vs {w:?}");
                }
                assert!((g.amplitude - w.amplitude).abs() <= 1e-3 * scale, "{g:?} vs {w:?}");
            }
        }
    }
    // Hard cases: α = 0.001 and 1, grazing view n·ωo = 1e-4, view below the surface.
    for alpha in [0.001f32, 0.003, 1.0] {
        for cos_o in [1.0f64, 0.5, 1e-4] {
            let params = BrdfParams { rho_d: [0.1; 3], rho_s: [0.7; 3], alpha, fresnel: Fresnel::Schlick };
            let n = DVec3::new(0.0, 1.0, 0.0);
            let wo = DVec3::new((1.0 - cos_o * cos_o).sqrt(), cos_o, 0.0);
            for (sg, s) in BrdfLookup::new(&table).world_lobes(&params, n, wo) {
                assert!(sg.axis.is_finite() && sg.lambda.is_finite() && sg.lambda > 0.0 && sg.mu.is_finite());
                assert!(s.iter().all(|x| x.is_finite() && *x >= 0.0));
            }
        }
        let params = BrdfParams { rho_d: [0.1; 3], rho_s: [0.7; 3], alpha, fresnel: Fresnel::None };
        assert!(
            BrdfLookup::new(&table).world_lobes(&params, DVec3::Y, -DVec3::Y).is_empty(),
            "no lobes for a view below the surface"
        );
    }
    for e in &table.entries {
        assert!(e.rel_l2_error.is_finite() && e.energy_error.is_finite());
        // Two positive lobes, then the horizon lobe, which is never positive.
        assert_eq!(e.lobes.len(), 3);
        for (k, l) in e.lobes.iter().enumerate() {
            assert!(l.sharpness.is_finite() && l.sharpness > 0.0 && l.amplitude.is_finite());
            assert!(if k < 2 { l.amplitude >= 0.0 } else { l.amplitude <= 0.0 }, "lobe {k}: {l:?}");
        }
    }
}

/// The default table (M = 4 and the horizon lobe), checked entry by entry
/// against an adaptive quadrature of the exact lobe: the relative L2 error
/// of f·cos is under 10 % for α ≥ 0.05 and θo ≤ 60° (the target),
/// the table reports it truthfully, and the fitted f·cos is nowhere
/// negative by more than 1 % of its peak (a negative lobe must not make the
/// BRDF subtract light).
#[test]
fn default_table_is_within_ten_percent_for_alpha_from_005_and_theta_to_60() {
    // The shipped table (`embedded_tables_are_a_fresh_fit` holds it to a fresh fit).
    let table = table_for(&BrdfFitParams::default()).0.into_owned();
    let mut worst = 0.0f64;
    for (a, &alpha) in table.alphas.iter().enumerate() {
        for (t, &theta) in table.theta_o.iter().enumerate() {
            let (alpha, theta) = (alpha as f64, theta as f64);
            if alpha < 0.0499 || theta > 60f64.to_radians() {
                continue;
            }
            let e = table.entry(a, t);
            let (rel, peak) = rel_l2_against_exact(&e.lobes, alpha, theta);
            worst = worst.max(rel);
            let deg = theta.to_degrees();
            assert!(rel < 0.10, "α {alpha:.3} θo {deg:.0}°: rel. L2 {rel:.4}");
            let reported = e.rel_l2_error as f64;
            assert!(
                (rel - reported).abs() < 0.1 * rel + 2e-3,
                "α {alpha:.3} θo {deg:.0}°: the table says {reported:.4}, the quadrature {rel:.4}"
            );
            let lowest = (0..=90)
                .flat_map(|i| (0..=36).map(move |j| (i as f64 * PI / 180.0, j as f64 * PI / 36.0)))
                .map(|(th, ph)| fitted(&e.lobes, DVec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos())))
                .fold(f64::INFINITY, f64::min);
            assert!(lowest > -0.01 * peak, "α {alpha:.3} θo {deg:.0}°: f·cos reaches {lowest} (peak {peak})");
        }
    }
    println!("worst relative L2 error for α ≥ 0.05, θo ≤ 60°: {worst:.4}");
}

/// What a shading point between entries sees: the lookup's blend of four
/// entries' lobes, at the centre (ln α, θo halfway) of every grid cell with
/// α ≥ 0.05 and θo ≤ 60°, against the adaptive quadrature of the exact
/// lobe. A blend of lobes that are not the same lobes in the four entries
/// is no fit (before the table kept its lobes in their slots it erred by up
/// to 0.53 there); the bound is the entries' 10 % plus the blend's 2 %.
/// `fit::lobes_error` (what `avis fit-brdf` prints) must agree, and at an
/// entry give the entry's own error.
#[test]
fn lookups_between_entries_stay_within_twelve_percent() {
    use avis_stages::svbrdf_sg_fit::fit::{lobes_error, midway_errors};
    let p = BrdfFitParams::default();
    let table = table_for(&p).0.into_owned();
    for (a, &alpha) in table.alphas.iter().enumerate().step_by(5) {
        for (t, &theta) in table.theta_o.iter().enumerate().step_by(3) {
            let e = table.entry(a, t);
            let again = lobes_error(&e.lobes, alpha as f64, theta as f64, p.samples, p.horizon_lobe);
            assert!(
                (again - e.rel_l2_error as f64).abs() < 1e-4 * again + 1e-6,
                "entry ({a}, {t}): {again} vs {}",
                e.rel_l2_error
            );
        }
    }
    let look = BrdfLookup::new(&table);
    let mut worst = 0.0f64;
    for (alpha, theta, reported) in midway_errors(&table, &p) {
        if alpha < 0.0499 || theta > 60f64.to_radians() {
            continue;
        }
        let (rel, _) = rel_l2_against_exact(&look.lobes_at(alpha, theta), alpha, theta);
        worst = worst.max(rel);
        let deg = theta.to_degrees();
        assert!(rel < 0.12, "α {alpha:.3} θo {deg:.0}°: the lookup's rel. L2 {rel:.4}");
        assert!(
            (rel - reported).abs() < 0.1 * rel + 2e-3,
            "α {alpha:.3} θo {deg:.0}°: lobes_error says {reported:.4}, the quadrature {rel:.4}"
        );
    }
    println!("worst relative L2 error midway between entries, α ≥ 0.05, θo ≤ 60°: {worst:.4}");
}

/// Anywhere in a cell of every shipped table (a 6 × 6 scan of each cell
/// from its first corner, so the middles of its edges too, every α and
/// θo), the lookup's rel. L2 error of f·cos is at most the worst of the
/// cell's four entries plus 0.15 for α ≥ 0.05 (measured 0.03 / 0.10 / 0.04
/// on the M = 2, M = 4 and 32 × 24 tables) and plus 0.4 below (0.25 / 0.12 /
/// 0.34, where the λ cap leaves the entries themselves 0.3–0.97 off):
/// what the blend adds to what the entries err. Fitted entry by entry, with
/// ln |a| blended, the blend added 0.20 at α ≥ 0.7 and 78 between the
/// 32 × 24 table's α entries 0.00125 and 0.00156 at θo 0 (a near-mirror
/// seen head-on); the joint fit (`svbrdf_sg_fit::joint`) fits the blend
/// itself, and the blend takes each slot's mass over the hemisphere
/// linearly. When a slot's massless lobe (the horizon lobe at λ = 0 or 1e5,
/// |a| ≈ 1e-3) still shaped the blend, the 32 × 24 table erred by 3.5 at
/// α 0.2, θo 12°: fireflies on a smooth sphere at `high`.
#[test]
fn lookups_anywhere_in_a_cell_add_little_to_its_entries_error() {
    use avis_stages::svbrdf_sg_fit::embedded::{EMBEDDED, embedded, embedded_params};
    use avis_stages::svbrdf_sg_fit::fit::lobes_error;
    let mut failures = vec![];
    for k in 0..EMBEDDED.len() {
        let p = embedded_params(k);
        let table = embedded(&p).expect("a shipped table");
        let look = BrdfLookup::new(table);
        let (na, nt) = (table.alphas.len(), table.theta_o.len());
        // (excess, α, θo in degrees, rel. L2) for α ≥ 0.05 and below.
        let mut worst = [(0.0f64, 0.0, 0.0, 0.0); 2];
        for a in 0..na - 1 {
            for t in 0..nt - 1 {
                let corners = [(a, t), (a + 1, t), (a, t + 1), (a + 1, t + 1)];
                let bound = corners.iter().map(|&(i, j)| table.entry(i, j).rel_l2_error as f64).fold(0.0, f64::max);
                for i in 0..6 {
                    for j in 0..6 {
                        let (fa, ft) = (i as f64 / 6.0, j as f64 / 6.0);
                        let alpha = (table.alphas[a] as f64).powf(1.0 - fa) * (table.alphas[a + 1] as f64).powf(fa);
                        let theta = table.theta_o[t] as f64 * (1.0 - ft) + table.theta_o[t + 1] as f64 * ft;
                        let e = lobes_error(&look.lobes_at(alpha, theta), alpha, theta, p.samples, p.horizon_lobe);
                        let w = &mut worst[usize::from(alpha < 0.05)];
                        if e - bound > w.0 {
                            *w = (e - bound, alpha, theta.to_degrees(), e);
                        }
                    }
                }
            }
        }
        for ((excess, alpha, deg, e), (range, limit)) in worst.into_iter().zip([("α ≥ 0.05", 0.15), ("α < 0.05", 0.4)])
        {
            println!(
                "table {:?}, {range}: the lookup's largest excess over its cell's entries {excess:.4} (α {alpha:.4}, θo {deg:.1}°, rel. L2 {e:.4})",
                EMBEDDED[k]
            );
            if excess > limit {
                failures.push(format!(
                    "table {:?}: α {alpha:.4} θo {deg:.1}°: rel. L2 {e:.4}, {excess:.4} over its cell's entries (bound {limit})",
                    EMBEDDED[k]
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// Between entries a lookup keeps the exact energy ∫ f·cos dω: at a point
/// off the entries and off the finer energy grid (`ENERGY_STEPS`) of every
/// cell of the default table with α ≥ 0.05 (below, the independent
/// quadrature is slow), within 0.5 % of the adaptive quadrature of the
/// exact lobe (measured +0.33 %, α 0.12, θo 84°). The blend of the four entries
/// energies alone read up to 2.3 % too dark (α 0.025, θo 83°).
#[test]
fn lookups_between_entries_keep_the_exact_energy() {
    use avis_stages::svbrdf_sg_fit::embedded::{EMBEDDED, embedded, embedded_params};
    let mut worst = (0.0f64, 0.0, 0.0);
    for k in (0..EMBEDDED.len()).filter(|&k| EMBEDDED[k] == (4, 16, 12)) {
        let table = embedded(&embedded_params(k)).expect("a shipped table");
        let look = BrdfLookup::new(table);
        for a in 0..table.alphas.len() - 1 {
            if table.alphas[a] < 0.05 {
                continue;
            }
            for t in 0..table.theta_o.len() - 1 {
                let (fa, ft) = (0.37, 0.61);
                let alpha = (table.alphas[a] as f64).powf(1.0 - fa) * (table.alphas[a + 1] as f64).powf(fa);
                let theta = table.theta_o[t] as f64 * (1.0 - ft) + table.theta_o[t + 1] as f64 * ft;
                let r = fitted_energy(&look.lobes_at(alpha, theta)) / exact_energy(alpha, theta) - 1.0;
                if r.abs() > worst.0.abs() {
                    worst = (r, alpha, theta.to_degrees());
                }
            }
        }
    }
    let (r, alpha, deg) = worst;
    println!("the lookup's worst energy error between entries: {:+.3} % (α {alpha:.4}, θo {deg:.1}°)", 100.0 * r);
    assert!(r.abs() < 0.005, "α {alpha:.4} θo {deg:.1}°: energy off by {:+.3} %", 100.0 * r);
}

/// Past the table's last θo (87°) a lookup keeps the 87° entry's lobes but
/// scales their energy to the exact lobe's (`GRAZING_DEG`): against the
/// adaptive quadrature of the exact GGX f·cos, within 2 % up to 89.9°
/// (measured ≤ 0.7 %; the 87° entry alone gave up to 5.2 % too little).
#[test]
fn lookups_past_the_last_theta_keep_the_exact_energy() {
    let p = BrdfFitParams::default();
    let table = avis_stages::svbrdf_sg_fit::embedded::embedded(&p).expect("the shipped table");
    let look = BrdfLookup::new(table);
    let last = *table.theta_o.last().unwrap() as f64;
    for alpha in [0.05, 0.2, 0.5, 1.0] {
        for deg in [88.0f64, 89.0, 89.5, 89.9] {
            let theta = deg.to_radians();
            let exact = exact_energy(alpha, theta);
            let got = fitted_energy(&look.lobes_at(alpha, theta));
            let clamped = fitted_energy(&look.lobes_at(alpha, last));
            println!("α {alpha} θo {deg}°: exact {exact:.5}, lookup {got:.5}, the 87° entry {clamped:.5}");
            assert!((got / exact - 1.0).abs() < 0.02, "α {alpha} θo {deg}°: lookup {got:.5} vs exact {exact:.5}");
        }
    }
}
