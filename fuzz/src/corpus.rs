//! Corpus helpers for the stable regression tests that run the fuzz targets' bodies
//! (crates/octex/tests/fuzz_corpus.rs, crates/octex-studio/tests/fuzz_corpus.rs include this
//! file by path): the files of a corpus folder and cheap deterministic mutations of an input.

use std::path::{Path, PathBuf};

/// Files of `dir` (not recursive, `.log` files left out), smallest first; none when it does
/// not exist.
pub fn files(dir: &Path) -> Vec<PathBuf> {
    let Ok(rd) = std::fs::read_dir(dir) else { return Vec::new() };
    let mut v: Vec<(u64, PathBuf)> = rd
        .filter_map(|e| e.ok())
        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
        .filter(|e| e.path().extension().is_none_or(|x| x != "log"))
        .map(|e| (e.metadata().map_or(0, |m| m.len()), e.path()))
        .collect();
    v.sort();
    v.into_iter().map(|(_, p)| p).collect()
}

/// The input, some truncations of it, and some single-byte flips (xorshift positions).
pub fn mutations(data: &[u8]) -> Vec<Vec<u8>> {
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
