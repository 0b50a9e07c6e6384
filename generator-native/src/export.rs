//! Text outputs of a track: the `proxypose.track/1` JSON document with the
//! run's settings and timing beside the [`TrackFile`] fields, one-row-a-frame
//! CSV, and the TUM trajectory format.
//!
//! All writers build the text in memory (a few hundred bytes a frame) and hand
//! it to [`write_atomic`](crate::video::write_atomic), so an output is either
//! complete or absent.

use std::fmt::Write as _;

use proxypose_solver::frame::FrameStatus;
use proxypose_solver::{TrackFile, TrackResult};
use serde::Serialize;

/// Header row of [`csv`].
pub const CSV_HEADER: &str =
    "index,status,suspect,faces,rms_px,tx,ty,tz,qx,qy,qz,qw,rx,ry,rz,rot_std_deg";

/// A track document plus what the run adds. Serialises as one flat object: the
/// [`TrackFile`] fields, then `generator`, `settings` and `timing` (readers of
/// `proxypose.track/1` accept extra fields).
#[derive(Debug, Serialize)]
pub struct TrackDocument<'a, S: Serialize, T: Serialize> {
    /// The standard fields.
    #[serde(flatten)]
    pub track: &'a TrackFile,
    /// Name and version of the program that wrote the file.
    pub generator: Generator,
    /// The settings the track was made with.
    pub settings: S,
    /// How long it took.
    pub timing: T,
}

/// The `generator` block of a track document.
#[derive(Debug, Clone, Serialize)]
pub struct Generator {
    /// Program name.
    pub name: &'static str,
    /// Program version.
    pub version: &'static str,
}

impl Default for Generator {
    fn default() -> Self {
        Generator {
            name: "proxypose",
            version: env!("CARGO_PKG_VERSION"),
        }
    }
}

/// The JSON text of a track document (pretty-printed, newline-terminated).
///
/// Serialised straight from the structs rather than through a
/// `serde_json::Value`, whose per-number allocations would make a long
/// video's document several times larger in memory than its text.
pub fn track_json<S: Serialize, T: Serialize>(
    track: &TrackFile,
    settings: S,
    timing: T,
) -> Result<String, serde_json::Error> {
    let doc = TrackDocument {
        track,
        generator: Generator::default(),
        settings,
        timing,
    };
    let mut s = serde_json::to_string_pretty(&doc)?;
    s.push('\n');
    Ok(s)
}

fn status_name(s: FrameStatus) -> &'static str {
    match s {
        FrameStatus::Detected => "detected",
        FrameStatus::Predicted => "predicted",
        FrameStatus::Lost => "lost",
    }
}

/// Writes `v` for a CSV cell: empty when not finite (a predicted frame's RMS).
fn cell(out: &mut String, v: f64) {
    out.push(',');
    if v.is_finite() {
        let _ = write!(out, "{v:.9}");
    }
}

/// One row a frame under [`CSV_HEADER`]: translation in scene units, the
/// rotation as a unit quaternion (x, y, z, w; w ≥ 0) and as an axis-angle
/// vector (radians), the pose mapping cube to camera coordinates.
pub fn csv(track: &TrackResult) -> String {
    let mut out = String::with_capacity(64 + 200 * track.frames.len());
    out.push_str(CSV_HEADER);
    out.push('\n');
    for f in &track.frames {
        let _ = write!(
            out,
            "{},{},{},{}",
            f.index,
            status_name(f.status),
            u8::from(f.suspect),
            f.faces.len()
        );
        cell(&mut out, f.rms_px);
        for v in f.pose.t.iter() {
            cell(&mut out, *v);
        }
        for v in f.pose.quaternion_xyzw() {
            cell(&mut out, v);
        }
        for v in f.pose.axis_angle().iter() {
            cell(&mut out, *v);
        }
        cell(&mut out, f.rot_std_deg);
        out.push('\n');
    }
    out
}

/// The TUM RGB-D trajectory format, `timestamp tx ty tz qx qy qz qw` a line,
/// with `timestamp = index / fps` seconds. The pose is the cube's in the camera
/// frame (`X_cam = R X_cube + t`), as everywhere in the project.
pub fn tum(track: &TrackResult, fps: f64) -> String {
    let mut out = String::with_capacity(40 + 120 * track.frames.len());
    out.push_str("# timestamp tx ty tz qx qy qz qw (proxypose: cube pose in the camera frame)\n");
    for f in &track.frames {
        let [qx, qy, qz, qw] = f.pose.quaternion_xyzw();
        let t = f.pose.t;
        let _ = writeln!(
            out,
            "{:.6} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9}",
            f.index as f64 / fps,
            t.x,
            t.y,
            t.z,
            qx,
            qy,
            qz,
            qw
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;
    use proxypose_solver::{Cube, Intrinsics, RgbImage, Tracker, TrackerOptions};

    fn tiny_track() -> TrackResult {
        let k = Intrinsics::from_fov_deg(256, 256, 45.0).unwrap();
        let cube = Cube::for_image(256, k.fy);
        let q = [140.0, 120.0];
        let pose = proxypose_solver::canonical_pose(&k, Vector2::new(q[0], q[1]));
        let img: RgbImage = proxypose_solver::render(
            &cube,
            &pose,
            &k,
            proxypose_solver::AntiAlias::Supersample(2),
        );
        let mut t = Tracker::new(k, cube, Some(q), TrackerOptions::default()).unwrap();
        t.push(&img.as_frame()).unwrap();
        t.push(&RgbImage::new(256, 256).as_frame()).unwrap();
        t.finish().unwrap()
    }

    #[test]
    fn csv_has_a_header_and_one_row_a_frame() {
        let r = tiny_track();
        let text = csv(&r);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3);
        let n = CSV_HEADER.split(',').count();
        for l in &lines {
            assert_eq!(l.split(',').count(), n, "{l}");
        }
        assert!(lines[1].starts_with("0,detected,0,"));
        // The second frame is black: predicted, suspect, no RMS.
        assert!(lines[2].starts_with("1,predicted,1,0,,"), "{}", lines[2]);
    }

    #[test]
    fn tum_timestamps_follow_the_frame_rate() {
        let r = tiny_track();
        let text = tum(&r, 24.0);
        let rows: Vec<Vec<f64>> = text
            .lines()
            .filter(|l| !l.starts_with('#'))
            .map(|l| l.split(' ').map(|v| v.parse().unwrap()).collect())
            .collect();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].len(), 8);
        assert!((rows[1][0] - 1.0 / 24.0).abs() < 1e-6);
        let qn: f64 = rows[0][4..].iter().map(|v| v * v).sum();
        assert!((qn - 1.0).abs() < 1e-6);
    }

    #[test]
    fn document_keeps_the_track_fields_and_adds_settings() {
        let r = tiny_track();
        let tf = TrackFile::from_result(&r);
        let text = track_json(
            &tf,
            serde_json::json!({"a": 1}),
            serde_json::json!({"ms": 2}),
        )
        .unwrap();
        let back: TrackFile = serde_json::from_str(&text).unwrap();
        back.validate().unwrap();
        assert_eq!(back.frames.len(), 2);
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["settings"]["a"], 1);
        assert_eq!(v["format"], "proxypose.track/1");
    }
}
