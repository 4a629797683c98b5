//! A bounding-volume hierarchy over a mesh's triangles: box-overlap queries (which triangles
//! may cross this cell) and nearest ray hits.
//!
//! Built top-down with a binned surface-area heuristic over triangle centroids, stored as a
//! flat array of 32-byte nodes (a node's left child follows it; the right child's index is
//! stored), leaves referencing ranges of a triangle-index array.
//!
//! ```
//! use octex::{mesh, Aabb};
//! use glam::Vec3;
//! let m = mesh::builtin("square").unwrap();
//! let bvh = mesh::Bvh::new(&m);
//! let mut hits = Vec::new();
//! bvh.query_box(&Aabb::new(Vec3::new(0.9, 0.9, -0.1), Vec3::new(1.1, 1.1, 0.1)), &mut hits);
//! assert!(!hits.is_empty());
//! let hit = bvh.raycast(Vec3::new(0.25, 0.5, 1.0), Vec3::NEG_Z, 10.0).unwrap();
//! assert!((hit.t - 1.0).abs() < 1e-6);
//! ```

use glam::{Vec2, Vec3};

use super::Mesh;
use crate::geom::Aabb;

/// Triangles per leaf at most (a leaf test is cheap; deeper trees cost memory and pointer
/// chasing).
const MAX_LEAF: usize = 4;
/// Depth beyond which splits halve the triangle list instead of using the SAH, so that the
/// tree is at most `SAH_DEPTH + 32` deep and the fixed traversal stacks (64) never overflow.
const SAH_DEPTH: usize = 24;
/// SAH bins per axis: enough for near-optimal splits at a fraction of a full sweep's cost.
const BINS: usize = 16;

/// One node: its bounds and either two children or a triangle range.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Node {
    min: [f32; 3],
    /// For an inner node, the index of the right child (the left one is the next node); for
    /// a leaf, the first entry in `Bvh::tri_index`.
    start_or_right: u32,
    max: [f32; 3],
    /// 0 for an inner node, else the number of triangles in the leaf.
    count: u32,
}

/// A ray hit: distance along the ray, the triangle, and barycentric coordinates `(u, v)` of
/// the hit point: `p = (1 - u - v) a + u b + v c` for the triangle's corners `a, b, c`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayHit {
    /// Ray parameter of the hit: `origin + t * dir` (in units of `dir`'s length).
    pub t: f32,
    /// The triangle hit (index into `Mesh::triangles`).
    pub triangle: u32,
    /// Barycentric coordinates of the hit (weights of the second and third corners).
    pub bary: Vec2,
}

/// A bounding-volume hierarchy over a mesh's triangles, with a copy of the triangle corners
/// (so queries need no mesh).
#[derive(Debug, Clone, Default)]
pub struct Bvh {
    nodes: Vec<Node>,
    /// Triangle indices, grouped by leaf.
    tri_index: Vec<u32>,
    /// Corners of every triangle, indexed by triangle.
    tris: Vec<[Vec3; 3]>,
}

impl Bvh {
    /// Builds the hierarchy over all triangles of `mesh`.
    ///
    /// # Complexity
    /// O(n log n) time, O(n) memory for n triangles.
    pub fn new(mesh: &Mesh) -> Self {
        let tris: Vec<[Vec3; 3]> = (0..mesh.triangles.len()).map(|t| mesh.triangle(t)).collect();
        Self::from_triangles(tris)
    }

    /// Builds the hierarchy over a triangle soup (triangle `i` is `tris[i]`).
    pub fn from_triangles(tris: Vec<[Vec3; 3]>) -> Self {
        let n = tris.len();
        let mut bvh = Bvh { nodes: Vec::with_capacity(2 * n / MAX_LEAF + 1), tri_index: (0..n as u32).collect(), tris };
        if n == 0 {
            return bvh;
        }
        let boxes: Vec<Aabb> = bvh.tris.iter().map(tri_box).collect();
        let centroids: Vec<Vec3> = boxes.iter().map(|b| b.center()).collect();
        let mut index = std::mem::take(&mut bvh.tri_index);
        bvh.build(&mut index, 0, 0, &boxes, &centroids);
        bvh.tri_index = index;
        bvh
    }

    /// Builds the subtree over `idx` (a slice of `tri_index` starting at `offset`) and
    /// returns its node index.
    fn build(&mut self, idx: &mut [u32], offset: usize, depth: usize, boxes: &[Aabb], cent: &[Vec3]) -> u32 {
        let mut bounds = Aabb::EMPTY;
        let mut cbounds = Aabb::EMPTY;
        for &i in idx.iter() {
            bounds = bounds.union(&boxes[i as usize]);
            cbounds.grow(cent[i as usize]);
        }
        let me = self.nodes.len() as u32;
        self.nodes.push(Node {
            min: bounds.min.into(),
            start_or_right: offset as u32,
            max: bounds.max.into(),
            count: idx.len() as u32,
        });
        if idx.len() <= MAX_LEAF {
            return me;
        }
        let split = if depth < SAH_DEPTH { sah_split(idx, boxes, cent, &cbounds, &bounds) } else { None };
        let mid = match split {
            Some((axis, pos)) => {
                let mut mid = partition(idx, |i| cent[i as usize][axis] < pos);
                if mid == 0 || mid == idx.len() {
                    mid = idx.len() / 2;
                }
                mid
            }
            None => {
                // All centroids coincide (or the split is not worth it): a leaf if small
                // enough, else an arbitrary halving.
                if idx.len() <= 4 * MAX_LEAF && depth < SAH_DEPTH {
                    return me;
                }
                idx.len() / 2
            }
        };
        let (left, right) = idx.split_at_mut(mid);
        self.build(left, offset, depth + 1, boxes, cent);
        let r = self.build(right, offset + mid, depth + 1, boxes, cent);
        let node = &mut self.nodes[me as usize];
        node.start_or_right = r;
        node.count = 0;
        me
    }

    /// Number of triangles indexed.
    pub fn triangle_count(&self) -> usize {
        self.tris.len()
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// The corners of triangle `t`.
    ///
    /// # Panics
    /// When `t` is out of range.
    #[inline]
    pub fn triangle(&self, t: u32) -> [Vec3; 3] {
        self.tris[t as usize]
    }

    /// The bounds of all triangles (empty for an empty mesh).
    pub fn bounds(&self) -> Aabb {
        self.nodes.first().map_or(Aabb::EMPTY, node_box)
    }

    /// Appends to `out` every triangle whose bounding box overlaps `query` (boxes touching
    /// count). Callers needing exactness follow up with an exact triangle-box test.
    pub fn query_box(&self, query: &Aabb, out: &mut Vec<u32>) {
        if self.nodes.is_empty() {
            return;
        }
        let mut stack = [0u32; 64];
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let ni = stack[sp];
            let node = &self.nodes[ni as usize];
            if !node_box(node).overlaps(query) {
                continue;
            }
            if node.count > 0 {
                let s = node.start_or_right as usize;
                for &t in &self.tri_index[s..s + node.count as usize] {
                    if tri_box(&self.tris[t as usize]).overlaps(query) {
                        out.push(t);
                    }
                }
            } else if sp + 2 <= stack.len() {
                stack[sp] = node.start_or_right;
                stack[sp + 1] = ni + 1;
                sp += 2;
            }
        }
    }

    /// The nearest hit of the ray `origin + t dir` with `0 <= t <= t_max` (Möller-Trumbore;
    /// both triangle sides count). `dir` need not be unit length.
    pub fn raycast(&self, origin: Vec3, dir: Vec3, t_max: f32) -> Option<RayHit> {
        if self.nodes.is_empty() || t_max.is_nan() || t_max < 0.0 {
            return None;
        }
        let inv = dir.recip();
        let mut best: Option<RayHit> = None;
        let mut t_best = t_max;
        let mut stack = [0u32; 64];
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let ni = stack[sp];
            let node = &self.nodes[ni as usize];
            if slab(node, origin, inv, t_best).is_none() {
                continue;
            }
            if node.count > 0 {
                let s = node.start_or_right as usize;
                for &t in &self.tri_index[s..s + node.count as usize] {
                    if let Some((th, u, v)) = intersect(&self.tris[t as usize], origin, dir) {
                        if th <= t_best {
                            t_best = th;
                            best = Some(RayHit { t: th, triangle: t, bary: Vec2::new(u, v) });
                        }
                    }
                }
            } else if sp + 2 <= stack.len() {
                // Visit the nearer child first.
                let (l, r) = (ni + 1, node.start_or_right);
                let dl = slab(&self.nodes[l as usize], origin, inv, t_best);
                let dr = slab(&self.nodes[r as usize], origin, inv, t_best);
                match (dl, dr) {
                    (Some(a), Some(b)) => {
                        let (near, far) = if a <= b { (l, r) } else { (r, l) };
                        stack[sp] = far;
                        stack[sp + 1] = near;
                        sp += 2;
                    }
                    (Some(_), None) => {
                        stack[sp] = l;
                        sp += 1;
                    }
                    (None, Some(_)) => {
                        stack[sp] = r;
                        sp += 1;
                    }
                    (None, None) => {}
                }
            }
        }
        best
    }

    /// Bytes of memory held (nodes, triangle indices and corner copies).
    pub fn memory_bytes(&self) -> usize {
        self.nodes.capacity() * std::mem::size_of::<Node>()
            + self.tri_index.capacity() * 4
            + self.tris.capacity() * std::mem::size_of::<[Vec3; 3]>()
    }
}

#[inline]
fn node_box(n: &Node) -> Aabb {
    Aabb { min: Vec3::from(n.min), max: Vec3::from(n.max) }
}

#[inline]
fn tri_box(t: &[Vec3; 3]) -> Aabb {
    Aabb { min: t[0].min(t[1]).min(t[2]), max: t[0].max(t[1]).max(t[2]) }
}

/// The bounding box [`Bvh::query_box`] tests a triangle by.
#[inline]
pub(crate) fn triangle_box(t: &[Vec3; 3]) -> Aabb {
    tri_box(t)
}

/// Ray-box slab test; the entry distance when the ray meets the box within `0..=t_max`.
#[inline]
fn slab(n: &Node, o: Vec3, inv: Vec3, t_max: f32) -> Option<f32> {
    let t0 = (Vec3::from(n.min) - o) * inv;
    let t1 = (Vec3::from(n.max) - o) * inv;
    // A ray parallel to a slab (dir = 0 on that axis, inv = inf) gives 0 * inf = NaN when its
    // origin lies in the slab's plane: such axes are tested by position instead.
    let mut enter = 0.0f32;
    let mut exit = t_max;
    for a in 0..3 {
        if inv[a].is_infinite() {
            // Parallel to this slab: inside it or never.
            if o[a] < n.min[a] || o[a] > n.max[a] {
                return None;
            }
            continue;
        }
        let (lo, hi) = (t0[a].min(t1[a]), t0[a].max(t1[a]));
        enter = enter.max(lo);
        exit = exit.min(hi);
    }
    (enter <= exit * (1.0 + 4.0 * f32::EPSILON)).then_some(enter)
}

/// Möller-Trumbore: `(t, u, v)` when the ray meets the triangle at `t >= 0`.
#[inline]
fn intersect(tri: &[Vec3; 3], o: Vec3, d: Vec3) -> Option<(f32, f32, f32)> {
    let e1 = tri[1] - tri[0];
    let e2 = tri[2] - tri[0];
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-20 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - tri[0];
    // A ray through a shared edge must hit one of its two triangles: rounding can put it
    // just outside both, so the edges get a tolerance of a few ulps.
    const EDGE_EPS: f32 = 1e-6;
    let u = s.dot(p) * inv;
    if !(-EDGE_EPS..=1.0 + EDGE_EPS).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = d.dot(q) * inv;
    if v < -EDGE_EPS || u + v > 1.0 + EDGE_EPS {
        return None;
    }
    let t = e2.dot(q) * inv;
    (t >= 0.0).then_some((t, u, v))
}

/// In-place partition; returns the number of elements for which `pred` holds (moved first).
fn partition(idx: &mut [u32], pred: impl Fn(u32) -> bool) -> usize {
    let mut k = 0;
    for i in 0..idx.len() {
        if pred(idx[i]) {
            idx.swap(i, k);
            k += 1;
        }
    }
    k
}

fn half_area(b: &Aabb) -> f32 {
    if b.is_empty() {
        return 0.0;
    }
    let e = b.extent();
    e.x * e.y + e.y * e.z + e.z * e.x
}

/// Binned SAH: the best `(axis, position)` to split centroids at, or `None` when no split
/// beats a leaf (or all centroids coincide).
fn sah_split(idx: &[u32], boxes: &[Aabb], cent: &[Vec3], cb: &Aabb, bounds: &Aabb) -> Option<(usize, f32)> {
    let mut best: Option<(f32, usize, f32)> = None;
    let ext = cb.extent();
    for axis in 0..3 {
        if ext[axis].is_nan() || ext[axis] <= 0.0 {
            continue;
        }
        let mut bin_box = [Aabb::EMPTY; BINS];
        let mut bin_n = [0u32; BINS];
        let scale = BINS as f32 / ext[axis];
        for &i in idx {
            let b = (((cent[i as usize][axis] - cb.min[axis]) * scale) as usize).min(BINS - 1);
            bin_n[b] += 1;
            bin_box[b] = bin_box[b].union(&boxes[i as usize]);
        }
        // Sweep from the right to get suffix costs.
        let mut right_cost = [0f32; BINS];
        let (mut rb, mut rn) = (Aabb::EMPTY, 0u32);
        for b in (1..BINS).rev() {
            rb = rb.union(&bin_box[b]);
            rn += bin_n[b];
            right_cost[b] = half_area(&rb) * rn as f32;
        }
        let (mut lb, mut ln) = (Aabb::EMPTY, 0u32);
        for b in 0..BINS - 1 {
            lb = lb.union(&bin_box[b]);
            ln += bin_n[b];
            if ln == 0 || ln as usize == idx.len() {
                continue;
            }
            let cost = half_area(&lb) * ln as f32 + right_cost[b + 1];
            if best.is_none_or(|(c, _, _)| cost < c) {
                best = Some((cost, axis, cb.min[axis] + (b + 1) as f32 / scale));
            }
        }
    }
    let (cost, axis, pos) = best?;
    // Leaf cost: intersecting every triangle; a split costs one more traversal step.
    let leaf = half_area(bounds) * idx.len() as f32;
    (cost < leaf || idx.len() > 4 * MAX_LEAF).then_some((axis, pos))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_mesh_gives_no_hits() {
        let b = Bvh::new(&Mesh::default());
        let mut out = Vec::new();
        b.query_box(&Aabb::new(Vec3::splat(-1.0), Vec3::ONE), &mut out);
        assert!(out.is_empty());
        assert!(b.raycast(Vec3::ZERO, Vec3::X, 1.0).is_none());
    }
}
