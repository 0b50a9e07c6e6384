//! The SIMD128 kernel (see [`super`]): the AVX2 kernel's arithmetic in
//! 128-bit vectors, 8 chroma columns (16 pixels) a step. Built where the
//! wasm32 build enables `simd128` (the page's fast module; browsers without
//! it load the portable build), so no runtime check is needed.

use core::arch::wasm32::*;

use super::{Lanes, Rows, SPLIT_BITS};
use crate::yuv::{Coefficients, RowTaps, Window, Yuv420Ref, CHROMA_BITS, COEF_BITS};

/// Four lanes of `s` from `at`, unchecked: the taps' loads are most of the
/// kernel's instructions, so the caller checks the bound once a row.
///
/// # Safety
/// `at + 4 <= s.len()`.
#[inline(always)]
unsafe fn load(s: &[i32], at: usize) -> v128 {
    debug_assert!(at + 4 <= s.len());
    v128_load(s.as_ptr().add(at).cast())
}

/// The first 16 bytes of `s` (checked).
#[inline(always)]
fn load_bytes(s: &[u8]) -> v128 {
    let s = &s[..16];
    // SAFETY: `s` has 16 bytes; v128_load has no alignment requirement.
    unsafe { v128_load(s.as_ptr().cast()) }
}

/// Writes `v` to the first 16 bytes of `s` (checked).
#[inline(always)]
fn store_bytes(s: &mut [u8], v: v128) {
    let s = &mut s[..16];
    // SAFETY: `s` has 16 bytes; v128_store has no alignment requirement.
    unsafe { v128_store(s.as_mut_ptr().cast(), v) }
}

/// Writes `v` to the first 4 lanes of `s` (checked).
#[inline(always)]
fn store_lanes(s: &mut [i32], v: v128) {
    let s = &mut s[..4];
    // SAFETY: `s` has 4 lanes; v128_store has no alignment requirement.
    unsafe { v128_store(s.as_mut_ptr().cast(), v) }
}

/// The `i16` lanes of `a` at even positions and of `b` at odd ones.
#[inline(always)]
fn blend_odd(a: v128, b: v128) -> v128 {
    i16x8_shuffle::<0, 9, 2, 11, 4, 13, 6, 15>(a, b)
}

/// Byte indices of the two shuffles that interleave 16 pixels' R, G and B
/// (each 16 bytes in pixel order) into chunk `c` (bytes `16 c ..`) of their
/// packed RGB: the first takes R and G (indices 16.. are G's), the second
/// keeps those and takes B.
const fn interleave(c: usize) -> [[usize; 16]; 2] {
    let mut m = [[0; 16]; 2];
    let mut j = 0;
    while j < 16 {
        let k = 16 * c + j;
        let (pixel, channel) = (k / 3, k % 3);
        m[0][j] = if channel == 1 { 16 + pixel } else { pixel };
        m[1][j] = if channel == 2 { 16 + pixel } else { j };
        j += 1;
    }
    m
}
const INTERLEAVE: [[[usize; 16]; 2]; 3] = [interleave(0), interleave(1), interleave(2)];

/// `i8x16_shuffle` by a constant index array.
macro_rules! shuffle_by {
    ($a:expr, $b:expr, $m:expr) => {
        i8x16_shuffle::<
            { $m[0] },
            { $m[1] },
            { $m[2] },
            { $m[3] },
            { $m[4] },
            { $m[5] },
            { $m[6] },
            { $m[7] },
            { $m[8] },
            { $m[9] },
            { $m[10] },
            { $m[11] },
            { $m[12] },
            { $m[13] },
            { $m[14] },
            { $m[15] },
        >($a, $b)
    };
}

/// The kernel of [`RectConverter::row`](crate::yuv::RectConverter): the same
/// passes over the same padded columns.
#[allow(clippy::too_many_arguments)]
pub(super) fn row(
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
    let vw = lanes.vertical.map(|v| i32x4_splat(v));
    let (centring, low) = (i32x4_splat(lanes.centring), i32x4_splat(lanes.low));
    // The high half of s << (16 − SPLIT_BITS) is s >> SPLIT_BITS.
    let split = |s: v128| blend_odd(v128_and(s, low), i32x4_shl(s, 16 - SPLIT_BITS));
    let rows_at = taps.tap_rows(window);
    let base: [[usize; 2]; 3] = std::array::from_fn(|q| [rows_at[2 * q], rows_at[2 * q + 1]]);
    for (dst, src) in [(&mut rows.su, &rows.u), (&mut rows.sv, &rows.v)] {
        dst.resize(len, 0);
        for p in (0..sw).step_by(16) {
            let mut acc = [centring; 4];
            for (&[a, b], &wq) in base.iter().zip(&vw) {
                let (a, b) = (load_bytes(&src[a + p..]), load_bytes(&src[b + p..]));
                // Rows a and b side by side: one multiply-add takes both taps.
                let lo =
                    i8x16_shuffle::<0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, 7, 23>(a, b);
                let hi =
                    i8x16_shuffle::<8, 24, 9, 25, 10, 26, 11, 27, 12, 28, 13, 29, 14, 30, 15, 31>(
                        a, b,
                    );
                let pairs = [
                    u16x8_extend_low_u8x16(lo),
                    u16x8_extend_high_u8x16(lo),
                    u16x8_extend_low_u8x16(hi),
                    u16x8_extend_high_u8x16(hi),
                ];
                for (a, p) in acc.iter_mut().zip(pairs) {
                    *a = i32x4_add(*a, i32x4_dot_i16x8(p, wq));
                }
            }
            for (j, a) in acc.into_iter().enumerate() {
                store_lanes(&mut dst[at + p + 4 * j..], split(a));
            }
        }
        // Repeated edge samples, as the portable pass has them.
        taps.pad_edges(dst);
    }

    // The horizontal taps and the matrix (see `Lanes`).
    let sum_w: [v128; 4] = std::array::from_fn(|t| i32x4_splat(lanes.sum[t]));
    let diff_w: [v128; 3] = std::array::from_fn(|t| i32x4_splat(lanes.diff[t]));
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
    .map(|v| i32x4_splat(v));

    let ystart = yy * f.y_stride + cols.start;
    let yrow = &f.y[ystart..ystart + m];
    let orow = &mut out[(yy * w + cols.start) * 3..(yy * w + cols.end) * 3];
    let (su, sv) = (&rows.su, &rows.sv);
    // The last taps' loads end here.
    assert!(su.len().min(sv.len()) >= n.next_multiple_of(8) + 6);
    let (mut ybuf, mut obuf) = ([0u8; 16], [0u8; 48]);
    for i in (0..n).step_by(8) {
        let x = 2 * i;
        let luma = if x + 16 <= m {
            load_bytes(&yrow[x..])
        } else {
            ybuf[..m - x].copy_from_slice(&yrow[x..]);
            load_bytes(&ybuf)
        };
        // Sixteen pixels' channels, as i16 in pixel order, per half.
        let mut chans = [[i32x4_splat(0); 2]; 3];
        for (half, y) in [u16x8_extend_low_u8x16(luma), u16x8_extend_high_u8x16(luma)]
            .into_iter()
            .enumerate()
        {
            let ii = i + 4 * half;
            // Both columns' taps, rounded so the interpolated chroma is the
            // high half (the sums are exact, so halving the sum ± the
            // difference is too).
            let taps = |s: &[i32]| {
                // SAFETY: ii + 6 + 4 <= n.next_multiple_of(8) + 6 <= s.len(),
                // asserted above.
                let p: [v128; 7] = std::array::from_fn(|t| unsafe { load(s, ii + t) });
                let mut sum = i32x4_add(chroma_round, i32x4_dot_i16x8(p[3], sum_w[3]));
                let mut diff = i32x4_splat(0);
                for t in 0..3 {
                    let (a, b) = (p[t], p[6 - t]);
                    sum = i32x4_add(sum, i32x4_dot_i16x8(i16x8_add(a, b), sum_w[t]));
                    diff = i32x4_add(diff, i32x4_dot_i16x8(i16x8_sub(a, b), diff_w[t]));
                }
                (
                    i32x4_shr(i32x4_add(sum, diff), 1),
                    i32x4_shr(i32x4_sub(sum, diff), 1),
                )
            };
            let (ue, uo) = taps(su);
            let (ve, vo) = taps(sv);
            // (U, V): the high halves of `u` and `v`.
            let uv = |u: v128, v: v128| i16x8_shuffle::<1, 9, 3, 11, 5, 13, 7, 15>(u, v);
            let (uve, uvo) = (uv(ue, ve), uv(uo, vo));
            // cbu U = (cbu − 2^14) U + 2^14 U, with U the high half of `u`.
            let blue_of = |u: v128, uv: v128| {
                i32x4_add(i32x4_dot_i16x8(uv, blue), i32x4_shr(v128_and(u, high), 2))
            };
            let y = i16x8_shl(y, CHROMA_BITS);
            let le = i32x4_add(i32x4_dot_i16x8(y, luma_even), round);
            let lo = i32x4_add(i32x4_dot_i16x8(y, luma_odd), round);
            // Even pixels' channel in the low half, odd ones' in the high.
            let join = |e: v128, o: v128| {
                blend_odd(
                    i32x4_shr(e, COEF_BITS + CHROMA_BITS),
                    i32x4_shr(o, COEF_BITS + CHROMA_BITS - 16),
                )
            };
            chans[0][half] = join(
                i32x4_add(le, i32x4_dot_i16x8(uve, red)),
                i32x4_add(lo, i32x4_dot_i16x8(uvo, red)),
            );
            chans[1][half] = join(
                i32x4_add(le, i32x4_dot_i16x8(uve, green)),
                i32x4_add(lo, i32x4_dot_i16x8(uvo, green)),
            );
            chans[2][half] = join(
                i32x4_add(le, blue_of(ue, uve)),
                i32x4_add(lo, blue_of(uo, uvo)),
            );
        }
        // Clamped to bytes, 16 pixels in order.
        let [r, g, b] = chans.map(|[a, b]| u8x16_narrow_i16x8(a, b));
        let dst: &mut [u8] = if x + 16 <= m {
            &mut orow[3 * x..3 * x + 48]
        } else {
            &mut obuf
        };
        let rg = [
            shuffle_by!(r, g, INTERLEAVE[0][0]),
            shuffle_by!(r, g, INTERLEAVE[1][0]),
            shuffle_by!(r, g, INTERLEAVE[2][0]),
        ];
        store_bytes(&mut dst[..], shuffle_by!(rg[0], b, INTERLEAVE[0][1]));
        store_bytes(&mut dst[16..], shuffle_by!(rg[1], b, INTERLEAVE[1][1]));
        store_bytes(&mut dst[32..], shuffle_by!(rg[2], b, INTERLEAVE[2][1]));
        if x + 16 > m {
            orow[3 * x..].copy_from_slice(&obuf[..3 * (m - x)]);
        }
    }
}
