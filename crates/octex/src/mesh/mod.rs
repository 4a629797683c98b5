//! Triangle meshes: the reference pose an octex is indexed by.
//!
//! Loaders for OBJ (+MTL), PLY, STL, OFF and glTF live in their own files; every loader
//! produces the same [`Mesh`]: indexed triangles with per-vertex normals, optional UVs and
//! per-triangle materials. Polygons are triangulated on load, but the original faces are kept
//! in [`Mesh::polygons`] for subdivision.

pub mod anim;
pub mod bezier;
pub mod builtin;
pub mod bvh;
mod gltf;
mod obj;
mod off;
mod ply;
mod stl;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::{Vec2, Vec3};

use crate::error::{Error, Result};
use crate::geom::Aabb;
use crate::texture::Texture2D;

pub use builtin::{builtin, load_model, BUILTIN_MODELS};
pub use bvh::{Bvh, RayHit};

/// A surface material: a base colour and an optional base-colour (diffuse) texture.
#[derive(Debug, Clone)]
pub struct Material {
    /// The material's name in its file (may be empty).
    pub name: String,
    /// Base colour, RGBA in 0..1 (display values, as stored in the file).
    pub base_color: [f32; 4],
    /// The decoded base-colour texture, if the material has one and it loaded.
    pub texture: Option<Arc<Texture2D>>,
    /// Where the texture came from (for messages and re-saving).
    pub texture_path: Option<PathBuf>,
}

impl Default for Material {
    fn default() -> Self {
        Material { name: String::new(), base_color: [1.0; 4], texture: None, texture_path: None }
    }
}

/// An indexed triangle mesh in its reference (undeformed) pose.
#[derive(Debug, Clone, Default)]
pub struct Mesh {
    /// A short name (file stem or built-in name).
    pub name: String,
    /// Vertex positions in model space.
    pub positions: Vec<Vec3>,
    /// Unit vertex normals, one per position (computed from the faces when the file has none).
    pub normals: Vec<Vec3>,
    /// Texture coordinates, one per position, when the model has them.
    pub uvs: Option<Vec<Vec2>>,
    /// Triangles as indices into `positions`, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
    /// Material index per triangle (same length as `triangles`), or empty when all use
    /// material 0.
    pub triangle_materials: Vec<u32>,
    /// Materials; at least one when `triangle_materials` is not empty.
    pub materials: Vec<Material>,
    /// The faces as written in the file, before triangulation (indices into `positions`),
    /// for subdivision schemes: every face, triangles included, when at least one face has
    /// more than three vertices; empty when the source had only triangles or did not say.
    pub polygons: Vec<Vec<u32>>,
    /// Vertex animation (glTF morph targets, skins and animation channels), when the source
    /// file has any; see [`anim::Animation::pose`].
    pub animation: Option<Arc<anim::Animation>>,
    /// Non-fatal problems met while loading (a texture that did not load, an MTL file that
    /// is missing, ignored primitives), one line each, for the caller to print.
    pub warnings: Vec<String>,
}

impl Mesh {
    /// A mesh from arrays (the bindings' `Mesh(positions, triangles, uvs, normals)`), checked
    /// as a loaded file is: at least one triangle, finite positions, indices in range; normals
    /// (one per position) are normalized, or computed from the faces when not given.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] when `uvs` or `normals` do not have one entry per
    /// position; [`Error::Mesh`] (path `(arrays)`) for what a loader would reject.
    pub fn from_arrays(
        positions: Vec<Vec3>,
        triangles: Vec<[u32; 3]>,
        uvs: Option<Vec<Vec2>>,
        normals: Option<Vec<Vec3>>,
    ) -> Result<Mesh> {
        let n = positions.len();
        for (what, len) in [("uvs", uvs.as_ref().map(Vec::len)), ("normals", normals.as_ref().map(Vec::len))] {
            if let Some(len) = len.filter(|&l| l != n) {
                return Err(Error::InvalidParameter(format!("{what}: {len} rows for {n} positions")));
            }
        }
        let has_normals = normals.is_some();
        let mesh = Mesh { positions, triangles, uvs, normals: normals.unwrap_or_default(), ..Mesh::default() };
        finish(mesh, Path::new("(arrays)"), has_normals)
    }

    /// Makes `texture` the model's one material texture (for baking a model whose file names
    /// none: PLY, OFF, STL, the built-ins), as `octex bake --texture` does.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] when the mesh has no texture coordinates.
    pub fn set_texture(&mut self, texture: Arc<Texture2D>, path: Option<PathBuf>) -> Result<()> {
        if self.uvs.is_none() {
            return Err(Error::InvalidParameter(format!(
                "{}: the model has no texture coordinates, so a texture cannot be baked onto it",
                self.name
            )));
        }
        self.materials = vec![Material { texture: Some(texture), texture_path: path, ..Material::default() }];
        self.triangle_materials.clear();
        Ok(())
    }

    /// The bounding box of all vertices.
    pub fn bounds(&self) -> Aabb {
        let mut b = Aabb::EMPTY;
        for &p in &self.positions {
            b.grow(p);
        }
        b
    }

    /// The three corner positions of triangle `t`.
    #[inline]
    pub fn triangle(&self, t: usize) -> [Vec3; 3] {
        let [a, b, c] = self.triangles[t];
        [self.positions[a as usize], self.positions[b as usize], self.positions[c as usize]]
    }

    /// The material index of triangle `t`.
    #[inline]
    pub fn material_of(&self, t: usize) -> usize {
        self.triangle_materials.get(t).copied().unwrap_or(0) as usize
    }

    /// A 64-bit fingerprint of the reference geometry (positions and triangles), so that an
    /// octex is never applied to the wrong model by accident. Equal meshes give equal
    /// fingerprints on every platform.
    pub fn fingerprint(&self) -> u64 {
        // FNV-1a over the little-endian bytes: stable across platforms and releases.
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |bytes: &[u8]| {
            for &b in bytes {
                h ^= b as u64;
                h = h.wrapping_mul(0x0000_0100_0000_01b3);
            }
        };
        eat(&(self.positions.len() as u64).to_le_bytes());
        eat(&(self.triangles.len() as u64).to_le_bytes());
        for p in &self.positions {
            for c in p.to_array() {
                eat(&c.to_le_bytes());
            }
        }
        for t in &self.triangles {
            for i in t {
                eat(&i.to_le_bytes());
            }
        }
        h
    }

    /// Total surface area.
    pub fn area(&self) -> f32 {
        (0..self.triangles.len())
            .map(|t| {
                let [a, b, c] = self.triangle(t);
                0.5 * (b - a).cross(c - a).length()
            })
            .sum()
    }

    /// Recomputes `normals` as area-weighted averages of the face normals.
    pub fn compute_normals(&mut self) {
        let mut n = vec![Vec3::ZERO; self.positions.len()];
        for t in 0..self.triangles.len() {
            let [a, b, c] = self.triangle(t);
            let fnrm = (b - a).cross(c - a);
            for &i in &self.triangles[t] {
                n[i as usize] += fnrm;
            }
        }
        for v in &mut n {
            *v = v.try_normalize().unwrap_or(Vec3::Z);
        }
        self.normals = n;
    }
}

/// The file extensions [`load`] understands (lower case).
pub const MESH_EXTENSIONS: &[&str] = &["obj", "ply", "stl", "off", "gltf", "glb"];

/// Loads a mesh file, choosing the format by its extension (case-insensitive): `obj` (with
/// its MTL materials and `map_Kd` textures), `ply` (ASCII or binary), `stl` (ASCII or
/// binary), `off`, `gltf` or `glb`.
///
/// Every loader gives indexed triangles (polygons triangulated; STL welded), unit normals
/// (computed from the faces when the file has none), UVs with `v = 0` at the bottom of the
/// image, and at least one material.
///
/// # Errors
/// [`Error::Io`] when the file cannot be read, [`Error::Mesh`] naming the file (and the line,
/// for text formats) when it is malformed, truncated or holds no triangles,
/// [`Error::Unsupported`] for an unknown extension.
pub fn load(path: &Path) -> Result<Mesh> {
    let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).unwrap_or_default();
    match ext.as_str() {
        "obj" => obj::load_obj(path),
        "ply" => ply::load_ply(path),
        "stl" => stl::load_stl(path),
        "off" => off::load_off(path),
        "gltf" | "glb" => gltf::load_gltf(path),
        _ => Err(Error::Unsupported(format!(
            "{}: unknown mesh file extension {:?} (expected one of: {})",
            path.display(),
            ext,
            MESH_EXTENSIONS.join(", ")
        ))),
    }
}

/// Parses the bytes of a mesh file of format `ext` (`obj`, `ply`, `stl`, `off`, `gltf` or
/// `glb`, case-insensitive) as [`load`] would after reading them: `path` names the file in
/// messages, and OBJ libraries and glTF buffers it refers to are looked up beside it. For
/// in-memory data and fuzzing.
///
/// # Errors
/// As [`load`].
pub fn parse(bytes: &[u8], ext: &str, path: &Path) -> Result<Mesh> {
    match ext.to_ascii_lowercase().as_str() {
        "obj" => obj::parse_obj(bytes, path),
        "ply" => ply::parse_ply(bytes, path),
        "stl" => stl::parse_stl(bytes, path),
        "off" => off::parse_off(bytes, path),
        "gltf" | "glb" => gltf::parse_gltf(bytes, path),
        _ => Err(Error::Unsupported(format!(
            "{}: unknown mesh file extension {ext:?} (expected one of: {})",
            path.display(),
            MESH_EXTENSIONS.join(", ")
        ))),
    }
}

/// The largest mesh file (and MTL library or glTF buffer) the loaders read.
pub const MAX_MESH_FILE_BYTES: u64 = 2 << 30;

/// Reads a whole regular file of at most [`MAX_MESH_FILE_BYTES`] (see
/// [`crate::io::read_file_bounded`]).
pub(crate) fn read_file(path: &Path) -> Result<Vec<u8>> {
    crate::io::read_file_bounded(path, MAX_MESH_FILE_BYTES)
}

/// The file stem, for [`Mesh::name`].
pub(crate) fn stem(path: &Path) -> String {
    path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
}

/// Splits a polygon (indices into `positions`) into triangles: a fan for triangles and convex
/// polygons, ear clipping (in the plane of the polygon's Newell normal) otherwise. Triangles
/// with a repeated index are dropped.
pub(crate) fn triangulate(poly: &[u32], positions: &[Vec3], out: &mut Vec<[u32; 3]>) {
    let n = poly.len();
    if n < 3 {
        return;
    }
    let mut push = |a: u32, b: u32, c: u32| {
        if a != b && b != c && a != c {
            out.push([a, b, c]);
        }
    };
    if n == 3 {
        push(poly[0], poly[1], poly[2]);
        return;
    }
    let p = |i: usize| positions[poly[i] as usize];
    // Newell normal of the polygon.
    let mut nrm = Vec3::ZERO;
    for i in 0..n {
        let (a, b) = (p(i), p((i + 1) % n));
        nrm += Vec3::new((a.y - b.y) * (a.z + b.z), (a.z - b.z) * (a.x + b.x), (a.x - b.x) * (a.y + b.y));
    }
    let convex = (0..n).all(|i| {
        let (a, b, c) = (p(i), p((i + 1) % n), p((i + 2) % n));
        (b - a).cross(c - b).dot(nrm) >= 0.0
    });
    if convex || nrm.length_squared() == 0.0 || n > 4096 {
        for i in 1..n - 1 {
            push(poly[0], poly[i], poly[i + 1]);
        }
        return;
    }
    // Ear clipping, O(n^2): fine for the polygons of real files.
    let mut idx: Vec<usize> = (0..n).collect();
    let mut guard = 0;
    while idx.len() > 3 && guard < 2 * n * n {
        guard += 1;
        let m = idx.len();
        let mut clipped = false;
        for k in 0..m {
            let (ia, ib, ic) = (idx[(k + m - 1) % m], idx[k], idx[(k + 1) % m]);
            let (a, b, c) = (p(ia), p(ib), p(ic));
            if (b - a).cross(c - b).dot(nrm) <= 0.0 {
                continue; // reflex or flat corner
            }
            let inside = idx.iter().any(|&j| {
                j != ia && j != ib && j != ic && {
                    let q = p(j);
                    (b - a).cross(q - a).dot(nrm) >= 0.0
                        && (c - b).cross(q - b).dot(nrm) >= 0.0
                        && (a - c).cross(q - c).dot(nrm) >= 0.0
                }
            });
            if !inside {
                push(poly[ia], poly[ib], poly[ic]);
                idx.remove(k);
                clipped = true;
                break;
            }
        }
        if !clipped {
            break;
        }
    }
    // What is left (a triangle, or a degenerate remainder): fan it.
    for i in 1..idx.len().saturating_sub(1) {
        push(poly[idx[0]], poly[idx[i]], poly[idx[i + 1]]);
    }
}

/// Common end of every loader: checks the mesh is usable, fills in normals and materials.
///
/// `has_normals` says whether `mesh.normals` came from the file (they are then normalized;
/// zero or non-finite ones are recomputed).
pub(crate) fn finish(mut mesh: Mesh, path: &Path, has_normals: bool) -> Result<Mesh> {
    if mesh.triangles.is_empty() {
        return Err(Error::mesh(path, 0, "the file holds no triangles"));
    }
    if mesh.positions.len() > u32::MAX as usize {
        return Err(Error::mesh(path, 0, "more than 2^32 vertices"));
    }
    if let Some(i) = mesh.positions.iter().position(|p| !p.is_finite()) {
        return Err(Error::mesh(path, 0, format!("vertex {i} has a non-finite coordinate")));
    }
    let nv = mesh.positions.len() as u32;
    if let Some(t) = mesh.triangles.iter().find(|t| t.iter().any(|&i| i >= nv)) {
        return Err(Error::mesh(path, 0, format!("triangle {t:?} refers to a missing vertex")));
    }
    if has_normals && mesh.normals.len() == mesh.positions.len() {
        let bad = mesh.normals.iter().any(|n| !n.is_finite() || n.length_squared() < 1e-20);
        if bad {
            let given = std::mem::take(&mut mesh.normals);
            mesh.compute_normals();
            for (n, g) in mesh.normals.iter_mut().zip(given) {
                if let Some(g) = g.try_normalize() {
                    *n = g;
                }
            }
        } else {
            for n in &mut mesh.normals {
                *n = n.normalize();
            }
        }
    } else {
        mesh.compute_normals();
    }
    if let Some(uvs) = &mut mesh.uvs {
        uvs.resize(mesh.positions.len(), Vec2::ZERO);
        for uv in uvs.iter_mut() {
            if !uv.is_finite() {
                *uv = Vec2::ZERO;
            }
        }
    }
    if mesh.materials.is_empty() {
        mesh.materials.push(Material { name: "default".into(), ..Material::default() });
    }
    let nm = mesh.materials.len() as u32;
    if mesh.triangle_materials.len() != mesh.triangles.len() || mesh.triangle_materials.iter().all(|&m| m == 0) {
        mesh.triangle_materials.clear();
    } else if mesh.triangle_materials.iter().any(|&m| m >= nm) {
        return Err(Error::mesh(path, 0, "a triangle refers to a missing material"));
    }
    if mesh.polygons.iter().all(|p| p.len() <= 3) {
        mesh.polygons = Vec::new();
    }
    if mesh.name.is_empty() {
        mesh.name = stem(path);
    }
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn meshes_from_arrays_are_checked_as_files_are() {
        let pos = vec![Vec3::ZERO, Vec3::X, Vec3::Y];
        let m = Mesh::from_arrays(pos.clone(), vec![[0, 1, 2]], None, None).unwrap();
        assert_eq!(m.normals, vec![Vec3::Z; 3], "normals computed from the face");
        assert_eq!(m.materials.len(), 1);
        let e = Mesh::from_arrays(pos.clone(), vec![[0, 1, 3]], None, None).unwrap_err().to_string();
        assert!(e.contains("refers to a missing vertex"), "{e}");
        let e = Mesh::from_arrays(pos.clone(), vec![], None, None).unwrap_err().to_string();
        assert!(e.contains("no triangles"), "{e}");
        let e = Mesh::from_arrays(pos.clone(), vec![[0, 1, 2]], Some(vec![Vec2::ZERO]), None).unwrap_err().to_string();
        assert_eq!(e, "invalid parameter: uvs: 1 rows for 3 positions");
        let m = Mesh::from_arrays(pos, vec![[0, 1, 2]], None, Some(vec![Vec3::new(0.0, 0.0, 2.0); 3])).unwrap();
        assert_eq!(m.normals[0], Vec3::Z, "given normals are normalized");
    }

    #[test]
    fn triangulate_convex_quad_is_a_fan() {
        let pos = [Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y];
        let mut t = Vec::new();
        triangulate(&[0, 1, 2, 3], &pos, &mut t);
        assert_eq!(t, vec![[0, 1, 2], [0, 2, 3]]);
    }

    #[test]
    fn triangulate_concave_polygon_keeps_area() {
        // An L shape (area 3), concave at vertex 3.
        let pos = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(2.0, 1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(1.0, 2.0, 0.0),
            Vec3::new(0.0, 2.0, 0.0),
        ];
        let mut t = Vec::new();
        triangulate(&[0, 1, 2, 3, 4, 5], &pos, &mut t);
        assert_eq!(t.len(), 4);
        let area: f32 = t
            .iter()
            .map(|&[a, b, c]| {
                let (a, b, c) = (pos[a as usize], pos[b as usize], pos[c as usize]);
                0.5 * (b - a).cross(c - a).z
            })
            .sum();
        assert!((area - 3.0).abs() < 1e-5, "{area}");
    }
}
