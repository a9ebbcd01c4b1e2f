//! Keyframes: the posed transform at t against hand-computed values,
//! including slerp, clamping, and per-channel keys.

use avis_pipeline::artifact::{Keyframe, Trs};
use avis_pipeline::scene::pose::{rotation, transform_at};
use glam::{Quat, Vec3};

/// Same rotation: |q·p| = 1 up to f32 rounding (angle_between's acos is too coarse near 0).
fn same(q: Quat, p: Quat) -> bool {
    q.dot(p).abs() > 1.0 - 1e-6
}

fn key(t: f32, translate: Option<[f32; 3]>, rotate: Option<[f32; 3]>, scale: Option<[f32; 3]>) -> Keyframe {
    Keyframe {
        t,
        translate: translate.map(Vec3::from),
        rotate_deg: rotate.map(Vec3::from),
        scale: scale.map(Vec3::from),
    }
}

#[test]
fn linear_translate_and_scale() {
    let keys =
        [key(0.0, Some([0.0, 0.0, 0.0]), None, Some([1.0; 3])), key(2.0, Some([4.0, 2.0, -2.0]), None, Some([3.0; 3]))];
    let (t, _, s) = transform_at(&Trs::default(), &keys, 0.5);
    assert!((t - Vec3::new(1.0, 0.5, -0.5)).length() < 1e-6);
    assert!((s - Vec3::splat(1.5)).length() < 1e-6);
}

#[test]
fn clamped_outside_the_keys() {
    let keys = [key(1.0, Some([1.0, 0.0, 0.0]), None, None), key(2.0, Some([2.0, 0.0, 0.0]), None, None)];
    assert_eq!(transform_at(&Trs::default(), &keys, -5.0).0, Vec3::X);
    assert_eq!(transform_at(&Trs::default(), &keys, 9.0).0, Vec3::new(2.0, 0.0, 0.0));
}

#[test]
fn rotation_slerps() {
    // 0° → 90° about Y: at a quarter of the way, 22.5° about Y (slerp is uniform in angle).
    let keys = [key(0.0, None, Some([0.0; 3]), None), key(1.0, None, Some([0.0, 90.0, 0.0]), None)];
    let (_, q, _) = transform_at(&Trs::default(), &keys, 0.25);
    let want = Quat::from_rotation_y(22.5f32.to_radians());
    assert!(same(q, want), "{q:?}");
    // +Z turns toward +X: sin, cos of 22.5°.
    let z = q * Vec3::Z;
    assert!((z - Vec3::new(0.382_683_4, 0.0, 0.923_879_5)).length() < 1e-5, "{z}");
    // Slerp, not lerp of Euler angles: between X 90° and Y 90° the midpoint is the
    // half-angle rotation about the bisecting axis of the quaternion arc.
    let keys = [key(0.0, None, Some([90.0, 0.0, 0.0]), None), key(1.0, None, Some([0.0, 90.0, 0.0]), None)];
    let (_, q, _) = transform_at(&Trs::default(), &keys, 0.5);
    let (qa, qb) = (Quat::from_rotation_x(90f32.to_radians()), Quat::from_rotation_y(90f32.to_radians()));
    let mid = (qa + qb).normalize();
    assert!(same(q, mid));
    // Equal angular distance to both ends.
    assert!((q.angle_between(qa) - q.angle_between(qb)).abs() < 1e-5);
}

#[test]
fn channels_without_keys_use_the_static_value() {
    let trs =
        Trs { translate: Vec3::new(0.0, 5.0, 0.0), rotate_deg: Vec3::new(0.0, 30.0, 0.0), scale: Vec3::splat(2.0) };
    let keys = [key(0.0, None, None, Some([1.0; 3])), key(1.0, None, None, Some([3.0; 3]))];
    let (t, r, s) = transform_at(&trs, &keys, 0.5);
    assert_eq!(t, trs.translate);
    assert!(same(r, rotation(trs.rotate_deg)));
    assert_eq!(s, Vec3::splat(2.0));
}

#[test]
fn posed_scene_at_a_frame_time() {
    // An animated plane: t = frame / fps; at frame 12 of 24 fps, halfway from x = 0 to x = 2.
    let dir = tempfile::tempdir().unwrap();
    let plane = avis_tests::fixtures().join("meshes/plane.obj").canonicalize().unwrap();
    let env = avis_tests::fixtures().join("conventions/env/constant_16x8.exr").canonicalize().unwrap();
    let text = format!(
        "[render]\nwidth = 8\nheight = 8\nframes = 25\n[camera]\norigin = [0.0, 1.0, 3.0]\ntarget = [0.0, 0.0, 0.0]\n\
         [environment]\npath = \"{}\"\n[[objects]]\nmesh = \"{}\"\nscale = 0.5\n\
         keyframes = [ {{ t = 0.0, translate = [0.0, 0.0, 0.0] }}, {{ t = 1.0, translate = [2.0, 0.0, 0.0], rotate_deg = [0.0, 90.0, 0.0] }} ]\n",
        env.display(),
        plane.display()
    );
    std::fs::write(dir.path().join("a.toml"), text).unwrap();
    let scene = avis_pipeline::scene::load_scene(&dir.path().join("a.toml")).unwrap();
    let posed = avis_pipeline::scene::pose::pose(&scene.asset, 12.0 / 24.0);
    let o = &posed.objects[0];
    // plane.obj vertex 0 is (−3, 0, −3): scaled by 0.5, rotated by the only rotation key (clamped: 90°), moved by 1.
    let p = o.positions[0];
    let want = Vec3::new(1.0, 0.0, 0.0) + Quat::from_rotation_y(90f32.to_radians()) * Vec3::new(-1.5, 0.0, -1.5);
    assert!((p - want).length() < 1e-5, "{p} vs {want}");
    assert!(o.animated);
    // Normals stay unit and follow the rotation (the plane's +Y normal is unchanged by a Y rotation).
    assert!((o.normals[0] - Vec3::Y).length() < 1e-6);
}
