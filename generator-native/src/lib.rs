//! `proxypose`: the native half of ProxyPose.
//!
//! This crate holds what needs a file system or native libraries: reading and
//! writing videos and frame folders ([`video`]), tracking a video file
//! ([`pipeline`]; the track files themselves are written by the solver's
//! `track_text`, as in the page), ground-truth files ([`gt`]) and scores
//! against them ([`eval`], shared by `proxypose eval` and the Python package),
//! overlay videos ([`overlay`], drawn with [`draw`]) and the `proxypose`
//! command line ([`cli`]); the core of the proxy generator ([`generate`]: sampler,
//! manifest, ONNX Runtime model). The geometry lives in
//! `proxypose-solver`, whose [`RgbImage`] is the frame type used here too.
//! [`batch`] spreads many generate/track jobs over the tasks of a Slurm
//! array and resumes them.
//!
//! Building needs the FFmpeg development files, bindgen's libclang and
//! pkg-config; on Debian 12: `libavcodec-dev libavformat-dev libavutil-dev
//! libswscale-dev clang libclang-dev pkg-config`. Writing MP4 and WebM uses the
//! libx264 and libvpx-vp9 encoders that Debian's libavcodec ships with. The
//! `ffmpeg` command line is only used by tests, which skip what needs it when it
//! is missing.

#![warn(missing_docs)]

pub mod batch;
pub mod cli;
pub mod draw;
pub mod eval;
pub mod generate;
pub mod gt;
pub mod overlay;
pub mod pipeline;
pub mod video;
pub mod windows;

pub use proxypose_solver::RgbImage;
