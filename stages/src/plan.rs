//! The planner (ARCHITECTURE §6): derive the DAG from the scene, simulating only
//! what the scene calls for, and say why each stage runs, is reused or is
//! skipped.
//!
//! It lives here rather than in `avis-pipeline` (where ARCHITECTURE §5 puts it)
//! because it names concrete stages and builds their params; the pipeline
//! crate stays ignorant of which stages exist.

use avis_pipeline::AnyArtifact;
use avis_pipeline::dag::{Dag, DagError, NodeId};
use avis_pipeline::scene::{QUALITY_PRESETS, Scene};
use avis_pipeline::stage::configure;
use std::fmt;
use std::ops::Range;

use crate::distance_transform::{DistanceTransform, DistanceTransformParams};
use crate::interpolation::{Interpolation, InterpolationParams};
use crate::quality::Quality;
use crate::sg_lighting_fit::{LightingFitParams, SgLightingFit};
use crate::shading::{Shading, ShadingParams};
use crate::spatial_sampling::{SamplingParams, SpatialSampling};
use crate::svbrdf_sg_fit::{BrdfFitParams, SvbrdfSgFit};
use crate::visibility_maps::{VisibilityMapsStage, VisibilityParams};

/// Options from the command line.
#[derive(Clone, Debug, Default)]
pub struct PlanOptions {
    /// Frames to render (None: all of `[render] frames`).
    pub frames: Option<Range<u32>>,
    /// Preset override (`--quality`).
    pub quality: Option<String>,
    /// Run every stage even where a rule would skip it (`--no-shortcuts`):
    /// the BRDF fit for an all-diffuse scene, visibility for one convex
    /// object. What the rules must reproduce is measured against this.
    pub no_shortcuts: bool,
}

/// True when the scene is one convex object: every vertex lies on or
/// behind the plane of every triangle (to 1e-5 of the mesh's size), so no
/// point of its surface sees any of it above its tangent plane and
/// nothing can cast a shadow. Convexity survives the affine T·R·S
/// transform, so the mesh is checked as loaded. Meshes too large to check
/// cheaply (over 2·10⁸ vertex–plane tests) are taken as non-convex.
pub fn single_convex_object(scene: &Scene) -> bool {
    let [obj] = scene.asset.objects.as_slice() else { return false };
    let mesh = &scene.asset.meshes[obj.mesh as usize];
    if mesh.indices.len() * mesh.positions.len() > 200_000_000 || mesh.indices.is_empty() {
        return false;
    }
    let (lo, hi) = mesh
        .positions
        .iter()
        .fold((glam::Vec3::splat(f32::MAX), glam::Vec3::splat(f32::MIN)), |(a, b), p| (a.min(*p), b.max(*p)));
    let tol = 1e-5 * (hi - lo).length().max(1e-30);
    mesh.indices.iter().all(|&[a, b, c]| {
        let [pa, pb, pc] = [a, b, c].map(|i| mesh.positions[i as usize]);
        let n = (pb - pa).cross(pc - pa);
        let len = n.length();
        if len <= 0.0 {
            return true; // degenerate triangles bound nothing
        }
        let n = n / len;
        mesh.positions.iter().all(|p| n.dot(*p - pa) <= tol)
    })
}

/// What happens to a stage.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Decision {
    /// Runs (once, or per frame).
    Run,
    /// Runs once and its output is reused by later frames.
    Reuse,
    /// Not needed by this scene.
    Skip,
}

impl fmt::Display for Decision {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Decision::Run => "run",
            Decision::Reuse => "reuse",
            Decision::Skip => "skip",
        })
    }
}

/// One line of `avis plan`.
#[derive(Clone, Debug)]
pub struct PlanEntry {
    /// Stage name.
    pub stage: &'static str,
    /// What happens to it.
    pub decision: Decision,
    /// Why.
    pub reason: String,
    /// Its nodes in the DAG.
    pub nodes: Vec<String>,
}

/// The nodes that make one frame.
#[derive(Clone, Debug)]
pub struct FrameNodes {
    /// Frame number.
    pub frame: u32,
    /// The posed scene the frame's visibility is sampled in.
    pub posed: NodeId,
    /// The posed scene the frame is shaded with: `posed`, or, where only the
    /// environment rotates, the same geometry with the frame's rotation.
    pub lit: NodeId,
    /// The camera.
    pub camera: NodeId,
    /// The frame's image (the `shading` node).
    pub image: NodeId,
}

/// A planned run.
pub struct Plan {
    /// The DAG.
    pub dag: Dag,
    /// One entry per stage of ARCHITECTURE §3, in pipeline order.
    pub entries: Vec<PlanEntry>,
    /// Per-frame node ids.
    pub frames: Vec<FrameNodes>,
    /// The knobs in force.
    pub quality: Quality,
}

/// Why no plan could be made.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// `--frames` outside the scene's frames.
    #[error("--frames {start}..{end}: the scene has frames 0..{count} ([render] frames = {count})")]
    Frames {
        /// Start.
        start: u32,
        /// End.
        end: u32,
        /// Frame count.
        count: u32,
    },
    /// Unknown preset.
    #[error("--quality {0}: unknown preset (use one of draft, default, high, ultra)")]
    Quality(String),
    /// A wiring bug.
    #[error(transparent)]
    Dag(#[from] DagError),
}

/// Why the interpolation runs as it does: its shading rate, its cells, and
/// whether its rules read the SG lighting.
fn interpolation_reason(q: &crate::quality::Quality) -> String {
    let ip = InterpolationParams::from_quality(q);
    let mut reason = format!(
        "{}² primary rays per pixel, one shading point where they share a surface, {}² where they straddle an edge",
        q.aa,
        crate::primary::refined_aa(q.aa)
    );
    if q.refine_spread_deg < 180.0 {
        reason += &format!(" or their normals spread past {}°", q.refine_spread_deg);
    }
    if q.highlight_contrast > 0.0 {
        reason += &format!(" or their highlights differ by over {} of the sky's mean luminance", q.highlight_contrast);
    }
    if q.share_contrast > 0.0 {
        reason += &format!(
            "; one point too where their normals spread within {}° and their highlights differ by at most {}",
            crate::primary::SHARE_SPREAD_MAX_DEG,
            q.share_contrast
        );
    }
    reason += &format!("; cells split up to {} times", q.cell_depth);
    if ip.splits_by_lighting() {
        reason += &format!(
            ", a cut cell {} more where the SG lighting over it can carry {} of the sky's mean irradiance",
            q.lighting_depth, q.lighting_split
        );
    }
    if q.bright_pixels > 0.0 {
        reason += &format!(
            "; a one-point pixel with a shadow boundary under a light of {} × the sky's mean radiance is shaded at its {}² sub-samples",
            q.bright_pixels, q.aa
        );
    }
    if ip.reads_lighting() {
        reason += " (reads sg_lighting_fit)";
    }
    reason
}

/// Which objects move rigidly (keyframes: their samples' maps are re-traced
/// toward them) and which deform (a glTF clip: their own samples are
/// re-traced in full), for the plan's reasons.
fn motion_summary(scene: &Scene) -> String {
    let (mut rigid, mut deforming) = (Vec::new(), Vec::new());
    for o in &scene.asset.objects {
        if scene.asset.meshes[o.mesh as usize].deform.is_some() {
            deforming.push(o.name.as_str());
        } else if !o.keyframes.is_empty() {
            rigid.push(o.name.as_str());
        }
    }
    let mut parts = Vec::new();
    if !rigid.is_empty() {
        parts.push(format!("{} rigid (keyframes)", rigid.join(", ")));
    }
    if !deforming.is_empty() {
        parts.push(format!("{} deforming (a glTF clip)", deforming.join(", ")));
    }
    parts.join("; ")
}

/// Builds the DAG for `scene`.
pub fn plan(scene: &Scene, opts: &PlanOptions) -> Result<Plan, PlanError> {
    let count = scene.render.frames;
    let frames = opts.frames.clone().unwrap_or(0..count);
    if frames.start >= frames.end || frames.end > count {
        return Err(PlanError::Frames { start: frames.start, end: frames.end, count });
    }
    let preset = opts.quality.clone().unwrap_or_else(|| scene.render.quality.clone());
    if !QUALITY_PRESETS.contains(&preset.as_str()) {
        return Err(PlanError::Quality(preset));
    }
    let quality = crate::quality::resolve(scene, Some(&preset)).ok_or(PlanError::Quality(preset))?;
    let mut dag = Dag::new();
    let mut entries = Vec::new();
    let asset = dag.add_source("scene", AnyArtifact::SceneAsset(scene.asset.clone()), &scene.file)?;
    let env = dag.add_source(
        "environment",
        AnyArtifact::EnvironmentMap(scene.environment.clone()),
        &scene.environment.source,
    )?;
    // A moving camera is a source per frame; a static one is shared.
    let moving_camera = scene.camera_moves();
    let mut cameras = Vec::new();
    for f in frames.clone() {
        if moving_camera || cameras.is_empty() {
            let name = if moving_camera { format!("camera.f{f:04}") } else { "camera".into() };
            cameras.push(dag.add_source(&name, AnyArtifact::Camera(scene.camera_at(f)), &scene.file)?);
        }
    }
    let camera_of = |f: u32| if moving_camera { cameras[(f - frames.start) as usize] } else { cameras[0] };

    let animated = scene.is_animated();
    // A rotating map changes what each frame is shaded with, not its geometry;
    // a moving camera what each frame sees.
    let rotates = scene.environment_rotates();
    let per_frame = animated || rotates || moving_camera;
    let mut frame_nodes = Vec::new();
    let mut pose_names = Vec::new();
    let mut static_pose: Option<NodeId> = None;
    let pose_params = |time: f32| crate::pose_scene::PoseParams {
        time,
        rotate_y_deg: rotates.then(|| scene.environment_rotation_at(time)),
    };
    for f in frames.clone() {
        let time = f as f32 / scene.render.fps;
        let posed = match (animated, static_pose) {
            (false, Some(p)) => p,
            _ => {
                let name = if animated { format!("pose_scene.f{f:04}") } else { "pose_scene".into() };
                let params = if animated { pose_params(time) } else { pose_params(0.0) };
                let node = dag.add_stage(
                    &name,
                    configure::<crate::pose_scene::PoseScene>(params),
                    &[("scene", asset)],
                    animated.then_some(f),
                )?;
                pose_names.push(name);
                static_pose = Some(node);
                node
            }
        };
        // Static geometry under a rotating map: the visibility's pose is
        // shared, and each frame gets a pose with its own rotation to shade with.
        let lit = if rotates && !animated {
            let name = format!("pose_scene.lit.f{f:04}");
            let node = dag.add_stage(
                &name,
                configure::<crate::pose_scene::PoseScene>(pose_params(time)),
                &[("scene", asset)],
                Some(f),
            )?;
            pose_names.push(name);
            node
        } else {
            posed
        };
        frame_nodes.push(FrameNodes { frame: f, posed, lit, camera: camera_of(f), image: posed });
    }
    let frame_count = frames.len();
    entries.push(PlanEntry {
        stage: "pose_scene",
        decision: if !(animated || rotates) && frame_count > 1 { Decision::Reuse } else { Decision::Run },
        reason: if animated {
            format!(
                "{}: posed at t = frame / {} fps for each of {frame_count} frame(s){}",
                motion_summary(scene),
                scene.render.fps,
                if rotates { ", with the environment's rotation at t" } else { "" }
            )
        } else if rotates {
            format!(
                "static geometry posed once for visibility; the environment rotates (keyframes), so each of {frame_count} frame(s) also gets a pose with its rotation to shade with"
            )
        } else if frame_count > 1 {
            format!("static geometry: posed once, reused by all {frame_count} frames")
        } else {
            "one frame: posed once".into()
        },
        nodes: pose_names,
    });

    let lighting = LightingFitParams::from_quality(&quality);
    let lighting_node =
        dag.add_stage("sg_lighting_fit", configure::<SgLightingFit>(lighting), &[("environment", env)], None)?;
    entries.push(PlanEntry {
        stage: "sg_lighting_fit",
        decision: if frame_count > 1 { Decision::Reuse } else { Decision::Run },
        reason: if rotates {
            format!(
                "rotating environment (keyframed rotate_y_deg): the map is fitted once in map space with L = {} lobes, and each frame turns the lobes instead of refitting",
                quality.sg_lobes
            )
        } else {
            format!(
                "static environment: fitted once with L = {} lobes{}",
                quality.sg_lobes,
                if scene.asset.environment.rotate_y_deg != 0.0 {
                    "; rotate_y_deg turns the lobes, not the map"
                } else {
                    ""
                }
            )
        },
        nodes: vec!["sg_lighting_fit".into()],
    });
    let all_diffuse = scene.asset.objects.iter().all(|o| scene.asset.materials[o.material as usize].is_diffuse_only());
    let mut brdf_node = None;
    let skip_brdf = all_diffuse && !opts.no_shortcuts;
    entries.push(if skip_brdf {
        PlanEntry {
            stage: "svbrdf_sg_fit",
            decision: Decision::Skip,
            reason: "every material is diffuse (ρs = 0): diffuse-only shading".into(),
            nodes: vec![],
        }
    } else {
        let brdf = BrdfFitParams::from_quality(&quality);
        let reason = format!(
            "glossy materials: M = {} lobes tabulated over {} α × {} θo, looked up per point",
            brdf.lobes, brdf.n_alpha, brdf.n_theta
        );
        brdf_node = Some(dag.add_stage("svbrdf_sg_fit", configure::<SvbrdfSgFit>(brdf), &[], None)?);
        PlanEntry { stage: "svbrdf_sg_fit", decision: Decision::Run, reason, nodes: vec!["svbrdf_sg_fit".into()] }
    });
    // Per posed scene: its interpolation node (when there are shadows).
    let mut visibility_of: Vec<((NodeId, NodeId), NodeId)> = Vec::new();
    let convex = single_convex_object(scene) && !opts.no_shortcuts;
    if scene.render.shadows && !convex {
        let mut names: [Vec<String>; 4] = Default::default();
        let mut posed_done: Vec<NodeId> = Vec::new();
        let mut previous_frame: Option<(NodeId, NodeId, NodeId)> = None;
        // The visibility of each posed scene (samples and SSDF), made once.
        let mut field_of: Vec<(NodeId, NodeId, NodeId)> = Vec::new();
        for fnode in &frame_nodes {
            if let Some(&(_, samples, ssdf)) = field_of.iter().find(|(p, _, _)| *p == fnode.posed) {
                if !visibility_of.iter().any(|((p, c), _)| *p == fnode.posed && *c == fnode.camera) {
                    // Same geometry, another camera: only the interpolation is new.
                    let n = format!("interpolation.f{:04}", fnode.frame);
                    let ip = InterpolationParams::from_quality(&quality);
                    let mut inputs =
                        vec![("scene", fnode.posed), ("camera", fnode.camera), ("samples", samples), ("ssdf", ssdf)];
                    if ip.reads_lighting() {
                        inputs.push(("lighting", lighting_node));
                    }
                    let interp = dag.add_stage(&n, configure::<Interpolation>(ip), &inputs, Some(fnode.frame))?;
                    visibility_of.push(((fnode.posed, fnode.camera), interp));
                    names[3].push(n);
                }
                continue;
            }
            posed_done.push(fnode.posed);
            let suffix = if animated { format!(".f{:04}", fnode.frame) } else { String::new() };
            let frame = animated.then_some(fnode.frame);
            let vis = VisibilityParams::from_quality(&quality);
            let sampling = |level: u8| SamplingParams::from_quality(&quality, level);
            let n = format!("spatial_sampling.l1{suffix}");
            let mut samples =
                dag.add_stage(&n, configure::<SpatialSampling>(sampling(1)), &[("scene", fnode.posed)], frame)?;
            names[0].push(n);
            let n = format!("visibility_maps.l1{suffix}");
            // Animated frames after the first reuse the previous frame's maps, at
            // every level, wherever no moving object can be seen: a sample at the
            // same place on a static object keeps those texels (explicit inputs,
            // not a hidden cache; samples are matched by object, position, normal).
            let with_previous = |mut wiring: Vec<(&'static str, NodeId)>| {
                if let Some((pm, ps, pp)) = previous_frame {
                    wiring.extend([
                        ("previous_frame", pm),
                        ("previous_frame_samples", ps),
                        ("previous_frame_scene", pp),
                    ]);
                }
                wiring
            };
            let mut maps = dag.add_stage(
                &n,
                configure::<VisibilityMapsStage>(vis.clone()),
                &with_previous(vec![("scene", fnode.posed), ("samples", samples)]),
                frame,
            )?;
            names[1].push(n);
            for level in 2..=quality.max_level.min(8) as u8 {
                let n = format!("spatial_sampling.l{level}{suffix}");
                samples = dag.add_stage(
                    &n,
                    configure::<SpatialSampling>(sampling(level)),
                    &[("scene", fnode.posed), ("samples", samples), ("maps", maps)],
                    frame,
                )?;
                names[0].push(n);
                let n = format!("visibility_maps.l{level}{suffix}");
                maps = dag.add_stage(
                    &n,
                    configure::<VisibilityMapsStage>(vis.clone()),
                    &with_previous(vec![("scene", fnode.posed), ("samples", samples), ("previous", maps)]),
                    frame,
                )?;
                names[1].push(n);
            }
            if animated {
                previous_frame = Some((maps, samples, fnode.posed));
            }
            let n = format!("distance_transform{suffix}");
            let ssdf = dag.add_stage(
                &n,
                configure::<DistanceTransform>(DistanceTransformParams::default()),
                &[("maps", maps)],
                frame,
            )?;
            names[2].push(n);
            field_of.push((fnode.posed, samples, ssdf));
            let n = if moving_camera && !animated {
                format!("interpolation.f{:04}", fnode.frame)
            } else {
                format!("interpolation{suffix}")
            };
            let ip = InterpolationParams::from_quality(&quality);
            let mut inputs =
                vec![("scene", fnode.posed), ("camera", fnode.camera), ("samples", samples), ("ssdf", ssdf)];
            if ip.reads_lighting() {
                inputs.push(("lighting", lighting_node));
            }
            let interp = dag.add_stage(
                &n,
                configure::<Interpolation>(ip),
                &inputs,
                frame.or(moving_camera.then_some(fnode.frame)),
            )?;
            visibility_of.push(((fnode.posed, fnode.camera), interp));
            names[3].push(n);
        }
        let per = if animated { "for each frame's posed scene (run-time visibility)" } else { "once: static geometry" };
        entries.push(PlanEntry {
            stage: "spatial_sampling",
            decision: Decision::Run,
            reason: format!(
                "level 1 at {} × each object's bounds diagonal (at most the scene's), refined to level {} where neighbours' maps differ by > {} or their normals by β to 60°, {per}",
                quality.base_spacing, quality.max_level, quality.refine_threshold
            ),
            nodes: std::mem::take(&mut names[0]),
        });
        entries.push(PlanEntry {
            stage: "visibility_maps",
            decision: Decision::Run,
            reason: format!(
                "{}×{} maps over θ ≤ 90° + {}°; each level traces its new samples only, {per}{}",
                quality.map_phi,
                quality.map_theta,
                quality.normal_tolerance_deg,
                if animated {
                    "; every level re-traces only rays that can meet a moving object's swept bounds"
                } else {
                    ""
                }
            ),
            nodes: std::mem::take(&mut names[1]),
        });
        entries.push(PlanEntry {
            stage: "distance_transform",
            decision: Decision::Run,
            reason: format!("exact Eq. 4 of all samples' maps, |D| ≤ π/8, {per}"),
            nodes: std::mem::take(&mut names[2]),
        });
        entries.push(PlanEntry {
            stage: "interpolation",
            decision: Decision::Run,
            reason: if moving_camera {
                format!("{}; per frame: the camera moves", interpolation_reason(&quality))
            } else {
                interpolation_reason(&quality)
            },
            nodes: std::mem::take(&mut names[3]),
        });
    } else {
        let reason = if scene.render.shadows {
            "one convex object: nothing can shadow it, V = 1 (--no-shortcuts traces it anyway)"
        } else {
            "[render] shadows = false: V = 1"
        };
        for stage in ["spatial_sampling", "visibility_maps", "distance_transform", "interpolation"] {
            entries.push(PlanEntry { stage, decision: Decision::Skip, reason: reason.into(), nodes: vec![] });
        }
    }
    let shading = ShadingParams::from_quality(&quality);
    let mut shading_names = Vec::new();
    let mut image_of: Vec<((NodeId, NodeId), NodeId)> = Vec::new();
    for fnode in &mut frame_nodes {
        if let Some(&(_, img)) = image_of.iter().find(|(k, _)| *k == (fnode.lit, fnode.camera)) {
            fnode.image = img;
            continue;
        }
        let suffix = if per_frame { format!(".f{:04}", fnode.frame) } else { String::new() };
        let n = format!("shading{suffix}");
        let mut wiring =
            vec![("scene", fnode.lit), ("camera", fnode.camera), ("environment", env), ("lighting", lighting_node)];
        if let Some(b) = brdf_node {
            wiring.push(("brdf", b));
        }
        if let Some(&(_, v)) = visibility_of.iter().find(|(k, _)| *k == (fnode.posed, fnode.camera)) {
            wiring.push(("visibility", v));
        }
        fnode.image =
            dag.add_stage(&n, configure::<Shading>(shading.clone()), &wiring, per_frame.then_some(fnode.frame))?;
        image_of.push(((fnode.lit, fnode.camera), fnode.image));
        shading_names.push(n);
    }
    entries.push(PlanEntry {
        stage: "shading",
        decision: if !per_frame && frame_count > 1 { Decision::Reuse } else { Decision::Run },
        reason: format!(
            "{} lobe pairs per point{}, wide lobes (λ ≤ {}) by {}² Gauss–Legendre nodes per occluded base cell (one fewer per axis per split), sharp terms under {} / N of the point's unshadowed radiance unlooked-up{}",
            if all_diffuse {
                "diffuse only: L".to_string()
            } else {
                format!("L × (M + the horizon lobe) = {}", quality.sg_lobes * (quality.brdf_lobes + 1))
            },
            if visibility_of.is_empty() { ", unshadowed" } else { "" },
            shading.lambda_split,
            shading.quadrature,
            shading.lookup_tolerance,
            if !per_frame && frame_count > 1 {
                format!("; static scene and camera: one image for all {frame_count} frames")
            } else {
                String::new()
            }
        ),
        nodes: shading_names,
    });
    Ok(Plan { dag, entries, frames: frame_nodes, quality })
}

impl Plan {
    /// The plan as text, one stage per line, then the DAG's nodes and edges.
    pub fn describe(&self) -> String {
        let q = &self.quality;
        let mut s = format!(
            "quality preset: {} (L = {}, M = {}, maps {}×{}, aa = {})\nstages:\n",
            q.preset, q.sg_lobes, q.brdf_lobes, q.map_phi, q.map_theta, q.aa
        );
        for e in &self.entries {
            s += &format!("  {:<20} {:<8} {}\n", e.stage, e.decision.to_string(), e.reason);
        }
        s += "nodes:\n";
        for n in self.dag.nodes() {
            let inputs: Vec<String> =
                n.inputs.iter().map(|(slot, id)| format!("{slot} <- {}", self.dag.nodes()[*id].name)).collect();
            s += &format!("  {:<24} {:<18} {}\n", n.name, n.stage_name(), inputs.join(", "));
        }
        s
    }
}
