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

#[cfg(test)]
mod tests {
    use super::*;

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
