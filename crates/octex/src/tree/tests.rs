//! Unit tests of the editable tree on small hand-made surfaces.

use glam::{Vec2, Vec3};

use super::*;
use crate::mesh::Mesh;
use crate::surface::Surface;

/// The unit square at z = 0 (two triangles), the paper's section 7 example.
pub(crate) fn square() -> Mesh {
    let mut m = Mesh {
        name: "square".into(),
        positions: vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ],
        uvs: Some(vec![Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0), Vec2::new(1.0, 1.0), Vec2::new(0.0, 1.0)]),
        triangles: vec![[0, 1, 2], [0, 2, 3]],
        ..Default::default()
    };
    m.compute_normals();
    m
}

/// Two parallel squares facing away from each other, 0.001 apart: a thin plate.
pub(crate) fn thin_plate() -> Mesh {
    let mut m = square();
    let h = 0.001;
    for p in &mut m.positions {
        p.z = h;
    }
    let base = m.positions.len() as u32;
    m.positions.extend([
        Vec3::new(0.0, 0.0, -h),
        Vec3::new(1.0, 0.0, -h),
        Vec3::new(1.0, 1.0, -h),
        Vec3::new(0.0, 1.0, -h),
    ]);
    m.uvs = None;
    m.triangles.extend([[base, base + 2, base + 1], [base, base + 3, base + 2]]);
    m.compute_normals();
    m
}

fn red() -> Value {
    [1.0, 0.0, 0.0, 1.0]
}

/// Splits every node containing `p` down to `depth`.
fn refine_at(t: &mut Octex, s: &Surface, p: Vec3, depth: u8) -> NodeId {
    loop {
        let (n, cell, d) = t.probe_leaf(p);
        if d >= depth {
            return n;
        }
        assert!(t.touch_children(n, &cell, s).unwrap());
        if t.probe_leaf(p).0 == n {
            return n; // p is not on the surface of any child
        }
    }
}

#[test]
fn square_has_four_potential_children_per_parent() {
    let m = square();
    let s = Surface::new(&m);
    let mut t = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
    // Refine uniformly to depth 5.
    for _ in 0..5 {
        let leaves: Vec<NodeId> = leaves_of(&t);
        for n in leaves {
            let cell = t.cell_of(n);
            t.touch_children(n, &cell, &s).unwrap();
        }
    }
    t.update_filtered();
    t.validate_geometry(&s).unwrap();
    let st = t.stats();
    assert!(st.avg_potential_per_parent < 4.5 && st.avg_potential_per_parent > 3.0, "{st:?}");
}

pub(crate) fn leaves_of(t: &Octex) -> Vec<NodeId> {
    let mut out = Vec::new();
    let mut stack = vec![Octex::ROOT];
    while let Some(n) = stack.pop() {
        if t.is_leaf(n) {
            out.push(n);
        } else {
            stack.extend(t.children(n).map(|(_, c)| c));
        }
    }
    out
}

#[test]
fn children_inherit_and_lookups_find_the_deepest_node() {
    let m = square();
    let s = Surface::new(&m);
    let mut t =
        Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0; 3]), ChannelDesc::scalar("bump", 0.25)]).unwrap();
    let p = Vec3::new(0.3, 0.6, 0.0);
    let leaf = refine_at(&mut t, &s, p, 6);
    assert_eq!(t.depth(leaf), 6);
    assert_eq!(t.node_value(leaf, None, 1)[0], 0.25, "inherited the scalar");
    t.set_node_value(leaf, 0, red());
    assert_eq!(t.get_value(p, None, 0), red());
    assert_eq!(t.get_value(Vec3::new(0.9, 0.1, 0.0), None, 0), [1.0; 4], "elsewhere still white");
    assert_eq!(t.get_value(p, None, 1)[0], 0.25, "other channel untouched");
    t.update_filtered();
    t.validate_geometry(&s).unwrap();
    // The root's filtered scalar is the area-weighted mean: the leaf's area at 1.0, the
    // rest at the base 0.25.
    t.set_node_value(leaf, 1, [1.0, 0.0, 0.0, 0.0]);
    t.update_filtered();
    let share = t.node_area(leaf) / t.node_area(Octex::ROOT);
    let f = t.filtered_value(Octex::ROOT, 1)[0];
    assert!((f - (0.25 + 0.75 * share)).abs() < 1e-5, "{f} vs share {share}");
}

#[test]
fn filtered_samples_weigh_children_by_area() {
    let m = square();
    let s = Surface::new(&m);
    let mut t = Octex::new(&s, vec![ChannelDesc::scalar("v", 0.0)]).unwrap();
    let root_cell = t.root_cell();
    t.touch_children(Octex::ROOT, &root_cell, &s).unwrap();
    let kids: Vec<(usize, NodeId)> = t.children(Octex::ROOT).collect();
    assert_eq!(kids.len(), 4);
    // Give each child its own value; the root's filtered value is the area-weighted mean.
    let mut want = 0.0f64;
    let mut total = 0.0f64;
    for (i, &(_, c)) in kids.iter().enumerate() {
        t.set_node_value(c, 0, [i as f32, 0.0, 0.0, 0.0]);
        want += t.node_area(c) as f64 * i as f64;
        total += t.node_area(c) as f64;
    }
    t.update_filtered();
    let got = t.filtered_value(Octex::ROOT, 0)[0] as f64;
    assert!((got - want / total).abs() < 1e-5, "{got} vs {}", want / total);
    assert!((total - 1.0).abs() < 1e-4, "children areas sum to the square's area");
    t.validate_geometry(&s).unwrap();
}

#[test]
fn prune_removes_children_equal_to_their_parent() {
    let m = square();
    let s = Surface::new(&m);
    let mut t = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
    let p = Vec3::new(0.3, 0.6, 0.0);
    let leaf = refine_at(&mut t, &s, p, 8);
    t.set_node_value(leaf, 0, red());
    t.prune(&|_| 0.0);
    t.update_filtered();
    t.validate_geometry(&s).unwrap();
    // One branch down to the red leaf: one leaf plus eight parents.
    let st = t.stats();
    assert_eq!((st.leaves, st.parents), (1, 8), "{st:?}");
    assert_eq!(t.get_value(p, None, 0), red());
    // Paint it back: the tree collapses to the root.
    let (leaf, _, _) = t.probe_leaf(p);
    t.set_node_value(leaf, 0, [1.0; 4]);
    t.prune(&|_| 0.0);
    t.update_filtered();
    t.validate().unwrap();
    assert_eq!(t.node_count(), 1);
}

#[test]
fn prune_within_epsilon_depends_on_depth() {
    let m = square();
    let s = Surface::new(&m);
    let mut t = Octex::new(&s, vec![ChannelDesc::scalar("v", 1.0)]).unwrap();
    let p = Vec3::new(0.3, 0.6, 0.0);
    let leaf = refine_at(&mut t, &s, p, 4);
    t.set_node_value(leaf, 0, [1.04, 0.0, 0.0, 0.0]);
    let mut exact = t.clone();
    let before = exact.node_count();
    exact.prune(&|_| 0.0);
    assert_eq!(exact.node_count(), 5, "exact prune keeps the branch to the 1.04 leaf (was {before})");
    // Relative on float channels: 4% apart merges at 5%, not at 3%.
    let mut tight = t.clone();
    tight.prune(&|_| 0.03);
    assert_eq!(tight.node_count(), 5);
    let removed = t.prune(&|d| if d >= 4 { 0.05 } else { 0.0 });
    assert!(removed > 0);
    t.update_filtered();
    t.validate().unwrap();
    assert_eq!(t.node_count(), 1, "the near-equal leaf and its empty ancestors went");
}

#[test]
fn limits_and_frozen_mode_stop_growth() {
    let m = square();
    let s = Surface::new(&m);
    let mut t = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
    t.set_limits(Limits { frozen: true, ..Limits::default() });
    let cell = t.root_cell();
    assert!(!t.touch_children(Octex::ROOT, &cell, &s).unwrap());
    assert_eq!(t.node_count(), 1);
    t.set_limits(Limits { max_nodes: 3, ..Limits::default() });
    assert!(!t.touch_children(Octex::ROOT, &cell, &s).unwrap(), "four children would exceed three nodes");
    t.set_limits(Limits { max_depth: 1, ..Limits::default() });
    assert!(t.touch_children(Octex::ROOT, &cell, &s).unwrap());
    let (c, cc, _) = t.probe_leaf(Vec3::new(0.3, 0.3, 0.0));
    assert!(!t.touch_children(c, &cc, &s).unwrap(), "depth limit");
    t.validate_geometry(&s).unwrap();
}

#[test]
fn thin_plate_keeps_both_sides_apart() {
    let m = thin_plate();
    let s = Surface::new(&m);
    let mut t = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
    // A cell at depth 6 (edge ~1/60) holds both faces 0.002 apart.
    let p = Vec3::new(0.3, 0.6, 0.0);
    let leaf = refine_at(&mut t, &s, Vec3::new(0.3, 0.6, 0.001), 6);
    assert!(t.is_mixed(leaf));
    t.composite(leaf, Some(Vec3::Z), 0, |_| red());
    t.composite(leaf, Some(-Vec3::Z), 0, |_| [0.0, 0.0, 1.0, 1.0]);
    assert_eq!(t.get_value(p, Some(Vec3::Z), 0), red(), "top stays red");
    assert_eq!(t.get_value(p, Some(-Vec3::Z), 0), [0.0, 0.0, 1.0, 1.0], "bottom blue");
    // Repeated paint from near the same direction merges instead of adding samples.
    t.composite(leaf, Some(Vec3::new(0.1, 0.0, 1.0)), 0, |_| red());
    assert_eq!(t.sample_count(leaf), 3, "untagged base, top, bottom");
    t.update_filtered();
    t.validate_geometry(&s).unwrap();
    let packed = t.pack();
    assert_eq!(packed.lookup(p, Some(Vec3::Z), 0), red());
    assert_eq!(packed.lookup(p, Some(-Vec3::Z), 0), [0.0, 0.0, 1.0, 1.0]);
}

#[test]
fn packed_lookups_match_the_editable_tree() {
    let m = square();
    let s = Surface::new(&m);
    let mut t =
        Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0; 3]), ChannelDesc::scalar("bump", 0.0)]).unwrap();
    let mut x = 0.05f32;
    for i in 0..40 {
        let p = Vec3::new(x, (x * 7.3).fract(), 0.0);
        let leaf = refine_at(&mut t, &s, p, 3 + (i % 6) as u8);
        t.set_node_value(leaf, 0, [x, 1.0 - x, 0.5, 1.0]);
        t.set_node_value(leaf, 1, [x * 3.0, 0.0, 0.0, 0.0]);
        x = (x + 0.137).fract();
    }
    // Prune so that parents have missing children (their samples stand for them).
    t.prune(&|_| 0.0);
    t.update_filtered();
    t.validate_geometry(&s).unwrap();
    let packed = t.pack();
    assert_eq!(packed.node_count(), t.node_count());
    assert!(
        (0..t.nodes.len() as u32).any(|n| t.nodes[n as usize].flags & flag::FREE == 0
            && t.nodes[n as usize].exists != 0
            && t.nodes[n as usize].exists != t.nodes[n as usize].potential),
        "some parent misses children"
    );
    // Regression: the accessor's result cache once answered a point in an existing child
    // with the value of a missing sibling looked up just before (octex sample depended on
    // the order of the points). Sorted, coherent points exercise the cache.
    let sorted: Vec<Vec3> = (0..250 * 250)
        .map(|i| Vec3::new((i % 250) as f32 / 250.0 + 0.001, (i / 250) as f32 / 250.0 + 0.001, 0.0))
        .collect();
    for w in [0.0, 0.004, 0.02] {
        let mut acc = packed.accessor();
        for &p in &sorted {
            assert_eq!(acc.filtered(p, None, w, 0), t.get_filtered(p, None, w, 0), "accessor at {p} w {w}");
        }
    }
    let mut acc = packed.accessor();
    for i in 0..2000 {
        let p = Vec3::new((i as f32 * 0.618).fract(), (i as f32 * 0.377).fract(), 0.0);
        for w in [0.0, 0.001, 0.01, 0.05, 0.3, 2.0] {
            for c in 0..2 {
                let a = t.get_filtered(p, None, w, c);
                let b = packed.filtered(p, None, w, c);
                let d = acc.filtered(p, None, w, c);
                for k in 0..4 {
                    assert!((a[k] - b[k]).abs() < 1e-6, "p {p} w {w}: {a:?} vs {b:?}");
                    assert!((d[k] - b[k]).abs() < 1e-6, "accessor p {p} w {w}: {d:?} vs {b:?}");
                }
            }
        }
        assert_eq!(t.get_value(p, None, 0), packed.lookup(p, None, 0));
    }
}

#[test]
fn set_value_at_creates_the_path_and_only_the_path() {
    let m = square();
    let s = Surface::new(&m);
    let mut t = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
    let p = Vec3::new(0.71, 0.23, 0.0);
    let n = t.set_value_at(p, 7, None, 0, red(), &s).unwrap();
    assert_eq!(t.depth(n), 7);
    assert_eq!(t.node_count(), 8, "one node per level, no siblings");
    assert_eq!(t.get_value(p, None, 0), red());
    assert_eq!(t.get_value(Vec3::new(0.2, 0.8, 0.0), None, 0), [1.0; 4]);
    // Off the surface, the walk stops where no potential child holds the point.
    let off = t.touch_leaf(Vec3::new(0.5, 0.5, 0.3), 7, &s).unwrap();
    assert!(t.depth(off) < 7);
    t.update_filtered();
    t.validate_geometry(&s).unwrap();
}

/// Issue #9 item 4: prune epsilons are in each channel's own unit. 8-bit: absolute, one
/// step is 1/255. Half and float: relative to the larger magnitude, so no epsilon short of
/// 100% merges a small value into zero.
#[test]
fn prune_epsilons_are_in_each_channels_own_unit() {
    use crate::tree::within_epsilon;
    let step = 1.0 / 255.0;
    assert!(within_epsilon(ChannelType::Rgb8, 0.0, step, step));
    assert!(!within_epsilon(ChannelType::Rgb8, 0.0, 2.0 * step, step));
    assert!(!within_epsilon(ChannelType::Rgba8, 0.0, step, step * 0.99));
    assert!(within_epsilon(ChannelType::F32, 1000.0, 1000.5, 1e-3));
    assert!(!within_epsilon(ChannelType::F32, 1.0, 1.002, 1e-3));
    assert!(!within_epsilon(ChannelType::F32, 0.0, 1e-4, 0.5));
    assert!(within_epsilon(ChannelType::Rgb16f, 0.0, 0.0, 0.0));
    let one_ulp = half::f16::from_f32(1.0).to_f32() + half::f16::EPSILON.to_f32();
    assert!(within_epsilon(ChannelType::Rgb16f, 1.0, one_ulp, 1e-3));
    assert!(!within_epsilon(ChannelType::Rgb16f, 1.0, one_ulp, 1e-4));
}

#[test]
fn a_split_with_no_surface_in_any_octant_makes_no_block() {
    // A cell whose clipped triangles leave no area in any octant (bake meets them: slivers
    // and degenerate triangles) is split with no potential children: no block, no slot
    // written. It panicked once ("slots 4294967295..4294967295") when blocks were written a
    // page run at a time.
    let m = square();
    let s = Surface::new(&m);
    let mut t = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
    let before = t.node_count();
    t.apply_split(0, &build::ChildGeometry::default());
    assert!(t.is_split(Octex::ROOT));
    assert_eq!(t.potential_mask(Octex::ROOT), 0);
    assert_eq!(t.node_count(), before);
    assert!(t.create_children(0, 0xff), "nothing to create is not a refusal");
    assert_eq!(t.child_mask(Octex::ROOT), 0);
}

/// One random edit of [`prune_dirty_is_the_full_prune_of_a_pruned_tree`]: a point of the
/// surface (triangle, barycentrics), a depth, a normal or none, a colour of a small palette
/// (so that edits often repaint a cell with what its parent holds and prune has work).
type Edit = (usize, f32, f32, u8, bool, usize);

fn apply_edits(t: &mut Octex, s: &Surface, edits: &[Edit]) {
    const PALETTE: [[f32; 4]; 3] = [[1.0; 4], [1.0, 0.0, 0.0, 1.0], [0.0, 0.0, 1.0, 1.0]];
    for &(tri, u, v, depth, with_normal, colour) in edits {
        let k = (tri % s.len()) as u32;
        let [a, b, c] = *s.triangle(k);
        let (u, v) = if u + v > 1.0 { (1.0 - u, 1.0 - v) } else { (u, v) };
        let p = a + (b - a) * u + (c - a) * v;
        let normal = with_normal.then(|| s.normal(k));
        t.set_value_at(p, depth, normal, 0, PALETTE[colour % PALETTE.len()], s).unwrap();
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 32, .. Default::default() })]

    /// Issue 13: after a stroke the engine prunes only the dirty nodes and their ancestors
    /// (`prune_dirty`), trusting the rest of the tree to be pruned already. Oracle: the full
    /// prune of the same tree, on random edits (with and without normal tags, on a sphere
    /// and on a thin plate whose cells hold both sides) of a tree pruned and refreshed
    /// before them. It also checks that neither prune writes (copies) a page where there is
    /// nothing to prune.
    #[test]
    fn prune_dirty_is_the_full_prune_of_a_pruned_tree(
        plate in proptest::bool::ANY,
        first in proptest::collection::vec((0usize..10_000, 0.0f32..1.0, 0.0f32..1.0, 1u8..7, proptest::bool::ANY, 0usize..3), 1..40),
        then in proptest::collection::vec((0usize..10_000, 0.0f32..1.0, 0.0f32..1.0, 1u8..7, proptest::bool::ANY, 0usize..3), 0..20),
        eps_step in proptest::sample::select(vec![0.0f32, 0.5 / 255.0, 1.5 / 255.0]),
    ) {
        let m = if plate { thin_plate() } else { crate::mesh::builtin("sphere").unwrap() };
        let s = Surface::new(&m);
        let eps = move |d: u8| eps_step * f32::from(d) * 0.25;
        let mut t = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
        apply_edits(&mut t, &s, &first);
        t.prune(&eps);
        t.update_filtered();
        // A pruned, refreshed tree: nothing is dirty, so prune_dirty reads nothing, and
        // the full prune finds nothing to remove; neither copies a page of a clone.
        let snap = t.clone();
        let shared = t.unshared_bytes(&snap);
        proptest::prop_assert_eq!(t.prune_dirty(&eps), 0);
        proptest::prop_assert_eq!(t.unshared_bytes(&snap), shared, "prune_dirty wrote with nothing dirty");
        proptest::prop_assert_eq!(t.prune(&eps), 0, "the full prune of a pruned tree removes nothing");
        proptest::prop_assert_eq!(t.unshared_bytes(&snap), shared, "the full prune of a pruned tree wrote");
        proptest::prop_assert!(t == snap);
        apply_edits(&mut t, &s, &then);
        let mut full = t.clone();
        let removed = t.prune_dirty(&eps);
        proptest::prop_assert_eq!(full.prune(&eps), removed);
        proptest::prop_assert!(t == full, "prune_dirty and the full prune disagree");
        t.update_filtered();
        proptest::prop_assert!(t.validate().is_ok(), "{:?}", t.validate());
    }
}

#[test]
fn is_live_is_exactly_the_slots_reachable_from_the_root() {
    // Oracle: the nodes a walk from the root reaches through `children`; every other slot
    // (free octants of blocks, pruned nodes, slots past the end) is not live.
    let m = thin_plate();
    let s = Surface::new(&m);
    let mut t = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
    let mut state = 7u64;
    let mut next = || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    let mut free_seen = 0;
    for round in 0..6 {
        for _ in 0..60 {
            let p = Vec3::new(next(), next(), if next() < 0.5 { 0.001 } else { -0.001 });
            let colour = if round % 2 == 0 { red() } else { [1.0; 4] };
            t.set_value_at(p, 4 + (next() * 5.0) as u8, None, 0, colour, &s).unwrap();
        }
        t.prune(&|_| 0.0);
        t.update_filtered();
        let mut reachable = std::collections::HashSet::new();
        let mut stack = vec![Octex::ROOT];
        while let Some(n) = stack.pop() {
            reachable.insert(n.0);
            stack.extend(t.children(n).map(|(_, c)| c));
        }
        assert_eq!(reachable.len(), t.node_count());
        let slots = t.stats().slots as u32;
        let live = (0..slots + 100).filter(|&i| t.is_live(NodeId(i))).count();
        assert_eq!(live, reachable.len(), "round {round}");
        free_seen += slots as usize - live;
        for i in 0..slots + 100 {
            assert_eq!(t.is_live(NodeId(i)), reachable.contains(&i), "slot {i}, round {round}");
        }
    }
    assert!(free_seen > 1000, "the walk saw free slots to tell apart ({free_seen})");
}

/// A one-sided model (a sphere) painted with normal-tagged paint on one side and untagged
/// paint everywhere, in `channels` channels, pruned and filtered: most parents are not mixed
/// and hold no extras.
fn painted_one_sided(channels: usize) -> Octex {
    let m = crate::mesh::builtin("sphere").unwrap();
    let s = Surface::new(&m);
    let descs: Vec<ChannelDesc> = (0..channels)
        .map(|c| match c % 3 {
            0 => ChannelDesc::color(&format!("c{c}"), [1.0; 3]),
            1 => ChannelDesc::scalar(&format!("c{c}"), 0.25),
            _ => ChannelDesc { name: format!("c{c}"), ty: ChannelType::Rgba16f, default: [0.5, 0.5, 0.5, 1.0] },
        })
        .collect();
    let mut t = Octex::new(&s, descs).unwrap();
    for round in 0..5 {
        for n in leaves_of(&t) {
            let cell = t.cell_of(n);
            t.touch_children(n, &cell, &s).unwrap();
        }
        for (i, n) in leaves_of(&t).into_iter().enumerate() {
            let x = (i as f32 * 0.61 + round as f32).sin();
            let east = t.cell_of(n).center().x > 0.3;
            match (i + round) % 5 {
                0 if east => t.composite(n, Some(Vec3::new(x, 1.0, 0.3)), 0, |_| [x.abs(), 0.5, 0.9, 1.0]),
                1 => t.composite(n, None, channels - 1, |_| [0.25, x.abs(), 1.0, 0.5]),
                2 => t.set_node_value(n, 0, [x.abs(), 0.1, 0.2, 1.0]),
                _ => {}
            }
        }
    }
    t.prune(&|_| 0.0);
    t.update_filtered();
    t
}

/// Checks [`Octex::parent_filter_block`] on every node of `t` against the general functions;
/// returns (nodes it computed, of them with a direction, parents).
fn check_parent_filter_block(t: &Octex) -> (usize, usize, usize) {
    let widths: Vec<usize> = t.channels.iter().map(|c| c.desc.ty.bytes()).collect();
    let mut recs = vec![0u8; widths.iter().sum()];
    let (mut fast, mut tagged, mut parents) = (0, 0, 0);
    for n in 0..t.nodes.len() as u32 {
        let node = t.nodes[n as usize];
        if node.flags & flag::FREE != 0 {
            continue;
        }
        parents += usize::from(node.exists != 0);
        let Some(dir) = t.parent_filter_block(n, node, &mut recs) else { continue };
        assert!(node.exists != 0 && node.flags & (flag::MIXED | flag::EXTRAS) == 0 && t.channels.len() <= 4);
        fast += 1;
        let mut at = 0;
        for (c, &w) in widths.iter().enumerate() {
            let mut want = vec![0u8; w];
            t.channels[c].desc.ty.encode(t.compute_filtered(n, c), &mut want);
            assert_eq!(&recs[at..at + w], &want[..], "node {n} channel {c}");
            at += w;
        }
        let below = (0..8).any(|o| node.exists & (1 << o) != 0 && t.dirs[node.slot_of(o) as usize] != normal::UNTAGGED);
        let own = t.normals[n as usize] != normal::UNTAGGED;
        match dir {
            Some(d) => {
                tagged += 1;
                assert!(own || below, "node {n}: a direction without a tagged sample");
                assert_eq!(d, t.directions_of(n).dir, "node {n}");
            }
            None => assert!(!own && !below, "node {n}: no direction given"),
        }
    }
    (fast, tagged, parents)
}

/// The loader's one-pass computation of a parent's filtered samples and direction gives what
/// the general functions give, node by node (every channel's `compute_filtered`, encoded, and
/// `directions_of`'s direction where a tagged sample is at or below), on a painted tree and
/// on its loaded copy (whose facings are untagged, so that some parents have no direction),
/// and declines the nodes it does not cover (mixed, with extras, more than four channels);
/// the loaded tree's filtered samples and directions are the filter pass's.
#[test]
fn the_parents_one_pass_filter_is_compute_filtered_and_directions_of() {
    for channels in [1, 3, 5] {
        let t = painted_one_sided(channels);
        let u = crate::io::from_bytes(&crate::io::to_bytes(&t).unwrap(), std::path::Path::new("p.otx")).unwrap();
        for (what, tree) in [("painted", &t), ("loaded", &u)] {
            let (fast, tagged, parents) = check_parent_filter_block(tree);
            if channels > 4 {
                assert_eq!(fast, 0, "{what}");
                continue;
            }
            assert!(fast * 2 > parents, "{what}, {channels} channels: {fast} of {parents} parents in one pass");
            if what == "loaded" {
                assert!(tagged > 50 && tagged + 50 < fast, "{what}: {tagged} of {fast} with directions");
            }
        }
        let mut again = u.clone();
        again.rebuild_filtered();
        for c in 0..channels {
            assert!(again.channels[c].filtered == u.channels[c].filtered, "{channels} channels: channel {c}");
        }
        assert!(again.dirs == u.dirs && again.dir_filtered == u.dir_filtered, "{channels} channels");
    }
}
