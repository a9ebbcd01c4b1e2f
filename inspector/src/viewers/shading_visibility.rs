//! `ShadingVisibility`: click a pixel of the rendered image to see its
//! shading point(s): the interpolated SSDF over the point's hemisphere
//! (re-blended from the dump's samples and SSDFs as the interpolation stage
//! does), the cells in (φ, θ), occluded (dark) or cut by an iso-line
//! (drawn), and what each cell blocks of the SG lighting's cosine-weighted
//! irradiance.

use super::ViewCtx;
use super::image::{image_widget, to_rgb8};
use crate::colour::Tonemap;
use avis_pipeline::AnyArtifact;
use avis_pipeline::artifact::{Cell, CellBoundary, ShadingVisibility};
use avis_stages::shading::cells::{PointFrame, occluded_integral};
use std::f32::consts::{FRAC_PI_2, TAU};

/// Settings.
pub struct ShadingState {
    /// The pixel picked.
    pub pixel: Option<(u32, u32)>,
    /// Zoom of the image.
    pub zoom: f32,
    /// Interpolated SSDFs computed so far, by (node, point): values on `FIELD_GRID` and D_max.
    pub fields: std::collections::HashMap<(usize, usize), (Vec<f32>, f32)>,
}

impl Default for ShadingState {
    fn default() -> Self {
        ShadingState { pixel: None, zoom: 2.0, fields: Default::default() }
    }
}

/// Grid of the interpolated-SSDF view: φ × θ over the upper hemisphere.
const FIELD_GRID: (usize, usize) = (48, 12);

/// The point's interpolated SSDF on [`FIELD_GRID`], re-blended from the
/// dump's last samples and SSDFs (the shading normal stands in for the
/// geometric one, which the artifact does not keep), with D_max.
fn interpolated_field(cx: &mut ViewCtx<'_>, p: &avis_pipeline::artifact::ShadingPoint) -> Option<(Vec<f32>, f32)> {
    use avis_stages::interpolation::blend;
    use avis_stages::primary::ShadingPointIn;
    let (_, samples) = cx.artifacts.find(cx.graph, |stage, _| stage == "spatial_sampling")?;
    let (_, ssdf) = cx.artifacts.find(cx.graph, |stage, _| stage == "distance_transform")?;
    let (_, posed) = cx.artifacts.find(cx.graph, |stage, _| stage == "pose_scene")?;
    let (AnyArtifact::SampleSet(samples), AnyArtifact::Ssdf(ssdf), AnyArtifact::PosedScene(posed)) =
        (samples.as_ref(), ssdf.as_ref(), posed.as_ref())
    else {
        return None;
    };
    if ssdf.map_count as usize != samples.samples.len() {
        return None;
    }
    let beta =
        cx.graph.nodes[cx.node].manifest.params.get("normal_tolerance_deg").and_then(|v| v.as_f64()).unwrap_or(25.0);
    let ts = avis_stages::trace::TraceScene::build(posed);
    let index = blend::SampleIndex::new(samples);
    let sp = ShadingPointIn {
        pixel: p.pixel,
        weight: p.weight,
        object: p.object,
        position: p.position,
        normal: p.normal,
        geometric: p.normal,
        uv: p.uv,
        footprint: p.footprint,
    };
    let field = blend::field(&index, samples, ssdf, &ts, &sp, (beta as f32).to_radians());
    let frame = PointFrame::new(p.normal);
    let (w, h) = FIELD_GRID;
    let values = (0..w * h)
        .map(|k| {
            let (i, j) = (k % w, k / w);
            let phi = (i as f64 + 0.5) / w as f64 * std::f64::consts::TAU;
            let theta = (j as f64 + 0.5) / h as f64 * std::f64::consts::FRAC_PI_2;
            field.d(frame.dir(phi, theta).as_vec3())
        })
        .collect();
    Some((values, ssdf.d_max))
}

/// What cell `c` blocks of ∫ L_sg (n·ω) dω at a point with normal `n`.
fn blocked(c: &Cell, n: glam::Vec3, lobes: &[avis_pipeline::artifact::SgLobe]) -> f64 {
    let frame = PointFrame::new(n);
    occluded_integral(c, 3, |node| {
        let w = frame.node_dir(node).as_vec3();
        let l: f32 = lobes.iter().map(|g| avis_pipeline::artifact::image::luminance(g.eval(w)) as f32).sum();
        [l as f64 * node.cos_theta(), 0.0, 0.0]
    })[0]
}

/// The viewer.
pub fn show(ui: &mut egui::Ui, v: &ShadingVisibility, st: &mut ShadingState, cx: &mut ViewCtx<'_>) {
    ui.label(format!(
        "{} shading points, {} stored cells (occluded or cut), {} points traced their own map",
        v.points.len(),
        v.cells.len(),
        v.own_map_count()
    ));
    let image = cx.artifacts.find(cx.graph, |stage, _| stage == "shading");
    let lighting = cx.artifacts.find(cx.graph, |stage, _| stage == "sg_lighting_fit");
    ui.horizontal_top(|ui| {
        ui.vertical(|ui| {
            ui.label("click a pixel");
            ui.add(egui::Slider::new(&mut st.zoom, 0.5..=8.0).text("zoom"));
            let tex = match &image {
                Some((ni, a)) => match a.as_ref() {
                    AnyArtifact::Image(img) if (img.width, img.height) == (v.width, v.height) => Some(
                        cx.textures
                            .get(ui.ctx(), &format!("sv_bg:{ni}"), || {
                                (img.width as usize, img.height as usize, to_rgb8(img, 0.0, Tonemap::Reinhard))
                            })
                            .clone(),
                    ),
                    _ => None,
                },
                None => None,
            };
            let tex = tex.unwrap_or_else(|| {
                // No image in the dump: cells per pixel as a grey map.
                let mut count = vec![0u32; (v.width * v.height) as usize];
                for p in &v.points {
                    count[p.pixel as usize] += p.cell_count;
                }
                let max = count.iter().copied().max().unwrap_or(1).max(1) as f32;
                cx.textures
                    .get(ui.ctx(), &format!("sv_cells:{}", cx.node), || {
                        (
                            v.width as usize,
                            v.height as usize,
                            count.iter().flat_map(|&c| [(255.0 * c as f32 / max) as u8; 3]).collect(),
                        )
                    })
                    .clone()
            });
            let (_, clicked) = image_widget(ui, &tex, (v.width, v.height), st.zoom, "pixels");
            if clicked.is_some() {
                st.pixel = clicked;
            }
        });
        ui.vertical(|ui| {
            let Some((x, y)) = st.pixel else {
                ui.label("no pixel picked");
                return;
            };
            let pix = y * v.width + x;
            let points: Vec<usize> = (0..v.points.len()).filter(|&i| v.points[i].pixel == pix).collect();
            ui.label(format!("pixel ({x}, {y}): {} shading point(s)", points.len()));
            let lobes = lighting.as_ref().and_then(|(_, a)| match a.as_ref() {
                AnyArtifact::LightingSg(sg) => Some(sg.lobes.clone()),
                _ => None,
            });
            for &i in points.iter().take(4) {
                let p = &v.points[i];
                let cells = v.cells_of(i);
                ui.label(format!(
                    "point {i}: object {}, weight {:.3}, normal {:.3?}, {} cells{}",
                    p.object,
                    p.weight,
                    p.normal,
                    cells.len(),
                    if p.traced_own_map { ", own map" } else { "" }
                ));
                if !st.fields.contains_key(&(cx.node, i))
                    && let Some(f) = interpolated_field(cx, p)
                {
                    st.fields.insert((cx.node, i), f);
                }
                if let Some((values, d_max)) = st.fields.get(&(cx.node, i)) {
                    let (w, h) = FIELD_GRID;
                    let (neg, pos) = crate::viewers::ssdf::sign_counts(values);
                    ui.label(format!(
                        "interpolated SSDF over the hemisphere (φ across, θ down to 90°): {neg} of {} directions occluded",
                        neg + pos
                    ));
                    let tex = cx
                        .textures
                        .get(ui.ctx(), &format!("sv_field:{}:{i}", cx.node), || {
                            (w, h, values.iter().flat_map(|&d| crate::colour::diverging(d, *d_max)).collect())
                        })
                        .clone();
                    ui.add(egui::Image::new((tex.id(), egui::vec2(360.0, 90.0))));
                }
                cell_plot(ui, cells);
                if let Some(lobes) = &lobes {
                    let unoccluded: f64 = lobes
                        .iter()
                        .map(|g| {
                            let c = g.axis.normalize_or(glam::Vec3::Y).dot(p.normal) as f64;
                            avis_pipeline::artifact::image::luminance(g.amplitude)
                                * avis_stages::shading::lobes::hemisphere_cosine(g.sharpness as f64, c)
                        })
                        .sum();
                    egui::Grid::new(format!("cells{i}")).striped(true).show(ui, |ui| {
                        ui.label("cell φ (°)");
                        ui.label("θ (°)");
                        ui.label("kind");
                        ui.label("blocks (of the unoccluded irradiance)");
                        ui.end_row();
                        for c in cells.iter().take(24) {
                            let b = blocked(c, p.normal, lobes);
                            ui.label(format!("{:.0}–{:.0}", c.phi[0].to_degrees(), c.phi[1].to_degrees()));
                            ui.label(format!("{:.0}–{:.0}", c.theta[0].to_degrees(), c.theta[1].to_degrees()));
                            ui.label(match c.boundary {
                                CellBoundary::Visible => "visible",
                                CellBoundary::Occluded => "occluded",
                                CellBoundary::Line { .. } => "cut (θ = kφ + b)",
                                CellBoundary::Meridian { .. } => "cut (φ = c)",
                            });
                            ui.label(format!("{:.2} %", 100.0 * b / unoccluded.max(1e-30)));
                            ui.end_row();
                        }
                    });
                }
            }
        });
    });
}

/// The cells in the (φ, θ) rectangle of the hemisphere.
fn cell_plot(ui: &mut egui::Ui, cells: &[Cell]) {
    let (rect, _) = ui.allocate_exact_size(egui::vec2(360.0, 90.0), egui::Sense::hover());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 0.0, egui::Color32::from_rgb(235, 225, 190));
    let at = |phi: f32, theta: f32| rect.min + egui::vec2(phi / TAU * rect.width(), theta / FRAC_PI_2 * rect.height());
    for c in cells {
        let r = egui::Rect::from_two_pos(at(c.phi[0], c.theta[0]), at(c.phi[1], c.theta[1]));
        match c.boundary {
            CellBoundary::Occluded => {
                painter.rect_filled(r, 0.0, egui::Color32::from_rgb(40, 50, 90));
            }
            CellBoundary::Line { k, b, .. } => {
                painter.rect_stroke(r, 0.0, (1.0, egui::Color32::from_rgb(120, 120, 160)), egui::StrokeKind::Inside);
                let e = |phi: f32| (k * phi + b).clamp(c.theta[0], c.theta[1]);
                painter.line_segment(
                    [at(c.phi[0], e(c.phi[0])), at(c.phi[1], e(c.phi[1]))],
                    (2.0, egui::Color32::from_rgb(220, 40, 40)),
                );
            }
            CellBoundary::Meridian { c: m, .. } => {
                painter.rect_stroke(r, 0.0, (1.0, egui::Color32::from_rgb(120, 120, 160)), egui::StrokeKind::Inside);
                painter
                    .line_segment([at(m, c.theta[0]), at(m, c.theta[1])], (2.0, egui::Color32::from_rgb(220, 40, 40)));
            }
            CellBoundary::Visible => {}
        }
    }
}
