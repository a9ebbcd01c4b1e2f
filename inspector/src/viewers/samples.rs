//! `SampleSet`: the samples projected through the dump's camera over its
//! rendered image, and in an orbitable 3-D view, coloured by level, with
//! the count per level.

use super::ViewCtx;
use super::image::{image_widget, to_rgb8};
use crate::colour::{Tonemap, level_colour};
use avis_pipeline::AnyArtifact;
use avis_pipeline::artifact::SampleSet;
use glam::Vec3;

/// Settings.
pub struct SamplesState {
    /// Orbit yaw (radians).
    pub yaw: f32,
    /// Orbit pitch (radians).
    pub pitch: f32,
    /// Screen pixels per image pixel in the camera view.
    pub zoom: f32,
    /// The sample picked (index), shared with the map viewers.
    pub picked: Option<usize>,
    /// The frame whose camera and image the samples are drawn over (None:
    /// the selected node's frame, else the first).
    pub frame: Option<u32>,
}

impl Default for SamplesState {
    fn default() -> Self {
        SamplesState { yaw: 0.6, pitch: 0.5, zoom: 2.0, picked: None, frame: None }
    }
}

/// Samples per level (index 0 = level 1).
pub fn counts_per_level(s: &SampleSet) -> Vec<usize> {
    let top = s.samples.iter().map(|x| x.level).max().unwrap_or(0) as usize;
    let mut c = vec![0; top];
    for x in &s.samples {
        c[x.level.max(1) as usize - 1] += 1;
    }
    c
}

/// The viewer.
pub fn show(ui: &mut egui::Ui, s: &SampleSet, st: &mut SamplesState, cx: &mut ViewCtx<'_>) {
    let counts = counts_per_level(s);
    ui.horizontal(|ui| {
        ui.label(format!("{} samples, base spacing {:.4}:", s.samples.len(), s.base_spacing));
        for (l, c) in counts.iter().enumerate() {
            ui.colored_label(level_colour(l as u8 + 1), format!("level {}: {c}", l + 1));
        }
    });
    // The samples over one frame's camera and image: the selected node's
    // frame (a deforming object's samples belong to one), else the first;
    // with several frames a control picks another (a moving camera's).
    let frames = cx.graph.frames();
    let own = cx.graph.frame_of(cx.node).filter(|f| frames.contains(f));
    let mut frame = st.frame.filter(|f| frames.contains(f)).or(own).or(frames.first().copied());
    ui.add(egui::Slider::new(&mut st.zoom, 0.5..=8.0).text("zoom"));
    if let (Some(f), Some(&first), Some(&last)) = (frame.as_mut(), frames.first(), frames.last())
        && frames.len() > 1
        && ui.add(egui::DragValue::new(f).range(first..=last).prefix("frame ")).changed()
    {
        st.frame = Some(*f);
    }
    let camera = cx.graph.camera_of(frame).and_then(|i| cx.artifacts.get(cx.graph, i).ok().map(|a| (i, a)));
    let image = cx.graph.image_of(frame).and_then(|i| cx.artifacts.get(cx.graph, i).ok().map(|a| (i, a)));
    egui::ScrollArea::both().show(ui, |ui| {
        ui.horizontal_top(|ui| {
            if let Some((_, cam)) = &camera
                && let AnyArtifact::Camera(cam) = cam.as_ref()
            {
                ui.vertical(|ui| {
                    ui.label("camera view");
                    let origin = ui.cursor().min;
                    let (w, h) = (cam.width, cam.height);
                    if let Some((ni, img)) = &image
                        && let AnyArtifact::Image(img) = img.as_ref()
                    {
                        let tex = cx
                            .textures
                            .get(ui.ctx(), &format!("samples_bg:{ni}"), || {
                                (w as usize, h as usize, to_rgb8(img, 0.0, Tonemap::Reinhard))
                            })
                            .clone();
                        image_widget(ui, &tex, (w, h), st.zoom, "camera view");
                    } else {
                        ui.allocate_exact_size(egui::vec2(w as f32, h as f32) * st.zoom, egui::Sense::hover());
                    }
                    let painter = ui.painter();
                    for (i, x) in s.samples.iter().enumerate() {
                        let n = x.normal.normalize_or(Vec3::Y);
                        if n.dot(cam.origin - x.position) <= 0.0 {
                            continue; // facing away
                        }
                        if let Some((px, py)) = cam.project(x.position) {
                            let r = if st.picked == Some(i) { 4.0 } else { 1.5 };
                            painter.circle_filled(origin + egui::vec2(px, py) * st.zoom, r, level_colour(x.level));
                        }
                    }
                });
            }
            ui.vertical(|ui| {
                ui.label("3-D view (drag to orbit)");
                let (rect, resp) = ui.allocate_exact_size(egui::vec2(360.0, 360.0), egui::Sense::drag());
                if resp.dragged() {
                    st.yaw += resp.drag_delta().x * 0.01;
                    st.pitch = (st.pitch + resp.drag_delta().y * 0.01).clamp(-1.5, 1.5);
                }
                let painter = ui.painter_at(rect);
                painter.rect_filled(rect, 0.0, egui::Color32::from_gray(20));
                let (lo, hi) = s.samples.iter().fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(a, b), x| {
                    (a.min(x.position), b.max(x.position))
                });
                let (c, r) = ((lo + hi) * 0.5, ((hi - lo).length() * 0.5).max(1e-6));
                let (sy, cy) = st.yaw.sin_cos();
                let (sp, cp) = st.pitch.sin_cos();
                let right = Vec3::new(cy, 0.0, -sy);
                let up = Vec3::new(sy * sp, cp, cy * sp);
                for x in &s.samples {
                    let d = (x.position - c) / r;
                    let p = rect.center() + egui::vec2(d.dot(right), -d.dot(up)) * rect.width() * 0.45;
                    painter.circle_filled(p, 1.5, level_colour(x.level));
                }
            });
        });
    });
    ui.horizontal(|ui| {
        let mut i = st.picked.unwrap_or(0);
        if ui.add(egui::DragValue::new(&mut i).range(0..=s.samples.len().saturating_sub(1)).prefix("sample ")).changed()
        {
            st.picked = Some(i);
        }
        if let Some(x) = st.picked.and_then(|i| s.samples.get(i)) {
            ui.label(format!(
                "level {}, position {:.3?}, normal {:.3?}, spacing {:.4}",
                x.level, x.position, x.normal, x.spacing
            ));
        }
    });
}
