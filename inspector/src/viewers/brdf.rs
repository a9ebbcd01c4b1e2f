//! `BrdfSgTable`: a polar plot, in the plane of incidence, of the exact
//! GGX f·cos and of its SG fit for a chosen α and θo, with the fit error
//! of the nearest table entry.

use avis_pipeline::artifact::{BrdfParams, BrdfSgTable, Fresnel};
use avis_stages::svbrdf_sg_fit::lobes_at;
use glam::DVec3;

/// Settings.
pub struct BrdfState {
    /// GGX α.
    pub alpha: f32,
    /// View angle θo in degrees.
    pub theta_o_deg: f32,
}

impl Default for BrdfState {
    fn default() -> Self {
        BrdfState { alpha: 0.25, theta_o_deg: 45.0 }
    }
}

/// (exact, fitted) f·cos along the plane of incidence, θi from −90° to 90°.
pub fn profiles(t: &BrdfSgTable, alpha: f64, theta_o: f64) -> Vec<(f64, f64, f64)> {
    let wo = DVec3::new(theta_o.sin(), 0.0, theta_o.cos());
    let lobes = lobes_at(t, alpha, theta_o);
    let p = BrdfParams { rho_d: [0.0; 3], rho_s: [1.0; 3], alpha: alpha as f32, fresnel: Fresnel::None };
    (0..=360)
        .map(|k| {
            let ti = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * k as f64 / 360.0;
            // ωo lies at +x; the specular lobe at negative θi.
            let wi = DVec3::new(ti.sin(), 0.0, ti.cos());
            let exact = avis_stages::brdf::eval(&p, wi, wo)[0] * wi.z.max(0.0);
            let fit: f64 = lobes
                .iter()
                .map(|l| {
                    let axis = DVec3::new(l.axis.x as f64, 0.0, l.axis.z as f64).normalize();
                    l.amplitude as f64 * (-0.5 * l.sharpness as f64 * (wi - axis).length_squared()).exp()
                })
                .sum();
            (ti, exact, fit)
        })
        .collect()
}

/// The viewer.
pub fn show(ui: &mut egui::Ui, t: &BrdfSgTable, st: &mut BrdfState) {
    ui.horizontal(|ui| {
        ui.add(egui::Slider::new(&mut st.alpha, 0.001..=1.0).logarithmic(true).text("α"));
        ui.add(egui::Slider::new(&mut st.theta_o_deg, 0.0..=87.0).text("θo (°)"));
    });
    let (a, th) = (st.alpha as f64, (st.theta_o_deg as f64).to_radians());
    let ia = t
        .alphas
        .iter()
        .enumerate()
        .min_by(|x, y| ((*x.1 as f64).ln() - a.ln()).abs().total_cmp(&((*y.1 as f64).ln() - a.ln()).abs()))
        .map(|x| x.0)
        .unwrap_or(0);
    let it = t
        .theta_o
        .iter()
        .enumerate()
        .min_by(|x, y| (*x.1 as f64 - th).abs().total_cmp(&(*y.1 as f64 - th).abs()))
        .map(|x| x.0)
        .unwrap_or(0);
    let e = t.entry(ia, it);
    ui.label(format!(
        "M = {} lobes; nearest entry α = {:.4}, θo = {:.1}°: relative L2 error of f·cos {:.4}, energy error {:+.2e}",
        t.lobes_per_entry,
        t.alphas[ia],
        t.theta_o[it].to_degrees(),
        e.rel_l2_error,
        e.energy_error
    ));
    let prof = profiles(t, a, th);
    let peak = prof.iter().map(|p| p.1.max(p.2)).fold(1e-12, f64::max);
    let size = egui::vec2(ui.available_width().min(520.0), 300.0);
    let (rect, _) = ui.allocate_exact_size(size, egui::Sense::hover());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 0.0, egui::Color32::from_gray(24));
    let centre = egui::pos2(rect.center().x, rect.bottom() - 10.0);
    let scale = (rect.height() - 20.0).min(rect.width() * 0.5 - 10.0);
    let to_screen = |ti: f64, r: f64| centre + egui::vec2((ti.sin() * r) as f32, -(ti.cos() * r) as f32) * scale;
    painter.line_segment(
        [to_screen(-std::f64::consts::FRAC_PI_2, 1.0), to_screen(std::f64::consts::FRAC_PI_2, 1.0)],
        (1.0, egui::Color32::GRAY),
    );
    painter.line_segment([centre, to_screen(th, 1.0)], (1.5, egui::Color32::from_rgb(255, 220, 80)));
    let curve = |sel: fn(&(f64, f64, f64)) -> f64| -> Vec<egui::Pos2> {
        prof.iter().map(|p| to_screen(p.0, sel(p) / peak)).collect()
    };
    painter.add(egui::Shape::line(curve(|p| p.1), (2.0, egui::Color32::from_rgb(90, 200, 255))));
    painter.add(egui::Shape::line(curve(|p| p.2), (2.0, egui::Color32::from_rgb(255, 110, 90))));
    ui.horizontal(|ui| {
        ui.colored_label(egui::Color32::from_rgb(90, 200, 255), "— exact GGX f·cos");
        ui.colored_label(egui::Color32::from_rgb(255, 110, 90), "— SG fit");
        ui.colored_label(egui::Color32::from_rgb(255, 220, 80), "— ωo");
    });
}
