//! Writing outputs so that the final path only ever holds a complete file.
//!
//! Everything is written under a temporary name in the destination's own folder
//! (so the final step is a same-file-system rename, which is atomic) and renamed
//! into place when complete. A failure, or a writer dropped early, removes the
//! temporary file and leaves whatever was at the final path untouched.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;

use super::{Result, VideoError};

/// Suffix of every temporary output, so stray ones (after a crash) are easy to spot.
pub(crate) const TEMP_SUFFIX: &str = ".partial";

/// Temporary outputs being written now, by registration number. A signal
/// (Ctrl-C, a cluster's SIGTERM) ends the process without running the
/// destructors that would delete them, so the handler removes them from here
/// ([`remove_partial_outputs`]).
static PARTIAL: Mutex<BTreeMap<u64, PathBuf>> = Mutex::new(BTreeMap::new());
static NEXT: AtomicU64 = AtomicU64::new(0);

/// A temporary output (file or folder) registered for removal on
/// interruption while the guard lives; dropping it (after the rename into
/// place, or with the temporary itself) takes it off the list.
#[derive(Debug)]
pub struct PartialGuard(u64);

impl PartialGuard {
    /// Makes a temporary output with `make` and registers the path `path`
    /// gives for it, both with the list locked: an interrupt then finds it
    /// registered or not yet made, never made and unlisted.
    pub fn create<T, E>(
        make: impl FnOnce() -> std::result::Result<T, E>,
        path: impl FnOnce(&T) -> PathBuf,
    ) -> std::result::Result<(T, PartialGuard), E> {
        let mut list = lock();
        let t = make()?;
        let id = NEXT.fetch_add(1, Ordering::Relaxed);
        list.insert(id, path(&t));
        Ok((t, PartialGuard(id)))
    }
}

impl Drop for PartialGuard {
    fn drop(&mut self) {
        lock().remove(&self.0);
    }
}

fn lock() -> std::sync::MutexGuard<'static, BTreeMap<u64, PathBuf>> {
    // A panic elsewhere must not stop the clean-up.
    PARTIAL.lock().unwrap_or_else(|e| e.into_inner())
}

/// Runs `step`, one that creates files inside or at a registered temporary
/// output (FFmpeg opening it, a frame written into a folder), with the list
/// locked, so that the interrupt handler never removes an output while a
/// file appears in it.
pub fn while_locked<T>(step: impl FnOnce() -> T) -> T {
    let _list = lock();
    step()
}

/// Removes every registered temporary output and returns how many were
/// there. For the interrupt handler just before the process exits: the list
/// stays locked, so no thread can start another output. Finished outputs
/// are never registered, so they stay.
pub fn remove_partial_outputs() -> usize {
    let mut list = lock();
    let mut n = 0;
    for p in std::mem::take(&mut *list).into_values() {
        let gone = if p.is_dir() {
            std::fs::remove_dir_all(&p)
        } else {
            std::fs::remove_file(&p)
        };
        n += usize::from(gone.is_ok());
    }
    std::mem::forget(list);
    n
}

/// Writes `bytes` to `path` through a temporary file and a rename: readers see the
/// old content or the new, never a mix or a truncated file.
///
/// A new file gets mode 0644 (on Unix); a replaced file keeps its mode. The
/// data is flushed to disk before the rename.
pub fn write_atomic(path: impl AsRef<Path>, bytes: &[u8]) -> Result<()> {
    let path = path.as_ref();
    let (dir, prefix) = temp_location(path)?;
    let (mut tmp, _partial) = PartialGuard::create(
        || {
            tempfile::Builder::new()
                .prefix(&prefix)
                .suffix(TEMP_SUFFIX)
                .tempfile_in(&dir)
        },
        |t| t.path().to_path_buf(),
    )
    .map_err(|e| VideoError::io(&dir, "creating a temporary file", e))?;
    tmp.write_all(bytes)
        .and_then(|()| tmp.as_file().sync_all())
        .map_err(|e| VideoError::io(path, "writing", e))?;
    publish_permissions(tmp.path(), path, false)?;
    tmp.persist(path)
        .map_err(|e| VideoError::io(path, "renaming the temporary file into place", e.error))?;
    sync_dir(&dir);
    Ok(())
}

/// The folder a temporary file for `path` goes in, and the name prefix to give it.
pub(crate) fn temp_location(path: &Path) -> Result<(PathBuf, String)> {
    let Some(name) = path.file_name() else {
        return Err(VideoError::Unsupported {
            path: path.to_path_buf(),
            reason: "the output path does not end in a file name".into(),
        });
    };
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    match std::fs::metadata(&dir) {
        Ok(m) if m.is_dir() => {}
        Ok(_) => {
            return Err(VideoError::Unsupported {
                path: dir,
                reason: "the output's parent is not a folder".into(),
            })
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(VideoError::NotFound { path: dir });
        }
        Err(e) => return Err(VideoError::io(&dir, "reading the output folder", e)),
    }
    Ok((dir, format!(".{}.", name.to_string_lossy())))
}

/// Gives a finished temporary output the permissions a normally created one
/// would have: tempfile makes files 0600 and folders 0700, which would hide
/// results from other users.
pub(crate) fn publish_permissions(temp: &Path, final_path: &Path, is_dir: bool) -> Result<()> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = match std::fs::metadata(final_path) {
            Ok(m) if m.is_dir() == is_dir => m.permissions().mode() & 0o7777,
            _ if is_dir => 0o755,
            _ => 0o644,
        };
        std::fs::set_permissions(temp, std::fs::Permissions::from_mode(mode))
            .map_err(|e| VideoError::io(temp, "setting permissions", e))?;
    }
    #[cfg(not(unix))]
    let _ = (temp, final_path, is_dir);
    Ok(())
}

/// Makes a rename durable. Best effort: some file systems refuse to sync a folder,
/// and the rename itself has already succeeded.
pub(crate) fn sync_dir(dir: &Path) {
    if let Ok(f) = std::fs::File::open(dir) {
        let _ = f.sync_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_and_replaces_without_leftovers() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("track.json");
        write_atomic(&out, b"{\"a\":1}").unwrap();
        write_atomic(&out, b"{}").unwrap();
        assert_eq!(std::fs::read(&out).unwrap(), b"{}");
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1, "temporary files left behind");
    }

    #[test]
    fn missing_parent_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("nope").join("x.csv");
        let err = write_atomic(&out, b"1").unwrap_err();
        assert!(err.to_string().contains("nope"), "{err}");
    }

    #[test]
    fn a_folder_in_the_way_fails_cleanly() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("x.json");
        std::fs::create_dir(&out).unwrap();
        let err = write_atomic(&out, b"1").unwrap_err();
        assert!(err.to_string().contains("x.json"), "{err}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
