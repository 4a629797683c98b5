//! Paint engine timings: one dab and one stroke that fills a full-HD view.
//!
//! `cargo bench -p octex --bench paint`. Each iteration paints into a fresh clone of the
//! starting tree (the clone is not timed). "cached" reuses the camera's projected surface
//! (as the studio does while the camera stays put); "cold" includes projecting the mesh.

#![allow(missing_docs)] // criterion_group! generates undocumented items.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use glam::Vec3;
use octex::paint::{
    apply_stroke, apply_stroke_with, Brush, BrushColor, Camera, ProjectedSurface, Scratch, Settings, Stroke,
};
use octex::{mesh, ChannelDesc, Octex, Surface};

fn white(s: &Surface) -> Octex {
    Octex::new(s, vec![ChannelDesc::color("diffuse", [1.0, 1.0, 1.0])]).unwrap()
}

fn brush(radius: f32) -> Brush {
    Brush { color: BrushColor::Rgb([1.0, 0.0, 0.0]), radius, hardness: 0.8, ..Brush::default() }
}

fn bench(c: &mut Criterion) {
    let settings = Settings::default();
    // Buffers kept between strokes, as a painting session does.
    let mut scratch = Scratch::default();
    let mut g = c.benchmark_group("paint");
    g.sample_size(20);
    for model in ["sphere", "bunny"] {
        let m = if model == "bunny" {
            mesh::load(std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/models/bunny.off")))
                .unwrap()
        } else {
            mesh::builtin(model).unwrap()
        };
        let s = Surface::new(&m);
        let b = m.bounds();
        let cam = Camera::framing(b.center(), b.extent().length() * 0.5, Vec3::Z, 1920, 1080);
        let proj = ProjectedSurface::new(&s, &cam);
        // A tree with some paint already in it, so that the dab lands in an existing tree.
        let mut start = white(&s);
        for i in 0..8 {
            let y = 400.0 + 40.0 * i as f32;
            let st = Stroke::new(brush(20.0), &[[700.0, y], [1200.0, y + 30.0]]);
            apply_stroke(&mut start, &s, &proj, &st, &settings).unwrap();
        }
        // Dabs at the centre of the view, which shows the model there.
        // 4.5 px: a dab of 64 pixels' area; 32 px: 64 pixels across.
        for radius in [4.5f32, 32.0, 64.0] {
            let dab = Stroke::new(brush(radius), &[[960.0, 540.0]]);
            g.bench_function(format!("{model}/dab_r{radius}_cached"), |bn| {
                bn.iter_batched(
                    || start.clone(),
                    |mut t| apply_stroke_with(&mut t, &s, &proj, &dab, &settings, &mut scratch).unwrap(),
                    BatchSize::LargeInput,
                )
            });
        }
        let dab = Stroke::new(brush(32.0), &[[960.0, 540.0]]);
        g.bench_function(format!("{model}/dab_r32_cold"), |bn| {
            bn.iter_batched(
                || start.clone(),
                |mut t| {
                    let proj = ProjectedSurface::new(&s, &cam);
                    apply_stroke(&mut t, &s, &proj, &dab, &settings).unwrap()
                },
                BatchSize::LargeInput,
            )
        });
    }
    // The full view: a sphere that covers every pixel of a 1920x1080 image, one huge dab.
    let m = mesh::builtin("sphere").unwrap();
    let s = Surface::new(&m);
    let cam = Camera::new(Vec3::new(0.0, 0.0, 1.6), Vec3::ZERO, Vec3::Y, 1920, 1080);
    let proj = ProjectedSurface::new(&s, &cam);
    let start = white(&s);
    let full = Stroke::new(Brush { hardness: 1.0, ..brush(2400.0) }, &[[960.0, 540.0]]);
    g.bench_function("sphere/full_view_1920x1080_hard", |bn| {
        bn.iter_batched(
            || start.clone(),
            |mut t| apply_stroke_with(&mut t, &s, &proj, &full, &settings, &mut scratch).unwrap(),
            BatchSize::LargeInput,
        )
    });
    let soft = Stroke::new(Brush { hardness: 0.5, ..brush(1200.0) }, &[[960.0, 540.0]]);
    g.bench_function("sphere/full_view_1920x1080_soft", |bn| {
        bn.iter_batched(
            || start.clone(),
            |mut t| apply_stroke_with(&mut t, &s, &proj, &soft, &settings, &mut scratch).unwrap(),
            BatchSize::LargeInput,
        )
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
