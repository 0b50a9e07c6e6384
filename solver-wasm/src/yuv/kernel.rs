//! The SIMD kernels of [`RectConverter`](super::RectConverter): AVX2 on
//! x86-64 CPUs that have it, SIMD128 in WebAssembly built with it (the
//! page's fast module). Both compute the portable row passes' sums in 16-bit
//! multiply-adds (`vpmaddwd`, `i32x4.dot_i16x8_s`), which give the same
//! exact integers, so the same bytes (tests hold the paths together).
//!
//! The portable passes' 32-bit multiplies are slow on x86 and in wasm, and
//! the multiplier is what the passes wait on, so every product in a kernel
//! is of two `i16` and there are as few as the sums allow: the vertical pass
//! multiplies the chroma of two rows at once (their bytes interleaved); the
//! vertical sums, which do not fit `i16`, are split into
//! `lo + 2^SPLIT_BITS · hi` so that one multiply-add with the weights
//! `(w, 2^SPLIT_BITS · w)` takes a whole tap; and the horizontal pass takes
//! the sum and the difference of a chroma sample's even and odd columns,
//! whose mirrored weights pair up their taps (7 multiplies for 12 taps).

// Where no kernel is built (wasm32 without SIMD128, other CPUs), its
// buffers and constants go unused.
#![cfg_attr(
    not(any(
        target_arch = "x86_64",
        all(target_arch = "wasm32", target_feature = "simd128")
    )),
    allow(dead_code)
)]

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
mod simd128;

use super::{Coefficients, Window, Yuv420Ref, CHROMA_BITS, COEF_BITS, LANCZOS_BEFORE};

/// Low bits of a split vertical sum: 2^4 times the largest paired tap
/// (2 · 913) still fits `i16`, and so does the high part of the sum of two
/// sums (|sum| < 2^18).
const SPLIT_BITS: u32 = 4;

// The kernels take the interpolated chroma as the high half of a 32-bit lane
// and the channels from one 32-bit shift of each: they need these shifts.
const _: () = assert!(20 - CHROMA_BITS == 16);
const _: () = assert!(COEF_BITS + CHROMA_BITS >= 16);

/// The kernels' row buffers.
#[derive(Debug, Clone, Default)]
pub(super) struct Rows {
    /// The window's chroma samples as they are (de-interleaved, not
    /// centred: the centring is one subtraction from each sum), with slack
    /// for whole vectors read past the last row's end.
    u: Vec<u8>,
    v: Vec<u8>,
    /// One luma row's vertical sums (×1024), split `(lo, hi)`, padded as
    /// the portable pass pads them.
    su: Vec<i32>,
    sv: Vec<i32>,
}

/// Proof that this build and CPU run a kernel and that the frame's matrix
/// fits its `i16` multiplies; only [`Kernel::for_matrix`] makes one.
#[derive(Debug, Clone, Copy)]
pub(super) struct Kernel(());

impl Kernel {
    /// The kernel for coefficients `k`, if there is one: where the CPU has
    /// AVX2 (x86-64) or the build has SIMD128 (wasm32), and the matrix fits
    /// (all do for the matrices and ranges there are; the blue coefficient,
    /// which does not, is taken as `2^14 + rest`).
    pub(super) fn for_matrix(k: &Coefficients) -> Option<Kernel> {
        let fits = [k.cy, k.crv, -k.cgu, -k.cgv, k.cbu - (1 << 14)]
            .iter()
            .all(|&c| i16::try_from(c).is_ok());
        #[cfg(target_arch = "x86_64")]
        let cpu = std::arch::is_x86_feature_detected!("avx2");
        #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
        let cpu = true;
        #[cfg(not(any(
            target_arch = "x86_64",
            all(target_arch = "wasm32", target_feature = "simd128")
        )))]
        let cpu = false;
        (fits && cpu).then_some(Kernel(()))
    }

    /// Copies the chroma rows `window.r0..r1`, columns `window.c0..` of `f`
    /// into `rows`.
    pub(super) fn centre(self, rows: &mut Rows, f: &Yuv420Ref<'_>, window: &Window, r1: usize) {
        let width = window.width;
        for (dst, plane) in [(&mut rows.u, f.u), (&mut rows.v, f.v)] {
            dst.clear();
            for r in window.r0..r1 {
                let src = &plane[r * f.uv_stride + window.c0 * f.uv_step..];
                if f.uv_step == 1 {
                    dst.extend_from_slice(&src[..width]);
                } else {
                    dst.extend((0..width).map(|i| src[i * f.uv_step]));
                }
            }
            dst.extend([0; 16]);
        }
    }

    /// The kernel of [`RectConverter::row`](super::RectConverter): the same
    /// passes over the same padded columns.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn row(
        self,
        rows: &mut Rows,
        f: &Yuv420Ref<'_>,
        k: &Coefficients,
        window: &Window,
        out: &mut [u8],
        yy: usize,
        cols: std::ops::Range<usize>,
    ) {
        // SAFETY: a `Kernel` exists only where the CPU runs AVX2.
        #[cfg(target_arch = "x86_64")]
        unsafe {
            avx2::row(rows, f, k, window, out, yy, cols)
        };
        #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
        simd128::row(rows, f, k, window, out, yy, cols);
        #[cfg(not(any(
            target_arch = "x86_64",
            all(target_arch = "wasm32", target_feature = "simd128")
        )))]
        let _ = (rows, f, k, window, out, yy, cols);
    }
}

/// The kernels' constants as 32-bit lanes (two `i16` where paired), which
/// each kernel splats into its vectors: one derivation for both.
struct Lanes {
    /// The vertical taps' weights, rows `2q` and `2q + 1` paired.
    vertical: [i32; 3],
    /// Added to each vertical sum of raw samples: the weights' sum (1024)
    /// times −128 turns it into the sum of the centred samples.
    centring: i32,
    /// The low `SPLIT_BITS` of a 32-bit lane.
    low: i32,
    /// The horizontal taps `(w, 2^SPLIT_BITS · w)` of the sum of a chroma
    /// sample's even and odd columns and of their difference: column 2i's
    /// taps are samples P0..P5 (padded i..) with weights B, and column
    /// 2i + 1's P1..P6 with B mirrored, so their sum is
    /// B0 (P0 + P6) + (B1 + B5)(P1 + P5) + (B2 + B4)(P2 + P4) + 2 B3 P3 and
    /// their difference B0 (P0 − P6) + (B1 − B5)(P1 − P5) + (B2 − B4)(P2 − P4).
    sum: [i32; 4],
    diff: [i32; 3],
    /// Twice the rounding of ×2^20 to ×2^CHROMA_BITS, as the sum is twice a
    /// column's.
    chroma_round: i32,
    /// The luma coefficient for the even pixel of a pair and the odd one.
    luma_even: i32,
    luma_odd: i32,
    /// The rounding, less the luma offset's term (cy · y0 · 2^CHROMA_BITS).
    round: i32,
    /// The chroma coefficients against the lane `(U, V)`; blue's less 2^14,
    /// whose part is added as a shift.
    red: i32,
    green: i32,
    blue: i32,
    /// The high half of a 32-bit lane.
    high: i32,
}

impl Lanes {
    fn new(k: &Coefficients, weights: &[i32; 6]) -> Lanes {
        let b = LANCZOS_BEFORE;
        let tap = |w: i32| pair(w, w << SPLIT_BITS);
        Lanes {
            vertical: std::array::from_fn(|q| pair(weights[2 * q], weights[2 * q + 1])),
            centring: -128 * weights.iter().sum::<i32>(),
            low: (1 << SPLIT_BITS) - 1,
            sum: [tap(b[0]), tap(b[1] + b[5]), tap(b[2] + b[4]), tap(2 * b[3])],
            diff: [tap(b[0]), tap(b[1] - b[5]), tap(b[2] - b[4])],
            chroma_round: 1 << (20 - CHROMA_BITS),
            luma_even: pair(k.cy, 0),
            luma_odd: pair(0, k.cy),
            round: (1 << (COEF_BITS + CHROMA_BITS - 1)) - ((k.y0 * k.cy) << CHROMA_BITS),
            red: pair(0, k.crv),
            green: pair(-k.cgu, -k.cgv),
            blue: pair(k.cbu - (1 << 14), 0),
            high: !0xffff,
        }
    }
}

/// A lane of two `i16`: `lo` in the low half.
fn pair(lo: i32, hi: i32) -> i32 {
    (lo & 0xffff) | (hi << 16)
}
