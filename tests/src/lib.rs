//! Shared helpers of the cross-crate tests: one non-trivial value of every
//! artifact kind, small test stages with CPU and GPU twins, paths to fixtures.

use avis_pipeline::artifact::*;
use avis_pipeline::gpu::{Binding, ComputeKernel, GpuContext};
use avis_pipeline::{Inputs, RunContext, Slot, Stage, StageError};
use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The repository's `fixtures/` directory.
pub fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fixtures")
}

/// One value of every artifact kind, each with non-default content.
pub fn one_of_each() -> Vec<AnyArtifact> {
    let layout = MapLayout { n_phi: 8, n_theta: 3, theta_max: 2.0 };
    let mut maps = VisibilityMaps::new(layout, 2);
    maps.set(1, 5, true);
    maps.rays_traced = 48;
    let mesh = Mesh {
        name: "tri".into(),
        positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y],
        normals: vec![Vec3::Z; 3],
        uvs: vec![Vec2::ZERO, Vec2::X, Vec2::Y],
        indices: vec![[0, 1, 2]],
        material: None,
        deform: Some(Deform {
            rig: 0,
            node: 1,
            skin: Some(0),
            influences: 4,
            joints: vec![0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0],
            weights: vec![1.0, 0.0, 0.0, 0.0, 0.5, 0.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            morph_positions: vec![vec![Vec3::Z; 3]],
            morph_normals: vec![vec![]],
            flat: true,
        }),
    };
    let node = |name: &str, parent: u32| RigNode {
        name: name.into(),
        parent,
        matrix: glam::Mat4::IDENTITY,
        translation: Vec3::ZERO,
        rotation: glam::Quat::IDENTITY,
        scale: Vec3::ONE,
        weights: vec![0.25],
    };
    let rig = Rig {
        file: "rig.gltf".into(),
        nodes: vec![node("joint", ROOT), node("mesh", ROOT)],
        skins: vec![Skin { joints: vec![0], inverse_bind: vec![glam::Mat4::IDENTITY] }],
        clip: Some(Clip {
            name: "bend".into(),
            channels: vec![Channel {
                node: 0,
                path: ChannelPath::Translation,
                interpolation: Interpolation::Linear,
                times: vec![0.0, 1.0],
                values: vec![0.0, 0.0, 0.0, 0.0, 1.0, 0.0],
                width: 3,
            }],
            duration: 1.0,
            speed: 1.0,
        }),
    };
    let material = Material::Avis {
        name: "m".into(),
        diffuse: ColorParam::Constant([0.5, 0.4, 0.3]),
        specular: ColorParam::Texture(0),
        alpha: ScalarParam::Texture { texture: 0, channel: 1 },
        fresnel: Fresnel::Schlick,
    };
    let texture = Texture { name: "t".into(), width: 1, height: 1, texels: vec![[0.1, 0.2, 0.3, 1.0]] };
    let asset = SceneAsset {
        meshes: vec![mesh.clone()],
        materials: vec![material.clone()],
        textures: vec![texture.clone()],
        objects: vec![ObjectDesc {
            name: "o".into(),
            mesh: 0,
            material: 0,
            transform: Trs::default(),
            keyframes: vec![Keyframe { t: 1.0, translate: Some(Vec3::X), rotate_deg: None, scale: None }],
            two_sided: true,
        }],
        environment: EnvTransform { scale: 2.0, rotate_y_deg: 30.0 },
        rigs: vec![rig],
    };
    let posed = avis_pipeline::scene::pose::pose(&asset, 0.5);
    let lobe = SgLobe { axis: Vec3::Y, sharpness: 10.0, amplitude: [1.0, 2.0, 3.0] };
    vec![
        AnyArtifact::SceneAsset(asset),
        AnyArtifact::EnvironmentMap(EnvironmentMap {
            width: 4,
            height: 2,
            texels: (0..8).map(|i| [i as f32, 0.5, 2.0]).collect(),
            source: "test".into(),
            clamped_texels: 1,
        }),
        AnyArtifact::PosedScene(posed),
        AnyArtifact::Camera(Camera::look_at(Vec3::new(0.0, 1.0, 3.0), Vec3::ZERO, Vec3::Y, 40.0, 64, 48).unwrap()),
        AnyArtifact::LightingSg(LightingSg {
            lobes: vec![lobe, SgLobe { sharpness: 1e5, ..lobe }],
            source_width: 4,
            source_height: 2,
            rel_l2_error: 0.1,
            rel_l2_error_cosine: 0.01,
            rel_l2_error_gloss: 0.05,
            residual: None,
        }),
        AnyArtifact::BrdfSgTable(BrdfSgTable {
            lobes_per_entry: 1,
            alphas: vec![0.01, 1.0],
            theta_o: vec![0.0],
            entries: vec![
                BrdfFitEntry {
                    lobes: vec![BrdfLobe { axis: Vec3::Z, sharpness: 2e4, amplitude: 3.0 }],
                    rel_l2_error: 0.2,
                    energy_error: 0.01,
                },
                BrdfFitEntry {
                    lobes: vec![BrdfLobe { axis: Vec3::Z, sharpness: 2.0, amplitude: 0.3 }],
                    rel_l2_error: 0.05,
                    energy_error: 0.0,
                },
            ],
        }),
        AnyArtifact::SampleSet(SampleSet {
            samples: vec![
                Sample {
                    object: 0,
                    position_object: Vec3::ZERO,
                    normal_object: Vec3::Y,
                    position: Vec3::ZERO,
                    normal: Vec3::Y,
                    level: 1,
                    parent: NO_PARENT,
                    spacing: 0.1,
                },
                Sample {
                    object: 0,
                    position_object: Vec3::X,
                    normal_object: Vec3::Y,
                    position: Vec3::X,
                    normal: Vec3::Y,
                    level: 2,
                    parent: 0,
                    spacing: 0.05,
                },
            ],
            neighbour_offsets: vec![0, 1, 2],
            neighbours: vec![1, 0],
            base_spacing: 0.1,
            seed: 7,
        }),
        AnyArtifact::VisibilityMaps(maps),
        AnyArtifact::Ssdf(Ssdf {
            layout,
            map_count: 1,
            d_max: 0.39,
            values: (0..24).map(|i| i as f32 * 0.01 - 0.1).collect(),
        }),
        AnyArtifact::ShadingVisibility(ShadingVisibility {
            width: 2,
            height: 1,
            points: vec![ShadingPoint {
                pixel: 1,
                weight: 1.0,
                object: 0,
                position: Vec3::ONE,
                normal: Vec3::Y,
                uv: [0.25, 0.5],
                footprint: 0.0,
                first_cell: 0,
                cell_count: 2,
                traced_own_map: false,
            }],
            cells: vec![
                Cell {
                    phi: [0.0, 1.0],
                    theta: [0.0, 0.5],
                    boundary: CellBoundary::Line { k: 0.5, b: 0.1, visible_below: true },
                },
                Cell {
                    phi: [1.0, 2.0],
                    theta: [0.0, 0.5],
                    boundary: CellBoundary::Meridian { c: 1.5, visible_left: false },
                },
            ],
        }),
        AnyArtifact::Image(Image { width: 2, height: 1, pixels: vec![[1.0, 0.0, 0.5], [f32::MAX, 1e-30, 0.0]] }),
    ]
}

/// Params of [`ScaleImage`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScaleParams {
    /// Multiplier.
    pub factor: f32,
}

/// A test stage with both twins: multiplies every pixel of an image.
/// Its GPU twin exercises the dispatch helper and the parity harness.
pub struct ScaleImage;

const SCALE_WGSL: &str = r#"
struct Params { factor: f32, count: u32, _pad0: u32, _pad1: u32 }
@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read_write> data: array<f32>;
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    if (id.x < params.count) { data[id.x] = data[id.x] * params.factor; }
}
"#;

impl Stage for ScaleImage {
    type Params = ScaleParams;
    type Output = Image;
    const NAME: &'static str = "test_scale_image";
    const VERSION: u32 = 1;
    const INPUTS: &'static [Slot] = &[Slot::required("image", ArtifactKind::Image)];
    const HAS_GPU: bool = true;

    fn run_cpu(p: &ScaleParams, inputs: &Inputs<'_>, ctx: &RunContext) -> Result<Image, StageError> {
        let img: &Image = inputs.get("image")?;
        ctx.record("pixels", img.pixels.len() as f64);
        Ok(Image { pixels: img.pixels.iter().map(|px| px.map(|c| c * p.factor)).collect(), ..img.clone() })
    }

    fn run_gpu(p: &ScaleParams, inputs: &Inputs<'_>, gpu: &GpuContext, _ctx: &RunContext) -> Result<Image, StageError> {
        let img: &Image = inputs.get("image")?;
        let data: Vec<f32> = img.pixels.iter().flatten().copied().collect();
        let params = [p.factor.to_bits(), data.len() as u32, 0, 0];
        let kernel = ComputeKernel { label: "test_scale_image", source: SCALE_WGSL, entry: "main" };
        let out = gpu.dispatch(
            &kernel,
            &[Binding::Uniform(bytemuck::cast_slice(&params)), Binding::ReadWrite(bytemuck::cast_slice(&data))],
            [(data.len() as u32).div_ceil(64), 1, 1],
        )?;
        let v: Vec<f32> = bytemuck::pod_collect_to_vec(&out[0]);
        Ok(Image { pixels: v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(), ..img.clone() })
    }
}

/// Params of [`AddImages`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AddParams {
    /// Added to every channel afterwards.
    pub offset: f32,
}

/// A CPU-only test stage with two inputs: a + b + offset.
pub struct AddImages;

impl Stage for AddImages {
    type Params = AddParams;
    type Output = Image;
    const NAME: &'static str = "test_add_images";
    const VERSION: u32 = 1;
    const INPUTS: &'static [Slot] =
        &[Slot::required("a", ArtifactKind::Image), Slot::required("b", ArtifactKind::Image)];

    fn run_cpu(p: &AddParams, inputs: &Inputs<'_>, _ctx: &RunContext) -> Result<Image, StageError> {
        let (a, b): (&Image, &Image) = (inputs.get("a")?, inputs.get("b")?);
        if (a.width, a.height) != (b.width, b.height) {
            return Err(StageError::Failed { stage: Self::NAME, message: "image sizes differ".into() });
        }
        let pixels =
            a.pixels.iter().zip(&b.pixels).map(|(x, y)| std::array::from_fn(|k| x[k] + y[k] + p.offset)).collect();
        Ok(Image { pixels, ..a.clone() })
    }
}

/// A small gradient image.
pub fn gradient(w: u32, h: u32) -> Image {
    let mut img = Image::new(w, h);
    for y in 0..h {
        for x in 0..w {
            img.set(x, y, [x as f32 / w as f32, y as f32 / h as f32, 0.25]);
        }
    }
    img
}

/// A posed test scene under the constant 16 × 8 map from `[[objects]]`
/// TOML, where `PLANE`, `BOX`, `SUZANNE` and `SPHERE` (the conventions'
/// unit sphere) stand for the fixture meshes.
pub fn scene_with(objects: &str) -> avis_pipeline::artifact::PosedScene {
    let dir = tempfile::tempdir().expect("temp dir");
    let m = |f: &str| fixtures().join("meshes").join(f).canonicalize().expect("fixture mesh").display().to_string();
    let env = fixtures().join("conventions/env/constant_16x8.exr").canonicalize().expect("fixture map");
    let text = format!(
        "[render]\nwidth = 8\nheight = 8\n[camera]\norigin = [0.0, 1.0, 3.0]\ntarget = [0.0, 0.0, 0.0]\n[environment]\npath = \"{}\"\n{}",
        env.display(),
        objects
            .replace("PLANE", &m("plane.obj"))
            .replace("BOX", &m("box.obj"))
            .replace("SUZANNE", &m("suzanne.obj"))
            .replace("SPHERE", &m("../conventions/meshes/sphere.obj"))
    );
    std::fs::write(dir.path().join("s.toml"), text).expect("write scene");
    let scene = avis_pipeline::scene::load_scene(&dir.path().join("s.toml")).expect("valid test scene");
    avis_pipeline::scene::pose::pose(&scene.asset, 0.0)
}

/// Global relative RMSE of `a` against `b` (fixtures/conventions/README.md:
/// sqrt(mean over pixels and channels of (a − b)²) / mean(b)), and the same
/// without the `drop` pixels of largest Σc (a − b)², same denominator.
pub fn rel_rmse(a: &Image, b: &Image, drop: usize) -> (f64, f64) {
    let n = (a.pixels.len() * 3) as f64;
    let mean = b.pixels.iter().flatten().map(|&x| x as f64).sum::<f64>() / n;
    let mut per: Vec<f64> = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .map(|(p, q)| (0..3).map(|c| (p[c] as f64 - q[c] as f64).powi(2)).sum())
        .collect();
    let all = (per.iter().sum::<f64>() / n).sqrt() / mean;
    per.sort_by(|x, y| y.total_cmp(x));
    let kept = (per[drop.min(per.len())..].iter().sum::<f64>() / n).sqrt() / mean;
    (all, kept)
}

/// A level-1 sample at `p` with normal `n` on object 0.
pub fn sample_at(p: glam::Vec3, n: glam::Vec3, spacing: f32) -> Sample {
    Sample {
        object: 0,
        position_object: p,
        normal_object: n,
        position: p,
        normal: n,
        level: 1,
        parent: NO_PARENT,
        spacing,
    }
}

/// Makes the default scene's camera move over frames 0 to 2: its origin
/// from (0, 2.2, 5.5) to (3, 2, 4) and its fov to 50° by frame 2 (held
/// after), the target fixed: a moving camera over static geometry.
pub fn swing_the_camera(scene: &mut avis_pipeline::scene::Scene) {
    let key = |t: f32, origin: glam::Vec3, fov_deg: Option<f32>| avis_pipeline::scene::CameraKey {
        t,
        origin: Some(origin),
        target: None,
        up: None,
        fov_deg,
    };
    scene.camera.keys = vec![
        key(0.0, glam::Vec3::new(0.0, 2.2, 5.5), None),
        key(2.0 / scene.render.fps, glam::Vec3::new(3.0, 2.0, 4.0), Some(50.0)),
    ];
}
