//! Times `.otx` load and save in memory: `cargo run --release -p octex --example otx_time -- FILE [ROUNDS] [load|save]`.
//! Prints the raw (uncompressed) section bytes and the min over ROUNDS (default 3) of
//! `from_bytes` and `to_bytes`, in ms and MB/s of raw section data, and the min CPU time of
//! the process over a load (user + system, all threads; Linux `/proc/self/stat`, 10 ms ticks),
//! steadier than the wall time on a shared machine. With `load` or `save` last, each round
//! after the first does only that (for a profiler: the other's time then stays out).

use std::path::Path;
use std::time::Instant;

/// This process's user + system CPU time in clock ticks (0 where `/proc` is not there).
fn cpu_ticks() -> u64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // After the command name (in parentheses), from the state on: utime and stime are the 12th and 13th.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let field = |k: usize| f.get(k).and_then(|x| x.parse::<u64>().ok()).unwrap_or(0);
    field(11) + field(12)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args.get(1).expect("usage: otx_time FILE [ROUNDS]");
    let rounds: usize = args.get(2).map_or(3, |r| r.parse().expect("rounds"));
    let only = args.get(3).map(String::as_str);
    assert!(matches!(only, None | Some("load" | "save")), "the last argument is load or save");
    let bytes = std::fs::read(path).expect("read");
    // Raw section bytes: the header's section count, then each 32-byte section header's raw length.
    let count = u32::from_le_bytes(bytes[16..20].try_into().expect("4 bytes")) as usize;
    let (mut pos, mut raw) = (24usize, 0u64);
    for _ in 0..count {
        let h = &bytes[pos..pos + 32];
        raw += u64::from_le_bytes(h[8..16].try_into().expect("8 bytes"));
        pos += 32 + u64::from_le_bytes(h[16..24].try_into().expect("8 bytes")) as usize;
    }
    let (mut load, mut save, mut load_cpu) = (f64::MAX, f64::MAX, u64::MAX);
    let mut tree = None;
    for round in 0..rounds {
        if round == 0 || only != Some("save") {
            let (t0, c0) = (Instant::now(), cpu_ticks());
            let t = octex::io::from_bytes(&bytes, Path::new(path)).expect("load");
            load = load.min(t0.elapsed().as_secs_f64());
            load_cpu = load_cpu.min(cpu_ticks() - c0);
            tree = Some(t);
        }
        if round == 0 || only != Some("load") {
            let t0 = Instant::now();
            let out = octex::io::to_bytes(tree.as_ref().expect("loaded")).expect("save");
            save = save.min(t0.elapsed().as_secs_f64());
            drop(out);
        }
    }
    println!(
        "raw {raw} load {:.1} ms ({:.1} MB/s, cpu {} ticks) save {:.1} ms ({:.1} MB/s)",
        load * 1e3,
        raw as f64 / load / 1e6,
        load_cpu,
        save * 1e3,
        raw as f64 / save / 1e6
    );
}
