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
#[derive(Debug, Clone, PartialEq, Eq)]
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
