//! Which pixels show geometry: the error over them is the one the
//! pipeline's approximations make (background pixels read the map itself).

use crate::trace::TraceScene;
use avis_pipeline::artifact::{Camera, PosedScene};
use rayon::prelude::*;

/// True for the pixels whose centre ray hits an object.
pub fn geometry_mask(scene: &PosedScene, camera: &Camera) -> Vec<bool> {
    let ts = TraceScene::build(scene);
    (0..camera.width * camera.height)
        .into_par_iter()
        .map(|p| {
            let (x, y) = ((p % camera.width) as f32 + 0.5, (p / camera.width) as f32 + 0.5);
            ts.closest(camera.origin, camera.ray_direction(x, y)).is_some()
        })
        .collect()
}
