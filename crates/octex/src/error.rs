//! The one error type of the core crate.

use std::path::PathBuf;

/// Everything that can go wrong in the core library.
///
/// Variants are split by concern so that callers (the CLI, the Python bindings, the studio)
/// can map each to their own reporting. Every message names what it is about (a file, a
/// field, a limit) so that a one-line report is enough for a user.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// An operating-system I/O error on `path`.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file being read or written.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A malformed `.otx` (or other binary) file: `offset` is the byte where it went wrong.
    #[error("{}: byte {offset}: {reason}", path.display())]
    Format {
        /// The file being read (may be empty for in-memory data).
        path: PathBuf,
        /// Byte offset in the file.
        offset: u64,
        /// What was wrong.
        reason: String,
    },
    /// A malformed mesh file; `line` is 0 when the format has no lines (binary files).
    #[error("{}{}: {reason}", path.display(), if *line > 0 { format!(":{line}") } else { String::new() })]
    Mesh {
        /// The mesh file.
        path: PathBuf,
        /// 1-based line number, or 0.
        line: usize,
        /// What was wrong.
        reason: String,
    },
    /// An image (texture) that could not be read.
    #[error("{}: {reason}", path.display())]
    Image {
        /// The image file.
        path: PathBuf,
        /// What was wrong.
        reason: String,
    },
    /// A parameter outside its valid range, or an inconsistent combination.
    #[error("invalid parameter: {0}")]
    InvalidParameter(String),
    /// A configured limit (node count, depth, size) was reached.
    #[error("limit reached: {0}")]
    Limits(String),
    /// A feature or file variant this build does not support.
    #[error("unsupported: {0}")]
    Unsupported(String),
    /// The octex was made for another mesh (fingerprints differ).
    #[error("the octex was made for another mesh (fingerprint {expected:016x}, this mesh has {found:016x}); use --force to apply it anyway")]
    MeshMismatch {
        /// The fingerprint stored in the octex.
        expected: u64,
        /// The fingerprint of the mesh given.
        found: u64,
    },
}

/// The result type of the core crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// Builds an [`Error::Io`] for `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io { path: path.into(), source }
    }

    /// Builds an [`Error::Mesh`].
    pub fn mesh(path: impl Into<PathBuf>, line: usize, reason: impl Into<String>) -> Self {
        Error::Mesh { path: path.into(), line, reason: reason.into() }
    }

    /// Builds an [`Error::Format`].
    pub fn format(path: impl Into<PathBuf>, offset: u64, reason: impl Into<String>) -> Self {
        Error::Format { path: path.into(), offset, reason: reason.into() }
    }
}
