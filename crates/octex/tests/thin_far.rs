//! Thin parts at a distance (issue 16): filtered samples at coarse levels keep the two sides
//! of a thin part apart (normal-tagged filtered samples, derived by the filter pass), so a
//! wing painted red above and blue below reads no purple at any footprint, and a wing painted
//! on one side only reads unpainted on the other at coarse footprints. Checked against a
//! brute-force oracle: the area-weighted mean of the same-side leaf samples under the cell.

mod paint_common;

use glam::Vec3;
use octex::paint::{Brush, BrushColor, Camera, Session, Settings, Stroke};
use octex::{mesh, ChannelDesc, Filter, NodeId, Octex, PackedOctex, Surface, Value};
use paint_common::close;
use rand::{Rng, SeedableRng};

/// A hard brush swept in rows over the whole view.
fn cover(w: f32, h: f32, color: [f32; 3]) -> Stroke {
    Stroke::covering(Brush { color: BrushColor::Rgb(color), radius: h / 12.0, hardness: 1.0, ..Brush::default() }, w, h)
}

/// The wing painted `top` from above and, if given, `bottom` from below.
fn wing(top: [f32; 3], bottom: Option<[f32; 3]>) -> (mesh::Mesh, Octex) {
    let m = mesh::builtin("wing").unwrap();
    let surface = Surface::new(&m);
    let b = m.bounds();
    let (w, h) = (320, 240);
    let above = Camera::framing(b.center(), b.extent().length() * 0.5, Vec3::new(0.15, 1.0, 0.1), w, h);
    let below = Camera::framing(b.center(), b.extent().length() * 0.5, Vec3::new(0.15, -1.0, 0.1), w, h);
    let tex = Octex::new(&surface, vec![ChannelDesc::color("diffuse", [1.0, 1.0, 1.0])]).unwrap();
    let mut s = Session::with_undo_budget(tex, surface, 0);
    s.apply_stroke(&above, &cover(w as f32, h as f32, top), &Settings::default()).unwrap();
    if let Some(c) = bottom {
        s.apply_stroke(&below, &cover(w as f32, h as f32, c), &Settings::default()).unwrap();
    }
    (m, s.into_octex())
}

/// Random points of the faces looking straight up (`up`) or down, with their face normals,
/// away from the leading and trailing edges.
fn side_points(m: &mesh::Mesh, up: bool, n: usize, seed: u64) -> Vec<(Vec3, Vec3)> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let faces: Vec<usize> = (0..m.triangles.len())
        .filter(|&t| {
            let [a, b, c] = m.triangle(t);
            let nrm = (b - a).cross(c - a).normalize_or_zero();
            (if up { nrm.y > 0.9 } else { nrm.y < -0.9 }) && a.x.abs() < 0.9
        })
        .collect();
    (0..n)
        .map(|_| {
            let t = faces[rng.gen_range(0..faces.len())];
            let [a, b, c] = m.triangle(t);
            let (mut u, mut v) = (rng.gen_range(0.0..1.0f32), rng.gen_range(0.0..1.0f32));
            if u + v > 1.0 {
                (u, v) = (1.0 - u, 1.0 - v);
            }
            (a + (b - a) * u + (c - a) * v, (b - a).cross(c - a).normalize())
        })
        .collect()
}

/// The node at `depth` (or the deepest above it) holding `p`.
fn node_at(t: &Octex, p: Vec3, depth: u8) -> NodeId {
    let mut n = Octex::ROOT;
    let mut cell = t.root_cell();
    while t.depth(n) < depth {
        let c = cell.center();
        let o = (p.x >= c.x) as usize | ((p.y >= c.y) as usize) << 1 | ((p.z >= c.z) as usize) << 2;
        match t.probe_child(n, o) {
            Some(k) => {
                n = k;
                cell = cell.octant(o);
            }
            None => break,
        }
    }
    n
}

/// The oracle: the area-weighted mean of the samples under `node` that face `normal` (tagged
/// within the tree's merge threshold), each leaf's samples weighed by the area each stands
/// for (from the sample areas the session computed); where none faces it, the mean of the
/// untagged ones.
fn same_side_mean(t: &Octex, node: NodeId, normal: Vec3) -> Option<Value> {
    let cos_t = t.normal_threshold_deg().to_radians().cos();
    let (mut side, mut rest) = (([0.0f64; 4], 0.0f64), ([0.0f64; 4], 0.0f64));
    let mut stack = vec![node];
    while let Some(n) = stack.pop() {
        let samples = t.node_samples(n, 0);
        // Leaves stand for their cell; parents' own samples for their missing children.
        let area = if t.is_leaf(n) {
            t.node_area(n)
        } else {
            t.child_areas(n).filter(|&(o, _)| t.probe_child(n, o).is_none()).map(|(_, a)| a).sum()
        };
        stack.extend(t.children(n).map(|(_, c)| c));
        if area <= 0.0 {
            continue;
        }
        let shares = sample_shares(t, n, samples.len());
        for ((dir, v), share) in samples.iter().zip(shares) {
            let a = f64::from(area * share);
            let acc = match dir {
                Some(d) if d.dot(normal) >= cos_t => &mut side,
                Some(_) => continue,
                None => &mut rest,
            };
            for k in 0..4 {
                acc.0[k] += a * f64::from(v[k]);
            }
            acc.1 += a;
        }
    }
    let (sum, a) = if side.1 > 0.0 { side } else { rest };
    (a > 0.0).then(|| sum.map(|x| (x / a) as f32))
}

/// The fraction of a node's area each of its samples stands for (from `Stats`-free public
/// data: the tagged ones' share is what lookups with their normal cover; equal shares when a
/// node has one sample).
fn sample_shares(t: &Octex, n: NodeId, count: usize) -> Vec<f32> {
    if count == 1 {
        return vec![1.0];
    }
    let total = t.node_area(n);
    match t.sample_areas_of(n) {
        Some(a) if total > 0.0 => a.iter().map(|x| x / total).collect(),
        _ => vec![1.0 / count as f32; count],
    }
}

/// Red and blue paint mixed: both stand out over green (white, the unpainted colour, adds
/// the same to all three).
fn purple(c: &[f32]) -> bool {
    c[0] - c[1] > 0.15 && c[2] - c[1] > 0.15
}

const RED: [f32; 3] = [0.9, 0.1, 0.1];
const BLUE: [f32; 3] = [0.1, 0.2, 0.9];
const PINK: [f32; 3] = [1.0, 0.4, 0.7];

#[test]
fn a_wing_painted_red_above_and_blue_below_shows_no_purple_at_any_footprint() {
    let (m, t) = wing(RED, Some(BLUE));
    let packed = t.pack();
    let top = side_points(&m, true, 300, 1);
    let bottom = side_points(&m, false, 300, 2);
    let root = t.root_cube().size;
    let mut a = packed.accessor();
    let mut checked = 0;
    for d in 1..=8u8 {
        // A footprint of exactly one cell at depth d reads that level alone.
        let w = root / (1u32 << d) as f32;
        for (pts, want) in [(&top, RED), (&bottom, BLUE)] {
            for &(p, n) in pts.iter() {
                for f in [Filter::Box, Filter::Smooth] {
                    let v = a.sample(p, Some(n), w, 0, f);
                    assert!(!purple(&v), "depth {d} {f:?} at {p}: {v:?}");
                }
                // Box lookups read the point's own cell: its side's paint. (Smooth ones may
                // also blend in unpainted neighbours near the tips: white, never the other
                // side.)
                let v = a.filtered(p, Some(n), w, 0);
                assert!(close(v, [want[0], want[1], want[2], 1.0], 0.06), "depth {d} at {p}: {v:?}, want {want:?}");
                let v = a.filtered(p, Some(n), w, 0);
                let oracle = same_side_mean(&t, node_at(&t, p, d), n).unwrap();
                assert!(close(v, oracle, 0.03), "depth {d} at {p}: {v:?}, oracle {oracle:?}");
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 8 * 600);
    // Without a normal a coarse lookup cannot tell the sides apart: it blends them (the test
    // above can fail).
    let (p, _) = top[0];
    let v = packed.filtered(p, None, root / 4.0, 0);
    assert!(purple(&v), "the normal-less filtered sample at depth 2 mixes both sides: {v:?}");
    // The editable tree agrees; its all-sides lookup (the filtered samples alone) blends them
    // too, and equals the sided one where the cell holds one side only.
    let (p, n) = top[0];
    assert!(!purple(&t.get_filtered(p, Some(n), root / 4.0, 0)));
    assert!(purple(&t.get_filtered_all_sides(p, Some(n), root / 4.0, 0)));
    // The side records the studio's GPU pool holds (`Octex::filtered_sides`): the record
    // facing each side is that side's mean.
    let node = node_at(&t, p, 2);
    let sides = t.filtered_sides(node);
    assert!(sides.len() >= 2, "{sides:?}");
    for normal in [n, -n] {
        let facing =
            sides.iter().filter_map(|(d, v)| Some((d.as_ref()?.dot(normal), &v[0]))).max_by(|a, b| a.0.total_cmp(&b.0));
        let (cos, v) = facing.expect("a tagged side");
        assert!(cos > 0.9, "a record faces {normal}: {sides:?}");
        assert!(close(*v, same_side_mean(&t, node, normal).unwrap(), 0.03), "{normal}: {v:?}");
    }
    let fine = root / (1u32 << 8) as f32;
    for &(p, n) in &top[..50] {
        assert_eq!(t.get_filtered(p, Some(n), fine, 0), t.get_filtered_all_sides(p, Some(n), fine, 0), "{p}");
    }
}

#[test]
fn back_side_points_of_a_wing_painted_on_one_side_read_unpainted_at_a_distance() {
    let (m, t) = wing(PINK, None);
    let packed = t.pack();
    let bottom = side_points(&m, false, 300, 3);
    let pink = |v: &[f32]| v[1] < 0.9;
    let mut a = packed.accessor();
    for f in [Filter::Box, Filter::Smooth] {
        let wrong = bottom.iter().filter(|(p, n)| pink(&a.sample(*p, Some(*n), 0.6, 0, f))).count();
        assert_eq!(wrong, 0, "{f:?}: {wrong} of 300 back-side points read pink at footprint 0.6");
    }
    // The filtered samples alone (what every lookup read before tagged filtered samples)
    // are pinkish there.
    let mixed = bottom.iter().filter(|(p, _)| pink(&packed.filtered(*p, None, 0.6, 0))).count();
    assert!(mixed > 250, "{mixed} of 300 normal-less lookups read pink");
    let top = side_points(&m, true, 300, 4);
    let painted =
        top.iter().filter(|(p, n)| close(a.filtered(*p, Some(*n), 0.6, 0), [1.0, 0.4, 0.7, 1.0], 0.05)).count();
    assert_eq!(painted, 300, "top points at footprint 0.6 read the paint");
}

#[test]
fn packed_and_editable_agree_on_thin_parts_with_and_without_the_grid() {
    let (m, t) = wing(RED, Some(BLUE));
    let with: PackedOctex = t.pack();
    let without = with.clone().without_grid();
    let mut rng = rand::rngs::StdRng::seed_from_u64(20021);
    let pts: Vec<(Vec3, Vec3)> =
        side_points(&m, true, 200, 5).into_iter().chain(side_points(&m, false, 200, 6)).collect();
    let (mut a, mut b) = (with.accessor(), without.accessor());
    for i in 0..6000 {
        let (p, n) = pts[rng.gen_range(0..pts.len())];
        // Neighbouring lookups with either normal or none, so that the accessor's cache sees
        // the same cell asked for different sides.
        let n = [Some(n), Some(-n), None][i % 3];
        let w = [0.0, 0.01, 0.05, 0.3, 1.0][rng.gen_range(0..5)];
        for f in [Filter::Box, Filter::Smooth] {
            let va = a.sample(p, n, w, 0, f);
            assert_eq!(va, b.sample(p, n, w, 0, f), "grid or not at {p} width {w} {f:?}");
            assert_eq!(va, with.sample(p, n, w, 0, f), "fresh accessor at {p} width {w} {f:?}");
            let e = t.get_sampled(p, n, w, 0, f);
            assert!((0..4).all(|k| (va[k] - e[k]).abs() < 1e-6), "{f:?} at {p} width {w}: {va:?} vs editable {e:?}");
        }
    }
    // Side records survive a save and load: they are derived from the leaves.
    let back = octex::io::from_bytes(&octex::io::to_bytes(&t).unwrap(), std::path::Path::new("wing.otx")).unwrap();
    let mut back = back;
    back.update_sample_areas(&Surface::new(&m));
    let packed_back = back.pack();
    for &(p, n) in pts.iter().take(100) {
        for w in [0.05, 0.3, 1.0] {
            let v = packed_back.filtered(p, Some(n), w, 0);
            assert_eq!(v, with.filtered(p, Some(n), w, 0), "after a round trip at {p} width {w}");
        }
    }
}
