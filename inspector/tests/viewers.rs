//! The inspector, headless (egui_kittest on wgpu; lavapipe in CI): every
//! viewer renders from the fixture dump and matches its committed
//! snapshot (a few software-rasterisation levels of tolerance), clicking
//! a node and a pixel opens the panels they should, each view shows
//! non-trivial content, and a corrupt artifact gives an error panel.
//!
//! Snapshots live in `inspector/tests/snapshots`; `UPDATE_SNAPSHOTS=true
//! cargo test -p avis-inspector` rewrites them.

use avis_inspector::InspectorApp;
use avis_inspector::graph::DumpGraph;
use egui_kittest::{Harness, SnapshotOptions, kittest::Queryable as _};
use std::path::{Path, PathBuf};

fn dump() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/inspector/dump")
}

/// True when wgpu finds an adapter (lavapipe counts); otherwise the test says it was skipped.
fn have_gpu(test: &str) -> bool {
    avis_pipeline::gpu::GpuContext::for_test(test).is_some()
}

fn harness(app: InspectorApp) -> Harness<'static, InspectorApp> {
    Harness::builder()
        .with_size(egui::vec2(1100.0, 760.0))
        .wgpu()
        .build_ui_state(|ui, app: &mut InspectorApp| app.show(ui), app)
}

fn opts() -> SnapshotOptions {
    // lavapipe against other rasterisers: a few levels per pixel, on a few pixels.
    SnapshotOptions::new().threshold(2.0).max_failed_pixels(400)
}

fn open(node: &str) -> Harness<'static, InspectorApp> {
    let mut app = InspectorApp::new(DumpGraph::open(&dump()).unwrap());
    assert!(app.select(node), "fixture dump has node {node}");
    let mut h = harness(app);
    h.run();
    h
}

/// Pixels of the rendered frame whose colour satisfies `pred`.
fn count(h: &mut Harness<'_, InspectorApp>, pred: impl Fn([u8; 3]) -> bool) -> usize {
    let img = h.render().expect("render");
    img.pixels().filter(|p| pred([p[0], p[1], p[2]])).count()
}

fn click_at(h: &mut Harness<'_, InspectorApp>, pos: egui::Pos2) {
    h.event(egui::Event::PointerMoved(pos));
    for pressed in [true, false] {
        h.event(egui::Event::PointerButton {
            pos,
            button: egui::PointerButton::Primary,
            pressed,
            modifiers: Default::default(),
        });
    }
    h.run();
}

#[test]
fn image_viewer_with_difference_and_probe() {
    if !have_gpu("image_viewer_with_difference_and_probe") {
        return;
    }
    let mut h = open("shading");
    h.get_by_label("tonemap");
    let img = h.get_by_label("image").rect();
    click_at(&mut h, img.center());
    assert!(h.state().states.image.picked.is_some(), "clicking the image probes a pixel");
    h.get_by_label_contains("RGB");
    h.snapshot_options("image_viewer", &opts());
    // Not trivial: many distinct colours in the image area.
    assert!(count(&mut h, |p| p[0] > 60 && p[2] > 60) > 500);
}

#[test]
fn clicking_a_node_opens_its_viewer() {
    if !have_gpu("clicking_a_node_opens_its_viewer") {
        return;
    }
    let mut h = open("camera");
    h.get_by_label("distance_transform").click();
    h.run();
    assert_eq!(h.state().selected, h.state().graph.nodes.iter().position(|n| n.manifest.name == "distance_transform"));
    h.get_by_label_contains("SSDFs of");
}

#[test]
fn ssdf_viewer_shows_both_signs() {
    if !have_gpu("ssdf_viewer_shows_both_signs") {
        return;
    }
    let mut h = open("distance_transform");
    // The sample whose upper hemisphere is most evenly split (a floor sample beside a box).
    let (ssdf_neg, ssdf_pos) = {
        let a = h.state().graph.output(h.state().selected.unwrap()).unwrap();
        let avis_pipeline::AnyArtifact::Ssdf(s) = a else { panic!("SSDF") };
        let upper = |m: usize, occluded: bool| {
            let l = &s.layout;
            (0..l.texels())
                .filter(|&t| {
                    l.texel_center(t as u32 % l.n_phi, t as u32 / l.n_phi).1 < 1.5 && (s.map(m)[t] < 0.0) == occluded
                })
                .count()
        };
        let m = (0..s.map_count as usize).max_by_key(|&m| upper(m, true).min(upper(m, false))).expect("samples");
        assert!(upper(m, true) > 0 && upper(m, false) > 0, "some sample is partly occluded above its horizon");
        h.state_mut().states.ssdf.sample = m;
        avis_inspector::viewers::ssdf::sign_counts(s.map(m))
    };
    h.run();
    h.snapshot_options("ssdf_viewer", &opts());
    assert!(ssdf_neg > 0 && ssdf_pos > 0);
    // Both ends of the diverging ramp are on screen.
    assert!(count(&mut h, |p| p[2] > 150 && p[0] < 120) > 50, "blue (occluded) texels drawn");
    assert!(count(&mut h, |p| p[0] > 150 && p[2] < 120) > 50, "red (visible) texels drawn");
}

#[test]
fn maps_samples_lighting_and_brdf_viewers() {
    if !have_gpu("maps_samples_lighting_and_brdf_viewers") {
        return;
    }
    let mut results = egui_kittest::SnapshotResults::new();
    for (node, name, label) in [
        ("visibility_maps.l2", "maps_viewer", "maps of"),
        ("spatial_sampling.l2", "samples_viewer", "level 1:"),
        ("sg_lighting_fit", "lighting_viewer", "lobes, λ from"),
        ("environment", "environment_viewer", "texels, from"),
        ("svbrdf_sg_fit", "brdf_viewer", "relative L2 error of f·cos"),
    ] {
        let mut h = open(node);
        h.get_by_label_contains(label);
        h.snapshot_options(name, &opts());
        let lit = count(&mut h, |p| p.iter().any(|&c| c > 100));
        assert!(lit > 2000, "{node}: the view is nearly empty ({lit} lit pixels)");
        results.extend_harness(&mut h);
    }
    results.unwrap();
}

#[test]
fn clicking_a_pixel_shows_its_cells() {
    if !have_gpu("clicking_a_pixel_shows_its_cells") {
        return;
    }
    let mut h = open("interpolation");
    h.get_by_label("no pixel picked");
    // A floor pixel just below the glossy box, where the box occludes part of the hemisphere.
    let v = {
        let a = h.state().graph.output(h.state().selected.unwrap()).unwrap();
        let avis_pipeline::AnyArtifact::ShadingVisibility(v) = a else { panic!("ShadingVisibility") };
        v
    };
    let (i, _) = v
        .points
        .iter()
        .enumerate()
        // A pixel shaded at one point, so that its panel shows one set of blocks.
        .filter(|(_, p)| p.cell_count > 6 && v.points.iter().filter(|q| q.pixel == p.pixel).count() == 1)
        .max_by_key(|(_, p)| p.cell_count)
        .expect("occluded points");
    let (x, y) = (v.points[i].pixel % v.width, v.points[i].pixel / v.width);
    let rect = h.get_by_label("pixels").rect();
    let zoom = h.state().states.shading.zoom;
    click_at(&mut h, rect.min + egui::vec2((x as f32 + 0.5) * zoom, (y as f32 + 0.5) * zoom));
    assert_eq!(h.state().states.shading.pixel, Some((x, y)));
    h.get_by_label_contains("shading point(s)");
    h.get_by_label("blocks (of the unoccluded irradiance)");
    h.get_by_label_contains("interpolated SSDF over the hemisphere");
    // The point is partly occluded: its interpolated SSDF has both signs.
    let (neg, pos) = h
        .state()
        .states
        .shading
        .fields
        .values()
        .map(|(v, _)| avis_inspector::viewers::ssdf::sign_counts(v))
        .next()
        .unwrap();
    assert!(neg > 0 && pos > 0, "{neg} occluded, {pos} visible");
    h.snapshot_options("shading_visibility_viewer", &opts());
}

#[test]
fn a_corrupt_artifact_shows_an_error_panel() {
    if !have_gpu("a_corrupt_artifact_shows_an_error_panel") {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    // A fixed directory name: the graph panel shows it, and the snapshot must not change from run to run.
    let dir = tmp.path().join("corrupt_dump");
    std::fs::create_dir(&dir).unwrap();
    for e in std::fs::read_dir(dump()).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), dir.join(e.file_name())).unwrap();
    }
    let f = dir.join("distance_transform.avis");
    let mut bytes = std::fs::read(&f).unwrap();
    let n = bytes.len();
    bytes[n - 10] ^= 0xff;
    std::fs::write(&f, bytes).unwrap();
    std::fs::remove_file(dir.join("camera.avis")).unwrap();
    let mut app = InspectorApp::new(DumpGraph::open(&dir).unwrap());
    assert!(app.select("distance_transform"));
    let mut h = harness(app);
    h.run();
    h.get_by_label("cannot show this node's artifact");
    // The decoder's message names the file by its (temporary) path: masked in the snapshot.
    let message = h.get_by_label_contains("digest").rect();
    h.mask(message);
    h.get_by_label("✖ corrupt");
    h.get_by_label("○ missing");
    h.snapshot_options("corrupt_artifact", &opts());
}

#[test]
fn image_difference_against_another_image_of_the_dump() {
    if !have_gpu("image_difference_against_another_image_of_the_dump") {
        return;
    }
    // The fixture dump plus a second image, "reference": the shading image 10 % brighter.
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("two_images");
    std::fs::create_dir(&dir).unwrap();
    for e in std::fs::read_dir(dump()).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), dir.join(e.file_name())).unwrap();
    }
    let (art, header) = avis_pipeline::codec::read_file(&dir.join("shading.avis")).unwrap();
    let avis_pipeline::AnyArtifact::Image(mut img) = art else { panic!("image") };
    // x = r / 1.1 everywhere: the RMSE is (1 − 1/1.1) · RMS(r), divided by mean(r) (ARCHITECTURE §8).
    let values: Vec<f64> = img.pixels.iter().flatten().map(|&c| 1.1 * c as f64).collect();
    let mean = values.iter().sum::<f64>() / values.len() as f64;
    let rms = (values.iter().map(|v| v * v).sum::<f64>() / values.len() as f64).sqrt();
    let expected = format!("against reference: rel. RMSE {:.4}", (1.0 - 1.0 / 1.1) * rms / mean);
    for p in &mut img.pixels {
        *p = p.map(|c| c * 1.1);
    }
    let digest = avis_pipeline::codec::write_file(
        &dir.join("reference.avis"),
        &avis_pipeline::AnyArtifact::Image(img),
        &header.provenance,
    )
    .unwrap();
    let path = dir.join("manifest.json");
    let mut m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let nodes = m["nodes"].as_array_mut().unwrap();
    let mut extra = nodes.iter().find(|n| n["name"] == "shading").unwrap().clone();
    extra["name"] = "reference".into();
    extra["file"] = "reference.avis".into();
    extra["digest"] = digest.hex().into();
    nodes.push(extra);
    std::fs::write(&path, serde_json::to_string_pretty(&m).unwrap()).unwrap();

    let mut app = InspectorApp::new(DumpGraph::open(&dir).unwrap());
    assert!(app.select("shading"));
    let reference = app.graph.nodes.iter().position(|n| n.manifest.name == "reference").unwrap();
    app.states.image.compare_with = Some(reference);
    let mut h = harness(app);
    h.run();
    h.get_by_label_contains(&expected);
    h.get_by_label("difference");
    h.snapshot_options("image_difference", &opts());
}
