//! [`Staging`]: the files of one export, written under temporary names and renamed into
//! place together at the end, so that a failed export leaves nothing behind.

use std::io::Write;
use std::path::{Path, PathBuf};

use super::WrittenFile;
use crate::error::{Error, Result};

/// Files being written: each lives under a hidden temporary name beside its target until
/// [`Staging::commit`] renames them all. Dropping a `Staging` that was not committed
/// removes the temporary files (and the folder it created, if empty).
#[derive(Debug, Default)]
pub struct Staging {
    staged: Vec<(PathBuf, PathBuf, u64)>,
    created_dir: Option<PathBuf>,
    committed: bool,
}

impl Staging {
    /// A staging area for files in existing folders.
    pub fn new() -> Staging {
        Staging::default()
    }

    /// A staging area for files in `dir`, created (with its parents) when missing; a folder
    /// it created is removed again if the export fails.
    ///
    /// # Errors
    /// [`Error::Io`] naming the folder.
    pub fn in_dir(dir: &Path) -> Result<Staging> {
        let mut s = Staging::new();
        if !dir.is_dir() {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
            s.created_dir = Some(dir.to_path_buf());
        }
        Ok(s)
    }

    /// Writes `bytes` to a temporary file beside `path` (synced to disk).
    ///
    /// # Errors
    /// [`Error::Io`] naming `path`.
    pub fn add(&mut self, path: &Path, bytes: &[u8]) -> Result<()> {
        // As io::write_atomic: replace regular files only, and write through symlinks.
        let target = crate::io::save_target(path).map_err(|e| Error::io(path, e))?;
        let path = target.as_path();
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let name =
            path.file_name().ok_or_else(|| Error::InvalidParameter(format!("{}: not a file name", path.display())))?;
        static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let tmp = dir.join(format!(".{}.tmp{}.{n}", name.to_string_lossy(), std::process::id()));
        let result = (|| {
            let mut f = std::fs::File::create(&tmp)?;
            f.write_all(bytes)?;
            f.sync_all()
        })();
        if let Err(e) = result {
            let _ = std::fs::remove_file(&tmp);
            return Err(Error::io(path, e));
        }
        self.staged.push((tmp, path.to_path_buf(), bytes.len() as u64));
        Ok(())
    }

    /// Renames every staged file into place and syncs their folders.
    ///
    /// # Errors
    /// [`Error::Io`] naming the file that could not be renamed; files not yet renamed are
    /// removed.
    pub fn commit(mut self) -> Result<Vec<WrittenFile>> {
        let mut out = Vec::new();
        let staged = std::mem::take(&mut self.staged);
        for (i, (tmp, path, bytes)) in staged.iter().enumerate() {
            if let Err(e) = std::fs::rename(tmp, path) {
                for (t, _, _) in &staged[i..] {
                    let _ = std::fs::remove_file(t);
                }
                // Files already renamed are complete; the folder stays.
                self.created_dir = None;
                return Err(Error::io(path, e));
            }
            out.push(WrittenFile { path: path.clone(), bytes: *bytes });
        }
        let mut dirs: Vec<PathBuf> = out.iter().filter_map(|f| f.path.parent().map(Path::to_path_buf)).collect();
        dirs.dedup();
        for d in dirs {
            let d = if d.as_os_str().is_empty() { PathBuf::from(".") } else { d };
            if let Ok(f) = std::fs::File::open(&d) {
                let _ = f.sync_all();
            }
        }
        self.committed = true;
        Ok(out)
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if self.committed {
            return;
        }
        for (tmp, _, _) in &self.staged {
            let _ = std::fs::remove_file(tmp);
        }
        if let Some(d) = &self.created_dir {
            // Only if empty: never remove what someone else put there meanwhile.
            let _ = std::fs::remove_dir(d);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nothing_is_left_when_not_committed() {
        let dir = tempfile::tempdir().unwrap();
        let sub = dir.path().join("new");
        {
            let mut s = Staging::in_dir(&sub).unwrap();
            s.add(&sub.join("a.png"), b"abc").unwrap();
            assert!(std::fs::read_dir(&sub).unwrap().count() == 1, "one temporary file");
        }
        assert!(!sub.exists(), "the folder it made is gone");
        let mut s = Staging::in_dir(&sub).unwrap();
        s.add(&sub.join("a.png"), b"abc").unwrap();
        s.add(&sub.join("b.png"), b"de").unwrap();
        let files = s.commit().unwrap();
        assert_eq!(files.len(), 2);
        let names: Vec<String> =
            std::fs::read_dir(&sub).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        assert_eq!(names.len(), 2, "{names:?}");
        assert_eq!(std::fs::read(sub.join("b.png")).unwrap(), b"de");
    }
}
