//! The `.otx` file: a versioned container of checksummed, zstd-compressed sections.
//! FORMAT.md documents it byte by byte.
//!
//! Saves are atomic: the bytes go to a temporary file beside the target, which is synced and
//! renamed over it, so a crash leaves either the old file or the new one. The reader checks
//! the magic, version, every checksum and every count, and never allocates more than the
//! data it has actually read and decompressed.

mod read;
mod write;

use std::io::Write;
use std::path::Path;

pub use read::{check_mesh, from_bytes, load, load_for};
pub use write::to_bytes;

use crate::error::{Error, Result};
use crate::tree::Octex;

/// The first eight bytes of every `.otx` file (PNG-style: a high byte, the name, CR LF,
/// ^Z, LF, so that text-mode transfers and truncation to 7 bits are detected).
pub const MAGIC: [u8; 8] = *b"\x89OTX\r\n\x1a\n";
/// The format version this build writes (and the newest it reads).
pub const VERSION: u32 = 1;

/// Section tags.
pub(crate) mod tag {
    pub const META: [u8; 4] = *b"META";
    pub const CHAN: [u8; 4] = *b"CHAN";
    pub const TREE: [u8; 4] = *b"TREE";
    pub const AREA: [u8; 4] = *b"AREA";
    pub const SMPL: [u8; 4] = *b"SMPL";
    pub const TAGS: [u8; 4] = *b"TAGS";
}

/// zstd level for sections under [`ZSTD_SMALL`] bytes: the best ratio, still fast at that size.
pub(crate) const ZSTD_LEVEL_SMALL: i32 = 19;
/// zstd level for larger sections: 19 would take seconds per save (the studio autosaves);
/// 9 stays within about 5% of its size for this data.
pub(crate) const ZSTD_LEVEL: i32 = 9;
/// Section size below which [`ZSTD_LEVEL_SMALL`] is used.
pub(crate) const ZSTD_SMALL: usize = 4 << 20;

/// Largest uncompressed section accepted (a tree of about a billion nodes).
pub(crate) const MAX_SECTION_BYTES: u64 = 8 << 30;

/// Saves `octex` to `path` atomically (temporary file, fsync, rename).
///
/// # Errors
/// [`Error::Io`] naming the file.
pub fn save(octex: &Octex, path: &Path) -> Result<()> {
    let bytes = to_bytes(octex);
    write_atomic(path, &bytes)
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, synced, then
/// renamed over `path`, then the folder synced.
///
/// # Errors
/// [`Error::Io`] naming the file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    let name =
        path.file_name().ok_or_else(|| Error::InvalidParameter(format!("{}: not a file name", path.display())))?;
    // Unique per call, so that two saves of one file at once (a studio autosave and a final
    // save, say) never write the same temporary file.
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = dir.join(format!(".{}.tmp{}.{n}", name.to_string_lossy(), std::process::id()));
    let io = |e| Error::io(path, e);
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&tmp, path)?;
        // Make the rename itself durable.
        if let Ok(d) = std::fs::File::open(&dir) {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(io)
}

#[cfg(test)]
mod tests;
