//! The text files of a track: the `proxypose.track/1` JSON document, one row
//! a frame of CSV, and the TUM trajectory format. Every shell writes them
//! with these functions from the same [`TrackFile`], so that the command line
//! and the page give byte-identical files for the same track.
//!
//! Each writer returns the whole text (a few hundred bytes a frame); writing
//! it to a file (atomically, on the command line) is the caller's.

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use crate::error::SolveError;
use crate::frame::FrameStatus;
use crate::session::TrackSettings;
use crate::track_file::TrackFile;

/// Header row of [`track_csv`]: the columns, in order.
///
/// - `index`: 0-based frame index.
/// - `status`: `detected` (posed from the frame's faces) or `predicted`
///   (constant-velocity prediction, no usable face).
/// - `suspect`: 1 when the pose should not be trusted, else 0.
/// - `faces`: faces used.
/// - `rms_px`: reprojection RMS of the used corners, px (empty when predicted).
/// - `tx, ty, tz`: translation, scene units (frame 1's cube centre at depth 1).
/// - `qx, qy, qz, qw`: the rotation as a unit quaternion, `qw ≥ 0`.
/// - `rx, ry, rz`: the rotation as an axis-angle vector, radians.
/// - `rot_std_deg`: 1-σ rotation uncertainty, degrees (empty when unknown).
///
/// The pose maps cube to camera coordinates (`X_cam = R X_cube + t`, OpenCV
/// camera), as everywhere in the project. Numbers have 9 decimals.
pub const CSV_HEADER: &str =
    "index,status,suspect,faces,rms_px,tx,ty,tz,qx,qy,qz,qw,rx,ry,rz,rot_std_deg";

/// First line of [`track_tum`].
pub const TUM_HEADER: &str =
    "# timestamp tx ty tz qx qy qz qw (proxypose: cube pose in the camera frame)";

/// Name and version written into every track document's `generator` block.
pub const GENERATOR_NAME: &str = "proxypose";

/// The `generator` block of a track document: what wrote the file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Generator {
    /// Program name, [`GENERATOR_NAME`].
    pub name: String,
    /// Version of the solver that wrote it (the workspace's one version).
    pub version: String,
}

impl Default for Generator {
    fn default() -> Self {
        Generator {
            name: GENERATOR_NAME.into(),
            version: env!("CARGO_PKG_VERSION").into(),
        }
    }
}

/// A track document as written: the [`TrackFile`] fields, then `generator`
/// and (when known) `settings`. Nothing that varies from run to run (times,
/// paths) goes in, so the same track gives the same bytes.
#[derive(Debug, Serialize)]
struct TrackDocument<'a> {
    #[serde(flatten)]
    track: &'a TrackFile,
    generator: Generator,
    #[serde(skip_serializing_if = "Option::is_none")]
    settings: Option<TrackSettings>,
}

/// The JSON text of a track document: pretty-printed (two-space indent),
/// newline-terminated; `settings` ([`TrackSettings::normalized`] is written)
/// are the ones the track was made with, `None` where they are not known
/// (e.g. a converted track). A bundled track ([`TrackFile::bundle`] set) is
/// written without them: its poses come from several runs, whose settings
/// may differ, and its `bundle` block holds the adjustment's.
///
/// Serialised straight from the structs, not through a `serde_json::Value`,
/// whose per-number allocations would make a long video's document several
/// times larger in memory than its text.
pub fn track_json(
    track: &TrackFile,
    settings: Option<&TrackSettings>,
) -> Result<String, SolveError> {
    let doc = TrackDocument {
        track,
        generator: Generator::default(),
        settings: settings
            .filter(|_| track.bundle.is_none())
            .map(TrackSettings::normalized),
    };
    let mut s = serde_json::to_string_pretty(&doc)
        .map_err(|e| SolveError::InvalidInput(format!("cannot write the track as JSON: {e}")))?;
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

/// Writes `,v` for a CSV cell, `v` with 9 decimals; just `,` when `v` is
/// unknown or not finite.
fn cell(out: &mut String, v: Option<f64>) {
    out.push(',');
    if let Some(v) = v.filter(|v| v.is_finite()) {
        let _ = write!(out, "{v:.9}");
    }
}

/// One row a frame under [`CSV_HEADER`] (whose documentation lists the
/// columns), `\n` line ends.
pub fn track_csv(track: &TrackFile) -> String {
    let mut out = String::with_capacity(CSV_HEADER.len() + 1 + 200 * track.frames.len());
    out.push_str(CSV_HEADER);
    out.push('\n');
    for f in &track.frames {
        let pose = f.pose();
        let _ = write!(
            out,
            "{},{},{},{}",
            f.index,
            status_name(f.status),
            u8::from(f.suspect),
            f.faces
        );
        cell(&mut out, f.rms_px);
        for v in pose.t.iter() {
            cell(&mut out, Some(*v));
        }
        for v in pose.quaternion_xyzw() {
            cell(&mut out, Some(v));
        }
        for v in pose.axis_angle().iter() {
            cell(&mut out, Some(*v));
        }
        cell(&mut out, f.rot_std_deg);
        out.push('\n');
    }
    out
}

/// The TUM RGB-D trajectory format that trajectory tools read (`evo_traj
/// tum`): [`TUM_HEADER`], then `timestamp tx ty tz qx qy qz qw` a frame,
/// timestamps in seconds with 6 decimals ([`FrameRate::timestamp`]), the
/// rest with 9. The pose is the cube's in the camera frame.
pub fn track_tum(track: &TrackFile, fps: FrameRate) -> String {
    let mut out = String::with_capacity(TUM_HEADER.len() + 1 + 120 * track.frames.len());
    out.push_str(TUM_HEADER);
    out.push('\n');
    for f in &track.frames {
        let pose = f.pose();
        let [qx, qy, qz, qw] = pose.quaternion_xyzw();
        let t = pose.t;
        let _ = writeln!(
            out,
            "{:.6} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9}",
            fps.timestamp(f.index),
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

/// A frame rate as an exact fraction, frames per second `num / den`: what a
/// track's timestamps are computed from.
///
/// Shells estimate the rate differently (FFmpeg's `avg_frame_rate` on the
/// command line, mediabunny's `averagePacketRate` = packets / span in the
/// page), and both give a float near the stream's nominal rate.
/// [`FrameRate::from_estimate`] maps every estimate to one fraction by one
/// rule, so that equal videos get equal timestamps from every shell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FrameRate {
    /// Frames…
    pub num: u32,
    /// …per this many seconds.
    pub den: u32,
}

/// Relative distance within which an estimate is taken to be a nominal rate
/// (see [`FrameRate::from_estimate`]): a tenth of the 0.1 % between an
/// integer rate and its NTSC neighbour (`30` and `30000/1001`), far above
/// the float rounding of a rate computed from a container's timestamps.
pub const FPS_SNAP_RTOL: f64 = 1e-4;

/// Highest frame rate accepted, frames per second.
pub const MAX_FPS: f64 = 1000.0;

impl FrameRate {
    /// 24 fps: the rate assumed where the input does not tell (a frame folder).
    pub const DEFAULT: FrameRate = FrameRate { num: 24, den: 1 };

    /// The one fraction for a rate estimate, frames per second. The rule:
    ///
    /// 1. `None` unless the estimate is finite, positive and at most
    ///    [`MAX_FPS`] (the caller then uses [`FrameRate::DEFAULT`]);
    /// 2. within [`FPS_SNAP_RTOL`] of an integer `N` → `N/1`;
    /// 3. else within it of an NTSC rate `N·1000/1001` → `N·1000/1001`
    ///    (23.976, 29.97, 59.94, ...);
    /// 4. else the estimate rounded to 1/1000 fps, as a reduced fraction.
    ///
    /// Why: a nominal-rate video's estimates agree only to rounding, and the
    /// nominal rate is what the file means; an irregular rate is kept to a
    /// precision both estimates share.
    pub fn from_estimate(fps: f64) -> Option<FrameRate> {
        if !(fps.is_finite() && fps > 0.0 && fps <= MAX_FPS) {
            return None;
        }
        let near = |nominal: f64| (fps - nominal).abs() <= FPS_SNAP_RTOL * nominal;
        let n = fps.round();
        if n >= 1.0 && near(n) {
            return Some(FrameRate {
                num: n as u32,
                den: 1,
            });
        }
        let ntsc = (fps * 1.001).round();
        if ntsc >= 1.0 && near(ntsc * 1000.0 / 1001.0) {
            return Some(FrameRate::reduced(ntsc as u32 * 1000, 1001));
        }
        let milli = (fps * 1000.0).round().max(1.0);
        Some(FrameRate::reduced(milli as u32, 1000))
    }

    /// [`FrameRate::from_estimate`], or [`FrameRate::DEFAULT`] where there is
    /// no usable estimate.
    pub fn from_estimate_or_default(fps: Option<f64>) -> FrameRate {
        fps.and_then(FrameRate::from_estimate)
            .unwrap_or(FrameRate::DEFAULT)
    }

    fn reduced(num: u32, den: u32) -> FrameRate {
        let (mut a, mut b) = (num, den);
        while b != 0 {
            (a, b) = (b, a % b);
        }
        FrameRate {
            num: num / a,
            den: den / a,
        }
    }

    /// Frames per second.
    pub fn fps(&self) -> f64 {
        f64::from(self.num) / f64::from(self.den)
    }

    /// Time of frame `index`, seconds: `index · den / num`, computed in that
    /// order in f64 so that every shell gets the same number.
    pub fn timestamp(&self, index: usize) -> f64 {
        index as f64 * f64::from(self.den) / f64::from(self.num)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{CameraSpec, Intrinsics};
    use crate::canonical::canonical_pose;
    use crate::cube::Cube;
    use crate::image::RgbImage;
    use crate::render::{render, AntiAlias};
    use crate::session::TrackSession;
    use nalgebra::Vector2;

    fn tiny_track() -> (TrackFile, TrackSettings) {
        let k = Intrinsics::from_fov_deg(256, 256, 45.0).unwrap();
        let cube = Cube::for_image(256, k.fy);
        let q = [140.0, 120.0];
        let pose = canonical_pose(&k, Vector2::new(q[0], q[1]));
        let img = render(&cube, &pose, &k, AntiAlias::Supersample(2));
        let settings = TrackSettings {
            query: Some(q),
            ..TrackSettings::default()
        };
        let mut s = TrackSession::new(256, 256, &settings).unwrap();
        s.push(&img.as_frame()).unwrap();
        s.push(&RgbImage::new(256, 256).as_frame()).unwrap();
        (TrackFile::from_result(s.finish().unwrap()), settings)
    }

    #[test]
    fn csv_has_a_header_and_one_row_a_frame() {
        let (doc, _) = tiny_track();
        let text = track_csv(&doc);
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3);
        let n = CSV_HEADER.split(',').count();
        for l in &lines {
            assert_eq!(l.split(',').count(), n, "{l}");
        }
        assert!(lines[1].starts_with("0,detected,0,3,"), "{}", lines[1]);
        // The second frame is black: predicted, suspect, no RMS.
        assert!(lines[2].starts_with("1,predicted,1,0,,"), "{}", lines[2]);
        let tz: f64 = lines[1].split(',').nth(7).unwrap().parse().unwrap();
        assert!((tz - 1.0).abs() < 1e-9, "{tz}");
    }

    #[test]
    fn tum_timestamps_follow_the_frame_rate() {
        let (doc, _) = tiny_track();
        let text = track_tum(&doc, FrameRate::from_estimate(24.0).unwrap());
        assert!(text.starts_with(TUM_HEADER));
        let rows: Vec<Vec<f64>> = text
            .lines()
            .skip(1)
            .map(|l| l.split(' ').map(|v| v.parse().unwrap()).collect())
            .collect();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].len(), 8);
        assert!((rows[1][0] - 1.0 / 24.0).abs() < 1e-6);
        let qn: f64 = rows[0][4..].iter().map(|v| v * v).sum();
        assert!((qn - 1.0).abs() < 1e-6);
        assert!(text.lines().nth(2).unwrap().starts_with("0.041667 "));
    }

    #[test]
    fn the_document_keeps_the_track_fields_and_adds_generator_and_settings() {
        let (doc, settings) = tiny_track();
        let text = track_json(&doc, Some(&settings)).unwrap();
        assert!(text.ends_with("}\n"));
        let back: TrackFile = serde_json::from_str(&text).unwrap();
        back.validate().unwrap();
        assert_eq!(back, doc);
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["format"], "proxypose.track/1");
        assert_eq!(v["generator"]["name"], "proxypose");
        // The camera default is written out, and the settings read back.
        assert_eq!(v["settings"]["fov_deg"], 45.0);
        assert_eq!(v["settings"]["query"][0], 140.0);
        let s: TrackSettings = serde_json::from_value(v["settings"].clone()).unwrap();
        assert_eq!(s, settings.normalized());
        assert!(v.get("timing").is_none());
        // Equal settings however given: no camera and 45 degrees.
        let explicit = TrackSettings {
            camera: CameraSpec::fov(45.0),
            ..settings
        };
        assert_eq!(track_json(&doc, Some(&explicit)).unwrap(), text);
        let bare: serde_json::Value =
            serde_json::from_str(&track_json(&doc, None).unwrap()).unwrap();
        assert!(bare.get("settings").is_none());
    }

    #[test]
    fn frame_rates_snap_to_the_nominal_rate() {
        let r = |f: f64| FrameRate::from_estimate(f).map(|r| (r.num, r.den));
        assert_eq!(r(24.0), Some((24, 1)));
        assert_eq!(r(23.9999), Some((24, 1)));
        assert_eq!(r(30000.0 / 1001.0), Some((30000, 1001)));
        assert_eq!(r(29.97), Some((30000, 1001)));
        assert_eq!(r(23.976), Some((24000, 1001)));
        assert_eq!(r(59.94006), Some((60000, 1001)));
        assert_eq!(r(12.5), Some((25, 2)));
        assert_eq!(r(7.3333), Some((7333, 1000)));
        assert_eq!(r(0.5), Some((1, 2)));
        for bad in [0.0, -24.0, f64::NAN, f64::INFINITY, 5000.0] {
            assert_eq!(r(bad), None, "{bad}");
        }
        assert_eq!(
            FrameRate::from_estimate_or_default(None),
            FrameRate::DEFAULT
        );
        // The page's estimate (packets / span, 16 significant digits) of a
        // 49-frame 30000/1001 video and FFmpeg's rational agree.
        let page = (49.0 / (49.0 * 1001.0 / 30000.0) * 1e13f64).round() / 1e13;
        assert_eq!(
            FrameRate::from_estimate(page),
            FrameRate::from_estimate(30000.0 / 1001.0)
        );
        let f = FrameRate::from_estimate(30000.0 / 1001.0).unwrap();
        assert_eq!(format!("{:.6}", f.timestamp(3)), "0.100100");
    }
}
