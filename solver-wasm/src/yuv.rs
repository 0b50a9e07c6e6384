//! YUV 4:2:0 frames as decoders give them, and the one conversion to RGB that
//! every shell uses.
//!
//! Proxy videos are mostly H.264 yuv420p. FFmpeg (the CLI) and WebCodecs (the
//! page) decode the same file to the same planes byte for byte, but each then
//! had its own RGB conversion (swscale's filters, the canvas's), and the
//! differences sit exactly on face edges, where the corners come from. So the
//! shells hand the solver the planes and the conversion happens here, in
//! integer arithmetic, so it gives the same bytes natively and in WebAssembly.

use crate::error::SolveError;
use crate::image::RgbImage;

mod kernel;

use kernel::Kernel;

/// Matrix coefficients of the YUV → RGB conversion (ITU-R recommendation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum YuvMatrix {
    /// BT.601 (SMPTE 170M, BT.470BG): what FFmpeg and most encoders assume for
    /// untagged video.
    Bt601,
    /// BT.709 (HD).
    Bt709,
    /// BT.2020, non-constant luminance.
    Bt2020,
}

impl YuvMatrix {
    /// Luma weights `(kr, kb)`.
    fn weights(self) -> (f64, f64) {
        match self {
            YuvMatrix::Bt601 => (0.299, 0.114),
            YuvMatrix::Bt709 => (0.2126, 0.0722),
            YuvMatrix::Bt2020 => (0.2627, 0.0593),
        }
    }

    /// The matrix a stream tag names: FFmpeg's `AVColorSpace` names
    /// (`bt709`, `smpte170m`, `bt470bg`, `bt2020nc`, ...) and WebCodecs'
    /// `VideoColorSpace.matrix` values (`bt709`, `bt470bg`, `smpte170m`,
    /// `bt2020-ncl`). `None` for an unknown or unspecified tag, which
    /// [`YuvColour::from_tags`] resolves.
    pub fn from_tag(tag: &str) -> Option<YuvMatrix> {
        match tag.trim().to_ascii_lowercase().as_str() {
            "bt709" | "bt.709" => Some(YuvMatrix::Bt709),
            "bt601" | "bt.601" | "smpte170m" | "bt470bg" | "bt470m" | "fcc" => {
                Some(YuvMatrix::Bt601)
            }
            "bt2020" | "bt2020nc" | "bt2020-ncl" | "bt2020_ncl" | "bt2020c" => {
                Some(YuvMatrix::Bt2020)
            }
            _ => None,
        }
    }
}

/// How a frame's YUV samples map to RGB.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct YuvColour {
    /// Matrix coefficients.
    pub matrix: YuvMatrix,
    /// Full range (0–255) rather than limited (luma 16–235, chroma 16–240).
    pub full_range: bool,
}

impl Default for YuvColour {
    /// BT.601 limited range, what untagged video is taken to be.
    fn default() -> Self {
        YuvColour {
            matrix: YuvMatrix::Bt601,
            full_range: false,
        }
    }
}

impl YuvColour {
    /// The colour of a stream from its tags, the rule both shells follow:
    /// an unknown or missing matrix tag means BT.601 and a missing range means
    /// limited, as FFmpeg assumes (the sample proxies and most encoders' output
    /// are untagged BT.601 limited).
    pub fn from_tags(matrix: Option<&str>, full_range: Option<bool>) -> YuvColour {
        YuvColour {
            matrix: matrix
                .and_then(YuvMatrix::from_tag)
                .unwrap_or(YuvMatrix::Bt601),
            full_range: full_range.unwrap_or(false),
        }
    }
}

/// A borrowed YUV 4:2:0 frame (luma and two chroma planes at half resolution
/// both ways, rounded up), as FFmpeg's `yuv420p`/`nv12` and WebCodecs'
/// `I420`/`NV12` hold it.
#[derive(Debug, Clone, Copy)]
pub struct Yuv420Ref<'a> {
    /// Width of the picture, px.
    pub width: u32,
    /// Height of the picture, px.
    pub height: u32,
    /// Luma plane, `y_stride` bytes a row, `height` rows.
    pub y: &'a [u8],
    /// Cb plane, `uv_stride` bytes a row, `ceil(height / 2)` rows.
    pub u: &'a [u8],
    /// Cr plane, same layout as `u`.
    pub v: &'a [u8],
    /// Bytes from one luma row to the next (≥ width).
    pub y_stride: usize,
    /// Bytes from one chroma row to the next.
    pub uv_stride: usize,
    /// Bytes from one chroma sample to the next in a row: 1 for planar
    /// (`I420`), 2 for interleaved (`NV12`, where `u` starts at the first byte
    /// of the shared plane and `v` at the second).
    pub uv_step: usize,
    /// Matrix and range.
    pub colour: YuvColour,
}

impl<'a> Yuv420Ref<'a> {
    /// Wraps three planes (`I420`), checking their sizes.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        width: u32,
        height: u32,
        y: &'a [u8],
        y_stride: usize,
        u: &'a [u8],
        v: &'a [u8],
        uv_stride: usize,
        colour: YuvColour,
    ) -> Result<Self, SolveError> {
        Self::with_step(width, height, y, y_stride, u, v, uv_stride, 1, colour)
    }

    /// Wraps a luma plane and an interleaved chroma plane (`NV12`: U V U V
    /// ...), checking their sizes.
    pub fn nv12(
        width: u32,
        height: u32,
        y: &'a [u8],
        y_stride: usize,
        uv: &'a [u8],
        uv_stride: usize,
        colour: YuvColour,
    ) -> Result<Self, SolveError> {
        let v = uv.get(1..).unwrap_or(&[]);
        Self::with_step(width, height, y, y_stride, uv, v, uv_stride, 2, colour)
    }

    #[allow(clippy::too_many_arguments)]
    fn with_step(
        width: u32,
        height: u32,
        y: &'a [u8],
        y_stride: usize,
        u: &'a [u8],
        v: &'a [u8],
        uv_stride: usize,
        uv_step: usize,
        colour: YuvColour,
    ) -> Result<Self, SolveError> {
        let (w, h) = (width as usize, height as usize);
        if w == 0 || h == 0 {
            return Err(SolveError::InvalidFrame(format!(
                "a {width}x{height} frame is empty"
            )));
        }
        let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
        let need = |stride: usize, row: usize, rows: usize| {
            stride
                .checked_mul(rows - 1)
                .and_then(|n| n.checked_add(row))
        };
        // The last chroma sample of a row is read at (cw − 1) · step.
        let crow = (cw - 1) * uv_step + 1;
        if y_stride < w || uv_stride < crow + (uv_step - 1) {
            return Err(SolveError::InvalidFrame(format!(
                "a {width}x{height} YUV 4:2:0 frame needs strides of at least {w} and {} bytes, got {y_stride} and {uv_stride}",
                crow + uv_step - 1
            )));
        }
        let (ny, nc) = match (need(y_stride, w, h), need(uv_stride, crow, ch)) {
            (Some(a), Some(b)) => (a, b),
            _ => {
                return Err(SolveError::InvalidFrame(format!(
                    "{width}x{height} is too large"
                )))
            }
        };
        if y.len() < ny || u.len() < nc || v.len() < nc {
            return Err(SolveError::InvalidFrame(format!(
                "a {width}x{height} YUV 4:2:0 frame needs planes of {ny}, {nc} and {nc} bytes, got {}, {} and {}",
                y.len(),
                u.len(),
                v.len()
            )));
        }
        Ok(Yuv420Ref {
            width,
            height,
            y,
            u,
            v,
            y_stride,
            uv_stride,
            uv_step,
            colour,
        })
    }

    /// Wraps one buffer holding the three planes back to back without row
    /// padding (`Y` then `U` then `V`), the default layout of WebCodecs'
    /// `VideoFrame.copyTo` for `I420` and of FFmpeg's raw `yuv420p`.
    pub fn packed(
        width: u32,
        height: u32,
        data: &'a [u8],
        colour: YuvColour,
    ) -> Result<Self, SolveError> {
        let (w, h) = (width as usize, height as usize);
        let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
        let (ny, nc) = (w * h, cw * ch);
        if data.len() != ny + 2 * nc {
            return Err(SolveError::InvalidFrame(format!(
                "a {width}x{height} I420 frame needs {} bytes, got {}",
                ny + 2 * nc,
                data.len()
            )));
        }
        let (y, rest) = data.split_at(ny);
        let (u, v) = rest.split_at(nc);
        Yuv420Ref::new(width, height, y, w, u, v, cw, colour)
    }

    /// Converts to packed RGB8 into `out` (resized as needed, its allocation
    /// reused). See [`yuv420_to_rgb`].
    pub fn to_rgb_into(&self, out: &mut RgbImage) {
        yuv420_to_rgb(self, out);
    }

    /// Converts to a new packed RGB8 image.
    pub fn to_rgb(&self) -> RgbImage {
        let mut out = RgbImage::new(self.width, self.height);
        yuv420_to_rgb(self, &mut out);
        out
    }
}

/// An owned YUV 4:2:0 frame (`I420`, rows unpadded): a decoder's planes
/// copied out of its reused buffers, to be detected on another thread.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Yuv420Frame {
    width: u32,
    height: u32,
    /// Luma, `width` bytes a row (private: [`as_yuv`](Self::as_yuv)
    /// relies on the sizes [`copy_of`](Self::copy_of) gave them).
    y: Vec<u8>,
    /// Cb and Cr, `ceil(width / 2)` bytes a row, `ceil(height / 2)` rows.
    u: Vec<u8>,
    v: Vec<u8>,
    /// Matrix and range.
    pub colour: YuvColour,
}

impl Yuv420Frame {
    /// Copies the planes of `f` (de-interleaving `NV12` chroma).
    pub fn copy_of(f: &Yuv420Ref<'_>) -> Self {
        let mut out = Yuv420Frame {
            width: 0,
            height: 0,
            y: Vec::new(),
            u: Vec::new(),
            v: Vec::new(),
            colour: f.colour,
        };
        out.copy_from(f);
        out
    }

    /// Makes this a copy of `f`, reusing its allocations.
    pub fn copy_from(&mut self, f: &Yuv420Ref<'_>) {
        let (w, h) = (f.width as usize, f.height as usize);
        let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
        self.y.clear();
        for r in 0..h {
            self.y
                .extend_from_slice(&f.y[r * f.y_stride..r * f.y_stride + w]);
        }
        for (out, plane) in [(&mut self.u, f.u), (&mut self.v, f.v)] {
            out.clear();
            for r in 0..ch {
                let row = &plane[r * f.uv_stride..];
                if f.uv_step == 1 {
                    out.extend_from_slice(&row[..cw]);
                } else {
                    out.extend((0..cw).map(|i| row[i * f.uv_step]));
                }
            }
        }
        (self.width, self.height, self.colour) = (f.width, f.height, f.colour);
    }

    /// Width of the picture, px.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height of the picture, px.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The frame as the borrowed planes the solver reads.
    pub fn as_yuv(&self) -> Yuv420Ref<'_> {
        let cw = (self.width as usize).div_ceil(2);
        Yuv420Ref {
            width: self.width,
            height: self.height,
            y: &self.y,
            u: &self.u,
            v: &self.v,
            y_stride: self.width as usize,
            uv_stride: cw,
            uv_step: 1,
            colour: self.colour,
        }
    }
}

/// Fractional bits of the conversion's fixed-point coefficients: 14 keeps
/// every intermediate of the widest matrix (BT.2020's blue) inside `i32`
/// with chroma at 6 fractional bits, and rounds coefficients to 1e-4.
const COEF_BITS: u32 = 14;

/// Fixed-point conversion coefficients: `R = cy (Y − y0) + crv V'`,
/// `G = cy (Y − y0) − cgu U' − cgv V'`, `B = cy (Y − y0) + cbu U'`, with
/// `U' = U − 128`, `V' = V − 128`, all scaled by `2^COEF_BITS`.
#[derive(Debug, Clone, Copy)]
struct Coefficients {
    y0: i32,
    cy: i32,
    crv: i32,
    cgu: i32,
    cgv: i32,
    cbu: i32,
}

impl Coefficients {
    fn new(c: YuvColour) -> Self {
        let (kr, kb) = c.matrix.weights();
        let kg = 1.0 - kr - kb;
        let (y0, ys, cs) = if c.full_range {
            (0, 1.0, 1.0)
        } else {
            (16, 255.0 / 219.0, 255.0 / 224.0)
        };
        let s = f64::from(1u32 << COEF_BITS);
        // Rounded once here: the per-pixel work is integer only, so the result
        // does not depend on the platform's floating point.
        let q = |x: f64| (x * s).round() as i32;
        Coefficients {
            y0,
            cy: q(ys),
            crv: q(cs * 2.0 * (1.0 - kr)),
            cgu: q(cs * 2.0 * (1.0 - kb) * kb / kg),
            cgv: q(cs * 2.0 * (1.0 - kr) * kr / kg),
            cbu: q(cs * 2.0 * (1.0 - kb)),
        }
    }
}

/// Lanczos-3 weights (×1024, summing to 1024) of the six chroma samples around
/// a luma sample that sits a quarter of a chroma sample *before* a chroma
/// sample (`p = i − 0.25`, taps `i − 3 ..= i + 2`); mirrored for a quarter
/// *after* (`p = i + 0.25`, taps `i − 2 ..= i + 3`).
///
/// Chroma sits at the centre of each 2×2 block of luma (the siting swscale
/// uses when FFmpeg turns RGB into yuv420p, which is how proxies are encoded),
/// so every luma row and column is a quarter of a chroma sample off its
/// nearest chroma. Lanczos-3 there reproduces swscale's
/// `lanczos+accurate_rnd+full_chroma_int` decode, the filter closest to a
/// proxy's exact renders at face edges, where the corners are measured (the
/// filters compared: docs/measurements.md, History of choices, Decoding: one
/// pixel path).
const LANCZOS_BEFORE: [i32; 6] = [8, -70, 278, 913, -136, 31];
const LANCZOS_AFTER: [i32; 6] = [31, -136, 913, 278, -70, 8];

// The horizontal passes (portable and SIMD) pair the taps of mirrored
// weights.
const _: () = {
    let mut t = 0;
    while t < 6 {
        assert!(LANCZOS_AFTER[t] == LANCZOS_BEFORE[5 - t]);
        t += 1;
    }
};

/// Fractional bits of the interpolated chroma handed to the matrix.
const CHROMA_BITS: u32 = 4;

/// Upper bounds of the largest of R, G and B that [`yuv420_to_rgb`] gives a
/// pixel, from bounds of its luma and chroma ([`at`](Self::at)).
///
/// Exact in the conversion's own integers: every channel is monotone in the
/// luma and in each interpolated chroma value, and an interpolated value is
/// bounded by its taps' positive weights on one end of its range and their
/// negative weights on the other; so a block whose bound is below a level
/// holds no pixel at or above it, which lets detection skip converting it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PeakBound {
    k: Coefficients,
    /// The positive part of the chroma filter's 2-D weights (×2^20) and the
    /// negative part.
    pos: i64,
    neg: i64,
}

impl PeakBound {
    pub(crate) fn new(colour: YuvColour) -> Self {
        // The outer products of the horizontal and vertical taps: the largest
        // positive part over the siting combinations bounds them all (each
        // sums to 2^20, so the negative part is 2^20 minus it).
        let pos = [LANCZOS_BEFORE, LANCZOS_AFTER]
            .iter()
            .flat_map(|h| [LANCZOS_BEFORE, LANCZOS_AFTER].map(move |v| (*h, v)))
            .map(|(h, v)| {
                h.iter()
                    .flat_map(|&a| v.iter().map(move |&b| i64::from((a * b).max(0))))
                    .sum::<i64>()
            })
            .max()
            .unwrap_or(0);
        PeakBound {
            k: Coefficients::new(colour),
            pos,
            neg: (1i64 << 20) - pos,
        }
    }

    /// The bound for a pixel whose luma is at most `y_max` and whose chroma
    /// filter taps all read centred samples (value − 128) within `u` and `v`
    /// (inclusive ranges).
    #[inline]
    pub(crate) fn at(&self, y_max: u8, u: (i32, i32), v: (i32, i32)) -> i32 {
        let k = &self.k;
        let chroma_round = 1i64 << (20 - CHROMA_BITS - 1);
        let interp = |hi: i32, lo: i32| {
            (self.pos * i64::from(hi) + self.neg * i64::from(lo) + chroma_round)
                >> (20 - CHROMA_BITS)
        };
        let (u_hi, u_lo) = (interp(u.1, u.0), interp(u.0, u.1));
        let (v_hi, v_lo) = (interp(v.1, v.0), interp(v.0, v.1));
        let l = ((i64::from(y_max) - i64::from(k.y0)) * i64::from(k.cy)) << CHROMA_BITS;
        let round = 1i64 << (COEF_BITS + CHROMA_BITS - 1);
        let shift = COEF_BITS + CHROMA_BITS;
        let r = (l + i64::from(k.crv) * v_hi + round) >> shift;
        let g = (l - i64::from(k.cgu) * u_lo - i64::from(k.cgv) * v_lo + round) >> shift;
        let b = (l + i64::from(k.cbu) * u_hi + round) >> shift;
        r.max(g).max(b).clamp(0, 255) as i32
    }
}

/// Converts a YUV 4:2:0 frame to packed RGB8 (rounded, clamped to 0–255).
///
/// Chroma is upsampled with a separable Lanczos-3 filter at its siting
/// (chroma at the centre of each 2×2 luma block, as swscale encodes it),
/// edges repeated; the arithmetic is integer, so native and WebAssembly
/// builds give the same bytes.
///
/// Written as whole-row passes over contiguous slices (each tap one
/// multiply-add over a shifted row) rather than per-pixel tap loops, so that
/// the compiler vectorises them: the sums are exact integers, so the order of
/// the passes cannot change a byte (a test holds it to the per-pixel
/// definition).
pub fn yuv420_to_rgb(f: &Yuv420Ref<'_>, out: &mut RgbImage) {
    // Reuses the buffer's allocation: a shell converts every frame into one.
    out.width = f.width;
    out.height = f.height;
    out.data.resize(f.width as usize * f.height as usize * 3, 0);
    RectConverter::default().convert(f, &mut out.data, 0..f.height as usize, 0..f.width as usize);
}

/// The conversion of [`yuv420_to_rgb`] restricted to a rectangle, with its
/// row buffers kept between calls: a pixel comes out with the bytes the
/// whole frame's conversion gives it, since each output pixel's sums read
/// the same (edge-clamped) chroma samples wherever the rectangle lies.
#[derive(Debug, Clone, Default)]
pub(crate) struct RectConverter {
    /// The chroma planes minus 128 over the rectangle's chroma window
    /// (packed, de-interleaved once: each chroma row is read by six taps of
    /// two luma rows).
    pu: Vec<i32>,
    pv: Vec<i32>,
    /// One luma row's chroma after the vertical pass (×1024), padded by three
    /// repeated samples where the window meets the frame's edge, so the
    /// horizontal taps need no clamping.
    vu: Vec<i32>,
    vv: Vec<i32>,
    /// After the horizontal pass (×2^20): the chroma of the even luma columns
    /// (2i, a quarter sample before chroma i) and of the odd ones (2i + 1).
    ue: Vec<i32>,
    uo: Vec<i32>,
    ve: Vec<i32>,
    vo: Vec<i32>,
    /// One row's chroma per luma column (×2^CHROMA_BITS) and its R, G, B.
    cu: Vec<i32>,
    cv: Vec<i32>,
    rr: Vec<u8>,
    gg: Vec<u8>,
    bb: Vec<u8>,
    /// The SIMD kernel's buffers.
    simd: kernel::Rows,
    /// Converts with the portable passes even where there is a SIMD kernel,
    /// so that tests can compare the two.
    portable: bool,
}

impl RectConverter {
    /// Writes the RGB of rows `rows` and columns `cols` of `f` into `out`
    /// (packed RGB8 of the whole frame, `width × height × 3` bytes). `cols`
    /// starts on an even column (a chroma sample's first); empty ranges
    /// write nothing.
    pub(crate) fn convert(
        &mut self,
        f: &Yuv420Ref<'_>,
        out: &mut [u8],
        rows: std::ops::Range<usize>,
        cols: std::ops::Range<usize>,
    ) {
        let rows = rows.start..rows.end.min(f.height as usize);
        let cols = cols.start..cols.end.min(f.width as usize);
        if rows.is_empty() || cols.is_empty() {
            return;
        }
        let k = Coefficients::new(f.colour);
        let window = self.centre(f, &k, rows.clone(), cols.clone());
        for yy in rows {
            self.row(f, &k, &window, out, yy, cols.clone());
        }
    }

    /// [`convert`](Self::convert) of band `i`'s rows (`band` rows a band)
    /// and columns `spans[i]` for every band: the chroma window is centred
    /// once for all of them.
    pub(crate) fn convert_spans(
        &mut self,
        f: &Yuv420Ref<'_>,
        out: &mut [u8],
        band: usize,
        spans: &[(usize, usize)],
    ) {
        let (w, h) = (f.width as usize, f.height as usize);
        let live = |&(i, &(a, b)): &(usize, &(usize, usize))| a < b.min(w) && i * band < h;
        let mut union: Option<(usize, usize, usize, usize)> = None;
        for (i, &(a, b)) in spans.iter().enumerate().filter(live) {
            let (r0, r1) = (i * band, ((i + 1) * band).min(h));
            union = Some(union.map_or((r0, r1, a, b.min(w)), |(u0, u1, c0, c1)| {
                (u0.min(r0), u1.max(r1), c0.min(a), c1.max(b.min(w)))
            }));
        }
        let Some((r0, r1, c0, c1)) = union else {
            return;
        };
        let k = Coefficients::new(f.colour);
        let window = self.centre(f, &k, r0..r1, c0..c1);
        for (i, &(a, b)) in spans.iter().enumerate().filter(live) {
            for yy in i * band..((i + 1) * band).min(h) {
                self.row(f, &k, &window, out, yy, a..b.min(w));
            }
        }
    }

    /// The SIMD kernel to convert with, if there is one for this CPU and
    /// matrix ([`Kernel::for_matrix`]) and the portable passes are not asked
    /// for.
    fn kernel(&self, k: &Coefficients) -> Option<Kernel> {
        Kernel::for_matrix(k).filter(|_| !self.portable)
    }

    /// Centres the chroma samples that rows `rows` and columns `cols` read
    /// (taps three samples out, clamped to the frame) into `pu` and `pv`
    /// (or the SIMD kernel's rows, where it runs).
    fn centre(
        &mut self,
        f: &Yuv420Ref<'_>,
        k: &Coefficients,
        rows: std::ops::Range<usize>,
        cols: std::ops::Range<usize>,
    ) -> Window {
        let (w, h) = (f.width as usize, f.height as usize);
        let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
        let (ci0, ci1) = (cols.start / 2, cols.end.div_ceil(2));
        let c0 = ci0.saturating_sub(3);
        let width = (ci1 + 3).min(cw) - c0;
        let r0 = (rows.start / 2).saturating_sub(3);
        let r1 = ((rows.end - 1) / 2 + 4).min(ch);
        let window = Window {
            r0,
            c0,
            width,
            kernel: self.kernel(k),
        };
        if let Some(kernel) = window.kernel {
            kernel.centre(&mut self.simd, f, &window, r1);
            return window;
        }
        for (dst, plane) in [(&mut self.pu, f.u), (&mut self.pv, f.v)] {
            dst.clear();
            for r in r0..r1 {
                let src = &plane[r * f.uv_stride + c0 * f.uv_step..];
                if f.uv_step == 1 {
                    dst.extend(src[..width].iter().map(|&p| i32::from(p) - 128));
                } else {
                    dst.extend((0..width).map(|i| i32::from(src[i * f.uv_step]) - 128));
                }
            }
        }
        window
    }

    /// Converts columns `cols` (starting on an even column) of row `yy`,
    /// whose chroma `window` holds: compiled for AVX2 too and run so where
    /// the CPU has it, since wider vectors speed these passes up (integer
    /// arithmetic, so the bytes are the same either way).
    fn row(
        &mut self,
        f: &Yuv420Ref<'_>,
        k: &Coefficients,
        window: &Window,
        out: &mut [u8],
        yy: usize,
        cols: std::ops::Range<usize>,
    ) {
        if let Some(kernel) = window.kernel {
            kernel.row(&mut self.simd, f, k, window, out, yy, cols);
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU runs AVX2 instructions, checked just above.
            unsafe { self.row_avx2(f, k, window, out, yy, cols) };
            return;
        }
        self.row_body(f, k, window, out, yy, cols)
    }

    /// [`row`](Self::row) compiled with AVX2.
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn row_avx2(
        &mut self,
        f: &Yuv420Ref<'_>,
        k: &Coefficients,
        window: &Window,
        out: &mut [u8],
        yy: usize,
        cols: std::ops::Range<usize>,
    ) {
        self.row_body(f, k, window, out, yy, cols)
    }

    #[inline(always)]
    fn row_body(
        &mut self,
        f: &Yuv420Ref<'_>,
        k: &Coefficients,
        window: &Window,
        out: &mut [u8],
        yy: usize,
        cols: std::ops::Range<usize>,
    ) {
        debug_assert!(
            cols.start.is_multiple_of(2),
            "a span starts on an even column"
        );
        let w = f.width as usize;
        let taps = RowTaps::new(f, window, yy, &cols);
        let RowTaps {
            n,
            sw,
            at,
            m,
            weights,
            ..
        } = taps;
        for v in [&mut self.vu, &mut self.vv] {
            v.resize(n + 6, 0);
        }
        for v in [&mut self.ue, &mut self.uo, &mut self.ve, &mut self.vo] {
            v.resize(n, 0);
        }
        for v in [&mut self.cu, &mut self.cv] {
            v.resize(2 * n, 0);
        }
        for v in [&mut self.rr, &mut self.gg, &mut self.bb] {
            v.resize(m, 0);
        }
        let round = 1i32 << (COEF_BITS + CHROMA_BITS - 1);
        let shift = COEF_BITS + CHROMA_BITS;
        let chroma_round = 1i32 << (20 - CHROMA_BITS - 1);
        let rows = taps.tap_rows(window);
        for (dst, plane) in [(&mut self.vu, &self.pu), (&mut self.vv, &self.pv)] {
            let acc = &mut dst[at..at + sw];
            acc.fill(0);
            for (&wt, &row) in weights.iter().zip(&rows) {
                for (a, &c) in acc.iter_mut().zip(&plane[row..row + sw]) {
                    *a += wt * c;
                }
            }
            taps.pad_edges(dst);
        }
        // Horizontal taps: column 2i reads padded samples i .. i + 5 with the
        // "before" weights, column 2i + 1 samples i + 1 .. i + 6 with "after",
        // the same weights mirrored. So their sum and difference pair up the
        // taps: 7 multiplies for 12 (as the SIMD kernels do; 32-bit
        // multiplies are slow in wasm as on x86), and halving back is exact.
        let b = LANCZOS_BEFORE;
        let sum_w = [b[0], b[1] + b[5], b[2] + b[4]];
        let diff_w = [b[0], b[1] - b[5], b[2] - b[4]];
        for (src, even, odd) in [
            (&self.vu, &mut self.ue, &mut self.uo),
            (&self.vv, &mut self.ve, &mut self.vo),
        ] {
            let (sum, diff) = (&mut even[..n], &mut odd[..n]);
            for (s, &c) in sum.iter_mut().zip(&src[3..3 + n]) {
                *s = 2 * b[3] * c;
            }
            diff.fill(0);
            for t in 0..3 {
                let (near, far) = (&src[t..t + n], &src[6 - t..6 - t + n]);
                for ((s, &p), &q) in sum.iter_mut().zip(near).zip(far) {
                    *s += sum_w[t] * (p + q);
                }
                for ((d, &p), &q) in diff.iter_mut().zip(near).zip(far) {
                    *d += diff_w[t] * (p - q);
                }
            }
            for (s, d) in sum.iter_mut().zip(diff.iter_mut()) {
                (*s, *d) = ((*s + *d) >> 1, (*s - *d) >> 1);
            }
        }
        // The matrix on whole rows (chroma de-interleaved into luma
        // columns), then one interleaving pass into RGB.
        for (dst, even, odd) in [
            (&mut self.cu, &self.ue, &self.uo),
            (&mut self.cv, &self.ve, &self.vo),
        ] {
            for (pair, (&e, &o)) in dst[..2 * n]
                .chunks_exact_mut(2)
                .zip(even[..n].iter().zip(odd[..n].iter()))
            {
                // ×2^20 from the two passes down to ×2^CHROMA_BITS.
                pair[0] = (e + chroma_round) >> (20 - CHROMA_BITS);
                pair[1] = (o + chroma_round) >> (20 - CHROMA_BITS);
            }
        }
        let yrow = &f.y[yy * f.y_stride + cols.start..yy * f.y_stride + cols.end];
        for (((((r, g), b), &luma), &u), &v) in self.rr[..m]
            .iter_mut()
            .zip(self.gg[..m].iter_mut())
            .zip(self.bb[..m].iter_mut())
            .zip(yrow)
            .zip(&self.cu[..m])
            .zip(&self.cv[..m])
        {
            let l = ((i32::from(luma) - k.y0) * k.cy) << CHROMA_BITS;
            *r = ((l + k.crv * v + round) >> shift).clamp(0, 255) as u8;
            *g = ((l - k.cgu * u - k.cgv * v + round) >> shift).clamp(0, 255) as u8;
            *b = ((l + k.cbu * u + round) >> shift).clamp(0, 255) as u8;
        }
        let orow = &mut out[(yy * w + cols.start) * 3..(yy * w + cols.end) * 3];
        for (px, ((&r, &g), &b)) in orow
            .chunks_exact_mut(3)
            .zip(self.rr[..m].iter().zip(&self.gg[..m]).zip(&self.bb[..m]))
        {
            px[0] = r;
            px[1] = g;
            px[2] = b;
        }
    }
}

/// Where one row's span reads its chroma, for the portable passes and the
/// SIMD kernels alike.
#[derive(Clone, Copy)]
struct RowTaps {
    /// Chroma columns the span outputs (`ci0..ci0 + n`, `ci0` its first).
    n: usize,
    /// Chroma columns the horizontal taps read inside the frame
    /// (`ci0 − 3 ..= ci0 + n + 2`, clamped): `sw` of them, the first at
    /// padded index `at` of the vertical pass (whose index p holds column
    /// clamp(ci0 + p − 3)) and at `skip` in the centred window's rows.
    sw: usize,
    at: usize,
    skip: usize,
    /// Luma pixels of the span.
    m: usize,
    /// The first of the six chroma rows the vertical taps read (unclamped)
    /// and their weights: a luma row sits a quarter of a chroma row before
    /// or after its nearest one.
    first: isize,
    weights: &'static [i32; 6],
    /// Chroma rows of the frame.
    ch: usize,
}

impl RowTaps {
    fn new(f: &Yuv420Ref<'_>, window: &Window, yy: usize, cols: &std::ops::Range<usize>) -> Self {
        let cw = (f.width as usize).div_ceil(2);
        let (ci0, ci1) = (cols.start / 2, cols.end.div_ceil(2));
        let (c_lo, c_hi) = (ci0.saturating_sub(3), (ci1 + 3).min(cw));
        let j = (yy / 2) as isize;
        let (first, weights) = if yy.is_multiple_of(2) {
            (j - 3, &LANCZOS_BEFORE)
        } else {
            (j - 2, &LANCZOS_AFTER)
        };
        RowTaps {
            n: ci1 - ci0,
            sw: c_hi - c_lo,
            at: c_lo + 3 - ci0,
            skip: c_lo - window.c0,
            m: cols.end - cols.start,
            first,
            weights,
            ch: (f.height as usize).div_ceil(2),
        }
    }

    /// Where each of the six vertical taps' rows starts in the centred
    /// window (at the span's first sample), in tap order.
    fn tap_rows(&self, window: &Window) -> [usize; 6] {
        std::array::from_fn(|t| {
            let r = (self.first + t as isize).clamp(0, self.ch as isize - 1) as usize;
            (r - window.r0) * window.width + self.skip
        })
    }

    /// Repeats the edge samples of a vertical pass's row `dst` (samples at
    /// `at..at + sw`) out to its padding, `0..n + 6`: only where the window
    /// passes the frame's edge (elsewhere the window holds real columns).
    fn pad_edges(&self, dst: &mut [i32]) {
        let (lo, hi) = (dst[self.at], dst[self.at + self.sw - 1]);
        dst[..self.at].fill(lo);
        dst[self.at + self.sw..self.n + 6].fill(hi);
    }
}

/// The chroma samples a [`RectConverter`] centred: rows `r0..`, columns
/// `c0..c0 + width`.
struct Window {
    r0: usize,
    c0: usize,
    width: usize,
    /// The SIMD kernel the rows are converted with, if any.
    kernel: Option<Kernel>,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The conversion as first written, tap by tap per pixel: the definition
    /// the row passes must reproduce byte for byte.
    ///
    /// Chroma is upsampled with a separable Lanczos-3 filter at its siting
    /// (chroma at the centre of each 2×2 luma block, as swscale encodes it),
    /// edges repeated; the arithmetic is integer, so native and WebAssembly
    /// builds give the same bytes.
    fn per_pixel_definition(f: &Yuv420Ref<'_>, out: &mut RgbImage) {
        let (w, h) = (f.width as usize, f.height as usize);
        // Reuses the buffer's allocation: a shell converts every frame into one.
        out.width = f.width;
        out.height = f.height;
        out.data.resize(w * h * 3, 0);
        let cw = w.div_ceil(2);
        let ch = h.div_ceil(2) as isize;
        let k = Coefficients::new(f.colour);
        // One luma row's chroma after the vertical pass (×1024), with three
        // repeated samples on each side so the horizontal taps need no clamping.
        let mut vu = vec![0i32; cw + 6];
        let mut vv = vec![0i32; cw + 6];
        let round = 1i32 << (COEF_BITS + CHROMA_BITS - 1);
        let shift = COEF_BITS + CHROMA_BITS;
        let chroma_round = 1i32 << (20 - CHROMA_BITS - 1);
        let step = f.uv_step;
        for yy in 0..h {
            let j = (yy / 2) as isize;
            let (first, weights) = if yy % 2 == 0 {
                (j - 3, &LANCZOS_BEFORE)
            } else {
                (j - 2, &LANCZOS_AFTER)
            };
            for (dst, plane) in [(&mut vu, f.u), (&mut vv, f.v)] {
                let acc = &mut dst[3..3 + cw];
                acc.fill(0);
                for (t, &wt) in weights.iter().enumerate() {
                    let row = (first + t as isize).clamp(0, ch - 1) as usize * f.uv_stride;
                    for (a, i) in acc.iter_mut().zip(0..cw) {
                        *a += wt * (i32::from(plane[row + i * step]) - 128);
                    }
                }
                let (lo, hi) = (dst[3], dst[2 + cw]);
                dst[..3].fill(lo);
                dst[3 + cw..].fill(hi);
            }
            let yrow = &f.y[yy * f.y_stride..yy * f.y_stride + w];
            let orow = &mut out.data[yy * w * 3..(yy + 1) * w * 3];
            for (x, (px, &luma)) in orow.chunks_exact_mut(3).zip(yrow).enumerate() {
                let i = x / 2;
                // Padded index of the first tap: i − 3 (before) or i − 2 (after).
                let (at, weights) = if x % 2 == 0 {
                    (i, &LANCZOS_BEFORE)
                } else {
                    (i + 1, &LANCZOS_AFTER)
                };
                let mut u = 0i32;
                let mut v = 0i32;
                for t in 0..6 {
                    u += weights[t] * vu[at + t];
                    v += weights[t] * vv[at + t];
                }
                // ×2^20 from the two passes down to ×2^CHROMA_BITS.
                let u = (u + chroma_round) >> (20 - CHROMA_BITS);
                let v = (v + chroma_round) >> (20 - CHROMA_BITS);
                let l = ((i32::from(luma) - k.y0) * k.cy) << CHROMA_BITS;
                let r = (l + k.crv * v + round) >> shift;
                let g = (l - k.cgu * u - k.cgv * v + round) >> shift;
                let b = (l + k.cbu * u + round) >> shift;
                px[0] = r.clamp(0, 255) as u8;
                px[1] = g.clamp(0, 255) as u8;
                px[2] = b.clamp(0, 255) as u8;
            }
        }
    }

    /// The row passes give the per-pixel definition's bytes: I420 and NV12,
    /// odd sizes, padded strides, both ranges.
    #[test]
    fn row_passes_equal_the_per_pixel_definition() {
        for (w, h, pad, seed) in [
            (512u32, 512u32, 0usize, 1u32),
            (31, 17, 5, 2),
            (1, 1, 0, 3),
            (2, 3, 1, 4),
            (97, 64, 3, 5),
        ] {
            let (cw, chh) = (w.div_ceil(2) as usize, h.div_ceil(2) as usize);
            let ys = w as usize + pad;
            let cs = cw + pad;
            let y = bytes(ys * h as usize, seed);
            let u = bytes(cs * chh, seed + 10);
            let v = bytes(cs * chh, seed + 20);
            let uv: Vec<u8> = (0..chh)
                .flat_map(|r| (0..cs).flat_map(move |i| [r * cs + i, r * cs + i]))
                .enumerate()
                .map(|(n, idx)| if n % 2 == 0 { u[idx] } else { v[idx] })
                .collect();
            for colour in [
                YuvColour::default(),
                YuvColour {
                    full_range: true,
                    ..YuvColour::default()
                },
            ] {
                let i420 = Yuv420Ref::new(w, h, &y, ys, &u, &v, cs, colour).unwrap();
                let nv12 = Yuv420Ref::nv12(w, h, &y, ys, &uv, 2 * cs, colour).unwrap();
                for f in [i420, nv12] {
                    let (mut a, mut b) = (RgbImage::new(1, 1), RgbImage::new(1, 1));
                    yuv420_to_rgb(&f, &mut a);
                    per_pixel_definition(&f, &mut b);
                    assert_eq!((a.width, a.height), (b.width, b.height));
                    assert!(a.data == b.data, "{w}x{h} pad {pad} step {}", f.uv_step);
                }
            }
        }
    }
    /// Random planes of a `w`×`h` frame as I420 and as NV12, strides padded
    /// by `pad`.
    #[cfg(target_arch = "x86_64")]
    fn random_planes(w: u32, h: u32, pad: usize, seed: u32) -> [Vec<u8>; 4] {
        let (cw, chh) = (w.div_ceil(2) as usize, h.div_ceil(2) as usize);
        let cs = cw + pad;
        let y = bytes((w as usize + pad) * h as usize, seed);
        let u = bytes(cs * chh, seed + 10);
        let v = bytes(cs * chh, seed + 20);
        let uv = u.iter().zip(&v).flat_map(|(a, b)| [*a, *b]).collect();
        [y, u, v, uv]
    }

    /// The SIMD kernel gives the portable passes' bytes: odd and even sizes,
    /// I420 and NV12, every matrix and range, whole frames, rectangles and
    /// spans at any offset including the frame's edges.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn simd_kernel_equals_the_portable_passes() {
        if RectConverter::default()
            .kernel(&Coefficients::new(YuvColour::default()))
            .is_none()
        {
            eprintln!("no SIMD kernel on this CPU: nothing to compare");
            return;
        }
        let colours: Vec<YuvColour> = [YuvMatrix::Bt601, YuvMatrix::Bt709, YuvMatrix::Bt2020]
            .into_iter()
            .flat_map(|matrix| [false, true].map(|full_range| YuvColour { matrix, full_range }))
            .collect();
        let mut rng = 0x2545_f491u32;
        let mut next = |n: usize| {
            rng = rng.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (rng >> 8) as usize % n.max(1)
        };
        let sizes = (1..=40u32)
            .flat_map(|w| [w % 7 + 1, w, 41 - w].map(move |h| (w, h)))
            .chain([(511, 37), (37, 511), (512, 64), (97, 33)]);
        let (mut fast, mut slow) = (RectConverter::default(), RectConverter::default());
        slow.portable = true;
        for (n, (w, h)) in sizes.enumerate() {
            let pad = n % 3 * 5;
            let [y, u, v, uv] = random_planes(w, h, pad, n as u32);
            let (ys, cs) = (w as usize + pad, w.div_ceil(2) as usize + pad);
            let colour = colours[n % colours.len()];
            let i420 = Yuv420Ref::new(w, h, &y, ys, &u, &v, cs, colour).unwrap();
            let nv12 = Yuv420Ref::nv12(w, h, &y, ys, &uv, 2 * cs, colour).unwrap();
            let (wu, hu) = (w as usize, h as usize);
            for f in [i420, nv12] {
                let mut a = vec![0u8; wu * hu * 3];
                let mut b = vec![1u8; wu * hu * 3];
                fast.convert(&f, &mut a, 0..hu, 0..wu);
                slow.convert(&f, &mut b, 0..hu, 0..wu);
                assert!(a == b, "{w}x{h} {colour:?} step {}", f.uv_step);
                for _ in 0..6 {
                    // Rectangles from anywhere to anywhere, edges included.
                    let c0 = 2 * next(wu.div_ceil(2) + 1);
                    let c1 = c0 + next(wu + 3);
                    let r0 = next(hu + 1);
                    let r1 = r0 + next(hu + 3);
                    a.fill(0);
                    b.fill(0);
                    fast.convert(&f, &mut a, r0..r1, c0..c1);
                    slow.convert(&f, &mut b, r0..r1, c0..c1);
                    assert!(a == b, "{w}x{h} rows {r0}..{r1} cols {c0}..{c1}");
                    let band = next(8) + 1;
                    let spans: Vec<(usize, usize)> = (0..hu.div_ceil(band))
                        .map(|_| {
                            let a = 2 * next(wu.div_ceil(2) + 1);
                            (a, a + next(wu + 1))
                        })
                        .collect();
                    a.fill(0);
                    b.fill(0);
                    fast.convert_spans(&f, &mut a, band, &spans);
                    slow.convert_spans(&f, &mut b, band, &spans);
                    assert!(a == b, "{w}x{h} band {band} spans {spans:?}");
                }
            }
        }
    }

    use crate::math;

    /// BT.601 limited YUV of an RGB colour (floating point, the textbook formula).
    fn yuv_of(rgb: [f64; 3], c: YuvColour) -> [f64; 3] {
        let (kr, kb) = c.matrix.weights();
        let kg = 1.0 - kr - kb;
        let y = kr * rgb[0] + kg * rgb[1] + kb * rgb[2];
        let pb = (rgb[2] - y) / (2.0 * (1.0 - kb));
        let pr = (rgb[0] - y) / (2.0 * (1.0 - kr));
        if c.full_range {
            [y, 128.0 + pb, 128.0 + pr]
        } else {
            [
                16.0 + y * 219.0 / 255.0,
                128.0 + pb * 224.0 / 255.0,
                128.0 + pr * 224.0 / 255.0,
            ]
        }
    }

    fn flat(w: u32, h: u32, yuv: [u8; 3]) -> Vec<u8> {
        let (cw, ch) = (w.div_ceil(2) as usize, h.div_ceil(2) as usize);
        let mut d = vec![yuv[0]; (w * h) as usize];
        d.extend(std::iter::repeat_n(yuv[1], cw * ch));
        d.extend(std::iter::repeat_n(yuv[2], cw * ch));
        d
    }

    #[test]
    fn flat_colours_round_trip_within_one_level() {
        for matrix in [YuvMatrix::Bt601, YuvMatrix::Bt709, YuvMatrix::Bt2020] {
            for full_range in [false, true] {
                let c = YuvColour { matrix, full_range };
                for rgb in [
                    [255.0, 255.0, 255.0],
                    [255.0, 255.0, 0.0],
                    [0.0, 230.0, 230.0],
                    [75.0, 240.0, 0.0],
                    [30.0, 30.0, 255.0],
                    [255.0, 10.0, 10.0],
                    [0.0, 0.0, 0.0],
                ] {
                    let q = yuv_of(rgb, c).map(|x| x.round() as u8);
                    let data = flat(5, 3, q);
                    let img = Yuv420Ref::packed(5, 3, &data, c).unwrap().to_rgb();
                    for px in img.data.chunks_exact(3) {
                        for (a, b) in px.iter().zip(rgb) {
                            // One level of YUV quantisation is up to ~1.6 RGB levels.
                            assert!((f64::from(*a) - b).abs() <= 2.0, "{c:?} {rgb:?} -> {px:?}");
                        }
                    }
                }
            }
        }
    }

    /// Float Lanczos-3 at centre siting, BT.601 limited, no intermediate
    /// rounding: the definition the integer code approximates.
    fn reference(f: &Yuv420Ref<'_>) -> Vec<f64> {
        let (w, h) = (f.width as usize, f.height as usize);
        let (cw, ch) = (w.div_ceil(2) as i64, h.div_ceil(2) as i64);
        let lanczos = |x: f64| {
            let a = x.abs();
            if a < 1e-12 {
                1.0
            } else if a < 3.0 {
                let p = std::f64::consts::PI * a;
                3.0 * math::sin(p) * math::sin(p / 3.0) / (p * p)
            } else {
                0.0
            }
        };
        let taps = |p: f64| {
            let b = p.floor() as i64;
            let v: Vec<(i64, f64)> = (b - 2..=b + 3)
                .map(|i| (i, lanczos(p - i as f64)))
                .collect();
            let s: f64 = v.iter().map(|t| t.1).sum();
            v.into_iter().map(|(i, x)| (i, x / s)).collect::<Vec<_>>()
        };
        let mut out = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let mut c = [0.0; 2];
                for (j, wy) in taps(y as f64 / 2.0 - 0.25) {
                    for (i, wx) in taps((x as f64 - 0.5) / 2.0) {
                        let (i, j) = (i.clamp(0, cw - 1) as usize, j.clamp(0, ch - 1) as usize);
                        let at = j * f.uv_stride + i * f.uv_step;
                        c[0] += wx * wy * (f64::from(f.u[at]) - 128.0);
                        c[1] += wx * wy * (f64::from(f.v[at]) - 128.0);
                    }
                }
                let l = (f64::from(f.y[y * f.y_stride + x]) - 16.0) * 255.0 / 219.0;
                let (cb, cr) = (c[0] * 255.0 / 224.0, c[1] * 255.0 / 224.0);
                out.push(l + 1.402 * cr);
                out.push(l - 0.344136 * cb - 0.714136 * cr);
                out.push(l + 1.772 * cb);
            }
        }
        out
    }

    /// A deterministic pseudo-random byte sequence.
    fn bytes(n: usize, seed: u32) -> Vec<u8> {
        let mut x = seed;
        (0..n)
            .map(|_| {
                x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                (x >> 24) as u8
            })
            .collect()
    }

    #[test]
    fn integer_conversion_follows_the_float_definition() {
        let (w, h) = (13u32, 9u32);
        let (cw, ch) = (7usize, 5usize);
        let mut data = bytes(13 * 9, 1)
            .iter()
            .map(|b| 16 + b % 220)
            .collect::<Vec<u8>>();
        // Chroma as a smooth-ish field with edges, within the legal range.
        data.extend(bytes(cw * ch, 2).iter().map(|b| 16 + b % 225));
        data.extend(bytes(cw * ch, 3).iter().map(|b| 16 + b % 225));
        let f = Yuv420Ref::packed(w, h, &data, YuvColour::default()).unwrap();
        let got = f.to_rgb();
        for (i, (g, r)) in got.data.iter().zip(reference(&f)).enumerate() {
            let r = r.round().clamp(0.0, 255.0);
            assert!((f64::from(*g) - r).abs() <= 1.0, "sample {i}: {g} vs {r}");
        }
    }

    #[test]
    fn nv12_equals_i420() {
        let (w, h) = (10u32, 6u32);
        let (cw, ch) = (5usize, 3usize);
        let y = bytes(60, 4);
        let u = bytes(cw * ch, 5);
        let v = bytes(cw * ch, 6);
        let uv: Vec<u8> = u.iter().zip(&v).flat_map(|(a, b)| [*a, *b]).collect();
        let c = YuvColour::default();
        let a = Yuv420Ref::new(w, h, &y, 10, &u, &v, cw, c)
            .unwrap()
            .to_rgb();
        let b = Yuv420Ref::nv12(w, h, &y, 10, &uv, 2 * cw, c)
            .unwrap()
            .to_rgb();
        assert_eq!(a, b);
        assert!(Yuv420Ref::nv12(w, h, &y, 10, &uv[..uv.len() - 1], 2 * cw, c).is_err());
    }

    #[test]
    fn chroma_siting_is_symmetric() {
        // Chroma columns 0 and 1 hold Cb = 128 ± 30 over flat luma: luma
        // columns 1 and 2 sit a quarter of a chroma sample either side of the
        // middle, so their blue departs from grey by equal and opposite amounts.
        let c = YuvColour::default();
        let mut data = vec![126u8; 8];
        data.extend([158, 98]);
        data.extend([128, 128]);
        let img = Yuv420Ref::packed(4, 2, &data, c).unwrap().to_rgb();
        let blue = |x: usize| f64::from(img.data[x * 3 + 2]);
        let grey = (126.0 - 16.0) * 255.0 / 219.0;
        assert!(((blue(1) - grey) + (blue(2) - grey)).abs() <= 1.0);
        assert!(((blue(0) - grey) + (blue(3) - grey)).abs() <= 1.0);
        assert!(blue(0) > blue(1) && blue(1) > grey && grey > blue(2));
    }

    #[test]
    fn odd_sizes_and_strides_are_handled() {
        let c = YuvColour::default();
        let (w, h) = (5u32, 3u32);
        // Padded strides: the padding bytes must not be read.
        let y: Vec<u8> = (0..8 * 3)
            .map(|i| if i % 8 < 5 { 120 } else { 255 })
            .collect();
        let u: Vec<u8> = (0..4 * 2)
            .map(|i| if i % 4 < 3 { 128 } else { 0 })
            .collect();
        // (Chroma padding is repeated-edge territory only through clamping,
        // never read directly.)
        let f = Yuv420Ref::new(w, h, &y, 8, &u, &u, 4, c).unwrap();
        let img = f.to_rgb();
        assert_eq!(img.data.len(), 45);
        assert!(img
            .data
            .chunks_exact(3)
            .all(|p| p == img.data[..3].as_ref()));
        // Too-short planes and strides are refused with a message.
        assert!(Yuv420Ref::new(w, h, &y[..20], 8, &u, &u, 4, c).is_err());
        assert!(Yuv420Ref::new(w, h, &y, 4, &u, &u, 4, c).is_err());
        assert!(Yuv420Ref::packed(w, h, &y, c).is_err());
    }

    #[test]
    fn tags_resolve_as_ffmpeg_does() {
        assert_eq!(YuvColour::from_tags(None, None), YuvColour::default());
        assert_eq!(
            YuvColour::from_tags(Some("bt709"), Some(true)),
            YuvColour {
                matrix: YuvMatrix::Bt709,
                full_range: true
            }
        );
        assert_eq!(
            YuvColour::from_tags(Some("bt2020-ncl"), None).matrix,
            YuvMatrix::Bt2020
        );
        assert_eq!(
            YuvColour::from_tags(Some("unknown"), None).matrix,
            YuvMatrix::Bt601
        );
    }
}
