//! Bad input at scale: every loader fed mutated copies of valid files from
//! `fixtures/` (bit flips, truncations, splices, size fields blown up).
//! Each case must end in an error or a valid result: never a panic, never
//! a case over 10 s, never an allocation of 1 GiB or more (declared sizes
//! are checked before allocating).
//!
//! `AVIS_MUTATION_CASES` sets the cases per loader (default 5000);
//! a million: `AVIS_MUTATION_CASES=1000000 cargo test --release -p avis-tests --test mutation -- --nocapture`.
//! A failing case prints its loader, source and seed; `AVIS_MUTATION_SEED`
//! replays one, `AVIS_MUTATION_LOADER=OBJ` runs one loader (and `AVIS_MUTATION_DUMP=FILE` writes each loader's input to `FILE.<loader>`).

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// Counts the bytes live and the largest single request (per test thread is
/// not needed: the cases run one at a time).
struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
static LARGEST: AtomicUsize = AtomicUsize::new(0);
/// Requests past this are refused (null: an allocation error the case reports as a defect).
const REFUSE: usize = 1 << 30;

/// The case running now, written before each case, printed (without
/// allocating) when a request is refused: the abort that follows names it.
static CASE: std::sync::Mutex<[u8; 512]> = std::sync::Mutex::new([0; 512]);

fn set_case(text: &str) {
    let mut c = CASE.lock().unwrap();
    let n = text.len().min(511);
    c[..n].copy_from_slice(&text.as_bytes()[..n]);
    c[n] = 0;
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        if layout.size() >= REFUSE {
            if let Ok(c) = CASE.try_lock() {
                let n = c.iter().position(|&b| b == 0).unwrap_or(c.len());
                let _ = std::io::Write::write_all(&mut std::io::stderr(), b"refused allocation in case: ");
                let _ = std::io::Write::write_all(&mut std::io::stderr(), &c[..n]);
                let _ = std::io::Write::write_all(&mut std::io::stderr(), b"\n");
            }
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded to the system allocator with the caller's layout.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let now = LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
        // SAFETY: `ptr` came from `alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

fn fixtures() -> PathBuf {
    avis_tests::fixtures()
}

/// A splitmix64 stream (avis's own hash): a seed's case is the same on every machine.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        let z = avis_stages::random::splitmix64(self.0);
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z
    }
    fn below(&mut self, n: usize) -> usize {
        if n == 0 { 0 } else { (self.next() % n as u64) as usize }
    }
}

/// One mutation of `src` (another source `other` for splices).
fn mutate(src: &[u8], other: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut b = src.to_vec();
    let rounds = 1 + rng.below(3);
    for _ in 0..rounds {
        if b.is_empty() {
            b.push(0);
        }
        match rng.below(6) {
            // Bit flips.
            0 => {
                for _ in 0..1 + rng.below(8) {
                    let i = rng.below(b.len());
                    b[i] ^= 1 << rng.below(8);
                }
            }
            // Truncation.
            1 => {
                let n = rng.below(b.len());
                b.truncate(n);
            }
            // Splice: a chunk of `other` over a chunk of this.
            2 => {
                let len = 1 + rng.below(64.min(other.len().max(1)));
                let from = rng.below(other.len().saturating_sub(len).max(1));
                let at = rng.below(b.len());
                let chunk: Vec<u8> = other.iter().skip(from).take(len).copied().collect();
                let end = (at + chunk.len()).min(b.len());
                b.splice(at..end, chunk);
            }
            // A little-endian u32 blown up (sizes, counts, offsets).
            3 => {
                if b.len() >= 4 {
                    let i = rng.below(b.len() - 3);
                    let v: u32 = [0xFFFF_FFFF, 0x7FFF_FFFF, 0x1000_0000, 0xFFFF_FFF0][rng.below(4)];
                    b[i..i + 4].copy_from_slice(&v.to_le_bytes());
                }
            }
            // A decimal number in text blown up.
            4 => {
                let digits: Vec<usize> = (0..b.len()).filter(|&i| b[i].is_ascii_digit()).collect();
                if !digits.is_empty() {
                    let i = digits[rng.below(digits.len())];
                    let big: &[u8] = [&b"4294967295"[..], b"99999999999", b"-1", b"1e39", b"nan"][rng.below(5)];
                    b.splice(i..i + 1, big.iter().copied());
                }
            }
            // Duplicate a chunk (repeated elements, lines).
            _ => {
                let len = 1 + rng.below(256.min(b.len()));
                let from = rng.below(b.len() - len + 1);
                let chunk = b[from..from + len].to_vec();
                let at = rng.below(b.len());
                b.splice(at..at, chunk);
            }
        }
    }
    b
}

/// A loader under test: decodes the bytes, Ok or Err (the value is dropped).
type Loader = fn(&[u8], &Path) -> Result<(), String>;

fn scene(bytes: &[u8], base: &Path) -> Result<(), String> {
    let text = String::from_utf8_lossy(bytes);
    let res = avis_pipeline::scene::FsResources { base: base.to_path_buf() };
    avis_pipeline::scene::load_scene_from(&text, "mutated.toml", &res).map(drop).map_err(|e| e.to_string())
}
fn obj(bytes: &[u8], _: &Path) -> Result<(), String> {
    avis_pipeline::scene::load_obj(bytes, "mutated.obj").map(drop).map_err(|e| e.to_string())
}
fn ply(bytes: &[u8], _: &Path) -> Result<(), String> {
    avis_pipeline::scene::load_ply(bytes, "mutated.ply").map(drop).map_err(|e| e.to_string())
}
fn gltf(bytes: &[u8], _: &Path) -> Result<(), String> {
    let g = avis_pipeline::scene::gltf::import(bytes, None, "mutated.glb").map_err(|e| e.to_string())?;
    let mut push = |_: &gltf::image::Data, _: String, _: bool| Ok(0);
    let clip = avis_pipeline::scene::gltf::ClipRef::Index(0);
    let with_clip = g.doc.animations().next().is_some().then_some((&clip, 1.0));
    let loaded =
        avis_pipeline::scene::gltf::load(&g, "mutated.glb", 0, with_clip, 0, &mut push).map_err(|e| e.to_string())?;
    // Pose it too: the rig's data must not panic either.
    if let Some(rig) = &loaded.rig {
        let pose = rig.pose(0.37);
        for m in &loaded.meshes {
            if let Some(d) = &m.deform {
                let _ = d.apply(rig, &pose, &m.positions, &m.normals, &m.indices);
            }
        }
    }
    Ok(())
}
fn environment(bytes: &[u8], p: &Path) -> Result<(), String> {
    let name = format!("mutated.{}", p.extension().and_then(|e| e.to_str()).unwrap_or("exr"));
    avis_pipeline::scene::load_environment(bytes, &name).map(drop).map_err(|e| e.to_string())
}
fn png(bytes: &[u8], _: &Path) -> Result<(), String> {
    avis_pipeline::image_io::decode_png(bytes, true).map(drop).map_err(|e| e.to_string())
}
fn artifact(bytes: &[u8], _: &Path) -> Result<(), String> {
    avis_pipeline::codec::decode(bytes).map(drop).map_err(|e| e.to_string())
}

/// The valid sources of each loader.
fn sources(dir: &Path) -> Vec<(&'static str, Loader, Vec<PathBuf>)> {
    let f = fixtures();
    // A small scene whose assets are small, so that a case takes milliseconds.
    let scene_text = format!(
        "[render]\nwidth = 8\nheight = 6\n\n[camera]\norigin = [0, 1, 3]\ntarget = [0, 0, 0]\n\n[environment]\npath = \"{}\"\n\n\
         [materials.m]\ndiffuse = [0.5, 0.4, 0.3]\nspecular = 0.2\nalpha = 0.3\n\n[[objects]]\nmesh = \"{}\"\nmaterial = \"m\"\n\
         keyframes = [ {{ t = 0.0, translate = [0, 0, 0] }}, {{ t = 1.0, rotate_deg = [0, 90, 0] }} ]\n",
        f.join("conventions/env/constant_16x8.exr").display(),
        f.join("meshes/box.obj").display()
    );
    std::fs::write(dir.join("small.toml"), scene_text).unwrap();
    // PLYs of the box, ASCII and binary.
    let boxm = avis_pipeline::scene::load_obj(&std::fs::read(f.join("meshes/box.obj")).unwrap(), "box.obj").unwrap();
    let mut ascii = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        boxm.positions.len(),
        boxm.indices.len()
    );
    let mut binary = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar uint vertex_indices\nend_header\n",
        boxm.positions.len(),
        boxm.indices.len()
    )
    .into_bytes();
    for (p, n) in boxm.positions.iter().zip(&boxm.normals) {
        ascii += &format!("{} {} {} {} {} {}\n", p.x, p.y, p.z, n.x, n.y, n.z);
        p.to_array().iter().for_each(|c| binary.extend(c.to_le_bytes()));
    }
    for t in &boxm.indices {
        ascii += &format!("3 {} {} {}\n", t[0], t[1], t[2]);
        binary.push(3);
        t.iter().for_each(|i| binary.extend(i.to_le_bytes()));
    }
    std::fs::write(dir.join("box_ascii.ply"), ascii).unwrap();
    std::fs::write(dir.join("box_binary.ply"), binary).unwrap();
    // A small Radiance map.
    let img = avis_pipeline::artifact::Image {
        width: 16,
        height: 8,
        pixels: (0..128).map(|i| [i as f32 * 0.1, 1.0, 0.5]).collect(),
    };
    avis_pipeline::image_out::write(&dir.join("small.hdr"), &img, &Default::default()).unwrap();
    vec![
        ("scene TOML", scene as Loader, vec![dir.join("small.toml")]),
        ("OBJ", obj, vec![f.join("meshes/box.obj"), f.join("meshes/plane_uv.obj")]),
        ("PLY", ply, vec![dir.join("box_ascii.ply"), dir.join("box_binary.ply")]),
        (
            "glTF/GLB",
            gltf,
            vec![f.join("gltf/SimpleSkin.gltf"), f.join("gltf/SimpleMorph.gltf"), f.join("gltf/Fox.glb")],
        ),
        ("HDR", environment, vec![dir.join("small.hdr")]),
        (
            "EXR",
            environment,
            vec![f.join("conventions/env/constant_16x8.exr"), f.join("conventions/env/sky_two_sg_128x64.exr")],
        ),
        ("PNG", png, vec![f.join("textures/albedo_gradient.png"), f.join("textures/alpha_checker.png")]),
        (
            ".avis",
            artifact,
            vec![
                f.join("inspector/dump/camera.avis"),
                f.join("inspector/dump/spatial_sampling.l1.avis"),
                f.join("inspector/dump/sg_lighting_fit.avis"),
            ],
        ),
    ]
}

#[test]
fn every_loader_survives_mutated_input() {
    let cases: usize = std::env::var("AVIS_MUTATION_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(5000);
    let only: Option<u64> = std::env::var("AVIS_MUTATION_SEED").ok().and_then(|v| v.parse().ok());
    let loader: Option<String> = std::env::var("AVIS_MUTATION_LOADER").ok();
    let dir = tempfile::tempdir().unwrap();
    let base = fixtures().join("scenes");
    // Panics are caught and reported, not printed one by one (a replayed seed prints its own).
    if only.is_none() {
        std::panic::set_hook(Box::new(|_| {}));
    }
    let mut defects = Vec::new();
    for (name, load, files) in sources(dir.path()) {
        if loader.as_deref().is_some_and(|l| l != name) {
            continue;
        }
        let data: Vec<Vec<u8>> = files.iter().map(|p| std::fs::read(p).unwrap()).collect();
        for (i, d) in data.iter().enumerate() {
            assert!(load(d, &files[i]).is_ok(), "{name}: the source {} itself must load", files[i].display());
        }
        let (mut errors, mut valid, mut slowest, mut peak) = (0usize, 0usize, 0f64, 0usize);
        let seeds: Vec<u64> = match only {
            Some(s) => vec![s],
            None => (0..cases as u64).collect(),
        };
        for seed in seeds {
            let mut rng = Rng(seed ^ 0xA5A5_0000 ^ name.len() as u64);
            let k = rng.below(data.len());
            let other = &data[rng.below(data.len())];
            let input = mutate(&data[k], other, &mut rng);
            if only.is_some()
                && let Ok(out) = std::env::var("AVIS_MUTATION_DUMP")
            {
                std::fs::write(format!("{out}.{}", name.replace(['/', ' '], "_")), &input).unwrap();
            }
            let case = format!("{name}, source {}, AVIS_MUTATION_SEED={seed}", files[k].display());
            set_case(&case);
            let before = LIVE.load(Ordering::Relaxed);
            PEAK.store(before, Ordering::Relaxed);
            LARGEST.store(0, Ordering::Relaxed);
            let start = std::time::Instant::now();
            let result =
                std::panic::catch_unwind(|| load(&input, if name == "scene TOML" { &base } else { &files[k] }));
            let secs = start.elapsed().as_secs_f64();
            let used = PEAK.load(Ordering::Relaxed).saturating_sub(before);
            let largest = LARGEST.load(Ordering::Relaxed);
            slowest = slowest.max(secs);
            peak = peak.max(used);
            match result {
                Err(p) => {
                    let why = p
                        .downcast_ref::<String>()
                        .cloned()
                        .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                        .unwrap_or_default();
                    defects.push(format!("{case}: panicked: {why}"));
                }
                Ok(Ok(())) => valid += 1,
                Ok(Err(_)) => errors += 1,
            }
            if secs > 10.0 {
                defects.push(format!("{case}: took {secs:.1} s"));
            }
            if largest >= REFUSE || used >= REFUSE {
                defects.push(format!("{case}: allocated {largest} bytes at once, {used} in all"));
            }
        }
        println!(
            "{name:<10} {} cases: {errors} errors, {valid} valid, slowest {:.3} s, peak {:.1} MiB",
            errors + valid,
            slowest,
            peak as f64 / (1 << 20) as f64
        );
    }
    if only.is_none() {
        let _ = std::panic::take_hook();
    }
    assert!(defects.is_empty(), "{} defects:\n{}", defects.len(), defects.join("\n"));
}

#[test]
fn the_inputs_that_found_defects_are_clear_errors() {
    let dir = fixtures().join("mutation");
    for (file, load) in [
        ("obj_relative_texcoord_before_any.obj", obj as Loader),
        ("gltf_channel_target_past_nodes.gltf", gltf),
        ("gltf_validation_index_panic.gltf", gltf),
        ("gltf_invalid_target_path.gltf", gltf),
        ("gltf_node_cycle.glb", gltf),
    ] {
        let bytes = std::fs::read(dir.join(file)).unwrap();
        let r = std::panic::catch_unwind(|| load(&bytes, &dir.join(file)));
        let e = r.unwrap_or_else(|_| panic!("{file}: panicked")).expect_err(file);
        println!("{file}: {e}");
        assert!(e.contains("mutated"), "{file}: the error names the file: {e}");
    }
    // An EXR whose data window claims 20 000 × 20 000 pixels: refused from its header.
    let mut exr = std::fs::read(fixtures().join("conventions/env/constant_16x8.exr")).unwrap();
    let at = exr.windows(17).position(|w| w == b"dataWindow\0box2i\0").expect("a dataWindow attribute") + 17 + 4;
    for (k, v) in [0i32, 0, 19_999, 19_999].iter().enumerate() {
        exr[at + 4 * k..at + 4 * k + 4].copy_from_slice(&v.to_le_bytes());
    }
    let e = environment(&exr, Path::new("big.exr")).unwrap_err();
    assert!(e.contains("more than avis reads"), "{e}");
}
