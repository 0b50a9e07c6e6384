//! `proxypose-solver`: the geometric half of ProxyPose.
//!
//! Frames of a proxy video (a coloured cube on black) go in; the cube's 6-DoF pose
//! in every frame comes out. The crate does no file, network or clock access, so
//! it runs the same natively and in WebAssembly.
//!
//! Conventions (shared with every part of the project, see DESIGN.md): OpenCV
//! camera (x right, y down, z forward), pixel centres at integer coordinates,
//! poses map cube coordinates to camera coordinates (`X_cam = R X_cube + t`).

pub mod camera;
pub mod canonical;
pub mod cube;
pub mod detect;
pub mod error;
pub mod frame;
pub mod image;
mod lm;
pub mod matching;
pub mod metrics;
pub mod pnp;
pub mod pose;
pub mod refine;
pub mod render;
pub mod synth;
pub mod track;
pub mod track_file;
#[cfg(target_arch = "wasm32")]
pub mod wasm;

pub use camera::{CropResize, Intrinsics};
pub use canonical::canonical_pose;
pub use cube::{Cube, Face};
pub use detect::{DetectOptions, Detector, Quad};
pub use error::SolveError;
pub use frame::{solve_frame, FrameResult, FrameSolver, FrameStatus, SolveOptions};
pub use image::{FrameRef, PixelFormat, RgbImage};
pub use metrics::{evaluate, EvalOptions, Metrics};
pub use pose::{Pose, Velocity};
pub use refine::{
    bundle_adjust, smooth_track, BundleResult, BundleTrack, CostTerms, SmoothOptions, SmoothResult,
};
pub use render::{polygon_coverage, render, visible_faces, AntiAlias, Renderer};
pub use track::{InitSource, TrackResult, TrackedFrame, Tracker, TrackerOptions};
pub use track_file::TrackFile;
