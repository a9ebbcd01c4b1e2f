//! Mesh loading: OBJ (`tobj`), PLY (`ply-rs-bw`; ASCII and binary; glTF is
//! in [`super::gltf`]), plus the normal
//! rules of ARCHITECTURE §2: the file's vertex normals; none → area-weighted
//! smooth normals (welded by position, so UV seams do not crease);
//! `face_normals` → flat.

use crate::artifact::Mesh;
use crate::scene::error::SceneError;
use glam::{Vec2, Vec3};
use std::collections::HashMap;

/// Checks indices and finiteness; names the file and the first bad face.
pub fn validate(mesh: &Mesh, file: &str) -> Result<(), SceneError> {
    let n = mesh.positions.len() as u32;
    if mesh.indices.is_empty() {
        return Err(SceneError::file(file, "the mesh has no triangles"));
    }
    for (f, tri) in mesh.indices.iter().enumerate() {
        if let Some(&bad) = tri.iter().find(|&&i| i >= n) {
            return Err(SceneError::file(
                file,
                format!("face {f} refers to vertex {bad}, but the mesh has only {n} vertices (bad mesh index)"),
            ));
        }
    }
    if let Some(i) = mesh.positions.iter().position(|p| !p.is_finite()) {
        return Err(SceneError::file(file, format!("vertex {i} has a non-finite position")));
    }
    Ok(())
}

/// Area-weighted vertex normals; vertices at the same position share one.
pub fn smooth_normals(positions: &[Vec3], indices: &[[u32; 3]]) -> Vec<Vec3> {
    let key = |p: Vec3| (p.x.to_bits(), p.y.to_bits(), p.z.to_bits());
    let mut acc: HashMap<(u32, u32, u32), Vec3> = HashMap::new();
    for t in indices {
        let [a, b, c] = t.map(|i| positions[i as usize]);
        // |(b − a) × (c − a)| = twice the area: the cross product is already area-weighted.
        let n = (b - a).cross(c - a);
        for p in [a, b, c] {
            *acc.entry(key(p)).or_insert(Vec3::ZERO) += n;
        }
    }
    positions.iter().map(|&p| acc.get(&key(p)).and_then(|n| n.try_normalize()).unwrap_or(Vec3::Y)).collect()
}

/// Splits every triangle into its own three vertices with the face normal.
pub fn flatten(mesh: &mut Mesh) {
    let mut positions = Vec::with_capacity(mesh.indices.len() * 3);
    let mut normals = Vec::with_capacity(mesh.indices.len() * 3);
    let mut uvs = Vec::new();
    for t in &mesh.indices {
        let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
        let n = (b - a).cross(c - a).try_normalize().unwrap_or(Vec3::Y);
        for &i in t {
            positions.push(mesh.positions[i as usize]);
            normals.push(n);
            if !mesh.uvs.is_empty() {
                uvs.push(mesh.uvs[i as usize]);
            }
        }
    }
    mesh.indices = (0..mesh.indices.len() as u32).map(|f| [3 * f, 3 * f + 1, 3 * f + 2]).collect();
    mesh.positions = positions;
    mesh.normals = normals;
    mesh.uvs = uvs;
}

/// Loads an OBJ from bytes, all models merged into one mesh, materials ignored.
pub fn load_obj(bytes: &[u8], file: &str) -> Result<Mesh, SceneError> {
    let (mut meshes, _) = load_obj_with(bytes, file, &|_| None)?;
    Ok(meshes.remove(0))
}

/// An OBJ's meshes and its `.mtl` materials: with materials, one mesh per
/// model (`o`/`g` group) carrying its material's index into the returned
/// list; without, one mesh of all models. `read_mtl` reads a `mtllib`
/// (relative to the OBJ); a library that cannot be read is a warning, not
/// an error (the objects then take the scene's or the default material).
pub fn load_obj_with(
    bytes: &[u8],
    file: &str,
    read_mtl: &dyn Fn(&str) -> Option<Vec<u8>>,
) -> Result<(Vec<Mesh>, Vec<tobj::Material>), SceneError> {
    check_obj_indices(bytes, file)?;
    let opts = tobj::LoadOptions { triangulate: true, single_index: true, ignore_points: true, ignore_lines: true };
    let mut reader = std::io::BufReader::new(bytes);
    let (models, materials) = tobj::load_obj_buf(&mut reader, &opts, |p| {
        let rel = p.to_string_lossy();
        let bytes = read_mtl(&rel).ok_or(tobj::LoadError::OpenFileFailed)?;
        tobj::load_mtl_buf(&mut std::io::BufReader::new(&bytes[..]))
    })
    .map_err(|e| SceneError::file(file, format!("cannot parse OBJ: {e}")))?;
    let materials = match materials {
        Ok(m) => m,
        Err(tobj::LoadError::OpenFileFailed) if bytes.windows(6).any(|w| w == b"mtllib") => {
            tracing::warn!("{file}: its mtllib cannot be read: its objects take the scene's or the default material");
            vec![]
        }
        Err(_) => vec![],
    };
    let split = !materials.is_empty() && models.iter().any(|m| m.mesh.material_id.is_some());
    let groups: Vec<Vec<&tobj::Model>> =
        if split { models.iter().map(|m| vec![m]).collect() } else { vec![models.iter().collect()] };
    let mut meshes = Vec::new();
    for group in &groups {
        let name = if split { format!("{file}#{}", group[0].name) } else { file.to_string() };
        let mut mesh = Mesh {
            name,
            positions: vec![],
            normals: vec![],
            uvs: vec![],
            indices: vec![],
            material: None,
            deform: None,
        };
        let mut all_have_normals = true;
        let mut all_have_uvs = true;
        for m in group {
            let m = &m.mesh;
            let base = mesh.positions.len() as u32;
            let count = m.positions.len() / 3;
            mesh.positions.extend(m.positions.chunks_exact(3).map(|p| Vec3::new(p[0], p[1], p[2])));
            if m.normals.len() == m.positions.len() {
                mesh.normals
                    .extend(m.normals.chunks_exact(3).map(|n| Vec3::new(n[0], n[1], n[2]).normalize_or(Vec3::Y)));
            } else {
                all_have_normals = false;
            }
            if m.texcoords.len() / 2 == count {
                // OBJ's v points up; avis textures have row 0 (v = 0) at the top.
                mesh.uvs.extend(m.texcoords.chunks_exact(2).map(|t| Vec2::new(t[0], 1.0 - t[1])));
            } else {
                all_have_uvs = false;
            }
            for t in m.indices.chunks_exact(3) {
                mesh.indices.push([t[0] + base, t[1] + base, t[2] + base]);
            }
        }
        if split {
            mesh.material = group[0].mesh.material_id.filter(|&i| i < materials.len()).map(|i| i as u32);
        }
        if !all_have_uvs {
            mesh.uvs.clear();
        }
        if mesh.indices.is_empty() && split && groups.len() > 1 {
            continue; // a group of points or lines only
        }
        validate(&mesh, file)?;
        if !all_have_normals {
            mesh.normals = smooth_normals(&mesh.positions, &mesh.indices);
        }
        meshes.push(mesh);
    }
    if meshes.is_empty() {
        return Err(SceneError::file(file, "the mesh has no triangles"));
    }
    Ok((meshes, materials))
}

/// Rejects a face (or line, point) index that names no element: 0, past
/// the file's line count, or a relative (negative) one reaching before the
/// first `v`, `vt` or `vn` read so far. tobj resolves such indices with
/// unchecked arithmetic (`len - 3` with no texture coordinates yet, then
/// `vt * 2 + 1`), which overflows: a panic in debug builds, a wrapped index
/// in release.
fn check_obj_indices(bytes: &[u8], file: &str) -> Result<(), SceneError> {
    let text = String::from_utf8_lossy(bytes);
    let lines = text.lines().count() as u64 + 1;
    let mut seen = [0u64; 3]; // v, vt, vn so far
    for (n, line) in text.lines().enumerate() {
        let mut tokens = line.split_whitespace();
        match tokens.next() {
            Some("v") => seen[0] += 1,
            Some("vt") => seen[1] += 1,
            Some("vn") => seen[2] += 1,
            Some("f" | "l" | "p") => {
                for t in tokens {
                    for (kind, part) in t.split('/').enumerate().take(3) {
                        if part.is_empty() {
                            continue;
                        }
                        let ok = part.parse::<i64>().is_ok_and(|i| {
                            i != 0 && i.unsigned_abs() <= lines && (i > 0 || i.unsigned_abs() <= seen[kind])
                        });
                        if !ok {
                            let what = ["vertex", "texture coordinate", "normal"][kind];
                            return Err(SceneError::file(
                                file,
                                format!("line {}: {what} index `{part}` names no {what} of the file", n + 1),
                            ));
                        }
                    }
                }
            }
            _ => {}
        }
    }
    Ok(())
}

/// A PLY property as f64 (None for a list).
fn ply_scalar(p: &ply_rs_bw::ply::Property) -> Option<f64> {
    use ply_rs_bw::ply::Property as P;
    Some(match p {
        P::Char(v) => *v as f64,
        P::UChar(v) => *v as f64,
        P::Short(v) => *v as f64,
        P::UShort(v) => *v as f64,
        P::Int(v) => *v as f64,
        P::UInt(v) => *v as f64,
        P::Float(v) => *v as f64,
        P::Double(v) => *v,
        _ => return None,
    })
}

/// A PLY list property as indices (None for a scalar or a negative index).
fn ply_list(p: &ply_rs_bw::ply::Property) -> Option<Vec<u32>> {
    use ply_rs_bw::ply::Property as P;
    fn all<T: Copy + TryInto<u32>>(v: &[T]) -> Option<Vec<u32>> {
        v.iter().map(|&x| x.try_into().ok()).collect()
    }
    match p {
        P::ListChar(v) => all(v),
        P::ListUChar(v) => all(v),
        P::ListShort(v) => all(v),
        P::ListUShort(v) => all(v),
        P::ListInt(v) => all(v),
        P::ListUInt(v) => all(v),
        _ => None,
    }
}

/// Loads a PLY (ASCII or binary) from bytes: `vertex` with x, y, z and
/// optional nx, ny, nz and u, v (or s, t; v up, as OBJ's), `face` with
/// `vertex_indices` (or `vertex_index`) lists, polygons split as fans.
/// Without normals the mesh gets smooth ones, as an OBJ does.
pub fn load_ply(bytes: &[u8], file: &str) -> Result<Mesh, SceneError> {
    use ply_rs_bw::ply::DefaultElement;
    let parser = ply_rs_bw::parser::Parser::<DefaultElement>::new();
    let ply = parser
        .read_ply(&mut std::io::Cursor::new(bytes))
        .map_err(|e| SceneError::file(file, format!("cannot parse PLY: {e}")))?;
    let vertices =
        ply.payload.get("vertex").ok_or_else(|| SceneError::file(file, "the PLY has no `vertex` element"))?;
    let faces = ply.payload.get("face").ok_or_else(|| SceneError::file(file, "the PLY has no `face` element"))?;
    let get = |e: &DefaultElement, k: &str| e.get(k).and_then(ply_scalar);
    let mut positions = Vec::with_capacity(vertices.len());
    for (i, v) in vertices.iter().enumerate() {
        let (Some(x), Some(y), Some(z)) = (get(v, "x"), get(v, "y"), get(v, "z")) else {
            return Err(SceneError::file(file, format!("vertex {i} has no x, y and z")));
        };
        positions.push(Vec3::new(x as f32, y as f32, z as f32));
    }
    let normals: Option<Vec<Vec3>> = vertices
        .iter()
        .map(|v| {
            Some(Vec3::new(get(v, "nx")? as f32, get(v, "ny")? as f32, get(v, "nz")? as f32).normalize_or(Vec3::Y))
        })
        .collect();
    let uv_keys = [("u", "v"), ("s", "t"), ("texture_u", "texture_v")];
    let uvs: Vec<Vec2> = uv_keys
        .iter()
        .find_map(|(ku, kv)| {
            vertices
                .iter()
                .map(|v| Some(Vec2::new(get(v, ku)? as f32, 1.0 - get(v, kv)? as f32)))
                .collect::<Option<Vec<_>>>()
        })
        .unwrap_or_default();
    let mut indices = Vec::new();
    for (f, face) in faces.iter().enumerate() {
        let list =
            face.get("vertex_indices").or_else(|| face.get("vertex_index")).and_then(ply_list).ok_or_else(|| {
                SceneError::file(file, format!("face {f} has no vertex_indices list of non-negative integers"))
            })?;
        if list.len() < 3 {
            return Err(SceneError::file(
                file,
                format!("face {f} has {} vertices: a face needs at least 3", list.len()),
            ));
        }
        for k in 1..list.len() - 1 {
            indices.push([list[0], list[k], list[k + 1]]);
        }
    }
    let mut mesh =
        Mesh { name: file.to_string(), positions, normals: vec![], uvs, indices, material: None, deform: None };
    validate(&mesh, file)?;
    mesh.normals = match normals {
        Some(n) if !n.is_empty() => n,
        _ => smooth_normals(&mesh.positions, &mesh.indices),
    };
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smooth_normals_are_area_weighted() {
        // Two triangles sharing vertex 0: a big one facing +Z, a small one facing +X.
        let p = vec![
            Vec3::ZERO,
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 2.0, 0.0),
            Vec3::new(0.0, 0.1, 0.0),
            Vec3::new(0.0, 0.0, 0.1),
        ];
        let n = smooth_normals(&p, &[[0, 1, 2], [0, 3, 4]]);
        let expected = (Vec3::new(0.0, 0.0, 4.0) + Vec3::new(0.01, 0.0, 0.0)).normalize();
        assert!((n[0] - expected).length() < 1e-6);
    }

    #[test]
    fn bad_index_names_the_face() {
        let obj = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\n";
        let err = load_obj(obj, "bad.obj").unwrap_err();
        assert!(err.to_string().contains("bad.obj"), "{err}");
    }
}
