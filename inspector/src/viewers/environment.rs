//! Environment maps and their SG fit: the map, the reconstruction from the
//! lobes, the difference, and the lobe axes overlaid (circle radius ~ 1/√λ).

use super::ViewCtx;
use super::image::{image_widget, to_rgb8};
use crate::colour::Tonemap;
use avis_pipeline::AnyArtifact;
use avis_pipeline::artifact::{EnvironmentMap, Image, LightingSg};
use avis_pipeline::artifact::{direction_of_uv, uv_of_direction};
use avis_pipeline::metrics;

/// Settings.
pub struct EnvState {
    /// Exposure in stops.
    pub exposure: f32,
    /// Screen pixels per texel.
    pub zoom: f32,
    /// Overlay the lobe axes.
    pub axes: bool,
}

impl Default for EnvState {
    fn default() -> Self {
        EnvState { exposure: -1.0, zoom: 1.0, axes: true }
    }
}

fn as_image(env: &EnvironmentMap) -> Image {
    Image { width: env.width, height: env.height, pixels: env.texels.clone() }
}

/// The lobes' sum at every texel centre of a `w × h` map.
pub fn reconstruction(sg: &LightingSg, w: u32, h: u32) -> Image {
    let pixels = (0..w * h)
        .map(|p| {
            let (u, v) = (((p % w) as f32 + 0.5) / w as f32, ((p / w) as f32 + 0.5) / h as f32);
            sg.radiance(direction_of_uv(u, v))
        })
        .collect();
    Image { width: w, height: h, pixels }
}

/// An environment map.
pub fn show_map(ui: &mut egui::Ui, env: &EnvironmentMap, st: &mut EnvState, cx: &mut ViewCtx<'_>) {
    ui.add(egui::Slider::new(&mut st.exposure, -10.0..=10.0).text("exposure (stops)"));
    ui.label(format!("{} × {} texels, from {}", env.width, env.height, env.source));
    let img = as_image(env);
    let key = format!("env:{}:{:.2}", cx.node, st.exposure);
    let e = st.exposure;
    let tex = cx
        .textures
        .get(ui.ctx(), &key, || (img.width as usize, img.height as usize, to_rgb8(&img, e, Tonemap::Reinhard)))
        .clone();
    egui::ScrollArea::both().show(ui, |ui| image_widget(ui, &tex, (img.width, img.height), st.zoom, "environment map"));
}

/// A `LightingSg`: reconstruction, the map it was fitted to, their difference and the axes.
pub fn show_lobes(ui: &mut egui::Ui, sg: &LightingSg, st: &mut EnvState, cx: &mut ViewCtx<'_>) {
    ui.horizontal(|ui| {
        ui.add(egui::Slider::new(&mut st.exposure, -10.0..=10.0).text("exposure (stops)"));
        ui.add(egui::Slider::new(&mut st.zoom, 0.25..=4.0).text("zoom"));
        ui.checkbox(&mut st.axes, "lobe axes");
    });
    let (lmin, lmax) =
        sg.lobes.iter().fold((f32::INFINITY, 0.0f32), |(a, b), l| (a.min(l.sharpness), b.max(l.sharpness)));
    ui.label(format!(
        "{} lobes, λ from {lmin:.3} to {lmax:.3e}; relative L2 error raw {:.4}, cosine-prefiltered {:.4}, gloss-prefiltered {:.4}",
        sg.lobes.len(),
        sg.rel_l2_error,
        sg.rel_l2_error_cosine,
        sg.rel_l2_error_gloss
    ));
    // The map it was fitted to: the dump's EnvironmentMap node (only that one is decoded).
    let map =
        (0..cx.graph.nodes.len()).find(|&i| cx.graph.nodes[i].manifest.kind == "EnvironmentMap").and_then(|i| match cx
            .artifacts
            .get(cx.graph, i)
            .ok()?
            .as_ref()
        {
            AnyArtifact::EnvironmentMap(m) => Some(as_image(m)),
            _ => None,
        });
    let (w, h) = map.as_ref().map(|m| (m.width, m.height)).unwrap_or((sg.source_width, sg.source_height));
    let (w, h) = (w.clamp(2, 1024), h.clamp(1, 512));
    let e = st.exposure;
    let key = format!("sg:{}:{:.2}:{w}", cx.node, e);
    let recon_tex = cx
        .textures
        .get(ui.ctx(), &key, || (w as usize, h as usize, to_rgb8(&reconstruction(sg, w, h), e, Tonemap::Reinhard)))
        .clone();
    egui::ScrollArea::both().show(ui, |ui| {
        ui.label("SG reconstruction");
        let r = ui.cursor().min;
        image_widget(ui, &recon_tex, (w, h), st.zoom, "SG reconstruction");
        if st.axes {
            let painter = ui.painter();
            for l in &sg.lobes {
                let (u, v) = uv_of_direction(l.axis.normalize_or(glam::Vec3::Y));
                let c = r + egui::vec2(u * w as f32, v * h as f32) * st.zoom;
                let radius = (w as f32 / std::f32::consts::TAU) / l.sharpness.max(1e-4).sqrt() * st.zoom;
                painter.circle_stroke(
                    c,
                    radius.clamp(2.0, w as f32 * st.zoom),
                    (1.5, egui::Color32::from_rgb(255, 60, 200)),
                );
            }
        }
        if let Some(m) = &map
            && (m.width, m.height) == (w, h)
        {
            let key = format!("sgmap:{}:{:.2}", cx.node, e);
            let map_tex =
                cx.textures.get(ui.ctx(), &key, || (w as usize, h as usize, to_rgb8(m, e, Tonemap::Reinhard))).clone();
            ui.label("environment map");
            image_widget(ui, &map_tex, (w, h), st.zoom, "environment map");
            let recon = reconstruction(sg, w, h);
            let err = metrics::compare(&recon, m, None);
            ui.label(format!("difference (relative error, white ≥ 1): rel. RMSE {:.4}", err.rel_rmse));
            let key = format!("sgdiff:{}", cx.node);
            let diff = cx
                .textures
                .get(ui.ctx(), &key, || {
                    let rgb = metrics::relative_error_map(&recon, m)
                        .iter()
                        .flat_map(|&v| metrics::false_colour(v, 1.0))
                        .collect();
                    (w as usize, h as usize, rgb)
                })
                .clone();
            image_widget(ui, &diff, (w, h), st.zoom, "difference");
        }
    });
}
