//! The posed scenes: one per frame where objects move or deform, one for
//! all frames otherwise, and a lit pose per frame where only the
//! environment turns.

use super::{Context, Decision, FrameNodes, PlanEntry};
use avis_pipeline::dag::{Dag, DagError, NodeId};
use avis_pipeline::scene::Scene;
use avis_pipeline::stage::configure;

/// The frames' pose nodes (each frame's `image` is filled in by the
/// shading builder) and the `pose_scene` line.
pub fn build(
    dag: &mut Dag,
    cx: &Context<'_>,
    asset: NodeId,
    camera_of: &dyn Fn(u32) -> NodeId,
) -> Result<(Vec<FrameNodes>, PlanEntry), DagError> {
    let mut frame_nodes = Vec::new();
    let mut pose_names = Vec::new();
    let mut static_pose: Option<NodeId> = None;
    let pose_params = |time: f32| crate::pose_scene::PoseParams {
        time,
        rotate_y_deg: cx.rotates.then(|| cx.scene.environment_rotation_at(time)),
    };
    for f in cx.frames.clone() {
        let time = f as f32 / cx.scene.render.fps;
        let posed = match (cx.animated, static_pose) {
            (false, Some(p)) => p,
            _ => {
                let name = if cx.animated { format!("pose_scene.f{f:04}") } else { "pose_scene".into() };
                let params = if cx.animated { pose_params(time) } else { pose_params(0.0) };
                let node = dag.add_stage(
                    &name,
                    configure::<crate::pose_scene::PoseScene>(params),
                    &[("scene", asset)],
                    cx.animated.then_some(f),
                )?;
                pose_names.push(name);
                static_pose = Some(node);
                node
            }
        };
        // Static geometry under a rotating map: the visibility's pose is
        // shared, and each frame gets a pose with its own rotation to shade with.
        let lit = if cx.rotates && !cx.animated {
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
    let frame_count = cx.frame_count();
    let entry = PlanEntry {
        stage: "pose_scene",
        decision: if !(cx.animated || cx.rotates) && frame_count > 1 { Decision::Reuse } else { Decision::Run },
        reason: if cx.animated {
            format!(
                "{}: posed at t = frame / {} fps for each of {frame_count} frame(s){}",
                motion_summary(cx.scene),
                cx.scene.render.fps,
                if cx.rotates { ", with the environment's rotation at t" } else { "" }
            )
        } else if cx.rotates {
            format!(
                "static geometry posed once for visibility; the environment rotates (keyframes), so each of {frame_count} frame(s) also gets a pose with its rotation to shade with"
            )
        } else if frame_count > 1 {
            format!("static geometry: posed once, reused by all {frame_count} frames")
        } else {
            "one frame: posed once".into()
        },
        nodes: pose_names,
    };
    Ok((frame_nodes, entry))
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
