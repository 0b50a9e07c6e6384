//! Decoding video files in-process with FFmpeg's libraries.

use std::path::{Path, PathBuf};

use ffmpeg_next::codec::packet::side_data::Type as SideDataType;
use ffmpeg_next::format::Pixel;
use ffmpeg_next::{codec, decoder, ffi, format, frame, media, Packet};

use proxypose_solver::image::rotate_clockwise;
use proxypose_solver::Yuv420Ref;

use super::scaler::{Plane, Scaler, YuvColour, DECODE_SCALE_FLAGS};
use super::{
    decoder_threading, ffmpeg_url, init_ffmpeg, rgb_len, FrameSource, Picture, Result, RgbImage,
    VideoError, VideoInfo,
};

/// Frames of a video file, decoded by FFmpeg and converted to RGB8 by swscale.
///
/// Holds the demuxer, the decoder and two frame buffers; nothing grows with the
/// number of frames read.
pub struct FfmpegSource {
    path: PathBuf,
    info: VideoInfo,
    input: format::context::Input,
    stream_index: usize,
    decoder: decoder::Video,
    scaler: Option<Scaler>,
    decoded: frame::Video,
    rgb: frame::Video,
    /// Size of the frames before rotation; fixed by the first decoded frame.
    coded_size: (u32, u32),
    /// The first frame, decoded by `open` to prove the video has one.
    pending: Option<Picture>,
    eof_sent: bool,
    finished: bool,
    frames_read: u64,
}

impl FfmpegSource {
    /// Opens `path` with FFmpeg, picks its best video stream and decodes the first
    /// frame, with as many decoding threads as FFmpeg picks for the machine.
    pub fn open(path: impl AsRef<Path>) -> Result<FfmpegSource> {
        Self::open_with_threads(path, 0)
    }

    /// [`open`](Self::open) with `threads` decoding threads
    /// ([`decoder_threading`]: 0 lets FFmpeg pick, 1 decodes on the calling
    /// thread); every count gives the same pixels.
    pub fn open_with_threads(path: impl AsRef<Path>, threads: usize) -> Result<FfmpegSource> {
        init_ffmpeg();
        let path = path.as_ref();
        if !path.exists() {
            return Err(VideoError::NotFound {
                path: path.to_path_buf(),
            });
        }
        let unreadable = |e: ffmpeg_next::Error| VideoError::Unreadable {
            path: path.to_path_buf(),
            // FFmpeg says the same for a text file and for an MP4 cut short
            // before its index: name both, since the second is the common one.
            reason: if e == ffmpeg_next::Error::InvalidData {
                format!("{e}: not a video, or one that is truncated or damaged")
            } else {
                e.to_string()
            },
        };
        let input = open_input(&ffmpeg_url(path)?).map_err(unreadable)?;
        let stream =
            input
                .streams()
                .best(media::Type::Video)
                .ok_or_else(|| VideoError::NoVideoStream {
                    path: path.to_path_buf(),
                })?;
        let stream_index = stream.index();
        let fps = [stream.avg_frame_rate(), stream.rate()]
            .into_iter()
            .find(|r| r.numerator() > 0 && r.denominator() > 0)
            .map(f64::from);
        let frame_count = frame_count_hint(&input, &stream, fps);
        let rotation = stream_rotation(&stream);

        let mut ctx =
            codec::context::Context::from_parameters(stream.parameters()).map_err(unreadable)?;
        ctx.set_threading(decoder_threading(threads));
        let decoder = ctx.decoder().video().map_err(unreadable)?;
        let format = format!(
            "{} in {}",
            decoder
                .codec()
                .map(|c| c.name().to_owned())
                .unwrap_or_else(|| "unknown codec".into()),
            input.format().name()
        );

        let mut source = FfmpegSource {
            path: path.to_path_buf(),
            info: VideoInfo {
                width: 0,
                height: 0,
                fps,
                frame_count,
                rotation,
                format,
                warnings: Vec::new(),
            },
            input,
            stream_index,
            decoder,
            scaler: None,
            decoded: frame::Video::empty(),
            rgb: frame::Video::empty(),
            coded_size: (0, 0),
            pending: None,
            eof_sent: false,
            finished: false,
            frames_read: 0,
        };
        match source.decode_next()? {
            Some(first) => {
                source.info.width = first.width();
                source.info.height = first.height();
                source.pending = Some(first);
                Ok(source)
            }
            None => Err(VideoError::NoFrames {
                path: path.to_path_buf(),
            }),
        }
    }

    fn decode_error(&self, step: &str, e: ffmpeg_next::Error) -> VideoError {
        VideoError::Decode {
            path: self.path.clone(),
            frame: self.frames_read + u64::from(self.pending.is_some()),
            reason: format!("{step}: {e}"),
        }
    }

    /// Runs the send-packet / receive-frame loop until one frame comes out or the
    /// decoder is drained.
    fn decode_next(&mut self) -> Result<Option<Picture>> {
        if self.finished {
            return Ok(None);
        }
        loop {
            match self.decoder.receive_frame(&mut self.decoded) {
                Ok(()) => {
                    let frame = self.convert();
                    self.finished = frame.is_err();
                    return frame.map(Some);
                }
                Err(ffmpeg_next::Error::Eof) => {
                    self.finished = true;
                    return Ok(None);
                }
                Err(ffmpeg_next::Error::Other {
                    errno: ffmpeg_next::util::error::EAGAIN,
                }) if !self.eof_sent => {}
                Err(e) => {
                    self.finished = true;
                    return Err(self.decode_error("decoding", e));
                }
            }
            if let Err(e) = self.feed() {
                self.finished = true;
                return Err(e);
            }
        }
    }

    /// Sends the next packet of our stream to the decoder, or end-of-stream once
    /// the file is exhausted (which makes the decoder give up its delayed frames).
    fn feed(&mut self) -> Result<()> {
        loop {
            // A fresh packet each time: av_read_frame does not release what a
            // reused packet still holds, so skipped packets would leak.
            let mut packet = Packet::empty();
            match packet.read(&mut self.input) {
                Ok(()) if packet.stream() == self.stream_index => {
                    return self
                        .decoder
                        .send_packet(&packet)
                        .map_err(|e| self.decode_error("decoding", e));
                }
                Ok(()) => continue,
                Err(ffmpeg_next::Error::Eof) => {
                    self.eof_sent = true;
                    return self
                        .decoder
                        .send_eof()
                        .map_err(|e| self.decode_error("decoding", e));
                }
                Err(e) => {
                    return Err(self.decode_error("reading the file (truncated or corrupt?)", e))
                }
            }
        }
    }

    /// The frame in `self.decoded` as a [`Picture`].
    ///
    /// 4:2:0 frames (nearly every proxy: H.264 yuv420p) stay YUV for the
    /// solver's own conversion, the one the page uses on WebCodecs' planes
    /// of the same file, so both shells hand the tracker the same pixels
    /// (rotated ones are converted here, then turned); other formats go
    /// through swscale.
    fn convert(&mut self) -> Result<Picture> {
        let (w, h) = (self.decoded.width(), self.decoded.height());
        if w == 0 || h == 0 || self.decoded.format() == Pixel::None {
            return Err(self.decode_error("decoding", ffmpeg_next::Error::InvalidData));
        }
        if self.coded_size == (0, 0) {
            self.coded_size = (w, h);
        }
        let colour = YuvColour::of_frame(&self.decoded);
        if (w, h) == self.coded_size {
            if let Some(yuv) = self.planes_420(colour)? {
                if self.info.rotation.is_multiple_of(360) {
                    return Ok(Picture::Yuv420(yuv));
                }
                let img = yuv.as_yuv().to_rgb();
                return Ok(Picture::Rgb(rotate_clockwise(img, self.info.rotation)));
            }
        }
        if !self
            .scaler
            .as_ref()
            .is_some_and(|s| s.fits(&self.decoded, colour))
        {
            // A mid-stream size change is scaled back to the first frame's size, so
            // that every frame a caller sees has the size `info` promised.
            let (ow, oh) = self.coded_size;
            let scaler = Scaler::new(
                Plane {
                    format: self.decoded.format(),
                    width: w,
                    height: h,
                },
                colour,
                Plane {
                    format: Pixel::RGB24,
                    width: ow,
                    height: oh,
                },
                YuvColour {
                    matrix: colour.matrix,
                    full_range: true,
                },
                DECODE_SCALE_FLAGS,
            )
            .map_err(|e| self.decode_error("converting to RGB", e))?;
            self.scaler = Some(scaler);
        }
        if let Some(scaler) = self.scaler.as_mut() {
            if let Err(e) = scaler.run(&self.decoded, &mut self.rgb) {
                return Err(self.decode_error("converting to RGB", e));
            }
        }
        let (ow, oh) = self.coded_size;
        let packed = copy_packed_rgb(&self.rgb, ow, oh).ok_or_else(|| {
            self.decode_error("converting to RGB", ffmpeg_next::Error::InvalidData)
        })?;
        Ok(Picture::Rgb(rotate_clockwise(packed, self.info.rotation)))
    }

    /// The planes of a `yuv420p`/`yuvj420p`/`nv12` frame, taken out of
    /// `self.decoded`, or `None` for any other format (or a matrix the
    /// solver does not know).
    fn planes_420(&mut self, colour: YuvColour) -> Result<Option<YuvPicture>> {
        let Some(colour) = colour.solver() else {
            return Ok(None);
        };
        if !matches!(
            self.decoded.format(),
            Pixel::YUV420P | Pixel::YUVJ420P | Pixel::NV12
        ) {
            return Ok(None);
        }
        let frame = std::mem::replace(&mut self.decoded, frame::Video::empty());
        match YuvPicture::new(frame, colour) {
            Ok(p) => Ok(Some(p)),
            Err(e) => Err(VideoError::Decode {
                path: self.path.clone(),
                frame: self.frames_read + u64::from(self.pending.is_some()),
                reason: format!("converting to RGB: {e}"),
            }),
        }
    }
}

/// Opens a media file as `format::input` does, but skips
/// `avformat_find_stream_info` where the container's header already says
/// all that decoding uses: an MP4/MOV with one video stream whose size, frame
/// rate and frame count its index gives. Probing would decode a frame and
/// throw it away, a few ms of each run; anything else is probed as before.
fn open_input(url: &str) -> std::result::Result<format::context::Input, ffmpeg_next::Error> {
    let c_url = std::ffi::CString::new(url).map_err(|_| ffmpeg_next::Error::InvalidData)?;
    // SAFETY: the calls follow FFmpeg's API: `ps` starts null, is filled by
    // a successful avformat_open_input and is closed on every failure after
    // it; the stream pointers read belong to that context.
    unsafe {
        let mut ps = std::ptr::null_mut();
        let r = ffi::avformat_open_input(
            &mut ps,
            c_url.as_ptr(),
            std::ptr::null_mut(),
            std::ptr::null_mut(),
        );
        if r < 0 {
            return Err(ffmpeg_next::Error::from(r));
        }
        if !header_suffices(ps) {
            let r = ffi::avformat_find_stream_info(ps, std::ptr::null_mut());
            if r < 0 {
                ffi::avformat_close_input(&mut ps);
                return Err(ffmpeg_next::Error::from(r));
            }
        }
        Ok(format::context::Input::wrap(ps))
    }
}

/// Whether an opened (unprobed) input's header is enough to decode it: see
/// [`open_input`].
///
/// # Safety
/// `ps` must be a context that `avformat_open_input` opened.
unsafe fn header_suffices(ps: *mut ffi::AVFormatContext) -> bool {
    let ctx = &*ps;
    let name = std::ffi::CStr::from_ptr((*ctx.iformat).name).to_string_lossy();
    if !name.split(',').any(|n| n == "mov" || n == "mp4") {
        return false;
    }
    let streams = std::slice::from_raw_parts(ctx.streams, ctx.nb_streams as usize);
    let mut video = streams
        .iter()
        .map(|&st| &*st)
        .filter(|st| (*st.codecpar).codec_type == ffi::AVMediaType::AVMEDIA_TYPE_VIDEO);
    let (Some(st), None) = (video.next(), video.next()) else {
        return false;
    };
    let par = &*st.codecpar;
    par.codec_id != ffi::AVCodecID::AV_CODEC_ID_NONE
        && par.width > 0
        && par.height > 0
        && st.avg_frame_rate.num > 0
        && st.avg_frame_rate.den > 0
        && st.nb_frames > 0
}

/// A decoded 4:2:0 frame's planes, left in the decoder's reference-counted
/// buffer instead of copied out: the decoder takes the next frame's buffer
/// from its pool, so handing a frame to another thread costs no copy of its
/// pixels.
pub struct YuvPicture {
    frame: frame::Video,
    colour: proxypose_solver::YuvColour,
}

impl std::fmt::Debug for YuvPicture {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("YuvPicture")
            .field("width", &self.width())
            .field("height", &self.height())
            .field("format", &self.frame.format())
            .field("colour", &self.colour)
            .finish()
    }
}

impl YuvPicture {
    /// Checks once that the frame's planes make a [`Yuv420Ref`], so that
    /// [`as_yuv`](Self::as_yuv) cannot fail.
    fn new(
        frame: frame::Video,
        colour: proxypose_solver::YuvColour,
    ) -> std::result::Result<Self, proxypose_solver::SolveError> {
        planes_of(&frame, colour)?;
        Ok(YuvPicture { frame, colour })
    }

    /// The planes as the solver reads them.
    pub fn as_yuv(&self) -> Yuv420Ref<'_> {
        planes_of(&self.frame, self.colour).expect("planes checked when the picture was made")
    }

    /// Width, px.
    pub fn width(&self) -> u32 {
        self.frame.width()
    }

    /// Height, px.
    pub fn height(&self) -> u32 {
        self.frame.height()
    }
}

/// The planes of a `yuv420p`/`yuvj420p`/`nv12` frame.
fn planes_of(
    f: &frame::Video,
    colour: proxypose_solver::YuvColour,
) -> std::result::Result<Yuv420Ref<'_>, proxypose_solver::SolveError> {
    let (w, h) = (f.width(), f.height());
    if f.format() == Pixel::NV12 {
        Yuv420Ref::nv12(w, h, f.data(0), f.stride(0), f.data(1), f.stride(1), colour)
    } else {
        Yuv420Ref::new(
            w,
            h,
            f.data(0),
            f.stride(0),
            f.data(1),
            f.data(2),
            f.stride(1),
            colour,
        )
    }
}

impl FrameSource for FfmpegSource {
    fn info(&self) -> &VideoInfo {
        &self.info
    }

    fn path(&self) -> &Path {
        &self.path
    }

    fn next_frame(&mut self) -> Result<Option<RgbImage>> {
        Ok(self.next_picture()?.map(Picture::into_rgb))
    }

    fn next_picture(&mut self) -> Result<Option<Picture>> {
        let frame = match self.pending.take() {
            Some(f) => Some(f),
            None => self.decode_next()?,
        };
        if frame.is_some() {
            self.frames_read += 1;
        }
        Ok(frame)
    }

    fn frames_read(&self) -> u64 {
        self.frames_read
    }
}

/// Copies an RGB24 frame row by row: FFmpeg pads rows to its alignment, so the
/// stride is often more than `width * 3`.
fn copy_packed_rgb(rgb: &frame::Video, width: u32, height: u32) -> Option<RgbImage> {
    if rgb.planes() == 0 || height == 0 {
        return None;
    }
    let row = width as usize * 3;
    let stride = rgb.stride(0);
    let plane = rgb.data(0);
    let len = rgb_len(width, height)?;
    if stride < row || plane.len() < stride * (height as usize - 1) + row {
        return None;
    }
    let mut data = Vec::with_capacity(len);
    for y in 0..height as usize {
        data.extend_from_slice(&plane[y * stride..y * stride + row]);
    }
    Some(RgbImage {
        width,
        height,
        data,
    })
}

/// The clockwise rotation, in whole quarter turns, that shows the stream upright,
/// read from its display matrix as the `ffmpeg` CLI's autorotation reads it.
fn stream_rotation(stream: &format::stream::Stream) -> u32 {
    for side in stream.side_data() {
        if side.kind() != SideDataType::DisplayMatrix || side.data().len() < 36 {
            continue;
        }
        let mut m = [0i32; 9];
        for (v, b) in m.iter_mut().zip(side.data().chunks_exact(4)) {
            *v = i32::from_ne_bytes([b[0], b[1], b[2], b[3]]);
        }
        // SAFETY: `m` holds the 9 values av_display_rotation_get reads.
        let ccw = unsafe { ffi::av_display_rotation_get(m.as_ptr()) };
        if !ccw.is_finite() {
            return 0;
        }
        let cw = (-ccw).rem_euclid(360.0);
        let quarter = ((cw / 90.0).round() as u32) % 4;
        return quarter * 90;
    }
    0
}

/// The container's frame count, or one estimated from the duration.
fn frame_count_hint(
    input: &format::context::Input,
    stream: &format::stream::Stream,
    fps: Option<f64>,
) -> Option<u64> {
    if stream.frames() > 0 {
        return Some(stream.frames() as u64);
    }
    let fps = fps?;
    let seconds = if stream.duration() > 0 {
        stream.duration() as f64 * f64::from(stream.time_base())
    } else if input.duration() > 0 {
        input.duration() as f64 / f64::from(ffi::AV_TIME_BASE)
    } else {
        return None;
    };
    let n = (seconds * fps).round();
    (n.is_finite() && n >= 1.0).then_some(n as u64)
}
