//! glTF 2.0 (`.gltf` with external or embedded buffers, `.glb`).

use std::path::Path;

use super::Mesh;
use crate::error::{Error, Result};

/// Loads a glTF or GLB file.
pub(crate) fn load_gltf(path: &Path) -> Result<Mesh> {
    Err(Error::Unsupported(format!(
        "{}: glTF loading is not written yet",
        path.display()
    )))
}
