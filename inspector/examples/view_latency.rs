//! The view's latency from a camera move to its quick frame and to the
//! refined frame, on the render thread `avis view` uses (the UI's own
//! frame and the 0.25 s rest before refining come on top).
//!
//!     cargo run --release -p avis-inspector --example view_latency -- [SCENE] [WxH] [PRESET] [cpu|gpu|auto]
//!
//! Defaults: the default scene at 512 × 384 under `default` on the CPU.
//! Prints the cold first frame, then for eight orbit steps of 20 points the
//! seconds to the quick frame (aa 1, half size) and to the refined one.

use avis_inspector::view::ViewApp;
use avis_inspector::view::orbit::Orbit;
use avis_inspector::view::worker::{Request, Worker};
use avis_pipeline::BackendChoice;
use avis_pipeline::scene::load_scene;
use std::sync::Arc;
use std::time::{Duration, Instant};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures");
    let file = args.first().map(std::path::PathBuf::from).unwrap_or_else(|| root.join("scenes/default.toml"));
    let size = args.get(1).map(String::as_str).unwrap_or("512x384");
    let (w, h) = size.split_once('x').map(|(a, b)| (a.parse().unwrap(), b.parse().unwrap())).expect("WxH");
    let preset = args.get(2).cloned().unwrap_or_else(|| "default".into());
    let backend = match args.get(3).map(String::as_str) {
        Some("gpu") => BackendChoice::Gpu,
        Some("auto") => BackendChoice::Auto,
        _ => BackendChoice::Cpu,
    };
    let scene = load_scene(&file).unwrap_or_else(|e| panic!("{e}"));
    let mut app = ViewApp::new(scene.clone(), &preset, backend);
    let worker = Worker::spawn(backend);
    let mut next = 0;
    // Asks for the view's frame (full size refined, else half); its id.
    let mut ask = |app: &ViewApp, refined: bool| {
        let size = if refined { (w, h) } else { (w / 2, h / 2) };
        let scene = Arc::new(app.scene_for(size, refined));
        worker.request(Request { id: next, scene, frame: 0, quality: preset.clone(), refined });
        next += 1;
        next - 1
    };
    let wait = |id: u64| loop {
        match worker.poll() {
            Some(Ok(f)) if f.request.id == id => return f,
            Some(Err(e)) => panic!("{e}"),
            _ => std::thread::sleep(Duration::from_millis(1)),
        }
    };
    let start = Instant::now();
    wait(ask(&app, true));
    let cold = start.elapsed().as_secs_f64();
    println!("{} at {w}x{h}, {preset}, {backend:?}: cold refined frame {cold:.3} s", file.display());
    let c = &scene.camera;
    let mut orbit = Orbit::from_look(c.origin, c.target, c.up, c.fov_deg);
    let mut step = |app: &mut ViewApp| {
        orbit.turn(20.0, 0.0);
        app.orbit = Some(orbit);
    };
    let (mut quick, mut refined) = (Vec::new(), Vec::new());
    for _ in 0..8 {
        step(&mut app);
        let start = Instant::now();
        let f = wait(ask(&app, false));
        let q = start.elapsed().as_secs_f64();
        let computed: Vec<&str> = f
            .nodes
            .iter()
            .filter(|n| n.cache == avis_pipeline::CacheStatus::Computed)
            .map(|n| n.name.as_str())
            .collect();
        let start = Instant::now();
        wait(ask(&app, true));
        let r = start.elapsed().as_secs_f64();
        println!("move: quick {q:.3} s ({}), refined {r:.3} s", computed.join(", "));
        quick.push(q);
        refined.push(r);
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    println!("median over 8 moves: quick {:.3} s, refined {:.3} s", median(&mut quick), median(&mut refined));
    // Cancellation: a refined frame is asked for, and after `wait_ms` a newer
    // request; the time until the thread has dropped the old one and taken
    // the new (the old one's stages check the flag inside their loops).
    let mut cancels = Vec::new();
    for wait_ms in [50u64, 150, 300, 450, 600, 750, 900, 1050] {
        step(&mut app);
        let old = ask(&app, true);
        std::thread::sleep(Duration::from_millis(wait_ms));
        if worker.busy() != Some(old) {
            continue; // finished (or not started) already: nothing to cancel
        }
        step(&mut app);
        let start = Instant::now();
        let new = ask(&app, true);
        while worker.busy() != Some(new) {
            std::thread::sleep(Duration::from_micros(200));
        }
        cancels.push(start.elapsed().as_secs_f64());
        wait(new);
    }
    let ms: Vec<String> = cancels.iter().map(|c| format!("{:.1}", c * 1e3)).collect();
    println!("cancel to the next request taken, ms (requests cut 50–1050 ms in): {}", ms.join(", "));
}
