//! Stanford PLY: ASCII, binary little-endian and binary big-endian.
//!
//! Vertex properties read: `x y z`, `nx ny nz`, and texture coordinates named `s t`, `u v`,
//! `texture_u texture_v` or `texture_s texture_t`. Faces: a list property named
//! `vertex_indices` or `vertex_index`. Other elements and properties are skipped.

use std::path::Path;

use glam::{Vec2, Vec3};

use super::{finish, read_file, triangulate, Mesh};
use crate::error::{Error, Result};

#[derive(Debug, Clone, Copy, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Scalar> {
        Some(match s {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
}

#[derive(Debug, Clone)]
struct Property {
    name: String,
    /// `Some(count type)` for a list property.
    list: Option<Scalar>,
    ty: Scalar,
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
    /// The header line declaring it.
    line: usize,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Encoding {
    Ascii,
    Little,
    Big,
}

/// Loads a PLY file.
pub(crate) fn load_ply(path: &Path) -> Result<Mesh> {
    let bytes = read_file(path)?;
    parse_ply(&bytes, path)
}

/// Parses the bytes of a PLY file; `path` names it in messages.
pub(crate) fn parse_ply(bytes: &[u8], path: &Path) -> Result<Mesh> {
    let err = |line: usize, reason: String| Error::mesh(path, line, reason);
    // Header: text lines up to "end_header".
    let mut pos = 0;
    let mut lineno = 0;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut header_warnings: Vec<String> = Vec::new();
    loop {
        let end = bytes[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .ok_or_else(|| err(lineno, "header does not end (no end_header line)".into()))?;
        let line = String::from_utf8_lossy(&bytes[pos..pos + end]).trim().to_string();
        pos += end + 1;
        lineno += 1;
        let mut tok = line.split_ascii_whitespace();
        let key = tok.next().unwrap_or("");
        if lineno == 1 {
            if key != "ply" {
                return Err(err(1, "not a PLY file (first line is not \"ply\")".into()));
            }
            continue;
        }
        match key {
            "format" => {
                encoding = Some(match tok.next() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary_little_endian") => Encoding::Little,
                    Some("binary_big_endian") => Encoding::Big,
                    other => return Err(err(lineno, format!("unknown format {other:?}"))),
                })
            }
            "element" => {
                let name = tok.next().unwrap_or("").to_string();
                let count = tok
                    .next()
                    .and_then(|s| s.parse::<usize>().ok())
                    .ok_or_else(|| err(lineno, format!("element {name:?} needs a count")))?;
                elements.push(Element { name, count, props: Vec::new(), line: lineno });
            }
            "property" => {
                let el = elements.last_mut().ok_or_else(|| err(lineno, "property before any element".into()))?;
                let t = tok.next().unwrap_or("");
                let prop = if t == "list" {
                    let ct = tok.next().and_then(Scalar::parse);
                    let it = tok.next().and_then(Scalar::parse);
                    match (ct, it, tok.next()) {
                        (Some(ct), Some(it), Some(name)) => Property { name: name.into(), list: Some(ct), ty: it },
                        _ => return Err(err(lineno, "malformed list property".into())),
                    }
                } else {
                    match (Scalar::parse(t), tok.next()) {
                        (Some(ty), Some(name)) => Property { name: name.into(), list: None, ty },
                        _ => return Err(err(lineno, format!("malformed property (type {t:?})"))),
                    }
                };
                el.props.push(prop);
            }
            "end_header" => break,
            "comment" | "obj_info" | "" => {}
            // Some old exporters wrote bare lines ("Created by ...") where `comment` belongs.
            // Nothing in the body depends on them: read them as comments, and say so.
            _ => header_warnings.push(format!(
                "{}:{lineno}: header line {line:?} is not a PLY keyword; read as a comment",
                path.display()
            )),
        }
    }
    let encoding = encoding.ok_or_else(|| err(lineno, "header has no format line".into()))?;
    let body = &bytes[pos..];
    // Refuse counts the body cannot hold before allocating anything.
    let mut min_total: u128 = 0;
    for el in &elements {
        let min_size: usize = match encoding {
            Encoding::Ascii => 2 * el.props.len().max(1),
            _ => el.props.iter().map(|p| p.list.map_or(p.ty.size(), |c| c.size())).sum(),
        };
        min_total += el.count as u128 * min_size as u128;
    }
    if min_total > body.len() as u128 {
        return Err(err(
            0,
            format!(
                "element counts need at least {min_total} bytes, the file body has {} (truncated or corrupt)",
                body.len()
            ),
        ));
    }

    let mut reader: Box<dyn ValueReader + '_> = match encoding {
        Encoding::Ascii => Box::new(AsciiReader { text: body, pos: 0, line: lineno }),
        e => Box::new(BinaryReader { data: body, pos: 0, big: e == Encoding::Big }),
    };
    let mut mesh = Mesh { warnings: header_warnings, ..Mesh::default() };
    let mut normals = Vec::new();
    let mut uvs = Vec::new();
    let mut has_normals = false;
    let mut has_uvs = false;
    let mut nverts = 0usize;
    let mut seen_vertex = false;
    let mut poly: Vec<u32> = Vec::new();
    let mut corner_uv: Vec<f32> = Vec::new();
    let mut wedge_uvs: Vec<Option<Vec2>> = Vec::new();
    let mut split: std::collections::HashMap<(u32, u32, u32), u32> = Default::default();
    for el in &elements {
        let find = |names: &[&str]| el.props.iter().position(|p| p.list.is_none() && names.contains(&p.name.as_str()));
        if el.name == "vertex" {
            seen_vertex = true;
            let xyz = [find(&["x"]), find(&["y"]), find(&["z"])];
            if xyz.iter().any(Option::is_none) {
                return Err(err(el.line, "vertex element lacks x, y or z".into()));
            }
            let nrm = [find(&["nx"]), find(&["ny"]), find(&["nz"])];
            has_normals = nrm.iter().all(Option::is_some);
            let uv = [find(&["s", "u", "texture_u", "texture_s"]), find(&["t", "v", "texture_v", "texture_t"])];
            has_uvs = uv.iter().all(Option::is_some);
            nverts = el.count;
            mesh.positions.reserve(el.count);
            let mut vals = vec![0f64; el.props.len()];
            for k in 0..el.count {
                for (j, p) in el.props.iter().enumerate() {
                    vals[j] = match p.list {
                        None => reader.scalar(p.ty),
                        // A list on a vertex: skip its items.
                        Some(ct) => reader
                            .count(ct)
                            .and_then(|n| (0..n).try_for_each(|_| reader.scalar(p.ty).map(|_| ())))
                            .map(|_| 0.0),
                    }
                    .map_err(|r| err(reader.line(), format!("vertex {k}: {r}")))?;
                }
                let g = |i: Option<usize>| vals[i.unwrap_or(0)] as f32;
                mesh.positions.push(Vec3::new(g(xyz[0]), g(xyz[1]), g(xyz[2])));
                if has_normals {
                    normals.push(Vec3::new(g(nrm[0]), g(nrm[1]), g(nrm[2])));
                }
                if has_uvs {
                    uvs.push(Vec2::new(g(uv[0]), g(uv[1])));
                }
            }
        } else if el.name == "face" {
            let vi = el
                .props
                .iter()
                .position(|p| p.list.is_some() && (p.name == "vertex_indices" || p.name == "vertex_index"));
            let Some(vi) = vi else {
                return Err(err(el.line, "face element has no vertex_indices list".into()));
            };
            if !seen_vertex {
                return Err(err(el.line, "face element before the vertex element".into()));
            }
            // Per-corner texture coordinates (MeshLab writes `list uchar float texcoord`).
            let tc = el.props.iter().position(|p| p.list.is_some() && p.name == "texcoord");
            mesh.triangles.reserve(el.count);
            for k in 0..el.count {
                corner_uv.clear();
                for (j, p) in el.props.iter().enumerate() {
                    let fail = |r: String, line: usize| err(line, format!("face {k}: {r}"));
                    match p.list {
                        None => {
                            reader.scalar(p.ty).map_err(|r| fail(r, reader.line()))?;
                        }
                        Some(ct) => {
                            let n = reader.count(ct).map_err(|r| fail(r, reader.line()))?;
                            if j == vi {
                                poly.clear();
                                for _ in 0..n {
                                    let i = reader.scalar(p.ty).map_err(|r| fail(r, reader.line()))?;
                                    if !(i >= 0.0 && (i as usize) < nverts) || i.fract() != 0.0 {
                                        return Err(fail(
                                            format!("vertex index {i} is out of range ({nverts} vertices)"),
                                            reader.line(),
                                        ));
                                    }
                                    poly.push(i as u32);
                                }
                                if n < 3 {
                                    return Err(fail(format!("a face with {n} vertices"), reader.line()));
                                }
                            } else {
                                for _ in 0..n {
                                    let x = reader.scalar(p.ty).map_err(|r| fail(r, reader.line()))?;
                                    if Some(j) == tc {
                                        corner_uv.push(x as f32);
                                    }
                                }
                            }
                        }
                    }
                }
                if tc.is_some() && corner_uv.len() == 2 * poly.len() {
                    // A vertex takes the first UV it is given; a corner with another UV
                    // gets a copy of the vertex.
                    wedge_uvs.resize(mesh.positions.len(), None);
                    for (c, v) in poly.iter_mut().enumerate() {
                        let uv = Vec2::new(corner_uv[2 * c], corner_uv[2 * c + 1]);
                        let key = (*v, uv.x.to_bits(), uv.y.to_bits());
                        match wedge_uvs[*v as usize] {
                            None => wedge_uvs[*v as usize] = Some(uv),
                            Some(old) if old == uv => {}
                            Some(_) => {
                                let next = mesh.positions.len() as u32;
                                let copy = *split.entry(key).or_insert(next);
                                if copy == next {
                                    mesh.positions.push(mesh.positions[*v as usize]);
                                    if has_normals {
                                        normals.push(normals[*v as usize]);
                                    }
                                    wedge_uvs.push(Some(uv));
                                }
                                *v = copy;
                            }
                        }
                    }
                }
                triangulate(&poly, &mesh.positions, &mut mesh.triangles);
                mesh.polygons.push(poly.clone());
            }
        } else if !el.props.is_empty() {
            // (An element without properties holds nothing to read, however many items it
            // claims: a loop over them would run for ever on a claim of 10^18, found by
            // fuzzing.)
            for k in 0..el.count {
                for p in &el.props {
                    let r = match p.list {
                        None => reader.scalar(p.ty).map(|_| ()),
                        Some(ct) => {
                            reader.count(ct).and_then(|n| (0..n).try_for_each(|_| reader.scalar(p.ty).map(|_| ())))
                        }
                    };
                    r.map_err(|r| err(reader.line(), format!("{} {k}: {r}", el.name)))?;
                }
            }
        }
    }
    if has_normals {
        mesh.normals = normals;
    }
    if !wedge_uvs.is_empty() {
        wedge_uvs.resize(mesh.positions.len(), None);
        mesh.uvs = Some(
            wedge_uvs
                .iter()
                .enumerate()
                .map(|(i, w)| w.or_else(|| uvs.get(i).copied()).unwrap_or(Vec2::ZERO))
                .collect(),
        );
    } else if has_uvs {
        mesh.uvs = Some(uvs);
    }
    finish(mesh, path, has_normals)
}

/// Reads the body's values one at a time, as f64; errors are plain reasons.
trait ValueReader {
    fn scalar(&mut self, ty: Scalar) -> std::result::Result<f64, String>;
    /// A list length (checked: non-negative and small enough for the remaining data).
    fn count(&mut self, ty: Scalar) -> std::result::Result<usize, String>;
    /// The current line (0 for binary).
    fn line(&self) -> usize;
}

struct BinaryReader<'a> {
    data: &'a [u8],
    pos: usize,
    big: bool,
}

impl ValueReader for BinaryReader<'_> {
    fn scalar(&mut self, ty: Scalar) -> std::result::Result<f64, String> {
        let n = ty.size();
        let Some(b) = self.data.get(self.pos..self.pos + n) else {
            return Err(format!("file ends at body byte {} (truncated)", self.pos));
        };
        self.pos += n;
        let mut a = [0u8; 8];
        a[..n].copy_from_slice(b);
        if self.big {
            a[..n].reverse();
        }
        Ok(match ty {
            Scalar::I8 => a[0] as i8 as f64,
            Scalar::U8 => a[0] as f64,
            Scalar::I16 => i16::from_le_bytes([a[0], a[1]]) as f64,
            Scalar::U16 => u16::from_le_bytes([a[0], a[1]]) as f64,
            Scalar::I32 => i32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::U32 => u32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::F32 => f32::from_le_bytes([a[0], a[1], a[2], a[3]]) as f64,
            Scalar::F64 => f64::from_le_bytes(a),
        })
    }

    fn count(&mut self, ty: Scalar) -> std::result::Result<usize, String> {
        let n = self.scalar(ty)?;
        if n.is_nan() || n < 0.0 || n > (self.data.len() - self.pos) as f64 {
            return Err(format!("list length {n} is invalid or beyond the end of the file"));
        }
        Ok(n as usize)
    }

    fn line(&self) -> usize {
        0
    }
}

struct AsciiReader<'a> {
    text: &'a [u8],
    pos: usize,
    line: usize,
}

impl ValueReader for AsciiReader<'_> {
    fn scalar(&mut self, _ty: Scalar) -> std::result::Result<f64, String> {
        while self.pos < self.text.len() && self.text[self.pos].is_ascii_whitespace() {
            if self.text[self.pos] == b'\n' {
                self.line += 1;
            }
            self.pos += 1;
        }
        let start = self.pos;
        while self.pos < self.text.len() && !self.text[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        if start == self.pos {
            return Err("file ends early (truncated)".into());
        }
        let s = std::str::from_utf8(&self.text[start..self.pos]).unwrap_or("");
        s.parse::<f64>().map_err(|_| format!("{s:?} is not a number"))
    }

    fn count(&mut self, ty: Scalar) -> std::result::Result<usize, String> {
        let n = self.scalar(ty)?;
        if n.is_nan() || n < 0.0 || n.fract() != 0.0 || n > (self.text.len() - self.pos) as f64 {
            return Err(format!("list length {n} is invalid or beyond the end of the file"));
        }
        Ok(n as usize)
    }

    fn line(&self) -> usize {
        // The line being read: header lines + body lines so far + 1.
        self.line + 1
    }
}
