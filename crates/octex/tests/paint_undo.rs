//! Undo and redo restore the tree exactly, after any sequence of strokes.

mod paint_common;

use glam::Vec3;
use octex::paint::{BrushMode, Camera, Session, Settings, Stroke};
use paint_common::*;

fn session() -> Session {
    let (_m, s, t) = white("sphere");
    Session::new(t, s)
}

#[test]
fn undo_after_any_sequence_restores_exactly_and_redo_replays() {
    let mut ses = session();
    let front = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 320, 240);
    let side = Camera::new(Vec3::new(3.0, 0.5, 0.0), Vec3::ZERO, Vec3::Y, 320, 240);
    let mut states = vec![ses.octex().clone()];
    let strokes: Vec<(Camera, Stroke, Settings)> = vec![
        (front, Stroke::new(hard([1.0, 0.0, 0.0], 10.0), &[[100.0, 100.0], [200.0, 150.0]]), Settings::default()),
        (side, Stroke::new(hard([0.0, 0.0, 1.0], 25.0), &[[160.0, 120.0]]), Settings::default()),
        (
            front,
            Stroke::new(octex::paint::Brush { mode: BrushMode::Erase, ..hard([0.0; 3], 8.0) }, &[[150.0, 125.0]]),
            Settings::default(),
        ),
        (
            front,
            Stroke::new(hard([0.0, 1.0, 0.0], 6.0), &[[180.0, 90.0]]),
            Settings { frozen: Some(true), ..Settings::default() },
        ),
        (
            side,
            Stroke::new(hard([1.0, 1.0, 0.0], 5.0), &[[140.0, 100.0], [170.0, 140.0]]),
            Settings { max_nodes: Some(400), ..Settings::default() },
        ),
    ];
    for (cam, st, set) in &strokes {
        ses.apply_stroke(cam, st, set).unwrap();
        states.push(ses.octex().clone());
    }
    assert!(ses.octex().node_count() > 1);
    // Undo everything, checking each intermediate state.
    for i in (0..strokes.len()).rev() {
        assert!(ses.undo().is_some());
        assert!(*ses.octex() == states[i], "undo to state {i}");
    }
    assert!(ses.undo().is_none());
    // Redo two, undo one, redo all.
    ses.redo();
    ses.redo();
    assert!(*ses.octex() == states[2]);
    ses.undo();
    assert!(*ses.octex() == states[1]);
    while ses.redo().is_some() {}
    assert!(*ses.octex() == states[strokes.len()]);
    // A new stroke after an undo clears the redo side.
    ses.undo();
    ses.apply_stroke(&front, &Stroke::new(hard([0.5, 0.5, 0.5], 4.0), &[[160.0, 120.0]]), &Settings::default())
        .unwrap();
    assert!(!ses.can_redo());
    ses.undo();
    assert!(*ses.octex() == states[strokes.len() - 1]);
}

#[test]
fn prepared_snapshots_give_the_same_undo() {
    let mut ses = session();
    let cam = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 320, 240);
    let start = ses.octex().clone();
    ses.prepare();
    ses.apply_stroke(&cam, &Stroke::new(hard([1.0, 0.0, 0.0], 10.0), &[[160.0, 120.0]]), &Settings::default()).unwrap();
    let after = ses.octex().clone();
    ses.prepare();
    ses.apply_stroke(&cam, &Stroke::new(hard([0.0, 1.0, 0.0], 10.0), &[[150.0, 110.0]]), &Settings::default()).unwrap();
    ses.undo();
    assert!(*ses.octex() == after);
    ses.undo();
    assert!(*ses.octex() == start);
}

#[test]
fn a_stroke_that_misses_the_model_records_nothing() {
    let mut ses = session();
    let cam = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 320, 240);
    let r =
        ses.apply_stroke(&cam, &Stroke::new(hard([1.0, 0.0, 0.0], 5.0), &[[5.0, 5.0]]), &Settings::default()).unwrap();
    assert_eq!(r.pixels_painted, 0);
    assert!(!ses.can_undo());
}

#[test]
fn a_rejected_stroke_leaves_the_tree_unchanged() {
    let mut ses = session();
    let cam = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 320, 240);
    let start = ses.octex().clone();
    let mut b = hard([1.0, 0.0, 0.0], 5.0);
    b.channel = "nope".into();
    let e = ses.apply_stroke(&cam, &Stroke::new(b, &[[160.0, 120.0]]), &Settings::default()).unwrap_err();
    assert!(e.to_string().contains("nope"));
    assert!(*ses.octex() == start);
    assert!(!ses.can_undo());
}

#[test]
fn changes_since_reports_the_painted_region() {
    let mut ses = session();
    let cam = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 320, 240);
    let g = ses.generation();
    assert!(ses.changes_since(g).unwrap().is_empty());
    ses.apply_stroke(&cam, &Stroke::new(hard([1.0, 0.0, 0.0], 6.0), &[[160.0, 120.0]]), &Settings::default()).unwrap();
    let d = ses.changes_since(g).unwrap();
    assert!(d.contains(Vec3::new(0.0, 0.0, 1.0)), "{d:?}");
    assert!(!d.contains(Vec3::new(0.0, 0.0, -1.0)));
    let g2 = ses.generation();
    ses.undo();
    assert!(ses.changes_since(g2).unwrap().contains(Vec3::new(0.0, 0.0, 1.0)));
}

#[test]
fn a_snapshot_held_by_a_save_stays_as_it_was_while_painting_goes_on() {
    let mut ses = session();
    let cam = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 320, 240);
    ses.apply_stroke(&cam, &Stroke::new(hard([1.0, 0.0, 0.0], 10.0), &[[100.0, 100.0]]), &Settings::default()).unwrap();
    let before = ses.octex().clone();
    let snap = ses.snapshot();
    assert!(*snap == before);
    // The next stroke's undo step is the same copy: while the snapshot is held it is copied.
    ses.apply_stroke(&cam, &Stroke::new(hard([0.0, 0.0, 1.0], 20.0), &[[160.0, 120.0]]), &Settings::default()).unwrap();
    assert!(*snap == before && *ses.octex() != before);
    ses.undo();
    assert!(*ses.octex() == before);
    drop(snap);
    // Without a holder the copy moves into the journal as before.
    let snap2 = ses.snapshot();
    assert!(*snap2 == before);
}

#[test]
fn a_prepared_view_is_the_projection_the_next_stroke_uses() {
    let mut ses = session();
    let a = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 320, 240);
    let b = Camera::new(Vec3::new(3.0, 0.0, 0.0), Vec3::ZERO, Vec3::Y, 320, 240);
    assert!(ses.projected_camera().is_none());
    ses.prepare_view(&a).unwrap();
    assert_eq!(ses.projected_camera(), Some(&a));
    let before = ses.octex().clone();
    ses.prepare_view(&b).unwrap();
    assert_eq!(ses.projected_camera(), Some(&b));
    // Preparing changes nothing painted and nothing undoable.
    assert!(*ses.octex() == before && !ses.can_undo());
    ses.apply_stroke(&b, &Stroke::new(hard([1.0, 0.0, 0.0], 10.0), &[[160.0, 120.0]]), &Settings::default()).unwrap();
    assert_eq!(ses.projected_camera(), Some(&b));
    assert!(ses.prepare_view(&Camera { fov_y: 0.0, ..a }).is_err());
}
