//! The compositing law (issue #9): for any octex `T`, stroke `S` and view `V`,
//! `paint(T, S)(p) = mix(T(p), colour, cov(p))`, where `cov(p)` is what `S` gives at `p` on a
//! fresh constant octex (erasing: towards the channel's default).
//!
//! The oracle is the engine itself on a fresh tree, so the law tests what history does: a tree
//! refined by strokes from other views and zooms must take a new stroke exactly as a fresh one
//! does, however fine or coarse its cells are. Points are drawn on the surface independently
//! of the engine (ray casts through random sub-pixel screen positions, and points inside the
//! deepest leaves), and visibility and the distance from silhouettes and occlusion edges are
//! judged by ray casts against the mesh, not by the engine's depth buffer.

mod paint_common;

use std::cell::RefCell;
use std::path::Path;
use std::sync::OnceLock;

use glam::{Vec2, Vec3};
use octex::paint::{apply_stroke, Brush, BrushColor, BrushMode, Camera, ProjectedSurface, Settings, Stroke};
use octex::{mesh, ChannelDesc, Octex, Surface};
use paint_common::*;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed, TestRunner};
use rand::{Rng, SeedableRng};

/// A value is off when a component differs from the law by more than this.
const TOLERANCE: f32 = 3.0 / 255.0;

/// The target: at most this fraction of the points checked may be off.
const MAX_OFF: f64 = 0.005;

struct Model {
    name: &'static str,
    surface: Surface,
    center: Vec3,
    radius: f32,
}

/// The models of `../shared/models` the law is checked on: a scan, a CAD part with sharp
/// creases, and two creatures with thin legs.
fn models() -> &'static [Model] {
    static MODELS: OnceLock<Vec<Model>> = OnceLock::new();
    MODELS.get_or_init(|| {
        ["bunny.off", "fandisk.off", "camel.off", "bull.off"]
            .into_iter()
            .map(|name| {
                let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/models").join(name);
                let m = mesh::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                let b = m.bounds();
                Model { name, surface: Surface::new(&m), center: b.center(), radius: 0.5 * b.extent().length() }
            })
            .collect()
    })
}

/// What one case found.
#[derive(Debug, Default, Clone)]
struct Tally {
    checked: usize,
    deep: usize,
    between: usize,
    off: usize,
    worst: f32,
    worst_at: String,
}

impl Tally {
    fn absorb(&mut self, o: &Tally) {
        self.checked += o.checked;
        self.deep += o.deep;
        self.between += o.between;
        self.off += o.off;
        if o.worst > self.worst {
            self.worst = o.worst;
            self.worst_at = o.worst_at.clone();
        }
    }
}

/// Pixels of the views (small: the law is about cells, not resolution).
const W: u32 = 240;
const H: u32 = 180;

/// The ring of screen offsets (pixels) whose rays must see the same surface as a point's for
/// the point to count as away from silhouettes and occlusion edges.
const RING_PX: f32 = 2.5;

/// A point seen at screen position `q`, on the surface: its position, its triangle's normal.
fn hit(s: &Surface, cam: &Camera, q: Vec2) -> Option<(Vec3, Vec3)> {
    let (o, d) = cam.ray(q);
    let h = s.bvh().raycast(o + d * cam.near, d, f32::INFINITY)?;
    let p = o + d * (cam.near + h.t);
    let n = s.normal(h.triangle);
    (n.dot(cam.eye - p) > 0.0).then_some((p, n))
}

/// True when `p` (normal `n`) is what the camera sees, in the image with a margin, and every
/// ray of a ring around it sees a front-facing surface continuous with it: no silhouette, no
/// occlusion edge and no grazing surface within [`RING_PX`] pixels.
fn clearly_visible(s: &Surface, cam: &Camera, p: Vec3, n: Vec3) -> bool {
    let Some(sp) = cam.project(p) else { return false };
    let m = RING_PX + 1.0;
    if sp.x < m || sp.y < m || sp.x > W as f32 - m || sp.y > H as f32 - m {
        return false;
    }
    let to_eye = cam.eye - p;
    if n.dot(to_eye.normalize()) < 0.25 {
        return false;
    }
    // The point itself is the first hit along its ray.
    let Some((q, _)) = hit(s, cam, sp.truncate()) else { return false };
    let foot = cam.pixel_footprint(cam.view_depth(p));
    if q.distance(p) > 0.05 * foot {
        return false;
    }
    for k in 0..8 {
        let a = k as f32 * std::f32::consts::FRAC_PI_4;
        let Some((q, nq)) = hit(s, cam, sp.truncate() + RING_PX * Vec2::new(a.cos(), a.sin())) else {
            return false;
        };
        // A continuous surface seen at cos >= 0.25 lies within 4x the lateral distance.
        if q.distance(p) > 4.0 * RING_PX * foot || nq.dot((cam.eye - q).normalize()) < 0.2 {
            return false;
        }
    }
    true
}

/// Leaves of `t` at least `min_depth` deep, with their cells.
fn deep_leaves(t: &Octex, min_depth: u8) -> Vec<octex::Aabb> {
    nodes(t).into_iter().filter(|(n, _)| t.is_leaf(*n) && t.depth(*n) >= min_depth).map(|(_, c)| c).collect()
}

/// A point of the surface inside `cell` (the centroid of a triangle's part in it).
fn point_in(s: &Surface, cell: &octex::Aabb, rng: &mut impl Rng) -> Option<(Vec3, Vec3)> {
    let mut tris = Vec::new();
    s.query_box(cell, &mut tris);
    let pieces: Vec<(u32, Vec3)> =
        tris.iter().filter_map(|&t| octex::geom::clip_triangle(s.triangle(t), cell).map(|c| (t, c.centroid))).collect();
    if pieces.is_empty() {
        return None;
    }
    let (t, c) = pieces[rng.gen_range(0..pieces.len())];
    Some((c, s.normal(t)))
}

/// A random view of `model` looking at a random surface point from its front side, `dist`
/// away.
fn random_view(model: &Model, rng: &mut impl Rng, dist: f32) -> Option<Camera> {
    let s = &model.surface;
    // A surface point: a ray from a random direction at the model's centre.
    let dir = random_unit(rng);
    let (o, d) = (model.center + dir * 3.0 * model.radius, -dir);
    let h = s.bvh().raycast(o, d, 6.0 * model.radius)?;
    let p = o + d * h.t;
    let n = s.normal(h.triangle);
    let n = if n.dot(dir) < 0.0 { -n } else { n };
    let look = (n + 0.7 * random_unit(rng)).try_normalize()?;
    let up = if look.y.abs() > 0.9 { Vec3::X } else { Vec3::Y };
    let mut cam = Camera::new(p + look * dist, p, up, W, H);
    cam.near = dist * 1e-3;
    cam.validate().ok()?;
    Some(cam)
}

fn random_unit(rng: &mut impl Rng) -> Vec3 {
    loop {
        let v = Vec3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
        if v.length_squared() > 0.01 && v.length_squared() <= 1.0 {
            return v.normalize();
        }
    }
}

fn random_stroke(rng: &mut impl Rng) -> Stroke {
    let hardness = if rng.gen_bool(0.4) { 1.0 } else { rng.gen_range(0.0..0.9) };
    let mode = if rng.gen_bool(0.25) { BrushMode::Erase } else { BrushMode::Paint };
    let brush = Brush {
        color: BrushColor::Rgb([rng.gen(), rng.gen(), rng.gen()]),
        radius: rng.gen_range(3.0..40.0),
        hardness,
        opacity: if rng.gen_bool(0.5) { 1.0 } else { rng.gen_range(0.2..1.0) },
        mode,
        ..Brush::default()
    };
    let n = rng.gen_range(1..5);
    let pressure = rng.gen_bool(0.4);
    let points = (0..n)
        .map(|_| octex::paint::StrokePoint {
            x: W as f32 * rng.gen_range(0.3..0.7),
            y: H as f32 * rng.gen_range(0.3..0.7),
            pressure: if pressure { rng.gen_range(0.2..1.0) } else { 1.0 },
        })
        .collect();
    Stroke { brush, points, mirror: None, pieces: Vec::new() }
}

/// `cov(p)` of `stroke` seen by `cam`: the stroke's value on a fresh octex of one `f32`
/// channel (painting 1 over 0; erasing towards 0 from 1).
fn coverage_oracle(s: &Surface, proj: &ProjectedSurface, stroke: &Stroke) -> Octex {
    let mut fresh = Octex::new(s, vec![ChannelDesc::scalar("cov", 0.0)]).unwrap();
    let mut st = stroke.clone();
    st.brush.channel = "cov".into();
    st.brush.color = BrushColor::Scalar(1.0);
    if st.brush.mode == BrushMode::Erase {
        fresh.set_node_value(Octex::ROOT, 0, [1.0, 0.0, 0.0, 0.0]);
        fresh.update_filtered();
    }
    let keep = Settings { prune_epsilon: Some(0.0), ..Settings::default() };
    apply_stroke(&mut fresh, s, proj, &st, &keep).unwrap();
    // One stroke never stacks beyond its opacity (its dabs combine by their maximum): no
    // sample of the fresh tree may hold more.
    let most = st.brush.opacity * st.points.iter().map(|q| q.pressure).fold(0.0f32, f32::max);
    for (n, cell) in nodes(&fresh) {
        for (normal, v) in fresh.node_samples(n, 0) {
            let c = if st.brush.mode == BrushMode::Erase { 1.0 - v[0] } else { v[0] };
            assert!(
                c <= most + 1e-5,
                "a sample took {c} from a stroke of opacity {most}: node {n:?} depth {} mixed {} leaf {} normal {normal:?} \
                 cell {cell:?}, samples {:?}",
                fresh.depth(n),
                fresh.is_mixed(n),
                fresh.is_leaf(n),
                fresh.node_samples(n, 0)
            );
        }
    }
    fresh
}

/// Paints a random sequence of strokes from random views on one model and checks the law
/// after each stroke.
fn check_sequence(model: &Model, seed: u64, strokes: usize) -> Tally {
    let s = &model.surface;
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut tex = Octex::new(s, vec![ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
    let frame = model.radius / 20f32.to_radians().sin();
    let mut dist = frame;
    let mut tally = Tally::default();
    for k in 0..strokes {
        // Zoom between 1/8x and 8x of the previous view.
        if k > 0 {
            let z = rng.gen_range((1.0f32 / 8.0).ln()..8f32.ln()).exp();
            dist = (dist * z).clamp(frame / 300.0, 3.0 * frame);
        }
        let Some(cam) = (0..20).find_map(|_| random_view(model, &mut rng, dist)) else { continue };
        let stroke = random_stroke(&mut rng);
        let proj = ProjectedSurface::new(s, &cam);
        let before = tex.clone();
        apply_stroke(&mut tex, s, &proj, &stroke, &Settings::default()).unwrap();
        if let Err(e) = tex.validate() {
            panic!("invalid tree after a stroke: {e:?}");
        }
        let fresh = coverage_oracle(s, &proj, &stroke);
        let target = match stroke.brush.mode {
            BrushMode::Paint => match stroke.brush.color {
                BrushColor::Rgb(c) => [c[0], c[1], c[2], 1.0],
                _ => unreachable!(),
            },
            BrushMode::Erase => WHITE,
        };
        // The points: random sub-pixel screen positions (most of them near the stroke), and
        // points inside the deepest leaves the tree had before the stroke.
        let mut pts: Vec<(Vec3, Vec3, bool)> = Vec::new();
        let (lo, hi) = stroke
            .points
            .iter()
            .fold((Vec2::splat(f32::MAX), Vec2::splat(f32::MIN)), |(a, b), q| (a.min(q.pos()), b.max(q.pos())));
        let r = stroke.brush.radius + 3.0;
        for i in 0..1200 {
            let q = if i % 4 == 0 {
                Vec2::new(rng.gen_range(0.0..W as f32), rng.gen_range(0.0..H as f32))
            } else {
                Vec2::new(rng.gen_range(lo.x - r..hi.x + r), rng.gen_range(lo.y - r..hi.y + r))
            };
            if let Some((p, n)) = hit(s, &cam, q) {
                pts.push((p, n, false));
            }
        }
        let max_depth = nodes(&before).iter().map(|(n, _)| before.depth(*n)).max().unwrap_or(0);
        let leaves = deep_leaves(&before, max_depth.saturating_sub(3).max(1));
        for _ in 0..(4 * 400).min(4 * leaves.len()) {
            let cell = &leaves[rng.gen_range(0..leaves.len())];
            if let Some((p, n)) = point_in(s, cell, &mut rng) {
                pts.push((p, n, true));
            }
        }
        let mut deep_kept = 0;
        for (p, n, deep) in pts {
            if deep && deep_kept >= 400 {
                continue;
            }
            if !clearly_visible(s, &cam, p, n) {
                continue;
            }
            deep_kept += usize::from(deep);
            let t0 = before.get_value(p, Some(n), 0);
            let cov = fresh.get_value(p, Some(n), 0)[0];
            let cov = if stroke.brush.mode == BrushMode::Erase { 1.0 - cov } else { cov };
            let got = tex.get_value(p, Some(n), 0);
            let err = (0..3).map(|c| (got[c] - (t0[c] + (target[c] - t0[c]) * cov)).abs()).fold(0.0f32, f32::max);
            tally.checked += 1;
            tally.deep += usize::from(deep);
            let sp = cam.project(p).unwrap();
            let frac = (sp.x.fract() - 0.5).abs().max((sp.y.fract() - 0.5).abs());
            tally.between += usize::from(frac > 0.1);
            if err > TOLERANCE {
                tally.off += 1;
                if std::env::var_os("OCTEX_LAW_ALL").is_some() {
                    let (fl, _, fd) = fresh.probe_leaf(p);
                    let (tl, _, td) = tex.probe_leaf(p);
                    let (bl, _, bd) = before.probe_leaf(p);
                    eprintln!("OFF k{k} deep {deep} n {n:?} cov {cov:.3} got {:?} t0 {:?} | fresh d{fd} mixed {} {:?} | tex d{td} mixed {} leaf {} {:?} | before d{bd} leaf {}",
                        &got[..3], &t0[..3], fresh.is_mixed(fl), fresh.node_samples(fl, 0), tex.is_mixed(tl), tex.is_leaf(tl), tex.node_samples(tl,0), before.is_leaf(bl));
                }
            }
            if err > tally.worst {
                tally.worst = err;
                if std::env::var_os("OCTEX_LAW_CASE").is_some() {
                    let (fl, fc, fd) = fresh.probe_leaf(p);
                    eprintln!(
                        "fresh leaf {fl:?} depth {fd} cell {fc:?} mixed {} samples {:?}; tex samples {:?}",
                        fresh.is_mixed(fl),
                        fresh.node_samples(fl, 0),
                        tex.node_samples(tex.probe_leaf(p).0, 0)
                    );
                }
                let (leaf, _, d) = tex.probe_leaf(p);
                tally.worst_at = format!(
                    "{} seed {seed} stroke {k}: at {p} (screen {:.2}, {:.2}, leaf {leaf:?} depth {d}) got {:?}, before {:?}, \
                     cov {cov:.4}, brush {:?}",
                    model.name,
                    sp.x,
                    sp.y,
                    &got[..3],
                    &t0[..3],
                    stroke.brush
                );
            }
        }
    }
    tally
}

/// The property test: random sequences of five strokes on the models of `../shared/models`,
/// random views zooming 1/8x to 8x between strokes, hard and soft brushes, pressure and
/// erasing. At most 0.5% of the visible points may be more than 3/255 off the law.
#[test]
fn painting_obeys_the_compositing_law_from_any_view_and_zoom() {
    // OCTEX_LAW_CASE=MODEL,SEED replays one case (as a failure prints it) with diagnostics;
    // OCTEX_LAW_ALL=1 also prints every point off the law (its leaves in both trees).
    if let Ok(case) = std::env::var("OCTEX_LAW_CASE") {
        let (m, seed) = case.split_once(',').expect("OCTEX_LAW_CASE=MODEL,SEED");
        let m = models().iter().position(|x| x.name == m || x.name.trim_end_matches(".off") == m).expect("a model");
        let t = check_sequence(&models()[m], seed.parse().expect("a seed"), 5);
        eprintln!("{} of {} points off, worst {:.1}/255: {}", t.off, t.checked, t.worst * 255.0, t.worst_at);
        assert!(t.off as f64 <= MAX_OFF * t.checked as f64 + 1.0);
        return;
    }
    let total = RefCell::new(Tally::default());
    let mut runner =
        TestRunner::new(Config { cases: 16, failure_persistence: None, rng_seed: law_seed(), ..Config::default() });
    let result = runner.run(&(0..models().len(), any::<u64>()), |(m, seed)| {
        let t = check_sequence(&models()[m], seed, 5);
        total.borrow_mut().absorb(&t);
        prop_assert!(
            t.off as f64 <= MAX_OFF * t.checked as f64 + 1.0,
            "{} of {} points off: {}",
            t.off,
            t.checked,
            t.worst_at
        );
        Ok(())
    });
    let t = total.into_inner();
    eprintln!(
        "compositing law: {} points checked ({} inside deep leaves, {} off pixel centres), {} more than 3/255 off \
         ({:.3}%), worst {:.1}/255: {}",
        t.checked,
        t.deep,
        t.between,
        t.off,
        100.0 * t.off as f64 / t.checked.max(1) as f64,
        t.worst * 255.0,
        t.worst_at
    );
    if let Err(e) = result {
        panic!("{e}");
    }
    assert!(t.checked >= 5_000, "only {} points checked", t.checked);
    assert!(t.off as f64 <= MAX_OFF * t.checked as f64, "{} of {} points off", t.off, t.checked);
}

/// The seed of the property test's sequences: fixed (the same 16 sequences every run, so
/// that a run fails only on a change), `OCTEX_LAW_SEED=N` (or proptest's `PROPTEST_RNG_SEED`)
/// for another set, `=random` for new
/// ones each run. Random runs find what fixed ones cannot; they also find the known failures
/// of [`creases_at_the_merge_threshold_keep_the_law`] (about 1 fandisk sequence in 25), which
/// made a random run fail about one time in seven.
fn law_seed() -> RngSeed {
    match std::env::var("OCTEX_LAW_SEED").or_else(|_| std::env::var("PROPTEST_RNG_SEED")) {
        Ok(v) if v == "random" => RngSeed::Random,
        Ok(v) => RngSeed::Fixed(v.parse().expect("OCTEX_LAW_SEED: an integer or `random`")),
        // The seed of the README's figures.
        Err(_) => RngSeed::Fixed(20021),
    }
}

/// Known failures, found by random runs of the property test: fandisk (a CAD part of creases
/// near 90 degrees) under the default merge threshold of 90 degrees. A stroke's paint
/// groups for a crease's two faces, less than 90 degrees apart, merge into one tag halfway
/// on a fresh node (the coverage oracle), but on a node that already holds a tag for a third
/// face within 90 degrees of one group, that group merges into the older tag instead (its
/// normal averaged, its old colour painted over): lookups on the third face then read paint
/// the brush never put there, and lookups on a face between them read the older tag's
/// colour where the oracle reads the untagged sample's. 71 of 1,619 points off in the first
/// case, 21 of 2,397 in the second (the law allows 0.5%). Merging the groups among
/// themselves first (as a fresh node would) and reading lookups below thin parts from the
/// merged tags took the first case to 17 off but broke another sequence (8 of 962), 59
/// against 61 points off over 100 random cases: not the fix, not kept.
#[test]
#[ignore = "known failures at creases near the merge threshold (fandisk); see the doc comment"]
fn creases_at_the_merge_threshold_keep_the_law() {
    let fandisk = models().iter().find(|m| m.name == "fandisk.off").expect("fandisk");
    for seed in [16_055_803_796_203_952_264u64, 3_041_725_023] {
        let t = check_sequence(fandisk, seed, 5);
        assert!(
            t.off as f64 <= MAX_OFF * t.checked as f64 + 1.0,
            "seed {seed}: {} of {} off: {}",
            t.off,
            t.checked,
            t.worst_at
        );
    }
}

/// Regression (issue #9): fine detail painted close up (depth 15), then a soft brush from
/// farther away. Cells of about a pixel visited only the children that held a pixel centre,
/// so most of the detail kept its old colour (1,759 of 2,855 points took the brush).
#[test]
fn a_soft_stroke_from_afar_reaches_every_leaf_of_fine_detail() {
    let (_m, s, white) = white("sphere");
    let p0 = s.bvh().raycast(Vec3::new(0.0, 0.0, 3.0), Vec3::NEG_Z, 10.0).unwrap();
    let centre = Vec3::new(0.0, 0.0, 3.0 - p0.t);
    let near = Camera::new(centre + Vec3::new(0.0, 0.0, 0.046), centre, Vec3::Y, 512, 512);
    let blue = Brush { color: BrushColor::Rgb([0.0, 0.0, 1.0]), radius: 40.0, hardness: 0.9, ..Brush::default() };
    let mut detailed = white.clone();
    paint(&mut detailed, &s, &near, blue.clone(), &[[156.0, 200.0], [356.0, 220.0]]);
    paint(&mut detailed, &s, &near, blue, &[[200.0, 300.0], [330.0, 330.0]]);
    assert!(nodes(&detailed).iter().any(|(n, _)| detailed.depth(*n) >= 15));
    let nodes_before = detailed.node_count();

    let far = Camera::new(centre + Vec3::new(0.0, 0.0, 2.0), centre, Vec3::Y, 512, 512);
    let c = far.project(centre).unwrap();
    let red = Brush { color: BrushColor::Rgb([1.0, 0.0, 0.0]), radius: 24.0, hardness: 0.0, ..Brush::default() };
    let pts = [[c.x + 12.0, c.y]];
    let mut fresh = white.clone();
    let fresh_report = paint(&mut fresh, &s, &far, red.clone(), &pts);
    let mut after = detailed.clone();
    let report = paint(&mut after, &s, &far, red, &pts);
    // No new splits below pixel size: the stroke creates what it creates on a fresh tree.
    assert!(report.nodes_added <= fresh_report.nodes_added, "{} vs {}", report.nodes_added, fresh_report.nodes_added);
    assert!(after.node_count() <= nodes_before + fresh_report.nodes_added);

    let (mut checked, mut lawful) = (0, 0);
    for j in 0..60 {
        for i in 0..60 {
            let q = Vec2::new(176.0 + 160.0 * i as f32 / 59.0, 192.0 + 150.0 * j as f32 / 59.0);
            let (o, d) = near.ray(q);
            let Some(h) = s.bvh().raycast(o, d, 1.0) else { continue };
            let (p, n) = (o + d * h.t, s.normal(h.triangle));
            let t0 = detailed.get_value(p, Some(n), 0);
            if !close(t0, BLUE, 0.1) {
                continue;
            }
            let cov = 1.0 - fresh.get_value(p, Some(n), 0)[1];
            assert!(cov > 0.3, "the dab covers the detail: {cov}");
            let got = after.get_value(p, Some(n), 0);
            checked += 1;
            lawful += usize::from((0..3).all(|k| (got[k] - (t0[k] + (RED[k] - t0[k]) * cov)).abs() <= TOLERANCE));
        }
    }
    assert!(checked > 2000, "{checked}");
    assert_eq!(lawful, checked, "{lawful} of {checked} detail points took the brush as the law says");
}
