//! The AVX2 kernel (see [`super`]): 256-bit vectors, 16 chroma columns
//! (32 pixels) a step.

use std::arch::x86_64::*;

use super::{Lanes, Rows, SPLIT_BITS};
use crate::yuv::{Coefficients, RowTaps, Window, Yuv420Ref, CHROMA_BITS, COEF_BITS};

/// 16-byte masks that gather channel `ch` of 16 pixels into bytes
/// `16 c .. 16 c + 16` of their packed RGB (`-128` zeroes a byte).
const fn rgb_masks() -> [[[i8; 16]; 3]; 3] {
    let mut m = [[[-128i8; 16]; 3]; 3];
    let mut c = 0;
    while c < 3 {
        let mut j = 0;
        while j < 16 {
            let k = 16 * c + j;
            m[c][k % 3][j] = (k / 3) as i8;
            j += 1;
        }
        c += 1;
    }
    m
}
const RGB_MASKS: [[[i8; 16]; 3]; 3] = rgb_masks();

/// Eight lanes of `s` from `at`.
///
/// # Safety
/// `at + 8 <= s.len()`: unchecked, as the taps' loads are most of the
/// kernel's instructions (the caller checks the bound once a row).
#[inline(always)]
unsafe fn load(s: &[i32], at: usize) -> __m256i {
    debug_assert!(at + 8 <= s.len());
    _mm256_loadu_si256(s.as_ptr().add(at).cast())
}

/// The kernel of [`RectConverter::row`](crate::yuv::RectConverter): the same
/// passes over the same padded columns.
///
/// # Safety
/// The CPU must support AVX2.
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn row(
    rows: &mut Rows,
    f: &Yuv420Ref<'_>,
    k: &Coefficients,
    window: &Window,
    out: &mut [u8],
    yy: usize,
    cols: std::ops::Range<usize>,
) {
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
    let lanes = Lanes::new(k, weights);
    // Room for whole vectors past the last column.
    let len = n.next_multiple_of(16) + 32;
    let vw = lanes.vertical.map(|v| _mm256_set1_epi32(v));
    let (centring, low) = (
        _mm256_set1_epi32(lanes.centring),
        _mm256_set1_epi32(lanes.low),
    );
    // The high half of s << (16 − SPLIT_BITS) is s >> SPLIT_BITS.
    let split = |s: __m256i| {
        _mm256_blend_epi16(
            _mm256_and_si256(s, low),
            _mm256_slli_epi32(s, 16 - SPLIT_BITS as i32),
            0xaa,
        )
    };
    let rows_at = taps.tap_rows(window);
    let base: [[usize; 2]; 3] = std::array::from_fn(|q| [rows_at[2 * q], rows_at[2 * q + 1]]);
    for (dst, src) in [(&mut rows.su, &rows.u), (&mut rows.sv, &rows.v)] {
        dst.resize(len, 0);
        for p in (0..sw).step_by(16) {
            let (mut lo, mut hi) = (centring, centring);
            for (&[a, b], &wq) in base.iter().zip(&vw) {
                let a = _mm_loadu_si128(src[a + p..a + p + 16].as_ptr().cast());
                let b = _mm_loadu_si128(src[b + p..b + p + 16].as_ptr().cast());
                // Rows a and b side by side: one multiply-add takes both taps.
                let pairs_lo = _mm256_cvtepu8_epi16(_mm_unpacklo_epi8(a, b));
                let pairs_hi = _mm256_cvtepu8_epi16(_mm_unpackhi_epi8(a, b));
                lo = _mm256_add_epi32(lo, _mm256_madd_epi16(pairs_lo, wq));
                hi = _mm256_add_epi32(hi, _mm256_madd_epi16(pairs_hi, wq));
            }
            _mm256_storeu_si256(dst[at + p..at + p + 8].as_mut_ptr().cast(), split(lo));
            _mm256_storeu_si256(dst[at + p + 8..at + p + 16].as_mut_ptr().cast(), split(hi));
        }
        // Repeated edge samples, as the portable pass has them.
        taps.pad_edges(dst);
    }

    // The horizontal taps and the matrix (see `Lanes`).
    let sum_w: [__m256i; 4] = std::array::from_fn(|t| _mm256_set1_epi32(lanes.sum[t]));
    let diff_w: [__m256i; 3] = std::array::from_fn(|t| _mm256_set1_epi32(lanes.diff[t]));
    let [chroma_round, luma_even, luma_odd, round, red, green, blue, high] = [
        lanes.chroma_round,
        lanes.luma_even,
        lanes.luma_odd,
        lanes.round,
        lanes.red,
        lanes.green,
        lanes.blue,
        lanes.high,
    ]
    .map(|v| _mm256_set1_epi32(v));
    let masks: [[__m256i; 3]; 3] = std::array::from_fn(|c| {
        std::array::from_fn(|ch| {
            _mm256_broadcastsi128_si256(_mm_loadu_si128(RGB_MASKS[c][ch].as_ptr().cast()))
        })
    });

    let ystart = yy * f.y_stride + cols.start;
    let yrow = &f.y[ystart..ystart + m];
    let orow = &mut out[(yy * w + cols.start) * 3..(yy * w + cols.end) * 3];
    let (su, sv) = (&rows.su, &rows.sv);
    // The last taps' loads end here.
    assert!(su.len().min(sv.len()) >= n.next_multiple_of(16) + 15);
    let (mut ybuf, mut obuf) = ([0u8; 32], [0u8; 96]);
    for i in (0..n).step_by(16) {
        let x = 2 * i;
        let luma: &[u8] = if x + 32 <= m {
            &yrow[x..x + 32]
        } else {
            ybuf[..m - x].copy_from_slice(&yrow[x..]);
            &ybuf
        };
        // Sixteen pixels' channels, as i16 in pixel order, per half.
        let mut chans = [[_mm256_setzero_si256(); 2]; 3];
        for half in 0..2 {
            let ii = i + 8 * half;
            // Horizontal taps of the even columns (before) and odd (after),
            // rounded so the interpolated chroma is the high half.
            // Both columns' taps, rounded so the interpolated chroma is the
            // high half (the sums are exact, so halving the sum ± the
            // difference is too).
            let taps = |s: &[i32]| {
                let p: [__m256i; 7] = std::array::from_fn(|t| load(s, ii + t));
                let mut sum = _mm256_add_epi32(chroma_round, _mm256_madd_epi16(p[3], sum_w[3]));
                let mut diff = _mm256_setzero_si256();
                for t in 0..3 {
                    let (a, b) = (p[t], p[6 - t]);
                    sum =
                        _mm256_add_epi32(sum, _mm256_madd_epi16(_mm256_add_epi16(a, b), sum_w[t]));
                    diff = _mm256_add_epi32(
                        diff,
                        _mm256_madd_epi16(_mm256_sub_epi16(a, b), diff_w[t]),
                    );
                }
                (
                    _mm256_srai_epi32(_mm256_add_epi32(sum, diff), 1),
                    _mm256_srai_epi32(_mm256_sub_epi32(sum, diff), 1),
                )
            };
            let (ue, uo) = taps(su);
            let (ve, vo) = taps(sv);
            let uv = |u: __m256i, v: __m256i| _mm256_blend_epi16(_mm256_srli_epi32(u, 16), v, 0xaa);
            let (uve, uvo) = (uv(ue, ve), uv(uo, vo));
            // cbu U = (cbu − 2^14) U + 2^14 U, with U the high half of `u`.
            let blue_of = |u: __m256i, uv: __m256i| {
                _mm256_add_epi32(
                    _mm256_madd_epi16(uv, blue),
                    _mm256_srai_epi32(_mm256_and_si256(u, high), 2),
                )
            };
            let y = _mm256_cvtepu8_epi16(_mm_loadu_si128(luma[16 * half..].as_ptr().cast()));
            let y = _mm256_slli_epi16(y, CHROMA_BITS as i32);
            let le = _mm256_add_epi32(_mm256_madd_epi16(y, luma_even), round);
            let lo = _mm256_add_epi32(_mm256_madd_epi16(y, luma_odd), round);
            // Even pixels' channel in the low half, odd ones' in the high.
            let join = |e: __m256i, o: __m256i| {
                _mm256_blend_epi16(
                    _mm256_srai_epi32(e, (COEF_BITS + CHROMA_BITS) as i32),
                    _mm256_srai_epi32(o, (COEF_BITS + CHROMA_BITS - 16) as i32),
                    0xaa,
                )
            };
            chans[0][half] = join(
                _mm256_add_epi32(le, _mm256_madd_epi16(uve, red)),
                _mm256_add_epi32(lo, _mm256_madd_epi16(uvo, red)),
            );
            chans[1][half] = join(
                _mm256_add_epi32(le, _mm256_madd_epi16(uve, green)),
                _mm256_add_epi32(lo, _mm256_madd_epi16(uvo, green)),
            );
            chans[2][half] = join(
                _mm256_add_epi32(le, blue_of(ue, uve)),
                _mm256_add_epi32(lo, blue_of(uo, uvo)),
            );
        }
        // Clamped to bytes, pixels 0..16 in the low 128 bits and 16..32 in
        // the high (the in-lane pack interleaves them).
        let [r, g, b] =
            chans.map(|[a, b]| _mm256_permute4x64_epi64(_mm256_packus_epi16(a, b), 0xd8));
        let dst: &mut [u8] = if x + 32 <= m {
            &mut orow[3 * x..3 * x + 96]
        } else {
            &mut obuf
        };
        for (c, mask) in masks.iter().enumerate() {
            let v = _mm256_or_si256(
                _mm256_or_si256(
                    _mm256_shuffle_epi8(r, mask[0]),
                    _mm256_shuffle_epi8(g, mask[1]),
                ),
                _mm256_shuffle_epi8(b, mask[2]),
            );
            _mm_storeu_si128(
                dst[16 * c..16 * c + 16].as_mut_ptr().cast(),
                _mm256_castsi256_si128(v),
            );
            _mm_storeu_si128(
                dst[48 + 16 * c..64 + 16 * c].as_mut_ptr().cast(),
                _mm256_extracti128_si256(v, 1),
            );
        }
        if x + 32 > m {
            orow[3 * x..].copy_from_slice(&obuf[..3 * (m - x)]);
        }
    }
}
