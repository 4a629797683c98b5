//! Object File Format (`OFF`, and the `COFF`, `NOFF`, `CNOFF`, `STOFF` variants), ASCII.

use std::path::Path;

use glam::{Vec2, Vec3};

use super::{finish, read_file, triangulate, Mesh};
use crate::error::{Error, Result};

/// Loads an ASCII OFF file. Comments (`#` to the end of the line) and blank lines are
/// skipped; per-vertex colours and per-face colours are ignored.
pub(crate) fn load_off(path: &Path) -> Result<Mesh> {
    let bytes = read_file(path)?;
    parse_off(&bytes, path)
}

/// Parses the bytes of a OFF file; `path` names it in messages.
pub(crate) fn parse_off(bytes: &[u8], path: &Path) -> Result<Mesh> {
    let text = String::from_utf8_lossy(bytes);
    let err = |line: usize, reason: String| Error::mesh(path, line, reason);
    // Meaningful lines with their 1-based numbers, comments removed.
    let mut lines = text.lines().enumerate().filter_map(|(i, l)| {
        let l = l.split('#').next().unwrap_or("").trim();
        (!l.is_empty()).then_some((i + 1, l))
    });
    let Some((hl, header)) = lines.next() else {
        return Err(err(0, "empty file (expected an OFF header)".into()));
    };
    let mut htok = header.split_ascii_whitespace();
    let magic = htok.next().unwrap_or("");
    let Some(kind) = magic.strip_suffix("OFF") else {
        return Err(err(hl, format!("not an OFF file: header is {magic:?}")));
    };
    let (mut st, mut c, mut n) = (false, false, false);
    let mut k = kind;
    for (flag, pre) in [(&mut st, "ST"), (&mut c, "C"), (&mut n, "N")] {
        if let Some(r) = k.strip_prefix(pre) {
            *flag = true;
            k = r;
        }
    }
    if !k.is_empty() {
        return Err(Error::Unsupported(format!("{}: OFF variant {magic:?}", path.display())));
    }
    if htok.clone().next() == Some("BINARY") {
        return Err(Error::Unsupported(format!("{}: binary OFF", path.display())));
    }
    // Counts may follow the keyword on the same line.
    let rest: Vec<&str> = htok.collect();
    let (cl, counts) = if rest.is_empty() {
        let (cl, l) = lines.next().ok_or_else(|| err(hl, "missing vertex/face counts".into()))?;
        (cl, l.split_ascii_whitespace().collect::<Vec<_>>())
    } else {
        (hl, rest)
    };
    let count = |i: usize| -> Result<usize> {
        counts
            .get(i)
            .and_then(|s| s.parse::<usize>().ok())
            .ok_or_else(|| err(cl, "expected counts: vertices faces edges".into()))
    };
    let (nv, nf) = (count(0)?, count(1)?);
    // Every vertex and face takes at least two bytes ("0\n"): more than the file could hold
    // is a lie, refused before allocating.
    if nv.saturating_add(nf) > bytes.len() / 2 {
        return Err(err(
            cl,
            format!("counts ({nv} vertices, {nf} faces) exceed what a {}-byte file can hold", bytes.len()),
        ));
    }
    let mut mesh = Mesh { positions: Vec::with_capacity(nv), ..Mesh::default() };
    let mut uvs = Vec::new();
    for k in 0..nv {
        let (l, line) = lines.next().ok_or_else(|| err(0, format!("file ends after {k} of {nv} vertices")))?;
        let vals: Vec<f32> = line.split_ascii_whitespace().map_while(|s| s.parse::<f32>().ok()).collect();
        // x y z [nx ny nz] [r g b [a]] [s t]
        let need = 3 + if n { 3 } else { 0 } + if c { 3 } else { 0 } + if st { 2 } else { 0 };
        if vals.len() < need {
            return Err(err(l, format!("vertex {k}: expected {need} numbers, found {}", vals.len())));
        }
        mesh.positions.push(Vec3::new(vals[0], vals[1], vals[2]));
        if n {
            mesh.normals.push(Vec3::new(vals[3], vals[4], vals[5]));
        }
        if st {
            let at = vals.len() - 2;
            uvs.push(Vec2::new(vals[at], vals[at + 1]));
        }
    }
    let mut poly = Vec::new();
    for k in 0..nf {
        let (l, line) = lines.next().ok_or_else(|| err(0, format!("file ends after {k} of {nf} faces")))?;
        let mut tok = line.split_ascii_whitespace();
        let m: usize = tok
            .next()
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| err(l, format!("face {k}: expected a vertex count")))?;
        if m < 3 {
            return Err(err(l, format!("face {k} has {m} vertices (at least 3 needed)")));
        }
        poly.clear();
        for _ in 0..m {
            let i: usize = tok
                .next()
                .and_then(|s| s.parse().ok())
                .ok_or_else(|| err(l, format!("face {k}: expected {m} vertex indices")))?;
            if i >= nv {
                return Err(err(l, format!("face {k}: vertex index {i} is out of range ({nv} vertices)")));
            }
            poly.push(i as u32);
        }
        triangulate(&poly, &mesh.positions, &mut mesh.triangles);
        mesh.polygons.push(poly.clone());
    }
    if st {
        mesh.uvs = Some(uvs);
    }
    finish(mesh, path, n)
}
