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

/// A borrowed YUV 4:2:0 frame (three planes, chroma at half resolution both
/// ways, rounded up), as FFmpeg's `yuv420p` and WebCodecs' `I420` hold it.
/// Chroma samples are sited as H.264 and MPEG-2 define by default ("left"):
/// horizontally on even luma columns, vertically midway between luma rows.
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
    /// Bytes from one chroma row to the next (≥ ceil(width / 2)).
    pub uv_stride: usize,
    /// Matrix and range.
    pub colour: YuvColour,
}

impl<'a> Yuv420Ref<'a> {
    /// Wraps three planes, checking their sizes.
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
        if y_stride < w || uv_stride < cw {
            return Err(SolveError::InvalidFrame(format!(
                "a {width}x{height} YUV 4:2:0 frame needs strides of at least {w} and {cw} bytes, got {y_stride} and {uv_stride}"
            )));
        }
        let (ny, nc) = match (need(y_stride, w, h), need(uv_stride, cw, ch)) {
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

    /// Converts to packed RGB8 into `out` (reallocated only when its size
    /// differs). See [`yuv420_to_rgb`].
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

/// Fractional bits of the conversion's fixed-point coefficients: 14 keeps
/// every intermediate of the widest matrix (BT.2020's blue) inside `i32`
/// with chroma at 6 fractional bits, and rounds coefficients to 1e-4.
const COEF_BITS: u32 = 14;

/// Fixed-point conversion coefficients: `R = cy (Y − y0) + crv V'`,
/// `G = cy (Y − y0) − cgu U' − cgv V'`, `B = cy (Y − y0) + cbu U'`, with
/// `U' = U − 128`, `V' = V − 128`, all scaled by `2^COEF_BITS`.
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

/// Bits of the chroma interpolation weights (both axes together).
const CHROMA_BITS: u32 = 6;

/// Converts a YUV 4:2:0 frame to packed RGB8 (rounded, clamped to 0–255).
///
/// Chroma is upsampled bilinearly at its true siting (weights 3/4 and 1/4
/// vertically, 1 or 1/2 and 1/2 horizontally), which is what the 2×2 area
/// averaging of an encoder's downsampling inverts best on flat faces; the
/// arithmetic is integer, so native and WebAssembly builds agree byte for
/// byte.
pub fn yuv420_to_rgb(f: &Yuv420Ref<'_>, out: &mut RgbImage) {
    let (w, h) = (f.width as usize, f.height as usize);
    if out.width != f.width || out.height != f.height || out.data.len() != w * h * 3 {
        *out = RgbImage::new(f.width, f.height);
    }
    let cw = w.div_ceil(2);
    let ch = h.div_ceil(2);
    let k = Coefficients::new(f.colour);
    // Chroma rows interpolated vertically for one luma row, ×4 (weights 3 and 1).
    let mut ru = vec![0i32; cw];
    let mut rv = vec![0i32; cw];
    let round = 1i32 << (COEF_BITS + CHROMA_BITS - 1);
    let shift = COEF_BITS + CHROMA_BITS;
    for yy in 0..h {
        // Luma row 2j sits 0.5 above chroma row j and 1.5 below row j − 1;
        // row 2j + 1 sits 0.5 below row j and 1.5 above row j + 1.
        let j = yy / 2;
        let other = if yy % 2 == 0 {
            j.saturating_sub(1)
        } else {
            (j + 1).min(ch - 1)
        };
        let (near_u, far_u) = (
            &f.u[j * f.uv_stride..j * f.uv_stride + cw],
            &f.u[other * f.uv_stride..other * f.uv_stride + cw],
        );
        let (near_v, far_v) = (
            &f.v[j * f.uv_stride..j * f.uv_stride + cw],
            &f.v[other * f.uv_stride..other * f.uv_stride + cw],
        );
        for i in 0..cw {
            ru[i] = 3 * i32::from(near_u[i]) + i32::from(far_u[i]) - 4 * 128;
            rv[i] = 3 * i32::from(near_v[i]) + i32::from(far_v[i]) - 4 * 128;
        }
        let yrow = &f.y[yy * f.y_stride..yy * f.y_stride + w];
        let orow = &mut out.data[yy * w * 3..(yy + 1) * w * 3];
        for (x, (px, &luma)) in orow.chunks_exact_mut(3).zip(yrow).enumerate() {
            let i = x / 2;
            // ×16 in all: ×4 from the rows, ×2 from the columns, ×2 spare so
            // that co-sited and midway columns share one shift.
            let (u, v) = if x % 2 == 0 {
                (ru[i] * 4, rv[i] * 4)
            } else {
                let n = (i + 1).min(cw - 1);
                ((ru[i] + ru[n]) * 2, (rv[i] + rv[n]) * 2)
            };
            // (u, v) are chroma × 2^4; widen to × 2^CHROMA_BITS.
            let (u, v) = (u << (CHROMA_BITS - 4), v << (CHROMA_BITS - 4));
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

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn chroma_is_interpolated_at_its_siting() {
        // Chroma row 0 says "red", row 1 "blue"; luma is constant. Luma row 1
        // sits 0.5 from chroma row 0 and 1.5 from row 1: 3/4 red.
        let c = YuvColour::default();
        let (w, h) = (4u32, 4u32);
        let red = yuv_of([255.0, 0.0, 0.0], c).map(|x| x.round() as u8);
        let blue = yuv_of([0.0, 0.0, 255.0], c).map(|x| x.round() as u8);
        let mut data = vec![100u8; 16];
        data.extend([red[1], red[1], blue[1], blue[1]]);
        data.extend([red[2], red[2], blue[2], blue[2]]);
        let img = Yuv420Ref::packed(w, h, &data, c).unwrap().to_rgb();
        let at = |x: usize, y: usize| {
            let i = (y * 4 + x) * 3;
            [img.data[i], img.data[i + 1], img.data[i + 2]]
        };
        // Rows 0 and 3 sit beyond the outermost chroma rows: pure colours
        // there (edge samples repeat).
        assert!(at(0, 0)[0] > at(0, 1)[0] && at(0, 1)[0] > at(0, 2)[0] && at(0, 2)[0] > at(0, 3)[0]);
        assert_eq!(at(0, 0), at(3, 0));
        assert_eq!(at(1, 1), at(2, 1));
    }

    #[test]
    fn odd_sizes_and_strides_are_handled() {
        let c = YuvColour::default();
        let (w, h) = (5u32, 3u32);
        // Padded strides: the padding bytes must not be read.
        let y: Vec<u8> = (0..8 * 3).map(|i| if i % 8 < 5 { 120 } else { 255 }).collect();
        let u: Vec<u8> = (0..4 * 2).map(|i| if i % 4 < 3 { 128 } else { 0 }).collect();
        let f = Yuv420Ref::new(w, h, &y, 8, &u, &u, 4, c).unwrap();
        let img = f.to_rgb();
        assert_eq!(img.data.len(), 45);
        assert!(img.data.chunks_exact(3).all(|p| p == img.data[..3].as_ref()));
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
