//! The planner (ARCHITECTURE §6): derive the DAG from the scene, simulating only
//! what the scene calls for, and say why each stage runs, is reused or is
//! skipped. [`plan`] makes the sources (scene, environment, cameras) and
//! hands the rest to one builder per stage group, each returning its nodes
//! and its lines of `avis plan`: [`pose`] (the posed scenes), [`fits`] (the
//! SG lighting and BRDF fits), [`visibility`] (sampling, maps, distance
//! transform, interpolation) and [`shading`] (the images).
//!
//! It lives here rather than in `avis-pipeline` (where ARCHITECTURE §5 puts it)
//! because it names concrete stages and builds their params; the pipeline
//! crate stays ignorant of which stages exist.

use avis_pipeline::AnyArtifact;
use avis_pipeline::dag::{Dag, DagError, NodeId};
use avis_pipeline::scene::{QUALITY_PRESETS, Scene};
use std::fmt;
use std::ops::Range;

use crate::quality::Quality;

pub mod fits;
pub mod pose;
pub mod shading;
pub mod visibility;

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

/// What every builder reads: the scene, the knobs in force, the frames and
/// how the scene changes across them.
pub struct Context<'s> {
    /// The scene.
    pub scene: &'s Scene,
    /// The knobs in force.
    pub quality: &'s Quality,
    /// The frames planned.
    pub frames: Range<u32>,
    /// Some object moves or deforms.
    pub animated: bool,
    /// The environment map turns (keyframed `rotate_y_deg`).
    pub rotates: bool,
    /// The camera moves.
    pub moving_camera: bool,
    /// `--no-shortcuts`: run what a rule would skip.
    pub no_shortcuts: bool,
}

impl Context<'_> {
    /// Frames planned.
    pub fn frame_count(&self) -> usize {
        self.frames.len()
    }

    /// Whether each frame needs its own image (something changes between frames).
    pub fn per_frame(&self) -> bool {
        self.animated || self.rotates || self.moving_camera
    }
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
    let asset = dag.add_source("scene", AnyArtifact::SceneAsset(scene.asset.clone()), &scene.file)?;
    let env = dag.add_source(
        "environment",
        AnyArtifact::EnvironmentMap(scene.environment.clone()),
        &scene.environment.source,
    )?;
    let cx = Context {
        scene,
        quality: &quality,
        frames: frames.clone(),
        animated: scene.is_animated(),
        // A rotating map changes what each frame is shaded with, not its
        // geometry; a moving camera what each frame sees.
        rotates: scene.environment_rotates(),
        moving_camera: scene.camera_moves(),
        no_shortcuts: opts.no_shortcuts,
    };
    // A moving camera is a source per frame; a static one is shared.
    let mut cameras = Vec::new();
    for f in frames.clone() {
        if cx.moving_camera || cameras.is_empty() {
            let name = if cx.moving_camera { format!("camera.f{f:04}") } else { "camera".into() };
            cameras.push(dag.add_source(&name, AnyArtifact::Camera(scene.camera_at(f)), &scene.file)?);
        }
    }
    let camera_of = |f: u32| if cx.moving_camera { cameras[(f - frames.start) as usize] } else { cameras[0] };

    let mut entries = Vec::new();
    let (mut frame_nodes, pose_entry) = pose::build(&mut dag, &cx, asset, &camera_of)?;
    entries.push(pose_entry);
    let fits = fits::build(&mut dag, &cx, env)?;
    entries.extend(fits.entries.iter().cloned());
    let vis = visibility::build(&mut dag, &cx, &frame_nodes, fits.lighting)?;
    entries.extend(vis.entries);
    entries.push(shading::build(&mut dag, &cx, &mut frame_nodes, env, &fits, &vis.visibility_of)?);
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
