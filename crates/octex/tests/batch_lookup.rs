//! Batched lookups (`sample_into`, `par_sample_into`, `sample_many`), whose box-filtered
//! descents run side by side in lanes (issue 16), give every point the value a lone lookup
//! gives it, bit for bit: on a thin wing painted on both sides (normal-tagged samples, side
//! records), on a painted sphere big enough for the top-level grid and on the same tree
//! without it, at points on and off the surface (missing children, outside the root cube),
//! in scan runs and shuffled, with and without normals, at random footprints. The oracles:
//! `PackedOctex::filtered` / `smooth` per point on a fresh accessor, and the editable tree.

use glam::Vec3;
use octex::paint::{Brush, BrushColor, Camera, Session, Settings, Stroke};
use octex::sample::Footprints;
use octex::{mesh, ChannelDesc, Filter, Octex, PackedOctex, Surface};
use rand::{Rng, SeedableRng};

/// A hard brush swept in rows over the whole view.
fn cover(w: f32, h: f32, color: [f32; 3]) -> Stroke {
    Stroke::covering(Brush { color: BrushColor::Rgb(color), radius: h / 12.0, hardness: 1.0, ..Brush::default() }, w, h)
}

/// The wing painted red from above and blue from below (as tests/thin_far.rs), and a dab of
/// green over the leading edge from the front, so that some cells hold both sides.
fn wing() -> (mesh::Mesh, Octex) {
    let m = mesh::builtin("wing").unwrap();
    let surface = Surface::new(&m);
    let b = m.bounds();
    let (w, h) = (320, 240);
    let cam = |d: Vec3| Camera::framing(b.center(), b.extent().length() * 0.5, d, w, h);
    let tex = Octex::new(&surface, vec![ChannelDesc::color("diffuse", [1.0, 1.0, 1.0])]).unwrap();
    let mut s = Session::with_undo_budget(tex, surface, 0);
    let settings = Settings::default();
    s.apply_stroke(&cam(Vec3::new(0.15, 1.0, 0.1)), &cover(w as f32, h as f32, [1.0, 0.0, 0.0]), &settings).unwrap();
    s.apply_stroke(&cam(Vec3::new(0.15, -1.0, 0.1)), &cover(w as f32, h as f32, [0.0, 0.0, 1.0]), &settings).unwrap();
    let dab = Stroke::new(
        Brush { color: BrushColor::Rgb([0.0, 1.0, 0.0]), radius: 30.0, ..Brush::default() },
        &[[120.0, 100.0], [200.0, 140.0]],
    );
    s.apply_stroke(&cam(Vec3::new(1.0, 0.2, 0.3)), &dab, &settings).unwrap();
    (m, s.into_octex())
}

/// The sphere with two strokes seen at 1024 pixels (fine cells: a tree with a grid), two
/// channels.
fn sphere() -> (mesh::Mesh, Octex) {
    let m = mesh::builtin("sphere").unwrap();
    let surface = Surface::new(&m);
    let tex =
        Octex::new(&surface, vec![ChannelDesc::color("diffuse", [1.0, 1.0, 1.0]), ChannelDesc::scalar("bump", 0.25)])
            .unwrap();
    let mut s = Session::with_undo_budget(tex, surface, 0);
    let cam = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 1024, 1024);
    for (k, color) in [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]].into_iter().enumerate() {
        let brush = Brush { color: BrushColor::Rgb(color), radius: 12.0, ..Brush::default() };
        let y = 400.0 + 160.0 * k as f32;
        s.apply_stroke(&cam, &Stroke::new(brush, &[[320.0, y], [720.0, y + 40.0]]), &Settings::default()).unwrap();
    }
    (m, s.into_octex())
}

/// A batch of `n` points of `m` (random triangles, uniform barycentrics) with their face
/// normals, flipped, random or none, a few nudged off the surface or far outside the root
/// cube; in runs of neighbouring points when `runs` (scan-like), else each on its own.
fn batch(
    m: &mesh::Mesh,
    n: usize,
    runs: bool,
    rng: &mut rand::rngs::StdRng,
) -> (Vec<[f32; 3]>, Vec<[f32; 3]>, Vec<f32>) {
    let size = m.bounds().extent().max_element();
    let (mut pts, mut nrm, mut wid) = (Vec::new(), Vec::new(), Vec::new());
    let mut p = Vec3::ZERO;
    let mut face = Vec3::Z;
    for i in 0..n {
        if !runs || i % 24 == 0 {
            let [a, b, c] = m.triangle(rng.gen_range(0..m.triangles.len()));
            let (mut u, mut v) = (rng.gen_range(0.0..1.0f32), rng.gen_range(0.0..1.0f32));
            if u + v > 1.0 {
                (u, v) = (1.0 - u, 1.0 - v);
            }
            p = a + (b - a) * u + (c - a) * v;
            face = (b - a).cross(c - a).normalize_or_zero();
        } else {
            p += Vec3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)) * size * 1e-3;
        }
        let q = match rng.gen_range(0..20) {
            0 => p * 4.0 + Vec3::splat(size),
            1 | 2 => {
                p + Vec3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0))
                    * size
                    * 0.05
            }
            _ => p,
        };
        let d = match rng.gen_range(0..4) {
            0 => Vec3::ZERO,
            1 => -face,
            2 => Vec3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)),
            _ => face,
        };
        let w = match rng.gen_range(0..3) {
            0 => 0.0,
            1 => size * 2f32.powf(rng.gen_range(-12.0..1.0)),
            _ => [0.0, size * 0.01, size * 0.1][i / 97 % 3],
        };
        pts.push(q.to_array());
        nrm.push(d.to_array());
        wid.push(w);
    }
    (pts, nrm, wid)
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Every batched entry point against the lone lookups of each point, for each channel,
/// filter, normal mode and footprint mode.
fn check(t: &PackedOctex, editable: Option<&Octex>, m: &mesh::Mesh, seed: u64) {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    for (n, runs) in [(1, false), (5, true), (17, false), (3000, true), (9000, false), (9001, true)] {
        let (pts, nrm, wid) = batch(m, n, runs, &mut rng);
        for (channel, desc) in t.channels().iter().enumerate() {
            let c = desc.ty.components();
            for normals in [Some(&nrm[..]), None] {
                for fp in [Footprints::PerPoint(&wid), Footprints::Uniform(0.0), Footprints::Uniform(wid[n / 2])] {
                    for filter in [Filter::Box, Filter::Smooth] {
                        let mut want = Vec::with_capacity(n * c);
                        for (i, p) in pts.iter().enumerate() {
                            let nr = normals.map(|nr| Vec3::from_array(nr[i]));
                            let w = match fp {
                                Footprints::PerPoint(w) => w[i],
                                Footprints::Uniform(w) => w,
                            };
                            let v = t.sample(Vec3::from_array(*p), nr, w, channel, filter);
                            if let (Filter::Box, Some(editable)) = (filter, editable) {
                                // An independent implementation: the editable tree.
                                let e = editable.get_filtered(Vec3::from_array(*p), nr, w, channel);
                                assert!(
                                    (0..4).all(|k| (v[k] - e[k]).abs() < 1e-5),
                                    "point {i} {p:?} width {w}: packed {v:?}, editable {e:?}"
                                );
                            }
                            want.extend_from_slice(&v[..c]);
                        }
                        let what = format!("{n} points (runs {runs}), channel {channel}, {filter:?}, {fp:?}");
                        let mut got = vec![-7.0; n * c];
                        t.sample_into_with(channel, &pts, normals, fp, filter, &mut got).unwrap();
                        assert_eq!(bits(&got), bits(&want), "sample_into: {what}");
                        let mut got = vec![-7.0; n * c];
                        t.par_sample_into_with(channel, &pts, normals, fp, filter, &mut got).unwrap();
                        assert_eq!(bits(&got), bits(&want), "par_sample_into: {what}");
                        let mut got = vec![-7.0; n * c];
                        t.sample_many_with(channel, &pts, normals, fp, filter, &mut got).unwrap();
                        assert_eq!(bits(&got), bits(&want), "sample_many: {what}");
                    }
                }
            }
        }
    }
}

#[test]
fn batched_lookups_equal_lone_lookups_on_a_wing_painted_on_both_sides() {
    let (m, tex) = wing();
    let t = tex.pack();
    // The fixture has what the lanes must handle: several samples in some cells (the two
    // sides), and lookups facing either side get different values there.
    let mut rng = rand::rngs::StdRng::seed_from_u64(5);
    let (pts, nrm, _) = batch(&m, 4000, false, &mut rng);
    let differ = pts
        .iter()
        .zip(&nrm)
        .filter(|(p, n)| {
            let (p, n) = (Vec3::from_array(**p), Vec3::from_array(**n));
            n != Vec3::ZERO && t.lookup(p, Some(n), 0) != t.lookup(p, Some(-n), 0)
        })
        .count();
    assert!(differ > 100, "{differ} points whose two sides differ");
    // The editable tree is the second oracle here too: at points in a parent whose children
    // all exist (off the surface), both take its filtered value, never the normal-tagged
    // samples it kept from before its split (the packed form once did, at 248 of this test's
    // lookups).
    check(&t, Some(&tex), &m, 20021);
    let no_grid = t.clone().without_grid();
    check(&no_grid, None, &m, 20022);
}

#[test]
fn batched_lookups_equal_lone_lookups_with_and_without_the_grid() {
    let (m, tex) = sphere();
    let t = tex.pack();
    assert!(t.grid_depth().is_some(), "{} nodes: big enough for a grid", t.node_count());
    check(&t, Some(&tex), &m, 20023);
    check(&t.clone().without_grid(), Some(&tex), &m, 20024);
}
