//! The `studio_request` fuzz target (fuzz/src/lib.rs: the studio's one parser of page input)
//! on stable, over its seed corpus, whatever `scripts/fuzz.sh` found (fuzz/corpus,
//! fuzz/artifacts) and cheap deterministic mutations of each (truncations, byte flips): a
//! regression test for every input fuzzing turned up, no nightly needed.

use std::path::{Path, PathBuf};

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

/// Files of `dir` (not recursive), smallest first; none when it does not exist.
fn files(dir: &Path) -> Vec<PathBuf> {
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
fn mutations(data: &[u8]) -> Vec<Vec<u8>> {
    let mut out = vec![data.to_vec()];
    for k in 0..16 {
        out.push(data[..data.len() * k / 16].to_vec());
    }
    let mut x = 0x2545_f491_4f6c_dd1du64 ^ data.len() as u64;
    for _ in 0..48 {
        if data.is_empty() {
            break;
        }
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

/// What the fuzz target does with one input: parse it, never panicking.
fn studio_request(data: &[u8]) -> Option<Result<octex_studio::server::PageRequest, String>> {
    let text = std::str::from_utf8(data).ok()?;
    Some(octex_studio::server::parse_request(text))
}

#[test]
fn studio_request_corpus() {
    let root = Path::new(ROOT);
    let seeds = files(&root.join("fuzz/seeds/studio_request"));
    assert!(seeds.len() >= 5, "fuzz/seeds/studio_request holds the seed corpus");
    // The seeds are messages the page sends: every one parses.
    for p in &seeds {
        let data = std::fs::read(p).unwrap();
        if let Some(Err(e)) = studio_request(&data) {
            panic!("{}: a seed message is refused: {e}", p.display());
        }
    }
    let mut all = seeds;
    all.extend(files(&root.join("fuzz/corpus/studio_request")).into_iter().take(2000));
    all.extend(files(&root.join("fuzz/artifacts/studio_request")));
    let mut refused = 0usize;
    let mut runs = 0usize;
    for p in &all {
        let data = std::fs::read(p).unwrap();
        for m in mutations(&data) {
            runs += 1;
            if let Some(Err(e)) = studio_request(&m) {
                // One line, prefixed: what the server sends back to the page.
                assert!(!e.contains('\n') && !e.is_empty(), "{}: {e:?}", p.display());
                refused += 1;
            }
        }
    }
    assert!(refused > 0 && refused < runs, "mutations both parse and fail: {refused} of {runs}");
}
