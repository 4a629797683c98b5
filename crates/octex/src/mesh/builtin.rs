//! Built-in procedural models.

use super::Mesh;
use crate::error::{Error, Result};

/// The built-in models: (name, one-line description).
pub const BUILTIN_MODELS: &[(&str, &str)] = &[];

/// A built-in model by name.
pub fn builtin(name: &str) -> Result<Mesh> {
    Err(Error::InvalidParameter(format!(
        "unknown built-in model {name:?}"
    )))
}

/// `builtin:NAME` or a mesh file path.
pub fn load_model(spec: &str) -> Result<Mesh> {
    match spec.strip_prefix("builtin:") {
        Some(name) => builtin(name),
        None => super::load(std::path::Path::new(spec)),
    }
}
