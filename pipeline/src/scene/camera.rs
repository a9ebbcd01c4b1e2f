//! The scene's camera over time: a static look-at, keyframes of it
//! (origin, target, up and fov, each channel linear between the keys that
//! set it and held outside them, as object keyframes are), or a glTF
//! camera node, possibly animated by a clip of its file.

use super::gltf::GltfCamera;
use super::pose::channel;
use crate::artifact::Camera;
use glam::Vec3;

/// One key of a moving camera; a key may set any subset of the channels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraKey {
    /// Time in seconds.
    pub t: f32,
    /// Eye at `t`.
    pub origin: Option<Vec3>,
    /// Look-at point at `t`.
    pub target: Option<Vec3>,
    /// Up hint at `t`.
    pub up: Option<Vec3>,
    /// Horizontal field of view at `t`, degrees.
    pub fov_deg: Option<f32>,
}

/// `[camera]` after defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraSettings {
    /// Eye (for channels no key sets; for a glTF camera, its origin at t = 0).
    pub origin: Vec3,
    /// Target (as `origin`).
    pub target: Vec3,
    /// Up hint.
    pub up: Vec3,
    /// Horizontal fov in degrees.
    pub fov_deg: f32,
    /// Keys of a moving camera, by increasing time (empty: static).
    pub keys: Vec<CameraKey>,
    /// A glTF camera node (then `origin`, `target`, `up`, `fov_deg` and
    /// `keys` are ignored).
    pub gltf: Option<GltfCamera>,
}

impl CameraSettings {
    /// Whether the camera changes over time.
    pub fn moves(&self) -> bool {
        !self.keys.is_empty() || self.gltf.as_ref().is_some_and(|g| g.rig.is_animated())
    }

    /// (origin, target, up, fov_deg) at scene time `t` for an image of `aspect` = width / height.
    pub fn look_at(&self, t: f32, aspect: f32) -> (Vec3, Vec3, Vec3, f32) {
        if let Some(g) = &self.gltf {
            let (o, f, u, fov) = g.at(t, aspect);
            return (o, o + f, u, fov);
        }
        let k = &self.keys;
        let lerp3 = |a: Vec3, b: Vec3, s: f32| a.lerp(b, s);
        let origin = channel(k, t, |k: &CameraKey| k.origin.map(|v| (k.t, v)), lerp3).unwrap_or(self.origin);
        let target = channel(k, t, |k: &CameraKey| k.target.map(|v| (k.t, v)), lerp3).unwrap_or(self.target);
        let up = channel(k, t, |k: &CameraKey| k.up.map(|v| (k.t, v)), lerp3).unwrap_or(self.up);
        let fov = channel(k, t, |k: &CameraKey| k.fov_deg.map(|v| (k.t, v)), |a, b, s| a + (b - a) * s)
            .unwrap_or(self.fov_deg);
        (origin, target, up, fov)
    }

    /// The pinhole camera at time `t` for a `width × height` image, or why
    /// there is none (origin on the target, up along the view, fov out of range).
    pub fn camera(&self, t: f32, width: u32, height: u32) -> Result<Camera, CameraError> {
        let (origin, target, up, fov) = self.look_at(t, width as f32 / height as f32);
        if !(fov.is_finite() && fov > 0.0 && fov < 180.0) {
            return Err(CameraError::FieldOfView(fov));
        }
        if !(origin.is_finite() && target.is_finite() && up.is_finite()) {
            return Err(CameraError::NotFinite);
        }
        if (target - origin).length() < 1e-6 {
            return Err(CameraError::NoDirection);
        }
        Camera::look_at(origin, target, up, fov, width, height).ok_or(CameraError::UpAlongView)
    }
}

/// Why a camera's pose (at some time) gives no camera.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum CameraError {
    /// The horizontal field of view (degrees) outside (0, 180).
    #[error("the horizontal field of view is {0}°: it must lie between 0 and 180")]
    FieldOfView(f32),
    /// An infinite or NaN coordinate.
    #[error("origin, target and up must be finite")]
    NotFinite,
    /// The target on the origin.
    #[error("target equals origin: the camera has no viewing direction")]
    NoDirection,
    /// Up parallel to the view (or zero).
    #[error("up is parallel to the viewing direction (or zero): choose another up vector")]
    UpAlongView,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_blend_each_channel_and_hold_outside() {
        let c = CameraSettings {
            origin: Vec3::new(0.0, 1.0, 5.0),
            target: Vec3::ZERO,
            up: Vec3::Y,
            fov_deg: 40.0,
            keys: vec![
                CameraKey {
                    t: 0.0,
                    origin: Some(Vec3::new(0.0, 1.0, 4.0)),
                    target: None,
                    up: None,
                    fov_deg: Some(30.0),
                },
                CameraKey { t: 2.0, origin: Some(Vec3::new(4.0, 1.0, 0.0)), target: None, up: None, fov_deg: None },
                CameraKey { t: 4.0, origin: None, target: None, up: None, fov_deg: Some(50.0) },
            ],
            gltf: None,
        };
        let (o, t, _, fov) = c.look_at(1.0, 1.0);
        assert_eq!(o, Vec3::new(2.0, 1.0, 2.0));
        assert_eq!(t, Vec3::ZERO, "no key sets the target: the static one");
        assert_eq!(fov, 35.0, "fov keys at 0 and 4 s");
        assert_eq!(c.look_at(9.0, 1.0).0, Vec3::new(4.0, 1.0, 0.0), "held after the last key");
        assert!(c.moves());
    }
}
