//! Running the pipeline and the reference for one frame, as `avis render`
//! and `avis reference` do, from a library (so the bench and the tests run
//! exactly what the CLI runs).

mod mask;

pub use mask::geometry_mask;

use crate::plan::{Plan, PlanError, PlanOptions, plan};
use crate::reference::{BrdfMode, LightingMode, Reference, ReferenceParams, VisibilityMode};
use avis_pipeline::artifact::Image;
use avis_pipeline::dag::{Dag, DagError, NodeId};
use avis_pipeline::executor::{Event, ExecError, RunOutput};
use avis_pipeline::scene::Scene;
use avis_pipeline::stage::configure;
use avis_pipeline::{AnyArtifact, Executor};

/// Why a study run failed.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The planner refused the scene or options.
    #[error(transparent)]
    Plan(#[from] PlanError),
    /// Wiring.
    #[error(transparent)]
    Dag(#[from] DagError),
    /// A node failed.
    #[error(transparent)]
    Exec(#[from] ExecError),
    /// A switch needs a stage this scene does not have.
    #[error("{0}")]
    Switch(String),
}

/// The reference's three switches (false: exact).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Switches {
    /// Lighting from the SG lobes.
    pub lighting: bool,
    /// BRDF from the SVBRDF table.
    pub brdf: bool,
    /// Visibility: shadow rays, the interpolated SSDF's sign, or none.
    pub visibility: VisibilityMode,
    /// Primary rays through the preset's aa × aa stratum centres instead of
    /// jittered over the pixel: with every other switch exact, the floor of
    /// shading at aa × aa (issue 31's; the pipeline, which traces edges and
    /// bright pixels at more, can read below it).
    pub pipeline_primary: bool,
}

/// Which reference to render.
#[derive(Clone, Debug)]
pub struct ReferenceRequest<'a> {
    /// Frame.
    pub frame: u32,
    /// Preset of the switched approximations (None: the scene's).
    pub quality: Option<&'a str>,
    /// Paths per pixel.
    pub spp: u32,
    /// Seed.
    pub seed: u64,
    /// Switches.
    pub switches: Switches,
}

/// One rendered frame and how it was made.
pub struct Rendered {
    /// The image.
    pub image: Image,
    /// The plan that made it.
    pub plan: Plan,
    /// Reports and outputs of every node.
    pub run: RunOutput,
}

/// The options that plan frame `frame` alone under preset `quality` (None: the scene's).
pub fn frame_options(frame: u32, quality: Option<&str>) -> PlanOptions {
    PlanOptions { frames: Some(frame..frame + 1), quality: quality.map(str::to_string), no_shortcuts: false }
}

/// Renders the first frame `opts` plans.
pub fn render_frame(
    scene: &Scene,
    opts: &PlanOptions,
    exec: &mut Executor,
    observer: &mut dyn FnMut(Event<'_>),
) -> Result<Rendered, RenderError> {
    let plan = plan(scene, opts)?;
    let run = exec.run(&plan.dag, observer)?;
    let AnyArtifact::Image(img) = run.outputs[plan.frames[0].image].as_ref() else {
        unreachable!("the shading node's output is an image")
    };
    Ok(Rendered { image: img.clone(), plan, run })
}

/// The planner's DAG for `frame`, cut down to what the switched
/// approximations need, plus the reference node (returned).
pub fn reference_dag(scene: &Scene, req: &ReferenceRequest<'_>) -> Result<(Dag, NodeId), RenderError> {
    let (frame, quality, sw) = (req.frame, req.quality, req.switches);
    let plan = plan(scene, &frame_options(frame, quality))?;
    let nodes = plan.dag.nodes();
    let last_of = |stage: &str| nodes.iter().rposition(|n| n.stage_name() == stage);
    let fnode = &plan.frames[0];
    let env = plan.dag.find("environment").expect("the planner adds the environment");
    let mut needed = vec![fnode.lit, fnode.camera, env];
    let mut inputs: Vec<(&str, usize)> = vec![("scene", 0), ("camera", 1), ("environment", 2)];
    if sw.lighting {
        needed.push(last_of("sg_lighting_fit").expect("the planner fits the lighting"));
        inputs.push(("lighting", needed.len() - 1));
    }
    if sw.brdf {
        let id = last_of("svbrdf_sg_fit").ok_or_else(|| {
            RenderError::Switch("--brdf sg: every material is diffuse, there is no BRDF fit to use".into())
        })?;
        needed.push(id);
        inputs.push(("brdf", needed.len() - 1));
    }
    if sw.visibility == VisibilityMode::Ssdf {
        let (Some(s), Some(d)) = (last_of("spatial_sampling"), last_of("distance_transform")) else {
            return Err(RenderError::Switch(
                "--visibility ssdf: the scene has no visibility stages ([render] shadows = false, or one convex object)"
                    .into(),
            ));
        };
        needed.push(s);
        inputs.push(("samples", needed.len() - 1));
        needed.push(d);
        inputs.push(("ssdf", needed.len() - 1));
    }
    let (mut dag, ids) = plan.dag.subgraph(&needed);
    let wired: Vec<(&str, usize)> = inputs.iter().map(|(slot, k)| (*slot, ids[*k])).collect();
    let params = ReferenceParams {
        spp: req.spp,
        seed: req.seed,
        lighting: if sw.lighting { LightingMode::Sg } else { LightingMode::Exact },
        brdf: if sw.brdf { BrdfMode::Sg } else { BrdfMode::Exact },
        visibility: sw.visibility,
        normal_tolerance_deg: plan.quality.normal_tolerance_deg,
        primary_aa: sw.pipeline_primary.then_some(plan.quality.aa),
    };
    let id = dag.add_stage("reference", configure::<Reference>(params), &wired, Some(frame))?;
    Ok((dag, id))
}

/// Renders the (switched) reference of `frame`.
pub fn reference_frame(
    scene: &Scene,
    req: &ReferenceRequest<'_>,
    exec: &mut Executor,
    observer: &mut dyn FnMut(Event<'_>),
) -> Result<(Image, RunOutput), RenderError> {
    let (dag, id) = reference_dag(scene, req)?;
    let run = exec.run(&dag, observer)?;
    let AnyArtifact::Image(img) = run.outputs[id].as_ref() else { unreachable!("the reference's output is an image") };
    Ok((img.clone(), run))
}
