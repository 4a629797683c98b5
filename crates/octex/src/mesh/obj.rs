//! Wavefront OBJ with MTL materials.
//!
//! A small hand-written parser rather than `tobj`, so that every error names its line and
//! says what is wrong (zero or out-of-range indices, empty faces, undefined materials).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::{Vec2, Vec3};

use super::{finish, read_file, triangulate, Material, Mesh};
use crate::error::{Error, Result};
use crate::texture::Texture2D;

/// Loads an OBJ file and the MTL libraries it names.
pub(crate) fn load_obj(path: &Path) -> Result<Mesh> {
    let bytes = read_file(path)?;
    parse_obj(&bytes, path)
}

/// Parses the bytes of a OBJ file; `path` names it in messages and locates its relative files.
pub(crate) fn parse_obj(bytes: &[u8], path: &Path) -> Result<Mesh> {
    let text = String::from_utf8_lossy(bytes);
    let dir = path.parent().unwrap_or(Path::new("")).to_path_buf();
    let err = |line: usize, reason: String| Error::mesh(path, line, reason);

    let mut v: Vec<Vec3> = Vec::new();
    let mut vt: Vec<Vec2> = Vec::new();
    let mut vn: Vec<Vec3> = Vec::new();
    let mut mesh = Mesh::default();
    let mut uvs: Vec<Vec2> = Vec::new();
    let mut any_uv = false;
    let mut all_normals = true;
    // (position, uv + 1 or 0, normal + 1 or 0) -> output vertex
    let mut corner_map: HashMap<(u32, u32, u32), u32> = HashMap::new();
    let mut libs: Vec<PathBuf> = Vec::new();
    let mut mat_index: HashMap<String, u32> = HashMap::new();
    let mut textures: HashMap<PathBuf, Option<Arc<Texture2D>>> = HashMap::new();
    let mut current: Option<u32> = None;
    let mut default_mat: Option<u32> = None;
    let mut face = Vec::new();

    let mut lines = text.lines().enumerate();
    while let Some((i, raw)) = lines.next() {
        let lineno = i + 1;
        // Backslash continuation lines.
        let mut line = raw.trim_end().to_string();
        while line.ends_with('\\') {
            line.pop();
            match lines.next() {
                Some((_, next)) => line.push_str(next.trim_end()),
                None => break,
            }
        }
        let line = line.split('#').next().unwrap_or("");
        let mut tok = line.split_ascii_whitespace();
        let Some(key) = tok.next() else { continue };
        match key {
            "v" => v.push(
                parse_vec3(&mut tok)
                    .ok_or_else(|| err(lineno, "a vertex needs three finite numbers: v x y z".into()))?,
            ),
            "vt" => {
                let u = tok.next().and_then(parse_f32);
                let w = tok.next().map(parse_f32).unwrap_or(Some(0.0));
                match (u, w) {
                    (Some(u), Some(w)) => vt.push(Vec2::new(u, w)),
                    _ => return Err(err(lineno, "a texture coordinate needs numbers: vt u v".into())),
                }
            }
            "vn" => vn.push(
                parse_vec3(&mut tok)
                    .ok_or_else(|| err(lineno, "a normal needs three finite numbers: vn x y z".into()))?,
            ),
            "f" | "fo" => {
                face.clear();
                for c in tok {
                    let mut parts = c.split('/');
                    let pi = resolve(parts.next(), v.len(), "vertex")
                        .map_err(|r| err(lineno, r))?
                        .ok_or_else(|| err(lineno, format!("face corner {c:?} has no vertex index")))?;
                    let ti = resolve(parts.next(), vt.len(), "texture coordinate").map_err(|r| err(lineno, r))?;
                    let ni = resolve(parts.next(), vn.len(), "normal").map_err(|r| err(lineno, r))?;
                    let key = (pi, ti.map_or(0, |t| t + 1), ni.map_or(0, |n| n + 1));
                    let next = mesh.positions.len() as u32;
                    let idx = *corner_map.entry(key).or_insert(next);
                    if idx == next {
                        mesh.positions.push(v[pi as usize]);
                        uvs.push(ti.map_or(Vec2::ZERO, |t| vt[t as usize]));
                        any_uv |= ti.is_some();
                        match ni {
                            Some(n) => mesh.normals.push(vn[n as usize]),
                            None => {
                                all_normals = false;
                                mesh.normals.push(Vec3::ZERO);
                            }
                        }
                    }
                    face.push(idx);
                }
                if face.is_empty() {
                    return Err(err(lineno, "a face with no vertices".into()));
                }
                if face.len() < 3 {
                    return Err(err(lineno, format!("a face needs at least 3 vertices, this one has {}", face.len())));
                }
                let mat = match current {
                    Some(m) => m,
                    None => *default_mat.get_or_insert_with(|| {
                        mesh.materials.push(Material { name: "default".into(), ..Material::default() });
                        mesh.materials.len() as u32 - 1
                    }),
                };
                let before = mesh.triangles.len();
                triangulate(&face, &mesh.positions, &mut mesh.triangles);
                let added = mesh.triangles.len() - before;
                mesh.triangle_materials.extend(std::iter::repeat_n(mat, added));
                mesh.polygons.push(face.clone());
            }
            "mtllib" => {
                let rest = line.trim_start()[key.len()..].trim();
                for lib in mtl_names(rest, &dir) {
                    match load_mtl(&lib, &mut mesh.materials, &mut mat_index, &mut textures, &mut mesh.warnings) {
                        Ok(()) => libs.push(lib),
                        Err(e @ Error::Io { .. }) => mesh.warnings.push(format!(
                            "{}:{lineno}: material library not loaded ({e}); using default materials",
                            path.display(),
                        )),
                        Err(e) => return Err(e),
                    }
                }
            }
            "usemtl" => {
                let name = line.trim_start()[key.len()..].trim();
                current = Some(match mat_index.get(name) {
                    Some(&m) => m,
                    None if !libs.is_empty() => {
                        return Err(err(
                            lineno,
                            format!(
                                "material {name:?} is not defined in {}",
                                libs.iter().map(|l| l.display().to_string()).collect::<Vec<_>>().join(", ")
                            ),
                        ))
                    }
                    None => {
                        // No library at all: a plain material of that name (common for files
                        // exported without their MTL).
                        mesh.materials.push(Material { name: name.to_string(), ..Material::default() });
                        let m = mesh.materials.len() as u32 - 1;
                        mat_index.insert(name.to_string(), m);
                        m
                    }
                });
            }
            // Objects, groups, smoothing, lines, points, free-form geometry: ignored.
            _ => {}
        }
    }
    if mesh.triangles.is_empty() {
        return Err(err(0, "the file holds no faces".into()));
    }
    if any_uv {
        mesh.uvs = Some(uvs);
    }
    finish(mesh, path, all_normals)
}

/// Parses three finite floats.
fn parse_vec3<'a>(tok: &mut impl Iterator<Item = &'a str>) -> Option<Vec3> {
    let x = parse_f32(tok.next()?)?;
    let y = parse_f32(tok.next()?)?;
    let z = parse_f32(tok.next()?)?;
    Some(Vec3::new(x, y, z))
}

fn parse_f32(s: &str) -> Option<f32> {
    s.parse::<f32>().ok().filter(|x| x.is_finite())
}

/// Resolves a 1-based (or negative, relative) OBJ index against `len` defined elements.
/// `Ok(None)` for an absent part (`1//3` has no texture coordinate).
fn resolve(part: Option<&str>, len: usize, what: &str) -> std::result::Result<Option<u32>, String> {
    let Some(s) = part.filter(|s| !s.is_empty()) else {
        return Ok(None);
    };
    let i: i64 = s.parse().map_err(|_| format!("{what} index {s:?} is not an integer"))?;
    let r = if i > 0 {
        i - 1
    } else if i < 0 {
        len as i64 + i
    } else {
        return Err(format!("{what} index 0 is invalid (OBJ indices start at 1)"));
    };
    if r < 0 || r >= len as i64 {
        return Err(format!("{what} index {i} is out of range ({len} defined so far)"));
    }
    Ok(Some(r as u32))
}

/// Normalizes a path written in a file (maybe Windows-style, `.\tex.jpg`) relative to `dir`.
/// When it does not exist as written, the bare file name in `dir` is tried.
pub(crate) fn resolve_file(written: &str, dir: &Path) -> PathBuf {
    let norm = written.trim().trim_matches('"').replace('\\', "/");
    let norm = norm.trim_start_matches("./");
    let p = Path::new(norm);
    let full = if p.is_absolute() { p.to_path_buf() } else { dir.join(p) };
    if full.exists() {
        return full;
    }
    match p.file_name() {
        Some(name) if dir.join(name).exists() => dir.join(name),
        _ => full,
    }
}

/// The library names on an `mtllib` line: the whole rest if that file exists (names with
/// spaces), else each whitespace-separated name.
fn mtl_names(rest: &str, dir: &Path) -> Vec<PathBuf> {
    let whole = resolve_file(rest, dir);
    if whole.exists() || !rest.contains(char::is_whitespace) {
        return vec![whole];
    }
    rest.split_ascii_whitespace().map(|n| resolve_file(n, dir)).collect()
}

/// Parses an MTL file, appending its materials. Textures are loaded relative to the MTL's
/// folder; one that fails to load is a warning (the material keeps its colour and path).
fn load_mtl(
    path: &Path,
    materials: &mut Vec<Material>,
    index: &mut HashMap<String, u32>,
    textures: &mut HashMap<PathBuf, Option<Arc<Texture2D>>>,
    warnings: &mut Vec<String>,
) -> Result<()> {
    let bytes = read_file(path)?;
    let text = String::from_utf8_lossy(&bytes);
    let dir = path.parent().unwrap_or(Path::new("")).to_path_buf();
    let mut cur: Option<usize> = None;
    for (i, line) in text.lines().enumerate() {
        let lineno = i + 1;
        let line = line.trim();
        if line.starts_with('#') {
            continue;
        }
        let mut tok = line.split_ascii_whitespace();
        let Some(key) = tok.next() else { continue };
        let rest = line[key.len()..].trim();
        let need_mat =
            |cur: Option<usize>| cur.ok_or_else(|| Error::mesh(path, lineno, format!("{key} before any newmtl")));
        match key {
            "newmtl" => {
                let name = rest.to_string();
                let m = Material { name: name.clone(), ..Material::default() };
                match index.get(&name) {
                    // A redefinition replaces the earlier one.
                    Some(&k) => {
                        materials[k as usize] = m;
                        cur = Some(k as usize);
                    }
                    None => {
                        materials.push(m);
                        index.insert(name, materials.len() as u32 - 1);
                        cur = Some(materials.len() - 1);
                    }
                }
            }
            "Kd" => {
                let m = need_mat(cur)?;
                let c: Vec<f32> = tok.map_while(parse_f32).collect();
                if c.len() < 3 {
                    return Err(Error::mesh(path, lineno, "Kd needs three numbers"));
                }
                let a = materials[m].base_color[3];
                materials[m].base_color = [c[0], c[1], c[2], a];
            }
            "d" | "Tr" => {
                let m = need_mat(cur)?;
                let d = tok
                    .find_map(parse_f32)
                    .ok_or_else(|| Error::mesh(path, lineno, format!("{key} needs a number")))?;
                materials[m].base_color[3] = if key == "Tr" { 1.0 - d } else { d };
            }
            "map_Kd" => {
                let m = need_mat(cur)?;
                let name = strip_map_options(rest);
                if name.is_empty() {
                    return Err(Error::mesh(path, lineno, "map_Kd names no file"));
                }
                let file = resolve_file(&name, &dir);
                let tex = textures
                    .entry(file.clone())
                    .or_insert_with(|| match Texture2D::load(&file) {
                        Ok(t) => Some(Arc::new(t)),
                        Err(e) => {
                            warnings.push(format!("{}:{lineno}: texture not loaded: {e}", path.display()));
                            None
                        }
                    })
                    .clone();
                materials[m].texture = tex;
                materials[m].texture_path = Some(file);
            }
            _ => {}
        }
    }
    Ok(())
}

/// Removes `map_*` options (`-s 1 1 1`, `-clamp on`, ...) and returns the file name.
fn strip_map_options(rest: &str) -> String {
    let toks: Vec<&str> = rest.split_ascii_whitespace().collect();
    let mut i = 0;
    while i < toks.len() && toks[i].starts_with('-') {
        let args = match toks[i] {
            "-o" | "-s" | "-t" => 3,
            "-mm" => 2,
            "-blendu" | "-blendv" | "-cc" | "-clamp" | "-texres" | "-bm" | "-boost" | "-imfchan" | "-type" => 1,
            _ => 0,
        };
        i += 1;
        // Numeric options take up to `args` numbers; others exactly one word.
        let mut k = 0;
        while k < args
            && i < toks.len()
            && (toks[i].parse::<f32>().is_ok() || matches!(toks[i], "on" | "off") || args == 1)
        {
            i += 1;
            k += 1;
        }
    }
    toks[i.min(toks.len())..].join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn map_options_are_stripped() {
        assert_eq!(strip_map_options("-s 1 1 1 -clamp on tex.png"), "tex.png");
        assert_eq!(strip_map_options("-bm 0.5 my tex.png"), "my tex.png");
        assert_eq!(strip_map_options(".\\tex.jpg"), ".\\tex.jpg");
    }

    #[test]
    fn indices_resolve() {
        assert_eq!(resolve(Some("1"), 3, "v"), Ok(Some(0)));
        assert_eq!(resolve(Some("-1"), 3, "v"), Ok(Some(2)));
        assert_eq!(resolve(Some(""), 3, "v"), Ok(None));
        assert!(resolve(Some("0"), 3, "v").is_err());
        assert!(resolve(Some("4"), 3, "v").is_err());
        assert!(resolve(Some("-4"), 3, "v").is_err());
        assert!(resolve(Some("x"), 3, "v").is_err());
    }
}
