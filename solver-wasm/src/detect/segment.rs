//! Colour segmentation: each pixel gets the face colour nearest to it in RGB, or
//! background when that colour is farther than the threshold.

use crate::cube::Face;
use crate::image::FrameRef;

/// Label of a pixel that matches no face colour.
pub const BACKGROUND: u8 = 0;

/// Pixels per block of the background fast path.
const BLOCK: usize = 32;

/// Axis-aligned pixel box, inclusive bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PixelBox {
    /// Left column.
    pub x0: usize,
    /// Top row.
    pub y0: usize,
    /// Right column (inclusive).
    pub x1: usize,
    /// Bottom row (inclusive).
    pub y1: usize,
}

/// Writes `labels[y * w + x]` = 1 + face index of the nearest colour within
/// `threshold` (Euclidean RGB distance), else [`BACKGROUND`]. `colors[i]` is the
/// expected colour of face `i`. Returns the box of labelled pixels, if any.
pub fn segment(
    frame: &FrameRef<'_>,
    colors: &[[u8; 3]; 6],
    threshold: f64,
    labels: &mut Vec<u8>,
) -> Option<PixelBox> {
    let w = frame.width as usize;
    let h = frame.height as usize;
    labels.clear();
    labels.resize(w * h, BACKGROUND);
    let thr2 = (threshold * threshold) as i32;
    // A pixel whose brightest channel is darker than every colour's brightest
    // channel minus the threshold cannot match any colour: this rejects the black
    // background (most of a proxy frame) with one comparison.
    let min_peak = colors
        .iter()
        .map(|c| i32::from(*c.iter().max().unwrap()))
        .min()
        .unwrap();
    let dark_limit = min_peak - threshold.ceil() as i32;
    let cols: [[i32; 3]; 6] = colors.map(|c| c.map(i32::from));
    let ch = frame.format.channels();
    let mut bbox: Option<PixelBox> = None;
    for y in 0..h {
        let row = &frame.data[y * w * ch..(y + 1) * w * ch];
        let out = &mut labels[y * w..(y + 1) * w];
        let mut row_min = usize::MAX;
        let mut row_max = 0usize;
        for (block, (pxs, labs)) in row
            .chunks(BLOCK * ch)
            .zip(out.chunks_mut(BLOCK))
            .enumerate()
        {
            // Whole blocks of background are skipped on one vectorised max
            // (alpha bytes of RGBA count too, which only makes this rarer).
            if i32::from(pxs.iter().copied().max().unwrap_or(0)) < dark_limit {
                continue;
            }
            for (xi, (px, lab)) in pxs.chunks_exact(ch).zip(labs.iter_mut()).enumerate() {
                let x = block * BLOCK + xi;
                let (r, g, b) = (i32::from(px[0]), i32::from(px[1]), i32::from(px[2]));
                if r.max(g).max(b) < dark_limit {
                    continue;
                }
                let mut best = i32::MAX;
                let mut best_i = 0usize;
                for (i, c) in cols.iter().enumerate() {
                    let (dr, dg, db) = (r - c[0], g - c[1], b - c[2]);
                    let d = dr * dr + dg * dg + db * db;
                    if d < best {
                        best = d;
                        best_i = i;
                    }
                }
                if best < thr2 {
                    *lab = best_i as u8 + 1;
                    row_min = row_min.min(x);
                    row_max = row_max.max(x);
                }
            }
        }
        if row_min != usize::MAX {
            bbox = Some(match bbox {
                None => PixelBox {
                    x0: row_min,
                    y0: y,
                    x1: row_max,
                    y1: y,
                },
                Some(b) => PixelBox {
                    x0: b.x0.min(row_min),
                    y0: b.y0,
                    x1: b.x1.max(row_max),
                    y1: y,
                },
            });
        }
    }
    bbox
}

/// Expected colours of the six faces in [`Face::ALL`] order.
pub fn default_colors() -> [[u8; 3]; 6] {
    Face::ALL.map(Face::color)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::PixelFormat;

    #[test]
    fn labels_nearest_colour_within_threshold() {
        let px: Vec<u8> = [
            [0, 0, 0],
            [250, 250, 250],
            [70, 235, 10],
            [200, 200, 60],
            [128, 128, 128],
            [30, 30, 255],
        ]
        .concat();
        let f = FrameRef::new(6, 1, &px, PixelFormat::Rgb8).unwrap();
        let mut labels = Vec::new();
        let b = segment(&f, &default_colors(), 70.0, &mut labels).unwrap();
        assert_eq!(labels, vec![0, 1, 4, 0, 0, 5]);
        assert_eq!((b.x0, b.x1, b.y0, b.y1), (1, 5, 0, 0));
    }

    #[test]
    fn black_frame_has_no_box() {
        let px = vec![0u8; 4 * 4 * 4];
        let f = FrameRef::new(4, 4, &px, PixelFormat::Rgba8).unwrap();
        let mut labels = Vec::new();
        assert!(segment(&f, &default_colors(), 70.0, &mut labels).is_none());
        assert!(labels.iter().all(|&l| l == BACKGROUND));
    }
}
