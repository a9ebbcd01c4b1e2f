//! The visibility chain of each posed scene: level-1 sampling, its maps,
//! the refinement levels (each tracing its new samples only, and an
//! animated frame reusing the previous frame's maps wherever nothing that
//! moved can be seen), the distance transform, and one interpolation per
//! (posed scene, camera). None at all where nothing can cast a shadow.

use super::{Context, Decision, FrameNodes, PlanEntry};
use crate::distance_transform::{DistanceTransform, DistanceTransformParams};
use crate::interpolation::{Interpolation, InterpolationParams};
use crate::quality::Quality;
use crate::spatial_sampling::{SamplingParams, SpatialSampling};
use crate::visibility_maps::{VisibilityMapsStage, VisibilityParams};
use avis_pipeline::dag::{Dag, DagError, NodeId};
use avis_pipeline::stage::configure;

/// The chain's nodes and lines.
pub struct Visibility {
    /// Per (posed scene, camera): its interpolation node. Empty without shadows.
    pub visibility_of: Vec<((NodeId, NodeId), NodeId)>,
    /// The lines of the four stages.
    pub entries: Vec<PlanEntry>,
}

/// The node names of each stage of the chain, in `avis plan`'s order.
#[derive(Default)]
struct Names {
    sampling: Vec<String>,
    maps: Vec<String>,
    transform: Vec<String>,
    interpolation: Vec<String>,
}

/// The chain's last nodes for one posed scene.
#[derive(Clone, Copy)]
struct Field {
    posed: NodeId,
    samples: NodeId,
    maps: NodeId,
    ssdf: NodeId,
}

/// Adds the chain for every frame's posed scene.
pub fn build(
    dag: &mut Dag,
    cx: &Context<'_>,
    frame_nodes: &[FrameNodes],
    lighting_node: NodeId,
) -> Result<Visibility, DagError> {
    let convex = super::single_convex_object(cx.scene) && !cx.no_shortcuts;
    if !cx.scene.render.shadows || convex {
        let reason = if cx.scene.render.shadows {
            "one convex object: nothing can shadow it, V = 1 (--no-shortcuts traces it anyway)"
        } else {
            "[render] shadows = false: V = 1"
        };
        let entries = ["spatial_sampling", "visibility_maps", "distance_transform", "interpolation"]
            .map(|stage| PlanEntry { stage, decision: Decision::Skip, reason: reason.into(), nodes: vec![] })
            .into();
        return Ok(Visibility { visibility_of: Vec::new(), entries });
    }
    let mut names = Names::default();
    // Per (posed scene, camera): its interpolation node.
    let mut visibility_of: Vec<((NodeId, NodeId), NodeId)> = Vec::new();
    // The visibility of each posed scene (samples and SSDF), made once; an
    // animated frame's chain reads the one before it.
    let mut fields: Vec<Field> = Vec::new();
    for fnode in frame_nodes {
        let (field, name, frame) = match fields.iter().find(|f| f.posed == fnode.posed) {
            // Same geometry, another camera: only the interpolation is new.
            Some(f) if !visibility_of.iter().any(|((p, c), _)| *p == fnode.posed && *c == fnode.camera) => {
                (*f, format!("interpolation.f{:04}", fnode.frame), Some(fnode.frame))
            }
            Some(_) => continue,
            None => {
                let previous = if cx.animated { fields.last().copied() } else { None };
                let field = chain(dag, cx, fnode, previous, &mut names)?;
                fields.push(field);
                let suffix = if cx.animated { format!(".f{:04}", fnode.frame) } else { String::new() };
                let name = if cx.moving_camera && !cx.animated {
                    format!("interpolation.f{:04}", fnode.frame)
                } else {
                    format!("interpolation{suffix}")
                };
                (field, name, cx.animated.then_some(fnode.frame).or(cx.moving_camera.then_some(fnode.frame)))
            }
        };
        let ip = InterpolationParams::from_quality(cx.quality);
        let mut inputs =
            vec![("scene", fnode.posed), ("camera", fnode.camera), ("samples", field.samples), ("ssdf", field.ssdf)];
        if ip.reads_lighting() {
            inputs.push(("lighting", lighting_node));
        }
        let interp = dag.add_stage(&name, configure::<Interpolation>(ip), &inputs, frame)?;
        visibility_of.push(((fnode.posed, fnode.camera), interp));
        names.interpolation.push(name);
    }
    Ok(Visibility { visibility_of, entries: entries(cx, names) })
}

/// Sampling level 1, its maps, each refinement level and its maps (the new
/// samples only), then the distance transform of all, for `fnode`'s posed
/// scene. An animated frame's maps also read `previous`'s, at every level,
/// wherever no moving object can be seen: a sample at the same place on a
/// static object keeps those texels (explicit inputs, not a hidden cache;
/// samples are matched by object, position, normal).
fn chain(
    dag: &mut Dag,
    cx: &Context<'_>,
    fnode: &FrameNodes,
    previous: Option<Field>,
    names: &mut Names,
) -> Result<Field, DagError> {
    let suffix = if cx.animated { format!(".f{:04}", fnode.frame) } else { String::new() };
    let frame = cx.animated.then_some(fnode.frame);
    let vis = VisibilityParams::from_quality(cx.quality);
    let sampling = |level: u8| SamplingParams::from_quality(cx.quality, level);
    let with_previous = |mut wiring: Vec<(&'static str, NodeId)>| {
        if let Some(p) = previous {
            wiring.extend([
                ("previous_frame", p.maps),
                ("previous_frame_samples", p.samples),
                ("previous_frame_scene", p.posed),
            ]);
        }
        wiring
    };
    let n = format!("spatial_sampling.l1{suffix}");
    let mut samples = dag.add_stage(&n, configure::<SpatialSampling>(sampling(1)), &[("scene", fnode.posed)], frame)?;
    names.sampling.push(n);
    let n = format!("visibility_maps.l1{suffix}");
    let mut maps = dag.add_stage(
        &n,
        configure::<VisibilityMapsStage>(vis.clone()),
        &with_previous(vec![("scene", fnode.posed), ("samples", samples)]),
        frame,
    )?;
    names.maps.push(n);
    for level in 2..=cx.quality.max_level.min(8) as u8 {
        let n = format!("spatial_sampling.l{level}{suffix}");
        samples = dag.add_stage(
            &n,
            configure::<SpatialSampling>(sampling(level)),
            &[("scene", fnode.posed), ("samples", samples), ("maps", maps)],
            frame,
        )?;
        names.sampling.push(n);
        let n = format!("visibility_maps.l{level}{suffix}");
        maps = dag.add_stage(
            &n,
            configure::<VisibilityMapsStage>(vis.clone()),
            &with_previous(vec![("scene", fnode.posed), ("samples", samples), ("previous", maps)]),
            frame,
        )?;
        names.maps.push(n);
    }
    let n = format!("distance_transform{suffix}");
    let ssdf = dag.add_stage(
        &n,
        configure::<DistanceTransform>(DistanceTransformParams::from_quality(cx.quality)),
        &[("maps", maps)],
        frame,
    )?;
    names.transform.push(n);
    Ok(Field { posed: fnode.posed, samples, maps, ssdf })
}

/// The four stages' lines of `avis plan`.
fn entries(cx: &Context<'_>, names: Names) -> Vec<PlanEntry> {
    let q = cx.quality;
    let per = if cx.animated { "for each frame's posed scene (run-time visibility)" } else { "once: static geometry" };
    vec![
        PlanEntry {
            stage: "spatial_sampling",
            decision: Decision::Run,
            reason: format!(
                "level 1 at {} × each object's bounds diagonal (at most the scene's), refined to level {} where neighbours' maps differ by > {} or their normals by β to 60°, {per}",
                q.base_spacing, q.max_level, q.refine_threshold
            ),
            nodes: names.sampling,
        },
        PlanEntry {
            stage: "visibility_maps",
            decision: Decision::Run,
            reason: format!(
                "{}×{} maps over θ ≤ 90° + {}°; each level traces its new samples only, {per}{}",
                q.map_phi,
                q.map_theta,
                q.normal_tolerance_deg,
                if cx.animated {
                    "; every level re-traces only rays that can meet a moving object's swept bounds"
                } else {
                    ""
                }
            ),
            nodes: names.maps,
        },
        PlanEntry {
            stage: "distance_transform",
            decision: Decision::Run,
            reason: format!("exact Eq. 4 of all samples' maps, |D| ≤ π/8, {per}"),
            nodes: names.transform,
        },
        PlanEntry {
            stage: "interpolation",
            decision: Decision::Run,
            reason: if cx.moving_camera {
                format!("{}; per frame: the camera moves", interpolation_reason(q))
            } else {
                interpolation_reason(q)
            },
            nodes: names.interpolation,
        },
    ]
}

/// Why the interpolation runs as it does: its shading rate, its cells, and
/// whether its rules read the SG lighting.
fn interpolation_reason(q: &Quality) -> String {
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
