//! Scene files: every shipped scene and README example parses; each class
//! of bad scene gives an error naming the file, the line and the problem.

use avis_pipeline::artifact::Material;
use avis_pipeline::scene::{FsResources, SceneError, load_scene, load_scene_from};
use avis_tests::fixtures;
use std::path::{Path, PathBuf};

fn fx(rel: &str) -> String {
    fixtures().join(rel).canonicalize().unwrap().display().to_string()
}

/// A valid minimal scene with absolute asset paths; `extra` is appended.
fn minimal(extra: &str) -> String {
    format!(
        "[render]\nwidth = 16\nheight = 8\n\n[camera]\norigin = [0.0, 1.0, 3.0]\ntarget = [0.0, 0.0, 0.0]\n\n\
         [environment]\npath = \"{}\"\n\n[[objects]]\nmesh = \"{}\"\n{extra}",
        fx("conventions/env/constant_16x8.exr"),
        fx("meshes/plane.obj")
    )
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn load_err(text: &str) -> (SceneError, String) {
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "scene.toml", text);
    let e = load_scene(&p).expect_err("scene should be rejected");
    let msg = e.to_string();
    assert!(msg.contains("scene.toml") || msg.contains(dir.path().to_str().unwrap()), "error names no file: {msg}");
    (e, msg)
}

#[test]
fn shipped_scenes_parse() {
    let mut n = 0;
    for dir in [
        "scenes",
        "conventions/camera_framing",
        "conventions/env_one_texel",
        "conventions/env_one_texel_rot90",
        "conventions/furnace",
        "conventions/ggx_spheres",
    ] {
        for entry in std::fs::read_dir(fixtures().join(dir)).unwrap() {
            let p = entry.unwrap().path();
            if p.extension().is_some_and(|e| e == "toml") {
                let s = load_scene(&p).unwrap_or_else(|e| panic!("{e}"));
                assert!(!s.asset.objects.is_empty());
                n += 1;
            }
        }
    }
    assert!(n >= 6);
}

#[test]
fn readme_examples_parse() {
    let readme = std::fs::read_to_string(fixtures().join("../README.md")).unwrap();
    let mut blocks = 0;
    let mut rest = readme.as_str();
    while let Some(start) = rest.find("```toml\n") {
        let body = &rest[start + 8..];
        let end = body.find("```").unwrap();
        // README examples are written relative to fixtures/scenes/.
        let resources = FsResources { base: fixtures().join("scenes") };
        load_scene_from(&body[..end], &format!("README.md block {blocks}"), &resources)
            .unwrap_or_else(|e| panic!("README example {blocks}: {e}"));
        blocks += 1;
        rest = &body[end..];
    }
    assert!(blocks >= 1, "README has no ```toml example");
}

#[test]
fn defaults_apply() {
    let dir = tempfile::tempdir().unwrap();
    let s = load_scene(&write(dir.path(), "s.toml", &minimal(""))).unwrap();
    assert_eq!((s.render.aa, s.render.shadows, s.render.frames, s.render.fps), (None, true, 1, 24.0));
    assert_eq!(s.render.quality, "default");
    assert_eq!(s.camera.fov_deg, 40.0);
    assert_eq!(s.asset.environment.scale, 1.0);
    let m = &s.asset.materials[s.asset.objects[0].material as usize];
    assert!(matches!(m, Material::Avis { name, .. } if name == "default"));
}

#[test]
fn unknown_key_names_line_and_key() {
    let (e, msg) = load_err(&minimal("colour = 3\n"));
    assert_eq!(e.line, Some(14), "{msg}");
    assert!(msg.contains("colour"), "{msg}");
    let (e, msg) = load_err(&minimal("").replace("[render]\n", "[render]\nresolution = 3\n"));
    assert_eq!(e.line, Some(2), "{msg}");
    assert!(msg.contains("resolution"));
}

#[test]
fn wrong_type_is_reported() {
    let (e, msg) = load_err(&minimal("").replace("width = 16", "width = \"wide\""));
    assert_eq!(e.line, Some(2), "{msg}");
    assert!(msg.contains("invalid type") || msg.contains("expected"), "{msg}");
}

#[test]
fn bad_values_name_the_key() {
    for (from, to, key) in [
        ("width = 16", "width = 0", "render.width"),
        ("height = 8", "height = 8\nquality = \"best\"", "render.quality"),
        ("target = [0.0, 0.0, 0.0]", "target = [0.0, 1.0, 3.0]", "camera.target"),
        ("target = [0.0, 0.0, 0.0]", "target = [0.0, 0.0, 0.0]\nfov_deg = 190.0", "camera.fov_deg"),
        ("height = 8", "height = 8\nfps = -1.0", "render.fps"),
    ] {
        let (e, msg) = load_err(&minimal("").replace(from, to));
        assert_eq!(e.key.as_deref(), Some(key), "{msg}");
        assert!(e.line.is_some(), "{msg}");
    }
    // The lighting's splits: τ out of range, and a depth past the subdivision's 8;
    // the pixel rules' contrast and κ out of range.
    for (quality, key) in [
        ("lighting_split = -1.0", "quality.lighting_split"),
        ("lighting_split = nan", "quality.lighting_split"),
        ("cell_depth = 6\nlighting_depth = 3", "quality.lighting_depth"),
        ("lighting_depth = 9", "quality.lighting_depth"),
        ("highlight_contrast = -0.5", "quality.highlight_contrast"),
        ("highlight_contrast = inf", "quality.highlight_contrast"),
        ("share_contrast = -0.1", "quality.share_contrast"),
        ("share_contrast = 2000.0", "quality.share_contrast"),
        ("bright_pixels = -1.0", "quality.bright_pixels"),
        ("bright_pixels = nan", "quality.bright_pixels"),
        ("brdf_alpha_entries = 1", "quality.brdf_alpha_entries"),
        ("brdf_theta_entries = 500", "quality.brdf_theta_entries"),
    ] {
        let (e, msg) = load_err(&format!("{}\n[quality]\n{quality}\n", minimal("")));
        assert_eq!(e.key.as_deref(), Some(key), "{quality}: {msg}");
        assert!(e.line.is_some(), "{msg}");
    }
    let (e, msg) = load_err(&minimal("material = \"gold\"\n"));
    assert_eq!(e.key.as_deref(), Some("objects[0].material"), "{msg}");
    assert!(msg.contains("gold"));
    let (e, msg) =
        load_err(&minimal("").replace("[[objects]]", "[materials.m]\nalpha = 2.0\nfresnel = \"none\"\n\n[[objects]]"));
    assert_eq!(e.key.as_deref(), Some("materials.m.alpha"), "{msg}");
    assert_eq!(e.line, Some(13), "{msg}");
    let (e, _) = load_err(&minimal("").replace("[[objects]]", "[materials.m]\nfresnel = \"fancy\"\n\n[[objects]]"));
    assert_eq!(e.key.as_deref(), Some("materials.m.fresnel"));
    let (e, msg) = load_err(&minimal("keyframes = [ { t = 1.0 }, { t = 0.5 } ]\n"));
    assert_eq!(e.key.as_deref(), Some("objects[0].keyframes[1].t"), "{msg}");
    // A rotating map's keys: increasing times, both fields required.
    let env_keys =
        |keys: &str| minimal("").replace("\n\n[[objects]]", &format!("\nkeyframes = [ {keys} ]\n\n[[objects]]"));
    let (e, msg) = load_err(&env_keys("{ t = 1.0, rotate_y_deg = 0.0 }, { t = 1.0, rotate_y_deg = 90.0 }"));
    assert_eq!(e.key.as_deref(), Some("environment.keyframes[1].t"), "{msg}");
    assert!(msg.contains("increase"), "{msg}");
    let (_, msg) = load_err(&env_keys("{ t = 0.0 }"));
    assert!(msg.contains("rotate_y_deg"), "{msg}");
    let dir = tempfile::tempdir().unwrap();
    let ok = env_keys("{ t = 0.0, rotate_y_deg = 10.0 }, { t = 2.0, rotate_y_deg = 50.0 }");
    let s = load_scene(&write(dir.path(), "s.toml", &ok)).unwrap();
    assert_eq!([-1.0, 0.0, 1.0, 2.0, 3.0].map(|t| s.environment_rotation_at(t)), [10.0, 10.0, 30.0, 50.0, 50.0]);
}

#[test]
fn missing_file_is_named() {
    let text = minimal("").replace(&fx("meshes/plane.obj"), "no/such/mesh.obj");
    let (e, msg) = load_err(&text);
    assert_eq!(e.key.as_deref(), Some("objects[0].mesh"));
    assert!(msg.contains("no/such/mesh.obj") && msg.contains("not found"), "{msg}");
    let text = minimal("").replace(&fx("conventions/env/constant_16x8.exr"), "sky.hdr");
    let (_, msg) = load_err(&text);
    assert!(msg.contains("sky.hdr") && msg.contains("not found"), "{msg}");
}

#[test]
fn bad_mesh_index_is_named() {
    let dir = tempfile::tempdir().unwrap();
    write(dir.path(), "bad.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 7\n");
    let scene = write(dir.path(), "s.toml", &minimal("").replace(&fx("meshes/plane.obj"), "bad.obj"));
    let msg = load_scene(&scene).unwrap_err().to_string();
    assert!(msg.contains("bad.obj"), "{msg}");
}

#[test]
fn non_2_to_1_env_map_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let env = dir.path().join("square.exr");
    avis_pipeline::image_io::write_exr(&env, 8, 8, |_, _| [1.0; 3]).unwrap();
    let scene =
        write(dir.path(), "s.toml", &minimal("").replace(&fx("conventions/env/constant_16x8.exr"), "square.exr"));
    let msg = load_scene(&scene).unwrap_err().to_string();
    assert!(msg.contains("square.exr") && msg.contains("8×8") && msg.contains("twice as wide"), "{msg}");
}

#[test]
fn obj_normals_follow_the_rules() {
    let dir = tempfile::tempdir().unwrap();
    let bunny = fx("meshes/bunny.obj");
    let smooth =
        load_scene(&write(dir.path(), "a.toml", &minimal("").replace(&fx("meshes/plane.obj"), &bunny))).unwrap();
    let flat = load_scene(&write(
        dir.path(),
        "b.toml",
        &minimal("face_normals = true\n").replace(&fx("meshes/plane.obj"), &bunny),
    ))
    .unwrap();
    let (s, f) = (&smooth.asset.meshes[0], &flat.asset.meshes[0]);
    assert_eq!(s.indices.len(), 3674);
    assert_eq!(s.positions.len(), 1839, "smooth keeps shared vertices");
    assert_eq!(f.positions.len(), 3 * 3674, "flat splits every face");
    for t in f.indices.iter().step_by(97) {
        let [a, b, c] = t.map(|i| f.positions[i as usize]);
        let n = (b - a).cross(c - a).normalize_or_zero();
        if n != glam::Vec3::ZERO {
            assert!((f.normals[t[0] as usize] - n).length() < 1e-5);
        }
    }
    assert!(s.normals.iter().all(|n| (n.length() - 1.0).abs() < 1e-5));
}

#[test]
fn gltf_meshes_and_materials_load() {
    let dir = tempfile::tempdir().unwrap();
    let fox =
        load_scene(&write(dir.path(), "f.toml", &minimal("").replace(&fx("meshes/plane.obj"), &fx("gltf/Fox.glb"))))
            .unwrap();
    let obj = &fox.asset.objects[0];
    let mesh = &fox.asset.meshes[obj.mesh as usize];
    assert!(mesh.indices.len() > 500 && mesh.uvs.len() == mesh.positions.len());
    match &fox.asset.materials[obj.material as usize] {
        Material::MetallicRoughness { base_texture, .. } => {
            assert!(base_texture.is_some(), "the fox has a base colour texture")
        }
        m => panic!("expected the glTF material, got {m:?}"),
    }
    assert!(!fox.asset.textures.is_empty());
    let skin = load_scene(&write(
        dir.path(),
        "s.toml",
        &minimal("").replace(&fx("meshes/plane.obj"), &fx("gltf/SimpleSkin.gltf")),
    ))
    .unwrap();
    assert!(!skin.asset.meshes[0].indices.is_empty());
}

#[test]
fn textures_load_as_srgb_or_linear() {
    let dir = tempfile::tempdir().unwrap();
    // A 2×1 PNG: mid-grey 128 (sRGB) and white.
    let img = image_png(&[128, 128, 128, 255, 255, 255]);
    std::fs::write(dir.path().join("t.png"), img).unwrap();
    let text = minimal("material = \"m\"\n")
        .replace("[[objects]]", "[materials.m]\ndiffuse = \"t.png\"\nalpha = \"t.png\"\n\n[[objects]]");
    let s = load_scene(&write(dir.path(), "s.toml", &text)).unwrap();
    assert_eq!(s.asset.textures.len(), 2, "one sRGB decode for the colour, one linear for alpha");
    let srgb = &s.asset.textures[0].texels[0][0];
    let linear = &s.asset.textures[1].texels[0][0];
    assert!((srgb - 0.2158).abs() < 1e-3, "{srgb}");
    assert!((linear - 128.0 / 255.0).abs() < 1e-6, "{linear}");
}

fn image_png(rgb: &[u8]) -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.png");
    avis_pipeline::image_io::write_png_rgb8(&p, (rgb.len() / 3) as u32, 1, rgb).unwrap();
    std::fs::read(p).unwrap()
}

/// An ASCII PLY of `m` with normals and UVs (v up, as OBJ writes it).
fn ascii_ply(m: &avis_pipeline::artifact::Mesh) -> String {
    let mut s = format!(
        "ply\nformat ascii 1.0\ncomment from an OBJ\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         property float nx\nproperty float ny\nproperty float nz\nproperty float u\nproperty float v\nelement face {}\n\
         property list uchar int vertex_indices\nend_header\n",
        m.positions.len(),
        m.indices.len()
    );
    for (i, p) in m.positions.iter().enumerate() {
        let (n, t) = (m.normals[i], m.uvs[i]);
        s += &format!("{} {} {} {} {} {} {} {}\n", p.x, p.y, p.z, n.x, n.y, n.z, t.x, 1.0 - t.y);
    }
    for t in &m.indices {
        s += &format!("3 {} {} {}\n", t[0], t[1], t[2]);
    }
    s
}

/// A binary little-endian PLY of `m`'s positions and triangles only.
fn binary_ply(m: &avis_pipeline::artifact::Mesh) -> Vec<u8> {
    let mut b = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         element face {}\nproperty list uchar uint vertex_indices\nend_header\n",
        m.positions.len(),
        m.indices.len()
    )
    .into_bytes();
    for p in &m.positions {
        for c in p.to_array() {
            b.extend(c.to_le_bytes());
        }
    }
    for t in &m.indices {
        b.push(3);
        for i in t {
            b.extend(i.to_le_bytes());
        }
    }
    b
}

#[test]
fn ply_meshes_load_as_the_same_geometry_from_obj() {
    use avis_pipeline::scene::load_obj;
    let dir = tempfile::tempdir().unwrap();
    // ASCII, with normals and UVs: the OBJ's own.
    let obj = load_obj(&std::fs::read(fixtures().join("meshes/plane_uv.obj")).unwrap(), "plane_uv.obj").unwrap();
    std::fs::write(dir.path().join("plane.ply"), ascii_ply(&obj)).unwrap();
    // Binary, positions only: smooth normals, as the OBJ without normals gets.
    let suz = load_obj(&std::fs::read(fixtures().join("meshes/suzanne.obj")).unwrap(), "suzanne.obj").unwrap();
    std::fs::write(dir.path().join("suzanne.ply"), binary_ply(&suz)).unwrap();
    let text = minimal("").replace(&fx("meshes/plane.obj"), "plane.ply") + "\n[[objects]]\nmesh = \"suzanne.ply\"\n";
    let s = load_scene(&write(dir.path(), "p.toml", &text)).unwrap();
    let (plane, suzanne) = (&s.asset.meshes[0], &s.asset.meshes[1]);
    assert_eq!(plane.positions, obj.positions);
    assert_eq!(plane.indices, obj.indices);
    for (a, b) in plane.normals.iter().zip(&obj.normals) {
        assert!((*a - *b).length() < 1e-6);
    }
    for (a, b) in plane.uvs.iter().zip(&obj.uvs) {
        assert!((*a - *b).length() < 1e-6, "{a} against {b}");
    }
    assert_eq!((&suzanne.positions, &suzanne.indices, &suzanne.normals), (&suz.positions, &suz.indices, &suz.normals));
    // A quad is two triangles (a fan); a bad index names the face.
    let quad = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
                element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 0 1\n0 0 1\n4 0 1 2 3\n";
    std::fs::write(dir.path().join("quad.ply"), quad).unwrap();
    let s =
        load_scene(&write(dir.path(), "q.toml", &minimal("").replace(&fx("meshes/plane.obj"), "quad.ply"))).unwrap();
    assert_eq!(s.asset.meshes[0].indices, [[0, 1, 2], [0, 2, 3]]);
    std::fs::write(dir.path().join("bad.ply"), quad.replace("4 0 1 2 3", "3 0 1 9")).unwrap();
    let e =
        load_scene(&write(dir.path(), "b.toml", &minimal("").replace(&fx("meshes/plane.obj"), "bad.ply"))).unwrap_err();
    assert!(e.to_string().contains("bad.ply") && e.to_string().contains("face 0"), "{e}");
    std::fs::write(dir.path().join("cut.ply"), &binary_ply(&suz)[..4000]).unwrap();
    let e =
        load_scene(&write(dir.path(), "c.toml", &minimal("").replace(&fx("meshes/plane.obj"), "cut.ply"))).unwrap_err();
    assert!(e.to_string().contains("cut.ply"), "{e}");
}

#[test]
fn obj_mtl_materials_apply_per_group_where_the_scene_gives_none() {
    let dir = tempfile::tempdir().unwrap();
    let obj = "mtllib parts.mtl\no left\nv 0 0 0\nv 1 0 0\nv 0 0 1\nusemtl red\nf 1 2 3\n\
               o right\nv 2 0 0\nv 3 0 0\nv 2 0 1\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl shiny\nf 4/1 5/2 6/3\n";
    let mtl = "newmtl red\nKd 0.8 0.1 0.1\nNs 100\n\nnewmtl shiny\nKd 0.2 0.2 0.2\nKs 0.5 0.5 0.5\nPr 0.3\nmap_Kd tex/t.png\n";
    std::fs::create_dir_all(dir.path().join("m/tex")).unwrap();
    std::fs::write(dir.path().join("m/parts.obj"), obj).unwrap();
    std::fs::write(dir.path().join("m/parts.mtl"), mtl).unwrap();
    std::fs::write(dir.path().join("m/tex/t.png"), image_png(&[255, 0, 0, 0, 255, 0])).unwrap();
    let text = minimal("").replace(&fx("meshes/plane.obj"), "m/parts.obj");
    let s = load_scene(&write(dir.path(), "s.toml", &text)).unwrap();
    assert_eq!(s.asset.objects.len(), 2, "one object per group");
    let mat = |k: usize| &s.asset.materials[s.asset.objects[k].material as usize];
    match (mat(0), mat(1)) {
        (
            Material::Avis { diffuse: d0, alpha: a0, specular: s0, .. },
            Material::Avis { diffuse: d1, alpha: a1, specular: s1, .. },
        ) => {
            use avis_pipeline::artifact::{ColorParam, ScalarParam};
            assert_eq!(*d0, ColorParam::Constant([0.8, 0.1, 0.1]));
            assert_eq!(*s0, ColorParam::Constant([0.0; 3]));
            let ScalarParam::Constant(a0) = a0 else { panic!("constant α") };
            assert!((a0 - (2.0f32 / 102.0).sqrt()).abs() < 1e-6, "α = √(2/(Ns + 2)): {a0}");
            assert!(matches!(d1, ColorParam::Texture(_)), "map_Kd, relative to the OBJ");
            assert_eq!(*s1, ColorParam::Constant([0.5; 3]));
            let ScalarParam::Constant(a1) = a1 else { panic!("constant α") };
            assert!((a1 - 0.09).abs() < 1e-6, "α = Pr²: {a1}");
        }
        m => panic!("avis materials expected, got {m:?}"),
    }
    // The same geometry as the OBJ loaded whole, group by group.
    let whole = avis_pipeline::scene::load_obj(obj.as_bytes(), "parts.obj").unwrap();
    let split: Vec<glam::Vec3> = s.asset.meshes.iter().flat_map(|m| m.positions.clone()).collect();
    assert_eq!(split, whole.positions);
    // The scene's material wins over the library's.
    let named = load_scene(&write(
        dir.path(),
        "n.toml",
        &minimal("material = \"m\"\n")
            .replace(&fx("meshes/plane.obj"), "m/parts.obj")
            .replace("[[objects]]", "[materials.m]\ndiffuse = 0.3\n\n[[objects]]"),
    ))
    .unwrap();
    assert!(named.asset.objects.iter().all(|o| o.material == named.asset.objects[0].material));
    // A missing library is not an error: the default material.
    std::fs::remove_file(dir.path().join("m/parts.mtl")).unwrap();
    let bare = load_scene(&write(dir.path(), "b.toml", &text)).unwrap();
    assert_eq!(bare.asset.objects.len(), 1);
}
