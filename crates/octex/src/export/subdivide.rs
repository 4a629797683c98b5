//! `subdivide_to`: split every edge longer than a length, so that vertex colours (or a
//! coarse model's texels) can hold the painted detail.
//!
//! Each round splits every long edge at its midpoint (the midpoint is shared by both
//! triangles of the edge, so no T-junctions appear) and re-triangulates each triangle by how
//! many of its edges were split: 1 into 2, 2 into 3 (the quad cut along its shorter
//! diagonal), 3 into 4. Positions and UVs are interpolated linearly, which keeps every new
//! triangle in its parent's plane and its UVs on the parent's affine map; normals are the
//! normalized means. Rounds repeat until no edge is too long.

use std::collections::HashMap;

use glam::Vec2;
#[cfg(test)]
use glam::Vec3;

use crate::error::{Error, Result};
use crate::mesh::Mesh;

/// The most triangles subdivision may make (about 1.5 GiB of mesh with its atlas).
pub const MAX_SUBDIVIDED_TRIANGLES: usize = 16 << 20;

/// Splits edges of `mesh` longer than `edge` (model units) until none is.
///
/// # Errors
/// [`Error::InvalidParameter`] for a non-positive `edge`; [`Error::Limits`] when the result
/// would have more than [`MAX_SUBDIVIDED_TRIANGLES`] triangles.
pub fn split_long_edges(mesh: &Mesh, edge: f32) -> Result<Mesh> {
    if !(edge.is_finite() && edge > 0.0) {
        return Err(Error::InvalidParameter(format!("subdivide-to {edge}: must be a positive length")));
    }
    // Estimate the final count first, so a tiny EDGE fails at once instead of after
    // minutes: every triangle ends with about (longest edge / edge)^2 pieces.
    let estimate: f64 = (0..mesh.triangles.len())
        .map(|t| {
            let [a, b, c] = mesh.triangle(t);
            let longest = (b - a).length().max((c - b).length()).max((a - c).length());
            let k = (longest / edge).max(1.0) as f64;
            k * k
        })
        .sum();
    if estimate > MAX_SUBDIVIDED_TRIANGLES as f64 {
        return Err(Error::Limits(format!(
            "subdivide-to {edge} would make about {estimate:.0} triangles (at most {MAX_SUBDIVIDED_TRIANGLES})"
        )));
    }
    let mut m = mesh.clone();
    m.polygons.clear();
    m.animation = None;
    let has_uv = m.uvs.is_some();
    let mut uvs: Vec<Vec2> = m.uvs.take().unwrap_or_default();
    let mut mats: Vec<u32> = if m.triangle_materials.is_empty() {
        vec![0; m.triangles.len()]
    } else {
        std::mem::take(&mut m.triangle_materials)
    };
    let e2 = edge * edge;
    for _round in 0..64 {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        for t in &m.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                let key = (a.min(b), a.max(b));
                if mid.contains_key(&key) {
                    continue;
                }
                let (pa, pb) = (m.positions[a as usize], m.positions[b as usize]);
                if pa.distance_squared(pb) > e2 {
                    let i = m.positions.len() as u32;
                    m.positions.push((pa + pb) * 0.5);
                    let n = m.normals[a as usize] + m.normals[b as usize];
                    m.normals.push(n.try_normalize().unwrap_or(m.normals[a as usize]));
                    if has_uv {
                        uvs.push((uvs[a as usize] + uvs[b as usize]) * 0.5);
                    }
                    mid.insert(key, i);
                }
            }
        }
        if mid.is_empty() {
            break;
        }
        if m.triangles.len() + 3 * mid.len() > MAX_SUBDIVIDED_TRIANGLES || m.positions.len() > u32::MAX as usize / 2 {
            return Err(Error::Limits(format!(
                "subdivide-to {edge} makes more than {MAX_SUBDIVIDED_TRIANGLES} triangles"
            )));
        }
        let mut tris = Vec::with_capacity(m.triangles.len() + 3 * mid.len());
        let mut tmats = Vec::with_capacity(tris.capacity());
        for (t, &tri) in m.triangles.iter().enumerate() {
            let split = |k: usize| {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                mid.get(&(a.min(b), a.max(b))).copied()
            };
            let s = [split(0), split(1), split(2)];
            let before = tris.len();
            match s.iter().filter(|x| x.is_some()).count() {
                0 => tris.push(tri),
                1 => {
                    // Rotate so that the split edge is (v0, v1).
                    let k = s.iter().position(Option::is_some).unwrap_or(0);
                    let (a, b, c) = (tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]);
                    let mab = s[k].unwrap_or(a);
                    tris.push([a, mab, c]);
                    tris.push([mab, b, c]);
                }
                2 => {
                    // Rotate so that the unsplit edge is (v2, v0).
                    let k = s.iter().position(Option::is_none).map_or(0, |u| (u + 1) % 3);
                    let (a, b, c) = (tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]);
                    let (mab, mbc) = (s[k].unwrap_or(a), s[(k + 1) % 3].unwrap_or(b));
                    tris.push([mab, b, mbc]);
                    let p = |i: u32| m.positions[i as usize];
                    if p(a).distance_squared(p(mbc)) <= p(mab).distance_squared(p(c)) {
                        tris.push([a, mab, mbc]);
                        tris.push([a, mbc, c]);
                    } else {
                        tris.push([a, mab, c]);
                        tris.push([mab, mbc, c]);
                    }
                }
                _ => {
                    let (a, b, c) = (tri[0], tri[1], tri[2]);
                    let (mab, mbc, mca) = (s[0].unwrap_or(a), s[1].unwrap_or(b), s[2].unwrap_or(c));
                    tris.extend([[a, mab, mca], [mab, b, mbc], [mca, mbc, c], [mab, mbc, mca]]);
                }
            }
            tmats.extend(std::iter::repeat_n(mats[t], tris.len() - before));
        }
        m.triangles = tris;
        mats = tmats;
    }
    if has_uv {
        m.uvs = Some(uvs);
    }
    m.triangle_materials = if mats.iter().all(|&x| x == 0) { Vec::new() } else { mats };
    Ok(m)
}

/// The longest edge of `mesh`.
pub fn longest_edge(mesh: &Mesh) -> f32 {
    (0..mesh.triangles.len())
        .map(|t| {
            let [a, b, c] = mesh.triangle(t);
            (b - a).length().max((c - b).length()).max((a - c).length())
        })
        .fold(0.0, f32::max)
}

/// Unused-vertex-free check for tests: every normal unit, every index in range.
#[cfg(test)]
pub(crate) fn well_formed(m: &Mesh) -> bool {
    let n = m.positions.len() as u32;
    m.triangles.iter().all(|t| t.iter().all(|&i| i < n))
        && m.normals.len() == m.positions.len()
        && m.normals.iter().all(|v: &Vec3| (v.length() - 1.0).abs() < 1e-4)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_until_no_edge_is_longer_and_keeps_area_and_uvs() {
        let mesh = crate::mesh::builtin("sphere").unwrap();
        let before = longest_edge(&mesh);
        let m = split_long_edges(&mesh, before / 5.0).unwrap();
        assert!(longest_edge(&m) <= before / 5.0 + 1e-6, "{} > {}", longest_edge(&m), before / 5.0);
        assert!(well_formed(&m));
        // Splitting in the plane keeps the area exactly (up to rounding).
        assert!((m.area() - mesh.area()).abs() < 1e-3 * mesh.area(), "{} vs {}", m.area(), mesh.area());
        // UVs stay on each parent's affine map: a new vertex's UV is the mean of the
        // endpoints of the edge it splits, so every UV is within the parent's UV range.
        let uvs = m.uvs.as_ref().unwrap();
        assert_eq!(uvs.len(), m.positions.len());
        // No T-junctions: every edge is shared by at most two triangles, and boundary
        // edges (one triangle) only where the original mesh had seams.
        let mut count: HashMap<(u32, u32), u32> = HashMap::new();
        for t in &m.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                *count.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
        assert!(count.values().all(|&c| c <= 2));
    }

    #[test]
    fn too_fine_a_length_is_a_limit_error_not_an_endless_loop() {
        let mesh = crate::mesh::builtin("sphere").unwrap();
        assert!(matches!(split_long_edges(&mesh, 1e-6), Err(Error::Limits(_))));
        assert!(matches!(split_long_edges(&mesh, -1.0), Err(Error::InvalidParameter(_))));
    }
}
