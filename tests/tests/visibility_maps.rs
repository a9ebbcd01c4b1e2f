//! Visibility maps: the open plane, a box's exact solid angle, and CPU/GPU
//! agreement (differences only for rays within rounding of a triangle edge).

use avis_pipeline::artifact::{MapLayout, PosedScene, SampleSet, VisibilityMaps};
use avis_pipeline::gpu::GpuContext;
use avis_stages::visibility_maps::{VisibilityParams, cpu, frames, gpu, local_directions, world_direction};
use glam::{DVec3, Vec3};

fn scene(objects: &str) -> PosedScene {
    avis_tests::scene_with(objects)
}

fn samples(points: &[(Vec3, Vec3)]) -> SampleSet {
    SampleSet {
        samples: points.iter().map(|&(p, n)| avis_tests::sample_at(p, n, 0.1)).collect(),
        neighbour_offsets: vec![0; points.len() + 1],
        neighbours: vec![],
        base_spacing: 0.1,
        seed: 0,
    }
}

fn params(n_phi: u32, n_theta: u32) -> VisibilityParams {
    VisibilityParams { n_phi, n_theta, normal_tolerance_deg: 25.0 }
}

fn texel_solid_angle(l: &MapLayout, j: u32) -> f64 {
    let dt = l.theta_max as f64 / l.n_theta as f64;
    std::f64::consts::TAU / l.n_phi as f64 * ((j as f64 * dt).cos() - ((j + 1) as f64 * dt).cos())
}

#[test]
fn open_plane_sees_its_whole_hemisphere() {
    let s = scene("[[objects]]\nmesh = \"PLANE\"\n");
    let p = params(32, 12);
    let maps = cpu::trace(&s, &samples(&[(Vec3::new(0.3, 0.0, -0.2), Vec3::Y)]).samples, &p.layout());
    let l = p.layout();
    for j in 0..l.n_theta {
        let (_, theta) = l.texel_center(0, j);
        for i in 0..l.n_phi {
            let v = maps.visible(0, (j * l.n_phi + i) as usize);
            // Above the horizon: nothing; below it: the plane itself (one-sided surfaces block both ways).
            assert_eq!(v, theta < std::f32::consts::FRAC_PI_2, "texel ({i}, {j}) θ = {theta}");
        }
    }
    assert_eq!(maps.rays_traced, 32 * 12);
}

#[test]
fn a_box_overhead_blocks_its_exact_solid_angle() {
    // The box's underside: a 4 × 4 square 1.4 above the sample.
    let s = scene(
        "[[objects]]\nmesh = \"PLANE\"\n[[objects]]\nmesh = \"BOX\"\ntranslate = [0.0, 1.5, 0.0]\nscale = [4.0, 0.2, 4.0]\n",
    );
    let p = params(128, 32);
    let l = p.layout();
    let maps = cpu::trace(&s, &samples(&[(Vec3::ZERO, Vec3::Y)]).samples, &l);
    let (a, h) = (2.0f64, 1.4f64);
    let exact = 4.0 * (a * a / (h * (2.0 * a * a + h * h).sqrt())).atan();
    let (mut blocked, mut boundary) = (0.0, 0.0);
    for j in 0..l.n_theta {
        let (_, theta) = l.texel_center(0, j);
        if theta >= std::f32::consts::FRAC_PI_2 {
            continue;
        }
        for i in 0..l.n_phi {
            let t = (j * l.n_phi + i) as usize;
            let v = maps.visible(0, t);
            if !v {
                blocked += texel_solid_angle(&l, j);
            }
            let right = (j * l.n_phi + (i + 1) % l.n_phi) as usize;
            let up = ((j + 1).min(l.n_theta - 1) * l.n_phi + i) as usize;
            if maps.visible(0, right) != v || maps.visible(0, up) != v {
                boundary += texel_solid_angle(&l, j);
            }
        }
    }
    // Within the texel quantisation: at most the solid angle of the texels on the boundary.
    assert!(
        (blocked - exact).abs() <= boundary,
        "blocked {blocked:.5} sr vs exact {exact:.5} sr (boundary {boundary:.5} sr)"
    );
    assert!(exact > 1.5 && blocked > 0.0);
}

/// Möller–Trumbore in f64: is the ray within `eps` (barycentric) of an edge of a triangle it meets?
fn near_an_edge(s: &PosedScene, o: DVec3, d: DVec3, eps: f64) -> bool {
    for obj in &s.objects {
        for t in &obj.indices {
            let [a, b, c] = t.map(|i| obj.positions[i as usize].as_dvec3());
            let (e1, e2) = (b - a, c - a);
            let pv = d.cross(e2);
            let det = e1.dot(pv);
            if det.abs() < 1e-300 {
                continue;
            }
            let tv = o - a;
            let u = tv.dot(pv) / det;
            let qv = tv.cross(e1);
            let v = d.dot(qv) / det;
            let w = 1.0 - u - v;
            let dist = e2.dot(qv) / det;
            if dist > -1e-6 && u > -eps && v > -eps && w > -eps && (u.abs() < eps || v.abs() < eps || w.abs() < eps) {
                return true;
            }
        }
    }
    false
}

fn compare(s: &PosedScene, set: &SampleSet, p: &VisibilityParams, g: &GpuContext) -> (usize, usize) {
    let l = p.layout();
    let (c, gm): (VisibilityMaps, VisibilityMaps) =
        (cpu::trace(s, &set.samples, &l), gpu::trace(g, s, &set.samples, &l).unwrap());
    let dirs = local_directions(&l);
    let fr = frames(&set.samples);
    let mut differing = 0;
    for m in 0..set.samples.len() {
        for t in 0..l.texels() {
            if c.visible(m, t) != gm.visible(m, t) {
                differing += 1;
                let o = DVec3::new(fr[m].origin[0] as f64, fr[m].origin[1] as f64, fr[m].origin[2] as f64);
                let d = world_direction(&fr[m], &dirs[t]);
                let d = DVec3::new(d[0] as f64, d[1] as f64, d[2] as f64);
                assert!(near_an_edge(s, o, d, 1e-4), "sample {m} texel {t} differs and is not near an edge");
            }
        }
    }
    (differing, set.samples.len() * l.texels())
}

#[test]
fn cpu_and_gpu_agree() {
    let Some(g) = avis_pipeline::gpu::GpuContext::for_test("cpu_and_gpu_agree") else {
        return;
    };
    let s = scene(
        "[[objects]]\nmesh = \"PLANE\"\n[[objects]]\nmesh = \"BOX\"\ntranslate = [1.0, 0.5, -0.5]\n\
         [[objects]]\nmesh = \"SUZANNE\"\ntranslate = [-0.7, 0.54, 0.3]\nscale = 0.8\nrotate_deg = [0.0, 20.0, 0.0]\n",
    );
    // Samples on the plane around both objects, and on Suzanne's vertices (normal from the mesh).
    let mut pts = Vec::new();
    for k in 0..40 {
        let a = k as f32 * 2.399_963;
        let r = 0.2 + 0.05 * k as f32;
        pts.push((Vec3::new(r * a.cos(), 0.0, r * a.sin()), Vec3::Y));
    }
    let suz = &s.objects[2];
    for k in (0..suz.positions.len()).step_by(401) {
        pts.push((suz.positions[k], suz.normals[k]));
    }
    let set = samples(&pts);
    let (differing, total) = compare(&s, &set, &params(64, 16), g);
    println!("{differing} of {total} texels differ between CPU and GPU on {}", g.describe());
    assert!(differing as f64 <= 1e-5 * total as f64 + 2.0, "{differing} of {total}");
}

#[test]
fn incremental_maps_equal_a_full_recompute_and_trace_fewer_rays() {
    use avis_pipeline::scene::pose::pose;
    use avis_stages::spatial_sampling::{SamplingParams, level_one};
    use avis_stages::visibility_maps::cpu::{PreviousFrame, trace_incremental};
    // A box sliding over a plane (keyframes), two frames 1/24 s apart.
    let dir = tempfile::tempdir().unwrap();
    let m = |f: &str| avis_tests::fixtures().join("meshes").join(f).canonicalize().unwrap().display().to_string();
    let env = avis_tests::fixtures().join("conventions/env/constant_16x8.exr").canonicalize().unwrap();
    let text = format!(
        "[render]\nwidth = 8\nheight = 8\nframes = 24\n[camera]\norigin = [0.0, 1.0, 3.0]\ntarget = [0.0, 0.0, 0.0]\n[environment]\npath = \"{}\"\n\
         [[objects]]\nmesh = \"{}\"\n[[objects]]\nmesh = \"{}\"\nscale = 0.5\n\
         keyframes = [ {{ t = 0.0, translate = [-1.0, 0.4, 0.0] }}, {{ t = 1.0, translate = [1.0, 0.4, 0.0] }} ]\n",
        env.display(),
        m("plane.obj"),
        m("box.obj")
    );
    std::fs::write(dir.path().join("a.toml"), text).unwrap();
    let scene = avis_pipeline::scene::load_scene(&dir.path().join("a.toml")).unwrap();
    let sp = SamplingParams {
        level: 1,
        base_spacing: 0.03,
        refine_threshold: 0.1,
        sample_budget: 100_000,
        normal_tolerance_deg: 25.0,
        seed: 1,
    };
    let layout = params(32, 8).layout();
    let (s0, s1) = (pose(&scene.asset, 0.0), pose(&scene.asset, 1.0 / 24.0));
    let (a0, a1) = (level_one(&s0, &sp), level_one(&s1, &sp));
    let m0 = cpu::trace(&s0, &a0.samples, &layout);
    let full = cpu::trace(&s1, &a1.samples, &layout);
    let inc =
        trace_incremental(&s1, &a1.samples, &layout, &PreviousFrame { scene: &s0, samples: &a0.samples, maps: &m0 });
    assert_eq!(inc.bits, full.bits, "bit for bit");
    println!(
        "incremental frame: {} of {} rays re-traced ({:.1} %)",
        inc.rays_traced,
        full.rays_traced,
        100.0 * inc.rays_traced as f64 / full.rays_traced as f64
    );
    // The moving box has its own, finer level-1 spacing (0.03 of its own
    // diagonal), so its samples, all re-traced, are most of the rays: 80 %.
    // The floor's are re-traced only where their rays can meet the box.
    assert!(10 * inc.rays_traced < 9 * full.rays_traced, "{} vs {}", inc.rays_traced, full.rays_traced);
    // The GPU twin follows the same plan: the same bits and the same count.
    if let Some(g) = GpuContext::for_test("incremental maps, GPU part") {
        let prev = PreviousFrame { scene: &s0, samples: &a0.samples, maps: &m0 };
        let ginc = gpu::trace_incremental(g, &s1, &a1.samples, &layout, &prev).unwrap();
        assert_eq!(ginc.bits, full.bits, "GPU incremental, bit for bit");
        assert_eq!(ginc.rays_traced, inc.rays_traced);
    }
}

/// Over random scenes (a plane under a soup of 60 random triangles, three
/// seeds), CPU and GPU maps differ in at most 1e-5 of the texels, each a ray
/// within rounding of a triangle edge (checked in f64 by `compare`).
#[test]
fn cpu_and_gpu_agree_on_random_scenes() {
    let Some(g) = avis_pipeline::gpu::GpuContext::for_test("cpu_and_gpu_agree_on_random_scenes") else {
        return;
    };
    let (mut differing, mut total) = (0, 0);
    for seed in 1..=3u64 {
        let mut s = scene("[[objects]]\nmesh = \"PLANE\"\n");
        let mut rng = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let mut r = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng >> 40) as f32 / (1u64 << 24) as f32
        };
        let mut soup = s.objects[0].clone();
        soup.name = "soup".into();
        soup.positions.clear();
        soup.normals.clear();
        soup.uvs.clear();
        soup.indices.clear();
        for t in 0..60u32 {
            let c = Vec3::new(4.0 * r() - 2.0, 0.2 + 1.5 * r(), 4.0 * r() - 2.0);
            for _ in 0..3 {
                soup.positions.push(c + Vec3::new(r() - 0.5, r() - 0.5, r() - 0.5) * 0.8);
                soup.normals.push(Vec3::Y);
            }
            soup.indices.push([3 * t, 3 * t + 1, 3 * t + 2]);
        }
        soup.bounds = soup.positions.iter().fold(avis_pipeline::artifact::Aabb::EMPTY, |b, &p| b.grow(p));
        s.bounds = s.bounds.union(soup.bounds);
        s.objects.push(soup);
        let pts: Vec<(Vec3, Vec3)> =
            (0..30).map(|_| (Vec3::new(4.0 * r() - 2.0, 0.0, 4.0 * r() - 2.0), Vec3::Y)).collect();
        let set = samples(&pts);
        let layout = params(64, 16).layout();
        let maps = cpu::trace(&s, &set.samples, &layout);
        // The soup must block part of the sky, or the comparison would be empty.
        let sky_blocked = (0..set.samples.len())
            .flat_map(|m| (0..layout.texels()).map(move |t| (m, t)))
            .filter(|&(m, t)| layout.texel_center(0, (t / layout.n_phi as usize) as u32).1 < 1.5 && !maps.visible(m, t))
            .count();
        assert!(sky_blocked > 100, "seed {seed}: only {sky_blocked} sky texels blocked");
        let (d, t) = compare(&s, &set, &params(64, 16), g);
        differing += d;
        total += t;
    }
    println!("random scenes: {differing} of {total} texels differ between CPU and GPU on {}", g.describe());
    assert!(differing as f64 <= 1e-5 * total as f64 + 2.0, "{differing} of {total}");
}

/// The CPU's shadow rays walk the scene's CWBVH and try the last blocking
/// triangle first; the GPU twin walks the binary BVH. The watertight test
/// decides every hit, so the answers are the same: the default scene
/// (Suzanne, a box, the floor) and a random triangle soup, 200 000 rays
/// from points on the floor and above it (some within 1e-4 of it, where
/// obvhs's CWBVH node test would skip the floor's box: a sample on the
/// box's underside 8e-5 above the floor saw through it), over the whole
/// sphere of directions, the last-blocker cache carried from ray to ray as
/// a map carries it, against the binary tree's answers.
#[test]
fn the_wide_tree_and_the_last_blocker_answer_as_the_binary_tree() {
    use avis_stages::trace::TraceScene;
    let file = avis_pipeline::scene::load_scene(&avis_tests::fixtures().join("scenes/default.toml")).unwrap();
    let posed = avis_pipeline::scene::pose::pose(&file.asset, 0.0);
    let mut rng = 7u64;
    let mut r = move || {
        rng = avis_stages::random::splitmix64(rng);
        (rng >> 40) as f32 / (1u64 << 24) as f32
    };
    let ts = TraceScene::build(&posed);
    let (mut blocked, mut total) = (0, 0);
    for _ in 0..2000 {
        let height = if r() < 0.3 { 1e-6 + 1e-4 * r() } else { 1e-3 + 1.5 * r() * r() };
        let origin = [4.0 * r() - 2.0, height, 4.0 * r() - 2.0];
        let mut last = None;
        for _ in 0..100 {
            let (z, phi) = (2.0 * r() - 1.0, std::f32::consts::TAU * r());
            let s = (1.0 - z * z).sqrt();
            let dir = [s * phi.cos(), z, s * phi.sin()];
            let binary = cpu::occluded_binary(&ts, origin, dir);
            assert_eq!(cpu::occluded_from(&ts, origin, dir, &mut last), binary, "from {origin:?} along {dir:?}");
            assert_eq!(cpu::occluded(&ts, origin, dir), binary);
            blocked += usize::from(binary);
            total += 1;
        }
    }
    println!("{blocked} of {total} rays blocked");
    assert!(blocked > total / 10 && blocked < total * 9 / 10, "{blocked} of {total}");
}

/// The blend's point-to-sample segments (`TraceScene::blocked_within`: the
/// CWBVH, clipped at the segment's length, the last blocker tried first)
/// answer as the watertight test over every triangle of the scene with the
/// same length bound: on the default scene, 100 000 segments from points on
/// and above the floor (some within 1e-4 of it) of lengths from 1e-4 to
/// 3, the cache carried from segment to segment; and a segment that ends
/// just short of a wall is clear where one just past it is blocked.
#[test]
fn segments_are_blocked_as_by_every_triangle() {
    use avis_stages::trace::{TraceScene, hits_before, prepare};
    let file = avis_pipeline::scene::load_scene(&avis_tests::fixtures().join("scenes/default.toml")).unwrap();
    let posed = avis_pipeline::scene::pose::pose(&file.asset, 0.0);
    let ts = TraceScene::build(&posed);
    let mut rng = 11u64;
    let mut r = move || {
        rng = avis_stages::random::splitmix64(rng);
        (rng >> 40) as f32 / (1u64 << 24) as f32
    };
    let (mut blocked, mut total) = (0, 0);
    for _ in 0..1000 {
        let height = if r() < 0.3 { 1e-6 + 1e-4 * r() } else { 1e-3 + 1.5 * r() * r() };
        let origin = Vec3::new(4.0 * r() - 2.0, height, 4.0 * r() - 2.0);
        let mut last = None;
        for _ in 0..100 {
            let (z, phi) = (2.0 * r() - 1.0, std::f32::consts::TAU * r());
            let s = (1.0 - z * z).sqrt();
            let dir = Vec3::new(s * phi.cos(), z, s * phi.sin());
            let len = 1e-4 + 3.0 * r() * r();
            let pre = prepare(origin.to_array(), dir.to_array());
            let want = ts.wide_triangles.iter().any(|t| hits_before(&pre, t, len));
            assert_eq!(ts.blocked_within(origin, dir, len, &mut last), want, "{origin:?} along {dir:?} for {len}");
            blocked += usize::from(want);
            total += 1;
        }
    }
    println!("{blocked} of {total} segments blocked");
    assert!(blocked > total / 20 && blocked < total * 19 / 20, "{blocked} of {total}");
    // Toward the box from beside it: the first hit's distance, then segments just short of it and past it.
    let origin = Vec3::new(1.1, 0.3, 1.5);
    let dir = (Vec3::new(1.1, 0.3, -0.4) - origin).normalize();
    let hit = ts.closest(origin, dir).expect("the box is in the way").t;
    assert!(!ts.blocked_within(origin, dir, hit * 0.999, &mut None));
    assert!(ts.blocked_within(origin, dir, hit * 1.001, &mut None));
}

/// A frame's stages share one `TraceScene` per posed scene: asked again for
/// the same world triangles (another pose of the same scene at the same
/// time) it is the same one; a scene with one vertex moved gets its own,
/// whose triangles are a fresh build's.
#[test]
fn the_shared_trace_scene_follows_the_triangles() {
    use avis_stages::trace::TraceScene;
    let file = avis_pipeline::scene::load_scene(&avis_tests::fixtures().join("scenes/default.toml")).unwrap();
    let a = TraceScene::shared(&avis_pipeline::scene::pose::pose(&file.asset, 0.0));
    let b = TraceScene::shared(&avis_pipeline::scene::pose::pose(&file.asset, 0.0));
    assert!(std::sync::Arc::ptr_eq(&a, &b), "the same triangles share one");
    let mut moved = avis_pipeline::scene::pose::pose(&file.asset, 0.0);
    moved.objects[1].positions[0].y += 0.25;
    let c = TraceScene::shared(&moved);
    assert!(!std::sync::Arc::ptr_eq(&a, &c), "a moved vertex builds another");
    assert_eq!(c.triangles, TraceScene::build(&moved).triangles);
    assert_ne!(c.triangles, a.triangles);
}

/// Möller–Trumbore in f64: whether the ray meets triangle (a, b, c) at t > 0.
fn ray_hits_triangle(o: DVec3, d: DVec3, [a, b, c]: [DVec3; 3]) -> bool {
    let (e1, e2) = (b - a, c - a);
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-18 {
        return false;
    }
    let tv = o - a;
    let u = tv.dot(p) / det;
    let q = tv.cross(e1);
    let v = d.dot(q) / det;
    u >= 0.0 && v >= 0.0 && u + v <= 1.0 && e2.dot(q) / det > 0.0
}

/// The swept bounds of a deforming mesh (the fox between two frames of its
/// walk) hold every ray that meets one of its triangles in either frame,
/// and leave out most rays that a single box around the fox would keep.
#[test]
fn swept_bounds_hold_every_ray_toward_what_moved() {
    let scene = avis_pipeline::scene::load_scene(&avis_tests::fixtures().join("scenes/fox_walk.toml")).unwrap();
    let (now, before) = (scene.posed_at(3), scene.posed_at(2));
    let moving = [false, true];
    let swept = cpu::SweptBounds::new(&now, &before, &moving);
    assert_eq!(swept.len(), now.objects[1].indices.len());
    let fox = now.objects[1].bounds.union(before.objects[1].bounds);
    let tris: Vec<[DVec3; 3]> = [&now.objects[1], &before.objects[1]]
        .iter()
        .flat_map(|o| o.indices.iter().map(|t| t.map(|i| o.positions[i as usize].as_dvec3())))
        .collect();
    let mut rng = 0x1234_5678_u64;
    let mut unit = || {
        rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (rng >> 11) as f64 / (1u64 << 53) as f64
    };
    let (mut hits, mut kept, mut in_box) = (0, 0, 0);
    for _ in 0..20_000 {
        // From the floor near the fox, up into the hemisphere.
        let o = DVec3::new(unit() * 2.0 - 1.0, 1e-4, unit() * 2.0 - 1.0);
        let (z, phi) = (unit(), unit() * std::f64::consts::TAU);
        let r = (1.0 - z * z).sqrt();
        let d = DVec3::new(r * phi.cos(), z, r * phi.sin());
        let hit = tris.iter().any(|t| ray_hits_triangle(o, d, *t));
        let meets = swept.meets(o.as_vec3().to_array(), d.as_vec3().to_array());
        assert!(!hit || meets, "a ray from {o} along {d} meets the fox but no swept box");
        hits += hit as u32;
        kept += meets as u32;
        // A slab test against one box around the fox in both frames.
        let inv = d.recip();
        let (a, b) = ((fox.min.as_dvec3() - o) * inv, (fox.max.as_dvec3() - o) * inv);
        let (t0, t1) = (a.min(b).max_element().max(0.0), a.max(b).min_element());
        in_box += (t0 <= t1) as u32;
    }
    println!("20000 rays: {hits} meet the fox, {kept} meet its swept triangles, {in_box} its swept box");
    assert!(hits > 100, "the test's rays do reach the fox");
    assert!(kept < in_box, "per-triangle bounds re-trace fewer rays than one box");
}
