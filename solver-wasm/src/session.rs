//! One streaming tracking run: the frame loop that `proxypose track`,
//! `proxypose generate --track` and the browser's `Tracker` all drive.
//!
//! A [`TrackSession`] is made from the user's [`TrackSettings`] (camera,
//! query, tracker options, checked by one set of rules), takes frames one at
//! a time and answers each with a [`FrameReport`], refuses a first frame that
//! cannot start a track (the same message everywhere), and ends in a
//! [`TrackResult`] that can be re-smoothed with other weights without
//! detecting again.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::camera::{CameraSpec, Intrinsics};
use crate::detect::partial_rgb::PartialRgb;
use crate::detect::{Detector, Quad};
use crate::error::SolveError;
use crate::frame::FrameStatus;
use crate::image::{rotate_clockwise, FrameRef, PixelFormat, RgbImage};
use crate::refine::SmoothOptions;
use crate::track::{TrackResult, TrackedFrame, Tracker, TrackerOptions};
use crate::yuv::{Yuv420Frame, Yuv420Ref};

/// Everything a tracking run is made with besides the frames: the camera,
/// the query pixel and the tracker's options. It is also the `settings`
/// block of a track file ([`crate::track_text::track_json`]), written the
/// same from every shell.
///
/// Serialised flat: the [`CameraSpec`] fields (`fov_deg`, `focal_px`,
/// `principal_point`, `cube_edge`, those that are set), then `query` and
/// `tracker`. Missing fields take their defaults when read.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct TrackSettings {
    /// The proxy camera and cube.
    #[serde(flatten)]
    pub camera: CameraSpec,
    /// The marked pixel `[u, v]` the proxy was generated for, px; `None`
    /// lets the tracker find it in frame 1 (the corner where the visible
    /// faces meet).
    pub query: Option<[f64; 2]>,
    /// Detection, per-frame solving, smoothing and suspect flags.
    pub tracker: TrackerOptions,
}

impl TrackSettings {
    /// The same settings with the camera's default made explicit
    /// ([`CameraSpec::normalized`]): the form a session keeps and a track
    /// file records.
    pub fn normalized(&self) -> Self {
        TrackSettings {
            camera: self.camera.normalized(),
            ..*self
        }
    }
}

/// What a session says about each frame it was given.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrameReport {
    /// 0-based frame index.
    pub index: usize,
    /// Whether the pose came from the frame's faces or the prediction.
    pub status: FrameStatus,
    /// Faces used.
    pub faces: usize,
    /// Reprojection RMS of the used corners, px; `None` for a predicted frame.
    pub rms_px: Option<f64>,
}

impl FrameReport {
    fn of(f: &TrackedFrame) -> Self {
        FrameReport {
            index: f.index,
            status: f.status,
            faces: f.faces.len(),
            rms_px: f.rms_px.is_finite().then_some(f.rms_px),
        }
    }
}

/// Detection of a session's frames 2 onwards on any thread
/// ([`TrackSession::frame_detector`]): a clone of the session's calibrated
/// detector, so that it finds the quads the session itself would.
#[derive(Debug, Clone)]
pub struct FrameDetector {
    detector: Detector,
    /// The RGB of the last YUV frame, where detection reads it.
    rgb: PartialRgb,
}

impl FrameDetector {
    fn new(detector: Detector) -> Self {
        FrameDetector {
            detector,
            rgb: PartialRgb::new(),
        }
    }

    /// Detects the faces of one frame, for [`TrackSession::push_detected`].
    pub fn detect(&mut self, frame: &FrameRef<'_>) -> DetectedFrame {
        DetectedFrame {
            width: frame.width,
            height: frame.height,
            quads: self.detector.detect(frame),
        }
    }

    /// Detects the faces of one YUV 4:2:0 frame (not rotated): the quads of
    /// [`detect`](Self::detect) on its conversion
    /// ([`yuv420_to_rgb`](crate::yuv::yuv420_to_rgb)), bit for bit, but
    /// converting only the blocks where a face can be
    /// ([`Detector::detect_yuv420`]), most of a proxy frame being black.
    pub fn detect_yuv420(&mut self, frame: &Yuv420Ref<'_>) -> DetectedFrame {
        DetectedFrame {
            width: frame.width,
            height: frame.height,
            quads: self.detector.detect_yuv420(frame, &mut self.rgb),
        }
    }

    /// Fraction of the last YUV frame's pixels converted to RGB (0–1).
    pub fn converted_fraction(&self) -> f64 {
        self.rgb.converted_fraction()
    }
}

/// The faces a [`FrameDetector`] found in one frame, with the frame's size
/// (which the session checks as it checks a pushed frame's).
#[derive(Debug, Clone)]
pub struct DetectedFrame {
    width: u32,
    height: u32,
    quads: Vec<Quad>,
}

impl DetectedFrame {
    /// The faces found, by decreasing area.
    pub fn quads(&self) -> &[Quad] {
        &self.quads
    }
}

/// A streaming tracking run: [`new`](Self::new), [`push`](Self::push) each
/// frame, [`finish`](Self::finish), then [`resmooth`](Self::resmooth) as
/// often as wanted. Keeps per-frame correspondences and poses, never frames.
#[derive(Debug, Clone)]
pub struct TrackSession {
    settings: TrackSettings,
    intrinsics: Intrinsics,
    /// `None` once finished or after a refused first frame.
    tracker: Option<Tracker>,
    result: Option<TrackResult>,
    failed: Option<SolveError>,
    /// Reused pixel buffer for frames that arrive in a layout the detector
    /// does not read directly (padded rows today; converted YUV 4:2:0 frames
    /// next), so that such a frame costs no allocation.
    scratch: Vec<u8>,
    /// What [`converted_frame`](Self::converted_frame) shows of the last
    /// frame pushed.
    converted: Converted,
    /// The RGB of the last YUV frame where detection read it, and that
    /// frame's planes, to convert the rest should a shell show it.
    partial: PartialRgb,
    planes: Option<Yuv420Frame>,
}

/// The last frame's RGB as a [`TrackSession`] holds it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Converted {
    /// Not a YUV frame.
    None,
    /// Converted whole, this size, in `scratch`.
    Whole(u32, u32),
    /// Converted where detection read, in `partial`; `planes` hold the frame.
    Partial,
}

impl TrackSession {
    /// A session for a `width × height` proxy video. Errors name the setting
    /// at fault ([`SolveError::InvalidSetting`]: the camera fields as
    /// [`CameraSpec::intrinsics`] and [`CameraSpec::cube`] check them, and
    /// `query` when the pixel is not on the image) or the tracker option
    /// that is out of range.
    pub fn new(width: u32, height: u32, settings: &TrackSettings) -> Result<Self, SolveError> {
        let k = settings.camera.intrinsics(width, height)?;
        Self::with_intrinsics(k, settings)
    }

    /// A session for a camera computed elsewhere (e.g. the crop of a source
    /// video's camera that `proxypose generate` made the proxy with), which
    /// the user-input bounds of [`CameraSpec::intrinsics`] need not hold
    /// for; `settings.camera` only supplies the cube edge and what the track
    /// file records.
    pub fn with_intrinsics(k: Intrinsics, settings: &TrackSettings) -> Result<Self, SolveError> {
        k.validate()?;
        let cube = settings.camera.cube(&k)?;
        if let Some(q) = settings.query {
            let v = Vector2::new(q[0], q[1]);
            if !(v.x.is_finite() && v.y.is_finite() && k.contains(&v)) {
                return Err(SolveError::InvalidSetting {
                    field: "query",
                    reason: format!(
                        "query pixel ({}, {}) is outside the {}x{} image",
                        q[0], q[1], k.width, k.height
                    ),
                });
            }
        }
        let tracker = Tracker::new(k, cube, settings.query, settings.tracker)?;
        Ok(TrackSession {
            settings: settings.normalized(),
            intrinsics: k,
            tracker: Some(tracker),
            result: None,
            failed: None,
            scratch: Vec::new(),
            converted: Converted::None,
            partial: PartialRgb::new(),
            planes: None,
        })
    }

    /// The settings in use (camera default made explicit).
    pub fn settings(&self) -> &TrackSettings {
        &self.settings
    }

    /// The proxy camera.
    pub fn intrinsics(&self) -> &Intrinsics {
        &self.intrinsics
    }

    /// Frames pushed so far.
    pub fn frames(&self) -> usize {
        match (&self.tracker, &self.result) {
            (Some(t), _) => t.frames().len(),
            (None, Some(r)) => r.frames.len(),
            (None, None) => 0,
        }
    }

    /// Tracks the next frame (`width × height` as the session's camera).
    ///
    /// Frame 1 must start the track: when none of its faces fits the
    /// canonical pose (or, without a query, no cube pose is found) the
    /// session refuses it with [`SolveError::FirstFrame`] (0 faces: "no cube
    /// face found in frame 1 (is this a proxy video?)"), since every later
    /// pose would hang on a guess, and takes no more frames.
    pub fn push(&mut self, frame: &FrameRef<'_>) -> Result<FrameReport, SolveError> {
        self.converted = Converted::None;
        self.push_via(frame.width, frame.height, &mut |d| d.detect(frame))
    }

    /// [`push`](Self::push) of a frame that `detect` finds the faces of (see
    /// [`Tracker::push_with`]), with frame 1's refusals explained.
    fn push_via(
        &mut self,
        width: u32,
        height: u32,
        detect: &mut dyn FnMut(&mut Detector) -> Vec<Quad>,
    ) -> Result<FrameReport, SolveError> {
        let settings = self.settings;
        let Some(tracker) = self.tracker.as_mut() else {
            return Err(self.closed());
        };
        let first = tracker.frames().is_empty();
        let pushed = tracker
            .push_with(width, height, detect)
            .map(FrameReport::of);
        if !first {
            return pushed;
        }
        let mut faces_found = || {
            Detector::new(settings.tracker.solve.detect)
                .map(|mut d| detect(&mut d).len())
                .unwrap_or(0)
        };
        let refused = match pushed {
            Ok(r) if r.faces > 0 => return Ok(r),
            Ok(_) => SolveError::FirstFrame {
                faces: faces_found(),
                query: tracker.query(),
                query_given: settings.query.is_some(),
            },
            // A frame of the wrong size or layout is the caller's to fix; the
            // session still takes a right one.
            Err(e @ SolveError::InvalidFrame(_)) => return Err(e),
            Err(e) => match faces_found() {
                0 => SolveError::FirstFrame {
                    faces: 0,
                    query: tracker.query(),
                    query_given: settings.query.is_some(),
                },
                _ => e,
            },
        };
        self.tracker = None;
        self.failed = Some(refused.clone());
        Err(refused)
    }

    /// A detector for frames 2 onwards, to run on another thread while the
    /// session matches earlier frames; `None` before frame 1 is tracked (it
    /// calibrates the detector) and once the session is closed. Detection
    /// needs no earlier pose, so it can run ahead; only
    /// [`push_detected`](Self::push_detected) must come in frame order.
    pub fn frame_detector(&self) -> Option<FrameDetector> {
        let tracker = self.tracker.as_ref()?;
        (!tracker.frames().is_empty()).then(|| FrameDetector::new(tracker.detector().clone()))
    }

    /// Tracks the next frame (2 onwards) from what a
    /// [`frame_detector`](Self::frame_detector) found in it: the same result
    /// as [`push`](Self::push) of its pixels.
    pub fn push_detected(&mut self, frame: DetectedFrame) -> Result<FrameReport, SolveError> {
        self.converted = Converted::None;
        let Some(tracker) = self.tracker.as_mut() else {
            return Err(self.closed());
        };
        tracker
            .push_quads(frame.width, frame.height, frame.quads)
            .map(FrameReport::of)
    }

    /// Tracks a frame whose rows are `stride` bytes apart (≥ `width ×
    /// channels`; e.g. a decoder's padded planes), copying it into the
    /// session's reused buffer first when the rows are padded.
    pub fn push_strided(
        &mut self,
        width: u32,
        height: u32,
        data: &[u8],
        stride: usize,
        format: PixelFormat,
    ) -> Result<FrameReport, SolveError> {
        let row = width as usize * format.channels();
        if stride == row {
            return self.push(&FrameRef::new(width, height, data, format)?);
        }
        let rows = height as usize;
        let needed = if rows == 0 {
            0
        } else {
            stride.saturating_mul(rows - 1).saturating_add(row)
        };
        if stride < row || data.len() < needed {
            return Err(SolveError::InvalidFrame(format!(
                "a {width}x{height} {format:?} frame with rows {stride} bytes apart needs \
                 {needed} bytes and a stride of at least {row}, got {} bytes",
                data.len()
            )));
        }
        self.push_converted(width, height, format, |buf| {
            for (dst, src) in buf.chunks_exact_mut(row).zip(data.chunks(stride)) {
                dst.copy_from_slice(&src[..row]);
            }
        })
    }

    /// Tracks the next frame given as decoded YUV 4:2:0 planes, shown turned
    /// `rotation_cw` degrees clockwise (0, 90, 180, 270: the stream's display
    /// rotation). The planes go through the solver's one conversion
    /// ([`yuv420_to_rgb`](crate::yuv::yuv420_to_rgb)), which every shell
    /// uses, so a video tracks the same wherever it is decoded.
    ///
    /// Unrotated frames, the first included, are converted only in the
    /// blocks where a face can be ([`Detector::detect_yuv420`], the same
    /// quads), and the rest only when a shell asks to show the frame
    /// ([`converted_frame`](Self::converted_frame)).
    pub fn push_yuv420(
        &mut self,
        frame: &Yuv420Ref<'_>,
        rotation_cw: u32,
    ) -> Result<FrameReport, SolveError> {
        if rotation_cw.is_multiple_of(360) {
            let mut partial = std::mem::take(&mut self.partial);
            let out = self.push_via(frame.width, frame.height, &mut |d| {
                d.detect_yuv420(frame, &mut partial)
            });
            self.partial = partial;
            match self.planes.as_mut() {
                Some(p) => p.copy_from(frame),
                None => self.planes = Some(Yuv420Frame::copy_of(frame)),
            }
            self.converted = Converted::Partial;
            return out;
        }
        let mut img = RgbImage {
            width: 0,
            height: 0,
            data: std::mem::take(&mut self.scratch),
        };
        frame.to_rgb_into(&mut img);
        let img = rotate_clockwise(img, rotation_cw);
        let out = self.push(&img.as_frame());
        self.converted = Converted::Whole(img.width, img.height);
        self.scratch = img.data;
        out
    }

    /// The last frame pushed, when it came through
    /// [`push_yuv420`](Self::push_yuv420): the RGB pixels the tracker read
    /// (after the display rotation), converting the part detection did not
    /// need. A shell shows these, so that what is drawn under the track is
    /// what was tracked, and no pixel is converted twice. `None` after a
    /// frame pushed in any other form.
    pub fn converted_frame(&mut self) -> Option<FrameRef<'_>> {
        match self.converted {
            Converted::None => None,
            Converted::Whole(w, h) => FrameRef::new(w, h, &self.scratch, PixelFormat::Rgb8).ok(),
            Converted::Partial => {
                let planes = self.planes.as_ref()?;
                self.partial.complete(&planes.as_yuv());
                Some(self.partial.frame())
            }
        }
    }

    /// Fills the reused buffer (`width × height × channels` bytes, rows
    /// without padding) with `fill` and tracks it: the one place a frame in
    /// another layout becomes one the detector reads.
    fn push_converted(
        &mut self,
        width: u32,
        height: u32,
        format: PixelFormat,
        fill: impl FnOnce(&mut [u8]),
    ) -> Result<FrameReport, SolveError> {
        let len = (width as usize)
            .checked_mul(height as usize)
            .and_then(|n| n.checked_mul(format.channels()))
            .ok_or_else(|| SolveError::InvalidFrame(format!("{width}x{height} is too large")))?;
        let mut buf = std::mem::take(&mut self.scratch);
        buf.resize(len, 0);
        fill(&mut buf);
        let out = FrameRef::new(width, height, &buf, format).and_then(|f| self.push(&f));
        self.scratch = buf;
        out
    }

    /// Smooths (as the settings say), flags suspect frames and returns the
    /// track; the session keeps it for [`result`](Self::result) and
    /// [`resmooth`](Self::resmooth). Errors when no frame was tracked, when
    /// frame 1 was refused, and on a second call.
    pub fn finish(&mut self) -> Result<&TrackResult, SolveError> {
        let Some(tracker) = self.tracker.take() else {
            return Err(self.closed());
        };
        if tracker.frames().is_empty() {
            self.tracker = Some(tracker);
            return Err(SolveError::InvalidInput("no frames were tracked".into()));
        }
        self.result = Some(tracker.finish()?);
        self.result()
    }

    /// The finished track.
    pub fn result(&self) -> Result<&TrackResult, SolveError> {
        self.result
            .as_ref()
            .ok_or_else(|| SolveError::InvalidInput("the track is not finished".into()))
    }

    /// The finished track, by value.
    pub fn into_result(self) -> Result<TrackResult, SolveError> {
        self.result
            .ok_or_else(|| SolveError::InvalidInput("the track is not finished".into()))
    }

    /// Re-runs the temporal smoothing of the finished track with `smooth`
    /// (`None`: none, the per-frame poses) on the kept correspondences and
    /// per-frame poses, without detecting again, and keeps the new weights in
    /// [`settings`](Self::settings): the result equals a fresh run with them.
    pub fn resmooth(&mut self, smooth: Option<SmoothOptions>) -> Result<&TrackResult, SolveError> {
        let Some(result) = self.result.as_mut() else {
            return Err(SolveError::InvalidInput(
                "finish the track before re-smoothing it".into(),
            ));
        };
        let mut options = self.settings.tracker;
        options.smooth = smooth;
        result.resmooth(&options)?;
        self.settings.tracker = options;
        self.result()
    }

    /// Why the session takes no more frames.
    fn closed(&self) -> SolveError {
        match (&self.failed, &self.result) {
            (Some(e), _) => SolveError::InvalidInput(format!(
                "the session stopped at frame 1 ({e}); start a new one"
            )),
            (None, Some(_)) => SolveError::InvalidInput(
                "the track has finished; start a new session for more frames".into(),
            ),
            (None, None) => SolveError::InvalidInput("the session is closed".into()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::canonical::canonical_pose;
    use crate::cube::Cube;
    use crate::image::RgbImage;
    use crate::render::{render, AntiAlias};

    const Q: [f64; 2] = [140.0, 120.0];

    fn settings(query: Option<[f64; 2]>) -> TrackSettings {
        TrackSettings {
            query,
            ..TrackSettings::default()
        }
    }

    fn canonical(query: [f64; 2]) -> RgbImage {
        let k = Intrinsics::from_fov_deg(256, 256, 45.0).unwrap();
        let cube = Cube::for_image(256, k.fy);
        let pose = canonical_pose(&k, Vector2::new(query[0], query[1]));
        render(&cube, &pose, &k, AntiAlias::Supersample(2))
    }

    /// Frames 2 onwards detected by a `FrameDetector` (as on another thread)
    /// track to the same bits as pushed pixels.
    #[test]
    fn detected_frames_track_like_pushed_ones() {
        let frames: Vec<RgbImage> = (0..5)
            .map(|i| canonical([Q[0] + 3.0 * i as f64, Q[1] + 1.5 * i as f64]))
            .chain([RgbImage::new(256, 256)])
            .collect();
        let mut a = TrackSession::new(256, 256, &settings(Some(Q))).unwrap();
        let mut b = a.clone();
        assert!(b.frame_detector().is_none());
        for f in &frames {
            a.push(&f.as_frame()).unwrap();
        }
        b.push(&frames[0].as_frame()).unwrap();
        let mut d = b.frame_detector().unwrap();
        let detected: Vec<DetectedFrame> = frames[1..]
            .iter()
            .map(|f| d.detect(&f.as_frame()))
            .collect();
        for f in detected {
            b.push_detected(f).unwrap();
        }
        let wrong = FrameDetector::new(Detector::default()).detect(&RgbImage::new(8, 8).as_frame());
        assert!(matches!(
            b.clone().push_detected(wrong),
            Err(SolveError::InvalidFrame(_))
        ));
        let (ra, rb) = (a.finish().unwrap(), b.finish().unwrap());
        assert_eq!(format!("{ra:?}"), format!("{rb:?}"));
        assert!(b.frame_detector().is_none());
    }

    #[test]
    fn reports_each_frame_and_finishes_like_the_tracker() {
        let img = canonical(Q);
        let mut s = TrackSession::new(256, 256, &settings(Some(Q))).unwrap();
        assert_eq!(s.settings().camera.fov_deg, Some(45.0));
        let r = s.push(&img.as_frame()).unwrap();
        assert_eq!((r.index, r.status, r.faces), (0, FrameStatus::Detected, 3));
        let r = s.push(&RgbImage::new(256, 256).as_frame()).unwrap();
        assert_eq!(
            (r.index, r.status, r.rms_px),
            (1, FrameStatus::Predicted, None)
        );
        assert_eq!(s.frames(), 2);
        let result = s.finish().unwrap().clone();
        let k = Intrinsics::from_fov_deg(256, 256, 45.0).unwrap();
        let mut t = Tracker::new(
            k,
            Cube::for_image(256, k.fy),
            Some(Q),
            TrackerOptions::default(),
        )
        .unwrap();
        t.push(&img.as_frame()).unwrap();
        t.push(&RgbImage::new(256, 256).as_frame()).unwrap();
        // Debug text: NaN (a predicted frame's RMS) is not == itself.
        assert_eq!(format!("{result:?}"), format!("{:?}", t.finish().unwrap()));
        assert!(s
            .push(&img.as_frame())
            .unwrap_err()
            .to_string()
            .contains("finished"));
        assert!(s.finish().is_err());
        let raw = s.resmooth(None).unwrap();
        assert!(!raw.smoothed);
        assert_eq!(s.settings().tracker.smooth, None);
    }

    #[test]
    fn a_first_frame_without_a_cube_is_refused_with_one_message() {
        let black = RgbImage::new(256, 256);
        for query in [Some(Q), None] {
            let mut s = TrackSession::new(256, 256, &settings(query)).unwrap();
            let e = s.push(&black.as_frame()).unwrap_err();
            assert_eq!(
                e.to_string(),
                "no cube face found in frame 1 (is this a proxy video?)"
            );
            // The session takes no more frames, and says why.
            let again = s.push(&canonical(Q).as_frame()).unwrap_err().to_string();
            assert!(again.contains("frame 1"), "{again}");
        }
        // A cube elsewhere than the query says: faces found, no match.
        let mut s = TrackSession::new(256, 256, &settings(Some([40.0, 200.0]))).unwrap();
        match s.push(&canonical(Q).as_frame()).unwrap_err() {
            SolveError::FirstFrame {
                faces, query_given, ..
            } => assert!(faces > 0 && query_given),
            e => panic!("{e:?}"),
        }
    }

    #[test]
    fn wrong_frames_and_settings_are_errors_naming_what_is_wrong() {
        let mut s = TrackSession::new(256, 256, &settings(Some(Q))).unwrap();
        assert!(matches!(
            s.push(&RgbImage::new(128, 128).as_frame()),
            Err(SolveError::InvalidFrame(_))
        ));
        // A wrong-size frame does not close the session.
        s.push(&canonical(Q).as_frame()).unwrap();
        assert!(TrackSession::new(256, 256, &TrackSettings::default())
            .unwrap()
            .finish()
            .is_err());
        let field = |st: TrackSettings| match TrackSession::new(256, 256, &st) {
            Err(SolveError::InvalidSetting { field, .. }) => field,
            other => panic!("{other:?}"),
        };
        assert_eq!(field(settings(Some([300.0, 5.0]))), "query");
        assert_eq!(field(settings(Some([f64::NAN, 5.0]))), "query");
        let mut st = settings(None);
        st.camera = CameraSpec::fov(200.0);
        assert_eq!(field(st), "fov_deg");
        st.camera = CameraSpec {
            cube_edge: Some(-1.0),
            ..CameraSpec::default()
        };
        assert_eq!(field(st), "cube_edge");
    }

    #[test]
    fn padded_rows_give_the_same_track() {
        let img = canonical(Q);
        let stride = 256 * 3 + 7;
        let mut padded = vec![9u8; stride * 256];
        for (y, row) in img.data.chunks_exact(256 * 3).enumerate() {
            padded[y * stride..y * stride + 256 * 3].copy_from_slice(row);
        }
        let mut a = TrackSession::new(256, 256, &settings(Some(Q))).unwrap();
        let mut b = a.clone();
        let ra = a.push(&img.as_frame()).unwrap();
        let rb = b
            .push_strided(256, 256, &padded, stride, PixelFormat::Rgb8)
            .unwrap();
        assert_eq!(ra, rb);
        assert_eq!(a.finish().unwrap(), b.finish().unwrap());
        let mut c = TrackSession::new(256, 256, &settings(Some(Q))).unwrap();
        assert!(c
            .push_strided(256, 256, &padded[..1000], stride, PixelFormat::Rgb8)
            .is_err());
        assert!(c
            .push_strided(256, 256, &padded, 10, PixelFormat::Rgb8)
            .is_err());
    }

    /// The converted frame is the YUV frame's RGB as tracked, turned by its
    /// rotation; frames pushed any other way leave none.
    #[test]
    fn converted_frame_is_the_last_yuv_frame_as_tracked() {
        let i420 = crate::synth::rgb_to_i420(&canonical(Q));
        let yuv = Yuv420Ref::packed(256, 256, &i420, Default::default()).unwrap();
        let rgb = yuv.to_rgb();
        let mut s = TrackSession::new(256, 256, &settings(Some(Q))).unwrap();
        assert!(s.converted_frame().is_none());
        s.push_yuv420(&yuv, 0).unwrap();
        assert_eq!(s.converted_frame().unwrap().data, &rgb.data[..]);
        s.push_yuv420(&yuv, 90).unwrap();
        let turned = rotate_clockwise(rgb.clone(), 90);
        let f = s.converted_frame().unwrap();
        assert_eq!((f.width, f.height, f.data), (256, 256, &turned.data[..]));
        // Unturned from frame 2 on, converted where detection read and the
        // rest on asking.
        s.push_yuv420(&yuv, 0).unwrap();
        assert_eq!(s.converted_frame().unwrap().data, &rgb.data[..]);
        s.push(&rgb.as_frame()).unwrap();
        assert!(s.converted_frame().is_none());
    }

    /// Frames 2 onwards pushed as YUV track as their whole conversion does.
    #[test]
    fn yuv_frames_track_as_their_conversion() {
        let frames: Vec<RgbImage> = (0..5)
            .map(|i| canonical([Q[0] + 3.0 * i as f64, Q[1] + 1.5 * i as f64]))
            .collect();
        let mut a = TrackSession::new(256, 256, &settings(Some(Q))).unwrap();
        let mut b = a.clone();
        for f in &frames {
            let i420 = crate::synth::rgb_to_i420(f);
            let yuv = Yuv420Ref::packed(256, 256, &i420, Default::default()).unwrap();
            a.push(&yuv.to_rgb().as_frame()).unwrap();
            b.push_yuv420(&yuv, 0).unwrap();
        }
        let (ta, tb) = (a.finish().unwrap().clone(), b.finish().unwrap().clone());
        assert_eq!(format!("{ta:?}"), format!("{tb:?}"));
    }
}
