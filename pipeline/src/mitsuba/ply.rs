//! Binary PLY of one posed object, as Mitsuba's `ply` shape reads it:
//! world-space positions, the shading normals avis uses, texture
//! coordinates (zero where the mesh has none: Mitsuba would otherwise use
//! barycentrics, and avis uses (0, 0)), and triangles.

use crate::artifact::PosedObject;

/// The object as binary little-endian PLY bytes.
pub(super) fn binary(o: &PosedObject) -> Vec<u8> {
    let header = format!(
        "ply\nformat binary_little_endian 1.0\ncomment avis {} export: {}\nelement vertex {}\n\
         property float x\nproperty float y\nproperty float z\n\
         property float nx\nproperty float ny\nproperty float nz\n\
         property float u\nproperty float v\n\
         element face {}\nproperty list uchar int vertex_indices\nend_header\n",
        env!("CARGO_PKG_VERSION"),
        o.name.replace(['\n', '\r'], " "),
        o.positions.len(),
        o.indices.len()
    );
    let mut out = Vec::with_capacity(header.len() + o.positions.len() * 32 + o.indices.len() * 13);
    out.extend_from_slice(header.as_bytes());
    for (k, p) in o.positions.iter().enumerate() {
        let n = o.normals.get(k).copied().unwrap_or(glam::Vec3::Y);
        let uv = o.uvs.get(k).copied().unwrap_or(glam::Vec2::ZERO);
        for v in [p.x, p.y, p.z, n.x, n.y, n.z, uv.x, uv.y] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    for t in &o.indices {
        out.push(3);
        for &i in t {
            out.extend_from_slice(&(i as i32).to_le_bytes());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::artifact::Aabb;
    use glam::{Mat4, Vec2, Vec3};

    /// The bytes after the header are the vertices (8 floats each) and the
    /// faces (a count and three ints each), in the header's order.
    #[test]
    fn vertices_and_faces_follow_the_header() {
        let o = PosedObject {
            name: "tri".into(),
            material: 0,
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y],
            normals: vec![Vec3::Z; 3],
            uvs: vec![Vec2::new(0.1, 0.2), Vec2::new(0.3, 0.4), Vec2::new(0.5, 0.6)],
            indices: vec![[0, 1, 2]],
            object_to_world: Mat4::IDENTITY,
            animated: false,
            two_sided: false,
            bounds: Aabb::EMPTY,
        };
        let b = binary(&o);
        let end = b.windows(11).position(|w| w == b"end_header\n").expect("a header") + 11;
        assert_eq!(b.len() - end, 3 * 32 + 13);
        let f = |k: usize| f32::from_le_bytes(b[end + 4 * k..end + 4 * k + 4].try_into().unwrap());
        assert_eq!([f(8), f(13), f(14), f(15)], [1.0, 1.0, 0.3, 0.4], "vertex 1: x, nz, u, v");
        assert_eq!(b[end + 96], 3);
        assert_eq!(i32::from_le_bytes(b[end + 105..end + 109].try_into().unwrap()), 2);
    }
}
