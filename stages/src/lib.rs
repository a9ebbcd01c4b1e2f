//! avis-stages: the stages of the pipeline, one folder each (`mod.rs` is
//! the contract and params, `cpu.rs` / `gpu.rs` / `*.wgsl` the twins), the
//! planner that derives a DAG from a scene, and the registry that lets
//! replay rebuild any node.

pub mod atan;
pub mod base_grid;
pub mod brdf;
pub mod distance_transform;
pub mod frame;
pub mod interpolation;
pub mod plan;
pub mod pose_scene;
pub mod primary;
pub mod quality;
pub mod random;
pub mod reference;
pub mod render;
pub mod sg;
pub mod sg_lighting_fit;
pub mod shading;
pub mod spatial_sampling;
pub mod svbrdf_sg_fit;
pub mod trace;
pub mod trig;
pub mod visibility_maps;
pub mod wgsl;

use avis_pipeline::StageRegistry;

/// Every stage, by name (for replay).
pub fn registry() -> StageRegistry {
    let mut r = StageRegistry::default();
    r.register::<pose_scene::PoseScene>();
    r.register::<sg_lighting_fit::SgLightingFit>();
    r.register::<svbrdf_sg_fit::SvbrdfSgFit>();
    r.register::<distance_transform::DistanceTransform>();
    r.register::<visibility_maps::VisibilityMapsStage>();
    r.register::<spatial_sampling::SpatialSampling>();
    r.register::<interpolation::Interpolation>();
    r.register::<reference::Reference>();
    r.register::<shading::Shading>();
    r
}
