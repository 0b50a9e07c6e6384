//! The released annotator's points file, read from disk: the solver's
//! [`proxypose_solver::points_file::PointsFile`], its errors prefixed with
//! the file's name.

use std::path::Path;

use anyhow::{anyhow, Result};
pub use proxypose_solver::points_file::PointsFile;

/// Reads and checks the points file `path` ([`PointsFile::parse`]).
pub fn load(path: &Path) -> Result<PointsFile> {
    let bad = |msg: String| anyhow!("{}: {msg}", path.display());
    let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read ({e})")))?;
    PointsFile::parse(&text).map_err(|e| bad(e.reason()))
}

/// Checks that every point of `points` (read from `path`) lies on a
/// `width × height` video.
pub fn check(points: &PointsFile, path: &Path, width: u32, height: u32) -> Result<()> {
    points
        .check(width, height)
        .map_err(|e| anyhow!("{}: {}", path.display(), e.reason()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("points.json");
        std::fs::write(&p, r#"{"groups": {"g": [[700, 10]]}}"#).unwrap();
        let f = load(&p).unwrap();
        let e = check(&f, &p, 640, 480).unwrap_err().to_string();
        assert!(e.starts_with(&format!("{}: group", p.display())), "{e}");
        std::fs::write(&p, "nope").unwrap();
        let e = load(&p).unwrap_err().to_string();
        assert!(e.contains("points.json: not a points file"), "{e}");
        let e = load(&dir.path().join("none.json")).unwrap_err().to_string();
        assert!(e.contains("none.json: cannot read"), "{e}");
    }
}
