//! The released annotator's points file (`points.json`):
//! `{"video_path": ..., "frame_index": 0, "groups": {"group_0": [[u, v], ...],
//! ...}}`. Each group is one rigid surface; each point a query pixel in
//! source-video pixels, in frame `frame_index`.

use std::path::Path;

use anyhow::{anyhow, bail, Result};
use serde_json::Value;

/// A points file, checked for its shape ([`PointsFile::load`]).
#[derive(Debug, Clone, PartialEq)]
pub struct PointsFile {
    /// The video the annotator was shown (informative: the command's video
    /// argument is the one used).
    pub video_path: Option<String>,
    /// The frame the points were marked in (0 when the file does not say).
    pub frame_index: usize,
    /// Groups in the file's order of names (sorted), each with its points.
    pub groups: Vec<(String, Vec<[f64; 2]>)>,
}

impl PointsFile {
    /// Reads and checks `path`: JSON with a non-empty `groups` object whose
    /// names are file-name safe and whose values are non-empty lists of
    /// `[u, v]` finite numbers, and `frame_index` a whole number ≥ 0 if
    /// present. Errors name the file and what is wrong, so that a broken
    /// file stops the run before any work.
    pub fn load(path: &Path) -> Result<PointsFile> {
        let bad = |msg: String| anyhow!("{}: {msg}", path.display());
        let text = std::fs::read_to_string(path).map_err(|e| bad(format!("cannot read ({e})")))?;
        let v: Value = serde_json::from_str(&text)
            .map_err(|e| bad(format!("not a points file: invalid JSON ({e})")))?;
        let shape = "expected {\"frame_index\": N, \"groups\": {\"group_0\": [[u, v], ...]}}";
        let obj = v
            .as_object()
            .ok_or_else(|| bad(format!("not a points file: {shape}")))?;
        let frame_index = match obj.get("frame_index") {
            None | Some(Value::Null) => 0,
            Some(f) => f
                .as_u64()
                .and_then(|n| usize::try_from(n).ok())
                .ok_or_else(|| bad(format!("frame_index {f} is not a whole number >= 0")))?,
        };
        let video_path = obj
            .get("video_path")
            .and_then(Value::as_str)
            .map(str::to_owned);
        let groups = match obj.get("groups") {
            Some(Value::Object(g)) if !g.is_empty() => g,
            _ => return Err(bad(format!("no groups ({shape})"))),
        };
        let mut out = vec![];
        for (name, pts) in groups {
            let safe = !name.is_empty()
                && name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || "_.-".contains(c))
                && !name.starts_with('.');
            if !safe {
                bail!(
                    "{}: group name {name:?}: use letters, digits, '_', '-' and '.' (it names \
                     the output files)",
                    path.display()
                );
            }
            let list = pts
                .as_array()
                .filter(|l| !l.is_empty())
                .ok_or_else(|| bad(format!("group {name:?} has no points ([[u, v], ...])")))?;
            let mut points = vec![];
            for (k, p) in list.iter().enumerate() {
                let uv = p
                    .as_array()
                    .filter(|a| a.len() == 2)
                    .and_then(|a| Some([a[0].as_f64()?, a[1].as_f64()?]))
                    .filter(|[u, v]| u.is_finite() && v.is_finite())
                    .ok_or_else(|| {
                        bad(format!(
                            "group {name:?} point {k}: {p} is not [u, v] (two numbers)"
                        ))
                    })?;
                points.push(uv);
            }
            out.push((name.clone(), points));
        }
        Ok(PointsFile {
            video_path,
            frame_index,
            groups: out,
        })
    }

    /// Checks that every point lies on a `width × height` video (pixel
    /// squares included, centres at integers).
    pub fn check(&self, path: &Path, width: u32, height: u32) -> Result<()> {
        for (name, pts) in &self.groups {
            for (k, [u, v]) in pts.iter().enumerate() {
                let inside = *u > -0.5
                    && *v > -0.5
                    && *u < f64::from(width) - 0.5
                    && *v < f64::from(height) - 0.5;
                if !inside {
                    bail!(
                        "{}: group {name:?} point {k} ({u}, {v}) is outside the {width}x{height} \
                         video",
                        path.display()
                    );
                }
            }
        }
        Ok(())
    }

    /// Every point with its output name, `GROUP-K` (K from 0 within its
    /// group), in order.
    pub fn points(&self) -> Vec<(String, [f64; 2])> {
        self.groups
            .iter()
            .flat_map(|(g, pts)| {
                pts.iter()
                    .enumerate()
                    .map(move |(k, p)| (format!("{g}-{k}"), *p))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> Result<PointsFile> {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("points.json");
        std::fs::write(&p, text).unwrap();
        PointsFile::load(&p)
    }

    #[test]
    fn reads_the_annotators_file() {
        let f = load(
            r#"{"video_path": "/x/baseball_swing.mp4", "frame_index": 0,
                "groups": {"group_0": [[651, 150], [700.5, 160]], "group_1": [[10, 20]]}}"#,
        )
        .unwrap();
        assert_eq!(f.frame_index, 0);
        assert_eq!(f.video_path.as_deref(), Some("/x/baseball_swing.mp4"));
        let names: Vec<_> = f.points().into_iter().map(|(n, _)| n).collect();
        assert_eq!(names, ["group_0-0", "group_0-1", "group_1-0"]);
        assert_eq!(f.points()[1].1, [700.5, 160.0]);
        let p = Path::new("points.json");
        f.check(p, 1280, 720).unwrap();
        let e = f.check(p, 650, 720).unwrap_err().to_string();
        assert!(
            e.contains("group \"group_0\" point 0 (651, 150) is outside the 650x720"),
            "{e}"
        );
    }

    #[test]
    fn broken_files_say_what_is_wrong() {
        for (text, needle) in [
            ("nope", "invalid JSON"),
            ("[1, 2]", "not a points file"),
            (r#"{"frame_index": 0}"#, "no groups"),
            (r#"{"groups": {}}"#, "no groups"),
            (r#"{"groups": {"g": []}}"#, "group \"g\" has no points"),
            (r#"{"groups": {"g": [[1]]}}"#, "point 0: [1] is not [u, v]"),
            (r#"{"groups": {"g": [[1, "a"]]}}"#, "is not [u, v]"),
            (r#"{"groups": {"../x": [[1, 2]]}}"#, "group name \"../x\""),
            (
                r#"{"frame_index": -1, "groups": {"g": [[1, 2]]}}"#,
                "frame_index -1",
            ),
            (
                r#"{"frame_index": 1.5, "groups": {"g": [[1, 2]]}}"#,
                "frame_index 1.5",
            ),
        ] {
            let e = load(text).unwrap_err().to_string();
            assert!(
                e.contains("points.json: ") && e.contains(needle),
                "{text}: {e}"
            );
            assert!(!e.contains('\n'), "{e}");
        }
    }
}
