//! The view's camera: an orbit about a target, turned by drags, panned and
//! dollied, and written back as the scene file's `[camera]` keys.

use glam::Vec3;

/// Radians the orbit turns per point of a left drag: a drag of 100 points
/// turns it by 0.5 rad (28.6°). Right turns the camera left about the
/// target (the scene follows the pointer); down raises it.
pub const ORBIT_RAD_PER_POINT: f32 = 0.005;

/// The largest |pitch| (radians): just short of the poles, where the view
/// direction would meet the up vector and the camera would be undefined.
pub const PITCH_LIMIT: f32 = 1.55;

/// A wheel's dolly: the distance to the target is multiplied by
/// e^(−`DOLLY_PER_POINT` · Δ) for Δ points scrolled (up, away from the
/// user: closer), so one 50-point notch moves 9.5 % closer.
pub const DOLLY_PER_POINT: f32 = 0.002;

/// Nearest the dolly comes to the target, as a share of the distance the
/// orbit started at (it never reaches it, so the view stays defined).
pub const MIN_DISTANCE_SHARE: f32 = 1e-3;

/// The orbit's pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Orbit {
    /// What the camera looks at and turns about.
    pub target: Vec3,
    /// Distance from the target.
    pub distance: f32,
    /// Turn about the up axis (radians, 0 = the reference direction).
    pub yaw: f32,
    /// Elevation above the plane ⟂ up (radians).
    pub pitch: f32,
    /// World up (unit).
    pub up: Vec3,
    /// Horizontal field of view (degrees).
    pub fov_deg: f32,
    /// The reference direction at yaw 0 (unit, ⟂ up).
    forward0: Vec3,
    /// Lower bound of the distance.
    min_distance: f32,
}

impl Orbit {
    /// The orbit through a look-at camera (`origin` ≠ `target`, `up` not
    /// along the view: what a loaded scene's camera guarantees).
    pub fn from_look(origin: Vec3, target: Vec3, up: Vec3, fov_deg: f32) -> Orbit {
        let up = up.normalize_or(Vec3::Y);
        let d = origin - target;
        let distance = d.length().max(1e-6);
        let dir = d / distance;
        // The reference direction: the view's own horizontal part.
        let flat = dir - up * dir.dot(up);
        let forward0 = flat.try_normalize().unwrap_or_else(|| up.any_orthonormal_vector());
        let pitch = dir.dot(up).clamp(-1.0, 1.0).asin().clamp(-PITCH_LIMIT, PITCH_LIMIT);
        Orbit { target, distance, yaw: 0.0, pitch, up, fov_deg, forward0, min_distance: distance * MIN_DISTANCE_SHARE }
    }

    /// The eye.
    pub fn origin(&self) -> Vec3 {
        let right0 = self.up.cross(self.forward0);
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        self.target + self.distance * (cp * (cy * self.forward0 + sy * right0) + sp * self.up)
    }

    /// A left drag of (dx, dy) points.
    pub fn turn(&mut self, dx: f32, dy: f32) {
        self.yaw -= dx * ORBIT_RAD_PER_POINT;
        self.pitch = (self.pitch + dy * ORBIT_RAD_PER_POINT).clamp(-PITCH_LIMIT, PITCH_LIMIT);
    }

    /// A right or middle drag of (dx, dy) points: the target (and the eye)
    /// slide in the view plane, a point of the drag being one image pixel
    /// at the target's depth for a view `width_points` wide.
    pub fn pan(&mut self, dx: f32, dy: f32, width_points: f32) {
        let view = (self.target - self.origin()).normalize_or(-self.forward0);
        let right = view.cross(self.up).normalize_or(self.forward0.cross(self.up));
        let up = right.cross(view);
        let per_point = 2.0 * self.distance * (self.fov_deg.to_radians() * 0.5).tan() / width_points.max(1.0);
        self.target += (-dx * right + dy * up) * per_point;
    }

    /// A wheel of `points` (positive: up, closer).
    pub fn dolly(&mut self, points: f32) {
        self.distance = (self.distance * (-DOLLY_PER_POINT * points).exp()).max(self.min_distance);
    }

    /// The scene file's `[camera]` for this pose: `origin`, `target`, `up`
    /// and `fov_deg`, each value written so that it reads back bit for bit.
    pub fn to_toml(&self) -> String {
        let v = |v: Vec3| format!("[{:?}, {:?}, {:?}]", v.x, v.y, v.z);
        format!(
            "[camera]\norigin = {}\ntarget = {}\nup = {}\nfov_deg = {:?}\n",
            v(self.origin()),
            v(self.target),
            v(self.up),
            self.fov_deg
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_orbit_starts_at_the_look_at_and_turns_by_the_documented_angles() {
        let (o, t) = (Vec3::new(0.0, 2.2, 5.5), Vec3::new(0.0, 0.5, 0.0));
        let mut orbit = Orbit::from_look(o, t, Vec3::Y, 40.0);
        assert!((orbit.origin() - o).length() < 1e-5);
        let before = orbit;
        orbit.turn(100.0, -40.0);
        assert!((orbit.yaw - before.yaw + 0.5).abs() < 1e-6);
        assert!((orbit.pitch - before.pitch + 0.2).abs() < 1e-6);
        // The distance holds, and the angle between the two eyes about the
        // up axis is the yaw turned.
        assert!(((orbit.origin() - t).length() - before.distance).abs() < 1e-4);
        let flat = |p: Vec3| Vec3::new(p.x - t.x, 0.0, p.z - t.z).normalize();
        let turned = flat(before.origin()).angle_between(flat(orbit.origin()));
        assert!((turned - 0.5).abs() < 1e-4, "{turned}");
        // The pitch stops short of the poles.
        orbit.turn(0.0, 1e6);
        assert_eq!(orbit.pitch, PITCH_LIMIT);
    }

    #[test]
    fn a_wheel_notch_dollies_and_pans_keep_the_distance() {
        let mut orbit = Orbit::from_look(Vec3::new(3.0, 1.0, 4.0), Vec3::ZERO, Vec3::Y, 50.0);
        let d = orbit.distance;
        orbit.dolly(50.0);
        assert!((orbit.distance / d - (-0.1f32).exp()).abs() < 1e-6);
        orbit.dolly(-50.0);
        assert!((orbit.distance - d).abs() < 1e-4);
        let (eye, target) = (orbit.origin(), orbit.target);
        orbit.pan(10.0, 0.0, 200.0);
        assert!(((orbit.origin() - orbit.target).length() - orbit.distance).abs() < 1e-4);
        assert!((orbit.origin() - eye - (orbit.target - target)).length() < 1e-4, "eye and target move together");
        orbit.dolly(1e9);
        assert!(orbit.distance > 0.0);
    }

    #[test]
    fn the_exported_camera_reads_back_bit_for_bit() {
        let mut orbit = Orbit::from_look(Vec3::new(0.1, 2.2, 5.5), Vec3::new(0.0, 0.5, 0.0), Vec3::Y, 40.0);
        orbit.turn(37.0, 11.0);
        let t: toml::Table = toml::from_str(&orbit.to_toml()).unwrap();
        let v = |k: &str| -> Vec<f32> {
            t["camera"][k].as_array().unwrap().iter().map(|x| x.as_float().unwrap() as f32).collect()
        };
        let o = orbit.origin();
        assert_eq!(v("origin"), [o.x, o.y, o.z]);
        assert_eq!(v("target"), [orbit.target.x, orbit.target.y, orbit.target.z]);
        assert_eq!(t["camera"]["fov_deg"].as_float().unwrap() as f32, orbit.fov_deg);
    }
}
