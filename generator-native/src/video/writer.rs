//! Writing RGB8 frames to MP4 (H.264), WebM (VP9) or a folder of PNG files.

use std::path::{Path, PathBuf};

use ffmpeg_next::format::Pixel;
use ffmpeg_next::util::color;
use ffmpeg_next::{codec, encoder, ffi, format, frame, Codec, Dictionary, Packet, Rational};
use tempfile::{TempDir, TempPath};

use super::atomic::{
    publish_permissions, sync_dir, temp_location, while_locked, PartialGuard, TEMP_SUFFIX,
};
use super::scaler::{Plane, Scaler, YuvColour, ENCODE_SCALE_FLAGS};
use super::{ffmpeg_url, init_ffmpeg, rgb_len, Result, RgbImage, VideoError};

/// Encoder quality setting.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quality {
    /// Constant rate factor: lower is better. H.264 takes 0–51 (0 is lossless
    /// luma, 18 looks lossless), VP9 0–63.
    Crf(u8),
    /// Target bit rate, bits per second.
    Bitrate(u64),
}

impl Default for Quality {
    /// CRF 18: proxy videos are read back by a colour detector, so edges matter
    /// more than file size.
    fn default() -> Self {
        Quality::Crf(18)
    }
}

/// Settings of a [`VideoWriter`]. Ignored where they do not apply (a PNG folder
/// has no frame rate or quality).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WriterOptions {
    /// Frames per second (default 24, the rate of the proxy videos).
    pub fps: f64,
    /// Encoder quality (default CRF 18).
    pub quality: Quality,
    /// H.264 with 4:2:0 chroma needs even sizes. `false` (default): an odd-sized
    /// frame is an error. `true`: the frame is padded by repeating its last column
    /// and/or row, so the video is one pixel wider and/or higher than the frames.
    pub pad_odd: bool,
    /// Make the same frames give the same bytes on every run: encode on one
    /// thread and keep the encoder's uninitialised reads constant (see
    /// `HeapPerturb`). Slower; default `false`.
    pub deterministic: bool,
}

impl Default for WriterOptions {
    fn default() -> Self {
        WriterOptions {
            fps: 24.0,
            quality: Quality::default(),
            pad_odd: false,
            deterministic: false,
        }
    }
}

/// What a [`VideoWriter`] produces.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputKind {
    /// H.264 (libx264), yuv420p, in an MP4 with the index up front for streaming.
    Mp4,
    /// VP9 (libvpx-vp9), yuv420p, in WebM.
    WebM,
    /// A folder of `000000.png`, `000001.png`, ...
    PngFolder,
}

impl OutputKind {
    /// Picks the kind from the path: an existing folder or a path without
    /// extension is a PNG folder; `.mp4`/`.m4v` is MP4; `.webm` is WebM
    /// (case-insensitive). Other extensions are refused.
    pub fn from_path(path: impl AsRef<Path>) -> Result<OutputKind> {
        let path = path.as_ref();
        if path.is_dir() {
            return Ok(OutputKind::PngFolder);
        }
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase());
        match ext.as_deref() {
            None => Ok(OutputKind::PngFolder),
            Some("mp4" | "m4v") => Ok(OutputKind::Mp4),
            Some("webm") => Ok(OutputKind::WebM),
            Some(other) => Err(VideoError::Unsupported {
                path: path.to_path_buf(),
                reason: format!(
                    "unknown output type '.{other}' (use .mp4, .webm, or a folder name for PNG frames)"
                ),
            }),
        }
    }
}

/// Writes RGB8 frames to a video file or a PNG folder.
///
/// Output goes to a temporary name in the destination folder and is renamed to
/// the final path by [`finish`](VideoWriter::finish); an error, or dropping the
/// writer without `finish`, deletes the temporary output and leaves the final
/// path as it was. All frames must have the size of the first.
pub struct VideoWriter {
    path: PathBuf,
    kind: OutputKind,
    inner: Inner,
    size: Option<(u32, u32)>,
    frames: u64,
    failed: bool,
}

enum Inner {
    Encoded(EncodedWriter),
    Png(PngWriter),
}

impl VideoWriter {
    /// A writer for `path`, of the kind [`OutputKind::from_path`] picks.
    pub fn create(path: impl AsRef<Path>, options: WriterOptions) -> Result<VideoWriter> {
        let path = path.as_ref();
        VideoWriter::create_as(path, OutputKind::from_path(path)?, options)
    }

    /// A writer for `path` of the given kind, whatever the path's extension.
    ///
    /// Checks the options, the encoder and the destination folder now, and
    /// creates the temporary output, so most problems surface before any frame
    /// is made.
    pub fn create_as(
        path: impl AsRef<Path>,
        kind: OutputKind,
        options: WriterOptions,
    ) -> Result<VideoWriter> {
        let path = path.as_ref().to_path_buf();
        let inner = match kind {
            OutputKind::Mp4 | OutputKind::WebM => {
                Inner::Encoded(EncodedWriter::create(&path, kind, options)?)
            }
            OutputKind::PngFolder => Inner::Png(PngWriter::create(&path)?),
        };
        Ok(VideoWriter {
            path,
            kind,
            inner,
            size: None,
            frames: 0,
            failed: false,
        })
    }

    /// The final output path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// What is being written.
    pub fn kind(&self) -> OutputKind {
        self.kind
    }

    /// Frames accepted so far.
    pub fn frames_written(&self) -> u64 {
        self.frames
    }

    /// Appends one frame. After an encoding error the writer refuses further
    /// frames; drop it (the temporary output goes with it).
    pub fn write_frame(&mut self, frame: &RgbImage) -> Result<()> {
        self.check_usable()?;
        let bad = |reason: String| VideoError::BadFrame {
            path: self.path.clone(),
            index: self.frames,
            reason,
        };
        if frame.width == 0 || frame.height == 0 {
            return Err(bad(format!(
                "{}x{} frame is empty",
                frame.width, frame.height
            )));
        }
        if rgb_len(frame.width, frame.height) != Some(frame.data.len()) {
            return Err(bad(format!(
                "{}x{} RGB frame needs {} bytes, has {}",
                frame.width,
                frame.height,
                frame.width as u64 * frame.height as u64 * 3,
                frame.data.len()
            )));
        }
        if let Some((w, h)) = self.size {
            if (frame.width, frame.height) != (w, h) {
                return Err(bad(format!(
                    "frame is {}x{}, but the output is {w}x{h}",
                    frame.width, frame.height
                )));
            }
        }
        let result = match &mut self.inner {
            Inner::Encoded(w) => w.write(&self.path, self.frames, frame),
            Inner::Png(w) => w.write(frame),
        };
        match result {
            Ok(()) => {
                self.size = Some((frame.width, frame.height));
                self.frames += 1;
                Ok(())
            }
            Err(e) => {
                // An odd size refused before the encoder started is the caller's
                // to fix; anything later leaves the encoder in an unknown state.
                if !matches!(e, VideoError::BadFrame { .. }) {
                    self.failed = true;
                }
                Err(e)
            }
        }
    }

    /// Completes the output and renames it to its final path, replacing what was
    /// there. Writing no frame at all is an error (and leaves nothing behind).
    pub fn finish(self) -> Result<PathBuf> {
        self.check_usable()?;
        if self.frames == 0 {
            return Err(VideoError::Encode {
                path: self.path.clone(),
                reason: "no frames were written".into(),
            });
        }
        let VideoWriter { path, inner, .. } = self;
        match inner {
            Inner::Encoded(w) => w.finish(&path)?,
            Inner::Png(w) => w.finish(&path)?,
        }
        if let Ok((dir, _)) = temp_location(&path) {
            sync_dir(&dir);
        }
        Ok(path)
    }

    fn check_usable(&self) -> Result<()> {
        if self.failed {
            return Err(VideoError::Encode {
                path: self.path.clone(),
                reason: "an earlier error stopped this writer".into(),
            });
        }
        Ok(())
    }
}

/// MP4/WebM through libavcodec and libavformat.
struct EncodedWriter {
    // Declared before `temp` so the muxer closes the file before it is deleted.
    session: Option<Session>,
    temp: TempPath,
    _partial: PartialGuard,
    kind: OutputKind,
    codec: Codec,
    options: WriterOptions,
}

/// The encoder and muxer, started by the first frame (it fixes the size).
struct Session {
    octx: format::context::Output,
    encoder: encoder::Video,
    scaler: Scaler,
    rgb: frame::Video,
    yuv: frame::Video,
    encoder_tb: Rational,
    stream_tb: Rational,
    next_pts: i64,
    /// Set while a deterministic encode runs; dropped last.
    _heap: Option<HeapPerturb>,
}

/// Makes glibc fill every new heap allocation with one constant byte while
/// it lives (`mallopt(M_PERTURB)`), process-wide.
///
/// Why: libx264 (or libswscale under it) reads some bytes of its own
/// buffers before writing them. In a process whose heap is fresh those bytes
/// are zero, but after ONNX Runtime has allocated and freed they are
/// whatever it left, which depends on thread timing: the same 49 frames then
/// encoded to four different MP4s in twelve runs. With the fill, they encoded
/// to one. Heap allocations cost a fill while the guard lives, so only
/// encodes that must be repeatable byte for byte take it.
struct HeapPerturb;

impl HeapPerturb {
    // The byte glibc fills with is the complement of this one.
    const BYTE: i32 = 0xA5;

    fn new() -> Option<HeapPerturb> {
        #[cfg(all(target_os = "linux", target_env = "gnu"))]
        {
            // SAFETY: mallopt only changes a glibc setting.
            if unsafe { libc::mallopt(libc::M_PERTURB, Self::BYTE) } == 1 {
                return Some(HeapPerturb);
            }
        }
        None
    }
}

impl Drop for HeapPerturb {
    fn drop(&mut self) {
        #[cfg(all(target_os = "linux", target_env = "gnu"))]
        // SAFETY: as above.
        unsafe {
            libc::mallopt(libc::M_PERTURB, 0);
        }
    }
}

impl EncodedWriter {
    fn create(path: &Path, kind: OutputKind, options: WriterOptions) -> Result<EncodedWriter> {
        init_ffmpeg();
        let unsupported = |reason: String| VideoError::Unsupported {
            path: path.to_path_buf(),
            reason,
        };
        let (name, max_crf) = match kind {
            OutputKind::WebM => ("libvpx-vp9", 63),
            _ => ("libx264", 51),
        };
        let codec = encoder::find_by_name(name)
            .ok_or_else(|| unsupported(format!("this FFmpeg build has no {name} encoder")))?;
        if !(options.fps.is_finite() && options.fps > 0.0 && options.fps <= 1000.0) {
            return Err(unsupported(format!(
                "frame rate {} is not in (0, 1000]",
                options.fps
            )));
        }
        match options.quality {
            Quality::Crf(q) if q > max_crf => {
                return Err(unsupported(format!(
                    "CRF {q} is above {name}'s maximum {max_crf}"
                )))
            }
            Quality::Bitrate(0) => return Err(unsupported("bit rate 0".into())),
            Quality::Bitrate(b) if b > i64::MAX as u64 => {
                return Err(unsupported(format!("bit rate {b} is too large")))
            }
            _ => {}
        }
        let (dir, prefix) = temp_location(path)?;
        let (temp, partial) = PartialGuard::create(
            || {
                tempfile::Builder::new()
                    .prefix(&prefix)
                    .suffix(TEMP_SUFFIX)
                    .tempfile_in(&dir)
                    .map(|f| f.into_temp_path())
            },
            |t| t.to_path_buf(),
        )
        .map_err(|e| VideoError::io(&dir, "creating a temporary file", e))?;
        // Refuse a path FFmpeg cannot take now rather than at the first frame.
        ffmpeg_url(&temp)?;
        Ok(EncodedWriter {
            session: None,
            temp,
            _partial: partial,
            kind,
            codec,
            options,
        })
    }

    fn write(&mut self, path: &Path, index: u64, frame: &RgbImage) -> Result<()> {
        let encode_err = |what: &str, e: ffmpeg_next::Error| VideoError::Encode {
            path: path.to_path_buf(),
            reason: format!("{what}: {e}"),
        };
        let session = match self.session.take() {
            Some(s) => s,
            None => self.start(path, index, frame.width, frame.height)?,
        };
        let s = self.session.insert(session);
        if !fill_padded(&mut s.rgb, frame) {
            return Err(encode_err("allocating a frame", ffmpeg_next::Error::Bug));
        }
        // The encoder may still hold a reference to the last frame's buffer;
        // this gives us a private one in that case instead of writing under it.
        // SAFETY: `yuv` is a valid, allocated frame owned by us.
        let r = unsafe { ffi::av_frame_make_writable(s.yuv.as_mut_ptr()) };
        if r < 0 {
            return Err(encode_err(
                "allocating a frame",
                ffmpeg_next::Error::from(r),
            ));
        }
        s.scaler
            .run(&s.rgb, &mut s.yuv)
            .map_err(|e| encode_err("converting to YUV", e))?;
        s.yuv.set_pts(Some(s.next_pts));
        s.next_pts += 1;
        s.encoder
            .send_frame(&s.yuv)
            .map_err(|e| encode_err("encoding", e))?;
        s.drain().map_err(|e| encode_err("muxing", e))
    }

    fn start(&self, path: &Path, index: u64, width: u32, height: u32) -> Result<Session> {
        // Before anything of the encoder is allocated.
        let heap = if self.options.deterministic {
            HeapPerturb::new()
        } else {
            None
        };
        let encode_err = |what: &str, e: ffmpeg_next::Error| VideoError::Encode {
            path: path.to_path_buf(),
            reason: format!("{what}: {e}"),
        };
        let odd = width % 2 == 1 || height % 2 == 1;
        let (ew, eh) = if odd && self.kind == OutputKind::Mp4 {
            if !self.options.pad_odd {
                return Err(VideoError::BadFrame {
                    path: path.to_path_buf(),
                    index,
                    reason: format!(
                        "H.264 in yuv420p needs an even width and height, the frames are {width}x{height} (pad them, or set pad_odd)"
                    ),
                });
            }
            (width + width % 2, height + height % 2)
        } else {
            (width, height)
        };

        let container = match self.kind {
            OutputKind::WebM => "webm",
            _ => "mp4",
        };
        let url = ffmpeg_url(&self.temp)?;
        let mut octx = while_locked(|| format::output_as(&url, container))
            .map_err(|e| encode_err("opening the output", e))?;
        let global_header = octx
            .format()
            .flags()
            .contains(format::flag::Flags::GLOBAL_HEADER);

        let fps = frame_rate(self.options.fps);
        let encoder_tb = fps.invert();
        let mut enc = codec::context::Context::new_with_codec(self.codec)
            .encoder()
            .video()
            .map_err(|e| encode_err("setting up the encoder", e))?;
        enc.set_width(ew);
        enc.set_height(eh);
        enc.set_format(Pixel::YUV420P);
        enc.set_time_base(encoder_tb);
        enc.set_frame_rate(Some(fps));
        // Tag what the scaler writes, so players and our reader agree on colours.
        enc.set_colorspace(color::Space::SMPTE170M);
        enc.set_color_range(color::Range::MPEG);
        if global_header {
            enc.set_flags(codec::Flags::GLOBAL_HEADER);
        }
        let mut opts = Dictionary::new();
        match self.options.quality {
            Quality::Crf(q) => {
                opts.set("crf", &q.to_string());
                // libvpx reads CRF as a cap unless the bit rate is 0.
                enc.set_bit_rate(0);
            }
            Quality::Bitrate(b) => enc.set_bit_rate(b as usize),
        }
        match self.kind {
            OutputKind::WebM => {
                opts.set("deadline", "good");
                opts.set("cpu-used", "4");
                opts.set("row-mt", "1");
            }
            _ => opts.set("preset", "medium"),
        }
        if self.options.deterministic {
            opts.set("threads", "1");
            if self.kind == OutputKind::WebM {
                opts.set("row-mt", "0");
            }
        }
        let encoder = enc
            .open_with(opts)
            .map_err(|e| encode_err(&format!("opening the encoder for {ew}x{eh} frames"), e))?;
        {
            let mut ost = octx
                .add_stream(self.codec)
                .map_err(|e| encode_err("adding the stream", e))?;
            ost.set_parameters(&encoder);
            ost.set_time_base(encoder_tb);
            ost.set_avg_frame_rate(fps);
        }
        let mut mux_opts = Dictionary::new();
        if self.kind == OutputKind::Mp4 {
            // Index first, so browsers can start playing before the whole file loads.
            mux_opts.set("movflags", "+faststart");
        }
        octx.write_header_with(mux_opts)
            .map_err(|e| encode_err("writing the header", e))?;
        let stream_tb = octx
            .stream(0)
            .map(|s| s.time_base())
            .ok_or_else(|| encode_err("adding the stream", ffmpeg_next::Error::Bug))?;

        let scaler = Scaler::new(
            Plane {
                format: Pixel::RGB24,
                width: ew,
                height: eh,
            },
            YuvColour::BT601_LIMITED,
            Plane {
                format: Pixel::YUV420P,
                width: ew,
                height: eh,
            },
            YuvColour::BT601_LIMITED,
            ENCODE_SCALE_FLAGS,
        )
        .map_err(|e| encode_err("setting up the colour conversion", e))?;
        let rgb = frame::Video::new(Pixel::RGB24, ew, eh);
        let yuv = frame::Video::new(Pixel::YUV420P, ew, eh);
        Ok(Session {
            octx,
            encoder,
            scaler,
            rgb,
            yuv,
            encoder_tb,
            stream_tb,
            next_pts: 0,
            _heap: heap,
        })
    }

    fn finish(mut self, path: &Path) -> Result<()> {
        let encode_err = |what: &str, e: ffmpeg_next::Error| VideoError::Encode {
            path: path.to_path_buf(),
            reason: format!("{what}: {e}"),
        };
        let Some(mut s) = self.session.take() else {
            return Err(VideoError::Encode {
                path: path.to_path_buf(),
                reason: "no frames were written".into(),
            });
        };
        s.encoder
            .send_eof()
            .map_err(|e| encode_err("flushing the encoder", e))?;
        s.drain().map_err(|e| encode_err("muxing", e))?;
        s.octx
            .write_trailer()
            .map_err(|e| encode_err("writing the trailer", e))?;
        // Closes the file before it is renamed.
        drop(s);
        publish_permissions(&self.temp, path, false)?;
        self.temp
            .persist(path)
            .map_err(|e| VideoError::io(path, "renaming the finished video into place", e.error))?;
        Ok(())
    }
}

impl Session {
    /// Moves every packet the encoder has ready into the muxer.
    fn drain(&mut self) -> std::result::Result<(), ffmpeg_next::Error> {
        let mut packet = Packet::empty();
        loop {
            match self.encoder.receive_packet(&mut packet) {
                Ok(()) => {
                    packet.set_stream(0);
                    packet.rescale_ts(self.encoder_tb, self.stream_tb);
                    packet.write_interleaved(&mut self.octx)?;
                }
                Err(ffmpeg_next::Error::Eof)
                | Err(ffmpeg_next::Error::Other {
                    errno: ffmpeg_next::util::error::EAGAIN,
                }) => return Ok(()),
                Err(e) => return Err(e),
            }
        }
    }
}

/// Copies a packed RGB8 image into an FFmpeg frame (whose rows may be padded),
/// repeating the last column and row into any extra size of the frame. `false`
/// if the frame's buffer is missing or too small (ffmpeg-next ignores allocation
/// failures).
fn fill_padded(dst: &mut frame::Video, src: &RgbImage) -> bool {
    let (fw, fh) = (dst.width() as usize, dst.height() as usize);
    let (w, h) = (src.width as usize, src.height as usize);
    let stride = dst.stride(0);
    if dst.planes() == 0 || fw < w || fh < h || stride < fw * 3 || dst.data(0).len() < stride * fh {
        return false;
    }
    let plane = dst.data_mut(0);
    for y in 0..fh {
        let sy = y.min(h - 1);
        let src_row = &src.data[sy * w * 3..(sy + 1) * w * 3];
        let dst_row = &mut plane[y * stride..y * stride + fw * 3];
        dst_row[..w * 3].copy_from_slice(src_row);
        for x in w..fw {
            dst_row[x * 3..x * 3 + 3].copy_from_slice(&src_row[(w - 1) * 3..w * 3]);
        }
    }
    true
}

/// A frame rate as a fraction, exact for the NTSC rates (30000/1001 etc.).
fn frame_rate(fps: f64) -> Rational {
    for den in [1, 1001] {
        let num = (fps * den as f64).round();
        if (num / den as f64 - fps).abs() < 1e-9 * fps && num <= i32::MAX as f64 {
            return Rational::new(num as i32, den);
        }
    }
    Rational::from(fps)
}

/// A folder of numbered PNG files.
struct PngWriter {
    dir: TempDir,
    _partial: PartialGuard,
    count: u64,
}

impl PngWriter {
    fn create(path: &Path) -> Result<PngWriter> {
        check_replaceable_folder(path)?;
        let (parent, prefix) = temp_location(path)?;
        let (dir, partial) = PartialGuard::create(
            || {
                tempfile::Builder::new()
                    .prefix(&prefix)
                    .suffix(TEMP_SUFFIX)
                    .tempdir_in(&parent)
            },
            |d| d.path().to_path_buf(),
        )
        .map_err(|e| VideoError::io(&parent, "creating a temporary folder", e))?;
        Ok(PngWriter {
            dir,
            _partial: partial,
            count: 0,
        })
    }

    fn write(&mut self, frame: &RgbImage) -> Result<()> {
        let file = self.dir.path().join(png_name(self.count));
        while_locked(|| {
            image::save_buffer_with_format(
                &file,
                &frame.data,
                frame.width,
                frame.height,
                image::ExtendedColorType::Rgb8,
                image::ImageFormat::Png,
            )
        })
        .map_err(|e| VideoError::Image {
            path: file.clone(),
            reason: e.to_string(),
        })?;
        self.count += 1;
        Ok(())
    }

    fn finish(self, path: &Path) -> Result<()> {
        let dir = self.dir;
        check_replaceable_folder(path)?;
        publish_permissions(dir.path(), path, true)?;
        let rename_err = |e| VideoError::io(path, "renaming the finished folder into place", e);
        if path.exists() {
            // A folder cannot be swapped in one rename while the old one has
            // files: move the old one aside, move the new one in, then delete the
            // old one, putting it back if the second step fails.
            let (parent, prefix) = temp_location(path)?;
            let aside = tempfile::Builder::new()
                .prefix(&prefix)
                .suffix(".old")
                .tempdir_in(&parent)
                .map_err(|e| VideoError::io(&parent, "creating a temporary folder", e))?;
            let aside = aside.keep();
            std::fs::rename(path, &aside).map_err(rename_err)?;
            if let Err(e) = std::fs::rename(dir.path(), path) {
                let _ = std::fs::rename(&aside, path);
                let _ = std::fs::remove_dir_all(&aside);
                return Err(rename_err(e));
            }
            let _ = dir.keep();
            let _ = std::fs::remove_dir_all(&aside);
        } else {
            std::fs::rename(dir.path(), path).map_err(rename_err)?;
            let _ = dir.keep();
        }
        Ok(())
    }
}

fn png_name(index: u64) -> String {
    format!("{index:06}.png")
}

/// An existing output folder may be replaced only if it looks like an earlier
/// output (nothing but `NNNNNN.png` files), so a typo cannot wipe a folder of
/// the user's own files.
fn check_replaceable_folder(path: &Path) -> Result<()> {
    let meta = match std::fs::symlink_metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(VideoError::io(path, "reading the output folder", e)),
    };
    let refuse = |reason: &str| {
        Err(VideoError::Unsupported {
            path: path.to_path_buf(),
            reason: reason.into(),
        })
    };
    if !meta.is_dir() {
        return refuse("exists and is not a folder; refusing to replace it with PNG frames");
    }
    let entries = std::fs::read_dir(path)
        .map_err(|e| VideoError::io(path, "reading the output folder", e))?;
    for entry in entries {
        let entry = entry.map_err(|e| VideoError::io(path, "reading the output folder", e))?;
        let name = entry.file_name();
        let name = name.to_string_lossy();
        let is_frame = name.len() == 10
            && name.ends_with(".png")
            && name[..6].bytes().all(|b| b.is_ascii_digit())
            && entry.file_type().is_ok_and(|t| t.is_file());
        if !is_frame {
            return refuse(
                "exists and holds files other than NNNNNN.png frames; refusing to replace it",
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_from_paths() {
        assert_eq!(OutputKind::from_path("a/b.MP4").unwrap(), OutputKind::Mp4);
        assert_eq!(OutputKind::from_path("b.webm").unwrap(), OutputKind::WebM);
        assert_eq!(
            OutputKind::from_path("frames").unwrap(),
            OutputKind::PngFolder
        );
        let err = OutputKind::from_path("x.avi").unwrap_err().to_string();
        assert!(err.contains("x.avi") && err.contains(".avi"), "{err}");
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path().join("out.d");
        std::fs::create_dir(&d).unwrap();
        assert_eq!(OutputKind::from_path(&d).unwrap(), OutputKind::PngFolder);
    }

    #[test]
    fn frame_rates_are_exact_fractions() {
        assert_eq!(frame_rate(24.0), Rational::new(24, 1));
        assert_eq!(frame_rate(30000.0 / 1001.0), Rational::new(30000, 1001));
        assert_eq!(frame_rate(12.5), Rational::new(25, 2));
        assert_eq!(frame_rate(29.97), Rational::new(2997, 100));
    }

    #[test]
    fn refuses_to_replace_foreign_folders() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("frames");
        std::fs::create_dir(&out).unwrap();
        std::fs::write(out.join("000000.png"), b"x").unwrap();
        assert!(check_replaceable_folder(&out).is_ok());
        std::fs::write(out.join("notes.txt"), b"mine").unwrap();
        let err = check_replaceable_folder(&out).unwrap_err().to_string();
        assert!(err.contains("frames") && err.contains("refusing"), "{err}");
    }
}
