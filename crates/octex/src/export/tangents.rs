//! MikkTSpace tangents (the tangent space glTF's normal maps are defined in), computed with
//! [`bevy_mikktspace`], a safe Rust port that matches the reference C implementation.
//!
//! MikkTSpace gives a tangent per triangle corner; vertices whose corners disagree are
//! split, so the per-vertex `TANGENT` attribute glTF stores reproduces them exactly.

use std::collections::HashMap;

use glam::{Vec2, Vec3};

use super::atlas::Primitive;

struct Geometry<'a> {
    p: &'a Primitive,
    out: Vec<[f32; 4]>,
}

impl bevy_mikktspace::Geometry for Geometry<'_> {
    fn num_faces(&self) -> usize {
        self.p.indices.len() / 3
    }
    fn num_vertices_of_face(&self, _face: usize) -> usize {
        3
    }
    fn position(&self, face: usize, vert: usize) -> [f32; 3] {
        self.p.positions[self.p.indices[3 * face + vert] as usize].to_array()
    }
    fn normal(&self, face: usize, vert: usize) -> [f32; 3] {
        self.p.normals[self.p.indices[3 * face + vert] as usize].to_array()
    }
    fn tex_coord(&self, face: usize, vert: usize) -> [f32; 2] {
        // Our v runs up the image, as in the tools MikkTSpace normal maps are baked by.
        self.p.uvs[self.p.indices[3 * face + vert] as usize].to_array()
    }
    fn set_tangent(&mut self, ts: Option<bevy_mikktspace::TangentSpace>, face: usize, vert: usize) {
        if let Some(ts) = ts {
            self.out[3 * face + vert] = ts.tangent_encoded();
        }
    }
}

/// A unit vector perpendicular to `n`.
fn any_perpendicular(n: Vec3) -> Vec3 {
    n.any_orthonormal_vector()
}

/// Computes MikkTSpace tangents for `p` and stores them per vertex, splitting vertices
/// whose corners got different tangents. Corners MikkTSpace leaves undefined (degenerate
/// triangles) get a unit tangent perpendicular to their normal, so every `TANGENT` is valid.
pub fn add_tangents(p: &mut Primitive) {
    let corner = {
        let mut g = Geometry { p: &*p, out: vec![[0.0; 4]; p.indices.len()] };
        // Errors only for meshes with no faces; tangents then stay as initialized.
        let _ = bevy_mikktspace::generate_tangents(&mut g);
        g.out
    };
    let mut tangents: Vec<[f32; 4]> = vec![[f32::NAN; 4]; p.positions.len()];
    let mut split: HashMap<(u32, [u32; 4]), u32> = HashMap::new();
    for (c, &v) in p.indices.clone().iter().enumerate() {
        let n = p.normals[v as usize];
        let t = Vec3::new(corner[c][0], corner[c][1], corner[c][2]);
        // Orthonormalize against the vertex normal (MikkTSpace's tangent is already close).
        let t = (t - n * n.dot(t)).try_normalize().unwrap_or_else(|| any_perpendicular(n));
        let w = if corner[c][3] < 0.0 { -1.0 } else { 1.0 };
        let tv = [t.x, t.y, t.z, w];
        let cur = tangents[v as usize];
        if cur[0].is_nan() {
            tangents[v as usize] = tv;
        } else if cur != tv {
            let key = (v, tv.map(f32::to_bits));
            let nv = *split.entry(key).or_insert_with(|| {
                p.positions.push(p.positions[v as usize]);
                p.normals.push(p.normals[v as usize]);
                p.uvs.push(p.uvs[v as usize]);
                tangents.push(tv);
                p.positions.len() as u32 - 1
            });
            p.indices[c] = nv;
        }
    }
    for (i, t) in tangents.iter_mut().enumerate() {
        if t[0].is_nan() {
            let a = any_perpendicular(p.normals[i]);
            *t = [a.x, a.y, a.z, 1.0];
        }
    }
    p.tangents = tangents;
}

/// The tangent frame a glTF viewer builds at barycentric `b` of triangle `tri` of `p`:
/// interpolated normal and tangent, normalized, and the bitangent
/// `w * cross(normal, tangent)`, normalized (as three.js and the glTF sample viewer do).
pub fn frame_at(p: &Primitive, tri: usize, b: Vec3) -> (Vec3, Vec3, Vec3) {
    let i = [p.indices[3 * tri] as usize, p.indices[3 * tri + 1] as usize, p.indices[3 * tri + 2] as usize];
    let n = (p.normals[i[0]] * b.x + p.normals[i[1]] * b.y + p.normals[i[2]] * b.z).normalize_or_zero();
    let tv = |k: usize| Vec3::new(p.tangents[i[k]][0], p.tangents[i[k]][1], p.tangents[i[k]][2]);
    let t = (tv(0) * b.x + tv(1) * b.y + tv(2) * b.z).normalize_or_zero();
    let w = p.tangents[i[0]][3];
    let bt = (n.cross(t) * w).normalize_or_zero();
    (t, bt, n)
}

/// The UV gradient directions on triangle `tri` of `p`: the model-space directions in which
/// `u` and `v` grow (for tests of the tangent convention).
pub fn uv_directions(p: &Primitive, tri: usize) -> (Vec3, Vec3) {
    let i = [p.indices[3 * tri] as usize, p.indices[3 * tri + 1] as usize, p.indices[3 * tri + 2] as usize];
    let (e1, e2) = (p.positions[i[1]] - p.positions[i[0]], p.positions[i[2]] - p.positions[i[0]]);
    let (d1, d2): (Vec2, Vec2) = (p.uvs[i[1]] - p.uvs[i[0]], p.uvs[i[2]] - p.uvs[i[0]]);
    let r = d1.x * d2.y - d2.x * d1.y;
    if r.abs() < 1e-20 {
        return (Vec3::ZERO, Vec3::ZERO);
    }
    ((e1 * d2.y - e2 * d1.y) / r, (e2 * d1.x - e1 * d2.x) / r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::export::atlas::{build_primitives, model_atlas, PrimitiveSplit};

    #[test]
    fn tangents_follow_u_and_bitangents_follow_v() {
        let mesh = crate::mesh::builtin("sphere").unwrap();
        let atlas = model_atlas(&mesh, 64).unwrap();
        let mut prims = build_primitives(&atlas, PrimitiveSplit::PerSet);
        let p = &mut prims[0];
        add_tangents(p);
        assert_eq!(p.tangents.len(), p.positions.len());
        let mut checked = 0;
        for tri in 0..p.indices.len() / 3 {
            let (du, dv) = uv_directions(p, tri);
            if du.length() < 1e-6 || dv.length() < 1e-6 {
                continue;
            }
            let (t, b, n) = frame_at(p, tri, Vec3::splat(1.0 / 3.0));
            if n.length() < 0.5 {
                continue;
            }
            // Away from the poles the frame agrees with the UV directions.
            if n.y.abs() < 0.8 {
                assert!(t.dot(du.normalize()) > 0.9, "tangent along +u: {t} vs {du}");
                assert!(b.dot(dv.normalize()) > 0.9, "bitangent along +v: {b} vs {dv}");
                checked += 1;
            }
        }
        assert!(checked > 100, "{checked}");
        for t in &p.tangents {
            let l = Vec3::new(t[0], t[1], t[2]).length();
            assert!((l - 1.0).abs() < 1e-5 && t[3].abs() == 1.0);
        }
    }
}
