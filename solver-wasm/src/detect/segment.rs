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
/// expected colour of face `i`; of equally near colours the first counts.
/// Returns the box of labelled pixels, if any.
pub fn segment(
    frame: &FrameRef<'_>,
    colors: &[[u8; 3]; 6],
    threshold: f64,
    labels: &mut Vec<u8>,
) -> Option<PixelBox> {
    segment_within(frame, colors, threshold, None, labels)
}

/// Column spans of a frame, one per band of `band` rows: where a partly
/// converted frame holds pixels (elsewhere it is black).
#[derive(Debug, Clone, Copy)]
pub struct Spans<'a> {
    /// Rows per band.
    pub band: usize,
    /// Per band, the columns `x0..x1` that may hold anything but black.
    pub cols: &'a [(usize, usize)],
}

/// [`segment`] of a frame that is black outside `within` (all of it when
/// `None`): only the spans are read, since black is background.
pub fn segment_within(
    frame: &FrameRef<'_>,
    colors: &[[u8; 3]; 6],
    threshold: f64,
    within: Option<Spans<'_>>,
    labels: &mut Vec<u8>,
) -> Option<PixelBox> {
    labels.clear();
    labels.resize(frame.width as usize * frame.height as usize, BACKGROUND);
    label_within(frame, colors, threshold, within, labels)
}

/// [`segment_within`] into the label map of the previous frame, whose
/// labels lie within `previous` (its width and the box it returned; `None`
/// when it had none): when the frame is as wide and as large, only that box
/// is cleared, not the whole map (mostly background already).
pub(crate) fn resegment_within(
    frame: &FrameRef<'_>,
    colors: &[[u8; 3]; 6],
    threshold: f64,
    within: Option<Spans<'_>>,
    labels: &mut Vec<u8>,
    previous: Option<(usize, PixelBox)>,
) -> Option<PixelBox> {
    let w = frame.width as usize;
    let same_map =
        labels.len() == w * frame.height as usize && previous.is_none_or(|(width, _)| width == w);
    if !same_map {
        return segment_within(frame, colors, threshold, within, labels);
    }
    if let Some((_, b)) = previous {
        for row in labels.chunks_exact_mut(w).take(b.y1 + 1).skip(b.y0) {
            row[b.x0..=b.x1].fill(BACKGROUND);
        }
    }
    label_within(frame, colors, threshold, within, labels)
}

/// [`segment_within`] into `labels`, which must hold `w × h` background
/// labels.
fn label_within(
    frame: &FrameRef<'_>,
    colors: &[[u8; 3]; 6],
    threshold: f64,
    within: Option<Spans<'_>>,
    labels: &mut [u8],
) -> Option<PixelBox> {
    let w = frame.width as usize;
    let h = frame.height as usize;
    if w == 0 || h == 0 {
        return None;
    }
    // Rejects the black background (most of a proxy frame), whole rows and
    // blocks on one vectorised pass.
    let dark_limit = dark_limit(colors, threshold);
    let nearest = Nearest {
        cols: colors.map(|c| c.map(i32::from)),
        thr2: (threshold * threshold) as i32,
    };
    if dark_limit <= 0 && within.is_some() {
        // Black is near a face colour: the black outside the spans counts.
        return label_within(frame, colors, threshold, None, labels);
    }
    let cols = |y: usize| match within {
        Some(s) => s
            .cols
            .get(y / s.band.max(1))
            .map_or(0..0, |&(a, b)| a..b.min(w)),
        None => 0..w,
    };
    let data = frame.data;
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU runs AVX2 instructions, checked just above.
        return unsafe {
            match frame.format.channels() {
                3 => segment_rows_avx2::<3>(data, w, h, dark_limit, &nearest, cols, labels),
                _ => segment_rows_avx2::<4>(data, w, h, dark_limit, &nearest, cols, labels),
            }
        };
    }
    match frame.format.channels() {
        3 => segment_rows::<3>(data, w, h, dark_limit, &nearest, cols, labels),
        _ => segment_rows::<4>(data, w, h, dark_limit, &nearest, cols, labels),
    }
}

/// The channel level below which a pixel is background whatever its other
/// channels: a pixel whose brightest channel is darker than every colour's
/// brightest channel minus the threshold is farther than the threshold from
/// every colour. [`segment`] skips such rows and blocks, and
/// [`PartialRgb`](super::partial_rgb::PartialRgb) leaves them unconverted.
pub(crate) fn dark_limit(colors: &[[u8; 3]; 6], threshold: f64) -> i32 {
    let min_peak = colors
        .iter()
        .map(|c| i32::from(*c.iter().max().unwrap()))
        .min()
        .unwrap();
    min_peak - threshold.ceil() as i32
}

/// The nearest-colour rule of [`segment`].
struct Nearest {
    cols: [[i32; 3]; 6],
    /// Squared threshold: a pixel is labelled when its distance² is below it.
    thr2: i32,
}

impl Nearest {
    /// Labels the pixels of `pxs` (`CH` bytes each, at most [`BLOCK`]) into
    /// `labs`.
    ///
    /// Every pixel is classified, dark or not, lane by lane without branches
    /// so that the compiler vectorises it: a dark pixel is farther than the
    /// threshold from every colour, so it comes out as background anyway.
    #[inline(always)]
    fn classify<const CH: usize>(&self, pxs: &[u8], labs: &mut [u8]) {
        if self.thr2 <= i32::from(u16::MAX) {
            self.classify_u16::<CH>(pxs, labs);
        } else {
            self.classify_i32::<CH>(pxs, labs);
        }
    }

    /// [`classify`](Self::classify) in 16-bit lanes, twice as many a vector,
    /// for a squared threshold that fits them: distances² saturate at
    /// `u16::MAX`, which changes neither the nearest colour of a pixel within
    /// the threshold (its distance² is below the saturation, every farther
    /// colour's at or above it stays farther) nor the background of the rest.
    #[inline(always)]
    fn classify_u16<const CH: usize>(&self, pxs: &[u8], labs: &mut [u8]) {
        let mut rgb = [[0u16; BLOCK]; 3];
        for (i, p) in pxs.chunks_exact(CH).take(BLOCK).enumerate() {
            rgb[0][i] = u16::from(p[0]);
            rgb[1][i] = u16::from(p[1]);
            rgb[2][i] = u16::from(p[2]);
        }
        let mut best = [u16::MAX; BLOCK];
        let mut label = [u16::from(BACKGROUND); BLOCK];
        for (ci, c) in self.cols.iter().enumerate() {
            let l = ci as u16 + 1;
            let c = c.map(|v| v as u16);
            for i in 0..BLOCK {
                let (dr, dg, db) = (
                    rgb[0][i].abs_diff(c[0]),
                    rgb[1][i].abs_diff(c[1]),
                    rgb[2][i].abs_diff(c[2]),
                );
                let d = (dr * dr).saturating_add(dg * dg).saturating_add(db * db);
                let nearer = 0u16.wrapping_sub(u16::from(d < best[i]));
                label[i] ^= (label[i] ^ l) & nearer;
                best[i] = best[i].min(d);
            }
        }
        let thr2 = self.thr2 as u32;
        for ((lab, &b), &l) in labs.iter_mut().zip(&best).zip(&label) {
            *lab = if u32::from(b) < thr2 {
                l as u8
            } else {
                BACKGROUND
            };
        }
    }

    /// [`classify`](Self::classify) in 32-bit lanes, for any threshold.
    #[inline(always)]
    fn classify_i32<const CH: usize>(&self, pxs: &[u8], labs: &mut [u8]) {
        let mut rgb = [[0i32; BLOCK]; 3];
        for (i, p) in pxs.chunks_exact(CH).take(BLOCK).enumerate() {
            rgb[0][i] = i32::from(p[0]);
            rgb[1][i] = i32::from(p[1]);
            rgb[2][i] = i32::from(p[2]);
        }
        let mut best = [i32::MAX; BLOCK];
        let mut label = [i32::from(BACKGROUND); BLOCK];
        for (ci, c) in self.cols.iter().enumerate() {
            let l = ci as i32 + 1;
            for i in 0..BLOCK {
                let (dr, dg, db) = (rgb[0][i] - c[0], rgb[1][i] - c[1], rgb[2][i] - c[2]);
                let d = dr * dr + dg * dg + db * db;
                // Selects by mask: a conditional store would not vectorise.
                let nearer = -i32::from(d < best[i]);
                label[i] ^= (label[i] ^ l) & nearer;
                best[i] = best[i].min(d);
            }
        }
        for ((lab, &b), &l) in labs.iter_mut().zip(&best).zip(&label) {
            *lab = if b < self.thr2 { l as u8 } else { BACKGROUND };
        }
    }
}

/// An upper bound of the largest colour byte of `bytes` (pixels of `CH`
/// bytes; alpha, the fourth, left out): the bitwise or of them all, which
/// vectorises as plain word ors.
#[inline(always)]
fn peak<const CH: usize>(bytes: &[u8]) -> u8 {
    // Alpha is byte 3 of each 4-byte pixel; a word holds two pixels.
    let keep: u64 = if CH == 4 { 0x00ff_ffff_00ff_ffff } else { !0 };
    let words = bytes.chunks_exact(8);
    let mut tail = 0u8;
    let start = bytes.len() - words.remainder().len();
    for (i, &b) in words.remainder().iter().enumerate() {
        if (start + i) % CH < 3 {
            tail |= b;
        }
    }
    let acc = words.fold(0u64, |a, w| a | u64::from_le_bytes(w.try_into().unwrap()));
    (acc & keep).to_le_bytes().iter().fold(tail, |m, &b| m | b)
}

/// [`segment_rows`] compiled with AVX2, which [`segment_within`] runs where
/// the CPU has it (integer arithmetic: the same labels either way).
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn segment_rows_avx2<const CH: usize>(
    data: &[u8],
    w: usize,
    h: usize,
    dark_limit: i32,
    nearest: &Nearest,
    cols: impl Fn(usize) -> std::ops::Range<usize>,
    labels: &mut [u8],
) -> Option<PixelBox> {
    segment_rows::<CH>(data, w, h, dark_limit, nearest, cols, labels)
}

/// [`segment`] on frames of `CH` bytes a pixel, reading the columns
/// `cols(y)` of each row `y` (the rest stays background).
#[inline(always)]
fn segment_rows<const CH: usize>(
    data: &[u8],
    w: usize,
    h: usize,
    dark_limit: i32,
    nearest: &Nearest,
    cols: impl Fn(usize) -> std::ops::Range<usize>,
    labels: &mut [u8],
) -> Option<PixelBox> {
    let mut bbox: Option<PixelBox> = None;
    for (y, (row, out)) in data
        .chunks_exact(w * CH)
        .zip(labels.chunks_exact_mut(w))
        .take(h)
        .enumerate()
    {
        let span = cols(y);
        if span.is_empty() {
            continue;
        }
        let x0 = span.start;
        let (row, out) = (&row[span.start * CH..span.end * CH], &mut out[span]);
        if i32::from(peak::<CH>(row)) < dark_limit {
            continue;
        }
        let mut row_min = usize::MAX;
        let mut row_max = 0usize;
        for (block, (pxs, labs)) in row
            .chunks(BLOCK * CH)
            .zip(out.chunks_mut(BLOCK))
            .enumerate()
        {
            if i32::from(peak::<CH>(pxs)) < dark_limit {
                continue;
            }
            nearest.classify::<CH>(pxs, labs);
            if let Some(first) = labs.iter().position(|&l| l != BACKGROUND) {
                let last = labs.iter().rposition(|&l| l != BACKGROUND).unwrap_or(first);
                row_min = row_min.min(x0 + block * BLOCK + first);
                row_max = row_max.max(x0 + block * BLOCK + last);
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

    /// The per-pixel definition that [`segment`]'s blocks must reproduce.
    fn segment_per_pixel(
        frame: &FrameRef<'_>,
        colors: &[[u8; 3]; 6],
        threshold: f64,
    ) -> (Vec<u8>, Option<PixelBox>) {
        let (w, h) = (frame.width as usize, frame.height as usize);
        let thr2 = (threshold * threshold) as i32;
        let mut labels = vec![BACKGROUND; w * h];
        let mut bbox: Option<PixelBox> = None;
        for y in 0..h {
            for x in 0..w {
                let px = frame.rgb(x, y).map(i32::from);
                let (mut best, mut best_i) = (i32::MAX, 0);
                for (i, c) in colors.iter().enumerate() {
                    let d: i32 = (0..3).map(|k| (px[k] - i32::from(c[k])).pow(2)).sum();
                    if d < best {
                        (best, best_i) = (d, i);
                    }
                }
                if best < thr2 {
                    labels[y * w + x] = best_i as u8 + 1;
                    bbox = Some(bbox.map_or(
                        PixelBox {
                            x0: x,
                            y0: y,
                            x1: x,
                            y1: y,
                        },
                        |b| PixelBox {
                            x0: b.x0.min(x),
                            y0: b.y0,
                            x1: b.x1.max(x),
                            y1: y,
                        },
                    ));
                }
            }
        }
        (labels, bbox)
    }

    #[test]
    fn blocks_give_the_per_pixel_labels() {
        let mut rng = crate::synth::Rng::new(5);
        let mut labels = Vec::new();
        for case in 0..120usize {
            let (w, h) = (1 + case * 7 % 75, 1 + case % 9);
            let format = if case % 2 == 0 {
                PixelFormat::Rgb8
            } else {
                PixelFormat::Rgba8
            };
            let ch = format.channels();
            // Dark frames with patches near the face colours and stray bright
            // pixels; alpha anything.
            let colors = default_colors();
            let mut px = vec![0u8; w * h * ch];
            for (i, p) in px.chunks_exact_mut(ch).enumerate() {
                let u = rng.uniform();
                let base = if u < 0.5 {
                    [0, 0, 0]
                } else if u < 0.9 {
                    colors[(i / 5) % 6]
                } else {
                    [255, 255, 255]
                };
                for k in 0..3 {
                    let v = f64::from(base[k]) + 60.0 * rng.normal();
                    p[k] = v.round().clamp(0.0, 255.0) as u8;
                }
                if ch == 4 {
                    p[3] = (rng.next_u64() & 0xff) as u8;
                }
            }
            let f = FrameRef::new(w as u32, h as u32, &px, format).unwrap();
            for threshold in [20.0, 70.0, 70.5, 150.0, 442.0] {
                let b = segment(&f, &colors, threshold, &mut labels);
                let (want, want_box) = segment_per_pixel(&f, &colors, threshold);
                assert_eq!((&labels, b), (&want, want_box), "case {case}, {threshold}");
            }
        }
    }

    #[test]
    fn resegmenting_gives_the_fresh_labels() {
        // Frames in a row, each with a bright patch somewhere else, now and
        // then as many pixels in another shape: clearing only the last
        // frame's box must leave no stale label.
        let mut rng = crate::synth::Rng::new(9);
        let colors = default_colors();
        let (mut reused, mut fresh) = (Vec::new(), Vec::new());
        let mut previous = None;
        for case in 0..40usize {
            let (w, h) = if case % 5 == 4 {
                (40, 70)
            } else {
                (70usize, 40usize)
            };
            let mut px = vec![0u8; w * h * 3];
            let (x0, y0) = (
                (rng.uniform() * (w - 10) as f64) as usize,
                (rng.uniform() * (h - 10) as f64) as usize,
            );
            if case % 7 != 3 {
                for y in y0..y0 + 10 {
                    for x in x0..x0 + 10 {
                        let c = colors[(x + y + case) % 6];
                        px[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&c);
                    }
                }
            }
            let f = FrameRef::new(w as u32, h as u32, &px, PixelFormat::Rgb8).unwrap();
            let got = resegment_within(&f, &colors, 70.0, None, &mut reused, previous);
            let want = segment(&f, &colors, 70.0, &mut fresh);
            assert_eq!((&reused, got), (&fresh, want), "case {case}");
            previous = got.map(|b| (w, b));
        }
    }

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
