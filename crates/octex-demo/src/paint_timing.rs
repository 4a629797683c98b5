//! Paint timings: a small dab, a dab 64 pixels across and a hard stroke over a whole
//! 1920x1080 view, through the engine and through a `Session` (with undo); and the node
//! growth of a scripted session of random strokes.

use std::time::Instant;

use glam::Vec3;
use octex::paint::{
    apply_stroke_with, Brush, BrushColor, Camera, ProjectedSurface, Scratch, Session, Settings, Stroke,
};
use octex::{mesh, ChannelDesc, Octex, Surface};

use crate::report::{Figure, Section, Table};
use crate::{plot, Ctx, DemoError, Rng};

fn brush(radius: f32, color: [f32; 3], hardness: f32) -> Brush {
    Brush { color: BrushColor::Rgb(color), radius, hardness, ..Brush::default() }
}

/// The fastest of `rounds` applications of `stroke` to fresh clones of `start` (clones not
/// timed), through the engine with cached projection, and through a session.
fn time_stroke(
    rounds: usize,
    start: &Octex,
    surface: &Surface,
    cam: &Camera,
    proj: &ProjectedSurface,
    stroke: &Stroke,
) -> Result<(f64, f64), DemoError> {
    let settings = Settings::default();
    let mut scratch = Scratch::default();
    let (mut engine, mut session) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..rounds.max(1) {
        let mut t = start.clone();
        let t0 = Instant::now();
        apply_stroke_with(&mut t, surface, proj, stroke, &settings, &mut scratch)?;
        engine = engine.min(t0.elapsed().as_secs_f64());
        drop(t);
        let mut s = Session::new(start.clone(), surface.clone());
        s.prepare_view(cam)?;
        let t0 = Instant::now();
        s.apply_stroke(cam, stroke, &settings)?;
        session = session.min(t0.elapsed().as_secs_f64());
    }
    Ok((engine, session))
}

pub(crate) fn run(ctx: &Ctx<'_>) -> Result<Section, DemoError> {
    let bunny = ctx.shared_model("bunny.off");
    let (m, model) = match &bunny {
        Some(p) => (mesh::load(p)?, "the scanned bunny (../shared/models/bunny.off)"),
        None => (mesh::builtin("sphere")?, "the built-in sphere (the shared bunny was not found)"),
    };
    let surface = Surface::new(&m);
    let b = m.bounds();
    let cam = Camera::framing(b.center(), b.extent().length() * 0.5, Vec3::Z, 1920, 1080);
    let proj = ProjectedSurface::new(&surface, &cam);
    let mut start = Octex::new(&surface, vec![ChannelDesc::color("diffuse", [1.0, 1.0, 1.0])])?;
    let settings = Settings::default();
    for i in 0..8 {
        let y = 400.0 + 40.0 * i as f32;
        let st = Stroke::new(brush(20.0, [1.0, 0.0, 0.0], 0.8), &[[700.0, y], [1200.0, y + 30.0]]);
        octex::paint::apply_stroke(&mut start, &surface, &proj, &st, &settings)?;
    }
    let rounds = ctx.rounds(10);
    let small = time_stroke(
        rounds,
        &start,
        &surface,
        &cam,
        &proj,
        &Stroke::new(brush(4.5, [0.0, 0.0, 1.0], 0.8), &[[960.0, 540.0]]),
    )?;
    let wide = time_stroke(
        rounds,
        &start,
        &surface,
        &cam,
        &proj,
        &Stroke::new(brush(32.0, [0.0, 0.0, 1.0], 0.8), &[[960.0, 540.0]]),
    )?;
    // The full view: a sphere filling a 1920x1080 image, one hard dab over all of it.
    let sphere = mesh::builtin("sphere")?;
    let ss = Surface::new(&sphere);
    let scam = Camera::new(Vec3::new(0.0, 0.0, 1.6), Vec3::ZERO, Vec3::Y, 1920, 1080);
    let sproj = ProjectedSurface::new(&ss, &scam);
    let white = Octex::new(&ss, vec![ChannelDesc::color("diffuse", [1.0, 1.0, 1.0])])?;
    let full = time_stroke(
        ctx.rounds(5),
        &white,
        &ss,
        &scam,
        &sproj,
        &Stroke::new(brush(2400.0, [1.0, 0.0, 0.0], 1.0), &[[960.0, 540.0]]),
    )?;

    // A scripted session: random strokes from a few views; nodes and time after each.
    let strokes = if ctx.quick { 60 } else { 400 };
    let mut session = Session::with_undo_budget(start.clone(), surface.clone(), 256 << 20);
    let mut rng = Rng::new(0x9e37_79b9_7f4a_7c15);
    let views: Vec<Camera> = [Vec3::Z, Vec3::X, -Vec3::Z, -Vec3::X, Vec3::Y]
        .iter()
        .map(|&d| Camera::framing(b.center(), b.extent().length() * 0.5, d, 1280, 720))
        .collect();
    let (mut growth, mut times) = (vec![(0.0, session.octex().node_count() as f64)], Vec::new());
    for k in 0..strokes {
        let cam = &views[(k / 20) % views.len()];
        let (x, y) = (rng.range(300.0, 980.0), rng.range(150.0, 570.0));
        let pts: Vec<[f32; 2]> =
            (0..4).map(|i| [x + i as f32 * rng.range(-40.0, 40.0), y + i as f32 * rng.range(-30.0, 30.0)]).collect();
        let st =
            Stroke::new(brush(rng.range(3.0, 30.0), [rng.unit(), rng.unit(), rng.unit()], rng.range(0.3, 1.0)), &pts);
        let t0 = Instant::now();
        session.apply_stroke(cam, &st, &settings)?;
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        growth.push(((k + 1) as f64, session.octex().node_count() as f64));
    }
    plot::lines(
        &ctx.out.join("paint-growth.svg"),
        "Nodes over a scripted session",
        "strokes",
        "nodes",
        &[("nodes", growth.clone())],
    )?;
    let ms: Vec<(f64, f64)> = times.iter().enumerate().map(|(i, &t)| ((i + 1) as f64, t)).collect();
    plot::lines(&ctx.out.join("paint-stroke-ms.svg"), "Milliseconds per stroke", "strokes", "ms", &[("ms", ms)])?;

    let mut s = Section::new("paint", "Paint: dabs, a full view, a session");
    s.text.push(format!(
        "Dabs on {model} (already painted with eight strokes) through a 1920x1080 view, and one hard dab over a \
         1920x1080 view filled by the sphere; fastest of {rounds} runs on fresh copies of the tree. 'Engine' is \
         the paint walk with the view's projection cached (the studio keeps it while the camera stays); \
         'session' is `Session::apply_stroke`, the path of `octex paint` and of the studio, with undo. Then a \
         session of {strokes} random strokes from five views on the same model."
    ));
    let mut t = Table::new("Milliseconds per stroke", &["", "engine", "session"]);
    t.row("dab of 64 pixels' area (radius 4.5)", &[small.0 * 1e3, small.1 * 1e3])
        .row("dab 64 pixels across (radius 32)", &[wide.0 * 1e3, wide.1 * 1e3])
        .row("hard dab over a whole 1920x1080 view", &[full.0 * 1e3, full.1 * 1e3]);
    s.tables.push(t);
    let mean = times.iter().sum::<f64>() / times.len().max(1) as f64;
    let worst = times.iter().copied().fold(0.0, f64::max);
    let mut t = Table::new("The scripted session", &["", "value"]);
    t.row("strokes", &[strokes as f64])
        .row("nodes at the start", &[growth[0].1])
        .row("nodes at the end", &[growth.last().map_or(0.0, |g| g.1)])
        .row("mean milliseconds per stroke", &[mean])
        .row("slowest stroke, milliseconds", &[worst]);
    s.tables.push(t);
    s.figures.push(Figure { file: "paint-growth.svg".into(), caption: "Nodes after each stroke".into() });
    s.figures.push(Figure { file: "paint-stroke-ms.svg".into(), caption: "Time of each stroke".into() });
    Ok(s)
}
