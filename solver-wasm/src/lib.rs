//! `proxypose-solver`: the geometric half of ProxyPose.
//!
//! Frames of a proxy video (a coloured cube on black) go in; the cube's 6-DoF pose
//! in every frame comes out. The crate does no file, network or clock access, so
//! it runs the same natively and in WebAssembly.
//!
//! Conventions (shared with every part of the project, see docs/conventions.md):
//! OpenCV camera (x right, y down, z forward), pixel centres at integer
//! coordinates, poses map cube coordinates to camera coordinates
//! (`X_cam = R X_cube + t`).
//!
//! The modules follow the paper's stages: the proxy's first frame and renderer
//! (Sec. 3.1), per-frame detection and pose (Supp. A.2), tracking (Algorithm
//! S1/S2), sequence refinement (Sec. 3.2–3.3) and evaluation (Sec. 4).

// Conventions and inputs.
pub mod camera; // Pinhole camera, intrinsics, the camera spec users give, the crop-and-resize of a query video.
pub mod cube; // The proxy cube: vertices, faces, face colours, default edge.
pub mod error; // Errors of the public API.
pub mod image; // Borrowed and owned 8-bit colour frames, display rotation.
pub mod math; // The transcendental functions, one implementation on every target; f64 max/min without wasm32 calls.
pub mod pose; // Rigid poses, SO(3) maps and the SO(3) residuals of the priors.
pub mod yuv; // Decoded YUV 4:2:0 frames and the one YUV → RGB conversion every shell uses.

// The proxy (Sec. 3.1).
pub mod canonical; // The canonical first-frame pose of a query pixel.
pub mod points_file; // The released annotator's points file (points.json).
pub mod proxy_geometry; // A proxy's crop, cameras and query from its source's size and the marked pixel; tracks moved between the source and proxy cameras.
pub mod render; // The proxy renderer: visible faces in flat colours on black.

// Per frame (Supp. A.2).
pub mod detect; // Face detection: segmentation, contours, quads, sub-pixel corners.
pub mod frame; // One frame in, one result out: detection, face assignment, PnP.
pub mod matching; // Assignment of detected quads to cube faces.
pub mod pnp; // PnP: IPPE on one face, then Levenberg–Marquardt on all corners.

// The sequence (Algorithm S1/S2, Sec. 3.2–3.3).
mod lm; // The Levenberg–Marquardt driver behind PnP and the sequence problems.
pub mod refine; // Temporal smoothing and multi-query bundle adjustment.
pub mod track; // The streaming tracker, frame-1 calibration, post-processing.

// What every shell calls: one implementation of each track-level operation.
pub mod chain; // Tracks of consecutive generation windows chained into one track of a long video.
pub mod da3_camera; // The camera a depth network's intrinsics (Depth Anything 3's) give a video.
pub mod depth; // Metric scale and a robust depth prior from per-frame depth maps.
pub mod options; // The user-facing options: keys, defaults, ranges, help (CLI and page).
pub mod session; // The frame loop of every shell: settings in, frames pushed, frame-1 checks, track out.
pub mod track_bundle; // Bundle adjustment of finished tracks of one surface.
pub mod track_file; // The `proxypose.track/1` JSON document.
pub mod track_text; // The track's JSON, CSV and TUM texts, and the frame-rate rule.
pub mod windows_manifest; // The manifest of a long video's generation windows (`proxypose.windows/1`).

// Evaluation (Sec. 4) and test data.
pub mod metrics; // The paper's metrics of a track against ground truth.
pub mod synth; // Degradations that make realistic test frames from renders.

// The browser API.
#[cfg(target_arch = "wasm32")]
pub mod wasm; // wasm-bindgen bindings of the solver.

pub use camera::{CameraSpec, CropResize, Intrinsics};
pub use cube::{Cube, Face};
pub use da3_camera::Da3Camera;
pub use error::SolveError;
pub use image::{FrameRef, PixelFormat, RgbImage};
pub use pose::{Pose, Velocity};
pub use yuv::{Yuv420Frame, Yuv420Ref, YuvColour, YuvMatrix};

pub use canonical::canonical_pose;
pub use proxy_geometry::{PrincipalPointRule, ProxyGeometry, SourceFocal};
pub use render::{polygon_coverage, render, visible_faces, AntiAlias, Renderer};

pub use detect::{DetectOptions, Detector, Quad};
pub use frame::{solve_frame, FrameResult, FrameSolver, FrameStatus, SolveOptions};
pub use pnp::{refine_pose, Correspondence, LmOptions, PnpResult, RobustLoss};

pub use refine::{
    bundle_adjust, smooth_track, smooth_track_with_depth, AccelLoss, BundleResult, BundleTrack,
    CostTerms, DepthTerm, SmoothOptions, SmoothResult,
};
pub use track::{InitSource, TrackResult, TrackedFrame, Tracker, TrackerOptions};

pub use chain::{chain_tracks, chain_tracks_with_depth, ChainDepth, ChainedTrack};
pub use depth::{DepthInfo, DepthMaps, DepthOptions};
pub use options::{option_table, OptionInfo};
pub use session::{DetectedFrame, FrameDetector, FrameReport, TrackSession, TrackSettings};
pub use track_bundle::{bundle_tracks, BundleMembership, BundledTracks};
pub use track_file::TrackFile;
pub use track_text::{track_csv, track_json, track_tum, FrameRate};

pub use metrics::{evaluate, EvalOptions, Metrics};
