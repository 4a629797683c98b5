//! Where the time of one full-view stroke goes, phase by phase.
//!
//! `cargo run --release -p octex --example paint_phases [RUNS] [soft]` paints a hard brush (or
//! with `soft`, the soft one) over a sphere that fills a 1920x1080 view (the `full_view`
//! cases of `benches/paint.rs`) into a fresh white octex RUNS times (default 20) and prints
//! the best time of each phase of [`octex::paint::StrokeTimings`]. The benchmark gives the
//! statistics; this gives the split.

use glam::Vec3;
use octex::paint::{apply_stroke_with, Brush, BrushColor, Camera, ProjectedSurface, Scratch, Settings, Stroke};
use octex::{mesh, ChannelDesc, Octex, Surface};

fn main() {
    let runs: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(20).max(1);
    let m = mesh::builtin("sphere").expect("the built-in sphere");
    let s = Surface::new(&m);
    let cam = Camera::new(Vec3::new(0.0, 0.0, 1.6), Vec3::ZERO, Vec3::Y, 1920, 1080);
    let proj = ProjectedSurface::new(&s, &cam);
    let start = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0, 1.0, 1.0])]).expect("a white octex");
    let soft = std::env::args().any(|a| a == "soft");
    let (radius, hardness) = if soft { (1200.0, 0.5) } else { (2400.0, 1.0) };
    let brush = Brush { color: BrushColor::Rgb([1.0, 0.0, 0.0]), radius, hardness, ..Brush::default() };
    let full = Stroke::new(brush, &[[960.0, 540.0]]);
    let mut scratch = Scratch::default();
    let mut best = [f64::MAX; 6];
    for i in 0..runs {
        let mut t = start.clone();
        let t0 = std::time::Instant::now();
        let r = apply_stroke_with(&mut t, &s, &proj, &full, &Settings::default(), &mut scratch).expect("the stroke");
        let total = t0.elapsed().as_secs_f64() * 1e3;
        let tm = r.timings;
        let phases = [tm.coverage, tm.raster, tm.gather, tm.walk, tm.prune].map(|d| d.as_secs_f64() * 1e3);
        for (b, v) in best.iter_mut().zip(phases.iter().chain([total].iter())) {
            *b = b.min(*v);
        }
        if i == 0 {
            println!(
                "{} pixels painted: +{} nodes, -{} pruned, {} nodes now, {} composited",
                r.pixels_painted,
                r.nodes_added,
                r.nodes_removed,
                t.node_count(),
                r.changed_nodes.len()
            );
        }
    }
    println!(
        "best of {runs} (ms): coverage {:.2}, raster {:.2}, gather {:.2}, walk {:.2}, prune {:.2}; total {:.2}",
        best[0], best[1], best[2], best[3], best[4], best[5]
    );
}
