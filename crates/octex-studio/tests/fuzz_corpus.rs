//! The `studio_request` fuzz target (fuzz/src/lib.rs: the studio's one parser of page input)
//! on stable, over its seed corpus, whatever `scripts/fuzz.sh` found (fuzz/corpus,
//! fuzz/artifacts) and cheap deterministic mutations of each (truncations, byte flips): a
//! regression test for every input fuzzing turned up, no nightly needed.

use std::path::Path;

#[path = "../../../fuzz/src/corpus.rs"]
mod corpus;
use corpus::{files, mutations};

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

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
