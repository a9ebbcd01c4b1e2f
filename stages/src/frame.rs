//! Orthonormal frames from a normal, deterministic and branchless
//! (Duff et al. 2017, "Building an orthonormal basis, revisited"). One
//! implementation, in f32, so that the visibility maps' frames (uploaded to
//! the GPU as they are) and every other frame in avis agree.

use glam::Vec3;

/// (t, b) with (t, b, n) right-handed and orthonormal, for unit `n`.
pub fn onb(n: Vec3) -> (Vec3, Vec3) {
    let sign = 1f32.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x), Vec3::new(b, sign + n.y * n.y * a, -n.y))
}

/// The normal a primary hit shades with: the interpolated normal `ns`, or
/// the geometric `ng` where `ns` faces away from the viewer while the
/// triangle faces it. On the silhouette of a coarse smooth mesh (a bunny's
/// underside seen at grazing) the interpolated normal tilts past the view
/// ray; shaded with it, those hits would be black in both the pipeline and
/// the reference, and a pixel whose one shading point fell there would be
/// black where the reference, averaging the pixel, is not.
pub fn facing_normal(ns: Vec3, ng: Vec3, to_viewer: Vec3) -> Vec3 {
    if ns.dot(to_viewer) <= 0.0 && ng.dot(to_viewer) > 0.0 { ng } else { ns }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_normal_tilted_past_the_view_falls_back_to_the_triangle() {
        let (ng, to_viewer) = (Vec3::Y, Vec3::new(0.0, 0.1, 1.0).normalize());
        let tilted = Vec3::new(0.0, 0.5, -0.9).normalize();
        assert_eq!(facing_normal(tilted, ng, to_viewer), ng);
        let fine = Vec3::new(0.0, 0.9, 0.3).normalize();
        assert_eq!(facing_normal(fine, ng, to_viewer), fine);
        // A back-facing triangle keeps its normal (that hit shades black in both renderers).
        assert_eq!(facing_normal(tilted, -ng, to_viewer), tilted);
    }

    #[test]
    fn frames_are_orthonormal() {
        for n in
            [Vec3::Z, -Vec3::Z, Vec3::X, Vec3::new(0.3, -0.5, 0.8).normalize(), Vec3::new(1e-9, 0.0, -1.0).normalize()]
        {
            let (t, b) = onb(n);
            // f32 rounding of the products: a few ULP.
            assert!(t.dot(b).abs() < 1e-6 && t.dot(n).abs() < 1e-6 && b.dot(n).abs() < 1e-6);
            assert!((t.cross(b) - n).length() < 1e-6);
        }
    }
}
