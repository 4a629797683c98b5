//! A session that compacts its tree's layout: undo and redo stay exact against full copies,
//! the compacted tree holds the same cells as one painted without compaction, and viewers
//! are told to re-read everything.

mod paint_common;

use glam::Vec3;
use octex::paint::{Brush, BrushColor, BrushMode, Camera, Session, Settings, Stroke};
use octex::{CompactPolicy, NodeId, Octex};
use paint_common::*;

/// Compacts after every stroke that allocated or freed a slot.
const ALWAYS: CompactPolicy = CompactPolicy { ratio: 0.0, min_slots: 1 };

#[path = "support/splitmix.rs"]
mod splitmix;
use splitmix::Rng;

fn stroke(rng: &mut Rng, k: usize) -> (Camera, Stroke) {
    let eyes = [Vec3::new(0.0, 0.0, 3.0), Vec3::new(3.0, 0.5, 0.0), Vec3::new(-1.0, 2.5, -1.5)];
    let cam = Camera::new(eyes[k % 3], Vec3::ZERO, Vec3::Y, 200, 150);
    let brush = Brush {
        color: BrushColor::Rgb([rng.f(), rng.f(), rng.f()]),
        radius: 3.0 + 15.0 * rng.f(),
        hardness: 0.4 + 0.6 * rng.f(),
        mode: if k % 5 == 4 { BrushMode::Erase } else { BrushMode::default() },
        ..Brush::default()
    };
    let pts: Vec<[f32; 2]> = (0..1 + rng.next() % 3).map(|_| [40.0 + 120.0 * rng.f(), 30.0 + 90.0 * rng.f()]).collect();
    (cam, Stroke::new(brush, &pts))
}

/// Panics unless the two trees hold the same cells (by octant path) with the same samples,
/// filtered samples, areas and flags, whatever their slots.
/// Paints a random stroke and keeps `reference` (full copies, `at` the current one) in step:
/// a stroke that paints nothing is not recorded and keeps the redo side. Returns the new `at`.
fn stroke_against(ses: &mut Session, rng: &mut Rng, k: usize, reference: &mut Vec<Octex>, at: usize) -> usize {
    let (cam, st) = stroke(rng, k);
    let r = ses.apply_stroke(&cam, &st, &Settings::default()).unwrap();
    if r.pixels_painted > 0 || *ses.octex() != reference[at] {
        reference.truncate(at + 1);
        reference.push(ses.octex().clone());
        return at + 1;
    }
    at
}

fn assert_same_cells(a: &Octex, b: &Octex) {
    assert_eq!(a.node_count(), b.node_count());
    let mut stack = vec![(Octex::ROOT, Octex::ROOT)];
    while let Some((x, y)) = stack.pop() {
        assert_eq!(
            (a.potential_mask(x), a.child_mask(x), a.depth(x), a.is_mixed(x), a.is_split(x)),
            (b.potential_mask(y), b.child_mask(y), b.depth(y), b.is_mixed(y), b.is_split(y))
        );
        assert_eq!(a.node_area(x).to_bits(), b.node_area(y).to_bits());
        for c in 0..a.channel_count() {
            assert_eq!(a.node_samples(x, c), b.node_samples(y, c));
            assert_eq!(a.filtered_value(x, c), b.filtered_value(y, c));
        }
        let ca: Vec<(usize, f32)> = a.child_areas(x).collect();
        let cb: Vec<(usize, f32)> = b.child_areas(y).collect();
        assert_eq!(ca, cb);
        let kids_a: Vec<(usize, NodeId)> = a.children(x).collect();
        let kids_b: Vec<(usize, NodeId)> = b.children(y).collect();
        assert_eq!(kids_a.iter().map(|k| k.0).collect::<Vec<_>>(), kids_b.iter().map(|k| k.0).collect::<Vec<_>>());
        stack.extend(kids_a.iter().zip(&kids_b).map(|(p, q)| (p.1, q.1)));
    }
}

#[test]
fn undo_and_redo_across_compactions_are_exact_and_the_cells_are_those_painted_without() {
    let (_m, s, t) = white("wing");
    let mut ses = Session::new(t.clone(), s.clone());
    ses.set_compaction(Some(ALWAYS));
    let mut plain = Session::new(t, s);
    plain.set_compaction(None);
    let mut rng = Rng(20021);
    let mut states = vec![ses.octex().clone()];
    for k in 0..18 {
        let (cam, st) = stroke(&mut rng, k);
        ses.apply_stroke(&cam, &st, &Settings::default()).unwrap();
        plain.apply_stroke(&cam, &st, &Settings::default()).unwrap();
        assert_same_cells(ses.octex(), plain.octex());
        assert_eq!(ses.octex().scattered_slots(), 0, "stroke {k}: compacted after it");
        // (A stroke that paints nothing is not recorded.)
        if ses.journal().undo_len() == states.len() {
            states.push(ses.octex().clone());
        }
    }
    let steps = states.len() - 1;
    assert!(steps >= 10, "{steps} strokes recorded");
    assert!(ses.compactions() >= 10, "{} compactions", ses.compactions());
    assert_eq!(plain.compactions(), 0);
    assert!(plain.octex().scattered_slots() > 0);
    // Undo everything, checking each state exactly (slot for slot, as recorded).
    for i in (0..steps).rev() {
        assert!(ses.undo().is_some());
        assert!(*ses.octex() == states[i], "undo to state {i}");
    }
    while ses.redo().is_some() {}
    assert!(*ses.octex() == states[steps]);
    // Random undos, redos and strokes against a reference of full copies.
    let mut reference = states.clone();
    let mut at = reference.len() - 1;
    for k in 0..30 {
        match rng.next() % 4 {
            0 if at > 0 => {
                ses.undo().unwrap();
                at -= 1;
            }
            1 if at + 1 < reference.len() => {
                ses.redo().unwrap();
                at += 1;
            }
            _ => at = stroke_against(&mut ses, &mut rng, k, &mut reference, at),
        }
        assert!(*ses.octex() == reference[at], "step {k}");
    }
}

#[test]
fn a_compaction_is_logged_everywhere_and_within_the_budget() {
    let (_m, s, t) = white("sphere");
    let mut ses = Session::new(t, s);
    assert_eq!(ses.compaction(), Some(CompactPolicy::default()));
    ses.set_compaction(None);
    let mut rng = Rng(7);
    for k in 0..6 {
        let (cam, st) = stroke(&mut rng, k);
        ses.apply_stroke(&cam, &st, &Settings::default()).unwrap();
    }
    let before = ses.octex().clone();
    let g = ses.generation();
    let bytes = ses.journal().bytes();
    assert!(ses.compact());
    assert_eq!(ses.compactions(), 1);
    assert_same_cells(&before, ses.octex());
    // Node ids changed: a viewer at `g` must re-read everything.
    let r = ses.changes_since(g).unwrap();
    assert!(!r.min.is_finite() && !r.max.is_finite(), "{r:?}");
    // The step beside the tree shares none of its pages now.
    assert!(ses.journal().bytes() >= bytes);
    let whole = octex::paint::undo::tree_bytes(ses.octex());
    assert!(ses.journal().bytes() >= whole / 2, "{} of a {whole}-byte tree", ses.journal().bytes());
    // Undoing the step beside the compaction renumbers too.
    let r = ses.undo().unwrap();
    assert!(!r.min.is_finite());
    let r = ses.redo().unwrap();
    assert!(!r.min.is_finite());
    assert_same_cells(&before, ses.octex());
    // A budget smaller than a tree keeps only the newest step.
    let (_m, s, t) = white("sphere");
    let mut small = Session::with_undo_budget(t, s, 1000);
    small.set_compaction(Some(ALWAYS));
    for k in 0..4 {
        let (cam, st) = stroke(&mut rng, k);
        small.apply_stroke(&cam, &st, &Settings::default()).unwrap();
    }
    assert_eq!(small.journal().undo_len(), 1);
    assert!(small.compactions() >= 3);
}

/// A session compacting in the background with `policy`, and one that never compacts, on
/// the same tree.
fn background_and_plain(model: &str, policy: CompactPolicy) -> (Session, Session) {
    let (_m, s, t) = white(model);
    let mut ses = Session::new(t.clone(), s.clone());
    ses.set_compaction(Some(policy));
    ses.set_background_compaction(true);
    let mut plain = Session::new(t, s);
    plain.set_compaction(None);
    (ses, plain)
}

#[test]
fn a_background_compaction_leaves_the_stroke_call_and_lands_when_polled() {
    let (mut ses, mut plain) = background_and_plain("wing", ALWAYS);
    assert!(!Session::new(ses.octex().clone(), ses.surface().clone()).background_compaction());
    let mut rng = Rng(20021);
    // (A stroke may paint nothing: then nothing is due.)
    for k in 0.. {
        let (cam, st) = stroke(&mut rng, k);
        ses.apply_stroke(&cam, &st, &Settings::default()).unwrap();
        plain.apply_stroke(&cam, &st, &Settings::default()).unwrap();
        if ses.compaction_pending() {
            break;
        }
        assert!(k < 20, "no stroke painted");
    }
    // The stroke call did not compact: its tree is the plain one, slot for slot.
    assert!(ses.octex().scattered_slots() > 0);
    assert_eq!(ses.compactions(), 0);
    assert!(ses.compaction_pending());
    assert!(*ses.octex() == *plain.octex());
    let g = ses.generation();
    let painted = ses.octex().clone();
    assert!(ses.wait_compaction());
    assert!(!ses.compaction_pending());
    assert_eq!(ses.compactions(), 1);
    assert_eq!(ses.octex().scattered_slots(), 0);
    // The tree a synchronous compaction gives, with the cells painted.
    let mut oracle = painted.clone();
    oracle.compact();
    assert!(*ses.octex() == oracle);
    assert_same_cells(ses.octex(), plain.octex());
    let r = ses.changes_since(g).unwrap();
    assert!(!r.min.is_finite() && !r.max.is_finite(), "{r:?}");
    // Nothing more to put in place.
    assert!(!ses.poll_compaction());
    assert!(!ses.wait_compaction());
    assert_eq!(ses.compactions(), 1);
    // Undo gives the tree before the stroke, redo the compacted one.
    while ses.undo().is_some() {}
    assert_eq!(ses.octex().node_count(), 1);
    while ses.redo().is_some() {}
    assert!(*ses.octex() == oracle);
    // Dropped with a compaction running: the thread ends on its own.
    for k in 0.. {
        let (cam, st) = stroke(&mut rng, k);
        ses.apply_stroke(&cam, &st, &Settings::default()).unwrap();
        if ses.compaction_pending() {
            break;
        }
        assert!(k < 20, "no stroke painted");
    }
    drop(ses);
}

#[test]
fn a_change_while_compacting_in_the_background_drops_the_result_and_starts_again() {
    let (mut ses, mut plain) = background_and_plain("sphere", ALWAYS);
    let mut rng = Rng(5);
    let mut paint = |ses: &mut Session, plain: &mut Session, k: usize| {
        let (cam, st) = stroke(&mut rng, k);
        ses.apply_stroke(&cam, &st, &Settings::default()).unwrap();
        plain.apply_stroke(&cam, &st, &Settings::default()).unwrap();
    };
    paint(&mut ses, &mut plain, 0);
    assert!(ses.compaction_pending());
    // A second stroke before the first compaction is put in place: it is of a stale tree.
    paint(&mut ses, &mut plain, 1);
    assert!(*ses.octex() == *plain.octex(), "nothing compacted yet");
    assert!(!ses.wait_compaction(), "a stale compaction is dropped");
    assert_eq!(ses.compactions(), 0);
    assert!(*ses.octex() == *plain.octex());
    // Still due: a new one started, of the tree as it is now.
    assert!(ses.compaction_pending());
    let mut oracle = ses.octex().clone();
    oracle.compact();
    assert!(ses.wait_compaction());
    assert!(*ses.octex() == oracle);
    assert_eq!(ses.compactions(), 1);
    // An undo overtakes one too, and so does replacing the tree.
    paint(&mut ses, &mut plain, 2);
    assert!(ses.compaction_pending());
    let after = ses.octex().clone();
    ses.undo().unwrap();
    assert!(*ses.octex() == oracle, "undo gives the compacted tree the stroke began from");
    assert!(!ses.wait_compaction());
    assert!(*ses.octex() == oracle);
    ses.redo().unwrap();
    assert!(*ses.octex() == after);
    // Undo and redo start none (as they compact nothing without one).
    assert!(!ses.compaction_pending());
    paint(&mut ses, &mut plain, 3);
    assert!(ses.wait_compaction());
    assert_same_cells(ses.octex(), plain.octex());
    paint(&mut ses, &mut plain, 5);
    ses.replace_octex(plain.octex().clone());
    assert!(!ses.compaction_pending());
    assert!(!ses.wait_compaction());
    // Turned off: strokes compact inside the call again.
    ses.set_background_compaction(false);
    paint(&mut ses, &mut plain, 4);
    assert_eq!(ses.octex().scattered_slots(), 0);
    assert!(!ses.compaction_pending());
}

#[test]
fn undo_and_redo_across_background_compactions_are_exact() {
    let (mut ses, _plain) = background_and_plain("wing", ALWAYS);
    let mut rng = Rng(77);
    let mut reference = vec![ses.octex().clone()];
    let mut at = 0;
    let mut swaps = 0;
    for k in 0..80 {
        match rng.next() % 5 {
            0 if at > 0 => {
                ses.undo().unwrap();
                at -= 1;
            }
            1 if at + 1 < reference.len() => {
                ses.redo().unwrap();
                at += 1;
            }
            2 => {
                // Idle time: the compaction, if current, becomes the state of this step.
                let before = ses.octex().clone();
                if ses.wait_compaction() {
                    swaps += 1;
                    assert_same_cells(&before, ses.octex());
                    reference[at] = ses.octex().clone();
                } else {
                    assert!(*ses.octex() == before);
                }
            }
            _ => at = stroke_against(&mut ses, &mut rng, k, &mut reference, at),
        }
        assert!(*ses.octex() == reference[at], "step {k}");
    }
    assert!(swaps >= 5, "{swaps} compactions put in place");
    assert_eq!(ses.compactions(), swaps);
    // Every state back, slot for slot, and forward again.
    while at > 0 {
        ses.undo().unwrap();
        at -= 1;
        assert!(*ses.octex() == reference[at], "undo to {at}");
    }
    while ses.redo().is_some() {
        at += 1;
        assert!(*ses.octex() == reference[at], "redo to {at}");
    }
    assert_eq!(at, reference.len() - 1);
}
