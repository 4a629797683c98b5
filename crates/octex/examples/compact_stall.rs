//! How long a stroke call takes at the point where the session's compaction falls due
//! (issue #13), compacting inside the call (the default) and in the background
//! ([`Session::set_background_compaction`]), and how long the background compaction then
//! takes until [`Session::wait_compaction`] puts it in place.
//!
//! `cargo run --release -p octex --example compact_stall [NODES] [ROUNDS]`
//!
//! Grows a tree of about `NODES` nodes (default 1,000,000) on the built-in sphere by strokes
//! of many small random dabs through a session that never compacts (so its layout is the
//! painted one, every slot appended: a compaction is due at once), then, for each round and
//! mode interleaved, paints one 64 px-across dab through a fresh session on a copy of that
//! tree with the default policy, and prints the least time of each over the rounds.

use std::time::{Duration, Instant};

use glam::Vec3;
use octex::paint::{Brush, BrushColor, Camera, Session, Settings, Stroke};
use octex::{mesh, ChannelDesc, CompactPolicy, Octex, Surface};

#[path = "../tests/support/splitmix.rs"]
mod splitmix;
use splitmix::Rng;

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn main() {
    let mut args = std::env::args().skip(1);
    let target: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(1_000_000);
    let rounds: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(3).max(1);
    let m = mesh::builtin("sphere").expect("the built-in sphere");
    let s = Surface::new(&m);
    let white = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0; 3])]).expect("a white octex");
    let mut grow = Session::with_undo_budget(white, s.clone(), 0);
    grow.set_compaction(None);
    let settings = Settings { max_depth: Some(16), max_nodes: Some(50_000_000), ..Settings::default() };
    let eyes = [
        Vec3::new(0.0, 0.0, 3.0),
        Vec3::new(3.0, 0.5, 0.0),
        Vec3::new(-1.0, 2.5, -1.5),
        Vec3::new(0.5, -2.0, 2.0),
        Vec3::new(-3.0, 0.0, 0.3),
        Vec3::new(0.2, 0.4, -3.0),
    ];
    let mut rng = Rng(13);
    let t = Instant::now();
    let mut k = 0;
    while grow.octex().node_count() < target {
        let cam = Camera::new(eyes[k % eyes.len()], Vec3::ZERO, Vec3::Y, 1024, 1024);
        let brush = Brush {
            color: BrushColor::Rgb([rng.f(), rng.f(), rng.f()]),
            radius: 1.5 + 3.0 * rng.f(),
            hardness: 1.0,
            spacing: 4.0,
            ..Brush::default()
        };
        let pts: Vec<[f32; 2]> = (0..64).map(|_| [112.0 + 800.0 * rng.f(), 112.0 + 800.0 * rng.f()]).collect();
        grow.apply_stroke(&cam, &Stroke::new(brush, &pts), &settings).expect("a growth stroke");
        k += 1;
    }
    let tree = grow.into_octex();
    let policy = CompactPolicy::default();
    println!(
        "grown: {} nodes, {} slots out of place (due: {}), {k} strokes, {:.1} s",
        tree.node_count(),
        tree.scattered_slots(),
        policy.due(&tree),
        t.elapsed().as_secs_f64()
    );
    let cam = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 1024, 1024);
    let dab = Stroke::new(
        Brush { color: BrushColor::Rgb([1.0, 0.0, 0.0]), radius: 32.0, hardness: 0.8, ..Brush::default() },
        &[[512.0, 512.0]],
    );
    let (mut sync_call, mut bg_call, mut bg_wait) = (Duration::MAX, Duration::MAX, Duration::MAX);
    let mut plain_call = Duration::MAX;
    for _ in 0..rounds {
        for mode in 0..3 {
            let mut ses = Session::new(tree.clone(), s.clone());
            ses.set_compaction(if mode == 2 { None } else { Some(policy) });
            ses.set_background_compaction(mode == 1);
            ses.prepare_view(&cam).expect("the camera");
            ses.prepare();
            let t = Instant::now();
            ses.apply_stroke(&cam, &dab, &Settings::default()).expect("the dab");
            let call = t.elapsed();
            match mode {
                0 => {
                    assert_eq!(ses.compactions(), 1);
                    sync_call = sync_call.min(call);
                }
                1 => {
                    assert_eq!(ses.compactions(), 0);
                    bg_call = bg_call.min(call);
                    let t = Instant::now();
                    assert!(ses.wait_compaction());
                    bg_wait = bg_wait.min(t.elapsed());
                }
                _ => plain_call = plain_call.min(call),
            }
        }
    }
    println!(
        "the dab's call (min of {rounds}): compacting inside it {:.1} ms, background {:.1} ms (then {:.1} ms until \
         the compaction was in place), no compaction {:.1} ms",
        ms(sync_call),
        ms(bg_call),
        ms(bg_wait),
        ms(plain_call)
    );
}
