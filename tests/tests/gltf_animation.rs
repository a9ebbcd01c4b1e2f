//! glTF animation, skins and morph targets against an independent
//! computation written here from the glTF 2.0 specification: its own JSON
//! and accessor reader (strides, normalised integers, sparse accessors),
//! its own key search, slerp (Appendix C) and cubic Hermite, its own node
//! hierarchy and skinning. Only the file and the formulas are shared with
//! the loader; posed corners must agree within 1e-5 of the model's size.
//! Plus the rules and errors of the README's "Meshes" section.

use avis_pipeline::scene::{SceneError, load_scene};
use glam::{Mat3, Mat4, Quat, Vec3};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

fn asset(name: &str) -> PathBuf {
    avis_tests::fixtures().join("gltf").join(name)
}

// ---------------------------------------------------------------- reader

/// A glTF document and its buffers, read without the `gltf` crate.
struct Doc {
    json: Value,
    buffers: Vec<Vec<u8>>,
}

fn base64(text: &str) -> Vec<u8> {
    let val = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        b'/' => 63,
        _ => panic!("not base64: {c}"),
    } as u32;
    let bytes: Vec<u8> = text.bytes().filter(|&c| c != b'=').collect();
    let mut out = Vec::new();
    for chunk in bytes.chunks(4) {
        let mut n = 0u32;
        for (i, &c) in chunk.iter().enumerate() {
            n |= val(c) << (18 - 6 * i);
        }
        out.extend_from_slice(&n.to_be_bytes()[1..chunk.len()]);
    }
    out
}

impl Doc {
    fn open(path: &Path) -> Doc {
        let bytes = std::fs::read(path).unwrap();
        let (json, bin): (Value, Option<Vec<u8>>) = if bytes.starts_with(b"glTF") {
            // GLB: 12-byte header, then chunks of (length, type, data).
            let mut at = 12;
            let (mut json, mut bin) = (None, None);
            while at + 8 <= bytes.len() {
                let len = u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
                let kind = &bytes[at + 4..at + 8];
                let data = &bytes[at + 8..at + 8 + len];
                if kind == b"JSON" {
                    json = Some(serde_json::from_slice(data).unwrap());
                } else if kind == b"BIN\0" {
                    bin = Some(data.to_vec());
                }
                at += 8 + len;
            }
            (json.unwrap(), bin)
        } else {
            (serde_json::from_slice(&bytes).unwrap(), None)
        };
        let buffers = json["buffers"]
            .as_array()
            .unwrap()
            .iter()
            .map(|b| match b["uri"].as_str() {
                None => bin.clone().unwrap(),
                Some(uri) if uri.starts_with("data:") => base64(&uri[uri.find(',').unwrap() + 1..]),
                Some(uri) => std::fs::read(path.parent().unwrap().join(uri)).unwrap(),
            })
            .collect();
        Doc { json, buffers }
    }

    /// Accessor `i` as elements of f32 components (integers as they are,
    /// or mapped to [0, 1] / [−1, 1] where `normalized`).
    fn accessor(&self, i: usize) -> Vec<Vec<f32>> {
        let a = &self.json["accessors"][i];
        let count = a["count"].as_u64().unwrap() as usize;
        let comps = match a["type"].as_str().unwrap() {
            "SCALAR" => 1,
            "VEC2" => 2,
            "VEC3" => 3,
            "VEC4" => 4,
            "MAT4" => 16,
            t => panic!("type {t}"),
        };
        let ct = a["componentType"].as_u64().unwrap();
        let normalized = a["normalized"].as_bool().unwrap_or(false);
        let mut out = match a["bufferView"].as_u64() {
            Some(v) => {
                self.read(v as usize, a["byteOffset"].as_u64().unwrap_or(0) as usize, count, comps, ct, normalized)
            }
            None => vec![vec![0.0; comps]; count],
        };
        if let Some(sparse) = a.get("sparse") {
            let n = sparse["count"].as_u64().unwrap() as usize;
            let ix = &sparse["indices"];
            let indices = self.read(
                ix["bufferView"].as_u64().unwrap() as usize,
                ix["byteOffset"].as_u64().unwrap_or(0) as usize,
                n,
                1,
                ix["componentType"].as_u64().unwrap(),
                false,
            );
            let vs = &sparse["values"];
            let values = self.read(
                vs["bufferView"].as_u64().unwrap() as usize,
                vs["byteOffset"].as_u64().unwrap_or(0) as usize,
                n,
                comps,
                ct,
                normalized,
            );
            for (k, v) in indices.iter().zip(values) {
                out[k[0] as usize] = v;
            }
        }
        out
    }

    fn read(&self, view: usize, offset: usize, count: usize, comps: usize, ct: u64, normalized: bool) -> Vec<Vec<f32>> {
        let v = &self.json["bufferViews"][view];
        let buf = &self.buffers[v["buffer"].as_u64().unwrap() as usize];
        let base = v["byteOffset"].as_u64().unwrap_or(0) as usize + offset;
        let size = match ct {
            5120 | 5121 => 1,
            5122 | 5123 => 2,
            _ => 4,
        };
        let stride = v["byteStride"].as_u64().map_or(size * comps, |s| s as usize);
        (0..count)
            .map(|e| {
                (0..comps)
                    .map(|c| {
                        let at = base + e * stride + c * size;
                        let b = &buf[at..at + size];
                        match (ct, normalized) {
                            (5126, _) => f32::from_le_bytes(b.try_into().unwrap()),
                            (5121, false) => b[0] as f32,
                            (5121, true) => b[0] as f32 / 255.0,
                            (5123, false) => u16::from_le_bytes(b.try_into().unwrap()) as f32,
                            (5123, true) => u16::from_le_bytes(b.try_into().unwrap()) as f32 / 65535.0,
                            (5125, _) => u32::from_le_bytes(b.try_into().unwrap()) as f32,
                            (5120, true) => (b[0] as i8 as f32 / 127.0).max(-1.0),
                            (5122, true) => (i16::from_le_bytes(b.try_into().unwrap()) as f32 / 32767.0).max(-1.0),
                            _ => panic!("component type {ct}"),
                        }
                    })
                    .collect()
            })
            .collect()
    }
}

// ---------------------------------------------------------------- the spec

/// Appendix C's slerp, shortest path.
fn slerp(a: [f32; 4], b: [f32; 4], s: f32) -> [f32; 4] {
    let mut d: f32 = (0..4).map(|i| a[i] * b[i]).sum();
    let mut b = b;
    if d < 0.0 {
        b = b.map(|x| -x);
        d = -d;
    }
    let (ka, kb) = if d > 0.9995 {
        (1.0 - s, s)
    } else {
        let th0 = d.acos();
        let th = th0 * s;
        ((th0 - th).sin() / th0.sin(), th.sin() / th0.sin())
    };
    let q: Vec<f32> = (0..4).map(|i| ka * a[i] + kb * b[i]).collect();
    let n = q.iter().map(|x| x * x).sum::<f32>().sqrt();
    [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
}

/// The value of an animation sampler at clip time t (clamped to its keys).
fn sample(doc: &Doc, sampler: &Value, path: &str, t: f32) -> Vec<f32> {
    let times: Vec<f32> = doc.accessor(sampler["input"].as_u64().unwrap() as usize).iter().map(|v| v[0]).collect();
    let out: Vec<f32> = doc.accessor(sampler["output"].as_u64().unwrap() as usize).concat();
    let interp = sampler["interpolation"].as_str().unwrap_or("LINEAR");
    let cubic = interp == "CUBICSPLINE";
    let w = out.len() / times.len() / if cubic { 3 } else { 1 };
    let at = |k: usize, part: usize| -> Vec<f32> {
        let start = if cubic { (3 * k + part) * w } else { k * w };
        out[start..start + w].to_vec()
    };
    let n = times.len();
    let value = if t <= times[0] {
        at(0, 1)
    } else if t >= times[n - 1] {
        at(n - 1, 1)
    } else {
        let k = (0..n - 1).find(|&k| t >= times[k] && t < times[k + 1]).unwrap();
        let dt = times[k + 1] - times[k];
        let s = (t - times[k]) / dt;
        match interp {
            "STEP" => at(k, 1),
            "LINEAR" if path == "rotation" => {
                let (a, b) = (at(k, 1), at(k + 1, 1));
                slerp([a[0], a[1], a[2], a[3]], [b[0], b[1], b[2], b[3]], s).to_vec()
            }
            "LINEAR" => at(k, 1).iter().zip(at(k + 1, 1)).map(|(a, b)| a * (1.0 - s) + b * s).collect(),
            _ => {
                let (p0, m0, p1, m1) = (at(k, 1), at(k, 2), at(k + 1, 1), at(k + 1, 0));
                let (s2, s3) = (s * s, s * s * s);
                (0..w)
                    .map(|c| {
                        (2.0 * s3 - 3.0 * s2 + 1.0) * p0[c]
                            + (s3 - 2.0 * s2 + s) * dt * m0[c]
                            + (-2.0 * s3 + 3.0 * s2) * p1[c]
                            + (s3 - s2) * dt * m1[c]
                    })
                    .collect()
            }
        }
    };
    if path == "rotation" {
        let n = value.iter().map(|x| x * x).sum::<f32>().sqrt();
        value.iter().map(|x| x / n).collect()
    } else {
        value
    }
}

/// Mesh-node corners posed at scene time `t` by clip `clip`, independently:
/// per triangle corner (the file's index order), the world position, and
/// the world normal where the file has normals.
struct Posed {
    corners: Vec<Vec3>,
    normals: Option<Vec<Vec3>>,
    size: f32,
}

fn pose_independently(doc: &Doc, clip: usize, t: f32, object: Mat4) -> Posed {
    let nodes = doc.json["nodes"].as_array().unwrap();
    let anim = &doc.json["animations"][clip];
    let mut duration = 0.0f32;
    for s in anim["samplers"].as_array().unwrap() {
        let times = doc.accessor(s["input"].as_u64().unwrap() as usize);
        duration = duration.max(times.iter().map(|v| v[0]).fold(0.0, f32::max));
    }
    let u = if duration > 0.0 { t.rem_euclid(duration) } else { 0.0 };
    // Local TRS per node, animated channels applied.
    let mut trs: Vec<(Vec3, Quat, Vec3, Option<Mat4>)> = nodes
        .iter()
        .map(|n| {
            let f = |k: &str, d: Vec<f32>| -> Vec<f32> {
                n.get(k)
                    .map(|v| v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap() as f32).collect())
                    .unwrap_or(d)
            };
            let m = n.get("matrix").map(|_| Mat4::from_cols_slice(&f("matrix", vec![])));
            let (t, r, s) =
                (f("translation", vec![0.0; 3]), f("rotation", vec![0.0, 0.0, 0.0, 1.0]), f("scale", vec![1.0; 3]));
            (Vec3::from_slice(&t), Quat::from_slice(&r), Vec3::from_slice(&s), m)
        })
        .collect();
    let mut weights: Vec<Option<Vec<f32>>> = vec![None; nodes.len()];
    for ch in anim["channels"].as_array().unwrap() {
        let node = ch["target"]["node"].as_u64().unwrap() as usize;
        let path = ch["target"]["path"].as_str().unwrap();
        let v = sample(doc, &anim["samplers"][ch["sampler"].as_u64().unwrap() as usize], path, u);
        match path {
            "translation" => trs[node].0 = Vec3::from_slice(&v),
            "rotation" => trs[node].1 = Quat::from_slice(&v),
            "scale" => trs[node].2 = Vec3::from_slice(&v),
            _ => weights[node] = Some(v),
        }
        trs[node].3 = None;
    }
    let mut parent = vec![None; nodes.len()];
    for (i, n) in nodes.iter().enumerate() {
        for c in n.get("children").and_then(Value::as_array).into_iter().flatten() {
            parent[c.as_u64().unwrap() as usize] = Some(i);
        }
    }
    let global = |mut i: usize| -> Mat4 {
        let mut m = Mat4::IDENTITY;
        loop {
            let (t, r, s, mat) = trs[i];
            m = mat.unwrap_or_else(|| Mat4::from_translation(t) * Mat4::from_quat(r) * Mat4::from_scale(s)) * m;
            match parent[i] {
                Some(p) => i = p,
                None => return m,
            }
        }
    };
    let (mi, mesh_node) = nodes.iter().enumerate().find(|(_, n)| n.get("mesh").is_some()).unwrap();
    let mesh = &doc.json["meshes"][mesh_node["mesh"].as_u64().unwrap() as usize];
    let prim = &mesh["primitives"][0];
    let attr = |k: &str| prim["attributes"].get(k).map(|a| doc.accessor(a.as_u64().unwrap() as usize));
    let v3 = |e: &Vec<Vec<f32>>| e.iter().map(|v| Vec3::from_slice(v)).collect::<Vec<_>>();
    let mut p = v3(&attr("POSITION").unwrap());
    let mut n = attr("NORMAL").map(|a| v3(&a));
    // Morph targets: weights from the channel, else the node's, else the mesh's.
    let w: Vec<f32> = weights[mi].clone().unwrap_or_else(|| {
        mesh_node
            .get("weights")
            .or_else(|| mesh.get("weights"))
            .map(|w| w.as_array().unwrap().iter().map(|x| x.as_f64().unwrap() as f32).collect())
            .unwrap_or_default()
    });
    for (k, target) in prim.get("targets").and_then(Value::as_array).into_iter().flatten().enumerate() {
        let wk = w.get(k).copied().unwrap_or(0.0);
        if let Some(a) = target.get("POSITION") {
            for (p, d) in p.iter_mut().zip(v3(&doc.accessor(a.as_u64().unwrap() as usize))) {
                *p += wk * d;
            }
        }
        if let (Some(a), Some(n)) = (target.get("NORMAL"), n.as_mut()) {
            for (n, d) in n.iter_mut().zip(v3(&doc.accessor(a.as_u64().unwrap() as usize))) {
                *n += wk * d;
            }
        }
    }
    // Skin (the mesh node's own transform ignored), else the node's world matrix.
    let per_vertex: Vec<Mat4> = match mesh_node.get("skin") {
        Some(s) => {
            let skin = &doc.json["skins"][s.as_u64().unwrap() as usize];
            let joints: Vec<usize> =
                skin["joints"].as_array().unwrap().iter().map(|j| j.as_u64().unwrap() as usize).collect();
            let ibm = doc.accessor(skin["inverseBindMatrices"].as_u64().unwrap() as usize);
            let jm: Vec<Mat4> = joints.iter().zip(&ibm).map(|(&j, b)| global(j) * Mat4::from_cols_slice(b)).collect();
            let mut sets = Vec::new();
            for k in 0.. {
                match (attr(&format!("JOINTS_{k}")), attr(&format!("WEIGHTS_{k}"))) {
                    (Some(j), Some(w)) => sets.push((j, w)),
                    _ => break,
                }
            }
            (0..p.len())
                .map(|v| {
                    let total: f32 = sets.iter().map(|(_, w)| w[v].iter().sum::<f32>()).sum();
                    let mut m = Mat4::ZERO;
                    for (j, w) in &sets {
                        for c in 0..4 {
                            m += jm[j[v][c] as usize] * (w[v][c] / total);
                        }
                    }
                    m
                })
                .collect()
        }
        None => vec![global(mi); p.len()],
    };
    for v in 0..p.len() {
        let m = object * per_vertex[v];
        p[v] = m.transform_point3(p[v]);
        if let Some(n) = n.as_mut() {
            n[v] = (Mat3::from_mat4(m).inverse().transpose() * n[v]).normalize();
        }
    }
    let order: Vec<usize> = match prim.get("indices") {
        Some(i) => doc.accessor(i.as_u64().unwrap() as usize).iter().map(|v| v[0] as usize).collect(),
        None => (0..p.len()).collect(),
    };
    let lo = p.iter().fold(Vec3::splat(f32::MAX), |a, &b| a.min(b));
    let hi = p.iter().fold(Vec3::splat(f32::MIN), |a, &b| a.max(b));
    Posed {
        corners: order.iter().map(|&i| p[i]).collect(),
        normals: n.map(|n| order.iter().map(|&i| n[i]).collect()),
        size: (hi - lo).length(),
    }
}

// ---------------------------------------------------------------- scenes

fn scene_text(mesh: &Path, object_extra: &str, frames: u32, fps: f32) -> String {
    let env = avis_tests::fixtures().join("env/city.hdr");
    format!(
        "[render]\nwidth = 8\nheight = 6\nframes = {frames}\nfps = {fps}\n\n[camera]\norigin = [0, 1, 400]\ntarget = [0, 0, 0]\n\n\
         [environment]\npath = \"{}\"\n\n[[objects]]\nmesh = \"{}\"\n{object_extra}\n",
        env.display(),
        mesh.display()
    )
}

fn load(dir: &Path, text: &str) -> Result<avis_pipeline::scene::Scene, SceneError> {
    let p = dir.join("s.toml");
    std::fs::write(&p, text).unwrap();
    load_scene(&p)
}

/// Frame `frame` of the scene's only glTF object against the independent pose.
fn check_frame(scene: &avis_pipeline::scene::Scene, doc: &Doc, clip: usize, frame: u32, object: Mat4, speed: f32) {
    let t = scene.frame_time(frame) * speed;
    let want = pose_independently(doc, clip, t, object);
    let posed = scene.posed_at(frame);
    let o = &posed.objects[0];
    let got: Vec<Vec3> = o.indices.iter().flat_map(|tri| tri.map(|i| o.positions[i as usize])).collect();
    assert_eq!(got.len(), want.corners.len(), "corner count");
    let tol = 1e-5 * want.size;
    let worst = got.iter().zip(&want.corners).map(|(a, b)| (*a - *b).length()).fold(0.0, f32::max);
    assert!(worst <= tol, "frame {frame} (t = {t}): a corner is {worst} off (tolerance {tol})");
    let normals: Vec<Vec3> = o.indices.iter().flat_map(|tri| tri.map(|i| o.normals[i as usize])).collect();
    match &want.normals {
        Some(n) => {
            let worst = normals.iter().zip(n).map(|(a, b)| (*a - *b).length()).fold(0.0, f32::max);
            assert!(worst < 1e-4, "frame {frame}: a normal is {worst} off");
        }
        None => {
            // No normals in the file: flat, from the posed triangle (glTF 3.7.2.1).
            for (f, c) in want.corners.chunks(3).enumerate() {
                let Some(face) = (c[1] - c[0]).cross(c[2] - c[0]).try_normalize() else { continue };
                for k in 0..3 {
                    let d = (normals[3 * f + k] - face).length();
                    assert!(
                        d < 1e-3,
                        "frame {frame}, face {f}: normal {} is not the face's {face}",
                        normals[3 * f + k]
                    );
                }
            }
        }
    }
}

#[test]
fn fox_walk_is_posed_as_the_spec_says() {
    let dir = tempfile::tempdir().unwrap();
    // Walk is animation 1; 10 fps frames past its duration check the loop;
    // the object's own transform applies on top.
    let extra = "animation = \"Walk\"\ntranslate = [3, 0, -2]\nrotate_deg = [0, 30, 0]\nscale = 0.5\n";
    let scene = load(dir.path(), &scene_text(&asset("Fox.glb"), extra, 12, 10.0)).unwrap();
    let doc = Doc::open(&asset("Fox.glb"));
    assert_eq!(doc.json["animations"][1]["name"], "Walk");
    let object = Mat4::from_scale_rotation_translation(
        Vec3::splat(0.5),
        Quat::from_rotation_y(30f32.to_radians()),
        Vec3::new(3.0, 0.0, -2.0),
    );
    for frame in [0, 3, 7, 11] {
        check_frame(&scene, &doc, 1, frame, object, 1.0);
    }
    assert!(scene.is_animated());
    // Frames differ: the fox walks.
    assert_ne!(scene.posed_at(0).objects[0].positions, scene.posed_at(3).objects[0].positions);
}

#[test]
fn simple_skin_and_simple_morph_follow_the_spec() {
    let dir = tempfile::tempdir().unwrap();
    let skin = load(dir.path(), &scene_text(&asset("SimpleSkin.gltf"), "animation = 0\n", 8, 1.5)).unwrap();
    let doc = Doc::open(&asset("SimpleSkin.gltf"));
    for frame in 0..8 {
        check_frame(&skin, &doc, 0, frame, Mat4::IDENTITY, 1.0);
    }
    let morph =
        load(dir.path(), &scene_text(&asset("SimpleMorph.gltf"), "animation = 0\nanimation_speed = 0.5\n", 9, 1.0))
            .unwrap();
    let doc = Doc::open(&asset("SimpleMorph.gltf"));
    for frame in 0..9 {
        check_frame(&morph, &doc, 0, frame, Mat4::IDENTITY, 0.5);
    }
}

// ---------------------------------------------------------------- a generated file

/// Little-endian bytes of f32s.
fn f32s(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// A strip of 8 vertices (two joints bend it) with normals, two
/// JOINTS/WEIGHTS sets whose weights do not sum to 1, a morph target
/// given by a sparse accessor with no buffer view (positions) and a dense
/// normal delta, and STEP, CUBICSPLINE and LINEAR channels.
fn generated(dir: &Path) -> PathBuf {
    let mut bin: Vec<u8> = Vec::new();
    let mut views: Vec<Value> = Vec::new();
    let mut view = |bin: &mut Vec<u8>, bytes: Vec<u8>| -> usize {
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        views.push(json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len()}));
        bin.extend(bytes);
        views.len() - 1
    };
    let pos: Vec<f32> = (0..8).flat_map(|i| [(i / 2) as f32 * 0.5, 0.0, (i % 2) as f32 * 0.3]).collect();
    let nrm: Vec<f32> = (0..8).flat_map(|i| [0.1 * i as f32, 1.0, 0.0]).collect();
    let idx: Vec<u16> = vec![0, 1, 2, 2, 1, 3, 2, 3, 4, 4, 3, 5, 4, 5, 6, 6, 5, 7];
    let j0: Vec<u8> = (0..8).flat_map(|i| [0u8, 1, if i > 5 { 1 } else { 0 }, 0]).collect();
    let w0: Vec<f32> = (0..8).flat_map(|i| [1.0 - i as f32 / 8.0, i as f32 / 8.0, 0.0, 0.0]).collect();
    let j1: Vec<u8> = (0..8).flat_map(|_| [1u8, 0, 0, 0]).collect();
    let w1: Vec<f32> = (0..8).flat_map(|i| [0.25 * (i % 3) as f32, 0.0, 0.0, 0.0]).collect();
    let ibm: Vec<f32> = [Mat4::IDENTITY, Mat4::from_translation(Vec3::new(-1.0, 0.0, 0.0))]
        .iter()
        .flat_map(|m| m.to_cols_array())
        .collect();
    let sparse_idx: Vec<u8> = vec![1, 4, 6];
    let sparse_val: Vec<f32> = vec![0.0, 0.4, 0.0, 0.1, 0.3, -0.1, 0.0, 0.6, 0.2];
    let morph_n: Vec<f32> = (0..8).flat_map(|i| [0.0, 0.0, 0.05 * i as f32]).collect();
    let t_step: Vec<f32> = vec![0.0, 0.5, 1.0];
    let v_step: Vec<f32> = vec![0.0, 0.0, 0.0, 0.0, 0.2, 0.0, 0.1, 0.1, 0.0];
    let t_cubic: Vec<f32> = vec![0.0, 0.8, 2.0];
    let q = |a: f32| Quat::from_rotation_z(a).to_array();
    let mut v_cubic = Vec::new();
    for (k, a) in [0.0f32, 0.7, -0.4].into_iter().enumerate() {
        let tangent = [0.0, 0.0, 0.3 * (k as f32 - 1.0), 0.05];
        v_cubic.extend(tangent);
        v_cubic.extend(q(a));
        v_cubic.extend(tangent.map(|x| -x));
    }
    let t_w: Vec<f32> = vec![0.0, 1.0, 2.0];
    let v_w: Vec<f32> = vec![0.0, 1.0, 0.3];
    let t_s: Vec<f32> = vec![0.2, 1.8];
    let v_s: Vec<f32> = vec![1.0, 1.0, 1.0, 1.3, 0.8, 1.0];

    let vp = view(&mut bin, f32s(&pos));
    let vn = view(&mut bin, f32s(&nrm));
    let vi = view(&mut bin, idx.iter().flat_map(|x| x.to_le_bytes()).collect());
    let vj0 = view(&mut bin, j0);
    let vw0 = view(&mut bin, f32s(&w0));
    let vj1 = view(&mut bin, j1);
    let vw1 = view(&mut bin, f32s(&w1));
    let vibm = view(&mut bin, f32s(&ibm));
    let vsi = view(&mut bin, sparse_idx);
    let vsv = view(&mut bin, f32s(&sparse_val));
    let vmn = view(&mut bin, f32s(&morph_n));
    let vts = view(&mut bin, f32s(&t_step));
    let vvs = view(&mut bin, f32s(&v_step));
    let vtc = view(&mut bin, f32s(&t_cubic));
    let vvc = view(&mut bin, f32s(&v_cubic));
    let vtw = view(&mut bin, f32s(&t_w));
    let vvw = view(&mut bin, f32s(&v_w));
    let vtsc = view(&mut bin, f32s(&t_s));
    let vvsc = view(&mut bin, f32s(&v_s));
    let acc = |v: usize, ct: u32, count: usize, ty: &str| json!({"bufferView": v, "componentType": ct, "count": count, "type": ty});
    let mut p_acc = acc(vp, 5126, 8, "VEC3");
    p_acc["min"] = json!([0.0, 0.0, 0.0]);
    p_acc["max"] = json!([1.5, 0.0, 0.3]);
    let accessors = json!([
        p_acc,
        acc(vn, 5126, 8, "VEC3"),
        acc(vi, 5123, 18, "SCALAR"),
        acc(vj0, 5121, 8, "VEC4"),
        acc(vw0, 5126, 8, "VEC4"),
        acc(vj1, 5121, 8, "VEC4"),
        acc(vw1, 5126, 8, "VEC4"),
        acc(vibm, 5126, 2, "MAT4"),
        {"componentType": 5126, "count": 8, "type": "VEC3",
         "sparse": {"count": 3, "indices": {"bufferView": vsi, "componentType": 5121},
                    "values": {"bufferView": vsv}}},
        acc(vmn, 5126, 8, "VEC3"),
        acc(vts, 5126, 3, "SCALAR"),
        acc(vvs, 5126, 3, "VEC3"),
        acc(vtc, 5126, 3, "SCALAR"),
        acc(vvc, 5126, 9, "VEC4"),
        acc(vtw, 5126, 3, "SCALAR"),
        acc(vvw, 5126, 3, "SCALAR"),
        acc(vtsc, 5126, 2, "SCALAR"),
        acc(vvsc, 5126, 2, "VEC3"),
    ]);
    let doc = json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, 3]}],
        "nodes": [
            {"name": "root", "children": [1], "translation": [0.0, 0.1, 0.0]},
            {"name": "bend", "translation": [1.0, 0.0, 0.0], "rotation": [0.0, 0.0, 0.0, 1.0]},
            {"name": "strip", "mesh": 0, "skin": 0},
            {"name": "holder", "children": [2], "translation": [9.0, 9.0, 9.0]}
        ],
        "meshes": [{"primitives": [{
            "attributes": {"POSITION": 0, "NORMAL": 1, "JOINTS_0": 3, "WEIGHTS_0": 4, "JOINTS_1": 5, "WEIGHTS_1": 6},
            "indices": 2,
            "targets": [{"POSITION": 8, "NORMAL": 9}]
        }], "weights": [0.5]}],
        "skins": [{"joints": [0, 1], "inverseBindMatrices": 7}],
        "animations": [{
            "name": "bend",
            "samplers": [
                {"input": 10, "output": 11, "interpolation": "STEP"},
                {"input": 12, "output": 13, "interpolation": "CUBICSPLINE"},
                {"input": 14, "output": 15},
                {"input": 16, "output": 17, "interpolation": "LINEAR"}
            ],
            "channels": [
                {"sampler": 0, "target": {"node": 0, "path": "translation"}},
                {"sampler": 1, "target": {"node": 1, "path": "rotation"}},
                {"sampler": 2, "target": {"node": 2, "path": "weights"}},
                {"sampler": 3, "target": {"node": 1, "path": "scale"}}
            ]
        }],
        "buffers": [{"uri": "strip.bin", "byteLength": bin.len()}],
        "bufferViews": views,
        "accessors": accessors
    });
    std::fs::write(dir.join("strip.bin"), &bin).unwrap();
    let path = dir.join("strip.gltf");
    std::fs::write(&path, serde_json::to_vec_pretty(&doc).unwrap()).unwrap();
    path
}

#[test]
fn step_cubic_spline_sparse_morphs_and_two_weight_sets_follow_the_spec() {
    let dir = tempfile::tempdir().unwrap();
    let file = generated(dir.path());
    let scene = load(dir.path(), &scene_text(&file, "animation = \"bend\"\n", 13, 5.0)).unwrap();
    let doc = Doc::open(&file);
    // 0.2 s steps over the 2 s clip: both sides of every STEP key, inside
    // and outside the scale keys, and past the end (the loop).
    for frame in 0..13 {
        check_frame(&scene, &doc, 0, frame, Mat4::IDENTITY, 1.0);
    }
}

#[test]
fn static_gltf_meshes_are_posed_at_rest_with_flat_normals_when_the_file_has_none() {
    let dir = tempfile::tempdir().unwrap();
    let scene = load(dir.path(), &scene_text(&asset("SimpleMorph.gltf"), "", 1, 24.0)).unwrap();
    assert!(!scene.is_animated());
    assert!(scene.asset.meshes[0].deform.is_none());
    // At rest: the mesh's default weights (0.5, 0.5), flat +Z normals.
    let doc = Doc::open(&asset("SimpleMorph.gltf"));
    let p = doc.accessor(1);
    let (d0, d1) = (doc.accessor(2), doc.accessor(3));
    let o = &scene.posed_at(0).objects[0];
    for (k, tri) in o.indices.iter().flat_map(|t| *t).enumerate() {
        let v = [0usize, 1, 2][k];
        let want = Vec3::from_slice(&p[v]) + 0.5 * Vec3::from_slice(&d0[v]) + 0.5 * Vec3::from_slice(&d1[v]);
        assert!((o.positions[tri as usize] - want).length() < 1e-6);
        assert!((o.normals[tri as usize] - Vec3::Z).length() < 1e-6, "{}", o.normals[tri as usize]);
    }
}

// ---------------------------------------------------------------- bad input

fn err(dir: &Path, text: &str) -> String {
    match load(dir, text) {
        Ok(_) => panic!("expected an error"),
        Err(e) => e.to_string(),
    }
}

fn edit(src: &Path, dir: &Path, f: impl Fn(&mut Value)) -> PathBuf {
    let mut doc: Value = serde_json::from_slice(&std::fs::read(src).unwrap()).unwrap();
    f(&mut doc);
    let out = dir.join("edited.gltf");
    std::fs::write(&out, serde_json::to_vec(&doc).unwrap()).unwrap();
    out
}

#[test]
fn bad_animation_input_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let fox = asset("Fox.glb");
    let e = err(dir.path(), &scene_text(&fox, "animation = \"Jump\"\n", 1, 24.0));
    assert!(e.contains("Survey") && e.contains("Walk") && e.contains("Run"), "the error lists the clips: {e}");
    let e = err(dir.path(), &scene_text(&fox, "animation = 7\n", 1, 24.0));
    assert!(e.contains("no animation 7") && e.contains("Walk"), "{e}");
    let obj = avis_tests::fixtures().join("meshes/plane.obj");
    let e = err(dir.path(), &scene_text(&obj, "animation = \"Walk\"\n", 1, 24.0));
    assert!(e.contains("objects[0].animation") && e.contains("not one"), "{e}");
    let e = err(dir.path(), &scene_text(&fox, "animation_speed = 2\n", 1, 24.0));
    assert!(e.contains("give animation too"), "{e}");

    let file = generated(dir.path());
    // A joint index past the skin's two joints.
    let bad = edit(&file, dir.path(), |d| {
        d["skins"][0]["joints"] = json!([0]);
        d["accessors"][7]["count"] = json!(1);
    });
    let e = err(dir.path(), &scene_text(&bad, "animation = 0\n", 1, 24.0));
    assert!(e.contains("past the skin's 1 joints"), "{e}");
    // A morph target with fewer entries than the primitive's vertices.
    let bad = edit(&file, dir.path(), |d| d["accessors"][9]["count"] = json!(5));
    let e = err(dir.path(), &scene_text(&bad, "animation = 0\n", 1, 24.0));
    assert!(e.contains("morph target 0") && e.contains("8 vertices"), "{e}");
    // A required extension avis does not implement.
    let bad = edit(&file, dir.path(), |d| {
        d["extensionsUsed"] = json!(["KHR_draco_mesh_compression"]);
        d["extensionsRequired"] = json!(["KHR_draco_mesh_compression"]);
    });
    let e = err(dir.path(), &scene_text(&bad, "", 1, 24.0));
    assert!(e.contains("KHR_draco_mesh_compression") && e.contains("does not implement"), "{e}");
    // Key times that do not increase: the STEP channel's [0, 0.5, 1] made [0, 0, 1].
    std::fs::write(dir.path().join("strip.bin"), {
        let mut b = std::fs::read(dir.path().join("strip.bin")).unwrap();
        let off = d_offset(&file, 10);
        b[off + 4..off + 8].copy_from_slice(&0.0f32.to_le_bytes());
        b
    })
    .unwrap();
    let e = err(dir.path(), &scene_text(&file, "animation = 0\n", 1, 24.0));
    assert!(e.contains("strictly increasing"), "{e}");
}

/// The byte offset in the buffer of accessor `a` (its view's offset).
fn d_offset(file: &Path, a: usize) -> usize {
    let doc: Value = serde_json::from_slice(&std::fs::read(file).unwrap()).unwrap();
    let v = doc["accessors"][a]["bufferView"].as_u64().unwrap() as usize;
    doc["bufferViews"][v]["byteOffset"].as_u64().unwrap() as usize
}

// ---------------------------------------------------------------- cameras

/// A file with a perspective camera on a child of a rotated parent, its
/// translation animated, and an orthographic camera; plus a triangle.
fn camera_file(dir: &Path) -> PathBuf {
    let mut bin = f32s(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    let times = bin.len();
    bin.extend(f32s(&[0.0, 2.0]));
    let values = bin.len();
    bin.extend(f32s(&[0.0, 0.0, 5.0, 2.0, 1.0, 5.0]));
    let doc = json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0, 2, 3]}],
        "nodes": [
            {"name": "rig", "rotation": Quat::from_rotation_y(0.5).to_array(), "children": [1]},
            {"name": "eye", "camera": 0, "translation": [0.0, 0.0, 5.0]},
            {"name": "flat", "camera": 1},
            {"name": "tri", "mesh": 0}
        ],
        "cameras": [
            {"type": "perspective", "perspective": {"yfov": 0.6, "aspectRatio": 2.0, "znear": 0.1}},
            {"type": "orthographic", "orthographic": {"xmag": 1.0, "ymag": 1.0, "znear": 0.1, "zfar": 10.0}}
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "animations": [{"name": "dolly", "samplers": [{"input": 1, "output": 2}],
                        "channels": [{"sampler": 0, "target": {"node": 1, "path": "translation"}}]}],
        "buffers": [{"uri": "cam.bin", "byteLength": bin.len()}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 36},
            {"buffer": 0, "byteOffset": times, "byteLength": 8},
            {"buffer": 0, "byteOffset": values, "byteLength": 24}
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]},
            {"bufferView": 1, "componentType": 5126, "count": 2, "type": "SCALAR", "min": [0], "max": [2]},
            {"bufferView": 2, "componentType": 5126, "count": 2, "type": "VEC3"}
        ]
    });
    std::fs::write(dir.join("cam.bin"), &bin).unwrap();
    let path = dir.join("cam.gltf");
    std::fs::write(&path, serde_json::to_vec_pretty(&doc).unwrap()).unwrap();
    path
}

fn camera_scene(camera: &str, frames: u32) -> String {
    let env = avis_tests::fixtures().join("env/city.hdr");
    let mesh = avis_tests::fixtures().join("meshes/box.obj");
    format!(
        "[render]\nwidth = 64\nheight = 32\nframes = {frames}\nfps = 2\n\n[camera]\n{camera}\n\n\
         [environment]\npath = \"{}\"\n\n[[objects]]\nmesh = \"{}\"\n",
        env.display(),
        mesh.display()
    )
}

#[test]
fn a_gltf_camera_looks_down_its_nodes_minus_z_with_the_renders_aspect() {
    let dir = tempfile::tempdir().unwrap();
    let file = camera_file(dir.path());
    let text = camera_scene(&format!("gltf = \"{}\"\nnode = \"eye\"\nanimation = \"dolly\"", file.display()), 5);
    let scene = load(dir.path(), &text).unwrap();
    assert!(scene.camera_moves());
    let r = Quat::from_rotation_y(0.5);
    for frame in 0..5 {
        let t = frame as f32 / 2.0;
        let s = (t % 2.0) / 2.0; // the clip loops over its 2 s
        let local = Vec3::new(0.0, 0.0, 5.0).lerp(Vec3::new(2.0, 1.0, 5.0), s);
        let cam = scene.camera_at(frame);
        assert!((cam.origin - r * local).length() < 1e-5, "frame {frame}: {} against {}", cam.origin, r * local);
        assert!((cam.forward - r * -Vec3::Z).length() < 1e-6);
        assert!((cam.up - r * Vec3::Y).length() < 1e-6);
        // yfov 0.6 rad over a 64 × 32 image (the file's aspectRatio 2 is the render's by chance; it is ignored).
        let hfov = 2.0 * ((0.3f32).tan() * 2.0).atan();
        assert!((cam.fov_deg - hfov.to_degrees()).abs() < 1e-4, "{}", cam.fov_deg);
        // The vertical field of view is the file's: the top edge's ray is yfov / 2 above forward.
        let top = cam.ray_direction(32.0, 0.0);
        assert!((top.angle_between(cam.forward) - 0.3).abs() < 1e-5);
    }
    // Without the clip the node is at rest.
    let text = camera_scene(&format!("gltf = \"{}\"\nnode = \"eye\"", file.display()), 3);
    let still = load(dir.path(), &text).unwrap();
    assert!(!still.camera_moves());
    assert!((still.camera_at(2).origin - r * Vec3::new(0.0, 0.0, 5.0)).length() < 1e-5);
}

#[test]
fn bad_cameras_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let file = camera_file(dir.path());
    let e = err(dir.path(), &camera_scene(&format!("gltf = \"{}\"\nnode = \"flat\"", file.display()), 1));
    assert!(e.contains("orthographic"), "{e}");
    let e = err(dir.path(), &camera_scene(&format!("gltf = \"{}\"\nnode = \"nobody\"", file.display()), 1));
    assert!(e.contains("\"eye\"") && e.contains("\"flat\""), "the error lists the camera nodes: {e}");
    let e = err(dir.path(), &camera_scene(&format!("gltf = \"{}\"\nnode = \"tri\"", file.display()), 1));
    assert!(e.contains("has no camera"), "{e}");
    let e = err(dir.path(), &camera_scene(&format!("gltf = \"{}\"", file.display()), 1));
    assert!(e.contains("camera.gltf") && e.contains("node"), "{e}");
    let e = err(dir.path(), &camera_scene("target = [0, 0, 0]", 1));
    assert!(e.contains("camera.origin") && e.contains("missing"), "{e}");
    // Keys may set what the static values leave out; a key that makes the camera degenerate is named by frame.
    let ok = "keyframes = [{ t = 0, origin = [0, 1, 4], target = [0, 0, 0] }, { t = 1, origin = [4, 1, 0] }]";
    assert!(load(dir.path(), &camera_scene(ok, 3)).is_ok());
    let bad = "target = [0, 0, 0]\nkeyframes = [{ t = 0, origin = [0, 1, 4] }, { t = 1, origin = [0, 0, 0] }]";
    let e = err(dir.path(), &camera_scene(bad, 3));
    assert!(e.contains("camera.keyframes") && e.contains("frame 2") && e.contains("target equals origin"), "{e}");
    let e = err(
        dir.path(),
        &camera_scene("origin = [0, 1, 4]\ntarget = [0, 0, 0]\nkeyframes = [{ t = 1, fov_deg = 0 }]", 1),
    );
    assert!(e.contains("camera.keyframes[0].fov_deg"), "{e}");
    let e = err(dir.path(), &camera_scene("origin = [0, 1, 4]\ntarget = [0, 0, 0]\nanimation = 0", 1));
    assert!(e.contains("camera.animation"), "{e}");
}

#[test]
fn the_morph_blob_fixture_follows_the_spec() {
    // Position and normal deltas on a node that is not skinned: its world matrix, then the deltas' normals.
    let scene = load_scene(&avis_tests::fixtures().join("scenes/morph_blob.toml")).unwrap();
    let file = asset("morph_blob.gltf");
    let doc = Doc::open(&file);
    for frame in [0, 3, 6, 9, 17, 23] {
        // Object 1 is the blob; check_frame reads object 0, so pose a one-object view.
        let mut one = scene.clone();
        one.asset.objects.remove(0);
        check_frame(&one, &doc, 0, frame, Mat4::IDENTITY, 1.0);
    }
}

#[test]
fn fox_walk_frames_hold_defaults_bound_against_the_reference() {
    // Frames 0, 24 and 47 of the walk at `default` against the exact Monte
    // Carlo reference (1024 paths per pixel), over geometry pixels: within
    // the corpus test's per-scene bound for `default` (12 %).
    let mut scene = load_scene(&avis_tests::fixtures().join("scenes/fox_walk.toml")).unwrap();
    scene.render.width = 64;
    scene.render.height = 48;
    for frame in [0u32, 24, 47] {
        let mut exec = avis_pipeline::Executor::new(avis_pipeline::BackendChoice::Cpu);
        let opts = avis_stages::render::frame_options(frame, Some("default"));
        let image = avis_stages::render::render_frame(&scene, &opts, &mut exec, &mut |_| {}).unwrap().image;
        let posed = scene.posed_at(frame);
        let camera = scene.camera_at(frame);
        let params = avis_stages::reference::ReferenceParams::exact(1024, 1);
        let reference =
            avis_stages::reference::render(&posed, &camera, &scene.environment, &params, Default::default());
        let mask = avis_stages::render::geometry_mask(&posed, &camera);
        let m = avis_pipeline::metrics::compare(&image, &reference, Some(&mask));
        let bias = m.bias.expect("compare measures the bias");
        println!("frame {frame}: rel. RMSE {:.4}, bias {bias:+.4}", m.rel_rmse);
        assert!(m.rel_rmse <= 0.12, "frame {frame}: {:.4}", m.rel_rmse);
        assert!(bias.abs() <= 0.04, "frame {frame}: bias {bias:+.4}");
    }
}
