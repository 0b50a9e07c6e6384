//! Writing outputs so that the final path only ever holds a complete file.
//!
//! Everything is written under a temporary name in the destination's own folder
//! (so the final step is a same-file-system rename, which is atomic) and renamed
//! into place when complete. A failure, or a writer dropped early, removes the
//! temporary file and leaves whatever was at the final path untouched.

use std::io::Write;
use std::path::{Path, PathBuf};

use super::{Result, VideoError};

/// Suffix of every temporary output, so stray ones (after a crash) are easy to spot.
pub(crate) const TEMP_SUFFIX: &str = ".partial";

/// Writes `bytes` to `path` through a temporary file and a rename: readers see the
/// old content or the new, never a mix or a truncated file.
///
/// A new file gets mode 0644 (on Unix); a replaced file keeps its mode. The
/// data is flushed to disk before the rename.
pub fn write_atomic(path: impl AsRef<Path>, bytes: &[u8]) -> Result<()> {
    let path = path.as_ref();
    let (dir, prefix) = temp_location(path)?;
    let mut tmp = tempfile::Builder::new()
        .prefix(&prefix)
        .suffix(TEMP_SUFFIX)
        .tempfile_in(&dir)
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
