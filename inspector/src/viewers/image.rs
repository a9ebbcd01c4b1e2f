//! HDR images: exposure, tonemap, zoom and pan, a pixel probe, and a
//! false-colour difference against another image of the dump (e.g. the
//! reference) with the error metrics.

use super::ViewCtx;
use crate::colour::{Tonemap, display};
use avis_pipeline::AnyArtifact;
use avis_pipeline::artifact::Image;
use avis_pipeline::metrics::{self, compare};

/// The image viewer's settings.
pub struct ImageState {
    /// Exposure in stops.
    pub exposure: f32,
    /// Tonemap.
    pub tonemap: Tonemap,
    /// Screen pixels per image pixel.
    pub zoom: f32,
    /// Node of the image to compare with.
    pub compare_with: Option<usize>,
    /// The relative error shown as white in the difference view.
    pub diff_max: f32,
    /// The last pixel clicked (x, y).
    pub picked: Option<(u32, u32)>,
}

impl Default for ImageState {
    fn default() -> Self {
        ImageState {
            exposure: 0.0,
            tonemap: Tonemap::Reinhard,
            zoom: 2.0,
            compare_with: None,
            diff_max: 0.25,
            picked: None,
        }
    }
}

/// RGB bytes of `img` as displayed.
pub fn to_rgb8(img: &Image, exposure: f32, tonemap: Tonemap) -> Vec<u8> {
    img.pixels.iter().flat_map(|&p| display(p, exposure, tonemap)).collect()
}

/// The pixel under the pointer and the pixel clicked, if any.
pub type PixelHits = (Option<(u32, u32)>, Option<(u32, u32)>);

/// Shows `tex` (`w × h` texels) at `zoom`, named `label` for screen readers
/// and tests, and returns the hovered and the clicked pixel.
pub fn image_widget(
    ui: &mut egui::Ui,
    tex: &egui::TextureHandle,
    (w, h): (u32, u32),
    zoom: f32,
    label: &str,
) -> PixelHits {
    let size = egui::vec2(w as f32 * zoom, h as f32 * zoom);
    let resp = ui.add(egui::Image::new((tex.id(), size)).sense(egui::Sense::click()));
    resp.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Image, true, label));
    let to_px = |p: egui::Pos2| {
        let q = (p - resp.rect.min) / zoom;
        (q.x >= 0.0 && q.y >= 0.0 && (q.x as u32) < w && (q.y as u32) < h).then_some((q.x as u32, q.y as u32))
    };
    let hovered = resp.hover_pos().and_then(to_px);
    let clicked = if resp.clicked() { resp.interact_pointer_pos().and_then(to_px) } else { None };
    (hovered, clicked)
}

/// The image viewer.
pub fn show(ui: &mut egui::Ui, img: &Image, st: &mut ImageState, cx: &mut ViewCtx<'_>) {
    ui.horizontal(|ui| {
        ui.add(egui::Slider::new(&mut st.exposure, -10.0..=10.0).text("exposure (stops)"));
        egui::ComboBox::from_label("tonemap").selected_text(st.tonemap.name()).show_ui(ui, |ui| {
            for t in Tonemap::ALL {
                ui.selectable_value(&mut st.tonemap, t, t.name());
            }
        });
        ui.add(egui::Slider::new(&mut st.zoom, 0.25..=16.0).logarithmic(true).text("zoom"));
    });
    // Other images of the dump to compare with.
    let others: Vec<(usize, String)> = (0..cx.graph.nodes.len())
        .filter(|&i| i != cx.node && cx.graph.nodes[i].manifest.kind == "Image")
        .map(|i| (i, cx.graph.nodes[i].manifest.name.clone()))
        .collect();
    ui.horizontal(|ui| {
        let name = st.compare_with.and_then(|i| others.iter().find(|o| o.0 == i)).map(|o| o.1.clone());
        egui::ComboBox::from_label("difference against").selected_text(name.unwrap_or_else(|| "none".into())).show_ui(
            ui,
            |ui| {
                ui.selectable_value(&mut st.compare_with, None, "none");
                for (i, n) in &others {
                    ui.selectable_value(&mut st.compare_with, Some(*i), n);
                }
            },
        );
        if st.compare_with.is_some() {
            ui.add(egui::Slider::new(&mut st.diff_max, 0.01..=1.0).logarithmic(true).text("white at rel. error"));
        }
    });
    let other = st.compare_with.and_then(|i| match cx.artifacts.get(cx.graph, i) {
        Ok(a) => match a.as_ref() {
            AnyArtifact::Image(o) if (o.width, o.height) == (img.width, img.height) => Some((i, o.clone())),
            _ => None,
        },
        Err(_) => None,
    });
    if let Some((_, o)) = &other {
        let m = compare(img, o, None);
        ui.label(format!(
            "against {}: rel. RMSE {:.4}, per-pixel rel. error p50 {:.4} p90 {:.4} p99 {:.4}, bias {}",
            cx.graph.nodes[st.compare_with.unwrap_or(0)].manifest.name,
            m.rel_rmse,
            m.p50,
            m.p90,
            m.p99,
            m.bias_text()
        ));
    }
    let key = format!("img:{}:{:.2}:{:?}", cx.node, st.exposure, st.tonemap);
    let (e, t) = (st.exposure, st.tonemap);
    let tex = cx.textures.get(ui.ctx(), &key, || (img.width as usize, img.height as usize, to_rgb8(img, e, t))).clone();
    let mut probe = None;
    egui::ScrollArea::both().id_salt("image_scroll").show(ui, |ui| {
        ui.horizontal_top(|ui| {
            let (h, c) = image_widget(ui, &tex, (img.width, img.height), st.zoom, "image");
            probe = h;
            if c.is_some() {
                st.picked = c;
            }
            if let Some((oi, o)) = &other {
                let key = format!("diff:{}:{}:{:.3}", cx.node, oi, st.diff_max);
                let dm = st.diff_max as f64;
                let tex = cx
                    .textures
                    .get(ui.ctx(), &key, || {
                        let rgb = metrics::relative_error_map(img, o)
                            .iter()
                            .flat_map(|&v| metrics::false_colour(v, dm))
                            .collect();
                        (img.width as usize, img.height as usize, rgb)
                    })
                    .clone();
                let (h2, _) = image_widget(ui, &tex, (img.width, img.height), st.zoom, "difference");
                probe = probe.or(h2);
            }
        });
    });
    let at = probe.or(st.picked);
    if let Some((x, y)) = at {
        let v = img.get(x, y);
        ui.label(format!("pixel ({x}, {y}): RGB {:.4} {:.4} {:.4}", v[0], v[1], v[2]));
    }
}
