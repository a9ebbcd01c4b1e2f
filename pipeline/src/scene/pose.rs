//! Object transforms, keyframe animation and posing a scene at time t.
//!
//! x_world = T · R · S · x_mesh with R = Rz · Ry · Rx (X applied first);
//! normals by the inverse transpose. Keyframes interpolate translate and
//! scale linearly and rotation by slerp of the keys' quaternions, clamped
//! outside the first and last key; each channel uses only the keys that set
//! it, and falls back to the object's static value when none does.

use crate::artifact::{Aabb, Keyframe, ObjectDesc, PosedObject, PosedScene, RigPose, SceneAsset, Trs};
use glam::{EulerRot, Mat3, Mat4, Quat, Vec3};

/// The rotation R = Rz · Ry · Rx of angles in degrees.
pub fn rotation(rotate_deg: Vec3) -> Quat {
    let r = rotate_deg * (std::f32::consts::PI / 180.0);
    Quat::from_euler(EulerRot::ZYX, r.z, r.y, r.x)
}

/// The matrix T · R · S.
pub fn trs_matrix(translate: Vec3, rotation: Quat, scale: Vec3) -> Mat4 {
    Mat4::from_scale_rotation_translation(scale, rotation, translate)
}

/// One channel of keys that each may or may not set it: `get` reads a
/// key's time and value; `lerp` blends two values. Clamped outside the
/// first and last key that set it; `None` when no key does.
pub(crate) fn channel<K, T: Copy>(
    keys: &[K],
    t: f32,
    get: impl Fn(&K) -> Option<(f32, T)>,
    lerp: impl Fn(T, T, f32) -> T,
) -> Option<T> {
    let set: Vec<(f32, T)> = keys.iter().filter_map(get).collect();
    let (first, last) = (set.first()?, set.last()?);
    if t <= first.0 {
        return Some(first.1);
    }
    if t >= last.0 {
        return Some(last.1);
    }
    let i = set.windows(2).position(|w| t >= w[0].0 && t <= w[1].0)?;
    let (a, b) = (set[i], set[i + 1]);
    let span = b.0 - a.0;
    let s = if span > 0.0 { (t - a.0) / span } else { 0.0 };
    Some(lerp(a.1, b.1, s))
}

/// An object's transform at time `t` as (translate, rotation, scale).
pub fn transform_at(transform: &Trs, keys: &[Keyframe], t: f32) -> (Vec3, Quat, Vec3) {
    let translate = channel(keys, t, |k: &Keyframe| k.translate.map(|v| (k.t, v)), |a, b, s| a.lerp(b, s))
        .unwrap_or(transform.translate);
    let rot = channel(keys, t, |k: &Keyframe| k.rotate_deg.map(|v| (k.t, rotation(v))), |a, b, s| a.slerp(b, s))
        .unwrap_or_else(|| rotation(transform.rotate_deg));
    let scale =
        channel(keys, t, |k: &Keyframe| k.scale.map(|v| (k.t, v)), |a, b, s| a.lerp(b, s)).unwrap_or(transform.scale);
    (translate, rot, scale)
}

/// The object-to-world matrix of `object` at time `t`.
pub fn object_matrix(object: &ObjectDesc, t: f32) -> Mat4 {
    let (tr, r, s) = transform_at(&object.transform, &object.keyframes, t);
    trs_matrix(tr, r, s)
}

/// Whether object `o` moves or deforms over time (keyframes, or a glTF clip).
pub fn is_animated(asset: &SceneAsset, o: &ObjectDesc) -> bool {
    !o.keyframes.is_empty() || asset.meshes[o.mesh as usize].deform.is_some()
}

/// The scene posed at time `t` (seconds): a deforming mesh is posed by
/// its rig first (skin, morph targets), then every object by its own
/// translate / rotate / scale (and keyframes).
pub fn pose(asset: &SceneAsset, t: f32) -> PosedScene {
    let mut bounds = Aabb::EMPTY;
    let rig_poses: Vec<Option<RigPose>> = (0..asset.rigs.len())
        .map(|r| {
            let used = asset.meshes.iter().any(|m| m.deform.as_ref().is_some_and(|d| d.rig as usize == r));
            used.then(|| asset.rigs[r].pose(t))
        })
        .collect();
    let objects = asset
        .objects
        .iter()
        .map(|o| {
            let mesh = &asset.meshes[o.mesh as usize];
            let m = object_matrix(o, t);
            let n = Mat3::from_mat4(m).inverse().transpose();
            let deformed = mesh.deform.as_ref().and_then(|d| {
                let rp = rig_poses[d.rig as usize].as_ref()?;
                Some(d.apply(&asset.rigs[d.rig as usize], rp, &mesh.positions, &mesh.normals, &mesh.indices))
            });
            let (src_p, src_n) = match &deformed {
                Some((p, n)) => (p.as_slice(), n.as_slice()),
                None => (mesh.positions.as_slice(), mesh.normals.as_slice()),
            };
            let positions: Vec<Vec3> = src_p.iter().map(|&p| m.transform_point3(p)).collect();
            let normals = src_n.iter().map(|&v| (n * v).normalize_or(Vec3::Y)).collect();
            let ob = positions.iter().fold(Aabb::EMPTY, |b, &p| b.grow(p));
            bounds = bounds.union(ob);
            PosedObject {
                name: o.name.clone(),
                material: o.material,
                positions,
                normals,
                uvs: mesh.uvs.clone(),
                indices: mesh.indices.clone(),
                object_to_world: m,
                animated: is_animated(asset, o),
                two_sided: o.two_sided,
                bounds: ob,
            }
        })
        .collect();
    PosedScene {
        objects,
        materials: asset.materials.clone(),
        textures: asset.textures.clone(),
        environment: asset.environment,
        bounds,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_order_is_x_then_y_then_z() {
        // Rx(90°) maps +Y to +Z; then Ry(90°) maps +Z to +X (+Z turns toward +X).
        let q = rotation(Vec3::new(90.0, 90.0, 0.0));
        assert!((q * Vec3::Y - Vec3::X).length() < 1e-6, "{}", q * Vec3::Y);
        let ry = rotation(Vec3::new(0.0, 90.0, 0.0));
        assert!((ry * Vec3::Z - Vec3::X).length() < 1e-6);
    }

    #[test]
    fn normals_use_the_inverse_transpose() {
        let m = trs_matrix(Vec3::ZERO, Quat::IDENTITY, Vec3::new(4.0, 1.0, 1.0));
        let n = (Mat3::from_mat4(m).inverse().transpose() * Vec3::new(1.0, 1.0, 0.0)).normalize();
        // The plane x + y = 0 scaled by 4 in x has normal ∝ (1/4, 1, 0).
        assert!((n - Vec3::new(0.25, 1.0, 0.0).normalize()).length() < 1e-6);
    }
}
