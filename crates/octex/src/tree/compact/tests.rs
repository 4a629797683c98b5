//! Compaction against the tree it was made from: slot by slot along the same paths (the
//! oracle: two layouts of one tree hold the same bytes at every path), lookups at points of
//! the surface, files, and further painting.

use glam::Vec3;

use super::super::{flag, Octex, NONE};
use crate::paint::{apply_stroke, Brush, BrushColor, BrushMode, Camera, ProjectedSurface, Settings, Stroke};
use crate::{mesh, ChannelDesc, Surface};

#[path = "../../../tests/support/splitmix.rs"]
mod splitmix;
use splitmix::Rng;

fn camera(rng: &mut Rng) -> Camera {
    let z = 2.0 * rng.f() - 1.0;
    let phi = rng.f() * std::f32::consts::TAU;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let eye = Vec3::new(r * phi.cos(), r * phi.sin(), z) * (1.5 + 2.0 * rng.f());
    let up = if eye.normalize().dot(Vec3::Y).abs() > 0.9 { Vec3::X } else { Vec3::Y };
    Camera::new(eye, Vec3::ZERO, up, 160, 120)
}

/// Random strokes, erasing ones among them (prune frees blocks), with a second channel
/// so that records have more than one part.
fn painted(model: &str, seed: u64, strokes: usize) -> (Surface, Octex) {
    let m = mesh::builtin(model).unwrap();
    let s = Surface::new(&m);
    let mut t = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0, 1.0, 1.0]), ChannelDesc::scalar("rough", 0.5)])
        .unwrap();
    let mut rng = Rng(seed);
    for k in 0..strokes {
        let cam = camera(&mut rng);
        let proj = ProjectedSurface::new(&s, &cam);
        let erase = k % 4 == 3;
        let brush = Brush {
            color: BrushColor::Rgb([rng.f(), rng.f(), rng.f()]),
            radius: 2.0 + 14.0 * rng.f(),
            hardness: 0.3 + 0.7 * rng.f(),
            mode: if erase { BrushMode::Erase } else { BrushMode::default() },
            ..Brush::default()
        };
        let pts: Vec<[f32; 2]> = (0..1 + rng.next() % 3).map(|_| [160.0 * rng.f(), 120.0 * rng.f()]).collect();
        apply_stroke(&mut t, &s, &proj, &Stroke::new(brush, &pts), &Settings::default()).unwrap();
    }
    (s, t)
}

/// Panics unless `a` and `b` hold the same bytes at every slot of every live block reached
/// by the same path (node records but for their slot numbers, samples, filtered samples,
/// normal codes, areas, side directions, tagged samples and side records). With
/// `free_bytes` false, free slots (potential children not made) are compared only in what
/// is read of them (record and area): their other bytes are what the block they lie in
/// held before, which depends on where it came from.
fn assert_same_tree(a: &Octex, b: &Octex, free_bytes: bool) {
    assert_eq!(a.live, b.live);
    assert_eq!(a.channels.len(), b.channels.len());
    let mut stack = vec![(0u32, 0u32)];
    let mut slots = 0usize;
    while let Some((x, y)) = stack.pop() {
        slots += 1;
        let (nx, ny) = (a.nodes[x as usize], b.nodes[y as usize]);
        let at = format!("slots {x} / {y}");
        assert_eq!(
            (nx.potential, nx.exists, nx.depth, nx.flags),
            (ny.potential, ny.exists, ny.depth, ny.flags),
            "{at}"
        );
        assert_eq!(nx.first_child == NONE, ny.first_child == NONE, "{at}");
        assert_eq!(nx.parent == NONE, ny.parent == NONE, "{at}");
        assert_eq!(a.areas[x as usize].to_bits(), b.areas[y as usize].to_bits(), "{at}");
        if !free_bytes && nx.flags & flag::FREE != 0 {
            continue;
        }
        assert_eq!(a.normals[x as usize], b.normals[y as usize], "{at}");
        assert_eq!(a.dirs[x as usize], b.dirs[y as usize], "{at}");
        for (ca, cb) in a.channels.iter().zip(&b.channels) {
            assert_eq!(ca.values.get(x as usize), cb.values.get(y as usize), "{at}");
            assert_eq!(ca.filtered.get(x as usize), cb.filtered.get(y as usize), "{at}");
        }
        assert_eq!(a.extras.get(&x), b.extras.get(&y), "{at}");
        if free_bytes || nx.flags & flag::MIXED != 0 {
            // (Lookups read side records only at thin parts; elsewhere a slot may keep those
            // of the node that held it before a prune.)
            assert_eq!(a.dir_filtered.get(&x), b.dir_filtered.get(&y), "{at}");
        }
        if nx.flags & flag::FREE == 0 && nx.first_child != NONE {
            for k in 0..nx.potential.count_ones() {
                assert_eq!(b.nodes[(ny.first_child + k) as usize].parent, y, "{at}: parent link");
                stack.push((nx.first_child + k, ny.first_child + k));
            }
        }
    }
    assert!(slots >= a.live);
}

fn surface_points(s: &Surface, n: usize) -> Vec<(Vec3, Vec3)> {
    let step = (s.len() / n).max(1);
    (0..s.len() as u32)
        .step_by(step)
        .map(|t| {
            let [p, q, r] = *s.triangle(t);
            ((p + q + r) / 3.0, s.normal(t))
        })
        .collect()
}

#[test]
fn compaction_keeps_every_slot_and_lookup_and_drops_the_free_blocks() {
    for (model, seed) in [("wing", 3u64), ("sphere", 5), ("figure-eight", 7)] {
        let (s, t) = painted(model, seed, 40);
        assert!(t.free_blocks.iter().any(|f| !f.is_empty()), "{model}: the erasing strokes freed blocks");
        assert!(t.scattered_slots() > 0);
        let mut c = t.clone();
        c.compact();
        assert_eq!(c.scattered_slots(), 0);
        assert!(c.validate().is_ok(), "{model}: {:?}", c.validate());
        assert_same_tree(&t, &c, true);
        assert!(c.free_blocks.iter().all(|f| f.is_empty()));
        assert!(c.nodes.len() < t.nodes.len(), "{model}: the free blocks are gone");
        // Breadth-first: depths never decrease along the slots, and compacting again moves
        // nothing.
        assert!(c.nodes.iter().collect::<Vec<_>>().windows(2).all(|w| w[0].depth <= w[1].depth));
        let mut again = c.clone();
        again.compact();
        assert!(again == c, "{model}: a compact tree is its own compaction");
        let d = t.extras.iter().count() + t.dir_filtered.iter().count();
        assert!(d > 0, "{model}: the strokes made tagged samples or side records");
        for (p, n) in surface_points(&s, 300) {
            for ch in 0..2 {
                assert_eq!(t.get_value(p, Some(n), ch), c.get_value(p, Some(n), ch));
                assert_eq!(t.get_value(p, None, ch), c.get_value(p, None, ch));
                for w in [0.003, 0.02, 0.1, 0.5] {
                    assert_eq!(t.get_filtered(p, Some(n), w, ch), c.get_filtered(p, Some(n), w, ch));
                    assert_eq!(
                        t.get_filtered_all_sides(p, Some(n), w, ch),
                        c.get_filtered_all_sides(p, Some(n), w, ch)
                    );
                    assert_eq!(t.get_smooth(p, Some(n), w, ch), c.get_smooth(p, Some(n), w, ch));
                }
            }
        }
    }
}

#[test]
fn a_compacted_tree_saves_the_same_file_and_a_loaded_one_is_compact() {
    let (_s, t) = painted("wing", 11, 30);
    let mut c = t.clone();
    c.compact();
    let (ft, fc) = (crate::io::to_bytes(&t).unwrap(), crate::io::to_bytes(&c).unwrap());
    assert!(ft == fc, "the file does not depend on the layout");
    let path = std::path::Path::new("mem.otx");
    let loaded = crate::io::from_bytes(&ft, path).unwrap();
    assert!(crate::io::from_bytes(&fc, path).unwrap() == loaded);
    let mut l2 = loaded.clone();
    l2.compact();
    assert!(l2 == loaded, "the loader's layout is the compact one");
    assert_eq!(loaded.scattered_slots(), 0);
}

#[test]
fn painting_after_compaction_paints_the_same_tree() {
    let (s, t) = painted("wing", 13, 25);
    let mut c = t.clone();
    c.compact();
    let len0 = c.nodes.len();
    let (mut a, mut b) = (t, c);
    let mut rng = Rng(99);
    // The slots the free list held after some stroke: those it no longer holds were handed
    // out again since.
    let free_slots = |t: &Octex| -> std::collections::HashSet<u32> {
        let mut set = std::collections::HashSet::new();
        for (size, blocks) in t.free_blocks.iter().enumerate() {
            for &first in blocks {
                set.extend(first..first + size as u32);
            }
        }
        set
    };
    let mut ever_free = std::collections::HashSet::new();
    for k in 0..12 {
        let cam = camera(&mut rng);
        let proj = ProjectedSurface::new(&s, &cam);
        let brush = Brush {
            color: BrushColor::Rgb([rng.f(), 0.2, 0.9]),
            radius: 3.0 + 10.0 * rng.f(),
            mode: if k % 3 == 2 { BrushMode::Erase } else { BrushMode::default() },
            ..Brush::default()
        };
        let st = Stroke::new(brush, &[[80.0 + 40.0 * rng.f(), 60.0 + 30.0 * rng.f()]]);
        let ra = apply_stroke(&mut a, &s, &proj, &st, &Settings::default()).unwrap();
        let rb = apply_stroke(&mut b, &s, &proj, &st, &Settings::default()).unwrap();
        assert_eq!((ra.nodes_added, ra.pixels_painted), (rb.nodes_added, rb.pixels_painted), "stroke {k}");
        assert_same_tree(&a, &b, false);
        ever_free.extend(free_slots(&b));
    }
    assert!(b.scattered_slots() > 0, "the strokes after compaction count again");
    // Out of place: every slot appended since, every free one, and every one reused from
    // the free list (at least once each).
    let free_now = free_slots(&b);
    let reused = ever_free.difference(&free_now).count();
    assert!(reused > 0, "the erasing strokes freed blocks that later strokes took again");
    assert!(
        b.scattered_slots() >= (b.nodes.len() - len0 + free_now.len() + reused) as u64,
        "{} out of place, {} appended, {} free, {reused} reused",
        b.scattered_slots(),
        b.nodes.len() - len0,
        free_now.len()
    );
}
