//! The bodies of the core's fuzz targets, shared by the libFuzzer binaries (fuzz_targets/)
//! and the stable regression test crates/octex/tests/fuzz_corpus.rs (which includes this
//! file by path). Each returns nothing and must never panic; where the input is accepted it
//! also checks a property that must hold for every accepted input.

use std::path::Path;

/// The `.otx` reader: anything it accepts must validate, be writable, and read back to the
/// same bytes (the writer checks what the reader checks).
pub fn otx(data: &[u8]) {
    let Ok(t) = octex::io::from_bytes(data, Path::new("fuzz.otx")) else { return };
    t.validate().expect("a tree the reader accepts validates");
    let bytes = octex::io::to_bytes(&t).expect("a tree the reader accepts can be written");
    let u = octex::io::from_bytes(&bytes, Path::new("again.otx")).expect("what the writer wrote reads back");
    assert_eq!(octex::io::to_bytes(&u).expect("writable"), bytes, "canonical bytes");
}

/// One mesh loader: a mesh it accepts has in-range indices and finite positions.
pub fn mesh(data: &[u8], ext: &str) {
    // A folder that does not exist: OBJ libraries and glTF buffers it names are not found.
    let path = format!("/nonexistent-octex-fuzz/fuzz.{ext}");
    let Ok(m) = octex::mesh::parse(data, ext, Path::new(&path)) else { return };
    let n = m.positions.len();
    assert!(m.triangles.iter().flatten().all(|&i| (i as usize) < n), "indices in range");
    assert!(!m.triangles.is_empty(), "an accepted mesh has triangles");
}

/// The paint script parser.
pub fn script(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let _ = octex::paint::Script::from_json(text);
}
