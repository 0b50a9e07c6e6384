//! The released annotator's points file (`points.json`):
//! `{"video_path": ..., "frame_index": 0, "groups": {"group_0": [[u, v], ...],
//! ...}}`. Each group is one rigid surface; each point a query pixel in
//! source-video pixels, in frame `frame_index`.

use serde_json::{json, Map, Value};

use crate::error::SolveError;

type Result<T> = std::result::Result<T, SolveError>;

fn bad(msg: String) -> SolveError {
    SolveError::InvalidInput(msg)
}

/// A points file, checked for its shape ([`PointsFile::parse`]).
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
    /// Parses and checks a points file's text: JSON with a non-empty
    /// `groups` object whose names are file-name safe and whose values are
    /// non-empty lists of `[u, v]` finite numbers, and `frame_index` a whole
    /// number ≥ 0 if present. Errors say what is wrong (the shells prefix
    /// the file's name), so that a broken file stops a run before any work.
    pub fn parse(text: &str) -> Result<PointsFile> {
        let v: Value = serde_json::from_str(text)
            .map_err(|e| bad(format!("not a points file: invalid JSON ({e})")))?;
        Self::from_value(&v)
    }

    /// [`PointsFile::parse`] of a document already parsed (the page's
    /// `JSON.parse`, which keeps a second JSON parser out of the wasm
    /// module).
    pub fn from_value(v: &Value) -> Result<PointsFile> {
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
                return Err(bad(format!(
                    "group name {name:?}: use letters, digits, '_', '-' and '.' (it names the \
                     output files)"
                )));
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
    pub fn check(&self, width: u32, height: u32) -> Result<()> {
        for (name, pts) in &self.groups {
            for (k, [u, v]) in pts.iter().enumerate() {
                let inside = *u > -0.5
                    && *v > -0.5
                    && *u < f64::from(width) - 0.5
                    && *v < f64::from(height) - 0.5;
                if !inside {
                    return Err(bad(format!(
                        "group {name:?} point {k} ({u}, {v}) is outside the {width}x{height} video"
                    )));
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

    /// The file's text as the annotator writes it: `video_path` (when
    /// known), `frame_index` and `groups`, pretty-printed, a newline at the
    /// end. [`PointsFile::parse`] reads it back to the same value.
    pub fn to_json(&self) -> String {
        let mut groups = Map::new();
        // Whole pixels are written as integers, as the annotator (OpenCV
        // mouse events) writes them.
        let number = |x: f64| {
            if x.fract() == 0.0 && x.abs() < 9.0e15 {
                json!(x as i64)
            } else {
                json!(x)
            }
        };
        for (name, pts) in &self.groups {
            let list: Vec<Value> = pts
                .iter()
                .map(|[u, v]| Value::Array(vec![number(*u), number(*v)]))
                .collect();
            groups.insert(name.clone(), Value::Array(list));
        }
        let mut doc = Map::new();
        if let Some(v) = &self.video_path {
            doc.insert("video_path".into(), json!(v));
        }
        doc.insert("frame_index".into(), json!(self.frame_index));
        doc.insert("groups".into(), Value::Object(groups));
        let mut text = serde_json::to_string_pretty(&Value::Object(doc))
            .expect("a map of strings and numbers serialises");
        text.push('\n');
        text
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> Result<PointsFile> {
        PointsFile::parse(text)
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
        f.check(1280, 720).unwrap();
        let e = f.check(650, 720).unwrap_err().reason();
        assert_eq!(PointsFile::parse(&f.to_json()).unwrap(), f);
        assert!(f.to_json().contains("651,\n"), "{}", f.to_json());
        assert!(f.to_json().contains("700.5,"), "{}", f.to_json());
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
            let e = load(text).unwrap_err().reason();
            assert!(e.contains(needle), "{text}: {e}");
            assert!(!e.contains('\n'), "{e}");
        }
    }
}
