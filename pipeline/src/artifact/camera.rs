//! `Camera`: the pinhole camera of a frame (ARCHITECTURE §2).

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// A pinhole camera with a horizontal field of view and square pixels.
///
/// forward = normalize(target − origin), right = normalize(forward × up),
/// up′ = right × forward; row 0 is the top of the image. The focal length in
/// pixels is f = (W/2) / tan(fov/2) in both axes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Eye position, world space.
    pub origin: Vec3,
    /// Unit viewing direction.
    pub forward: Vec3,
    /// Unit image-right direction.
    pub right: Vec3,
    /// Unit image-up direction.
    pub up: Vec3,
    /// Horizontal field of view in degrees.
    pub fov_deg: f32,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

impl Camera {
    /// Builds the frame from a look-at; `None` when forward and up are parallel
    /// or origin equals target.
    pub fn look_at(origin: Vec3, target: Vec3, up: Vec3, fov_deg: f32, width: u32, height: u32) -> Option<Self> {
        let forward = (target - origin).try_normalize()?;
        let right = forward.cross(up).try_normalize()?;
        let up = right.cross(forward);
        Some(Camera { origin, forward, right, up, fov_deg, width, height })
    }

    /// Focal length in pixels.
    pub fn focal_px(&self) -> f32 {
        0.5 * self.width as f32 / (0.5 * self.fov_deg.to_radians()).tan()
    }

    /// Unit direction of the primary ray through continuous pixel coordinates
    /// (`x` from the left edge, `y` from the top edge).
    pub fn ray_direction(&self, x: f32, y: f32) -> Vec3 {
        let f = self.focal_px();
        let sx = x - 0.5 * self.width as f32;
        let sy = 0.5 * self.height as f32 - y;
        (self.forward * f + self.right * sx + self.up * sy).normalize()
    }

    /// Continuous pixel coordinates of a world point, `None` behind the camera.
    pub fn project(&self, p: Vec3) -> Option<(f32, f32)> {
        let d = p - self.origin;
        let z = d.dot(self.forward);
        if z <= 0.0 {
            return None;
        }
        let f = self.focal_px();
        Some((0.5 * self.width as f32 + f * d.dot(self.right) / z, 0.5 * self.height as f32 - f * d.dot(self.up) / z))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The projected points of the camera_framing convention scene (fixtures/conventions/README.md).
    #[test]
    fn camera_framing_projections() {
        let cam = Camera::look_at(Vec3::new(0.5, 2.0, 4.0), Vec3::new(0.0, 0.3, 0.0), Vec3::Y, 50.0, 96, 64).unwrap();
        let cases = [
            (Vec3::new(-1.2, 0.25, 0.6), (15.30, 37.68)),
            (Vec3::new(1.0, 0.5, -0.5), (71.39, 24.70)),
            (Vec3::new(1.0, 1.0, -0.5), (72.41, 13.72)),
            (Vec3::new(0.0, 0.3, 0.0), (48.00, 32.00)),
            (Vec3::ZERO, (48.00, 38.34)),
            (Vec3::new(-3.0, 0.0, -3.0), (12.62, 18.08)),
        ];
        for (p, (x, y)) in cases {
            let (px, py) = cam.project(p).unwrap();
            // The README quotes two decimals.
            assert!((px - x).abs() < 0.01 && (py - y).abs() < 0.01, "{p} -> ({px}, {py}), want ({x}, {y})");
            let d = cam.ray_direction(px, py);
            assert!(d.angle_between((p - cam.origin).normalize()) < 1e-4);
        }
    }
}
