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

/// How a wing is painted for [`any_view`]: the view's size, its distance (1 frames the wing,
/// 0.5 shows it half as large) and the brush's hardness (its radius is a twelfth of the view's height).
#[derive(Debug, Clone, Copy)]
struct View {
    w: u32,
    h: u32,
    distance: f32,
    hardness: f32,
}

/// The wing painted red from above and blue from below through `view`, covering it.
fn wing_through(view: View) -> (mesh::Mesh, Surface, Octex) {
    let m = mesh::builtin("wing").unwrap();
    let surface = Surface::new(&m);
    let b = m.bounds();
    let r = b.extent().length() * 0.5 / view.distance;
    let cam = |y: f32| Camera::framing(b.center(), r, Vec3::new(0.15, y, 0.1), view.w, view.h);
    let tex = Octex::new(&surface, vec![ChannelDesc::color("diffuse", [1.0, 1.0, 1.0])]).unwrap();
    let mut s = Session::with_undo_budget(tex, surface.clone(), 0);
    for (y, color) in [(1.0, RED), (-1.0, BLUE)] {
        let brush = Brush {
            color: BrushColor::Rgb(color),
            radius: view.h as f32 / 12.0,
            hardness: view.hardness,
            ..Brush::default()
        };
        s.apply_stroke(&cam(y), &Stroke::covering(brush, view.w as f32, view.h as f32), &Settings::default()).unwrap();
    }
    (m, surface, s.into_octex())
}

/// A piece of the surface small beside the cells checked: a corner, its edges, its normal
/// and the paint at its centroid (the finest lookup, a leaf's sample).
struct Piece {
    tri: [Vec3; 3],
    normal: Vec3,
    value: Value,
}

/// The oracle of [`any_view`], from the mesh and the leaves alone: the surface cut into small
/// pieces, each carrying the leaf sample at its centroid with its own normal. A cell's side
/// facing `normal` is the surface in the cell facing within some angle of it (see
/// [`SurfaceOracle::bounds`]); its value the mean of the pieces' paint weighed by the area of each inside the cell (exact:
/// pieces crossing the cell's faces are clipped to it, and looked up again at the centroid
/// of what is inside).
struct SurfaceOracle {
    pieces: Vec<Piece>,
    /// Pieces by cell of a coarse grid over the root cube (each listed in every cell its
    /// bounds touch).
    bins: Vec<Vec<u32>>,
    root: octex::RootCube,
}

const BIN_DEPTH: u32 = 4;

impl SurfaceOracle {
    fn new(m: &mesh::Mesh, t: &Octex) -> SurfaceOracle {
        let root = t.root_cube();
        let k = 8;
        let mut pieces = Vec::new();
        for i in 0..m.triangles.len() {
            let [a, b, c] = m.triangle(i);
            let normal = (b - a).cross(c - a).normalize_or_zero();
            if normal == Vec3::ZERO {
                continue;
            }
            // k^2 sub-triangles on a barycentric grid.
            let at = |u: usize, v: usize| a + (b - a) * (u as f32 / k as f32) + (c - a) * (v as f32 / k as f32);
            for u in 0..k {
                for v in 0..k - u {
                    let mut tris = vec![[at(u, v), at(u + 1, v), at(u, v + 1)]];
                    if u + v + 1 < k {
                        tris.push([at(u + 1, v), at(u + 1, v + 1), at(u, v + 1)]);
                    }
                    for tri in tris {
                        let centroid = (tri[0] + tri[1] + tri[2]) / 3.0;
                        pieces.push(Piece { tri, normal, value: t.get_filtered(centroid, Some(normal), 0.0, 0) });
                    }
                }
            }
        }
        let side = 1usize << BIN_DEPTH;
        let mut bins = vec![Vec::new(); side * side * side];
        let cell = root.size / side as f32;
        for (i, p) in pieces.iter().enumerate() {
            let lo = p.tri[0].min(p.tri[1]).min(p.tri[2]);
            let hi = p.tri[0].max(p.tri[1]).max(p.tri[2]);
            let idx = |v: Vec3| {
                ((v - root.origin) / cell)
                    .floor()
                    .as_ivec3()
                    .clamp(glam::IVec3::ZERO, glam::IVec3::splat(side as i32 - 1))
            };
            let (l, h) = (idx(lo), idx(hi));
            for z in l.z..=h.z {
                for y in l.y..=h.y {
                    for x in l.x..=h.x {
                        bins[x as usize + side * (y as usize + side * z as usize)].push(i as u32);
                    }
                }
            }
        }
        SurfaceOracle { pieces, bins, root }
    }

    /// What a side record of the cell at `depth` holding `p` may read for a lookup facing
    /// `normal`, per channel: between the mean paint of the surface there facing within half
    /// the merge angle of `normal` and that of the surface facing within the whole angle.
    /// (The tree's sides are clusters of its cells' mean normals within half the angle of
    /// their mean: surface further off, as the rounded edges, joins a side with the cell it
    /// shares with it, or makes a side of its own.)
    fn bounds(&self, t: &Octex, p: Vec3, depth: u32, normal: Vec3) -> (Value, Value) {
        let deg = t.normal_threshold_deg();
        let strict = self.side_mean(p, depth, normal, (deg * 0.5).to_radians().cos(), t).unwrap();
        let loose = self.side_mean(p, depth, normal, deg.to_radians().cos(), t).unwrap();
        (std::array::from_fn(|k| strict[k].min(loose[k])), std::array::from_fn(|k| strict[k].max(loose[k])))
    }

    /// The mean paint of the surface in the cell at `depth` holding `p` facing within
    /// `acos(cos_t)` of `normal`.
    fn side_mean(&self, p: Vec3, depth: u32, normal: Vec3, cos_t: f32, t: &Octex) -> Option<Value> {
        let size = self.root.size / (1u32 << depth) as f32;
        let i = ((p - self.root.origin) / size).floor();
        let cell = octex::Aabb::new(self.root.origin + i * size, self.root.origin + (i + Vec3::ONE) * size);
        let side = 1usize << BIN_DEPTH;
        let bin = self.root.size / side as f32;
        let idx = |v: Vec3| {
            ((v - self.root.origin) / bin)
                .floor()
                .as_ivec3()
                .clamp(glam::IVec3::ZERO, glam::IVec3::splat(side as i32 - 1))
        };
        let (l, h) = (idx(cell.min), idx(cell.max - Vec3::splat(size * 1e-4)));
        let mut seen = std::collections::HashSet::new();
        let (mut sum, mut area) = ([0.0f64; 4], 0.0f64);
        for z in l.z..=h.z {
            for y in l.y..=h.y {
                for x in l.x..=h.x {
                    for &k in &self.bins[x as usize + side * (y as usize + side * z as usize)] {
                        let piece = &self.pieces[k as usize];
                        if piece.normal.dot(normal) < cos_t || !seen.insert(k) {
                            continue;
                        }
                        let lo = piece.tri[0].min(piece.tri[1]).min(piece.tri[2]);
                        let hi = piece.tri[0].max(piece.tri[1]).max(piece.tri[2]);
                        let (a, v) = if lo.cmpge(cell.min).all() && hi.cmplt(cell.max).all() {
                            (
                                0.5 * (piece.tri[1] - piece.tri[0]).cross(piece.tri[2] - piece.tri[0]).length(),
                                piece.value,
                            )
                        } else {
                            let Some(cut) = octex::geom::clip_triangle(&piece.tri, &cell) else { continue };
                            (cut.area, t.get_filtered(cut.centroid, Some(piece.normal), 0.0, 0))
                        };
                        for c in 0..4 {
                            sum[c] += f64::from(a) * f64::from(v[c]);
                        }
                        area += f64::from(a);
                    }
                }
            }
        }
        (area > 0.0).then(|| sum.map(|x| (x / area) as f32))
    }
}

/// Regression: hard strokes from a 1050x774 view (the studio's) left leaves holding one side
/// each with untagged samples, which brought no direction to their parents' side records:
/// 1,292, 2,403 and 2,883 of 6,624 top-face points read purple at depths 3, 4 and 5. For
/// views of several sizes and distances, hard and soft, every filtered lookup at depths 1-8
/// (box and smooth, packed with and without its grid, editable, and after a save and load)
/// reads its own side: the surface oracle's mean of that side's paint in the cell, never
/// purple; with hard paint, the side's colour.
#[test]
fn any_view() {
    let views = [
        View { w: 1050, h: 774, distance: 1.0, hardness: 1.0 },
        View { w: 1920, h: 1080, distance: 0.5, hardness: 1.0 },
        View { w: 640, h: 480, distance: 0.6, hardness: 1.0 },
        View { w: 800, h: 600, distance: 1.0, hardness: 0.3 },
    ];
    for view in views {
        let (m, surface, t) = wing_through(view);
        let packed = t.pack();
        let without = packed.clone().without_grid();
        let mut back =
            octex::io::from_bytes(&octex::io::to_bytes(&t).unwrap(), std::path::Path::new("wing.otx")).unwrap();
        back.update_sample_areas(&surface);
        let reloaded = back.pack();
        let oracle = SurfaceOracle::new(&m, &t);
        let root = t.root_cube().size;
        let (mut a, mut b, mut c) = (packed.accessor(), without.accessor(), reloaded.accessor());
        let mut memo = std::collections::HashMap::new();
        let (mut checked, mut worst, mut reloaded_exact) = (0, 0.0f32, 0);
        for (up, want, seed) in [(true, RED, 7), (false, BLUE, 8)] {
            for (p, n) in side_points(&m, up, 150, seed) {
                for d in 1..=8u32 {
                    let w = root / (1u32 << d) as f32;
                    let v = a.filtered(p, Some(n), w, 0);
                    let cell = ((p - t.root_cube().origin) / w).floor().as_ivec3();
                    let (lo, hi) = *memo.entry((d, cell, up)).or_insert_with(|| oracle.bounds(&t, p, d, n));
                    let at = format!("{view:?} depth {d} at {p} facing {n}");
                    assert!(!purple(&v), "{at}: {v:?}");
                    let off = (0..3).map(|k| (lo[k] - v[k]).max(v[k] - hi[k]).max(0.0)).fold(0.0, f32::max);
                    assert!(off <= 0.02, "{at}: {v:?}, oracle {lo:?} to {hi:?}");
                    worst = worst.max(off);
                    if view.hardness == 1.0 {
                        assert!(close(v, [want[0], want[1], want[2], 1.0], 0.06), "{at}: {v:?}, want {want:?}");
                    }
                    assert_eq!(v, b.filtered(p, Some(n), w, 0), "{at}: grid or not");
                    let e = t.get_filtered(p, Some(n), w, 0);
                    assert!((0..4).all(|k| (v[k] - e[k]).abs() < 1e-6), "{at}: {v:?} vs editable {e:?}");
                    for f in [Filter::Box, Filter::Smooth] {
                        let v = a.sample(p, Some(n), w, 0, f);
                        assert!(!purple(&v), "{at} {f:?}: {v:?}");
                        assert_eq!(v, b.sample(p, Some(n), w, 0, f), "{at} {f:?}: grid or not");
                        // A file stores areas as 16-bit shares of the parent's: an area-weighted
                        // mean of differing paint may land one 8-bit step off.
                        let r = c.sample(p, Some(n), w, 0, f);
                        assert!(close(v, r, 1.01 / 255.0), "{at} {f:?}: after a save and load: {v:?} vs {r:?}");
                        reloaded_exact += usize::from(v == r);
                        let e = t.get_sampled(p, Some(n), w, 0, f);
                        assert!((0..4).all(|k| (v[k] - e[k]).abs() < 1e-6), "{at} {f:?}: {v:?} vs editable {e:?}");
                    }
                    checked += 1;
                }
            }
        }
        println!(
            "{view:?}: {} nodes, {checked} lookups (points x depths), farthest outside the oracle's bounds {worst:.4}, \
             {reloaded_exact} of {} box and smooth lookups the same after a save and load",
            t.node_count(),
            checked * 2
        );
        assert_eq!(checked, 2 * 150 * 8);
    }
}
