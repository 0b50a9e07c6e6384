//! Borrowed and owned 8-bit colour frames.

use crate::error::SolveError;

/// Bytes per pixel of a frame buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelFormat {
    /// 3 bytes per pixel, R G B.
    Rgb8,
    /// 4 bytes per pixel, R G B A (alpha ignored).
    Rgba8,
}

impl PixelFormat {
    /// Bytes per pixel.
    pub fn channels(self) -> usize {
        match self {
            PixelFormat::Rgb8 => 3,
            PixelFormat::Rgba8 => 4,
        }
    }
}

/// A borrowed frame: rows top to bottom, no padding between rows.
#[derive(Debug, Clone, Copy)]
pub struct FrameRef<'a> {
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// Interleaved pixel bytes, `width * height * channels` long.
    pub data: &'a [u8],
    /// Layout of `data`.
    pub format: PixelFormat,
}

impl<'a> FrameRef<'a> {
    /// Wraps a buffer, checking its length against the declared size and format.
    pub fn new(
        width: u32,
        height: u32,
        data: &'a [u8],
        format: PixelFormat,
    ) -> Result<Self, SolveError> {
        let expect = (width as usize)
            .checked_mul(height as usize)
            .and_then(|n| n.checked_mul(format.channels()))
            .ok_or_else(|| SolveError::InvalidFrame(format!("{width}x{height} is too large")))?;
        if data.len() != expect {
            return Err(SolveError::InvalidFrame(format!(
                "a {width}x{height} {format:?} frame needs {expect} bytes, got {}",
                data.len()
            )));
        }
        Ok(FrameRef {
            width,
            height,
            data,
            format,
        })
    }

    /// RGB of pixel `(x, y)`; the caller keeps the coordinates in range.
    #[inline]
    pub fn rgb(&self, x: usize, y: usize) -> [u8; 3] {
        let c = self.format.channels();
        let i = (y * self.width as usize + x) * c;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }
}

/// An owned RGB8 frame.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RgbImage {
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// `width * height * 3` bytes, rows top to bottom.
    pub data: Vec<u8>,
}

impl RgbImage {
    /// A black image.
    pub fn new(width: u32, height: u32) -> Self {
        RgbImage {
            width,
            height,
            data: vec![0; width as usize * height as usize * 3],
        }
    }

    /// Borrowed view for the detector.
    pub fn as_frame(&self) -> FrameRef<'_> {
        FrameRef {
            width: self.width,
            height: self.height,
            data: &self.data,
            format: PixelFormat::Rgb8,
        }
    }
}

/// Rotates a packed RGB8 image clockwise by 0, 90, 180 or 270 degrees (any
/// other angle leaves it as it is): how a shell shows a video upright whose
/// stream carries a display rotation, the same in every shell.
pub fn rotate_clockwise(img: RgbImage, clockwise_deg: u32) -> RgbImage {
    let (w, h) = (img.width as usize, img.height as usize);
    let src = &img.data;
    let px = |x: usize, y: usize| &src[(y * w + x) * 3..(y * w + x) * 3 + 3];
    match clockwise_deg {
        90 | 270 => {
            let mut data = Vec::with_capacity(src.len());
            // Output is h wide and w high; walk it row by row.
            for oy in 0..w {
                for ox in 0..h {
                    let (x, y) = if clockwise_deg == 90 {
                        (oy, h - 1 - ox)
                    } else {
                        (w - 1 - oy, ox)
                    };
                    data.extend_from_slice(px(x, y));
                }
            }
            RgbImage {
                width: img.height,
                height: img.width,
                data,
            }
        }
        180 => {
            let mut data = Vec::with_capacity(src.len());
            for p in src.chunks_exact(3).rev() {
                data.extend_from_slice(p);
            }
            RgbImage {
                width: img.width,
                height: img.height,
                data,
            }
        }
        _ => img,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn numbered(w: u32, h: u32) -> RgbImage {
        let data = (0..w * h)
            .flat_map(|i| [i as u8, (i >> 8) as u8, 7])
            .collect();
        RgbImage {
            width: w,
            height: h,
            data,
        }
    }

    #[test]
    fn rotations_move_pixels_where_expected() {
        let img = numbered(3, 2);
        let at = |im: &RgbImage, x: u32, y: u32| {
            let i = ((y * im.width + x) * 3) as usize;
            [im.data[i], im.data[i + 1]]
        };
        let r90 = rotate_clockwise(img.clone(), 90);
        assert_eq!((r90.width, r90.height), (2, 3));
        // Clockwise: the bottom-left source pixel lands top-left.
        assert_eq!(at(&r90, 0, 0), at(&img, 0, 1));
        assert_eq!(at(&r90, 1, 0), at(&img, 0, 0));
        let r270 = rotate_clockwise(img.clone(), 270);
        assert_eq!(at(&r270, 0, 0), at(&img, 2, 0));
        let r180 = rotate_clockwise(img.clone(), 180);
        assert_eq!(at(&r180, 0, 0), at(&img, 2, 1));
        assert_eq!(
            rotate_clockwise(rotate_clockwise(img.clone(), 90), 270),
            img
        );
        assert_eq!(rotate_clockwise(img.clone(), 0), img);
    }
}
