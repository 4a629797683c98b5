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

/// One step of a random editing session.
#[derive(Debug, Clone)]
enum Op {
    /// A stroke: view, colour, radius, two points, erase.
    Paint(usize, [f32; 3], f32, [f32; 2], [f32; 2], bool),
    Undo,
    Redo,
}

fn op() -> impl proptest::strategy::Strategy<Value = Op> {
    use proptest::prelude::*;
    prop_oneof![
        4 => (0..3usize, [0.0f32..1.0, 0.0f32..1.0, 0.0f32..1.0], 2.0f32..30.0, [100.0f32..220.0, 80.0f32..160.0],
            [100.0f32..220.0, 80.0f32..160.0], proptest::bool::weighted(0.15))
            .prop_map(|(v, c, r, a, b, e)| Op::Paint(v, c, r, a, b, e)),
        2 => Just(Op::Undo),
        1 => Just(Op::Redo),
    ]
}

fn views() -> [Camera; 3] {
    [
        Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 320, 240),
        Camera::new(Vec3::new(2.5, 0.8, 1.0), Vec3::ZERO, Vec3::Y, 320, 240),
        // Close up: deep cells.
        Camera::new(Vec3::new(0.3, 0.2, 1.4), Vec3::new(0.0, 0.0, 0.9), Vec3::Y, 320, 240),
    ]
}

fn stroke_of(op: &Op) -> (usize, Stroke) {
    let Op::Paint(v, c, r, a, b, erase) = op else { unreachable!() };
    let mut brush = hard(*c, *r);
    if *erase {
        brush.mode = BrushMode::Erase;
    }
    (*v, Stroke::new(brush, &[*a, *b]))
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 60, ..proptest::prelude::ProptestConfig::default() })]

    /// Undo and redo by journal against an independent reference: after every step, the
    /// session's tree equals a fresh tree painted, through the engine and without a session,
    /// with exactly the strokes that are not undone, in order.
    #[test]
    fn random_strokes_undos_and_redos_match_a_replay_of_the_surviving_strokes(
        ops in proptest::collection::vec(op(), 1..14)
    ) {
        let (_m, s, white) = white("sphere");
        let cams = views();
        let mut ses = Session::new(white.clone(), s.clone());
        let mut done: Vec<Op> = Vec::new();
        let mut undone: Vec<Op> = Vec::new();
        for o in &ops {
            match o {
                Op::Paint(..) => {
                    let (v, st) = stroke_of(o);
                    let before = ses.journal().undo_len();
                    ses.apply_stroke(&cams[v], &st, &Settings::default()).unwrap();
                    if ses.journal().undo_len() > before {
                        done.push(o.clone());
                        undone.clear();
                    }
                }
                Op::Undo => {
                    let r = ses.undo();
                    proptest::prop_assert_eq!(r.is_some(), !done.is_empty());
                    if let Some(x) = done.pop() {
                        undone.push(x);
                    }
                }
                Op::Redo => {
                    let r = ses.redo();
                    proptest::prop_assert_eq!(r.is_some(), !undone.is_empty());
                    if let Some(x) = undone.pop() {
                        done.push(x);
                    }
                }
            }
            let mut reference = white.clone();
            for d in &done {
                let (v, st) = stroke_of(d);
                let proj = octex::paint::ProjectedSurface::new(&s, &cams[v]);
                octex::paint::apply_stroke(&mut reference, &s, &proj, &st, &Settings::default()).unwrap();
            }
            proptest::prop_assert!(*ses.octex() == reference, "after {:?} ({} strokes kept)", o, done.len());
            ses.octex().validate().map_err(|e| proptest::test_runner::TestCaseError::fail(e.join("; ")))?;
        }
    }
}

#[test]
fn the_journal_holds_what_a_stroke_wrote_not_the_tree() {
    // A tree of tens of thousands of nodes, then a small dab: its undo step holds the pages
    // the dab wrote, a small part of the tree.
    let (_m, s, t) = white("sphere");
    let mut ses = Session::new(t, s);
    let cam = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 960, 720);
    for i in 0..14 {
        let y = 150.0 + 30.0 * i as f32;
        ses.apply_stroke(
            &cam,
            &Stroke::new(
                octex::paint::Brush { hardness: 0.2, ..hard([i as f32 / 14.0, 0.3, 0.9], 24.0) },
                &[[250.0, y], [710.0, y + 5.0]],
            ),
            &Settings::default(),
        )
        .unwrap();
    }
    let tree = octex::paint::undo::tree_bytes(ses.octex());
    let nodes = ses.octex().node_count();
    assert!(nodes > 20_000, "{nodes} nodes");
    let before = ses.journal().bytes();
    ses.apply_stroke(&cam, &Stroke::new(hard([0.0, 1.0, 0.0], 4.5), &[[480.0, 360.0]]), &Settings::default()).unwrap();
    let step = ses.journal().bytes() - before;
    assert!(step > 0);
    assert!(step * 5 < tree, "a dab's undo step took {step} bytes of a {tree}-byte tree of {nodes} nodes");
    // And the step is exact.
    let after = ses.octex().clone();
    ses.undo();
    ses.redo();
    assert!(*ses.octex() == after);
}

#[test]
fn a_zero_budget_keeps_the_last_step_only() {
    let (_m, s, t) = white("sphere");
    let mut ses = Session::with_undo_budget(t, s, 0);
    let cam = views()[0];
    let mut states = vec![ses.octex().clone()];
    for i in 0..3 {
        ses.apply_stroke(
            &cam,
            &Stroke::new(hard([0.2 * i as f32, 0.5, 0.5], 10.0), &[[160.0, 120.0]]),
            &Settings::default(),
        )
        .unwrap();
        states.push(ses.octex().clone());
    }
    assert_eq!(ses.journal().undo_len(), 1);
    assert!(ses.undo().is_some());
    assert!(*ses.octex() == states[2]);
    assert!(ses.undo().is_none());
}
