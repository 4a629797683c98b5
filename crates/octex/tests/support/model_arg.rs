//! The model an example paints on: the path given on its command line, else the shared
//! scanned bunny.

use octex::{mesh, Mesh};

/// Loads `arg` (a mesh file), or `../shared/models/bunny.off` without one; panics with the
/// path and the error when it does not load (examples only).
pub fn load_model(arg: Option<&String>) -> Mesh {
    let model = arg
        .cloned()
        .unwrap_or_else(|| concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/models/bunny.off").to_string());
    mesh::load(std::path::Path::new(&model)).unwrap_or_else(|e| panic!("{model}: {e}"))
}
