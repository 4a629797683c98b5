//! The BVH against brute force: box queries return exactly the triangles whose bounding
//! boxes overlap the box; ray casts return the nearest hit.

use glam::{Vec2, Vec3};
use octex::mesh::{self, Bvh};
use octex::Aabb;
use proptest::prelude::*;

fn tri_box(t: &[Vec3; 3]) -> Aabb {
    Aabb::new(t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]))
}

fn brute_box(tris: &[[Vec3; 3]], q: &Aabb) -> Vec<u32> {
    (0..tris.len() as u32).filter(|&i| tri_box(&tris[i as usize]).overlaps(q)).collect()
}

/// Brute-force nearest hit distance (Möller-Trumbore in f64).
fn brute_ray(tris: &[[Vec3; 3]], o: Vec3, d: Vec3, t_max: f32) -> Option<(f32, u32)> {
    let mut best: Option<(f32, u32)> = None;
    for (i, t) in tris.iter().enumerate() {
        let [a, b, c] = t.map(|p| p.as_dvec3());
        let (o, d) = (o.as_dvec3(), d.as_dvec3());
        let (e1, e2) = (b - a, c - a);
        let p = d.cross(e2);
        let det = e1.dot(p);
        if det.abs() < 1e-12 {
            continue;
        }
        let s = o - a;
        let u = s.dot(p) / det;
        let q = s.cross(e1);
        let v = d.dot(q) / det;
        let th = e2.dot(q) / det;
        let inside = u >= 0.0 && v >= 0.0 && u + v <= 1.0 && th >= 0.0 && th <= t_max as f64;
        if inside && best.is_none_or(|(bt, _)| (th as f32) < bt) {
            best = Some((th as f32, i as u32));
        }
    }
    best
}

fn vec3() -> impl Strategy<Value = Vec3> {
    (-10.0f32..10.0, -10.0f32..10.0, -10.0f32..10.0).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

fn soup() -> impl Strategy<Value = Vec<[Vec3; 3]>> {
    prop::collection::vec(
        (vec3(), vec3(), vec3()).prop_map(|(a, b, c)| {
            // Small triangles around a random centre, like a mesh's.
            [a, a + (b - a) * 0.1, a + (c - a) * 0.1]
        }),
        0..300,
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn query_box_matches_brute_force(tris in soup(), lo in vec3(), ext in vec3()) {
        let q = Aabb::new(lo, lo + ext.abs() * 0.5);
        let bvh = Bvh::from_triangles(tris.clone());
        let mut got = Vec::new();
        bvh.query_box(&q, &mut got);
        got.sort_unstable();
        prop_assert_eq!(got, brute_box(&tris, &q));
    }

    #[test]
    fn raycast_finds_the_nearest_hit(tris in soup(), o in vec3(), target in vec3(), t_max in 0.1f32..3.0) {
        let d = target - o;
        let bvh = Bvh::from_triangles(tris.clone());
        let got = bvh.raycast(o, d, t_max);
        let want = brute_ray(&tris, o, d, t_max);
        match (got, want) {
            (None, None) => {}
            (Some(h), Some((t, _))) => {
                prop_assert!((h.t - t).abs() <= 1e-3 * (1.0 + t), "t {} vs {}", h.t, t);
                // The reported barycentrics give the hit point.
                let [a, b, c] = bvh.triangle(h.triangle);
                let p = a * (1.0 - h.bary.x - h.bary.y) + b * h.bary.x + c * h.bary.y;
                prop_assert!((p - (o + d * h.t)).length() < 1e-2 * (1.0 + d.length()));
            }
            (g, w) => {
                // Only grazing hits (on an edge, within rounding) may differ.
                let t = g.map(|h| h.t).or(w.map(|w| w.0)).unwrap();
                let tri = g.map(|h| h.triangle).or(w.map(|w| w.1)).unwrap();
                let [a, b, c] = tris[tri as usize];
                let p = o + d * t;
                let n = (b - a).cross(c - a).normalize_or_zero();
                let edge_dist = [(a, b), (b, c), (c, a)].iter().map(|&(u, v)| {
                    let e = v - u;
                    let s = ((p - u).dot(e) / e.length_squared()).clamp(0.0, 1.0);
                    (p - (u + e * s)).length()
                }).fold(f32::INFINITY, f32::min);
                prop_assert!(edge_dist < 1e-3 || n.dot(d.normalize()).abs() < 1e-3 || (t - t_max).abs() < 1e-3,
                    "mismatch {:?} vs {:?}", g, w);
            }
        }
    }
}

#[test]
fn bunny_box_queries_match_brute_force() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/models/bunny.off");
    let m = mesh::load(std::path::Path::new(path)).unwrap();
    let bvh = Bvh::new(&m);
    assert_eq!(bvh.triangle_count(), m.triangles.len());
    let tris: Vec<[Vec3; 3]> = (0..m.triangles.len()).map(|t| m.triangle(t)).collect();
    let b = m.bounds();
    assert_eq!(bvh.bounds(), b);
    let mut got = Vec::new();
    for k in 0..20 {
        let f = k as f32 / 20.0;
        let c = b.min + b.extent() * Vec3::new(f, (f * 7.3).fract(), (f * 3.1).fract());
        let q = Aabb::new(c - b.extent() * 0.03, c + b.extent() * 0.03);
        got.clear();
        bvh.query_box(&q, &mut got);
        got.sort_unstable();
        assert_eq!(got, brute_box(&tris, &q));
    }
    // Memory: nodes + indices + corners, roughly linear in the triangle count.
    assert!(bvh.memory_bytes() < m.triangles.len() * 80);
}

#[test]
fn raycast_square_reports_barycentrics_and_respects_t_max() {
    let m = mesh::builtin("square").unwrap();
    let bvh = Bvh::new(&m);
    let h = bvh.raycast(Vec3::new(0.75, 0.25, 2.0), Vec3::new(0.0, 0.0, -2.0), 10.0).unwrap();
    assert!((h.t - 1.0).abs() < 1e-6);
    let [a, b, c] = bvh.triangle(h.triangle);
    let p = a * (1.0 - h.bary.x - h.bary.y) + b * h.bary.x + c * h.bary.y;
    assert!((p - Vec3::new(0.75, 0.25, 0.0)).length() < 1e-6);
    assert!(bvh.raycast(Vec3::new(0.75, 0.25, 2.0), Vec3::NEG_Z, 1.5).is_none());
    assert!(bvh.raycast(Vec3::new(3.0, 0.25, 2.0), Vec3::NEG_Z, 10.0).is_none());
    // From behind counts too (both sides).
    assert!(bvh.raycast(Vec3::new(0.5, 0.5, -1.0), Vec3::Z, 10.0).is_some());
    let _ = Vec2::ZERO;
}

/// Regression: axis-parallel rays whose origin lies in a node's bounding plane (x = 0 on the
/// symmetric teapot) gave 0 * inf = NaN in the slab test and missed.
#[test]
fn axis_parallel_rays_in_a_bounding_plane_hit() {
    let m = octex::mesh::builtin("teapot").unwrap();
    let bvh = octex::mesh::Bvh::new(&m);
    for (o, d) in [
        (glam::Vec3::new(0.0, 1.4, 10.0), glam::Vec3::NEG_Z),
        (glam::Vec3::new(0.0, 10.0, 0.0), glam::Vec3::NEG_Y),
        (glam::Vec3::new(10.0, 1.0, 0.0), glam::Vec3::NEG_X),
    ] {
        let brute = (0..m.triangles.len())
            .filter_map(|t| {
                let [a, b, c] = m.triangle(t);
                let (e1, e2) = (b - a, c - a);
                let p = d.cross(e2);
                let det = e1.dot(p);
                if det.abs() < 1e-12 {
                    return None;
                }
                let s = o - a;
                let u = s.dot(p) / det;
                let q = s.cross(e1);
                let v = d.dot(q) / det;
                let t = e2.dot(q) / det;
                (u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t >= 0.0).then_some(t)
            })
            .fold(f32::INFINITY, f32::min);
        let hit = bvh
            .raycast(o, d, f32::INFINITY)
            .unwrap_or_else(|| panic!("ray from {o} along {d} missed (brute force: {brute})"));
        assert!((hit.t - brute).abs() < 1e-3, "{} vs {brute}", hit.t);
    }
}

#[test]
fn a_cells_query_is_its_parents_filtered_in_order() {
    // The paint walk below a thin part filters a cell's triangle list for each child cell
    // (Surface::triangle_overlaps_box) instead of querying again, and votes by those lists
    // in order: the filtered list must be the child's query, element for element (not
    // sorted: float sums depend on the order). Oracle: the query itself, down eight levels
    // of octants on the bunny.
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/models/bunny.off");
    let m = mesh::load(std::path::Path::new(path)).unwrap();
    let s = octex::Surface::new(&m);
    let b = m.bounds();
    let root = Aabb::cube(b.min - b.extent() * 0.01, b.extent().max_element() * 1.02);
    let mut x: u64 = 13;
    let mut checked = 0;
    for _ in 0..40 {
        let mut cell = root;
        let mut list = Vec::new();
        s.query_box(&cell, &mut list);
        for _ in 0..8 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            // Mostly octants that hold triangles: those of the first triangle's centroid.
            let o = match list.first() {
                Some(&t) if x >> 63 == 0 => {
                    let [p, q, r] = *s.triangle(t);
                    let c = (p + q + r) / 3.0 - cell.center();
                    usize::from(c.x >= 0.0) | usize::from(c.y >= 0.0) << 1 | usize::from(c.z >= 0.0) << 2
                }
                _ => ((x >> 40) % 8) as usize,
            };
            let child = cell.octant(o);
            let filtered: Vec<u32> = list.iter().copied().filter(|&t| s.triangle_overlaps_box(t, &child)).collect();
            let mut queried = Vec::new();
            s.query_box(&child, &mut queried);
            assert_eq!(filtered, queried);
            checked += usize::from(!queried.is_empty());
            cell = child;
            list = queried;
        }
    }
    assert!(checked > 100, "the walk reached few cells with triangles ({checked})");
}
