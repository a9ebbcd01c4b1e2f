//! The fits: the SG lighting (once, whatever the frames: a turning map
//! turns the lobes) and the SVBRDF table (skipped where every material is
//! diffuse).

use super::{Context, Decision, PlanEntry};
use crate::sg_lighting_fit::{LightingFitParams, SgLightingFit};
use crate::svbrdf_sg_fit::{BrdfFitParams, SvbrdfSgFit};
use avis_pipeline::dag::{Dag, DagError, NodeId};
use avis_pipeline::stage::configure;

/// The fits' nodes and lines.
pub struct Fits {
    /// The `sg_lighting_fit` node.
    pub lighting: NodeId,
    /// The `svbrdf_sg_fit` node, None when every material is diffuse.
    pub brdf: Option<NodeId>,
    /// Whether every material is diffuse (the shading's reason says so).
    pub all_diffuse: bool,
    /// Their lines of `avis plan`.
    pub entries: Vec<PlanEntry>,
}

/// Adds the fits reading `env`.
pub fn build(dag: &mut Dag, cx: &Context<'_>, env: NodeId) -> Result<Fits, DagError> {
    let mut entries = Vec::new();
    let lighting = LightingFitParams::from_quality(cx.quality);
    let lighting_node =
        dag.add_stage("sg_lighting_fit", configure::<SgLightingFit>(lighting), &[("environment", env)], None)?;
    entries.push(PlanEntry {
        stage: "sg_lighting_fit",
        decision: if cx.frame_count() > 1 { Decision::Reuse } else { Decision::Run },
        reason: if cx.rotates {
            format!(
                "rotating environment (keyframed rotate_y_deg): the map is fitted once in map space with L = {} lobes, and each frame turns the lobes instead of refitting",
                cx.quality.sg_lobes
            )
        } else {
            format!(
                "static environment: fitted once with L = {} lobes{}",
                cx.quality.sg_lobes,
                if cx.scene.asset.environment.rotate_y_deg != 0.0 {
                    "; rotate_y_deg turns the lobes, not the map"
                } else {
                    ""
                }
            )
        },
        nodes: vec!["sg_lighting_fit".into()],
    });
    let all_diffuse =
        cx.scene.asset.objects.iter().all(|o| cx.scene.asset.materials[o.material as usize].is_diffuse_only());
    let mut brdf_node = None;
    let skip_brdf = all_diffuse && !cx.no_shortcuts;
    entries.push(if skip_brdf {
        PlanEntry {
            stage: "svbrdf_sg_fit",
            decision: Decision::Skip,
            reason: "every material is diffuse (ρs = 0): diffuse-only shading".into(),
            nodes: vec![],
        }
    } else {
        let brdf = BrdfFitParams::from_quality(cx.quality);
        let reason = format!(
            "glossy materials: M = {} lobes tabulated over {} α × {} θo, looked up per point",
            brdf.lobes, brdf.n_alpha, brdf.n_theta
        );
        brdf_node = Some(dag.add_stage("svbrdf_sg_fit", configure::<SvbrdfSgFit>(brdf), &[], None)?);
        PlanEntry { stage: "svbrdf_sg_fit", decision: Decision::Run, reason, nodes: vec!["svbrdf_sg_fit".into()] }
    });
    Ok(Fits { lighting: lighting_node, brdf: brdf_node, all_diffuse, entries })
}
