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
    /// An operating-system I/O error on `path`. The message holds the cause, so the cause is
    /// not also returned by [`std::error::Error::source`] (a chain printer such as anyhow's
    /// `{:#}` would print it twice).
    #[error("{}: {cause}", path.display())]
    Io {
        /// The file being read or written.
        path: PathBuf,
        /// The underlying error (its kind and OS error number).
        cause: std::io::Error,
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
    /// An operation would need more memory than the budget
    /// ([`memory::max_memory`](crate::memory::max_memory)) allows, or the system refused a
    /// large allocation (`budget` is `None` then). Checked before allocating.
    #[error("{what}: needs {} of memory, {}", crate::memory::human_bytes(*needed),
        match budget {
            Some(b) => format!("over the memory budget of {}", crate::memory::human_bytes(*b)),
            None => "and the system refused it (out of memory)".to_string(),
        })]
    OutOfMemory {
        /// What needed the memory (names the file or operation and the part).
        what: String,
        /// Bytes needed (at least).
        needed: u64,
        /// The budget it was over, in bytes; `None` when the allocation itself failed.
        budget: Option<u64>,
    },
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
    pub fn io(path: impl Into<PathBuf>, cause: std::io::Error) -> Self {
        Error::Io { path: path.into(), cause }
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

#[cfg(test)]
mod tests {
    use super::Error;

    /// Regression (issue 10): an I/O error printed its cause twice through a chain printer
    /// ("No such file or directory (os error 2): No such file or directory (os error 2)").
    #[test]
    fn an_io_error_prints_its_cause_once_in_a_chain() {
        let cause = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let e = Error::io("a.otx", cause);
        assert_eq!(e.to_string(), "a.otx: no such file");
        // The chain as anyhow's `{:#}` prints it: the error, then each source.
        let mut chain = vec![e.to_string()];
        let mut at: Option<&dyn std::error::Error> = std::error::Error::source(&e);
        while let Some(c) = at {
            chain.push(c.to_string());
            at = c.source();
        }
        let line = chain.join(": ");
        assert_eq!(line.matches("no such file").count(), 1, "{line}");
        let Error::Io { cause, .. } = &e else { unreachable!() };
        assert_eq!(cause.kind(), std::io::ErrorKind::NotFound);
    }
}
