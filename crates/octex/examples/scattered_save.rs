//! Times `octex::io::to_bytes` on a tree whose slots are out of breadth-first order, as a
//! painting session leaves one between compactions (issue 13's save item, for the painted
//! trees the writer lists the order of): grows a tree on a model by the scale benchmark's
//! random strokes, never compacting it, then encodes it ROUNDS times, and compacts copies of
//! it ROUNDS times.
//!
//! ```sh
//! cargo run --release -p octex --example scattered_save -- [NODES] [ROUNDS] [MODEL]
//! ```
//!
//! Prints the tree's nodes, slots and slots out of place, the raw section bytes, each
//! round's time and the minimum, in MB/s of raw section data. The same NODES, seed and
//! model grow the same tree, so builds can be compared run against run.

#![allow(missing_docs)]

use std::time::Instant;

use octex::paint::{apply_stroke_with, ProjectedSurface, Scratch, Settings};
use octex::{ChannelDesc, Octex, Surface};

#[path = "../tests/support/splitmix.rs"]
mod splitmix;
use splitmix::Rng;
#[path = "../tests/support/growth.rs"]
mod growth;
use growth::{growth_camera, growth_stroke};
#[path = "../tests/support/model_arg.rs"]
mod model_arg;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let target: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(1_000_000);
    let rounds: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(5).max(1);
    let m = model_arg::load_model(args.get(3));
    let s = Surface::new(&m);
    let mut tex = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0; 3])]).expect("a one-node octex");
    let mut rng = Rng(1);
    let mut scratch = Scratch::default();
    let extent = s.bounds().extent().max_element();
    let settings = Settings::default();
    let t0 = Instant::now();
    let mut strokes = 0;
    while tex.node_count() < target {
        let cam = growth_camera(&mut rng, &s, extent);
        let proj = ProjectedSurface::new(&s, &cam);
        for _ in 0..8 {
            apply_stroke_with(&mut tex, &s, &proj, &growth_stroke(&mut rng), &settings, &mut scratch)
                .expect("growth stroke");
            strokes += 1;
        }
    }
    let st = tex.stats();
    println!(
        "{} nodes in {} slots, {} out of place, grown by {strokes} strokes in {:.1} s",
        tex.node_count(),
        st.slots,
        tex.scattered_slots(),
        t0.elapsed().as_secs_f64()
    );
    let mut best = f64::MAX;
    let mut raw = 0u64;
    for r in 0..rounds {
        let t0 = Instant::now();
        let bytes = octex::io::to_bytes(&tex).expect("the tree encodes");
        let dt = t0.elapsed().as_secs_f64();
        if r == 0 {
            raw = section_raw_bytes(&bytes);
            println!("file {} bytes, raw sections {raw} bytes", bytes.len());
        }
        best = best.min(dt);
        println!("round {r}: {:.1} ms ({:.0} MB/s)", dt * 1e3, raw as f64 / dt / 1e6);
    }
    println!("min of {rounds}: {:.1} ms ({:.0} MB/s of raw section data)", best * 1e3, raw as f64 / best / 1e6);
    // The compaction a session makes of such a tree (`Octex::compact`), on copies.
    let mut best = f64::MAX;
    for _ in 0..rounds {
        let mut copy = tex.clone();
        let t0 = Instant::now();
        copy.compact();
        best = best.min(t0.elapsed().as_secs_f64());
    }
    println!("compact: min of {rounds}: {:.1} ms", best * 1e3);
}

/// The sum of the sections' raw (uncompressed) sizes, from their headers (FORMAT.md).
fn section_raw_bytes(file: &[u8]) -> u64 {
    let count = u32::from_le_bytes(file[16..20].try_into().expect("4 bytes")) as usize;
    let mut at = 24;
    let mut raw = 0;
    for _ in 0..count {
        let h = &file[at..at + 32];
        raw += u64::from_le_bytes(h[8..16].try_into().expect("8 bytes"));
        at += 32 + u64::from_le_bytes(h[16..24].try_into().expect("8 bytes")) as usize;
    }
    raw
}
