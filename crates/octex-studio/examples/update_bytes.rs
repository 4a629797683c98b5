//! Bytes the studio sends to every page per stroke (issue #14, item 7): for strokes of
//! several sizes on a model (default: the bunny), the pool update's messages: how many, the
//! largest, and the total.
//! `cargo run --release -p octex-studio --example update_bytes [MODEL]`
use glam::Vec3;
use octex_studio::core_engine::CoreEngine;
use octex_studio::engine::{Brush, Camera, Engine, Settings, StrokePoint};
use octex_studio::gpu::GpuPool;

fn main() {
    let model = std::env::args().nth(1).unwrap_or_else(|| "../shared/models/bunny.off".into());
    let dir = tempfile::tempdir().unwrap();
    let mut e = CoreEngine::open(&model, &dir.path().join("b.otx"), false).unwrap();
    let mesh = octex::mesh::load_model(&model).unwrap();
    let b = mesh.bounds();
    let (c, r) = (b.center(), 0.5 * (b.max - b.min).length());
    let mut pool = GpuPool::new(&e);
    let _ = pool.take_messages(serde_json::json!({}), false);
    let cases: &[(&str, u32, f32, f32, usize)] = &[
        ("dab r=8 hard", 1280, 8.0, 0.8, 1),
        ("stroke r=16, 300 px", 1280, 16.0, 0.8, 30),
        ("soft r=100, 600 px", 2048, 100.0, 0.0, 20),
        ("soft r=350, 1000 px", 2048, 350.0, 0.0, 12),
    ];
    for &(name, size, radius, hardness, n) in cases {
        let dist = r / (20f32.to_radians()).sin();
        let mut cam = Camera::new(c + Vec3::new(0.0, 0.0, dist), c, Vec3::Y, size, size);
        cam.near = dist * 1e-3;
        let s = size as f32;
        let pts: Vec<StrokePoint> = (0..n)
            .map(|i| {
                let t = if n > 1 { i as f32 / (n - 1) as f32 } else { 0.5 };
                StrokePoint::new(s * 0.3 + s * 0.4 * t, s * 0.5 + s * 0.05 * (t * 6.0).sin())
            })
            .collect();
        let brush =
            Brush { color: octex::paint::BrushColor::Rgb([0.9, 0.2, 0.1]), radius, hardness, ..Brush::default() };
        e.begin_stroke(&cam, &brush, None, &Settings::default()).unwrap();
        let a = e.extend_stroke(&pts, true).unwrap();
        pool.update(&e, &a.changed);
        let msgs = pool.take_messages(serde_json::json!({}), false);
        e.idle();
        let total: usize = msgs.iter().map(Vec::len).sum();
        let largest = msgs.iter().map(Vec::len).max().unwrap_or(0);
        println!(
            "{name:<24} {total:>10} bytes in {} message(s), largest {largest:>9}  ({} nodes)",
            msgs.len(),
            e.stats().nodes
        );
    }
}
