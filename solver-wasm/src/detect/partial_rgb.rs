//! The RGB a detector reads of a YUV 4:2:0 frame, converted only where a
//! face can be.
//!
//! A proxy frame is mostly black background, and converting it all to RGB
//! cost more than detecting the cube in it (docs/measurements.md,
//! Detection from the decoder's planes). A block of pixels whose luma and
//! chroma bound every channel below the segmentation's dark limit can hold
//! no face colour, so it is left black here (which segments the same: background) and only the
//! other blocks, with a margin for the corner refinement's scanlines, are
//! converted. Every converted pixel has the bytes of the whole frame's
//! conversion, and [`Detector::detect_yuv420`](super::Detector::detect_yuv420)
//! converts the rest whenever refinement read outside the converted part,
//! so detection finds exactly what it finds on the whole frame.

use super::refine::ReadStrip;
use super::segment::{dark_limit, Spans};
use crate::image::{FrameRef, RgbImage};
use crate::yuv::{PeakBound, RectConverter, Yuv420Ref};

/// Luma pixels per side of a block (8 chroma samples: a chroma tile).
const BLOCK: usize = 16;

/// A frame's RGB where detection may read it; black elsewhere.
#[derive(Debug, Clone, Default)]
pub struct PartialRgb {
    image: RgbImage,
    /// Per band of [`BLOCK`] rows: the converted columns, `x0..x1`.
    spans: Vec<(usize, usize)>,
    /// The spans being placed, kept for their allocation.
    next_spans: Vec<(usize, usize)>,
    converter: RectConverter,
    /// The planes' bounds per block, of the frame being converted.
    scratch: Bounds,
    /// Per block: whether it may hold a face colour.
    lit: Vec<bool>,
}

impl PartialRgb {
    /// An empty buffer; its allocations are reused from frame to frame.
    pub fn new() -> Self {
        Self::default()
    }

    /// The frame as converted so far.
    pub fn frame(&self) -> FrameRef<'_> {
        self.image.as_frame()
    }

    /// Where the frame is converted (black elsewhere).
    pub fn spans(&self) -> Spans<'_> {
        Spans {
            band: BLOCK,
            cols: &self.spans,
        }
    }

    /// Fraction of the frame's pixels converted (0–1), for benchmarks.
    pub fn converted_fraction(&self) -> f64 {
        let (w, h) = (self.image.width as usize, self.image.height as usize);
        if w == 0 || h == 0 {
            return 0.0;
        }
        let px: usize = self
            .spans
            .iter()
            .enumerate()
            .map(|(b, &(x0, x1))| (x1 - x0) * (h.min((b + 1) * BLOCK) - b * BLOCK))
            .sum();
        px as f64 / (w * h) as f64
    }

    /// Converts the blocks of `f` that may hold a pixel within `threshold`
    /// (Euclidean RGB distance) of one of `colors`, and every block within
    /// `margin` px of those; leaves the others black.
    pub fn convert_for(
        &mut self,
        f: &Yuv420Ref<'_>,
        colors: &[[u8; 3]; 6],
        threshold: f64,
        margin: usize,
    ) {
        let (w, h) = (f.width as usize, f.height as usize);
        self.resize(w, h);
        let limit = dark_limit(colors, threshold);
        let (bw, bh) = (w.div_ceil(BLOCK), h.div_ceil(BLOCK));
        self.find_lit(f, limit, bw, bh);
        // One span per band: the lit blocks of the bands within the margin,
        // widened by the margin (a box per band rather than an exact
        // dilation: cheaper to convert as whole row runs).
        let mb = margin.div_ceil(BLOCK) as isize;
        let mut spans = std::mem::take(&mut self.next_spans);
        spans.clear();
        spans.resize(bh, (0, 0));
        for (by, span) in spans.iter_mut().enumerate() {
            let (lo, hi) = (
                (by as isize - mb).max(0) as usize,
                (by as isize + mb) as usize,
            );
            let mut range: Option<(usize, usize)> = None;
            for row in lo..=hi.min(bh - 1) {
                let lit = &self.lit[row * bw..(row + 1) * bw];
                if let (Some(a), Some(b)) =
                    (lit.iter().position(|&l| l), lit.iter().rposition(|&l| l))
                {
                    range = Some(range.map_or((a, b), |(x, y)| (x.min(a), y.max(b))));
                }
            }
            if let Some((a, b)) = range {
                let a = (a as isize - mb).max(0) as usize;
                let b = (b + mb as usize).min(bw - 1);
                *span = (a * BLOCK, ((b + 1) * BLOCK).min(w));
            }
        }
        self.set_spans(f, &spans);
        self.next_spans = spans;
    }

    /// Converts the rest of `f`: the buffer then holds its whole conversion,
    /// byte for byte [`yuv420_to_rgb`](crate::yuv::yuv420_to_rgb)'s.
    pub fn complete(&mut self, f: &Yuv420Ref<'_>) {
        let (w, h) = (f.width as usize, f.height as usize);
        self.resize(w, h);
        // Only what is missing: left and right of each band's span.
        let left: Vec<(usize, usize)> = self
            .spans
            .iter()
            .map(|&(a, b)| if a < b { (0, a) } else { (0, w) })
            .collect();
        let right: Vec<(usize, usize)> = self
            .spans
            .iter()
            .map(|&(a, b)| if a < b { (b, w) } else { (0, 0) })
            .collect();
        let data = &mut self.image.data;
        self.converter.convert_spans(f, data, BLOCK, &left);
        self.converter.convert_spans(f, data, BLOCK, &right);
        self.spans.fill((0, w));
    }

    /// Whether every pixel of `b` is converted.
    #[cfg(test)]
    fn covers_box(&self, b: &super::segment::PixelBox) -> bool {
        (b.y0 / BLOCK..=b.y1 / BLOCK).all(|band| {
            self.spans
                .get(band)
                .is_some_and(|&(x0, x1)| x0 <= b.x0 && b.x1 < x1)
        })
    }

    /// Whether every pixel the strip `s` holds inside the frame is
    /// converted: band by band, the columns the edge crosses within the
    /// band's rows widened by the reach.
    pub fn covers(&self, s: &ReadStrip) -> bool {
        let (w, h) = (f64::from(self.image.width), f64::from(self.image.height));
        let (a, b, r) = (s.a, s.b, s.reach);
        if !(a.iter().chain(b.iter()).all(|v| v.is_finite()) && r.is_finite()) {
            return false;
        }
        let (y_lo, y_hi) = ((a.y.min(b.y) - r).max(0.0), (a.y.max(b.y) + r).min(h - 1.0));
        if y_lo > y_hi {
            return true;
        }
        let first = (y_lo.floor() as usize) / BLOCK;
        let last = (y_hi.ceil() as usize).min(h as usize - 1) / BLOCK;
        (first..=last).all(|band| {
            // The segment's columns over the band's rows, reach included.
            let (r0, r1) = (
                (band * BLOCK) as f64 - r,
                ((band + 1) * BLOCK) as f64 - 1.0 + r,
            );
            let x_at = |y: f64| {
                if (b.y - a.y).abs() < 1e-12 {
                    None
                } else {
                    Some(a.x + (b.x - a.x) * ((y - a.y) / (b.y - a.y)).clamp(0.0, 1.0))
                }
            };
            let (x0, x1) = match (x_at(r0), x_at(r1)) {
                (Some(p), Some(q)) => (p.min(q), p.max(q)),
                _ => (a.x.min(b.x), a.x.max(b.x)),
            };
            let (x0, x1) = ((x0 - r).max(0.0), (x1 + r).min(w - 1.0));
            if x0 > x1 {
                return true;
            }
            self.spans
                .get(band)
                .is_some_and(|&(s0, s1)| s0 as f64 <= x0.floor() && x1.ceil() < s1 as f64)
        })
    }

    /// Sizes the buffer for a `w × h` frame, black and unconverted when the
    /// size changes.
    fn resize(&mut self, w: usize, h: usize) {
        if (self.image.width as usize, self.image.height as usize) != (w, h) {
            self.image = RgbImage::new(w as u32, h as u32);
            self.spans = vec![(0, 0); h.div_ceil(BLOCK)];
        }
    }

    /// Marks the blocks whose pixels may reach `limit` in some channel.
    fn find_lit(&mut self, f: &Yuv420Ref<'_>, limit: i32, bw: usize, bh: usize) {
        self.lit.clear();
        if limit <= 0 {
            // A face colour near black: nothing is provably darker.
            self.lit.resize(bw * bh, true);
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU runs AVX2 instructions, checked just above.
            unsafe { self.scratch.bounds_avx2(f, bw, bh) };
        } else {
            self.scratch.bounds(f, bw, bh);
        }
        #[cfg(not(target_arch = "x86_64"))]
        self.scratch.bounds(f, bw, bh);
        let Bounds {
            tiles, y_max, near, ..
        } = &mut self.scratch;
        // A block's taps reach three chroma samples past its tile, so the
        // tiles around it bound them: the ranges of the 3×3 tiles around
        // each, as a row pass then a column pass (6 merges a block, not 9).
        let merge = |t: [i32; 4], s: [i32; 4]| {
            [
                t[0].min(s[0]),
                t[1].max(s[1]),
                t[2].min(s[2]),
                t[3].max(s[3]),
            ]
        };
        near.clear();
        near.extend((0..bw * bh).map(|i| {
            let (row, bx) = (&tiles[i - i % bw..][..bw], i % bw);
            row[bx.saturating_sub(1)..(bx + 2).min(bw)]
                .iter()
                .fold(EMPTY_RANGES, |t, &s| merge(t, s))
        }));
        let bound = PeakBound::new(f.colour);
        for by in 0..bh {
            for bx in 0..bw {
                let t = (by.saturating_sub(1)..(by + 2).min(bh))
                    .fold(EMPTY_RANGES, |t, ty| merge(t, near[ty * bw + bx]));
                let peak = bound.at(y_max[by * bw + bx], (t[0], t[1]), (t[2], t[3]));
                self.lit.push(peak >= limit);
            }
        }
    }

    /// Makes the converted part exactly `spans`: converts them, and blackens
    /// what the last frame converted outside them (the blocks left black
    /// must read as background).
    fn set_spans(&mut self, f: &Yuv420Ref<'_>, spans: &[(usize, usize)]) {
        let (w, h) = (f.width as usize, f.height as usize);
        let data = &mut self.image.data;
        for (band, (&new, old)) in spans.iter().zip(self.spans.iter_mut()).enumerate() {
            let rows = band * BLOCK..((band + 1) * BLOCK).min(h);
            // Black where the old span reached beyond the new one.
            for (a, b) in [(old.0, old.1.min(new.0)), (old.0.max(new.1), old.1)] {
                if a < b {
                    for y in rows.clone() {
                        data[(y * w + a) * 3..(y * w + b) * 3].fill(0);
                    }
                }
            }
            *old = new;
        }
        self.converter.convert_spans(f, data, BLOCK, spans);
    }
}

/// The ranges `[u_min, u_max, v_min, v_max]` of no samples.
const EMPTY_RANGES: [i32; 4] = [i32::MAX, i32::MIN, i32::MAX, i32::MIN];

/// Per-frame bounds of the planes' blocks, and the row buffers that make them.
#[derive(Debug, Clone, Default)]
struct Bounds {
    /// Per chroma tile: min and max of the centred U and V samples.
    tiles: Vec<[i32; 4]>,
    /// Per chroma tile: the same over it and its neighbours in its row.
    near: Vec<[i32; 4]>,
    /// Per block: its brightest luma.
    y_max: Vec<u8>,
    /// Element-wise min and max of a band's U then V rows, each padded to
    /// whole tiles.
    lo: Vec<u8>,
    hi: Vec<u8>,
    /// Element-wise max of a band's luma rows.
    band: Vec<u8>,
    /// Scratch of [`fold_groups`], and the tiles' folds of `lo` and `hi`.
    fold: Vec<u8>,
    lo_t: Vec<u8>,
    hi_t: Vec<u8>,
    /// A chroma row de-interleaved (NV12).
    packed: Vec<u8>,
}

impl Bounds {
    /// [`bounds`](Self::bounds) compiled with AVX2, which
    /// [`PartialRgb::convert_for`] runs where the CPU has it (integer
    /// min and max: the same bounds either way).
    ///
    /// # Safety
    /// The CPU must support AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn bounds_avx2(&mut self, f: &Yuv420Ref<'_>, bw: usize, bh: usize) {
        self.bounds(f, bw, bh)
    }

    /// The chroma bounds of each tile and the brightest luma of each block.
    #[inline(always)]
    fn bounds(&mut self, f: &Yuv420Ref<'_>, bw: usize, bh: usize) {
        let (w, h) = (f.width as usize, f.height as usize);
        let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
        let ct = BLOCK / 2;
        // Chroma tiles line up with luma blocks: tile (tx, ty) is block (tx, ty).
        // Element-wise min and max down each band's rows first, then across
        // each tile or block (contiguous bytes both, which vectorise). Each
        // plane's row is padded to whole tiles with bytes that change no
        // bound.
        let cwp = bw * ct;
        let Bounds {
            tiles,
            y_max,
            lo,
            hi,
            band,
            packed,
            fold,
            lo_t,
            hi_t,
            ..
        } = self;
        tiles.clear();
        for ty in 0..bh {
            lo.clear();
            lo.resize(2 * cwp + ct, u8::MAX);
            hi.clear();
            hi.resize(2 * cwp + ct, u8::MIN);
            for r in ty * ct..((ty + 1) * ct).min(ch) {
                for (plane, at) in [(f.u, 0usize), (f.v, cwp)] {
                    let row = &plane[r * f.uv_stride..];
                    let row: &[u8] = if f.uv_step == 1 {
                        &row[..cw]
                    } else {
                        packed.clear();
                        packed.extend((0..cw).map(|i| row[i * f.uv_step]));
                        &packed[..]
                    };
                    for ((l, h), &p) in lo[at..at + cw]
                        .iter_mut()
                        .zip(&mut hi[at..at + cw])
                        .zip(row)
                    {
                        *l = (*l).min(p);
                        *h = (*h).max(p);
                    }
                }
            }
            lo_t.clear();
            hi_t.clear();
            fold_groups(lo, 2 * bw, ct, u8::min, fold, lo_t);
            fold_groups(hi, 2 * bw, ct, u8::max, fold, hi_t);
            tiles.extend((0..bw).map(|tx| {
                [lo_t[tx], hi_t[tx], lo_t[bw + tx], hi_t[bw + tx]].map(|b| i32::from(b) - 128)
            }));
        }
        // Brightest luma per block, the same way.
        y_max.clear();
        for by in 0..bh {
            band.clear();
            band.resize(bw * BLOCK + BLOCK, 0);
            for y in by * BLOCK..((by + 1) * BLOCK).min(h) {
                let row = &f.y[y * f.y_stride..y * f.y_stride + w];
                for (m, &p) in band.iter_mut().zip(row) {
                    *m = (*m).max(p);
                }
            }
            fold_groups(band, bw, BLOCK, u8::max, fold, y_max);
        }
    }
}

/// Appends to `out` the fold by `f` of each of the first `groups` groups of
/// `group` bytes of `v` (`group` a power of two; `v` holds at least `group`
/// more bytes, of any value, and is left scratch; `tmp` is scratch too).
///
/// As log2(group) whole-row passes (pairs, pairs of pairs, …), which the
/// compiler vectorises, where a fold per group stays scalar: each pass
/// takes `f` of every byte and the one `s` after it, so that after the pass
/// of `s` each byte holds the fold of the `2 s` from it, and a group's first
/// byte never reads past its group.
#[inline(always)]
fn fold_groups(
    v: &mut Vec<u8>,
    groups: usize,
    group: usize,
    f: impl Fn(u8, u8) -> u8 + Copy,
    tmp: &mut Vec<u8>,
    out: &mut Vec<u8>,
) {
    debug_assert!(group.is_power_of_two());
    let n = groups * group;
    assert!(v.len() >= n + group);
    tmp.resize(v.len(), 0);
    let mut s = 1;
    while s < group {
        for ((d, &a), &b) in tmp[..n].iter_mut().zip(&v[..n]).zip(&v[s..s + n]) {
            *d = f(a, b);
        }
        std::mem::swap(v, tmp);
        s *= 2;
    }
    out.extend(v[..n].iter().step_by(group));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::segment::PixelBox;
    use crate::synth::Rng;
    use crate::yuv::{yuv420_to_rgb, YuvColour};

    /// Planes of a dark noisy frame with a bright square and stray chroma.
    fn planes(w: usize, h: usize, seed: u64) -> (Vec<u8>, Vec<u8>, Vec<u8>) {
        let mut rng = Rng::new(seed);
        let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
        let mut y: Vec<u8> = (0..w * h)
            .map(|_| (16.0 + 12.0 * rng.uniform()) as u8)
            .collect();
        let (sx, sy) = (rng.uniform() * w as f64, rng.uniform() * h as f64);
        for yy in 0..h {
            for xx in 0..w {
                if (xx as f64 - sx).abs() < 20.0 && (yy as f64 - sy).abs() < 14.0 {
                    y[yy * w + xx] = 150 + (rng.uniform() * 80.0) as u8;
                }
            }
        }
        let mut chroma = |spread: f64| -> Vec<u8> {
            (0..cw * ch)
                .map(|_| {
                    let u = rng.uniform();
                    // Mostly neutral, sometimes far off (ringing, damage).
                    let d = if u < 0.9995 {
                        6.0 * (u - 0.5)
                    } else {
                        spread * (rng.uniform() - 0.5)
                    };
                    (128.0 + d).clamp(0.0, 255.0) as u8
                })
                .collect()
        };
        let u = chroma(255.0);
        let v = chroma(255.0);
        (y, u, v)
    }

    #[test]
    fn converted_pixels_and_dark_blocks_are_as_the_whole_conversion() {
        let colors = crate::detect::segment::default_colors();
        let mut p = PartialRgb::new();
        for (seed, (w, h)) in [(512usize, 512usize), (97, 61), (33, 17), (256, 256), (1, 1)]
            .into_iter()
            .enumerate()
        {
            for colour in [
                YuvColour::default(),
                YuvColour {
                    full_range: true,
                    ..YuvColour::default()
                },
            ] {
                let (y, u, v) = planes(w, h, seed as u64 + 1);
                let (cw, _) = (w.div_ceil(2), h.div_ceil(2));
                let f = Yuv420Ref::new(w as u32, h as u32, &y, w, &u, &v, cw, colour).unwrap();
                let mut full = RgbImage::new(1, 1);
                yuv420_to_rgb(&f, &mut full);
                for margin in [0, 12, 40] {
                    p.convert_for(&f, &colors, 70.0, margin);
                    if w >= 256 {
                        // Both kinds of block occur.
                        let part = p.converted_fraction();
                        assert!(part > 0.0 && part < 1.0, "{w}x{h}: {part}");
                    }
                    let limit = dark_limit(&colors, 70.0);
                    for (i, (a, b)) in p.image.data.chunks(3).zip(full.data.chunks(3)).enumerate() {
                        let (x, yy) = (i % w, i / w);
                        let converted = p.covers_box(&PixelBox {
                            x0: x,
                            y0: yy,
                            x1: x,
                            y1: yy,
                        });
                        if converted {
                            assert_eq!(a, b, "{w}x{h} pixel ({x}, {yy})");
                        } else {
                            assert_eq!(a, [0, 0, 0]);
                            // Left black only where the pixel is darker than the limit.
                            let peak = i32::from(*b.iter().max().unwrap());
                            assert!(peak < limit, "{w}x{h} ({x}, {yy}): {b:?} skipped");
                        }
                    }
                }
                p.complete(&f);
                assert!(p.image.data == full.data);
            }
        }
    }

    /// The passes of `fold_groups` give each group's plain fold, whatever
    /// the padding past the groups holds.
    #[test]
    fn group_folds_are_the_plain_folds() {
        let mut rng = Rng::new(5);
        let (mut tmp, mut out) = (Vec::new(), Vec::new());
        for group in [1, 2, 8, 16] {
            for groups in [0, 1, 3, 32, 33] {
                let mut v: Vec<u8> = (0..(groups + 1) * group)
                    .map(|_| (rng.uniform() * 256.0) as u8)
                    .collect();
                let want: Vec<(u8, u8)> = v
                    .chunks(group)
                    .take(groups)
                    .map(|g| (*g.iter().min().unwrap(), *g.iter().max().unwrap()))
                    .collect();
                let mut w = v.clone();
                out.clear();
                fold_groups(&mut v, groups, group, u8::min, &mut tmp, &mut out);
                assert_eq!(out, want.iter().map(|m| m.0).collect::<Vec<_>>());
                out.clear();
                fold_groups(&mut w, groups, group, u8::max, &mut tmp, &mut out);
                assert_eq!(out, want.iter().map(|m| m.1).collect::<Vec<_>>());
            }
        }
    }
}
