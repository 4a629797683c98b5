//! A digest of many packed lookups, for checking that two builds of the packed form answer
//! the same bits and timing them: `cargo run --release -p octex --example packed_digest --
//! FILE.otx [N] [ROUNDS]`.
//! Loads the tree, packs it, and looks up N (default 1,000,000) points (inside random leaf
//! cells, and a tenth anywhere in the root cube) with random normals (none, random unit
//! vectors, their opposites) and footprints, box and smooth, through one accessor (runs of
//! neighbouring points) and fresh ones; prints an FNV-1a hash of every result's bits, and
//! the minimum over ROUNDS (default 1) of the lookups' wall time and of the process's CPU
//! time (Linux `/proc/self/stat`, 10 ms ticks; steadier on a shared machine).

use glam::Vec3;
use octex::{Filter, Octex};

#[path = "../tests/support/splitmix.rs"]
mod splitmix;
use splitmix::Rng;

/// This process's user + system CPU time in clock ticks (0 where `/proc` is not there).
fn cpu_ticks() -> u64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let field = |k: usize| f.get(k).and_then(|x| x.parse::<u64>().ok()).unwrap_or(0);
    field(11) + field(12)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args.get(1).expect("usage: packed_digest FILE.otx [N]");
    let n: usize = args.get(2).map_or(1_000_000, |s| s.parse().expect("N: an integer"));
    let rounds: usize = args.get(3).map_or(1, |s| s.parse().expect("ROUNDS: an integer"));
    let tex = octex::io::load(std::path::Path::new(path)).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut leaves = Vec::new();
    let mut stack = vec![Octex::ROOT];
    while let Some(node) = stack.pop() {
        if tex.is_leaf(node) {
            leaves.push(tex.cell_of(node));
        }
        stack.extend(tex.children(node).map(|(_, c)| c));
    }
    let packed = tex.pack();
    let (mut wall, mut cpu, mut digest) = (f64::MAX, u64::MAX, None);
    for _ in 0..rounds {
        let (t0, c0) = (std::time::Instant::now(), cpu_ticks());
        let h = lookups(&packed, &leaves, n);
        wall = wall.min(t0.elapsed().as_secs_f64());
        cpu = cpu.min(cpu_ticks() - c0);
        assert!(digest.is_none_or(|d| d == h), "the same lookups gave other bits");
        digest = Some(h);
    }
    println!(
        "{path}: {} nodes, {n} points, digest {:016x}, min of {rounds}: {wall:.3} s, cpu {cpu} ticks",
        packed.node_count(),
        digest.unwrap_or(0)
    );
}

/// The hash of `n` lookups' bits.
fn lookups(packed: &octex::PackedOctex, leaves: &[octex::Aabb], n: usize) -> u64 {
    let root = packed.root_cube();
    let mut rng = Rng(20021);
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    let mut add = |v: [f32; 4]| {
        for x in v {
            for b in x.to_bits().to_le_bytes() {
                hash = (hash ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
            }
        }
    };
    let mut acc = packed.accessor();
    let mut p = Vec3::ZERO;
    let mut dir = Vec3::Z;
    for i in 0..n {
        if i % 8 == 0 {
            p = if rng.next() % 10 == 0 {
                root.origin + Vec3::new(rng.f(), rng.f(), rng.f()) * root.size
            } else {
                let c = leaves[(rng.next() % leaves.len() as u64) as usize];
                c.min + (c.max - c.min) * Vec3::new(rng.f(), rng.f(), rng.f())
            };
            dir = rng.dir();
        } else {
            p += rng.dir() * (root.size * 1e-4 * rng.f());
        }
        let normal = match rng.next() % 4 {
            0 => None,
            1 => Some(dir),
            2 => Some(-dir),
            _ => Some(rng.dir()),
        };
        let width = match rng.next() % 4 {
            0 => 0.0,
            _ => root.size * 2f32.powf(-20.0 * rng.f()),
        };
        let channel = (rng.next() % packed.channels().len() as u64) as usize;
        for f in [Filter::Box, Filter::Smooth] {
            add(acc.sample(p, normal, width, channel, f));
        }
        if i % 16 == 0 {
            add(packed.sample(p, normal, width, channel, Filter::Smooth));
        }
    }
    hash
}
