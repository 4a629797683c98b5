//! The batched lookups of a saved tree side by side (issue 16's `sample_many` item):
//! `cargo run --release -p octex --example batch_scaling -- TREE.otx MODEL [POINTS] [ROUNDS]`.
//!
//! Packs `TREE` (e.g. a painted tree the scale benchmark cached under
//! `target/octex-scale-cache/`, with `MODEL` its mesh), draws `POINTS` (default 200,000)
//! random surface points of `MODEL` (area-weighted triangles, uniform barycentrics: shuffled
//! by construction), and times, interleaved over `ROUNDS` (default 7) rounds, one core's
//! [`PackedOctex::sample_into`] (input order), [`PackedOctex::par_sample_into`] and
//! [`PackedOctex::sample_many`] on all cores, and `sample_many` on a pool of one thread;
//! prints the best of each in ns per point and the throughput ratios.

use std::time::Instant;

use octex::{mesh, Footprints, Surface};

#[path = "../tests/support/splitmix.rs"]
mod splitmix;
#[path = "../tests/support/surface_points.rs"]
mod surface_points;
use splitmix::Rng;
use surface_points::SurfacePoints;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(tree), Some(model)) = (args.get(1), args.get(2)) else {
        eprintln!("usage: batch_scaling TREE.otx MODEL [POINTS] [ROUNDS]");
        std::process::exit(2);
    };
    let n: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(200_000);
    let rounds: usize = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(7).max(1);
    let surface = Surface::new(&mesh::load(std::path::Path::new(model)).expect("model"));
    let tex = octex::io::load(std::path::Path::new(tree)).expect("tree");
    let packed = tex.pack();
    drop(tex);
    let mut rng = Rng(16);
    let draw = SurfacePoints::new(&surface);
    let pts: Vec<[f32; 3]> = (0..n).map(|_| draw.draw(&mut rng).to_array()).collect();
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("a pool of one thread");
    let mut out = vec![0.0f32; n * 3];
    let fp = Footprints::Uniform(0.0);
    let mut best = [f64::INFINITY; 4];
    for _ in 0..rounds {
        let t0 = Instant::now();
        packed.sample_into(0, &pts, None, fp, &mut out).unwrap();
        let t1 = Instant::now();
        packed.par_sample_into(0, &pts, None, fp, &mut out).unwrap();
        let t2 = Instant::now();
        packed.sample_many(0, &pts, None, fp, &mut out).unwrap();
        let t3 = Instant::now();
        one.install(|| packed.sample_many(0, &pts, None, fp, &mut out).unwrap());
        let t4 = Instant::now();
        std::hint::black_box(&out);
        for (k, d) in [t1 - t0, t2 - t1, t3 - t2, t4 - t3].into_iter().enumerate() {
            best[k] = best[k].min(d.as_secs_f64() * 1e9 / n as f64);
        }
    }
    println!(
        "{} nodes, {n} shuffled surface points, {} threads, best of {rounds}: one core sample_into {:.1} ns, \
         par_sample_into {:.1} ns ({:.2}x), sample_many {:.1} ns ({:.2}x one core's sample_into, {:.2}x its own \
         one-thread run of {:.1} ns)",
        packed.node_count(),
        rayon::current_num_threads(),
        best[0],
        best[1],
        best[0] / best[1],
        best[2],
        best[0] / best[2],
        best[3] / best[2],
        best[3]
    );
}
