//! Small geometric types and exact triangle-box predicates shared by the tree, baking,
//! painting and rendering.

use glam::{Vec3, Vec3A};

/// An axis-aligned box, `min` inclusive, `max` inclusive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Lower corner.
    pub min: Vec3,
    /// Upper corner.
    pub max: Vec3,
}

impl Aabb {
    /// The empty box (min = +inf, max = -inf); `grow` makes it real.
    pub const EMPTY: Aabb = Aabb { min: Vec3::splat(f32::INFINITY), max: Vec3::splat(f32::NEG_INFINITY) };

    /// A box from its corners.
    pub fn new(min: Vec3, max: Vec3) -> Self {
        Aabb { min, max }
    }

    /// A cube from its lower corner and edge length.
    pub fn cube(origin: Vec3, size: f32) -> Self {
        Aabb { min: origin, max: origin + Vec3::splat(size) }
    }

    /// Grows the box to hold `p`.
    pub fn grow(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    /// The union of two boxes.
    pub fn union(&self, o: &Aabb) -> Aabb {
        Aabb { min: self.min.min(o.min), max: self.max.max(o.max) }
    }

    /// True when the box holds no point.
    pub fn is_empty(&self) -> bool {
        self.min.x > self.max.x || self.min.y > self.max.y || self.min.z > self.max.z
    }

    /// Edge lengths.
    pub fn extent(&self) -> Vec3 {
        self.max - self.min
    }

    /// Centre point.
    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }

    /// True when the boxes share at least one point.
    pub fn overlaps(&self, o: &Aabb) -> bool {
        self.min.cmple(o.max).all() && o.min.cmple(self.max).all()
    }

    /// True when `p` lies inside or on the box.
    pub fn contains(&self, p: Vec3) -> bool {
        self.min.cmple(p).all() && p.cmple(self.max).all()
    }

    /// Corner `k` of the box (0..8; bit 0: the max x, bit 1: the max y, bit 2: the max z).
    #[inline]
    pub fn corner(&self, k: usize) -> Vec3 {
        Vec3::new(
            if k & 1 != 0 { self.max.x } else { self.min.x },
            if k & 2 != 0 { self.max.y } else { self.min.y },
            if k & 4 != 0 { self.max.z } else { self.min.z },
        )
    }

    /// The child box of a cube for `octant` (bit 0: +x half, bit 1: +y, bit 2: +z).
    pub fn octant(&self, octant: usize) -> Aabb {
        let c = self.center();
        let mut min = self.min;
        let mut max = c;
        if octant & 1 != 0 {
            min.x = c.x;
            max.x = self.max.x;
        }
        if octant & 2 != 0 {
            min.y = c.y;
            max.y = self.max.y;
        }
        if octant & 4 != 0 {
            min.z = c.z;
            max.z = self.max.z;
        }
        Aabb { min, max }
    }
}

/// A triangle clipped to a box: the area of the part inside and that part's centroid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClippedPiece {
    /// Area of the triangle inside the box.
    pub area: f32,
    /// Area-weighted centroid of the inside part.
    pub centroid: Vec3,
}

/// Exact triangle/box overlap by the separating-axis theorem (Akenine-Möller 2001): the 3 box
/// axes, the triangle normal and the 9 edge cross products. Touching counts as overlap.
pub fn triangle_box_overlap(tri: &[Vec3; 3], b: &Aabb) -> bool {
    let c = b.center();
    let h = b.extent() * 0.5;
    let v0 = tri[0] - c;
    let v1 = tri[1] - c;
    let v2 = tri[2] - c;
    // Box axes.
    let mn = v0.min(v1).min(v2);
    let mx = v0.max(v1).max(v2);
    if mn.x > h.x || mx.x < -h.x || mn.y > h.y || mx.y < -h.y || mn.z > h.z || mx.z < -h.z {
        return false;
    }
    let e = [v1 - v0, v2 - v1, v0 - v2];
    // Edge cross axes.
    for edge in e {
        for axis in [Vec3::X, Vec3::Y, Vec3::Z] {
            let a = axis.cross(edge);
            if a == Vec3::ZERO {
                continue;
            }
            let p0 = v0.dot(a);
            let p1 = v1.dot(a);
            let p2 = v2.dot(a);
            let r = h.x * a.x.abs() + h.y * a.y.abs() + h.z * a.z.abs();
            if p0.min(p1).min(p2) > r || p0.max(p1).max(p2) < -r {
                return false;
            }
        }
    }
    // Triangle plane.
    let n = e[0].cross(e[1]);
    let d = n.dot(v0);
    let r = h.x * n.x.abs() + h.y * n.y.abs() + h.z * n.z.abs();
    d.abs() <= r
}

/// Clips a triangle to a box (Sutherland-Hodgman against the six faces), writing the
/// inside polygon's vertices to `out` (at most 9) and returning how many there are (0 when
/// nothing of positive extent is inside).
pub fn clip_polygon(tri: &[Vec3; 3], b: &Aabb, out: &mut [Vec3; 12]) -> usize {
    let tmin = tri[0].min(tri[1]).min(tri[2]);
    let tmax = tri[0].max(tri[1]).max(tri[2]);
    if tmin.cmpgt(b.max).any() || tmax.cmplt(b.min).any() {
        return 0;
    }
    out[..3].copy_from_slice(tri);
    if tmin.cmpge(b.min).all() && tmax.cmple(b.max).all() {
        return 3;
    }
    let mut tmp = [Vec3::ZERO; 12];
    let mut n = 3usize;
    for axis in 0..3 {
        for side in 0..2 {
            let (lim, keep_below) = if side == 0 { (b.min[axis], false) } else { (b.max[axis], true) };
            // Planes the triangle lies wholly inside of cut nothing (the clipped polygon stays
            // inside the triangle): most triangles cross one or two of the six.
            if (keep_below && tmax[axis] <= lim) || (!keep_below && tmin[axis] >= lim) {
                continue;
            }
            let inside = |p: Vec3| if keep_below { p[axis] <= lim } else { p[axis] >= lim };
            let mut m = 0usize;
            for i in 0..n {
                let a = out[i];
                let c = out[(i + 1) % n];
                let ia = inside(a);
                let ic = inside(c);
                if ia {
                    tmp[m] = a;
                    m += 1;
                }
                if ia != ic {
                    let t = (lim - a[axis]) / (c[axis] - a[axis]);
                    let mut q = a + (c - a) * t;
                    q[axis] = lim;
                    tmp[m] = q;
                    m += 1;
                }
            }
            n = m;
            if n < 3 {
                return 0;
            }
            out[..n].copy_from_slice(&tmp[..n]);
        }
    }
    n
}

/// Clips a triangle to a box and returns the area and centroid of the part inside, or
/// `None` when nothing of positive area is inside.
pub fn clip_triangle(tri: &[Vec3; 3], b: &Aabb) -> Option<ClippedPiece> {
    let mut poly = [Vec3::ZERO; 12];
    let n = clip_polygon(tri, b, &mut poly);
    if n < 3 {
        return None;
    }
    let mut area = 0.0f32;
    let mut centroid = Vec3::ZERO;
    for i in 1..n - 1 {
        let a = 0.5 * (poly[i] - poly[0]).cross(poly[i + 1] - poly[0]).length();
        area += a;
        centroid += (poly[0] + poly[i] + poly[i + 1]) * (a / 3.0);
    }
    if area <= 0.0 {
        return None;
    }
    Some(ClippedPiece { area, centroid: centroid / area })
}

/// Coordinate `A` of `p` (the axis a compile-time constant: no branch on it).
#[inline(always)]
fn lane<const A: usize>(p: Vec3A) -> f32 {
    match A {
        0 => p.x,
        1 => p.y,
        _ => p.z,
    }
}

/// `p` with coordinate `A` set to `v`.
#[inline(always)]
fn with_lane<const A: usize>(p: Vec3A, v: f32) -> Vec3A {
    match A {
        0 => Vec3A::new(v, p.y, p.z),
        1 => Vec3A::new(p.x, v, p.z),
        _ => Vec3A::new(p.x, p.y, v),
    }
}

/// Splits a convex polygon by the plane `p[A] = 0` into the parts below and above it.
fn split_polygon<const A: usize>(poly: &[Vec3A], below: &mut [Vec3A; 16], above: &mut [Vec3A; 16]) -> (usize, usize) {
    let (mut nb, mut na) = (0usize, 0usize);
    let n = poly.len();
    for i in 0..n {
        let a = poly[i];
        let c = if i + 1 < n { poly[i + 1] } else { poly[0] };
        let (da, dc) = (lane::<A>(a), lane::<A>(c));
        if da <= 0.0 && nb < 16 {
            below[nb] = a;
            nb += 1;
        }
        if da >= 0.0 && na < 16 {
            above[na] = a;
            na += 1;
        }
        if (da < 0.0 && dc > 0.0) || (da > 0.0 && dc < 0.0) {
            let t = da / (da - dc);
            let q = with_lane::<A>(a + (c - a) * t, 0.0);
            if nb < 16 {
                below[nb] = q;
                nb += 1;
            }
            if na < 16 {
                above[na] = q;
                na += 1;
            }
        }
    }
    (nb, na)
}

fn polygon_area(poly: &[Vec3A]) -> f32 {
    if poly.len() < 3 {
        return 0.0;
    }
    let mut cross = Vec3A::ZERO;
    for i in 1..poly.len() - 1 {
        cross += (poly[i] - poly[0]).cross(poly[i + 1] - poly[0]);
    }
    // The length in f64: its square overflows f32 once coordinates pass about 1e9.
    (0.5 * glam::Vec3::from(cross).as_dvec3().length()) as f32
}

/// The unit normal of a triangle (from its winding), computed in f64 so that large
/// coordinates do not overflow; `None` for a degenerate triangle.
pub fn triangle_normal_f64(tri: &[glam::Vec3; 3]) -> Option<glam::Vec3> {
    let [a, b, c] = tri.map(|v| v.as_dvec3());
    (b - a).cross(c - a).try_normalize().map(|n| n.as_vec3())
}

/// The area of a triangle, computed in f64 throughout (in f32 the cross product's squared
/// length overflows for coordinates past about 1e9, and its components past about 1e19).
pub fn triangle_area_f64(tri: &[glam::Vec3; 3]) -> f64 {
    let [a, b, c] = tri.map(|v| v.as_dvec3());
    0.5 * (b - a).cross(c - a).length()
}

/// One Sutherland-Hodgman step: the part of the convex polygon `src` on the kept side of
/// the plane `p[A] = lim`, written to `dst`; returns its vertex count.
#[inline]
fn clip_plane<const A: usize>(src: &[Vec3A], dst: &mut [Vec3A; 12], lim: f32, keep_below: bool) -> usize {
    let inside = |p: Vec3A| if keep_below { lane::<A>(p) <= lim } else { lane::<A>(p) >= lim };
    let n = src.len();
    let mut m = 0usize;
    for i in 0..n {
        let a = src[i];
        let c = if i + 1 < n { src[i + 1] } else { src[0] };
        let (ia, ic) = (inside(a), inside(c));
        if ia && m < 12 {
            dst[m] = a;
            m += 1;
        }
        if ia != ic && m < 12 {
            let t = (lim - lane::<A>(a)) / (lane::<A>(c) - lane::<A>(a));
            dst[m] = with_lane::<A>(a + (c - a) * t, lim);
            m += 1;
        }
    }
    m
}

/// Clips the polygon in `src` (`n` vertices) by the two faces of the box `lo..hi` across axis
/// `A` that the triangle's bounds `tmin..tmax` cross; the result ends in `src`. Returns the
/// vertex count (below 3: nothing left).
#[inline]
fn clip_axis<'a, const A: usize>(
    src: &mut &'a mut [Vec3A; 12],
    dst: &mut &'a mut [Vec3A; 12],
    mut n: usize,
    tmin: Vec3A,
    tmax: Vec3A,
    (lo, hi): (Vec3A, Vec3A),
) -> usize {
    for keep_below in [false, true] {
        let lim = if keep_below { lane::<A>(hi) } else { lane::<A>(lo) };
        // Planes the triangle lies wholly inside of cut nothing (the clipped polygon stays
        // inside the triangle): most triangles cross one or two of the six.
        if (keep_below && lane::<A>(tmax) <= lim) || (!keep_below && lane::<A>(tmin) >= lim) {
            continue;
        }
        n = clip_plane::<A>(&src[..n], dst, lim, keep_below);
        if n < 3 {
            return n;
        }
        std::mem::swap(src, dst);
    }
    n
}

/// The area of a triangle inside each octant of a box centred on the origin (`half` is the
/// box's half extent): [`octant_areas_in`] of the box `-half..half`.
pub fn octant_areas(tri: &[Vec3; 3], half: Vec3) -> [f32; 8] {
    octant_areas_in(tri, -half, half)
}

/// The area of a triangle inside each octant of the box `lo..hi`, which contains the origin,
/// split at the origin: the triangle is clipped to the box once, then split by the three
/// planes through the origin, instead of being clipped eight times. `tri` must be in the
/// coordinates of the box's (rounded) centre, and `lo`, `hi` the box's own corners in them
/// (`cell.min - c`, `cell.max - c`), not a symmetric half extent: in f32 the two differ by
/// a rounding of the centre, and for a surface nearly parallel to a face that moves where it
/// leaves the cell by many times the rounding (3% of an octant's area at depth 14), so that
/// children's areas would not add up to their parent's. Octant bits: 1 = +x, 2 = +y,
/// 4 = +z. (In SIMD vectors: the tree computes this for every triangle of every cell it
/// splits.)
pub fn octant_areas_in(tri: &[Vec3; 3], lo: Vec3, hi: Vec3) -> [f32; 8] {
    let mut out = [0.0f32; 8];
    for_octant_pieces(tri, lo, hi, 0xff, |o, piece| out[o] += polygon_area(piece));
    out
}

/// Calls `f(octant, piece)` for each piece of a triangle inside an octant of the box
/// `lo..hi` (in the coordinates [`octant_areas_in`] asks for) that `mask` names (octant
/// bits as there): the triangle is clipped to the box once and split by the three centre
/// planes, so probing several octants costs about one clip. A piece is a convex polygon
/// of at least three vertices, possibly of zero area; one lying in a centre plane is passed
/// for both sides.
pub fn for_octant_pieces(tri: &[Vec3; 3], lo: Vec3, hi: Vec3, mask: u8, mut f: impl FnMut(usize, &[Vec3A])) {
    let t = [Vec3A::from(tri[0]), Vec3A::from(tri[1]), Vec3A::from(tri[2])];
    let tmin = t[0].min(t[1]).min(t[2]);
    let tmax = t[0].max(t[1]).max(t[2]);
    let bx = (Vec3A::from(lo), Vec3A::from(hi));
    if mask == 0 || tmin.cmpgt(bx.1).any() || tmax.cmplt(bx.0).any() {
        return;
    }
    // The octants the triangle's bounds reach (by the signs of its bounds on each axis):
    // those above the axis's centre plane when the bounds end above it, those below when
    // they start below it. `UPPER[a]`: the octants with bit `a` set.
    const UPPER: [u8; 3] = [0xaa, 0xcc, 0xf0];
    let reach = |lo_pos: bool, hi_pos: bool, axis: usize| -> u8 {
        (if hi_pos { UPPER[axis] } else { 0 }) | (if lo_pos { 0 } else { !UPPER[axis] })
    };
    let reached = reach(tmin.x > 0.0, tmax.x >= 0.0, 0)
        & reach(tmin.y > 0.0, tmax.y >= 0.0, 1)
        & reach(tmin.z > 0.0, tmax.z >= 0.0, 2);
    if reached & mask == 0 {
        return;
    }
    let (mut a, mut b) = ([Vec3A::ZERO; 12], [Vec3A::ZERO; 12]);
    a[..3].copy_from_slice(&t);
    let (mut src, mut dst) = (&mut a, &mut b);
    let mut n = clip_axis::<0>(&mut src, &mut dst, 3, tmin, tmax, bx);
    if n >= 3 {
        n = clip_axis::<1>(&mut src, &mut dst, n, tmin, tmax, bx);
    }
    if n >= 3 {
        n = clip_axis::<2>(&mut src, &mut dst, n, tmin, tmax, bx);
    }
    if n < 3 {
        return;
    }
    split_into_octants::<0, _>(&src[..n], 0, mask, &mut f);
}

/// Whether an octant of `mask` has the bits `octant` on the axes below `axes` (bits
/// `0..axes` fixed so far).
#[inline]
fn mask_reaches(mask: u8, octant: usize, axes: usize) -> bool {
    // The octants whose low `axes` bits are `octant`: every octant, every other one, every
    // fourth one or that octant alone, from `octant` on.
    const EVERY: [u8; 4] = [0xff, 0x55, 0x11, 0x01];
    mask & (EVERY[axes] << octant) != 0
}

/// Splits the convex polygon `poly` by the centre planes from axis `A` on, passing each
/// piece to `f` with its octant (`octant`: the bits fixed so far), for the octants of
/// `mask`. A polygon on one side of a plane is passed on whole (most are, deep down); one
/// lying in the plane counts on both sides, as [`split_polygon`] has it.
fn split_into_octants<const A: usize, F: FnMut(usize, &[Vec3A])>(poly: &[Vec3A], octant: usize, mask: u8, f: &mut F) {
    let next = |poly: &[Vec3A], octant: usize, f: &mut F| {
        if !mask_reaches(mask, octant, A + 1) {
            return;
        }
        match A {
            0 => split_into_octants::<1, F>(poly, octant, mask, f),
            1 => split_into_octants::<2, F>(poly, octant, mask, f),
            _ => f(octant, poly),
        }
    };
    let (lo, hi) =
        poly.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), &p| (l.min(lane::<A>(p)), h.max(lane::<A>(p))));
    let up = octant | 1 << A;
    if hi <= 0.0 && lo < 0.0 {
        next(poly, octant, f);
    } else if lo >= 0.0 && hi > 0.0 {
        next(poly, up, f);
    } else if lo == 0.0 && hi == 0.0 {
        next(poly, octant, f);
        next(poly, up, f);
    } else {
        let mut below = [Vec3A::ZERO; 16];
        let mut above = [Vec3A::ZERO; 16];
        let (nb, na) = split_polygon::<A>(poly, &mut below, &mut above);
        next(&below[..nb], octant, f);
        next(&above[..na], up, f);
    }
}

/// The point of triangle `tri` closest to `p` (Ericson, *Real-Time Collision Detection*,
/// 5.1.5: by the Voronoi regions of its corners, edges and face).
pub fn closest_point_on_triangle(tri: &[Vec3; 3], p: Vec3) -> Vec3 {
    let [a, b, c] = *tri;
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = va + vb + vc;
    if denom.abs() < f32::MIN_POSITIVE {
        return a;
    }
    a + ab * (vb / denom) + ac * (vc / denom)
}

/// Barycentric coordinates of `p` (assumed in the triangle's plane) with respect to `tri`.
pub fn barycentric(tri: &[Vec3; 3], p: Vec3) -> Vec3 {
    let v0 = tri[1] - tri[0];
    let v1 = tri[2] - tri[0];
    let v2 = p - tri[0];
    let d00 = v0.dot(v0);
    let d01 = v0.dot(v1);
    let d11 = v1.dot(v1);
    let d20 = v2.dot(v0);
    let d21 = v2.dot(v1);
    let denom = d00 * d11 - d01 * d01;
    if denom.abs() < f32::MIN_POSITIVE {
        return Vec3::new(1.0, 0.0, 0.0);
    }
    let v = (d11 * d20 - d01 * d21) / denom;
    let w = (d00 * d21 - d01 * d20) / denom;
    Vec3::new(1.0 - v - w, v, w)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit() -> Aabb {
        Aabb::new(Vec3::ZERO, Vec3::ONE)
    }

    #[test]
    fn corners_are_the_eight_min_max_combinations() {
        let b = Aabb::new(Vec3::new(-1.0, 0.25, 3.0), Vec3::new(0.1, 0.7, 5.5));
        let mut seen: Vec<[f32; 3]> = (0..8).map(|k| b.corner(k).to_array()).collect();
        for x in [b.min.x, b.max.x] {
            for y in [b.min.y, b.max.y] {
                for z in [b.min.z, b.max.z] {
                    let at = seen.iter().position(|c| *c == [x, y, z]).expect("every combination is a corner");
                    seen.swap_remove(at);
                }
            }
        }
        assert!(seen.is_empty());
        // Bit 0 picks x, bit 1 y, bit 2 z, as `octant` does.
        assert_eq!(b.corner(1), Vec3::new(b.max.x, b.min.y, b.min.z));
        assert_eq!(b.corner(6), Vec3::new(b.min.x, b.max.y, b.max.z));
    }

    #[test]
    fn inside_triangle_keeps_its_area() {
        let t = [Vec3::new(0.1, 0.1, 0.5), Vec3::new(0.9, 0.1, 0.5), Vec3::new(0.1, 0.9, 0.5)];
        let p = clip_triangle(&t, &unit()).unwrap();
        assert!((p.area - 0.32).abs() < 1e-6);
        assert!(triangle_box_overlap(&t, &unit()));
    }

    #[test]
    fn half_clipped_square_triangle() {
        // Right triangle of area 2 from (0,0) to (2,0) to (0,2) at z = 0.5: inside the unit
        // box is the unit square minus nothing = 1.0 (the hypotenuse x+y=2 misses the box).
        let t = [Vec3::new(0.0, 0.0, 0.5), Vec3::new(2.0, 0.0, 0.5), Vec3::new(0.0, 2.0, 0.5)];
        let p = clip_triangle(&t, &unit()).unwrap();
        assert!((p.area - 1.0).abs() < 1e-5, "{}", p.area);
        assert!((p.centroid - Vec3::new(0.5, 0.5, 0.5)).length() < 1e-5);
    }

    #[test]
    fn closest_points_on_a_triangle_are_closest() {
        let t = [Vec3::new(0.0, 0.0, 0.0), Vec3::new(2.0, 0.0, 0.0), Vec3::new(0.0, 2.0, 0.0)];
        assert_eq!(closest_point_on_triangle(&t, Vec3::new(0.5, 0.5, 3.0)), Vec3::new(0.5, 0.5, 0.0));
        assert_eq!(closest_point_on_triangle(&t, Vec3::new(-1.0, -1.0, 0.0)), t[0]);
        assert_eq!(closest_point_on_triangle(&t, Vec3::new(3.0, -1.0, 1.0)), t[1]);
        assert!((closest_point_on_triangle(&t, Vec3::new(2.0, 2.0, 0.0)) - Vec3::new(1.0, 1.0, 0.0)).length() < 1e-6);
        // Against a brute-force search over a fine grid of the triangle.
        let mut x = 99u64;
        let mut next = || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (x >> 40) as f32 / (1u64 << 24) as f32 * 6.0 - 2.0
        };
        for _ in 0..200 {
            let p = Vec3::new(next(), next(), next() * 0.5);
            let q = closest_point_on_triangle(&t, p);
            let mut best = f32::INFINITY;
            for i in 0..=100 {
                for j in 0..=(100 - i) {
                    let g = t[0] + (t[1] - t[0]) * (i as f32 / 100.0) + (t[2] - t[0]) * (j as f32 / 100.0);
                    best = best.min(g.distance(p));
                }
            }
            assert!(q.distance(p) <= best + 1e-5 && q.distance(p) >= best - 0.03, "{p}: {q} {best}");
        }
    }

    #[test]
    fn sat_rejects_what_bounds_accept() {
        // The triangle's bounding box overlaps the unit box, the triangle does not.
        let t = [Vec3::new(1.5, -0.6, 0.5), Vec3::new(1.5, 1.6, 0.5), Vec3::new(-0.6, 1.5 + 0.6, 0.5)];
        let b = Aabb::new(Vec3::ZERO, Vec3::splat(0.4));
        assert!(!triangle_box_overlap(&t, &b));
        assert!(clip_triangle(&t, &b).is_none());
    }

    /// The area of `tri` inside `b`, clipped in double precision (the reference).
    fn area_in_box_f64(tri: &[Vec3; 3], b: &Aabb) -> f64 {
        let mut poly: Vec<[f64; 3]> = tri.iter().map(|v| [v.x as f64, v.y as f64, v.z as f64]).collect();
        for a in 0..3 {
            for (lim, below) in [(b.min[a] as f64, false), (b.max[a] as f64, true)] {
                let inside = |p: &[f64; 3]| if below { p[a] <= lim } else { p[a] >= lim };
                let mut out = Vec::new();
                for i in 0..poly.len() {
                    let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
                    if inside(&p) {
                        out.push(p);
                    }
                    if inside(&p) != inside(&q) {
                        let t = (lim - p[a]) / (q[a] - p[a]);
                        out.push(std::array::from_fn(|k| p[k] + (q[k] - p[k]) * t));
                    }
                }
                poly = out;
                if poly.len() < 3 {
                    return 0.0;
                }
            }
        }
        let mut s = [0.0f64; 3];
        for i in 1..poly.len() - 1 {
            let (u, v): ([f64; 3], [f64; 3]) = (
                std::array::from_fn(|k| poly[i][k] - poly[0][k]),
                std::array::from_fn(|k| poly[i + 1][k] - poly[0][k]),
            );
            s[0] += u[1] * v[2] - u[2] * v[1];
            s[1] += u[2] * v[0] - u[0] * v[2];
            s[2] += u[0] * v[1] - u[1] * v[0];
        }
        0.5 * (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt()
    }

    /// `mask_reaches` against its definition: some octant of `mask` has the low `axes` bits
    /// `octant`.
    #[test]
    fn mask_reaches_is_some_octant_with_those_low_bits() {
        for mask in 0..=255u8 {
            for axes in 0..=3usize {
                for octant in 0..1usize << axes {
                    let low = (1usize << axes) - 1;
                    let brute = (0..8usize).any(|o| mask & (1 << o) != 0 && o & low == octant);
                    assert_eq!(mask_reaches(mask, octant, axes), brute, "{mask:#x} {octant} {axes}");
                }
            }
        }
    }

    /// Regression: a triangle 750 cells wide, nearly parallel to the cell's bottom face,
    /// against a cell of 1.3e-4 at z = 1 (the built-in sphere at depth 14). A symmetric box
    /// around the rounded centre moved that face by one rounding, and where the surface
    /// leaves the cell by 2% of its width: 3% of an octant's area lost.
    #[test]
    fn octant_areas_of_a_large_triangle_are_exact_against_a_tiny_cell() {
        let tri = [
            Vec3::new(1.192_488_1e-8, 4.371_139e-8, 1.0),
            Vec3::new(0.098_017_43, 4.371_139e-8, 0.995_184_7),
            Vec3::new(0.097_545_45, 0.098_017_22, 0.990_392_6),
        ];
        let cell = Aabb::new(
            Vec3::new(0.005_014_559_3, 8.636_672e-5, 0.999_742_75),
            Vec3::new(0.005_143_953_5, 0.000_215_761_25, 0.999_872_15),
        );
        let c = cell.center();
        let local = [tri[0] - c, tri[1] - c, tri[2] - c];
        let fast = octant_areas_in(&local, cell.min - c, cell.max - c);
        let exact = |b: &Aabb| area_in_box_f64(&tri, b);
        let total = exact(&cell);
        assert!(total > 0.0);
        for o in 0..8 {
            let want = exact(&cell.octant(o));
            assert!((fast[o] as f64 - want).abs() <= 2e-3 * total, "octant {o}: {} vs {want}", fast[o]);
        }
    }

    proptest::proptest! {
        #[test]
        fn octant_areas_match_clipping_each_octant(
            a in proptest::array::uniform3(-1.5f32..1.5),
            b in proptest::array::uniform3(-1.5f32..1.5),
            c in proptest::array::uniform3(-1.5f32..1.5),
        ) {
            let t = [Vec3::from(a), Vec3::from(b), Vec3::from(c)];
            let cube = Aabb::new(Vec3::splat(-1.0), Vec3::ONE);
            let fast = octant_areas(&t, Vec3::ONE);
            let whole = 0.5 * (t[1] - t[0]).cross(t[2] - t[0]).length();
            for o in 0..8 {
                let slow = clip_triangle(&t, &cube.octant(o)).map_or(0.0, |p| p.area);
                proptest::prop_assert!((fast[o] - slow).abs() <= 1e-4 * whole.max(1e-3), "octant {o}: {} vs {slow}", fast[o]);
            }
        }

        #[test]
        fn octant_pieces_are_the_triangle_clipped_to_each_octant_asked_for(
            a in proptest::array::uniform3(-1.5f32..1.5),
            b in proptest::array::uniform3(-1.5f32..1.5),
            c in proptest::array::uniform3(-1.5f32..1.5),
            mask in 0u8..=255,
        ) {
            // Oracle: the triangle clipped to each octant's box on its own.
            let t = [Vec3::from(a), Vec3::from(b), Vec3::from(c)];
            let cube = Aabb::new(Vec3::splat(-1.0), Vec3::ONE);
            let whole = 0.5 * (t[1] - t[0]).cross(t[2] - t[0]).length();
            let mut got = [0.0f32; 8];
            let mut calls = [0u32; 8];
            for_octant_pieces(&t, Vec3::splat(-1.0), Vec3::ONE, mask, |o, piece| {
                got[o] += polygon_area(piece);
                calls[o] += 1;
                let ob = cube.octant(o);
                for &v in piece {
                    let v = Vec3::from(v);
                    let inside = v.cmpge(ob.min - 1e-5).all() && v.cmple(ob.max + 1e-5).all();
                    assert!(inside, "octant {o}: vertex {v} outside {ob:?}");
                }
            });
            for o in 0..8 {
                let slow = clip_triangle(&t, &cube.octant(o)).map_or(0.0, |p| p.area);
                if mask & (1 << o) == 0 {
                    proptest::prop_assert_eq!(calls[o], 0, "octant {} was not asked for", o);
                } else {
                    proptest::prop_assert!((got[o] - slow).abs() <= 1e-4 * whole.max(1e-3), "octant {o}: {} vs {slow}", got[o]);
                }
            }
        }

        #[test]
        fn clipped_areas_over_octants_sum_to_the_whole(
            a in proptest::array::uniform3(0.01f32..0.99),
            b in proptest::array::uniform3(0.01f32..0.99),
            c in proptest::array::uniform3(0.01f32..0.99),
        ) {
            let t = [Vec3::from(a), Vec3::from(b), Vec3::from(c)];
            let whole = 0.5 * (t[1] - t[0]).cross(t[2] - t[0]).length();
            let sum: f32 = (0..8).filter_map(|o| clip_triangle(&t, &unit().octant(o))).map(|p| p.area).sum();
            proptest::prop_assert!((sum - whole).abs() <= 1e-4 * whole.max(1e-3));
            for o in 0..8 {
                // Positive clipped area implies the exact test says overlap.
                if let Some(p) = clip_triangle(&t, &unit().octant(o)) {
                    proptest::prop_assert!(p.area <= 0.0 || triangle_box_overlap(&t, &unit().octant(o)));
                }
            }
        }
    }
}
