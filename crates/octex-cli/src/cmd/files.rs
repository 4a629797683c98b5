//! Files the CLI reads and writes: inputs must be regular files (a symlink to one is fine)
//! and are read with a size bound; outputs may replace only a regular file, and a symlink
//! output is written through to its target.
//!
//! The core checks its own readers (`octex::io::load` and friends); the CLI checks every path
//! before handing it over, so that `/dev/zero`, a FIFO or a folder is one clear error line
//! whichever reader would have opened it.

use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use anyhow::bail;

/// Largest camera or other small JSON file read by the CLI (bytes).
pub const MAX_JSON_BYTES: u64 = 16 << 20;

/// Longest line of a points file (bytes): a line holds at most six numbers.
pub const MAX_POINTS_LINE: usize = 4096;

/// Checks that `path` is a regular file (following symlinks).
///
/// # Errors
/// `<path>: <io error>` when it cannot be examined, `<path>: not a regular file (...)` when
/// it is a device, FIFO, socket or folder.
pub fn check_input(path: &Path) -> anyhow::Result<()> {
    let meta = std::fs::metadata(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    if !meta.is_file() {
        bail!("{}: not a regular file ({})", path.display(), octex::io::file_kind(&meta));
    }
    Ok(())
}

/// Opens a regular file for reading (checked before opening, so a FIFO never blocks, and
/// again on the open handle).
///
/// # Errors
/// As [`check_input`].
pub fn open_input(path: &Path) -> anyhow::Result<File> {
    check_input(path)?;
    let f = File::open(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let meta = f.metadata().map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    if !meta.is_file() {
        bail!("{}: not a regular file ({})", path.display(), octex::io::file_kind(&meta));
    }
    Ok(f)
}

/// Reads a regular file of at most `max` bytes as UTF-8 text.
///
/// # Errors
/// As [`check_input`]; `<path>: larger than the limit of N bytes`; not UTF-8.
pub fn read_text_bounded(path: &Path, max: u64) -> anyhow::Result<String> {
    let f = open_input(path)?;
    let len = f.metadata().map(|m| m.len()).unwrap_or(0);
    if len > max {
        bail!("{}: larger than the limit of {max} bytes ({len} bytes)", path.display());
    }
    let mut bytes = Vec::with_capacity(len as usize);
    // The file may grow while it is read: stop one byte past the limit.
    f.take(max + 1).read_to_end(&mut bytes).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    if bytes.len() as u64 > max {
        bail!("{}: larger than the limit of {max} bytes", path.display());
    }
    String::from_utf8(bytes).map_err(|_| anyhow::anyhow!("{}: not UTF-8 text", path.display()))
}

/// The file an output path names: a symlink is followed to its target (so the target is
/// replaced, not the link); an existing target that is not a regular file (a device, FIFO or
/// folder) is refused, so that a save never replaces one.
///
/// # Errors
/// `<path>: exists and is not a regular file (...)`, or a symlink loop.
pub fn resolve_output(path: &Path) -> anyhow::Result<PathBuf> {
    let mut p = path.to_path_buf();
    for _ in 0..40 {
        match std::fs::symlink_metadata(&p) {
            Ok(meta) if meta.file_type().is_symlink() => {
                let target = std::fs::read_link(&p).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
                p = match p.parent() {
                    Some(dir) if target.is_relative() => dir.join(target),
                    _ => target,
                };
            }
            Ok(meta) if meta.is_file() => return Ok(p),
            Ok(meta) => {
                bail!(
                    "{}: exists and is not a regular file ({}); not replaced",
                    path.display(),
                    octex::io::file_kind(&meta)
                )
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(p),
            Err(e) => bail!("{}: {e}", path.display()),
        }
    }
    bail!("{}: too many levels of symbolic links", path.display())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_and_folders_are_not_inputs() {
        let dir = tempfile::tempdir().unwrap();
        let e = check_input(dir.path()).unwrap_err().to_string();
        assert!(e.contains("not a regular file"), "{e}");
        let e = read_text_bounded(Path::new("/dev/zero"), 100).unwrap_err().to_string();
        assert!(e.contains("not a regular file"), "{e}");
    }

    #[test]
    fn size_bound_is_enforced() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("a.json");
        std::fs::write(&f, vec![b' '; 101]).unwrap();
        assert!(read_text_bounded(&f, 100).is_err());
        assert_eq!(read_text_bounded(&f, 101).unwrap().len(), 101);
    }

    #[test]
    fn symlink_outputs_resolve_to_their_target() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("t.otx");
        let link = dir.path().join("l.otx");
        std::os::unix::fs::symlink("t.otx", &link).unwrap();
        // Dangling: the target does not exist yet, and is where the save goes.
        assert_eq!(resolve_output(&link).unwrap(), target);
        std::fs::write(&target, b"x").unwrap();
        assert_eq!(resolve_output(&link).unwrap(), target);
        assert!(resolve_output(dir.path()).is_err());
        assert!(resolve_output(Path::new("/dev/null")).is_err());
    }
}
