//! The fuzz targets' functions (fuzz/src/targets.rs, shared with the cargo-fuzz binaries)
//! run on stable over their seed corpora, the shared models, whatever `scripts/fuzz.sh` has
//! found (fuzz/corpus, fuzz/artifacts), and cheap deterministic mutations of the seeds
//! (truncations and byte flips): a regression test for every crash fixed, no nightly needed.

use std::path::Path;

#[path = "../../../fuzz/src/corpus.rs"]
mod corpus;
use corpus::{files, mutations};

#[allow(dead_code)]
#[path = "../../../fuzz/src/targets.rs"]
mod targets;

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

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
