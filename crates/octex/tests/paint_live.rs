//! Live strokes: a stroke painted in pieces as the pointer moves equals the whole stroke up to
//! rounding, is one undo step, and replays bit for bit from its recorded pieces; symmetry
//! paints the mirror image.

mod paint_common;

use glam::Vec3;
use octex::paint::{
    Axis, Brush, BrushColor, BrushMode, Camera, Mirror, MirrorPlane, Script, Session, Settings, Stroke, StrokePoint,
    View,
};
use paint_common::*;

fn session(model: &str) -> Session {
    let (_m, s, t) = white(model);
    Session::new(t, s)
}

fn front() -> Camera {
    Camera::new(Vec3::new(0.3, 0.2, 3.0), Vec3::ZERO, Vec3::Y, 320, 240)
}

/// A wavy polyline across the view with varying pressure.
fn wavy(n: usize, pressure: bool) -> Vec<StrokePoint> {
    (0..n)
        .map(|i| {
            let t = i as f32 / (n - 1).max(1) as f32;
            StrokePoint {
                x: 70.0 + 180.0 * t,
                y: 120.0 + 35.0 * (t * 9.0).sin(),
                pressure: if pressure { 0.3 + 0.7 * (t * 5.0).cos().abs() } else { 1.0 },
            }
        })
        .collect()
}

fn brushes() -> Vec<Brush> {
    vec![
        hard([1.0, 0.0, 0.0], 9.0),
        Brush {
            color: BrushColor::Rgb([0.0, 0.2, 1.0]),
            radius: 22.0,
            hardness: 0.0,
            opacity: 0.8,
            ..Brush::default()
        },
        Brush {
            color: BrushColor::Rgb([0.1, 0.9, 0.2]),
            radius: 14.0,
            hardness: 0.5,
            spacing: 0.1,
            ..Brush::default()
        },
    ]
}

/// Applies `points` as a live stroke in pieces of the given sizes (cycled); returns the
/// piece boundaries (point counts after each piece but the last).
fn live(
    ses: &mut Session,
    cam: &Camera,
    brush: &Brush,
    mirror: Option<Mirror>,
    points: &[StrokePoint],
    sizes: &[usize],
) -> Vec<u32> {
    ses.begin_stroke(cam, brush, mirror, &Settings::default()).unwrap();
    let mut at = 0;
    let mut cuts = Vec::new();
    let mut k = 0;
    while at + sizes[k % sizes.len()] < points.len() {
        let n = sizes[k % sizes.len()];
        ses.extend_stroke(&points[at..at + n]).unwrap();
        at += n;
        cuts.push(at as u32);
        k += 1;
    }
    ses.end_stroke(&points[at..]).unwrap();
    ses.octex().validate().unwrap();
    cuts
}

/// Surface points facing the camera (triangle centroids and points inside triangles), with
/// their normals: points the engine did not choose.
fn probes(model: &str, cam: &Camera) -> Vec<(Vec3, Vec3)> {
    let m = octex::mesh::builtin(model).unwrap();
    let mut out = Vec::new();
    for t in 0..m.triangles.len() {
        let [a, b, c] = m.triangle(t);
        let Some(n) = (b - a).cross(c - a).try_normalize() else { continue };
        for (u, v) in [(1.0 / 3.0, 1.0 / 3.0), (0.7, 0.1), (0.15, 0.6)] {
            let p = a + (b - a) * u + (c - a) * v;
            if n.dot(cam.eye - p) > 0.2 * (cam.eye - p).length() {
                out.push((p, n));
            }
        }
    }
    out
}

#[test]
fn one_piece_is_apply_stroke_bit_for_bit() {
    let cam = front();
    for brush in brushes() {
        for pressure in [false, true] {
            let pts = wavy(25, pressure);
            let mut a = session("sphere");
            let whole = Stroke { brush: brush.clone(), points: pts.clone(), mirror: None, pieces: Vec::new() };
            a.apply_stroke(&cam, &whole, &Settings::default()).unwrap();
            let mut b = session("sphere");
            live(&mut b, &cam, &brush, None, &pts, &[usize::MAX / 2]);
            assert!(a.octex().node_count() > 1);
            assert!(*a.octex() == *b.octex(), "one piece differs from apply_stroke ({brush:?}, pressure {pressure})");
        }
    }
}

#[test]
fn a_stroke_in_pieces_equals_the_whole_stroke_up_to_rounding() {
    let cam = front();
    let pts_probe = probes("sphere", &cam);
    let (mut checked, mut off, mut worst) = (0usize, 0usize, 0f32);
    for brush in brushes() {
        for sizes in [vec![1], vec![2, 5, 1, 3]] {
            let pts = wavy(60, true);
            let mut whole = session("sphere");
            let mut ses = session("sphere");
            // Over earlier paint: the law composites over whatever is there.
            for s in [&mut whole, &mut ses] {
                s.apply_stroke(
                    &cam,
                    &Stroke::new(hard([0.9, 0.8, 0.1], 40.0), &[[160.0, 110.0]]),
                    &Settings::default(),
                )
                .unwrap();
            }
            whole
                .apply_stroke(
                    &cam,
                    &Stroke { brush: brush.clone(), points: pts.clone(), mirror: None, pieces: vec![] },
                    &Settings::default(),
                )
                .unwrap();
            live(&mut ses, &cam, &brush, None, &pts, &sizes);
            for &(p, n) in &pts_probe {
                let a = whole.octex().get_value(p, Some(n), 0);
                let b = ses.octex().get_value(p, Some(n), 0);
                let d = (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0, f32::max);
                checked += 1;
                worst = worst.max(d);
                off += usize::from(d > 3.0 / 255.0);
            }
        }
    }
    eprintln!("live vs whole: {checked} points, {off} more than 3/255 off, worst {:.1}/255", worst * 255.0);
    // Issue #9's bound for the compositing law. (The few far-off points are fine leaves that
    // an earlier piece created between pixel centres and a later piece's walk does not reach:
    // the walk's sub-pixel case of issue #9, item 1, which the whole stroke meets when
    // painting over finer detail too.)
    assert!(checked > 3000);
    assert!(off * 200 <= checked, "{off} of {checked} points more than 3/255 off (worst {:.1}/255)", worst * 255.0);
}

#[test]
fn recorded_pieces_replay_bit_for_bit_and_the_stroke_is_one_undo_step() {
    let cam = front();
    for brush in brushes() {
        let pts = wavy(40, true);
        let mut ses = session("sphere");
        let start = ses.octex().clone();
        let mirror = Some(Mirror { axis: Axis::X, through: MirrorPlane::Center });
        let cuts = live(&mut ses, &cam, &brush, mirror, &pts, &[3, 1, 4]);
        assert!(cuts.len() > 5);
        // The script as the studio writes it, through JSON.
        let stroke = Stroke { brush: brush.clone(), points: pts.clone(), mirror, pieces: cuts };
        let script = Script { views: vec![View { camera: cam, strokes: vec![stroke] }], settings: Settings::default() };
        let json = serde_json::to_string(&script).unwrap();
        assert!(json.contains("\"mirror\":\"x\"") && json.contains("\"pieces\":["), "{json}");
        let parsed = Script::from_json(&json).unwrap();
        assert_eq!(parsed, script);
        let mut replay = session("sphere");
        parsed.run(&mut replay).unwrap();
        assert!(*replay.octex() == *ses.octex(), "replayed pieces differ");
        let dir = tempfile::tempdir().unwrap();
        let (fa, fb) = (dir.path().join("live.otx"), dir.path().join("replay.otx"));
        octex::io::save(ses.octex(), &fa).unwrap();
        octex::io::save(replay.octex(), &fb).unwrap();
        assert!(std::fs::read(fa).unwrap() == std::fs::read(fb).unwrap(), "files differ");
        // One undo step takes the whole stroke back, exactly.
        assert!(ses.undo().is_some());
        assert!(*ses.octex() == start);
        assert!(!ses.can_undo());
        assert!(ses.redo().is_some());
        assert!(*ses.octex() == *replay.octex());
    }
}

#[test]
fn a_stroke_that_touches_nothing_is_no_undo_step() {
    let cam = front();
    let mut ses = session("sphere");
    let g = ses.generation();
    // Far off the sphere, in the corner of the view.
    let pts = [StrokePoint::new(5.0, 5.0), StrokePoint::new(30.0, 8.0), StrokePoint::new(40.0, 12.0)];
    live(&mut ses, &cam, &hard([1.0, 0.0, 0.0], 4.0), None, &pts, &[1]);
    assert!(!ses.can_undo());
    assert_eq!(ses.generation(), g);
    ses.apply_stroke(&cam, &Stroke::new(hard([1.0, 0.0, 0.0], 4.0), &[[5.0, 5.0]]), &Settings::default()).unwrap();
    assert!(!ses.can_undo());
}

#[test]
fn cancelling_restores_the_tree_and_a_snapshot_never_holds_half_a_stroke() {
    let cam = front();
    let mut ses = session("sphere");
    ses.apply_stroke(&cam, &Stroke::new(hard([0.0, 0.0, 1.0], 30.0), &[[100.0, 100.0]]), &Settings::default()).unwrap();
    let before = ses.octex().clone();
    let brush = hard([1.0, 0.0, 0.0], 10.0);
    ses.begin_stroke(&cam, &brush, None, &Settings::default()).unwrap();
    let g = ses.generation();
    let r = ses.extend_stroke(&wavy(20, false)).unwrap();
    assert!(r.pixels_painted > 0 && !r.dirty.is_empty());
    assert!(ses.generation() > g, "each piece is a change viewers see");
    assert!(*ses.octex() != before);
    assert!(*ses.snapshot() == before, "a save during a stroke writes the tree before it");
    // Another stroke cannot start meanwhile.
    assert!(ses.apply_stroke(&cam, &Stroke::new(brush.clone(), &[[1.0, 1.0]]), &Settings::default()).is_err());
    assert!(ses.begin_stroke(&cam, &brush, None, &Settings::default()).is_err());
    let dirty = ses.cancel_stroke().unwrap();
    assert!(!dirty.is_empty());
    assert!(*ses.octex() == before);
    assert!(ses.cancel_stroke().is_none());
    assert!(ses.extend_stroke(&wavy(3, false)).is_err(), "no stroke is open");
    // Undo still takes back the stroke before.
    ses.undo();
    assert_eq!(ses.octex().node_count(), 1);
}

#[test]
fn a_bad_piece_cancels_the_stroke() {
    let cam = front();
    let mut ses = session("sphere");
    let start = ses.octex().clone();
    ses.begin_stroke(&cam, &hard([1.0, 0.0, 0.0], 10.0), None, &Settings::default()).unwrap();
    ses.extend_stroke(&wavy(10, false)).unwrap();
    let e = ses.extend_stroke(&[StrokePoint { x: f32::NAN, y: 0.0, pressure: 1.0 }]).unwrap_err();
    assert!(e.to_string().contains("points[10]"), "{e}");
    assert!(*ses.octex() == start);
    assert!(ses.live_stroke().is_none());
    // Bad brushes and channels are refused before anything starts.
    let bad = Brush { channel: "nope".into(), ..hard([1.0, 0.0, 0.0], 4.0) };
    assert!(ses.begin_stroke(&cam, &bad, None, &Settings::default()).unwrap_err().to_string().contains("nope"));
    let bad = Brush { color: BrushColor::Scalar(0.5), ..hard([1.0, 0.0, 0.0], 4.0) };
    assert!(ses.begin_stroke(&cam, &bad, None, &Settings::default()).is_err());
    assert!(ses.live_stroke().is_none());
}

#[test]
fn undo_during_a_live_stroke_takes_the_stroke_back() {
    let cam = front();
    let mut ses = session("sphere");
    let start = ses.octex().clone();
    ses.begin_stroke(&cam, &hard([1.0, 0.0, 0.0], 10.0), None, &Settings::default()).unwrap();
    ses.extend_stroke(&wavy(10, false)).unwrap();
    assert!(ses.undo().is_some());
    assert!(*ses.octex() == start);
    assert!(ses.live_stroke().is_none());
    assert!(ses.redo().is_some());
    assert!(*ses.octex() != start);
}

/// Screen distance from `q` to the polyline `pts`.
fn to_polyline(q: glam::Vec2, pts: &[StrokePoint]) -> f32 {
    pts.windows(2)
        .map(|w| {
            let (a, b) = (w[0].pos(), w[1].pos());
            let t = ((q - a).dot(b - a) / (b - a).length_squared()).clamp(0.0, 1.0);
            q.distance(a + (b - a) * t)
        })
        .fold(f32::INFINITY, f32::min)
}

#[test]
fn a_mirrored_stroke_paints_the_mirror_image() {
    // The sphere is symmetric across x = 0, y = 0 and z = 0 (its bounding box is centred).
    // Oracle: a surface point is painted when it, or its reflection, projects within the
    // brush radius of the polyline (away from the brush's edge by a pixel and a half).
    let cam = Camera::new(Vec3::new(0.4, -0.3, 3.0), Vec3::new(0.1, 0.05, 0.0), Vec3::Y, 320, 240);
    for (axis, through) in
        [(Axis::X, MirrorPlane::Center), (Axis::Y, MirrorPlane::Origin), (Axis::Z, MirrorPlane::Center)]
    {
        let mut ses = session("sphere");
        let mirror = Mirror { axis, through };
        let pts: Vec<StrokePoint> =
            (0..12).map(|i| StrokePoint::new(95.0 + 4.0 * i as f32, 85.0 + 2.0 * i as f32)).collect();
        let r = 12.0;
        let stroke =
            Stroke { brush: hard([1.0, 0.0, 0.0], r), points: pts.clone(), mirror: Some(mirror), pieces: vec![] };
        ses.apply_stroke(&cam, &stroke, &Settings::default()).unwrap();
        assert_eq!(ses.journal().undo_len(), 1, "one undo step");
        let near = |p: Vec3| -> f32 {
            let s = cam.project(p).unwrap();
            to_polyline(glam::Vec2::new(s.x, s.y), &pts)
        };
        let (mut inside, mut mirrored_inside, mut bad) = (0, 0, Vec::new());
        let m = octex::mesh::builtin("sphere").unwrap();
        for t in 0..m.triangles.len() {
            let [a, b, c] = m.triangle(t);
            let Some(n) = (b - a).cross(c - a).try_normalize() else { continue };
            for (u, w) in [(1.0 / 3.0, 1.0 / 3.0), (0.7, 0.1), (0.15, 0.6)] {
                let p = a + (b - a) * u + (c - a) * w;
                let q = mirror.reflect_point(p, 0.0);
                let qn = mirror.reflect_vector(n);
                // Seen (facing the eye clearly), hidden (facing away: the sphere is convex), or
                // too grazing to say.
                let facing = |x: Vec3, nx: Vec3| nx.dot(cam.eye - x) / (cam.eye - x).length();
                let (fp, fq) = (facing(p, n), facing(q, qn));
                if (fp > 0.0 && fp < 0.2) || (fq > 0.0 && fq < 0.2) {
                    continue;
                }
                let dp = if fp >= 0.2 { near(p) } else { f32::INFINITY };
                let dq = if fq >= 0.2 { near(q) } else { f32::INFINITY };
                let want = if dp < r - 1.5 || dq < r - 1.5 {
                    inside += 1;
                    mirrored_inside += usize::from(dq < r - 1.5);
                    RED
                } else if dp > r + 1.5 && dq > r + 1.5 {
                    WHITE
                } else {
                    continue;
                };
                let v = ses.octex().get_value(p, Some(n), 0);
                if !close(v, want, 0.02) {
                    bad.push((p, v));
                }
            }
        }
        assert!(
            inside > 60 && mirrored_inside > 30,
            "{axis:?}: {inside} points inside, {mirrored_inside} by the mirror"
        );
        assert!(bad.is_empty(), "{axis:?}: {} points off: {:?}", bad.len(), &bad[..bad.len().min(4)]);
        // Replays from its script.
        let script = Script { views: vec![View { camera: cam, strokes: vec![stroke] }], settings: Settings::default() };
        let mut replay = session("sphere");
        Script::from_json(&serde_json::to_string(&script).unwrap()).unwrap().run(&mut replay).unwrap();
        assert!(*replay.octex() == *ses.octex());
    }
}

#[test]
fn erasing_live_equals_erasing_whole_up_to_rounding() {
    let cam = front();
    let mut whole = session("sphere");
    let mut ses = session("sphere");
    for s in [&mut whole, &mut ses] {
        s.apply_stroke(&cam, &Stroke::new(hard([0.0, 0.0, 1.0], 60.0), &[[160.0, 120.0]]), &Settings::default())
            .unwrap();
    }
    let eraser = Brush { mode: BrushMode::Erase, radius: 15.0, hardness: 0.3, ..Brush::default() };
    let pts = wavy(30, false);
    whole
        .apply_stroke(
            &cam,
            &Stroke { brush: eraser.clone(), points: pts.clone(), mirror: None, pieces: vec![] },
            &Settings::default(),
        )
        .unwrap();
    live(&mut ses, &cam, &eraser, None, &pts, &[1, 2]);
    let (mut n, mut off) = (0, 0);
    for (p, nrm) in probes("sphere", &cam) {
        let (a, b) = (whole.octex().get_value(p, Some(nrm), 0), ses.octex().get_value(p, Some(nrm), 0));
        n += 1;
        off += usize::from((0..3).any(|k| (a[k] - b[k]).abs() > 3.0 / 255.0));
    }
    assert!(n > 1000 && off * 200 <= n, "{off} of {n} points more than 3/255 off");
}
