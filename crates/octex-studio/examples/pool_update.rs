//! Time the GPU pool takes to rewrite changed slots (what a live stroke's piece pays after
//! painting), on a saved octex: lists of slots rewritten as a piece's would be, min over
//! rounds, per slot. On a tree past the textures' slot bound (the 1 M-node bunny: 2.4 M slots)
//! this is the level-of-detail cut's path.
//! `cargo run --release -p octex-studio --example pool_update -- MODEL OCTEX.otx`
use std::time::Instant;

use octex_studio::core_engine::CoreEngine;
use octex_studio::engine::{Changed, Engine};
use octex_studio::gpu::GpuPool;

fn main() {
    let mut args = std::env::args().skip(1);
    let model = args.next().expect("MODEL");
    let otx = args.next().expect("OCTEX.otx");
    let dir = tempfile::tempdir().unwrap();
    let copy = dir.path().join("p.otx");
    std::fs::copy(&otx, &copy).unwrap();
    let e = CoreEngine::open(&model, &copy, false).unwrap();
    let mut pool = GpuPool::new(&e);
    let _ = pool.take_messages(serde_json::json!({}), false);
    let n = e.slot_count();
    // 40 pieces of 2,000 slots each, spread over the tree.
    let lists: Vec<Vec<u32>> = (0..40u32).map(|k| (0..2000u32).map(|i| (k * (n / 40) + i * 7) % n).collect()).collect();
    let slots: usize = lists.iter().map(Vec::len).sum();
    let mut best = f64::INFINITY;
    for _ in 0..7 {
        let t = Instant::now();
        for l in &lists {
            pool.update(&e, &Changed::Nodes(l.clone()));
            let _ = pool.take_messages(serde_json::json!({}), false);
        }
        best = best.min(t.elapsed().as_secs_f64());
    }
    println!(
        "{} slots, cut depth {:?}: {slots} slots rewritten in {:.1} ms (min of 7 rounds), {:.0} ns a slot",
        n,
        pool.cut_depth(),
        best * 1e3,
        best * 1e9 / slots as f64
    );
}
