//! The hard full-view stroke of the scale benchmark on one tree, phase by phase, through
//! [`Session`] (issue #13): for profiling (`perf record -g`) and for a quick split of where
//! its time goes.
//!
//! `cargo run --release -p octex --example full_view TREE.otx [RUNS] [MODEL]` loads `TREE`
//! (e.g. a tree the scale benchmark cached under `target/octex-scale-cache/`), paints the
//! benchmark's hard full view over it through a session that does not compact, RUNS times
//! (default 5), undoing each, and prints each run's wall time, the engine's phases
//! ([`octex::paint::StrokeTimings`]), the session's own share (the undo record) and the
//! undo step's bytes, then the minima. `MODEL` defaults to the benchmark's bunny. With
//! `OCTEX_FULL_VIEW_HASH=1` it also prints a hash of the file the first painted tree saves
//! to (a change that must not change the paint must not change it). `OCTEX_FULL_VIEW_HARDNESS`
//! and `OCTEX_FULL_VIEW_OPACITY` (default 1) change the brush: at opacity 0.5 the stroke
//! writes every node it paints instead of collapsing them.

use std::time::Instant;

use octex::paint::{Brush, BrushColor, Camera, Session, Settings, Stroke};
use octex::Surface;

#[path = "../tests/support/model_arg.rs"]
mod model_arg;

/// CPU time of the process's threads so far (Linux's `/proc/self/task/*/schedstat`; zero
/// elsewhere): moves less with the load of a shared machine than the wall time.
fn cpu_ms() -> f64 {
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else { return 0.0 };
    let mut ns = 0u64;
    for e in dir.flatten() {
        let stat = std::fs::read_to_string(e.path().join("schedstat")).unwrap_or_default();
        ns += stat.split_whitespace().next().and_then(|x| x.parse::<u64>().ok()).unwrap_or(0);
    }
    ns as f64 / 1e6
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let tree = args.get(1).expect("usage: full_view TREE.otx [RUNS] [MODEL]");
    let runs: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(5).max(1);
    let m = model_arg::load_model(args.get(3));
    let s = Surface::new(&m);
    let t0 = Instant::now();
    let tex = octex::io::load(std::path::Path::new(tree)).unwrap_or_else(|e| panic!("{tree}: {e}"));
    println!("{} nodes, loaded in {:.1} s", tex.node_count(), t0.elapsed().as_secs_f64());
    let b = s.bounds();
    let cam = Camera::framing(b.center(), b.extent().length() * 0.5, glam::Vec3::Z, 1920, 1080);
    let env = |name: &str, default: f32| std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default);
    let (hardness, opacity) = (env("OCTEX_FULL_VIEW_HARDNESS", 1.0), env("OCTEX_FULL_VIEW_OPACITY", 1.0));
    let brush =
        Brush { color: BrushColor::Rgb([1.0, 0.0, 0.0]), radius: 2400.0, hardness, opacity, ..Brush::default() };
    let stroke = Stroke::new(brush, &[[960.0, 540.0]]);
    let mut session = Session::new(tex, s);
    session.set_compaction(None);
    session.prepare_view(&cam).expect("a valid camera");
    let mut best = [f64::MAX; 9];
    for i in 0..runs {
        let c0 = cpu_ms();
        let t0 = Instant::now();
        let r = session.apply_stroke(&cam, &stroke, &Settings::default()).expect("the stroke");
        let total = t0.elapsed().as_secs_f64() * 1e3;
        let cpu = cpu_ms() - c0;
        let tm = r.timings;
        let phases = [tm.coverage, tm.raster, tm.gather, tm.walk, tm.prune].map(|d| d.as_secs_f64() * 1e3);
        let engine: f64 = phases.iter().sum();
        let step = session.journal().bytes() as f64 / 1e6;
        let nodes = session.octex().node_count();
        if i == 0 && std::env::var("OCTEX_FULL_VIEW_HASH").is_ok_and(|v| v == "1") {
            // FNV-1a of the painted tree's file: the same paint gives the same bytes.
            let bytes = octex::io::to_bytes(session.octex()).expect("the painted tree saves");
            let h =
                bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3));
            println!("painted tree: {} bytes, FNV-1a {h:016x}", bytes.len());
        }
        let t1 = Instant::now();
        session.undo().expect("the stroke was recorded");
        let undo = t1.elapsed().as_secs_f64() * 1e3;
        println!(
            "run {i}: {total:.1} ms (cpu {cpu:.1}): coverage {:.1}, raster {:.1}, gather {:.1}, walk {:.1}, prune+filter {:.1}, \
             session {:.1}; +{} -{} nodes ({nodes} after); step {step:.1} MB; undo {undo:.1} ms",
            phases[0],
            phases[1],
            phases[2],
            phases[3],
            phases[4],
            total - engine,
            r.nodes_added,
            r.nodes_removed,
        );
        for (b, v) in best.iter_mut().zip(phases.iter().chain(&[total - engine, total, step, cpu])) {
            *b = b.min(*v);
        }
    }
    println!(
        "min of {runs} (ms): coverage {:.1}, raster {:.1}, gather {:.1}, walk {:.1}, prune+filter {:.1}, session {:.1}; \
         total {:.1} (cpu {:.1}); step {:.1} MB",
        best[0], best[1], best[2], best[3], best[4], best[5], best[6], best[8], best[7]
    );
}
