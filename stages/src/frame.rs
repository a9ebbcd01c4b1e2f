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

/// Whether the points of a [`SharedFrames`] frame share its work (the
/// stages' way) or each point does its own: the same values either way,
/// which the tests check with the second as the reference.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameReuse {
    /// Per-frame work once per shared frame and thread.
    Shared,
    /// Every point on its own.
    PerPoint,
}

/// The normals (by their bits) that many points share, numbered: a flat
/// face's points (its triangles' vertex normals are equal, and
/// [`crate::primary::hit_point`] keeps their bits) have one
/// frame, and the interpolation and the shading do per-frame work once per
/// such frame instead of once per point. Points whose normals have the
/// same bits have the same frame, so the reuse changes no value.
pub struct SharedFrames {
    ids: std::collections::HashMap<[u32; 3], u32>,
}

impl SharedFrames {
    /// Points at least this many of which share a normal share their frame's work.
    pub const MIN_POINTS: usize = 16;

    /// The shared frames among `normals` (none under [`FrameReuse::PerPoint`]).
    pub fn new(normals: impl IntoIterator<Item = Vec3>, reuse: FrameReuse) -> Self {
        if reuse == FrameReuse::PerPoint {
            return SharedFrames { ids: Default::default() };
        }
        let mut count: std::collections::HashMap<[u32; 3], usize> = std::collections::HashMap::new();
        for n in normals {
            *count.entry(bits(n)).or_default() += 1;
        }
        let mut shared: Vec<[u32; 3]> =
            count.into_iter().filter(|&(_, c)| c >= Self::MIN_POINTS).map(|(k, _)| k).collect();
        shared.sort_unstable();
        SharedFrames { ids: shared.into_iter().enumerate().map(|(i, k)| (k, i as u32)).collect() }
    }

    /// The number of `n`'s frame, if it is shared.
    pub fn id(&self, n: Vec3) -> Option<u32> {
        self.ids.get(&bits(n)).copied()
    }

    /// How many frames are shared.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// Whether no frame is shared.
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    /// How many of `normals` lie in a shared frame.
    pub fn count_in(&self, normals: impl IntoIterator<Item = Vec3>) -> usize {
        normals.into_iter().filter(|&n| self.id(n).is_some()).count()
    }
}

fn bits(n: Vec3) -> [u32; 3] {
    [n.x.to_bits(), n.y.to_bits(), n.z.to_bits()]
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
