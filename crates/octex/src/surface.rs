//! [`Surface`]: a mesh's reference geometry prepared for cell/surface queries.

use glam::Vec3;

use crate::geom::Aabb;
use crate::mesh::Mesh;

/// A mesh's reference-pose triangles with unit face normals and a spatial index, shared by
/// the tree (potential children, areas), baking and painting.
#[derive(Debug, Clone)]
pub struct Surface {
    tris: Vec<[Vec3; 3]>,
    normals: Vec<Vec3>,
    areas: Vec<f32>,
    bounds: Aabb,
    fingerprint: u64,
    index: TriangleIndex,
}

impl Surface {
    /// Prepares `mesh` (its reference pose).
    pub fn new(mesh: &Mesh) -> Surface {
        let tris: Vec<[Vec3; 3]> = (0..mesh.triangles.len()).map(|t| mesh.triangle(t)).collect();
        let normals =
            tris.iter().map(|t| (t[1] - t[0]).cross(t[2] - t[0]).try_normalize().unwrap_or(Vec3::Z)).collect();
        let areas = tris.iter().map(|t| 0.5 * (t[1] - t[0]).cross(t[2] - t[0]).length()).collect();
        let index = TriangleIndex::new(&tris);
        Surface { bounds: mesh.bounds(), fingerprint: mesh.fingerprint(), tris, normals, areas, index }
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
        self.index.query(&self.tris, b, out);
    }

    /// Bytes held by this structure.
    pub fn memory_bytes(&self) -> usize {
        self.tris.len() * (36 + 12 + 4) + self.index.memory_bytes()
    }
}

/// A bounding-volume hierarchy over triangle bounds (median split, flat array).
#[derive(Debug, Clone, Default)]
struct TriangleIndex {
    nodes: Vec<IndexNode>,
    order: Vec<u32>,
}

#[derive(Debug, Clone, Copy)]
struct IndexNode {
    bounds: Aabb,
    /// Leaf: first index into `order`; inner: index of the right child (left is next).
    start: u32,
    /// Leaf: triangle count; inner: 0.
    count: u32,
}

const LEAF_SIZE: usize = 4;

impl TriangleIndex {
    fn new(tris: &[[Vec3; 3]]) -> TriangleIndex {
        let mut order: Vec<u32> = (0..tris.len() as u32).collect();
        let boxes: Vec<Aabb> =
            tris.iter().map(|t| Aabb::new(t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]))).collect();
        let mut nodes = Vec::with_capacity(2 * tris.len() / LEAF_SIZE + 1);
        if !tris.is_empty() {
            Self::build(&boxes, &mut order, 0, &mut nodes);
        }
        TriangleIndex { nodes, order }
    }

    fn build(boxes: &[Aabb], order: &mut [u32], offset: u32, nodes: &mut Vec<IndexNode>) -> usize {
        let mut b = Aabb::EMPTY;
        let mut cb = Aabb::EMPTY;
        for &t in order.iter() {
            b = b.union(&boxes[t as usize]);
            cb.grow(boxes[t as usize].center());
        }
        let me = nodes.len();
        nodes.push(IndexNode { bounds: b, start: offset, count: order.len() as u32 });
        if order.len() <= LEAF_SIZE {
            return me;
        }
        let e = cb.extent();
        let axis = if e.x >= e.y && e.x >= e.z {
            0
        } else if e.y >= e.z {
            1
        } else {
            2
        };
        let mid = order.len() / 2;
        order.select_nth_unstable_by(mid, |&a, &c| {
            boxes[a as usize].center()[axis].total_cmp(&boxes[c as usize].center()[axis])
        });
        let (left, right) = order.split_at_mut(mid);
        Self::build(boxes, left, offset, nodes);
        let r = Self::build(boxes, right, offset + mid as u32, nodes);
        nodes[me].start = r as u32;
        nodes[me].count = 0;
        me
    }

    fn query(&self, _tris: &[[Vec3; 3]], b: &Aabb, out: &mut Vec<u32>) {
        if self.nodes.is_empty() {
            return;
        }
        // Depth is at most log2(n / LEAF_SIZE) + 1 < 64 for any u32 triangle count.
        let mut stack = [0u32; 64];
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let i = stack[sp];
            let n = self.nodes[i as usize];
            if !n.bounds.overlaps(b) {
                continue;
            }
            if n.count > 0 {
                out.extend_from_slice(&self.order[n.start as usize..(n.start + n.count) as usize]);
            } else {
                stack[sp] = i + 1;
                stack[sp + 1] = n.start;
                sp += 2;
            }
        }
    }

    fn memory_bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<IndexNode>() + self.order.len() * 4
    }
}
