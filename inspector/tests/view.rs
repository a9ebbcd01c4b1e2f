//! `avis view`, headless (egui_kittest): a drag turns the orbit by the
//! documented angles and a wheel step dollies; at rest the image behind
//! the view is, bit for bit, the render of the scene with the camera the
//! view exports as TOML (through the same `--set` overrides and library
//! path `avis render` takes); scrubbing to frame k shows frame k's render;
//! closing during a render leaves no render thread behind.

use avis_inspector::view::ViewApp;
use avis_inspector::view::orbit::Orbit;
use avis_pipeline::artifact::Image;
use avis_pipeline::scene::{Override, Scene, load_scene, load_scene_with};
use avis_pipeline::{BackendChoice, Executor};
use avis_stages::render::{frame_options, render_frame};
use egui_kittest::Harness;
use std::path::PathBuf;
use std::time::{Duration, Instant};

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fixtures")
}

fn harness(scene: Scene) -> Harness<'static, ViewApp> {
    let mut app = ViewApp::new(scene, "draft", BackendChoice::Cpu);
    // Small frames: the test is about which image, not its size.
    (app.scale, app.moving_scale) = (0.2, 0.1);
    Harness::builder().with_size(egui::vec2(640.0, 300.0)).build_ui_state(|ui, app: &mut ViewApp| app.show(ui), app)
}

/// Steps the UI until the refined frame of what it asks for is on screen.
fn rest(h: &mut Harness<'static, ViewApp>) -> Image {
    let start = Instant::now();
    while !h.state().at_rest() {
        assert!(start.elapsed() < Duration::from_secs(300), "no refined frame in 300 s");
        h.step();
        std::thread::sleep(Duration::from_millis(10));
    }
    (*h.state().shown().expect("a frame").image).clone()
}

/// The image `avis render` makes of `file` with `sets` (as `--set`), at `size`.
fn render(file: &str, sets: &[String], size: (u32, u32), frame: u32) -> Image {
    let mut sets: Vec<Override> = sets.iter().map(|s| Override::parse(s).unwrap()).collect();
    sets.push(Override::parse(&format!("render.width={}", size.0)).unwrap());
    sets.push(Override::parse(&format!("render.height={}", size.1)).unwrap());
    let scene = load_scene_with(&fixtures().join(file), &sets).unwrap();
    let mut exec = Executor::new(BackendChoice::Cpu);
    render_frame(&scene, &frame_options(frame, Some("draft")), &mut exec, &mut |_| {}).unwrap().image
}

/// The view's `[camera]` TOML as `--set camera.KEY=VALUE` overrides.
fn as_sets(toml_text: &str) -> Vec<String> {
    let t: toml::Table = toml::from_str(toml_text).unwrap();
    t["camera"].as_table().unwrap().iter().map(|(k, v)| format!("camera.{k}={v}")).collect()
}

#[test]
fn a_drag_turns_the_orbit_and_the_rested_image_is_the_exported_cameras_render() {
    let scene = load_scene(&fixtures().join("scenes/default.toml")).unwrap();
    let mut h = harness(scene.clone());
    h.run_steps(3);
    let size = h.state().rest_size();
    let c = &scene.camera;
    let mut expected = Orbit::from_look(c.origin, c.target, c.up, c.fov_deg);
    // A left drag of (100, −40) points in 10-point steps from the image's middle.
    let from = egui::pos2(150.0, 150.0);
    h.hover_at(from);
    h.drag_at(from);
    h.step();
    for k in 1..=10 {
        h.hover_at(from + egui::vec2(10.0 * k as f32, -4.0 * k as f32));
        h.step();
    }
    h.drop_at(from + egui::vec2(100.0, -40.0));
    h.step();
    expected.turn(100.0, -40.0);
    let got = h.state().orbit.expect("the drag starts an orbit");
    assert!((got.yaw - expected.yaw).abs() < 1e-6 && (got.pitch - expected.pitch).abs() < 1e-6, "{got:?}");
    assert!((got.origin() - expected.origin()).length() < 1e-5);
    // At rest: the render of the scene with the exported camera, bit for bit.
    let shown = rest(&mut h);
    let toml_text = h.state().camera_toml().expect("an orbit exports its camera");
    assert_eq!((shown.width, shown.height), size);
    let want = render("scenes/default.toml", &as_sets(&toml_text), size, 0);
    assert!(shown.pixels == want.pixels, "the view's rested image differs from the render of its exported camera");
    assert!(render("scenes/default.toml", &[], size, 0).pixels != want.pixels, "the drag moved the camera");
    // "dump" writes the shown frame's dump: its image node is the shown image.
    let dir = tempfile::tempdir().unwrap();
    h.state_mut().dump_path = dir.path().join("d").display().to_string();
    h.state_mut().dump();
    let g = avis_inspector::graph::DumpGraph::open(&dir.path().join("d")).unwrap();
    let img = g.image_of(None).expect("the dump's image");
    match g.output(img).unwrap() {
        avis_pipeline::AnyArtifact::Image(i) => assert!(i.pixels == shown.pixels, "the dump holds the shown frame"),
        other => panic!("{:?}", other.kind()),
    }
    // A wheel step of 50 points dollies 9.5 % closer.
    let before = h.state().orbit.unwrap().distance;
    h.hover_at(from);
    h.event(egui::Event::MouseWheel {
        unit: egui::MouseWheelUnit::Point,
        delta: egui::vec2(0.0, 50.0),
        modifiers: egui::Modifiers::NONE,
        phase: egui::TouchPhase::Move,
        source: egui::MouseWheelSource::Unknown,
    });
    h.step();
    let after = h.state().orbit.unwrap().distance;
    assert!((after / before - (-0.1f32).exp()).abs() < 1e-5, "{before} → {after}");
}

#[test]
fn scrubbing_to_a_frame_shows_that_frames_render() {
    let scene = load_scene(&fixtures().join("scenes/animated.toml")).unwrap();
    let mut h = harness(scene);
    h.run_steps(3);
    let k = 2;
    h.state_mut().frame = k;
    let shown = rest(&mut h);
    assert_eq!(h.state().shown().unwrap().request.frame, k);
    let want = render("scenes/animated.toml", &[], h.state().rest_size(), k);
    assert!(shown.pixels == want.pixels, "frame {k} differs from `avis render --frames {k}`");
    // A knob set in the panel is the scene's `[quality]` override.
    h.state_mut().knobs.set("sg_lobes", "8").unwrap();
    let before = shown;
    let shown = rest(&mut h);
    assert!(shown.pixels != before.pixels, "8 lobes change the image");
    let want = render("scenes/animated.toml", &["quality.sg_lobes=8".into()], h.state().rest_size(), k);
    assert!(shown.pixels == want.pixels, "the knob override differs from `--set quality.sg_lobes=8`");
}

#[test]
fn closing_during_a_render_ends_its_thread() {
    let scene = load_scene(&fixtures().join("scenes/default.toml")).unwrap();
    let mut h = harness(scene);
    let start = Instant::now();
    while !h.state().render_thread().1 {
        assert!(start.elapsed() < Duration::from_secs(60), "no render started");
        h.step();
        std::thread::sleep(Duration::from_millis(5));
    }
    let alive = h.state().render_thread().0;
    assert!(alive.upgrade().is_some(), "the render thread runs");
    drop(h);
    assert!(alive.upgrade().is_none(), "the render thread was left behind");
}
