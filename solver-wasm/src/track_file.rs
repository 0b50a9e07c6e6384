//! The `proxypose.track/1` JSON document (docs/conventions.md, Files: Track
//! JSON), shared by the
//! command line and the browser so both write and read the same thing.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::camera::Intrinsics;
use crate::chain::ChainInfo;
use crate::cube::{Cube, Face};
use crate::depth::DepthInfo;
use crate::error::SolveError;
use crate::frame::{FaceObservation, FrameStatus};
use crate::pose::Pose;
use crate::track::{InitSource, TrackResult, TrackedFrame};
use crate::track_bundle::BundleMembership;

/// Format tag of a track document.
pub const TRACK_FORMAT: &str = "proxypose.track/1";

/// Camera block of a track document.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FileIntrinsics {
    /// Focal length x, px.
    pub fx: f64,
    /// Focal length y, px.
    pub fy: f64,
    /// Principal point x, px.
    pub cx: f64,
    /// Principal point y, px.
    pub cy: f64,
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
}

impl From<Intrinsics> for FileIntrinsics {
    fn from(k: Intrinsics) -> Self {
        FileIntrinsics {
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
            width: k.width,
            height: k.height,
        }
    }
}

impl From<FileIntrinsics> for Intrinsics {
    fn from(k: FileIntrinsics) -> Self {
        Intrinsics {
            fx: k.fx,
            fy: k.fy,
            cx: k.cx,
            cy: k.cy,
            width: k.width,
            height: k.height,
        }
    }
}

/// One face's observed corners in a track document.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FileFace {
    /// Face by outward normal: "-z", "+z", "-x", "+x", "-y", "+y".
    pub face: String,
    /// The colour its pixels matched (a colour name of the palette).
    pub color: String,
    /// Corners in video pixels: `corners[i]` is vertex `i` of the face in its
    /// counter-clockwise order about the outward normal.
    pub corners: [[f64; 2]; 4],
    /// Quad area, px².
    pub area: f64,
    /// Whether the corners were refined to sub-pixel accuracy.
    pub refined: bool,
    /// Corners not observed (the image border cut the face there): absent
    /// when every corner was.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clipped: Option<[bool; 4]>,
}

/// One frame of a track document.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FileFrame {
    /// 0-based frame index.
    pub index: usize,
    /// "detected" or "predicted".
    pub status: FrameStatus,
    /// Rotation, row-major, cube → camera.
    #[serde(rename = "R")]
    pub r: [[f64; 3]; 3],
    /// Translation, scene units (first-frame depth 1), or metres when the
    /// document's `units` is `"m"`.
    pub t: [f64; 3],
    /// Faces used.
    pub faces: usize,
    /// Reprojection RMS, px (null when predicted).
    pub rms_px: Option<f64>,
    /// Whether the pose should not be trusted.
    #[serde(default)]
    pub suspect: bool,
    /// 1-σ rotation uncertainty, degrees.
    #[serde(default)]
    pub rot_std_deg: Option<f64>,
    /// 1-σ rotation uncertainty of this frame's faces alone, degrees.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame_rot_std_deg: Option<f64>,
    /// 1-σ translation uncertainty (largest component), scene units.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trans_std: Option<f64>,
    /// 1-σ translation uncertainty of this frame's faces alone, scene units.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame_trans_std: Option<f64>,
    /// Pose from this frame alone, before smoothing: rotation.
    #[serde(default, rename = "R_frame", skip_serializing_if = "Option::is_none")]
    pub r_frame: Option<[[f64; 3]; 3]>,
    /// Pose from this frame alone: translation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t_frame: Option<[f64; 3]>,
    /// Observed face corners (what bundle adjustment and re-smoothing need).
    #[serde(default)]
    pub corners: Vec<FileFace>,
    /// In a chained track ([`TrackFile::chain`]): the window the frame came
    /// from (the earlier one for a frame two windows see).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<usize>,
    /// In a chained track: whether two windows see the frame (the last of
    /// one, the first of the next).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub overlap: bool,
}

/// A whole `proxypose.track/1` document. Unknown fields are accepted and
/// dropped; producers may add more beside these (the writer of
/// [`crate::track_text::track_json`] adds `generator` and `settings`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackFile {
    /// Always [`TRACK_FORMAT`].
    pub format: String,
    /// Camera of the proxy video.
    pub intrinsics: FileIntrinsics,
    /// Cube edge, scene units (metres when `units` is `"m"`).
    pub cube_edge: f64,
    /// Unit of every length (`t`, `t_frame`, `trans_std`, `cube_edge`):
    /// `"m"` when a depth map set the metric scale ([`Self::to_metric`]);
    /// absent for the unitless scene units of frame 1's unit depth, as every
    /// track without a map is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub units: Option<String>,
    /// Present when a depth map set the scale: what it did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth: Option<DepthInfo>,
    /// Query pixel, or null when unknown.
    pub query: Option<[f64; 2]>,
    /// "query" or "detected".
    #[serde(default = "default_init")]
    pub init: InitSource,
    /// Pixel registration of the proxy video found in frame 1, px.
    #[serde(default)]
    pub registration_px: [f64; 2],
    /// Inward correction of silhouette edges found in frame 1, px.
    #[serde(default)]
    pub silhouette_shift_px: f64,
    /// Whether temporal smoothing ran.
    #[serde(default)]
    pub smoothed: bool,
    /// Present when the poses come from multi-query bundle adjustment
    /// ([`crate::track_bundle::bundle_tracks`]): the track's place among the
    /// bundled ones and its depth scale.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bundle: Option<BundleMembership>,
    /// Present when the track chains windows of a long video
    /// ([`crate::chain::chain_tracks`]): the windows and the drift
    /// statistics. Its frames' corners are each window's observations of its
    /// own cube, so the track is re-solved by chaining the windows again,
    /// not by re-smoothing it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chain: Option<ChainInfo>,
    /// Per-frame poses.
    pub frames: Vec<FileFrame>,
}

fn default_init() -> InitSource {
    InitSource::Query
}

fn parse_face(label: &str) -> Option<Face> {
    Face::ALL.into_iter().find(|f| f.label() == label)
}

fn parse_color(name: &str) -> Option<Face> {
    Face::ALL.into_iter().find(|f| f.color_name() == name)
}

fn finite_or_none(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

impl TrackFile {
    /// The document of a tracking result.
    pub fn from_result(r: &TrackResult) -> Self {
        TrackFile {
            format: TRACK_FORMAT.into(),
            intrinsics: r.intrinsics.into(),
            cube_edge: r.cube_edge,
            units: None,
            depth: None,
            query: r.query,
            init: r.init,
            registration_px: r.registration_px,
            silhouette_shift_px: r.silhouette_shift_px,
            smoothed: r.smoothed,
            bundle: None,
            chain: None,
            frames: r
                .frames
                .iter()
                .map(|f| FileFrame {
                    index: f.index,
                    status: f.status,
                    r: f.pose.rows(),
                    t: f.pose.t.into(),
                    faces: f.faces.len(),
                    rms_px: finite_or_none(f.rms_px),
                    suspect: f.suspect,
                    rot_std_deg: finite_or_none(f.rot_std_deg),
                    frame_rot_std_deg: finite_or_none(f.frame_rot_std_deg),
                    trans_std: finite_or_none(f.trans_std),
                    frame_trans_std: finite_or_none(f.frame_trans_std),
                    r_frame: Some(f.frame_pose.rows()),
                    t_frame: Some(f.frame_pose.t.into()),
                    corners: f
                        .faces
                        .iter()
                        .map(|o| FileFace {
                            face: o.face.label().into(),
                            color: o.color.color_name().into(),
                            corners: o.corners.map(|c| [c.x, c.y]),
                            area: o.area,
                            refined: o.refined,
                            clipped: o.is_clipped().then_some(o.clipped),
                        })
                        .collect(),
                    window: None,
                    overlap: false,
                })
                .collect(),
        }
    }

    /// Checks the format tag, the camera and every pose.
    pub fn validate(&self) -> Result<(), SolveError> {
        if self.format != TRACK_FORMAT {
            return Err(SolveError::InvalidInput(format!(
                "format is {:?}, expected {TRACK_FORMAT:?}",
                self.format
            )));
        }
        Intrinsics::from(self.intrinsics).validate()?;
        if !(self.cube_edge.is_finite() && self.cube_edge > 0.0) {
            return Err(SolveError::InvalidInput(format!(
                "cube_edge must be positive, got {}",
                self.cube_edge
            )));
        }
        if self.frames.is_empty() {
            return Err(SolveError::InvalidInput("the track has no frames".into()));
        }
        for (i, f) in self.frames.iter().enumerate() {
            // Readers go by position; an index that disagrees means frames
            // were dropped or reordered.
            if f.index != i {
                return Err(SolveError::InvalidInput(format!(
                    "frame {i} has index {}; frames must be listed in order from 0",
                    f.index
                )));
            }
            if !f.pose().is_valid(1e-4) {
                return Err(SolveError::InvalidInput(format!(
                    "frame {i}: R is not a rotation or t is not finite"
                )));
            }
            for c in &f.corners {
                if parse_face(&c.face).is_none() {
                    return Err(SolveError::InvalidInput(format!(
                        "frame {i}: unknown face {:?}",
                        c.face
                    )));
                }
            }
        }
        Ok(())
    }

    /// The camera.
    pub fn camera(&self) -> Intrinsics {
        self.intrinsics.into()
    }

    /// The poses, one per frame.
    pub fn poses(&self) -> Vec<Pose> {
        self.frames.iter().map(FileFrame::pose).collect()
    }

    /// Back to a tracking result (for re-smoothing, bundle adjustment, drawing).
    pub fn to_result(&self) -> TrackResult {
        TrackResult {
            intrinsics: self.camera(),
            cube_edge: self.cube_edge,
            query: self.query,
            init: self.init,
            registration_px: self.registration_px,
            silhouette_shift_px: self.silhouette_shift_px,
            smoothed: self.smoothed,
            frames: self
                .frames
                .iter()
                .map(|f| {
                    let pose = f.pose();
                    let frame_pose = match (f.r_frame, f.t_frame) {
                        (Some(r), Some(t)) => Pose::from_rows(r, t),
                        _ => pose,
                    };
                    TrackedFrame {
                        index: f.index,
                        status: f.status,
                        pose,
                        frame_pose,
                        faces: f
                            .corners
                            .iter()
                            .filter_map(|c| {
                                Some(FaceObservation {
                                    face: parse_face(&c.face)?,
                                    color: parse_color(&c.color).or_else(|| parse_face(&c.face))?,
                                    corners: c.corners.map(|p| Vector2::new(p[0], p[1])),
                                    area: c.area,
                                    refined: c.refined,
                                    clipped: c.clipped.unwrap_or_default(),
                                })
                            })
                            .collect(),
                        rms_px: f.rms_px.unwrap_or(f64::NAN),
                        rot_std_deg: f.rot_std_deg.unwrap_or(f64::NAN),
                        trans_std: f.trans_std.unwrap_or(f64::NAN),
                        frame_rot_std_deg: f.frame_rot_std_deg.unwrap_or(f64::NAN),
                        frame_trans_std: f.frame_trans_std.unwrap_or(f64::NAN),
                        rematched: false,
                        suspect: f.suspect,
                    }
                })
                .collect(),
        }
    }

    /// The track in metres: every length (`cube_edge`, `t`, `t_frame`,
    /// `trans_std`, `frame_trans_std`) multiplied by `depth.scale_m`, `units`
    /// set to `"m"` and `depth` kept. Errors when the track already has
    /// units or the scale is not a positive number: scaling twice would be
    /// silently wrong.
    pub fn to_metric(&mut self, depth: DepthInfo) -> Result<(), SolveError> {
        let s = depth.scale_m;
        if !(s.is_finite() && s > 0.0) {
            return Err(SolveError::InvalidInput(format!(
                "the metric scale must be a positive number, got {s}"
            )));
        }
        if let Some(u) = &self.units {
            return Err(SolveError::InvalidInput(format!(
                "the track is already in {u:?}"
            )));
        }
        self.cube_edge *= s;
        for f in &mut self.frames {
            f.t = f.t.map(|v| v * s);
            f.t_frame = f.t_frame.map(|t| t.map(|v| v * s));
            f.trans_std = f.trans_std.map(|v| v * s);
            f.frame_trans_std = f.frame_trans_std.map(|v| v * s);
        }
        self.units = Some("m".into());
        self.depth = Some(depth);
        Ok(())
    }

    /// The cube.
    pub fn cube(&self) -> Cube {
        Cube::new(self.cube_edge)
    }
}

impl FileFrame {
    /// The frame's pose.
    pub fn pose(&self) -> Pose {
        Pose::from_rows(self.r, self.t)
    }
}
