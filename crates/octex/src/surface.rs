//! [`Surface`]: a mesh's reference geometry prepared for cell/surface queries.

use glam::Vec3;

use crate::geom::Aabb;
use crate::mesh::{Bvh, Mesh};

/// A mesh's reference-pose triangles with unit face normals and a spatial index, shared by
/// the tree (potential children, areas), baking and painting.
#[derive(Debug, Clone)]
pub struct Surface {
    tris: Vec<[Vec3; 3]>,
    normals: Vec<Vec3>,
    areas: Vec<f32>,
    bounds: Aabb,
    fingerprint: u64,
    bvh: Bvh,
}

impl Surface {
    /// Prepares `mesh` (its reference pose).
    pub fn new(mesh: &Mesh) -> Surface {
        let tris: Vec<[Vec3; 3]> = (0..mesh.triangles.len()).map(|t| mesh.triangle(t)).collect();
        let normals = tris.iter().map(|t| crate::geom::triangle_normal_f64(t).unwrap_or(Vec3::Z)).collect();
        let areas = tris.iter().map(|t| crate::geom::triangle_area_f64(t) as f32).collect();
        let bvh = Bvh::from_triangles(tris.clone());
        Surface { bounds: mesh.bounds(), fingerprint: mesh.fingerprint(), tris, normals, areas, bvh }
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.tris.len()
    }

    /// True when the surface has no triangles.
    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    /// Corners of triangle `t`.
    #[inline]
    pub fn triangle(&self, t: u32) -> &[Vec3; 3] {
        &self.tris[t as usize]
    }

    /// Unit normal of triangle `t` (from its winding).
    #[inline]
    pub fn normal(&self, t: u32) -> Vec3 {
        self.normals[t as usize]
    }

    /// Area of triangle `t`.
    #[inline]
    pub fn area(&self, t: u32) -> f32 {
        self.areas[t as usize]
    }

    /// The triangle BVH (box queries, ray casts).
    pub fn bvh(&self) -> &Bvh {
        &self.bvh
    }

    /// Bounds of the whole surface.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// The fingerprint of the mesh this surface was made from ([`Mesh::fingerprint`]).
    pub fn fingerprint(&self) -> u64 {
        self.fingerprint
    }

    /// Appends to `out` every triangle whose bounding box overlaps `b` (a superset of the
    /// triangles that really cross it; callers run the exact test).
    pub fn query_box(&self, b: &Aabb, out: &mut Vec<u32>) {
        self.bvh.query_box(b, out);
    }

    /// True when triangle `t`'s bounding box overlaps `b`: the test [`Surface::query_box`]
    /// keeps a triangle by. So the triangles of a query of a box `a` that pass it for a box
    /// `b` inside `a` are the query of `b`, in the same order (the query's order does not
    /// depend on the box): a walk down the tree filters its parent's list instead of
    /// querying again.
    #[inline]
    pub fn triangle_overlaps_box(&self, t: u32, b: &Aabb) -> bool {
        crate::mesh::bvh::triangle_box(&self.tris[t as usize]).overlaps(b)
    }

    /// The triangle nearest to `p` and its distance (ties: the lowest index), `None` for an
    /// empty surface. Box queries around `p` that double in size until they hold a triangle,
    /// then one more of the distance found, which no nearer triangle can lie outside.
    pub fn closest_triangle(&self, p: Vec3) -> Option<(u32, f32)> {
        if self.tris.is_empty() || !p.is_finite() {
            return None;
        }
        let extent = self.bounds.extent().max_element().max(f32::MIN_POSITIVE);
        // Start at the distance to the surface's bounds (a point far outside needs that much).
        let mut r = extent * 1e-3 + p.distance(p.clamp(self.bounds.min, self.bounds.max));
        let mut cands = Vec::new();
        let nearest = |cands: &[u32]| {
            cands
                .iter()
                .map(|&t| (t, crate::geom::closest_point_on_triangle(&self.tris[t as usize], p).distance(p)))
                .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
        };
        loop {
            cands.clear();
            self.query_box(&Aabb::new(p - Vec3::splat(r), p + Vec3::splat(r)), &mut cands);
            if let Some((t, d)) = nearest(&cands) {
                if d <= r {
                    return Some((t, d));
                }
                cands.clear();
                self.query_box(&Aabb::new(p - Vec3::splat(d), p + Vec3::splat(d)), &mut cands);
                return nearest(&cands).or(Some((t, d)));
            }
            if !r.is_finite() {
                return None;
            }
            r *= 2.0;
        }
    }

    /// Bytes held by this structure.
    pub fn memory_bytes(&self) -> usize {
        self.tris.len() * (36 + 12 + 4) + self.bvh.memory_bytes()
    }
}
