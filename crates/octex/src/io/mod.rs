//! The `.otx` file: a versioned container of checksummed, zstd-compressed sections.
//! FORMAT.md documents it byte by byte.
//!
//! Saves are atomic: the bytes go to a temporary file beside the target, which is synced and
//! renamed over it, so a crash leaves either the old file or the new one. The reader checks
//! the magic, version, every checksum and every count, and never allocates more than the
//! data it has actually read and decompressed.

mod read;
#[cfg(test)]
mod read_reference;
mod write;

use std::io::Write;
use std::path::Path;

pub use read::{
    check_mesh, from_bytes, from_bytes_with_budget, load, load_for, load_with_budget, MAX_LOAD_TREE_BYTES,
    ZSTD_MAX_RATIO,
};
pub use write::to_bytes;
#[cfg(test)]
pub(crate) use write::{saves_by_slots, to_bytes_in_chunks, to_bytes_walked};

use crate::error::{Error, Result};
use crate::tree::Octex;

/// The first eight bytes of every `.otx` file (PNG-style: a high byte, the name, CR LF,
/// ^Z, LF, so that text-mode transfers and truncation to 7 bits are detected).
pub const MAGIC: [u8; 8] = *b"\x89OTX\r\n\x1a\n";
/// The format version this build writes (and the newest it reads; versions 1 and 2 are read
/// too).
pub const VERSION: u32 = 3;

/// Section tags.
pub(crate) mod tag {
    pub const META: [u8; 4] = *b"META";
    pub const CHAN: [u8; 4] = *b"CHAN";
    pub const TREE: [u8; 4] = *b"TREE";
    pub const AREA: [u8; 4] = *b"AREA";
    pub const SMPL: [u8; 4] = *b"SMPL";
    pub const TAGS: [u8; 4] = *b"TAGS";
}

/// zstd level of every section, chosen for throughput (issue 13): on the baked spider (83 MB of
/// raw sections) level 1 compresses at 390 MB/s on one core against 108 at level 3 and 51 at
/// level 6, for files 1.6% and 3.8% larger (`cargo bench -p octex --bench otx` with
/// `OCTEX_OTX_LEVELS=1,3,6`); the former levels (19 under 4 MiB, 9 above) saved at 9-18 MB/s.
pub(crate) const ZSTD_LEVEL: i32 = 1;

/// `data`, records of `width` bytes, rearranged into byte planes: byte 0 of every record,
/// then byte 1 of every record, and so on (version 2 sections; see FORMAT.md). The writer
/// builds its planes in place; tests use this.
#[cfg(test)]
pub(crate) fn to_planes(data: &[u8], width: usize) -> Vec<u8> {
    let n = data.len() / width;
    let mut out = vec![0u8; n * width];
    for (k, rec) in data.chunks_exact(width).enumerate() {
        for (j, &b) in rec.iter().enumerate() {
            out[j * n + k] = b;
        }
    }
    out
}

/// The inverse of [`to_planes`]: records of `width` bytes from byte planes.
#[cfg(test)]
pub(crate) fn from_planes(planes: &[u8], width: usize) -> Vec<u8> {
    let n = planes.len() / width;
    let mut out = vec![0u8; n * width];
    for (j, plane) in planes.chunks_exact(n.max(1)).take(width).enumerate() {
        for (k, &b) in plane.iter().enumerate() {
            out[k * width + j] = b;
        }
    }
    out
}

/// The share predicted for the last potential child of a split node: what the others leave
/// of the whole (65535), modulo 2^16 (versions 2 and 3 `AREA`).
pub(crate) fn predicted_last_share(others: impl Iterator<Item = u16>) -> u16 {
    others.fold(65535u16, |p, q| p.wrapping_sub(q))
}

/// Largest uncompressed section accepted (a tree of about a billion nodes).
pub(crate) const MAX_SECTION_BYTES: u64 = 8 << 30;

/// Reads the whole file at `path`, which must be a regular file (a symlink to one is fine),
/// refusing to read more than `max` bytes.
///
/// Devices, FIFOs, sockets and folders are refused before anything is read (a FIFO is opened
/// without blocking), so `/dev/zero` or a named pipe can neither exhaust memory nor hang the
/// caller. The size is checked from the open file's metadata, and the read itself stops at
/// `max + 1` bytes, so a file that grows while it is read is refused too.
///
/// # Errors
/// [`Error::Io`] naming `path`: when it cannot be opened or read, when it is not a regular
/// file (kind [`std::io::ErrorKind::InvalidInput`], "not a regular file (a character
/// device)"), or when it holds more than `max` bytes (kind
/// [`std::io::ErrorKind::InvalidData`], "larger than the limit of N bytes").
pub fn read_file_bounded(path: &Path, max: u64) -> Result<Vec<u8>> {
    use std::io::Read;
    let io = |e| Error::io(path, e);
    // Refuse special files before opening: opening a FIFO for reading would wait for a writer.
    let meta = std::fs::metadata(path).map_err(io)?;
    check_regular(&meta).map_err(io)?;
    let file = open_nonblocking(path).map_err(io)?;
    // Check again on the open file: the path may have been replaced in between.
    let meta = file.metadata().map_err(io)?;
    check_regular(&meta).map_err(io)?;
    if meta.len() > max {
        return Err(io(too_large(max)));
    }
    let mut out = Vec::with_capacity(meta.len() as usize);
    file.take(max.saturating_add(1)).read_to_end(&mut out).map_err(io)?;
    if out.len() as u64 > max {
        return Err(io(too_large(max)));
    }
    Ok(out)
}

/// Largest `.otx` file [`load`] reads: a tree of the default node limit fits in a small part.
pub const MAX_OTX_FILE_BYTES: u64 = 4 << 30;

fn too_large(max: u64) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidData, format!("larger than the limit of {max} bytes"))
}

/// What a file that is not a regular one is, in words ("a folder", "a named pipe", ...), for
/// error messages.
pub fn file_kind(meta: &std::fs::Metadata) -> &'static str {
    let ft = meta.file_type();
    if ft.is_file() {
        return "a regular file";
    }
    if ft.is_dir() {
        return "a folder";
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if ft.is_char_device() {
            return "a character device";
        } else if ft.is_block_device() {
            return "a block device";
        } else if ft.is_fifo() {
            return "a named pipe";
        } else if ft.is_socket() {
            return "a socket";
        }
    }
    "a special file"
}

/// `Ok` for a regular file, an [`std::io::ErrorKind::InvalidInput`] error naming the kind of
/// file otherwise.
pub(crate) fn check_regular(meta: &std::fs::Metadata) -> std::io::Result<()> {
    if meta.is_file() {
        return Ok(());
    }
    let kind = file_kind(meta);
    Err(std::io::Error::new(std::io::ErrorKind::InvalidInput, format!("not a regular file ({kind})")))
}

/// Where a save to `path` must write: `path` itself when it is missing or a regular file, the
/// file a chain of symlinks ends at otherwise (even a missing one).
///
/// # Errors
/// [`std::io::ErrorKind::InvalidInput`] when the chain ends at anything but a regular file
/// (or is longer than 40 links, like the kernel's limit).
pub fn save_target(path: &Path) -> std::io::Result<std::path::PathBuf> {
    let mut p = path.to_path_buf();
    for _ in 0..40 {
        let meta = match std::fs::symlink_metadata(&p) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(p),
            Err(e) => return Err(e),
            Ok(m) => m,
        };
        if meta.file_type().is_symlink() {
            let to = std::fs::read_link(&p)?;
            p = if to.is_absolute() { to } else { p.parent().unwrap_or(Path::new("")).join(to) };
            continue;
        }
        return check_regular(&meta).map(|()| p).map_err(|e| {
            std::io::Error::new(std::io::ErrorKind::InvalidInput, format!("{e}; refusing to replace it"))
        });
    }
    Err(std::io::Error::new(std::io::ErrorKind::InvalidInput, "too many levels of symbolic links"))
}

fn open_nonblocking(path: &Path) -> std::io::Result<std::fs::File> {
    let mut o = std::fs::OpenOptions::new();
    o.read(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        o.custom_flags(libc::O_NONBLOCK);
    }
    o.open(path)
}

/// Saves `octex` to `path` atomically (temporary file, fsync, rename).
///
/// # Errors
/// [`Error::Io`] naming the file; [`Error::InvalidParameter`] when the tree cannot be saved
/// (see [`to_bytes`]), before anything is written.
pub fn save(octex: &Octex, path: &Path) -> Result<()> {
    // The tree is checked first; then each section is built, compressed and written to the
    // file before the next is built, not through one buffer of the file.
    let file = write::encode(octex)?;
    write_atomic_with(path, |f| file.write_to(f))
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, synced, then
/// renamed over `path`, then the folder synced.
///
/// Only a regular file is replaced: a symlink is followed and its target written (so the
/// link stays a link), and a device, FIFO, socket or folder at `path` is refused, so that a
/// save to `/dev/full` or a named pipe never replaces it with a file.
///
/// # Errors
/// [`Error::Io`] naming the file; kind [`std::io::ErrorKind::InvalidInput`] when `path` is
/// not a regular file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic_with(path, |f| f.write_all(bytes))
}

/// [`write_atomic`] of what `write` writes to the temporary file.
fn write_atomic_with(path: &Path, write: impl FnOnce(&mut std::fs::File) -> std::io::Result<()>) -> Result<()> {
    let target = save_target(path).map_err(|e| Error::io(path, e))?;
    let path = target.as_path();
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
        write(&mut f)?;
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
