//! Smooth filtering (issue 16): values continuous across cell faces, against a brute-force
//! bilinear interpolation of the cells' own colours computed here; box filtering shows the
//! steps; both agree exactly on constant regions; packed and editable forms agree.

use std::collections::HashMap;

use glam::Vec3;
use octex::{mesh, ChannelDesc, Filter, NodeId, Octex, PackedOctex, Surface, Value};
use rand::{Rng, SeedableRng};

/// Depth of the uniformly refined square: cells of 1.06 / 16 of the root, about 15 across the
/// square.
const DEPTH: u8 = 4;

/// The unit square refined to `DEPTH` everywhere, each leaf set by `color(i, j)` (its cell's
/// index in x and y at that depth), with the colours it set by cell.
fn square_cells(color: impl Fn(i64, i64) -> [u8; 3]) -> (Octex, HashMap<(i64, i64), Value>) {
    let m = mesh::builtin("square").unwrap();
    let s = Surface::new(&m);
    let mut t = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
    let mut stack = vec![(Octex::ROOT, t.root_cell(), 0u8)];
    while let Some((n, cell, d)) = stack.pop() {
        if d == DEPTH {
            continue;
        }
        t.touch_children(n, &cell, &s).unwrap();
        for (o, c) in t.children(n).collect::<Vec<_>>() {
            stack.push((c, cell.octant(o), d + 1));
        }
    }
    let root = t.root_cube();
    let size = root.cell_size(DEPTH);
    let mut cells = HashMap::new();
    let leaves: Vec<NodeId> = leaves(&t);
    for n in leaves {
        assert_eq!(t.depth(n), DEPTH);
        let c = t.cell_of(n).center();
        let i = ((c.x - root.origin.x) / size).floor() as i64;
        let j = ((c.y - root.origin.y) / size).floor() as i64;
        let rgb = color(i, j);
        let v = [rgb[0] as f32 / 255.0, rgb[1] as f32 / 255.0, rgb[2] as f32 / 255.0, 1.0];
        t.set_node_value(n, 0, v);
        assert!(cells.insert((i, j), v).is_none(), "one leaf per cell of the plane");
    }
    t.update_filtered();
    (t, cells)
}

fn leaves(t: &Octex) -> Vec<NodeId> {
    let mut out = Vec::new();
    let mut stack = vec![Octex::ROOT];
    while let Some(n) = stack.pop() {
        if t.is_leaf(n) {
            out.push(n);
        }
        stack.extend(t.children(n).map(|(_, c)| c));
    }
    out
}

fn hash_color(i: i64, j: i64) -> [u8; 3] {
    let mut x = (i as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ (j as u64).wrapping_mul(0xc2b2_ae3d_27d4_eb4f);
    x ^= x >> 29;
    x = x.wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x ^= x >> 32;
    [x as u8, (x >> 8) as u8, (x >> 16) as u8]
}

/// The oracle: bilinear interpolation between the centres of the cells of the plane at
/// `DEPTH`, over those on the surface, weights renormalized.
fn bilinear(t: &Octex, cells: &HashMap<(i64, i64), Value>, p: Vec3) -> Value {
    let root = t.root_cube();
    let size = root.cell_size(DEPTH);
    let u = (p.x - root.origin.x) / size - 0.5;
    let v = (p.y - root.origin.y) / size - 0.5;
    let (i0, j0) = (u.floor() as i64, v.floor() as i64);
    let (tu, tv) = (u - u.floor(), v - v.floor());
    let mut acc = [0.0f64; 4];
    let mut total = 0.0f64;
    for (di, wi) in [(0, 1.0 - tu), (1, tu)] {
        for (dj, wj) in [(0, 1.0 - tv), (1, tv)] {
            if let Some(c) = cells.get(&(i0 + di, j0 + dj)) {
                let w = f64::from(wi * wj);
                for k in 0..4 {
                    acc[k] += w * f64::from(c[k]);
                }
                total += w;
            }
        }
    }
    acc.map(|x| (x / total) as f32)
}

/// The largest colour difference between face-neighbouring cells in x and in y, per unit of
/// model length.
fn max_gradients(t: &Octex, cells: &HashMap<(i64, i64), Value>) -> (f32, f32) {
    let size = t.root_cube().cell_size(DEPTH);
    let diff = |a: &Value, b: &Value| (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0f32, f32::max);
    let (mut gx, mut gy) = (0.0f32, 0.0f32);
    for (&(i, j), c) in cells {
        if let Some(n) = cells.get(&(i + 1, j)) {
            gx = gx.max(diff(c, n) / size);
        }
        if let Some(n) = cells.get(&(i, j + 1)) {
            gy = gy.max(diff(c, n) / size);
        }
    }
    (gx, gy)
}

fn max_diff(a: Value, b: Value) -> f32 {
    (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0f32, f32::max)
}

#[test]
fn smooth_lookups_are_the_bilinear_interpolation_of_the_cells_and_have_no_steps() {
    let (t, cells) = square_cells(hash_color);
    let packed = t.pack();
    assert_eq!(packed.max_depth(), DEPTH);
    let (gx, gy) = max_gradients(&t, &cells);
    let size = t.root_cube().cell_size(DEPTH);
    // Lines across the inside of the square (their ends a cell from its edges, so every
    // neighbour cell is on the surface), in steps of 1/64 of a cell.
    let lines = [
        (Vec3::new(0.1, 0.13, 0.0), Vec3::new(0.9, 0.77, 0.0)),
        (Vec3::new(0.12, 0.5, 0.0), Vec3::new(0.88, 0.5, 0.0)),
        (Vec3::new(0.4, 0.1, 0.0), Vec3::new(0.45, 0.9, 0.0)),
    ];
    let mut crossings = 0;
    for (a, b) in lines {
        let dir = (b - a).normalize();
        let step = size / 64.0;
        let n = ((b - a).length() / step) as usize;
        let bound = step * (gx * dir.x.abs() + gy * dir.y.abs()) * 1.001 + 1e-5;
        let (mut acc, mut boxes) = (packed.accessor(), packed.accessor());
        let (mut worst_smooth, mut worst_box) = (0.0f32, 0.0f32);
        let mut prev: Option<(Value, Value)> = None;
        for k in 0..=n {
            let p = a + dir * (k as f32 * step);
            let s = acc.smooth(p, None, 0.0, 0);
            let bx = boxes.filtered(p, None, 0.0, 0);
            let want = bilinear(&t, &cells, p);
            assert!(max_diff(s, want) < 2e-5, "at {p}: smooth {s:?}, bilinear of the cells {want:?}");
            assert_eq!(s, packed.smooth(p, None, 0.0, 0), "a fresh accessor gives the same bits at {p}");
            if let Some((ps, pb)) = prev {
                worst_smooth = worst_smooth.max(max_diff(s, ps));
                worst_box = worst_box.max(max_diff(bx, pb));
                crossings += usize::from(bx != pb);
            }
            prev = Some((s, bx));
        }
        assert!(worst_smooth <= bound, "smooth jumps {worst_smooth} in a step, gradients allow {bound}");
        // Box lookups are constant inside a cell and jump at its faces: the test can fail.
        assert!(worst_box > 20.0 * bound, "box jumps {worst_box}, bound {bound}");
    }
    assert!(crossings > 20, "the lines cross {crossings} cell faces");
}

#[test]
fn smooth_lookups_blend_levels_continuously_and_agree_with_the_editable_tree() {
    let (t, _) = square_cells(hash_color);
    let with = t.pack();
    let without = with.clone().without_grid();
    let mut rng = rand::rngs::StdRng::seed_from_u64(20021);
    let (mut a, mut b) = (with.accessor(), without.accessor());
    for i in 0..4000 {
        // Runs along a line then a jump, several footprints between the cells' size and the
        // root's.
        let p = Vec3::new(rng.gen_range(-0.1..1.1), rng.gen_range(-0.1..1.1), rng.gen_range(-0.02..0.02));
        let w = [0.0, 0.01, 0.05, 0.07, 0.2, 0.5, 2.0][i % 7];
        let n = if rng.gen_bool(0.5) { Some(Vec3::Z) } else { None };
        let va = a.smooth(p, n, w, 0);
        assert_eq!(va, b.smooth(p, n, w, 0), "grid or not, the same bits at {p} width {w}");
        let e = t.get_smooth(p, n, w, 0);
        assert!(max_diff(va, e) < 1e-6, "at {p} width {w}: packed {va:?}, editable {e:?}");
        assert_eq!(va, a.sample(p, n, w, 0, Filter::Smooth));
        assert_eq!(a.filtered(p, n, w, 0), a.sample(p, n, w, 0, Filter::Box));
    }
    // Between levels (a footprint of 1.5 cells blends depths DEPTH - 1 and DEPTH), a line
    // still has no step larger than the finer level's gradients allow.
    let size = t.root_cube().cell_size(DEPTH);
    let mut acc = with.accessor();
    let step = size / 64.0;
    let (p0, dir) = (Vec3::new(0.1, 0.3, 0.0), Vec3::X);
    let mut prev = acc.smooth(p0, None, 1.5 * size, 0);
    let mut worst = 0.0f32;
    for k in 1..(0.8 / step) as usize {
        let v = acc.smooth(p0 + dir * (k as f32 * step), None, 1.5 * size, 0);
        worst = worst.max(max_diff(v, prev));
        prev = v;
    }
    // Each level's slope is at most one cell-to-cell difference (at most 1) per cell.
    assert!(worst <= step / size * 1.001, "a step of {worst} between neighbouring samples");
}

#[test]
fn smooth_equals_box_exactly_on_constant_regions() {
    // Uniform colour everywhere: every lookup of either filter is that colour, bit for bit.
    let (t, _) = square_cells(|_, _| [40, 120, 200]);
    let packed: PackedOctex = t.pack();
    let mut rng = rand::rngs::StdRng::seed_from_u64(20021);
    let mut acc = packed.accessor();
    for i in 0..2000 {
        let p = Vec3::new(rng.gen_range(0.0..1.0), rng.gen_range(0.0..1.0), 0.0);
        let w = [0.0, 0.003, 0.05, 0.3][i % 4];
        assert_eq!(acc.smooth(p, None, w, 0), packed.filtered(p, None, w, 0), "at {p} width {w}");
    }
    // A region of one colour inside a varied square: far from its edges both filters agree.
    let (t, _) =
        square_cells(|i, j| if (3..12).contains(&i) && (3..12).contains(&j) { [10, 20, 30] } else { hash_color(i, j) });
    let packed = t.pack();
    let size = t.root_cube().cell_size(DEPTH);
    let root = t.root_cube().origin;
    let mut checked = 0;
    for _ in 0..2000 {
        // Inside cells 5..10: the eight neighbours at depths DEPTH and DEPTH - 1 are in the
        // region.
        let (i, j) = (rng.gen_range(5.0..10.0), rng.gen_range(5.0..10.0));
        let p = Vec3::new(root.x + i * size, root.y + j * size, 0.0);
        for w in [0.0, size * 0.7, size * 1.4] {
            assert_eq!(packed.smooth(p, None, w, 0), packed.filtered(p, None, w, 0), "at {p} width {w}");
            checked += 1;
        }
    }
    assert_eq!(checked, 6000);
}
