//! Triangle meshes: the reference pose an octex is indexed by.
//!
//! Loaders for OBJ (+MTL), PLY, STL, OFF and glTF live in their own files; every loader
//! produces the same [`Mesh`]: indexed triangles with per-vertex normals, optional UVs and
//! per-triangle materials. Polygons are triangulated on load, but the original faces are kept
//! in [`Mesh::polygons`] for subdivision.

pub mod bezier;

use std::path::PathBuf;
use std::sync::Arc;

use glam::{Vec2, Vec3};

use crate::geom::Aabb;
use crate::texture::Texture2D;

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
    /// for subdivision schemes; empty when the source had only triangles or did not say.
    pub polygons: Vec<Vec<u32>>,
}

impl Mesh {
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
