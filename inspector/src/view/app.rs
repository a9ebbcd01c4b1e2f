//! The view's window: the image fills the centre (its size sets the render
//! size, times a resolution scale), a panel on the right holds the preset,
//! the shadows switch, time (play / pause / scrub / loop), the camera
//! (the scene's own, or the orbit; its `[camera]` as TOML), the last
//! frame's per-node timings and a screenshot.
//!
//! While the camera or time moves, each change asks for a quick frame: the
//! chosen preset at aa 1 and [`ViewApp::moving_scale`] of the size, which
//! reuses the preset's visibility and fits from memory; once nothing has
//! changed for [`REST_SECONDS`], the refined frame (the preset itself at
//! the full size) is asked for. Both render on the worker thread.

use super::orbit::Orbit;
use super::worker::{Frame, Request, Worker};
use crate::colour::Tonemap;
use crate::viewers::image::to_rgb8;
use avis_pipeline::quality::{KNOBS, KnobRange, QualityOverrides};
use avis_pipeline::scene::{CameraSettings, QUALITY_PRESETS, Scene};
use avis_pipeline::{BackendChoice, CacheStatus};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Seconds without a change after which the view refines.
pub const REST_SECONDS: f64 = 0.25;

/// Points of wheel per line, for wheels that report lines.
const POINTS_PER_LINE: f32 = 50.0;

/// What the view is asked to show: equal states need no new frame.
#[derive(Clone, Debug, PartialEq)]
struct Want {
    camera: Option<Orbit>,
    frame: u32,
    size: (u32, u32),
    quality: String,
    shadows: bool,
    knobs: QualityOverrides,
}

/// The application state.
pub struct ViewApp {
    scene: Arc<Scene>,
    /// The orbit, or None for the scene's own camera (keyframes included).
    pub orbit: Option<Orbit>,
    /// The frame shown.
    pub frame: u32,
    /// Playing.
    pub playing: bool,
    /// Playing loops at the last frame (else it stops).
    pub looping: bool,
    /// The preset.
    pub quality: String,
    /// Shadows (`[render] shadows`).
    pub shadows: bool,
    /// `[quality]` overrides of the preset's knobs (the scene's to start).
    pub knobs: QualityOverrides,
    /// Where stages with a GPU twin run (a change restarts the render thread).
    pub backend: BackendChoice,
    /// Render pixels per screen pixel at rest.
    pub scale: f32,
    /// Render pixels per screen pixel while moving.
    pub moving_scale: f32,
    /// Where the screenshot goes (`.exr`, `.png` or `.hdr`).
    pub screenshot_path: String,
    /// Where "dump" writes the frame's dump.
    pub dump_path: String,
    worker: Worker,
    next_id: u64,
    sent: Option<(Want, bool)>,
    changed_at: Instant,
    play_from: Option<(Instant, u32)>,
    view_size: (u32, u32),
    shown: Option<Frame>,
    texture: Option<egui::TextureHandle>,
    message: Option<String>,
    exported: Option<Arc<std::sync::Mutex<Option<String>>>>,
}

impl ViewApp {
    /// A view of `scene` under `quality` on `backend`.
    pub fn new(scene: Scene, quality: &str, backend: BackendChoice) -> ViewApp {
        let shadows = scene.render.shadows;
        let knobs = scene.quality.clone();
        ViewApp {
            knobs,
            backend,
            scene: Arc::new(scene),
            orbit: None,
            frame: 0,
            playing: false,
            looping: true,
            quality: quality.to_string(),
            shadows,
            scale: 1.0,
            moving_scale: 0.5,
            screenshot_path: "view.exr".into(),
            dump_path: "view-dump".into(),
            worker: Worker::spawn(backend),
            next_id: 0,
            sent: None,
            changed_at: Instant::now(),
            play_from: None,
            view_size: (0, 0),
            shown: None,
            texture: None,
            message: None,
            exported: None,
        }
    }

    /// Sets `slot` to the camera's `[camera]` TOML (None for the scene's
    /// own) when the view is dropped, so that whoever opened the window has
    /// it when it closes.
    pub fn export_camera_to(mut self, slot: Arc<std::sync::Mutex<Option<String>>>) -> Self {
        self.exported = Some(slot);
        self
    }

    /// The frame on screen (the newest finished one), if any.
    pub fn shown(&self) -> Option<&Frame> {
        self.shown.as_ref()
    }

    /// The render thread: alive while it is (see [`Worker::alive`]), and
    /// whether it renders now.
    pub fn render_thread(&self) -> (std::sync::Weak<()>, bool) {
        (self.worker.alive(), self.worker.busy().is_some())
    }

    /// The render size at rest for the image area now on screen.
    pub fn rest_size(&self) -> (u32, u32) {
        scaled(self.view_size, self.scale)
    }

    /// Whether the refined frame of what is asked for now is on screen.
    pub fn at_rest(&self) -> bool {
        let want = self.want(self.rest_size());
        self.shown.as_ref().is_some_and(|f| {
            f.request.refined
                && self.sent.as_ref().is_some_and(|(w, r)| *r && *w == want)
                && f.request.id + 1 == self.next_id
        })
    }

    /// The scene a request renders: the view's camera, `size`, shadows, and
    /// aa 1 when quick. [`Self::camera_toml`] describes the same camera.
    pub fn scene_for(&self, size: (u32, u32), refined: bool) -> Scene {
        let mut s = (*self.scene).clone();
        if let Some(o) = &self.orbit {
            s.camera = CameraSettings {
                origin: o.origin(),
                target: o.target,
                up: o.up,
                fov_deg: o.fov_deg,
                keys: vec![],
                gltf: None,
            };
        }
        (s.render.width, s.render.height) = size;
        s.render.shadows = self.shadows;
        s.quality = self.knobs.clone();
        if !refined {
            s.render.aa = Some(1);
        }
        s
    }

    /// The camera as the scene file's `[camera]` (None while the view
    /// shows the scene's own camera).
    pub fn camera_toml(&self) -> Option<String> {
        self.orbit.as_ref().map(Orbit::to_toml)
    }

    fn want(&self, size: (u32, u32)) -> Want {
        Want {
            camera: self.orbit,
            frame: self.frame,
            size,
            quality: self.quality.clone(),
            shadows: self.shadows,
            knobs: self.knobs.clone(),
        }
    }

    fn send(&mut self, want: Want, refined: bool) {
        let size = if refined { want.size } else { scaled(self.view_size, self.moving_scale) };
        let request = Request {
            id: self.next_id,
            scene: Arc::new(self.scene_for(size, refined)),
            frame: want.frame,
            quality: want.quality.clone(),
            refined,
        };
        self.next_id += 1;
        self.worker.request(request);
        self.sent = Some((want, refined));
    }

    /// Draws the window into `ui` (and asks for the frames it needs).
    pub fn show(&mut self, ui: &mut egui::Ui) {
        crate::app::install_fonts(ui.ctx());
        self.receive(ui.ctx());
        self.advance_time();
        egui::Panel::right("view controls").resizable(true).default_size(280.0).show(ui, |ui| self.panel(ui));
        egui::CentralPanel::default().show(ui, |ui| self.central(ui));
        self.ask(ui.ctx());
        // Escape or Ctrl+Q closes the window.
        if ui.input(|i| i.key_pressed(egui::Key::Escape) || (i.modifiers.command && i.key_pressed(egui::Key::Q))) {
            ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
        }
    }

    fn receive(&mut self, ctx: &egui::Context) {
        match self.worker.poll() {
            Some(Ok(frame)) => {
                let (w, h) = (frame.image.width as usize, frame.image.height as usize);
                let rgb = to_rgb8(&frame.image, 0.0, Tonemap::Reinhard);
                let image = egui::ColorImage::from_rgb([w, h], &rgb);
                self.texture = Some(ctx.load_texture("view", image, egui::TextureOptions::LINEAR));
                self.shown = Some(frame);
            }
            Some(Err(e)) => self.message = Some(e),
            None => {}
        }
    }

    fn advance_time(&mut self) {
        let frames = self.scene.render.frames.max(1);
        if !self.playing {
            self.play_from = None;
            return;
        }
        let (start, first) = *self.play_from.get_or_insert((Instant::now(), self.frame));
        let step = (start.elapsed().as_secs_f64() * self.scene.render.fps as f64) as u64 + first as u64;
        if step >= frames as u64 && !self.looping {
            self.frame = frames - 1;
            self.playing = false;
        } else {
            self.frame = (step % frames as u64) as u32;
        }
    }

    fn ask(&mut self, ctx: &egui::Context) {
        if self.view_size.0 == 0 || self.view_size.1 == 0 {
            ctx.request_repaint_after(Duration::from_millis(30));
            return;
        }
        let want = self.want(self.rest_size());
        match &self.sent {
            Some((w, _)) if *w == want => {}
            _ => {
                self.changed_at = Instant::now();
                self.send(want.clone(), false);
            }
        }
        let rested = self.changed_at.elapsed().as_secs_f64() >= REST_SECONDS;
        if rested && self.sent.as_ref().is_some_and(|(w, refined)| *w == want && !refined) {
            self.send(want, true);
        }
        if !self.at_rest() || self.playing {
            ctx.request_repaint_after(Duration::from_millis(30));
        }
    }

    fn central(&mut self, ui: &mut egui::Ui) {
        let rect = ui.available_rect_before_wrap();
        let ppp = ui.ctx().pixels_per_point();
        self.view_size = ((rect.width() * ppp).floor().max(1.0) as u32, (rect.height() * ppp).floor().max(1.0) as u32);
        let response = ui.allocate_rect(rect, egui::Sense::click_and_drag());
        if let Some(tex) = &self.texture {
            let uv = egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0));
            ui.painter().image(tex.id(), rect, uv, egui::Color32::WHITE);
        } else {
            ui.painter().text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "rendering…",
                egui::FontId::proportional(16.0),
                egui::Color32::GRAY,
            );
        }
        let d = response.drag_delta();
        if d != egui::Vec2::ZERO {
            if response.dragged_by(egui::PointerButton::Primary) {
                self.orbit_mut().turn(d.x, d.y);
            } else if response.dragged_by(egui::PointerButton::Secondary)
                || response.dragged_by(egui::PointerButton::Middle)
            {
                let width = rect.width();
                self.orbit_mut().pan(d.x, d.y, width);
            }
        }
        if response.hovered() {
            let wheel: f32 = ui.input(|i| {
                i.events
                    .iter()
                    .filter_map(|e| match e {
                        egui::Event::MouseWheel { unit, delta, .. } => Some(match unit {
                            egui::MouseWheelUnit::Point => delta.y,
                            egui::MouseWheelUnit::Line => delta.y * POINTS_PER_LINE,
                            egui::MouseWheelUnit::Page => delta.y * rect.height(),
                        }),
                        _ => None,
                    })
                    .sum()
            });
            if wheel != 0.0 {
                self.orbit_mut().dolly(wheel);
            }
        }
    }

    /// The orbit, started from the scene's camera at the frame shown.
    fn orbit_mut(&mut self) -> &mut Orbit {
        let (w, h) = self.rest_size();
        let (scene, t) = (&self.scene, self.scene.frame_time(self.frame));
        self.orbit.get_or_insert_with(|| {
            let (origin, target, up, fov) = scene.camera.look_at(t, w as f32 / h as f32);
            Orbit::from_look(origin, target, up, fov)
        })
    }

    fn panel(&mut self, ui: &mut egui::Ui) {
        ui.heading("avis view");
        egui::ComboBox::from_label("preset").selected_text(self.quality.clone()).show_ui(ui, |ui| {
            for p in QUALITY_PRESETS {
                ui.selectable_value(&mut self.quality, p.to_string(), *p);
            }
        });
        ui.checkbox(&mut self.shadows, "shadows");
        let before = self.backend;
        egui::ComboBox::from_label("backend").selected_text(format!("{:?}", self.backend).to_lowercase()).show_ui(
            ui,
            |ui| {
                for b in [BackendChoice::Auto, BackendChoice::Cpu, BackendChoice::Gpu] {
                    ui.selectable_value(&mut self.backend, b, format!("{b:?}").to_lowercase());
                }
            },
        );
        if self.backend != before {
            // A new thread on the new backend (the old one is cancelled and
            // joined); what it kept in memory was keyed by the old backend.
            self.worker = Worker::spawn(self.backend);
            self.sent = None;
        }
        egui::CollapsingHeader::new("knobs").show(ui, |ui| self.knob_panel(ui));
        ui.add(egui::Slider::new(&mut self.scale, 0.1..=2.0).text("resolution scale"));
        ui.add(egui::Slider::new(&mut self.moving_scale, 0.1..=1.0).text("scale while moving"));
        ui.separator();
        let frames = self.scene.render.frames.max(1);
        if frames > 1 {
            ui.horizontal(|ui| {
                if ui.button(if self.playing { "pause" } else { "play" }).clicked() {
                    self.playing = !self.playing;
                }
                ui.checkbox(&mut self.looping, "loop");
                ui.label(format!("{} fps", self.scene.render.fps));
            });
            if ui.add(egui::Slider::new(&mut self.frame, 0..=frames - 1).text("frame")).changed() {
                self.playing = false;
            }
        }
        ui.separator();
        ui.horizontal(|ui| {
            if ui.button("scene camera").clicked() {
                self.orbit = None;
            }
            ui.label(if self.orbit.is_some() { "orbit" } else { "the scene's" });
        });
        if let Some(t) = self.camera_toml() {
            ui.add(egui::Label::new(egui::RichText::new(t).monospace()).selectable(true));
        }
        ui.separator();
        ui.horizontal(|ui| {
            let label = ui.label("to");
            ui.text_edit_singleline(&mut self.screenshot_path).labelled_by(label.id);
            if ui.button("screenshot").clicked() {
                self.message = Some(self.screenshot());
            }
        });
        ui.horizontal(|ui| {
            let label = ui.label("to");
            ui.text_edit_singleline(&mut self.dump_path).labelled_by(label.id);
            if ui.button("dump").clicked() {
                self.message = Some(self.dump());
            }
            if ui.button("inspect").on_hover_text("dump the frame and open the inspector on it").clicked() {
                self.message = Some(self.inspect());
            }
        });
        if let Some(m) = &self.message {
            ui.label(m);
        }
        ui.separator();
        if let Some(f) = &self.shown {
            let kind = if f.request.refined { "refined" } else { "quick" };
            ui.label(format!(
                "frame {} ({kind}), {}×{}: {:.3} s",
                f.request.frame, f.image.width, f.image.height, f.seconds
            ));
            egui::Grid::new("timings").striped(true).show(ui, |ui| {
                for n in &f.nodes {
                    ui.label(&n.name);
                    ui.label(if n.cache == CacheStatus::Computed {
                        format!("{:.3} s", n.seconds)
                    } else {
                        "reused".into()
                    });
                    ui.end_row();
                }
            });
        }
    }

    /// Each knob of the table at the preset's value or the override, with
    /// its range; a change is an override (`[quality]` KEY).
    fn knob_panel(&mut self, ui: &mut egui::Ui) {
        let column = QUALITY_PRESETS.iter().position(|p| *p == self.quality).unwrap_or(1);
        egui::Grid::new("knobs").show(ui, |ui| {
            for k in KNOBS {
                let set = self.knobs.get(k.name);
                let mut v = set.unwrap_or(k.presets[column]);
                let (lo, hi) = match k.range {
                    KnobRange::Closed(lo, hi) | KnobRange::LeftOpen(lo, hi) => (lo, hi),
                    KnobRange::Any => (0.0, u32::MAX as f64),
                };
                let whole = k.kind != "f32";
                let name = if set.is_some() { format!("{} *", k.name) } else { k.name.to_string() };
                let label = ui.label(name).on_hover_text(k.doc);
                let speed = if whole { 0.25 } else { (hi - lo).min(1.0) * 0.005 };
                let drag = egui::DragValue::new(&mut v).range(lo..=hi).speed(speed);
                let drag = if whole { drag.fixed_decimals(0) } else { drag };
                if ui.add(drag).labelled_by(label.id).changed() && k.range.contains(v) {
                    let text = if whole { format!("{}", v.round() as u64) } else { format!("{}", v as f32) };
                    if let Err(e) = self.knobs.set(k.name, &text) {
                        self.message = Some(e.to_string());
                    }
                }
                ui.end_row();
            }
        });
        if ui.button("the scene's knobs").clicked() {
            self.knobs = self.scene.quality.clone();
        }
    }

    /// Writes the dump of the frame on screen to [`Self::dump_path`]; what happened.
    pub fn dump(&self) -> String {
        let Some(f) = &self.shown else { return "nothing on screen yet".into() };
        match f.dump(std::path::Path::new(&self.dump_path)) {
            Ok(()) => format!("dumped to {}", self.dump_path),
            Err(e) => e.to_string(),
        }
    }

    /// Dumps the frame on screen and opens `avis inspect` on it, as its own
    /// process (this window stays responsive); what happened.
    pub fn inspect(&self) -> String {
        let said = self.dump();
        if !said.starts_with("dumped") {
            return said;
        }
        let exe = match std::env::current_exe() {
            Ok(e) if e.file_stem().is_some_and(|s| s == "avis") => e,
            _ => return format!("{said}; open it with `avis inspect {}`", self.dump_path),
        };
        match std::process::Command::new(exe).arg("inspect").arg(&self.dump_path).spawn() {
            Ok(_) => format!("{said}; the inspector opens on it"),
            Err(e) => format!("{said}; the inspector did not start ({e})"),
        }
    }

    /// Writes the frame on screen to [`Self::screenshot_path`]; what happened.
    pub fn screenshot(&self) -> String {
        let Some(f) = &self.shown else { return "nothing on screen yet".into() };
        let path = std::path::PathBuf::from(&self.screenshot_path);
        match avis_pipeline::image_out::write(&path, &f.image, &Default::default()) {
            Ok(()) => format!("wrote {}", path.display()),
            Err(e) => e.to_string(),
        }
    }
}

impl Drop for ViewApp {
    /// Hands the camera to whoever opened the window (the render thread is
    /// cancelled and joined when the worker drops, right after).
    fn drop(&mut self) {
        if let Some(slot) = &self.exported {
            *slot.lock().unwrap_or_else(|p| p.into_inner()) = self.camera_toml();
        }
    }
}

impl eframe::App for ViewApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.show(ui);
    }
}

fn scaled((w, h): (u32, u32), s: f32) -> (u32, u32) {
    (((w as f32 * s).round() as u32).max(1), ((h as f32 * s).round() as u32).max(1))
}
