//! The fuzz targets' functions (fuzz/src/targets.rs, shared with the cargo-fuzz binaries)
//! run on stable over their seed corpora, the shared models, whatever `scripts/fuzz.sh` has
//! found (fuzz/corpus, fuzz/artifacts), and cheap deterministic mutations of the seeds
//! (truncations and byte flips): a regression test for every crash fixed, no nightly needed.

use std::path::{Path, PathBuf};

#[allow(dead_code)]
#[path = "../../../fuzz/src/targets.rs"]
mod targets;

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

/// Files of `dir` (not recursive), smallest first; none when it does not exist.
fn files(dir: &Path) -> Vec<PathBuf> {
    let Ok(rd) = std::fs::read_dir(dir) else { return Vec::new() };
    let mut v: Vec<(u64, PathBuf)> = rd
        .filter_map(|e| e.ok())
        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
        .map(|e| (e.metadata().map_or(0, |m| m.len()), e.path()))
        .collect();
    v.sort();
    v.into_iter().map(|(_, p)| p).collect()
}

/// Every input of `target`: its seeds, fuzzing's finds, and shared models with one of `exts`.
fn inputs(target: &str, exts: &[&str]) -> Vec<Vec<u8>> {
    let root = Path::new(ROOT);
    let seeds = files(&root.join("fuzz/seeds").join(target));
    assert!(!seeds.is_empty(), "fuzz/seeds/{target} holds the seed corpus");
    let mut all = seeds;
    all.extend(files(&root.join("fuzz/corpus").join(target)).into_iter().take(2000));
    all.extend(files(&root.join("fuzz/artifacts").join(target)));
    let shared = root.join("../shared/models");
    for dir in [shared.clone(), shared.join("spider"), shared.join("invalid")] {
        all.extend(files(&dir).into_iter().filter(|p| {
            p.extension().and_then(|e| e.to_str()).is_some_and(|e| exts.contains(&e.to_ascii_lowercase().as_str()))
        }));
    }
    all.iter().map(|p| std::fs::read(p).unwrap()).collect()
}

/// The input, some truncations of it, and some single-byte flips (xorshift positions).
fn mutations(data: &[u8]) -> Vec<Vec<u8>> {
    let mut out = vec![data.to_vec()];
    if data.is_empty() {
        return out;
    }
    for k in 0..16 {
        out.push(data[..data.len() * k / 16].to_vec());
    }
    let mut x = 0x2545_f491_4f6c_dd1du64 ^ data.len() as u64;
    for _ in 0..48 {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let mut d = data.to_vec();
        let i = (x as usize) % d.len();
        d[i] ^= (x >> 32) as u8 | 1;
        out.push(d);
    }
    out
}

fn run(target: &str, exts: &[&str], f: impl Fn(&[u8])) {
    for input in inputs(target, exts) {
        // The shared models are large: mutate only the small inputs.
        if input.len() <= 64 << 10 {
            for m in mutations(&input) {
                f(&m);
            }
        } else {
            f(&input);
        }
    }
}

#[test]
fn otx_reader_corpus() {
    run("otx", &["otx"], targets::otx);
}

#[test]
fn obj_loader_corpus() {
    run("obj", &["obj"], |d| targets::mesh(d, "obj"));
}

#[test]
fn ply_loader_corpus() {
    run("ply", &["ply"], |d| targets::mesh(d, "ply"));
}

#[test]
fn stl_loader_corpus() {
    run("stl", &["stl"], |d| targets::mesh(d, "stl"));
}

#[test]
fn off_loader_corpus() {
    run("off", &["off"], |d| targets::mesh(d, "off"));
}

#[test]
fn gltf_loader_corpus() {
    run("gltf", &["gltf", "glb"], |d| {
        targets::mesh(d, "gltf");
        targets::mesh(d, "glb");
    });
}

#[test]
fn paint_script_corpus() {
    run("script", &["json"], targets::script);
}
