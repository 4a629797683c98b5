//! STL, ASCII and binary. STL stores three separate corners per facet; identical positions
//! are welded so that the mesh is indexed (and smooth normals can be computed).

use std::collections::HashMap;
use std::path::Path;

use glam::Vec3;

use super::{finish, read_file, Mesh};
use crate::error::{Error, Result};

/// Loads an STL file. A file whose size is exactly `84 + 50 n` for the facet count `n` in its
/// header is binary (even if it starts with `solid`, as some exporters write); otherwise a
/// file starting with `solid` is ASCII.
pub(crate) fn load_stl(path: &Path) -> Result<Mesh> {
    let bytes = read_file(path)?;
    parse_stl(&bytes, path)
}

/// Parses the bytes of a STL file; `path` names it in messages.
pub(crate) fn parse_stl(bytes: &[u8], path: &Path) -> Result<Mesh> {
    if bytes.is_empty() {
        return Err(Error::mesh(path, 0, "empty file"));
    }
    let binary_size =
        (bytes.len() >= 84).then(|| 84 + 50 * u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64);
    // Binary files may start with "solid" too; a text file has no control bytes.
    let head = &bytes[..bytes.len().min(512)];
    let looks_ascii = bytes.trim_ascii_start().starts_with(b"solid")
        && head.iter().all(|&b| b.is_ascii_graphic() || b.is_ascii_whitespace());
    if binary_size == Some(bytes.len() as u64) || !looks_ascii {
        load_binary(path, bytes)
    } else {
        load_ascii(path, bytes)
    }
}

/// Welds corners with bit-identical positions (after folding -0 into +0).
#[derive(Default)]
struct Welder {
    map: HashMap<[u32; 3], u32>,
    mesh: Mesh,
}

impl Welder {
    fn vertex(&mut self, p: Vec3) -> u32 {
        let p = p + Vec3::ZERO; // -0.0 + 0.0 = +0.0
        let key = p.to_array().map(f32::to_bits);
        let next = self.mesh.positions.len() as u32;
        let i = *self.map.entry(key).or_insert(next);
        if i == next {
            self.mesh.positions.push(p);
        }
        i
    }

    fn facet(&mut self, c: [Vec3; 3]) {
        let t = c.map(|p| self.vertex(p));
        if t[0] != t[1] && t[1] != t[2] && t[0] != t[2] {
            self.mesh.triangles.push(t);
        }
    }
}

fn load_binary(path: &Path, bytes: &[u8]) -> Result<Mesh> {
    if bytes.len() < 84 {
        return Err(Error::mesh(
            path,
            0,
            format!("binary STL truncated: {} bytes, the header alone is 84", bytes.len()),
        ));
    }
    let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as u64;
    let need = 84 + 50 * n;
    if (bytes.len() as u64) < need {
        return Err(Error::mesh(
            path,
            0,
            format!("binary STL truncated: header promises {n} facets ({need} bytes), file has {}", bytes.len()),
        ));
    }
    let mut w = Welder::default();
    w.mesh.triangles.reserve(n as usize);
    let f = |o: usize| f32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
    for k in 0..n as usize {
        let o = 84 + 50 * k + 12; // skip the facet normal
        let c = [0, 1, 2].map(|j| Vec3::new(f(o + 12 * j), f(o + 12 * j + 4), f(o + 12 * j + 8)));
        if c.iter().any(|p| !p.is_finite()) {
            return Err(Error::mesh(path, 0, format!("facet {k} has a non-finite coordinate")));
        }
        w.facet(c);
    }
    finish(w.mesh, path, false)
}

fn load_ascii(path: &Path, bytes: &[u8]) -> Result<Mesh> {
    let text = String::from_utf8_lossy(bytes);
    let mut w = Welder::default();
    let mut corners: Vec<Vec3> = Vec::with_capacity(3);
    let mut in_loop = false;
    for (i, line) in text.lines().enumerate() {
        let lineno = i + 1;
        let mut tok = line.split_ascii_whitespace();
        match tok.next() {
            Some("outer") => {
                in_loop = true;
                corners.clear();
            }
            Some("vertex") => {
                if !in_loop {
                    return Err(Error::mesh(path, lineno, "vertex outside an outer loop"));
                }
                let v: Vec<f32> = tok.take(3).filter_map(|s| s.parse().ok()).collect();
                if v.len() != 3 || v.iter().any(|x| !x.is_finite()) {
                    return Err(Error::mesh(path, lineno, "a vertex needs three finite numbers"));
                }
                corners.push(Vec3::new(v[0], v[1], v[2]));
            }
            Some("endloop") => {
                if corners.len() < 3 {
                    return Err(Error::mesh(path, lineno, format!("a facet loop with {} vertices", corners.len())));
                }
                // Facets are triangles; a rare polygon loop is fanned.
                for j in 1..corners.len() - 1 {
                    w.facet([corners[0], corners[j], corners[j + 1]]);
                }
                in_loop = false;
            }
            _ => {}
        }
    }
    if in_loop {
        return Err(Error::mesh(path, 0, "file ends inside a facet (truncated?)"));
    }
    finish(w.mesh, path, false)
}
