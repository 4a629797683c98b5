//! What the rasterizer draws: a triangle mesh in its posed shape, carrying its reference
//! (undeformed) positions and normals as texture coordinates.

use glam::{Vec2, Vec3};
use octex::{Error, Mesh, Result};

/// A triangle mesh ready to render: posed geometry for the camera, reference geometry for
/// texture lookups (the octex is indexed by the reference pose, whatever pose is drawn).
#[derive(Debug, Clone, Default)]
pub struct RenderMesh {
    /// Posed (deformed) vertex positions, world space.
    pub positions: Vec<Vec3>,
    /// Posed unit vertex normals.
    pub normals: Vec<Vec3>,
    /// Reference-pose positions (the octex texture coordinates).
    pub ref_positions: Vec<Vec3>,
    /// Reference-pose unit normals (choose among normal-tagged samples).
    pub ref_normals: Vec<Vec3>,
    /// 2D texture coordinates, when the model has them (the UV baseline).
    pub uvs: Option<Vec<Vec2>>,
    /// Triangles, indices into the vertex arrays.
    pub triangles: Vec<[u32; 3]>,
    /// Material per triangle (empty: all material 0).
    pub triangle_materials: Vec<u32>,
    /// The faces before triangulation, for Catmull-Clark; empty when unknown. Face `k`'s
    /// material is `face_materials[k]` (empty: all material 0).
    pub polygons: Vec<Vec<u32>>,
    /// Material per polygon.
    pub face_materials: Vec<u32>,
}

impl RenderMesh {
    /// The mesh in its reference pose (posed = reference).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] when indices, normals, UVs or materials are inconsistent
    /// with the vertex count (a loader bug, never a panic here).
    pub fn from_mesh(mesh: &Mesh) -> Result<RenderMesh> {
        let n = mesh.positions.len();
        let bad = |m: String| Err(Error::InvalidParameter(format!("mesh {}: {m}", mesh.name)));
        if let Some(t) = mesh.triangles.iter().find(|t| t.iter().any(|&i| i as usize >= n)) {
            return bad(format!("triangle {t:?} indexes past {n} vertices"));
        }
        if mesh.positions.iter().any(|p| !p.is_finite()) {
            return bad("non-finite vertex position".into());
        }
        if !mesh.triangle_materials.is_empty() && mesh.triangle_materials.len() != mesh.triangles.len() {
            return bad("triangle_materials and triangles differ in length".into());
        }
        if let Some(uv) = &mesh.uvs {
            if uv.len() != n {
                return bad("uvs and positions differ in length".into());
            }
        }
        let mut normals = mesh.normals.clone();
        if normals.len() != n || normals.iter().any(|v| !v.is_finite()) {
            let mut m = mesh.clone();
            m.compute_normals();
            normals = m.normals;
        }
        for v in &mut normals {
            *v = v.try_normalize().unwrap_or(Vec3::Z);
        }
        // Polygons are usable when they triangulate (as fans, in order) to exactly the
        // triangles: then each polygon's material is its first triangle's.
        let mut polygons = Vec::new();
        let mut face_materials = Vec::new();
        if !mesh.polygons.is_empty() {
            let fan_count: usize = mesh.polygons.iter().map(|f| f.len().saturating_sub(2)).sum();
            let in_range = mesh.polygons.iter().all(|f| f.len() >= 3 && f.iter().all(|&i| (i as usize) < n));
            if fan_count == mesh.triangles.len() && in_range {
                let mut t = 0;
                for f in &mesh.polygons {
                    face_materials.push(mesh.triangle_materials.get(t).copied().unwrap_or(0));
                    t += f.len() - 2;
                }
                polygons = mesh.polygons.clone();
            }
        }
        if polygons.is_empty() {
            face_materials = mesh.triangle_materials.clone();
        }
        Ok(RenderMesh {
            positions: mesh.positions.clone(),
            normals: normals.clone(),
            ref_positions: mesh.positions.clone(),
            ref_normals: normals,
            uvs: mesh.uvs.clone(),
            triangles: mesh.triangles.clone(),
            triangle_materials: mesh.triangle_materials.clone(),
            polygons,
            face_materials: if mesh.triangle_materials.is_empty() { Vec::new() } else { face_materials },
        })
    }

    /// This mesh posed by `mesh`'s glTF animation (morph targets and skins) at `time` seconds;
    /// the reference positions and normals, the texture coordinates of the octex, stay as
    /// they are, so the texture sticks to the surface. A mesh without animation, or whose
    /// vertices do not match this one, is returned unchanged.
    pub fn posed(&self, mesh: &Mesh, time: f32) -> RenderMesh {
        let mut m = self.clone();
        if let Some(anim) = &mesh.animation {
            if mesh.positions.len() == self.positions.len() {
                let (p, n) = anim.pose(mesh, time);
                if p.len() == m.positions.len() && p.iter().all(|v| v.is_finite()) {
                    m.positions = p;
                    m.normals = n;
                }
            }
        }
        m
    }

    /// The material of triangle `t`.
    #[inline]
    pub fn material_of(&self, t: usize) -> u32 {
        self.triangle_materials.get(t).copied().unwrap_or(0)
    }

    /// The faces to subdivide: the polygons when known, else the triangles.
    pub fn faces(&self) -> (Vec<Vec<u32>>, Vec<u32>) {
        if !self.polygons.is_empty() {
            (self.polygons.clone(), self.face_materials.clone())
        } else {
            (self.triangles.iter().map(|t| t.to_vec()).collect(), self.triangle_materials.clone())
        }
    }

    /// Recomputes both normal sets as area-weighted face normals (after subdivision).
    pub fn compute_normals(&mut self) {
        self.normals = area_normals(&self.positions, &self.triangles);
        self.ref_normals = area_normals(&self.ref_positions, &self.triangles);
    }

    /// The bounding box of the posed positions.
    pub fn bounds(&self) -> octex::Aabb {
        let mut b = octex::Aabb::EMPTY;
        for &p in &self.positions {
            b.grow(p);
        }
        b
    }

    /// The bounding box of the reference positions.
    pub fn ref_bounds(&self) -> octex::Aabb {
        let mut b = octex::Aabb::EMPTY;
        for &p in &self.ref_positions {
            b.grow(p);
        }
        b
    }

    /// The model-space height of a `bump` value of 1 that `octex render` uses unless told
    /// otherwise: 1% of the reference pose's diagonal.
    pub fn default_bump_scale(&self) -> f32 {
        0.01 * self.ref_bounds().extent().length()
    }
}

/// Area-weighted vertex normals of a triangle mesh (unit; +z for isolated vertices).
pub fn area_normals(positions: &[Vec3], triangles: &[[u32; 3]]) -> Vec<Vec3> {
    let mut n = vec![Vec3::ZERO; positions.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| positions[i as usize]);
        let f = (b - a).cross(c - a);
        for &i in t {
            n[i as usize] += f;
        }
    }
    for v in &mut n {
        *v = v.try_normalize().unwrap_or(Vec3::Z);
    }
    n
}
