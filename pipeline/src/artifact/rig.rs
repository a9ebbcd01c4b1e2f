//! `Rig`: what a glTF file needs to pose its meshes at any time — the node
//! hierarchy with its rest transforms, the one animation clip the scene
//! chose, and the skins — and `Deform`, a mesh's binding to it (skin
//! influences, morph targets).
//!
//! Posing follows the glTF 2.0 specification (§3.7 skins, §3.8 morph
//! targets, §3.11 animations): a node's local matrix is T · R · S of its
//! (possibly animated) translation, rotation and scale; a world matrix is
//! the parent's world times the local; a skinned vertex is
//! Σⱼ wⱼ · world(jointⱼ) · inverseBindⱼ applied to the morphed position,
//! its normal by the inverse transpose of that blended matrix; the skinned
//! mesh's own node transform is ignored. The clip loops over its duration
//! (the latest input of its samplers).

use glam::{Mat3, Mat4, Quat, Vec3};
use serde::{Deserialize, Serialize};

/// "No parent": a root node.
pub const ROOT: u32 = u32::MAX;

/// One node of the glTF hierarchy with its rest transform.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RigNode {
    /// The node's name (or `node N`), for messages.
    pub name: String,
    /// Parent node index, [`ROOT`] for a root of the scene.
    pub parent: u32,
    /// The file's local matrix (used unless a channel animates the node;
    /// glTF forbids animating a node given by `matrix`).
    pub matrix: Mat4,
    /// Rest translation.
    pub translation: Vec3,
    /// Rest rotation (unit quaternion).
    pub rotation: Quat,
    /// Rest scale.
    pub scale: Vec3,
    /// Rest morph weights (the node's `weights`, else its mesh's; may be empty).
    pub weights: Vec<f32>,
}

/// How a channel interpolates between keys (glTF `sampler.interpolation`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Interpolation {
    /// The earlier key's value until the next key.
    Step,
    /// Linear; rotations by shortest-path slerp.
    Linear,
    /// Cubic Hermite with in/out tangents scaled by the key interval.
    CubicSpline,
}

/// What a channel animates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ChannelPath {
    /// Node translation (3 values per key).
    Translation,
    /// Node rotation (quaternion x, y, z, w per key).
    Rotation,
    /// Node scale (3 values per key).
    Scale,
    /// Morph target weights (one per target per key).
    Weights,
}

/// One animated property of one node.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Channel {
    /// The node it animates.
    pub node: u32,
    /// The property.
    pub path: ChannelPath,
    /// The interpolation.
    pub interpolation: Interpolation,
    /// Key times in seconds, increasing.
    pub times: Vec<f32>,
    /// Values per key, flattened: `width` each, or for
    /// [`Interpolation::CubicSpline`] in-tangent, value, out-tangent.
    pub values: Vec<f32>,
    /// Components of one value (3, 4 or the number of morph targets).
    pub width: u32,
}

/// The animation clip an object plays.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Clip {
    /// Its name in the file (or `animation N`).
    pub name: String,
    /// Its channels.
    pub channels: Vec<Channel>,
    /// The latest input of its samplers: the loop's period in seconds.
    pub duration: f32,
    /// Scene time is multiplied by this before looping (`animation_speed`).
    pub speed: f32,
}

/// A skin: its joints and their inverse bind matrices.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Skin {
    /// Joint node indices.
    pub joints: Vec<u32>,
    /// One inverse bind matrix per joint (identity where the file has none).
    pub inverse_bind: Vec<Mat4>,
}

/// A glTF file's hierarchy, skins and the chosen clip.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rig {
    /// The file, for messages.
    pub file: String,
    /// Every node of the file.
    pub nodes: Vec<RigNode>,
    /// Every skin of the file.
    pub skins: Vec<Skin>,
    /// The clip played (None: the rest pose).
    pub clip: Option<Clip>,
}

/// A mesh's binding to a [`Rig`]: its node and, where present, its skin
/// influences and morph targets. The mesh's positions and normals are the
/// primitive's own (before any transform).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Deform {
    /// Index into the scene's rigs.
    pub rig: u32,
    /// The node that instances the mesh.
    pub node: u32,
    /// Index into the rig's skins.
    pub skin: Option<u32>,
    /// Influences per vertex (4 per `JOINTS_n`/`WEIGHTS_n` set).
    pub influences: u32,
    /// Joint slots (into the skin's joints), `influences` per vertex.
    pub joints: Vec<u16>,
    /// Weights normalised to sum 1 per vertex (all zero where the file's
    /// sum to 0: such a vertex keeps its bind position), `influences` per vertex.
    pub weights: Vec<f32>,
    /// Per morph target, a position delta per vertex.
    pub morph_positions: Vec<Vec<Vec3>>,
    /// Per morph target, a normal delta per vertex (empty lists where the target has none).
    pub morph_normals: Vec<Vec<Vec3>>,
    /// The file has no normals: every pose gets flat normals from its own
    /// positions (the mesh is split so that no vertex is shared).
    pub flat: bool,
}

/// The rig at one instant: every node's world matrix and morph weights.
pub struct RigPose {
    /// World matrix per node.
    pub world: Vec<Mat4>,
    /// Morph weights per node.
    pub weights: Vec<Vec<f32>>,
}

fn key_span(times: &[f32], t: f32) -> (usize, f32, f32) {
    // times is non-empty and increasing; t lies within [first, last].
    let i = times.partition_point(|&k| k <= t).saturating_sub(1).min(times.len().saturating_sub(2));
    let dt = times.get(i + 1).map_or(0.0, |&b| b - times[i]);
    let s = if dt > 0.0 { ((t - times[i]) / dt).clamp(0.0, 1.0) } else { 0.0 };
    (i, s, dt)
}

impl Channel {
    fn value(&self, key: usize, part: usize) -> &[f32] {
        let w = self.width as usize;
        let stride = if self.interpolation == Interpolation::CubicSpline { 3 * w } else { w };
        let start = key * stride + if self.interpolation == Interpolation::CubicSpline { part * w } else { 0 };
        &self.values[start..start + w]
    }

    /// The channel's value at clip time `t` (clamped to the first and last key).
    pub fn sample(&self, t: f32) -> Vec<f32> {
        let w = self.width as usize;
        let n = self.times.len();
        if n == 0 {
            return vec![0.0; w];
        }
        if n == 1 || t <= self.times[0] {
            return self.value(0, 1).to_vec();
        }
        if t >= self.times[n - 1] {
            return self.value(n - 1, 1).to_vec();
        }
        let (i, s, dt) = key_span(&self.times, t);
        let mut out: Vec<f32> = match self.interpolation {
            Interpolation::Step => self.value(i, 1).to_vec(),
            Interpolation::Linear if self.path == ChannelPath::Rotation => {
                let q = |k| Quat::from_slice(self.value(k, 1));
                q(i).slerp(q(i + 1), s).to_array().to_vec()
            }
            Interpolation::Linear => {
                let (a, b) = (self.value(i, 1), self.value(i + 1, 1));
                a.iter().zip(b).map(|(a, b)| a + (b - a) * s).collect()
            }
            Interpolation::CubicSpline => {
                let (s2, s3) = (s * s, s * s * s);
                let (p0, b0) = (self.value(i, 1), self.value(i, 2));
                let (p1, a1) = (self.value(i + 1, 1), self.value(i + 1, 0));
                (0..w)
                    .map(|c| {
                        (2.0 * s3 - 3.0 * s2 + 1.0) * p0[c]
                            + (s3 - 2.0 * s2 + s) * dt * b0[c]
                            + (-2.0 * s3 + 3.0 * s2) * p1[c]
                            + (s3 - s2) * dt * a1[c]
                    })
                    .collect()
            }
        };
        if self.path == ChannelPath::Rotation {
            let q = Quat::from_slice(&out).normalize();
            out = q.to_array().to_vec();
        }
        out
    }
}

impl Clip {
    /// Clip time of scene time `t`: `t · speed` looped over the duration.
    pub fn local_time(&self, t: f32) -> f32 {
        let u = t * self.speed;
        if self.duration > 0.0 { u.rem_euclid(self.duration) } else { 0.0 }
    }
}

impl Rig {
    /// The pose at scene time `t`.
    pub fn pose(&self, t: f32) -> RigPose {
        let mut trs: Vec<(Vec3, Quat, Vec3)> =
            self.nodes.iter().map(|n| (n.translation, n.rotation, n.scale)).collect();
        let mut weights: Vec<Vec<f32>> = self.nodes.iter().map(|n| n.weights.clone()).collect();
        let mut moved = vec![false; self.nodes.len()];
        if let Some(clip) = &self.clip {
            let u = clip.local_time(t);
            for ch in &clip.channels {
                let v = ch.sample(u);
                let n = ch.node as usize;
                moved[n] |= ch.path != ChannelPath::Weights;
                match ch.path {
                    ChannelPath::Translation => trs[n].0 = Vec3::from_slice(&v),
                    ChannelPath::Rotation => trs[n].1 = Quat::from_slice(&v),
                    ChannelPath::Scale => trs[n].2 = Vec3::from_slice(&v),
                    ChannelPath::Weights => weights[n] = v,
                }
            }
        }
        // Parents may follow their children in the file: resolve by memo.
        let mut world: Vec<Option<Mat4>> = vec![None; self.nodes.len()];
        for i in 0..self.nodes.len() {
            let mut chain = vec![i];
            while let Some(&top) = chain.last() {
                let p = self.nodes[top].parent;
                if p == ROOT || world[p as usize].is_some() {
                    break;
                }
                chain.push(p as usize);
            }
            for &k in chain.iter().rev() {
                if world[k].is_some() {
                    continue;
                }
                let (t, r, s) = trs[k];
                let local =
                    if moved[k] { Mat4::from_scale_rotation_translation(s, r, t) } else { self.nodes[k].matrix };
                let p = self.nodes[k].parent;
                world[k] = Some(if p == ROOT { local } else { world[p as usize].unwrap_or(Mat4::IDENTITY) * local });
            }
        }
        RigPose { world: world.into_iter().map(|m| m.unwrap_or(Mat4::IDENTITY)).collect(), weights }
    }

    /// Whether the rig moves over time (a clip with at least one channel).
    pub fn is_animated(&self) -> bool {
        self.clip.as_ref().is_some_and(|c| !c.channels.is_empty())
    }
}

impl Deform {
    /// The mesh's positions and normals in the glTF scene's space at
    /// `pose`: morph deltas added, then the skin's blended matrix (or the
    /// node's world matrix without a skin); normals by its inverse
    /// transpose, or flat from the posed triangles where the file has none.
    pub fn apply(
        &self,
        rig: &Rig,
        pose: &RigPose,
        positions: &[Vec3],
        normals: &[Vec3],
        indices: &[[u32; 3]],
    ) -> (Vec<Vec3>, Vec<Vec3>) {
        let node = self.node as usize;
        let w = &pose.weights[node];
        let mut p: Vec<Vec3> = positions.to_vec();
        let mut n: Vec<Vec3> = normals.to_vec();
        for (k, &wk) in w.iter().enumerate() {
            if wk == 0.0 {
                continue;
            }
            if let Some(d) = self.morph_positions.get(k) {
                p.iter_mut().zip(d).for_each(|(p, d)| *p += wk * *d);
            }
            if let Some(d) = self.morph_normals.get(k).filter(|d| !d.is_empty()) {
                n.iter_mut().zip(d).for_each(|(n, d)| *n += wk * *d);
            }
        }
        match self.skin.map(|s| &rig.skins[s as usize]) {
            Some(skin) => {
                let joint: Vec<Mat4> =
                    skin.joints.iter().zip(&skin.inverse_bind).map(|(&j, ibm)| pose.world[j as usize] * *ibm).collect();
                let k = self.influences as usize;
                for v in 0..p.len() {
                    let mut m = Mat4::ZERO;
                    let mut any = false;
                    for i in v * k..(v + 1) * k {
                        let wi = self.weights[i];
                        if wi != 0.0 {
                            m += joint[self.joints[i] as usize] * wi;
                            any = true;
                        }
                    }
                    if !any {
                        m = Mat4::IDENTITY;
                    }
                    p[v] = m.transform_point3(p[v]);
                    if !self.flat {
                        let nm = Mat3::from_mat4(m).inverse().transpose();
                        n[v] = (nm * n[v]).normalize_or(Vec3::Y);
                    }
                }
            }
            None => {
                let m = pose.world[node];
                let nm = Mat3::from_mat4(m).inverse().transpose();
                p.iter_mut().for_each(|p| *p = m.transform_point3(*p));
                if !self.flat {
                    n.iter_mut().for_each(|n| *n = (nm * *n).normalize_or(Vec3::Y));
                }
            }
        }
        if self.flat {
            for t in indices {
                let [a, b, c] = t.map(|i| p[i as usize]);
                let f = (b - a).cross(c - a).try_normalize().unwrap_or(Vec3::Y);
                for &i in t {
                    n[i as usize] = f;
                }
            }
        }
        (p, n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn channel(path: ChannelPath, interpolation: Interpolation, times: &[f32], values: &[f32], width: u32) -> Channel {
        Channel { node: 0, path, interpolation, times: times.to_vec(), values: values.to_vec(), width }
    }

    #[test]
    fn step_holds_and_linear_blends() {
        let s = channel(ChannelPath::Translation, Interpolation::Step, &[0.0, 1.0], &[0., 0., 0., 2., 4., 6.], 3);
        assert_eq!(s.sample(0.99), vec![0.0; 3]);
        assert_eq!(s.sample(1.0), vec![2.0, 4.0, 6.0]);
        let l = Channel { interpolation: Interpolation::Linear, ..s };
        assert_eq!(l.sample(0.25), vec![0.5, 1.0, 1.5]);
        assert_eq!(l.sample(-1.0), vec![0.0; 3]);
        assert_eq!(l.sample(7.0), vec![2.0, 4.0, 6.0]);
    }

    #[test]
    fn cubic_spline_is_hermite_with_scaled_tangents() {
        // One component: p0 = 0 with out-tangent 1, p1 = 1 with in-tangent 1, over Δt = 2 s.
        // At s = ½ (glTF Appendix C): (−2·⅛ + 3·¼)·p1 + (⅛ − 2·¼ + ½)·Δt·b0 + (⅛ − ¼)·Δt·a1
        // = 0.5 + 0.25 − 0.25.
        let c =
            channel(ChannelPath::Weights, Interpolation::CubicSpline, &[0.0, 2.0], &[9.0, 0.0, 1.0, 1.0, 1.0, 9.0], 1);
        assert!((c.sample(1.0)[0] - 0.5).abs() < 1e-6);
        assert_eq!(c.sample(2.0), vec![1.0]);
    }

    #[test]
    fn clips_loop_over_their_duration() {
        let clip = Clip { name: "c".into(), channels: vec![], duration: 2.0, speed: 1.5 };
        assert!((clip.local_time(3.0) - 0.5).abs() < 1e-6);
        assert_eq!(clip.local_time(-0.5), 1.25);
    }
}
