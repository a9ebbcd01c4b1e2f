//! `VisibilityMaps` and `Ssdf`: one sample's binary map and its SSDF as a
//! heat map with the zero contour, in the (φ, θ) rectangle and as a polar
//! hemisphere (centre = the normal, rim = θmax).

use super::ViewCtx;
use crate::colour::diverging;
use avis_pipeline::artifact::{MapLayout, Ssdf, VisibilityMaps};
use std::f32::consts::TAU;

/// Settings.
pub struct SsdfState {
    /// The sample shown.
    pub sample: usize,
    /// Screen pixels per texel in the rectangle view.
    pub texel_px: f32,
}

impl Default for SsdfState {
    fn default() -> Self {
        SsdfState { sample: 0, texel_px: 24.0 }
    }
}

/// Values of one map in texel order (j·Nφ + i), as f32 (±1 for binary maps).
fn rect_rgb(layout: &MapLayout, v: &[f32], max: f32) -> Vec<u8> {
    v.iter().take(layout.texels()).flat_map(|&x| diverging(x, max)).collect()
}

/// A `size × size` polar image of the map: radius θ/θmax, angle φ.
pub fn polar_rgb(layout: &MapLayout, v: &[f32], max: f32, size: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(size * size * 3);
    for y in 0..size {
        for x in 0..size {
            let (dx, dy) = ((x as f32 + 0.5) / size as f32 * 2.0 - 1.0, (y as f32 + 0.5) / size as f32 * 2.0 - 1.0);
            let r = (dx * dx + dy * dy).sqrt();
            if r > 1.0 {
                out.extend([16, 16, 16]);
                continue;
            }
            let phi = (-dy).atan2(dx).rem_euclid(TAU);
            let i = ((phi / TAU * layout.n_phi as f32) as u32).min(layout.n_phi - 1);
            let j = ((r * layout.n_theta as f32) as u32).min(layout.n_theta - 1);
            out.extend(diverging(v[(j * layout.n_phi + i) as usize], max));
        }
    }
    out
}

/// Counts of (negative, positive) values: a view with both has a boundary.
pub fn sign_counts(v: &[f32]) -> (usize, usize) {
    (v.iter().filter(|&&x| x < 0.0).count(), v.iter().filter(|&&x| x >= 0.0).count())
}

fn map_views(
    ui: &mut egui::Ui,
    layout: &MapLayout,
    v: &[f32],
    max: f32,
    st: &mut SsdfState,
    key: String,
    cx: &mut ViewCtx<'_>,
) {
    let (w, h) = (layout.n_phi as usize, layout.n_theta as usize);
    let rect = cx.textures.get(ui.ctx(), &format!("{key}:rect"), || (w, h, rect_rgb(layout, v, max))).clone();
    let polar =
        cx.textures.get(ui.ctx(), &format!("{key}:polar"), || (192, 192, polar_rgb(layout, v, max, 192))).clone();
    let (neg, pos) = sign_counts(v);
    ui.label(format!(
        "{neg} texels occluded (D < 0, blue), {pos} visible (D ≥ 0, red); θ from 0 (top) to {:.1}°",
        layout.theta_max.to_degrees()
    ));
    ui.add(egui::Slider::new(&mut st.texel_px, 2.0..=48.0).text("texel size (px)"));
    ui.horizontal_top(|ui| {
        let size = egui::vec2(w as f32, h as f32) * st.texel_px;
        let resp = ui.add(egui::Image::new((rect.id(), size)));
        // Zero contour: texel edges whose two sides differ in sign.
        let painter = ui.painter();
        let o = resp.rect.min;
        let t = st.texel_px;
        for j in 0..h {
            for i in 0..w {
                let a = v[j * w + i] >= 0.0;
                let right = v[j * w + (i + 1) % w] >= 0.0;
                if a != right {
                    let x = o.x + (i + 1) as f32 * t;
                    painter.line_segment(
                        [egui::pos2(x, o.y + j as f32 * t), egui::pos2(x, o.y + (j + 1) as f32 * t)],
                        (2.0, egui::Color32::BLACK),
                    );
                }
                if j + 1 < h && a != (v[(j + 1) * w + i] >= 0.0) {
                    let y = o.y + (j + 1) as f32 * t;
                    painter.line_segment(
                        [egui::pos2(o.x + i as f32 * t, y), egui::pos2(o.x + (i + 1) as f32 * t, y)],
                        (2.0, egui::Color32::BLACK),
                    );
                }
            }
        }
        ui.add(egui::Image::new((polar.id(), egui::vec2(192.0, 192.0))));
    });
}

fn pick(ui: &mut egui::Ui, st: &mut SsdfState, count: u32) {
    ui.add(egui::DragValue::new(&mut st.sample).range(0..=count.saturating_sub(1) as usize).prefix("sample "));
    st.sample = st.sample.min(count.saturating_sub(1) as usize);
}

/// Binary maps.
pub fn show_maps(ui: &mut egui::Ui, m: &VisibilityMaps, st: &mut SsdfState, cx: &mut ViewCtx<'_>) {
    ui.label(format!(
        "{} maps of {} × {} texels, {} rays traced",
        m.map_count, m.layout.n_phi, m.layout.n_theta, m.rays_traced
    ));
    if m.map_count == 0 {
        return;
    }
    pick(ui, st, m.map_count);
    let v: Vec<f32> = (0..m.layout.texels()).map(|t| if m.visible(st.sample, t) { 1.0 } else { -1.0 }).collect();
    map_views(ui, &m.layout, &v, 1.0, st, format!("maps:{}:{}", cx.node, st.sample), cx);
}

/// Signed distance fields.
pub fn show_ssdf(ui: &mut egui::Ui, s: &Ssdf, st: &mut SsdfState, cx: &mut ViewCtx<'_>) {
    ui.label(format!(
        "{} SSDFs of {} × {} texels, |D| ≤ D_max = {:.3} rad",
        s.map_count, s.layout.n_phi, s.layout.n_theta, s.d_max
    ));
    if s.map_count == 0 {
        return;
    }
    pick(ui, st, s.map_count);
    let v = s.map(st.sample).to_vec();
    map_views(ui, &s.layout, &v, s.d_max, st, format!("ssdf:{}:{}", cx.node, st.sample), cx);
}
