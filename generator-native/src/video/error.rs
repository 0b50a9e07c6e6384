//! The one error type of video and file I/O.

use std::path::{Path, PathBuf};

/// What went wrong reading or writing frames or output files.
///
/// Every variant names the file or folder it is about, and its `Display` is one
/// line, so a command line can print it as it is.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VideoError {
    /// The input path does not exist.
    #[error("{}: no such file or folder", path.display())]
    NotFound {
        /// The missing path.
        path: PathBuf,
    },
    /// A file system operation failed.
    #[error("{}: {action} failed: {source}", path.display())]
    Io {
        /// The file or folder operated on.
        path: PathBuf,
        /// What was being done, e.g. "reading the folder".
        action: &'static str,
        /// The underlying error.
        source: std::io::Error,
    },
    /// FFmpeg could not open the file as a video (not a video, truncated, corrupt).
    #[error("{}: not a readable video ({reason})", path.display())]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// FFmpeg's reason.
        reason: String,
    },
    /// The file opens but holds no video stream (audio only, subtitles, ...).
    #[error("{}: the file has no video stream", path.display())]
    NoVideoStream {
        /// The file.
        path: PathBuf,
    },
    /// The video stream holds no decodable frame.
    #[error("{}: the video has no frames", path.display())]
    NoFrames {
        /// The file.
        path: PathBuf,
    },
    /// A frame folder holds no PNG or JPEG file.
    #[error("{}: the folder holds no PNG or JPEG frames", path.display())]
    EmptyFolder {
        /// The folder.
        path: PathBuf,
    },
    /// A frame file of a folder has another size than the folder's first frame.
    #[error(
        "{}: frame is {}x{}, but the first frame ({}) is {}x{}; all frames of a folder must have one size",
        path.display(), found.0, found.1, first.display(), expected.0, expected.1
    )]
    FrameSizeMismatch {
        /// The offending frame file.
        path: PathBuf,
        /// The folder's first frame file.
        first: PathBuf,
        /// Size of the first frame, (width, height).
        expected: (u32, u32),
        /// Size of the offending frame, (width, height).
        found: (u32, u32),
    },
    /// An image file of a frame folder cannot be read.
    #[error("{}: not a readable image ({reason})", path.display())]
    Image {
        /// The image file.
        path: PathBuf,
        /// The decoder's reason.
        reason: String,
    },
    /// Reading or decoding failed part way through a video (frames before it
    /// were delivered).
    #[error("{}: cannot decode frame {frame}: {reason}", path.display())]
    Decode {
        /// The video file.
        path: PathBuf,
        /// Zero-based index of the frame being decoded.
        frame: u64,
        /// The step that failed and FFmpeg's reason.
        reason: String,
    },
    /// Encoding or muxing failed.
    #[error("{}: writing the video failed ({reason})", path.display())]
    Encode {
        /// The output path (the final one, not the temporary file).
        path: PathBuf,
        /// What failed.
        reason: String,
    },
    /// A frame handed to a writer does not fit the output.
    #[error("{}: frame {index}: {reason}", path.display())]
    BadFrame {
        /// The output path.
        path: PathBuf,
        /// Zero-based index of the frame.
        index: u64,
        /// What is wrong with it.
        reason: String,
    },
    /// The request cannot be served: unknown output type, missing encoder, bad
    /// option, a path FFmpeg cannot take.
    #[error("{}: {reason}", path.display())]
    Unsupported {
        /// The path concerned.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}

impl VideoError {
    /// The file or folder the error is about.
    pub fn path(&self) -> &Path {
        match self {
            VideoError::NotFound { path }
            | VideoError::Io { path, .. }
            | VideoError::Unreadable { path, .. }
            | VideoError::NoVideoStream { path }
            | VideoError::NoFrames { path }
            | VideoError::EmptyFolder { path }
            | VideoError::FrameSizeMismatch { path, .. }
            | VideoError::Image { path, .. }
            | VideoError::Decode { path, .. }
            | VideoError::Encode { path, .. }
            | VideoError::BadFrame { path, .. }
            | VideoError::Unsupported { path, .. } => path,
        }
    }

    pub(crate) fn io(path: &Path, action: &'static str, source: std::io::Error) -> Self {
        VideoError::Io {
            path: path.to_path_buf(),
            action,
            source,
        }
    }
}

/// Short alias used throughout the module.
pub type Result<T, E = VideoError> = std::result::Result<T, E>;
