//! swscale wrapper: pixel-format conversion with explicit colour handling.

use ffmpeg_next::ffi;
use ffmpeg_next::format::Pixel;
use ffmpeg_next::software::scaling::{Context, Flags};
use ffmpeg_next::util::color;
use ffmpeg_next::{frame, Error};

/// Flags for decoding (YUV to RGB24).
///
/// ACCURATE_RND keeps swscale off its unscaled fast path, which takes the
/// nearest chroma sample; FULL_CHR_H_INT interpolates chroma to every output
/// pixel. With both, the filter decides how subsampled chroma is upsampled;
/// Lanczos is the filter closest to a proxy's exact renders at face edges
/// (the filters compared: docs/measurements.md, History of choices,
/// Decoding: one pixel path). Most proxy frames (yuv420p, nv12) do not come
/// here: `ffmpeg_source` hands them to the solver's own conversion.
pub(crate) const DECODE_SCALE_FLAGS: Flags = Flags::LANCZOS
    .union(Flags::ACCURATE_RND)
    .union(Flags::FULL_CHR_H_INT);

/// Flags for encoding (RGB24 to YUV 4:2:0): FULL_CHR_H_INP filters chroma from
/// every input pixel instead of every other one.
pub(crate) const ENCODE_SCALE_FLAGS: Flags = Flags::BICUBIC
    .union(Flags::ACCURATE_RND)
    .union(Flags::FULL_CHR_H_INP);

/// How YUV samples map to RGB: matrix and range. Ignored for RGB and palette
/// formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct YuvColour {
    /// The matrix coefficients (BT.601, BT.709, ...); `Unspecified` means BT.601,
    /// as FFmpeg assumes.
    pub matrix: color::Space,
    /// Full ("JPEG", 0–255) rather than limited ("MPEG", 16–235) range.
    pub full_range: bool,
}

impl YuvColour {
    /// BT.601 limited range: what this crate writes, and what untagged SD video is
    /// taken to be.
    pub const BT601_LIMITED: YuvColour = YuvColour {
        matrix: color::Space::SMPTE170M,
        full_range: false,
    };

    /// The colour of a decoded frame, from its tags and its pixel format.
    pub fn of_frame(frame: &frame::Video) -> YuvColour {
        // The deprecated YUVJ formats mean full range even when the tag is unset.
        let jpeg_format = matches!(
            frame.format(),
            Pixel::YUVJ420P | Pixel::YUVJ422P | Pixel::YUVJ444P | Pixel::YUVJ440P | Pixel::YUVJ411P
        );
        YuvColour {
            matrix: frame.color_space(),
            full_range: jpeg_format || frame.color_range() == color::Range::JPEG,
        }
    }
}

impl YuvColour {
    /// The same colour for the solver's YUV conversion, which knows the
    /// BT.601, BT.709 and BT.2020 matrices; `None` for others (they go
    /// through swscale). Untagged video is BT.601, as FFmpeg assumes and as
    /// [`proxypose_solver::YuvColour::from_tags`] rules for the page too.
    pub fn solver(&self) -> Option<proxypose_solver::YuvColour> {
        use proxypose_solver::YuvMatrix;
        let matrix = match self.matrix {
            color::Space::Unspecified
            | color::Space::BT470BG
            | color::Space::SMPTE170M
            | color::Space::FCC => YuvMatrix::Bt601,
            color::Space::BT709 => YuvMatrix::Bt709,
            color::Space::BT2020NCL => YuvMatrix::Bt2020,
            _ => return None,
        };
        Some(proxypose_solver::YuvColour {
            matrix,
            full_range: self.full_range,
        })
    }
}

/// One endpoint of a conversion.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Plane {
    pub format: Pixel,
    pub width: u32,
    pub height: u32,
}

/// An swscale context set up for one source and destination.
pub(crate) struct Scaler {
    ctx: Context,
    src: Plane,
    src_colour: YuvColour,
}

// SAFETY: an SwsContext is plain heap state with no thread affinity; ffmpeg-next
// only leaves `Send` off because it holds a raw pointer. `Scaler` is used through
// `&mut` only, so it is never touched from two threads at once.
unsafe impl Send for Scaler {}

impl Scaler {
    /// A converter from `src` to `dst` with the given flags and colour handling.
    pub fn new(
        src: Plane,
        src_colour: YuvColour,
        dst: Plane,
        dst_colour: YuvColour,
        flags: Flags,
    ) -> Result<Scaler, Error> {
        let mut ctx = Context::get(
            src.format, src.width, src.height, dst.format, dst.width, dst.height, flags,
        )?;
        // SAFETY: the context pointer is valid for the life of `ctx`, and
        // sws_getCoefficients returns pointers to static tables (any input
        // out of range maps to the default table).
        unsafe {
            let inv_table = ffi::sws_getCoefficients(matrix_code(src_colour.matrix));
            let table = ffi::sws_getCoefficients(matrix_code(dst_colour.matrix));
            // Returns -1 when neither side is YUV (e.g. PAL8 to RGB24); the
            // defaults then stand, which is right, so the result is not checked.
            ffi::sws_setColorspaceDetails(
                ctx.as_mut_ptr(),
                inv_table,
                i32::from(src_colour.full_range),
                table,
                i32::from(dst_colour.full_range),
                0,
                1 << 16,
                1 << 16,
            );
        }
        Ok(Scaler {
            ctx,
            src,
            src_colour,
        })
    }

    /// Whether this scaler was made for frames like `frame`.
    pub fn fits(&self, frame: &frame::Video, colour: YuvColour) -> bool {
        self.src.format == frame.format()
            && self.src.width == frame.width()
            && self.src.height == frame.height()
            && self.src_colour == colour
    }

    /// Converts `src` into `dst`, allocating `dst` on first use.
    pub fn run(&mut self, src: &frame::Video, dst: &mut frame::Video) -> Result<(), Error> {
        self.ctx.run(src, dst)
    }
}

/// swscale's colour-space code (it uses the AVColorSpace numbers).
fn matrix_code(space: color::Space) -> i32 {
    ffi::AVColorSpace::from(space) as i32
}
