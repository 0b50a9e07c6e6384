//! The YUV → RGB conversion's bytes on fixed random frames, which the native
//! build (its AVX2 kernel or portable passes, held equal by the unit tests)
//! and both wasm32 builds (the SIMD128 kernel, the portable passes) must
//! give alike: every size from 1 to 40 pixels wide with three heights each,
//! a few large odd ones, padded strides, I420 and NV12, every matrix and
//! range.
//!
//! One line per size, `rgb <w>x<h> <FNV-1a hash of both layouts' RGB>`;
//! `golden.txt` holds the native build's lines. `tests/bit_parity.rs`
//! checks them natively (re-writes them with `PROXYPOSE_BLESS=1`),
//! `tests/wasm_bindings.rs` in WebAssembly.
#![allow(dead_code)]

use proxypose_solver::yuv::yuv420_to_rgb;
use proxypose_solver::{RgbImage, Yuv420Ref, YuvColour, YuvMatrix};

/// The native build's lines.
pub const GOLDEN: &str = include_str!("golden.txt");

/// FNV-1a, 64 bits, continued from `h`.
fn fnv(h: u64, bytes: &[u8]) -> u64 {
    bytes
        .iter()
        .fold(h, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

/// `n` bytes of a seeded linear congruential generator.
fn bytes(n: usize, seed: u32) -> Vec<u8> {
    let mut s = seed.wrapping_mul(2_654_435_761).wrapping_add(12_345);
    (0..n)
        .map(|_| {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (s >> 24) as u8
        })
        .collect()
}

/// The lines of this build.
pub fn lines() -> Vec<String> {
    let colours: Vec<YuvColour> = [YuvMatrix::Bt601, YuvMatrix::Bt709, YuvMatrix::Bt2020]
        .into_iter()
        .flat_map(|matrix| [false, true].map(|full_range| YuvColour { matrix, full_range }))
        .collect();
    let sizes = (1..=40u32)
        .flat_map(|w| [w % 7 + 1, w, 41 - w].map(move |h| (w, h)))
        .chain([(511, 37), (37, 511), (512, 64), (97, 33)]);
    let mut out = RgbImage::default();
    sizes
        .enumerate()
        .map(|(n, (w, h))| {
            let pad = n % 3 * 5;
            let (ys, cs) = (w as usize + pad, w.div_ceil(2) as usize + pad);
            let seed = n as u32 * 3;
            let y = bytes(ys * h as usize, seed);
            let u = bytes(cs * h.div_ceil(2) as usize, seed + 1);
            let v = bytes(cs * h.div_ceil(2) as usize, seed + 2);
            let uv: Vec<u8> = u.iter().zip(&v).flat_map(|(a, b)| [*a, *b]).collect();
            let colour = colours[n % colours.len()];
            let i420 = Yuv420Ref::new(w, h, &y, ys, &u, &v, cs, colour).unwrap();
            let nv12 = Yuv420Ref::nv12(w, h, &y, ys, &uv, 2 * cs, colour).unwrap();
            let mut hash = 0xcbf2_9ce4_8422_2325;
            for f in [i420, nv12] {
                yuv420_to_rgb(&f, &mut out);
                hash = fnv(hash, &out.data);
            }
            format!("rgb {w}x{h} {hash:016x}")
        })
        .collect()
}

/// The golden file's text for `lines`.
pub fn golden_text(lines: &[String]) -> String {
    let mut s = String::from(
        "# tests/golden_rgb: the native build's conversions; the wasm32 builds must give the same.\n",
    );
    for l in lines {
        s.push_str(l);
        s.push('\n');
    }
    s
}

/// `Ok` when `lines` are the golden ones; else a report of those that differ.
pub fn check(lines: &[String]) -> Result<(), String> {
    let want: Vec<&str> = GOLDEN.lines().filter(|l| !l.starts_with('#')).collect();
    let mut report = String::new();
    if want.len() != lines.len() {
        report += &format!(
            "{} lines, the golden file has {}\n",
            lines.len(),
            want.len()
        );
    }
    for (g, w) in lines.iter().zip(&want) {
        if g != w {
            report += &format!("got  {g}\nwant {w}\n");
        }
    }
    if report.is_empty() {
        Ok(())
    } else {
        Err(report)
    }
}
