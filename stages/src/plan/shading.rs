//! The images: one shading node per (lit pose, camera), so a static scene
//! under a static camera shades once for all its frames.

use super::fits::Fits;
use super::{Context, Decision, FrameNodes, PlanEntry};
use crate::shading::{Shading, ShadingParams};
use avis_pipeline::dag::{Dag, DagError, NodeId};
use avis_pipeline::stage::configure;

/// Adds the shading nodes, sets each frame's `image`, and returns the
/// `shading` line.
pub fn build(
    dag: &mut Dag,
    cx: &Context<'_>,
    frame_nodes: &mut [FrameNodes],
    env: NodeId,
    fits: &Fits,
    visibility_of: &[((NodeId, NodeId), NodeId)],
) -> Result<PlanEntry, DagError> {
    let shading = ShadingParams::from_quality(cx.quality);
    let mut shading_names = Vec::new();
    let mut image_of: Vec<((NodeId, NodeId), NodeId)> = Vec::new();
    for fnode in frame_nodes.iter_mut() {
        if let Some(&(_, img)) = image_of.iter().find(|(k, _)| *k == (fnode.lit, fnode.camera)) {
            fnode.image = img;
            continue;
        }
        let suffix = if cx.per_frame() { format!(".f{:04}", fnode.frame) } else { String::new() };
        let n = format!("shading{suffix}");
        let mut wiring =
            vec![("scene", fnode.lit), ("camera", fnode.camera), ("environment", env), ("lighting", fits.lighting)];
        if let Some(b) = fits.brdf {
            wiring.push(("brdf", b));
        }
        if let Some(&(_, v)) = visibility_of.iter().find(|(k, _)| *k == (fnode.posed, fnode.camera)) {
            wiring.push(("visibility", v));
        }
        fnode.image =
            dag.add_stage(&n, configure::<Shading>(shading.clone()), &wiring, cx.per_frame().then_some(fnode.frame))?;
        image_of.push(((fnode.lit, fnode.camera), fnode.image));
        shading_names.push(n);
    }
    Ok(PlanEntry {
        stage: "shading",
        decision: if !cx.per_frame() && cx.frame_count() > 1 { Decision::Reuse } else { Decision::Run },
        reason: format!(
            "{} lobe pairs per point{}, wide lobes (λ ≤ {}) by {}² Gauss–Legendre nodes per occluded base cell (one fewer per axis per split), sharp terms under {} / N of the point's unshadowed radiance unlooked-up{}",
            if fits.all_diffuse {
                "diffuse only: L".to_string()
            } else {
                format!("L × (M + the horizon lobe) = {}", cx.quality.sg_lobes * (cx.quality.brdf_lobes + 1))
            },
            if visibility_of.is_empty() { ", unshadowed" } else { "" },
            shading.lambda_split,
            shading.quadrature,
            shading.lookup_tolerance,
            if !cx.per_frame() && cx.frame_count() > 1 {
                format!("; static scene and camera: one image for all {} frames", cx.frame_count())
            } else {
                String::new()
            }
        ),
        nodes: shading_names,
    })
}
