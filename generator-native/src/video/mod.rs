//! Video and file I/O: decoding videos and frame folders to RGB8 frames one at a
//! time, encoding RGB8 frames to MP4/WebM or a PNG folder, and writing small text
//! outputs, all without leaving half-written files behind.
//!
//! Reading: [`open_video`] takes a video file (anything FFmpeg's libraries open,
//! decoded in-process) or a folder of numbered PNG/JPEG frames and returns a
//! [`FrameSource`]; frames come one at a time, so memory does not grow with the
//! length of the video.
//!
//! Writing: [`VideoWriter`] picks the output kind from the path (see
//! [`OutputKind::from_path`]); [`write_atomic`] does the same temporary-file-then-
//! rename dance for JSON/CSV.
//!
//! FFmpeg's own log output is silenced the first time this module touches FFmpeg;
//! every failure comes back as a [`VideoError`] instead.

mod atomic;
mod error;
mod ffmpeg_source;
mod folder;
mod scaler;
mod writer;

use std::path::Path;
use std::sync::Once;

pub use proxypose_solver::RgbImage;

pub use atomic::{remove_partial_outputs, while_locked, write_atomic, PartialGuard};
pub(crate) use atomic::{sync_dir, TEMP_SUFFIX};
pub use error::{Result, VideoError};
pub use ffmpeg_source::{FfmpegSource, YuvPicture};
pub use folder::{natural_cmp, ImageFolderSource};
pub use writer::{OutputKind, Quality, VideoWriter, WriterOptions};

/// What is known about a video before (all of) it is decoded.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoInfo {
    /// Width of the frames [`FrameSource::next_frame`] returns, px (after any
    /// rotation from the container's display matrix).
    pub width: u32,
    /// Height of the returned frames, px.
    pub height: u32,
    /// Frames per second, where the container says (a frame folder does not).
    pub fps: Option<f64>,
    /// Number of frames: exact for a folder, the container's count or an
    /// estimate from its duration for a video, `None` where neither is known.
    /// Treat it as a hint (for progress bars and preallocation), not a promise.
    pub frame_count: Option<u64>,
    /// Clockwise rotation in degrees (0, 90, 180 or 270) applied to every decoded
    /// frame so that it shows upright, as players and the `ffmpeg` CLI show it.
    pub rotation: u32,
    /// Human-readable description of the source, e.g. `"h264 in mov,mp4,m4a,3gp,3g2,mj2"`
    /// or `"PNG/JPEG folder"`.
    pub format: String,
    /// Things a user should know that do not stop reading, one line each
    /// (e.g. a frame folder whose numbering has gaps).
    pub warnings: Vec<String>,
}

/// A stream of RGB8 frames, decoded one at a time.
///
/// Implementations keep at most a handful of frames in memory (the decoder's
/// reference frames and the frame being converted), whatever the video's length.
pub trait FrameSource: Send {
    /// Size, rate and count as far as known. The size is that of every frame
    /// [`next_frame`](FrameSource::next_frame) returns.
    fn info(&self) -> &VideoInfo;

    /// The file or folder being read.
    fn path(&self) -> &Path;

    /// The next frame in display order, or `Ok(None)` once the video has ended.
    ///
    /// A read or decode error part way (a truncated or corrupt file) comes back as
    /// `Err` after the frames before it; the source is finished then, and later
    /// calls return `Ok(None)`. A source is not restartable.
    fn next_frame(&mut self) -> Result<Option<RgbImage>>;

    /// [`next_frame`](FrameSource::next_frame) as the decoder gave it: a
    /// 4:2:0 frame the solver can read (not rotated, at the first frame's
    /// size) stays YUV, so that a tracker converts only the blocks it
    /// needs ([`Picture`]); anything else comes as RGB.
    fn next_picture(&mut self) -> Result<Option<Picture>> {
        Ok(self.next_frame()?.map(Picture::Rgb))
    }

    /// Number of frames returned so far.
    fn frames_read(&self) -> u64;
}

/// One decoded frame, in the layout a tracker reads best.
#[derive(Debug)]
pub enum Picture {
    /// Packed RGB8, upright.
    Rgb(RgbImage),
    /// YUV 4:2:0 planes, upright, in a layout and colour the solver's
    /// conversion ([`proxypose_solver::yuv::yuv420_to_rgb`]) reads.
    Yuv420(YuvPicture),
}

impl Picture {
    /// Width, px.
    pub fn width(&self) -> u32 {
        match self {
            Picture::Rgb(f) => f.width,
            Picture::Yuv420(f) => f.width(),
        }
    }

    /// Height, px.
    pub fn height(&self) -> u32 {
        match self {
            Picture::Rgb(f) => f.height,
            Picture::Yuv420(f) => f.height(),
        }
    }

    /// The frame as RGB: YUV goes through the solver's conversion, the one
    /// every shell uses.
    pub fn into_rgb(self) -> RgbImage {
        match self {
            Picture::Rgb(f) => f,
            Picture::Yuv420(f) => f.as_yuv().to_rgb(),
        }
    }
}

/// Opens a video file or a folder of numbered PNG/JPEG frames.
///
/// A folder is read in natural order of its file names (`f2.png` before
/// `f10.png`; see [`natural_cmp`]); hidden files and files that are not PNG/JPEG
/// are skipped. Anything else goes to FFmpeg (MP4, WebM, GIF, MKV, a single
/// image, ...). The first frame is decoded before this returns, so a file that
/// opens but yields no frame is an error here, not later.
pub fn open_video(path: impl AsRef<Path>) -> Result<Box<dyn FrameSource>> {
    open_video_with_threads(path, 0)
}

/// [`open_video`] with `threads` FFmpeg decoding threads for a video file
/// ([`decoder_threading`]; a frame folder is read on the calling thread).
pub fn open_video_with_threads(
    path: impl AsRef<Path>,
    threads: usize,
) -> Result<Box<dyn FrameSource>> {
    let path = path.as_ref();
    let meta = std::fs::metadata(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => VideoError::NotFound {
            path: path.to_path_buf(),
        },
        _ => VideoError::io(path, "reading metadata", e),
    })?;
    if meta.is_dir() {
        Ok(Box::new(ImageFolderSource::open(path)?))
    } else {
        Ok(Box::new(FfmpegSource::open_with_threads(path, threads)?))
    }
}

/// FFmpeg's decoder threading for `threads` threads (0: as many as FFmpeg
/// picks for the machine, one a core plus one; 1: none).
///
/// Frame threads, not slice threads: the proxies' encoder writes one slice a
/// frame, so only frame threads run in parallel on them. Each costs one frame
/// of memory, a bounded amount, and they give the same pixels as one thread
/// (decoding is exact), which `tests/video_io.rs` checks.
pub fn decoder_threading(threads: usize) -> ffmpeg_next::codec::threading::Config {
    ffmpeg_next::codec::threading::Config {
        kind: if threads == 1 {
            ffmpeg_next::codec::threading::Type::None
        } else {
            ffmpeg_next::codec::threading::Type::Frame
        },
        count: threads,
        ..Default::default()
    }
}

/// Initialises FFmpeg once per process and silences its logging, which would
/// otherwise print to stderr behind the caller's back.
fn init_ffmpeg() {
    static INIT: Once = Once::new();
    INIT.call_once(|| {
        // In FFmpeg >= 4 this only registers nothing-left-to-register; an error is
        // impossible in practice and would resurface at the first real call.
        let _ = ffmpeg_next::init();
        ffmpeg_next::log::set_level(ffmpeg_next::log::Level::Quiet);
    });
}

/// The URL under which FFmpeg opens a local path.
///
/// The `file:` prefix stops FFmpeg reading a name such as `clip:1.mp4` as a
/// protocol. FFmpeg takes C strings, so a path that is not UTF-8 is refused here
/// (ffmpeg-next would panic on it).
fn ffmpeg_url(path: &Path) -> Result<String> {
    match path.to_str() {
        Some(s) if !s.contains('\0') => Ok(format!("file:{s}")),
        _ => Err(VideoError::Unsupported {
            path: path.to_path_buf(),
            reason: "FFmpeg can only open paths that are valid UTF-8".into(),
        }),
    }
}

/// Bytes of an RGB8 frame of this size, or `None` if it does not fit in memory.
fn rgb_len(width: u32, height: u32) -> Option<usize> {
    (width as usize)
        .checked_mul(height as usize)
        .and_then(|n| n.checked_mul(3))
}
