//! Synthetic degradations for making realistic test frames from clean renders:
//! blur, sensor-like noise, the 4:2:0 chroma round trip of yuv420p video, and a
//! global colour drift. All are pure functions of their inputs; the random ones
//! take an explicit seed and use the crate's own [`Rng`], so a seed gives the
//! same frame on every run.

use crate::image::RgbImage;
use crate::math;
use crate::yuv::{Yuv420Ref, YuvColour};

/// Small, fast pseudo-random generator: xoshiro256** seeded through splitmix64.
/// Not for cryptography; meant for reproducible test data.
#[derive(Debug, Clone)]
pub struct Rng {
    s: [u64; 4],
    spare_normal: Option<f64>,
}

/// One step of splitmix64, which spreads any seed (0 included) over the
/// xoshiro state so that nearby seeds give unrelated streams.
fn splitmix64(x: &mut u64) -> u64 {
    *x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *x;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Rng {
    /// A generator whose whole stream is fixed by `seed`.
    pub fn new(seed: u64) -> Self {
        let mut x = seed;
        Rng {
            s: std::array::from_fn(|_| splitmix64(&mut x)),
            spare_normal: None,
        }
    }

    /// Next 64 uniformly distributed bits.
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let out = s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        out
    }

    /// Uniform in `[0, 1)`, 53 bits of resolution.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal sample (Box–Muller; the second value of each pair is
    /// kept for the next call).
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare_normal.take() {
            return z;
        }
        // 1 − u lies in (0, 1], so the logarithm is finite.
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        let r = (-2.0 * math::ln(u1)).sqrt();
        let (s, c) = math::sin_cos(std::f64::consts::TAU * u2);
        self.spare_normal = Some(r * s);
        r * c
    }
}

#[inline]
fn to_u8(v: f64) -> u8 {
    // Round half up, then clamp; `as` saturates, and NaN (never produced here) would give 0.
    (v + 0.5).floor().clamp(0.0, 255.0) as u8
}

#[inline]
fn to_u8_f32(v: f32) -> u8 {
    (v + 0.5).floor().clamp(0.0, 255.0) as u8
}

/// Separable Gaussian blur with standard deviation `sigma` px (both axes),
/// kernel truncated at `ceil(3 sigma)` px, edges extended by replication, result
/// rounded to the nearest level. `sigma <= 0` (or non-finite) returns a copy.
pub fn gaussian_blur(img: &RgbImage, sigma: f64) -> RgbImage {
    let (w, h) = (img.width as usize, img.height as usize);
    if !(sigma.is_finite() && sigma > 0.0) || w == 0 || h == 0 {
        return img.clone();
    }
    // Beyond a few image sizes every extra tap reads the replicated edge, so
    // cap the radius to bound the work for absurd sigmas.
    let r = ((3.0 * sigma).ceil() as usize).clamp(1, 4 * w.max(h));
    let mut kernel: Vec<f32> = (0..=2 * r)
        .map(|i| {
            let d = i as f64 - r as f64;
            math::exp(-0.5 * d * d / (sigma * sigma)) as f32
        })
        .collect();
    let norm: f32 = kernel.iter().sum();
    kernel.iter_mut().for_each(|k| *k /= norm);

    // Horizontal pass into f32, through a replicated-edge padded row.
    let mut tmp = vec![0.0f32; w * h * 3];
    let mut padded = vec![0.0f32; (w + 2 * r) * 3];
    for y in 0..h {
        let src = &img.data[y * w * 3..(y + 1) * w * 3];
        for (px, p) in padded.chunks_exact_mut(3).enumerate() {
            let sx = px.saturating_sub(r).min(w - 1);
            for c in 0..3 {
                p[c] = f32::from(src[sx * 3 + c]);
            }
        }
        let dst = &mut tmp[y * w * 3..(y + 1) * w * 3];
        for (x, d) in dst.chunks_exact_mut(3).enumerate() {
            let mut acc = [0.0f32; 3];
            for (t, &kw) in kernel.iter().enumerate() {
                let p = &padded[(x + t) * 3..(x + t) * 3 + 3];
                acc[0] += kw * p[0];
                acc[1] += kw * p[1];
                acc[2] += kw * p[2];
            }
            d.copy_from_slice(&acc);
        }
    }
    // Vertical pass: whole rows at a time, which keeps memory access linear.
    let mut out = RgbImage::new(img.width, img.height);
    let mut row = vec![0.0f32; w * 3];
    for y in 0..h {
        row.iter_mut().for_each(|v| *v = 0.0);
        for (t, &kw) in kernel.iter().enumerate() {
            let sy = (y + t).saturating_sub(r).min(h - 1);
            let src = &tmp[sy * w * 3..(sy + 1) * w * 3];
            for (a, s) in row.iter_mut().zip(src) {
                *a += kw * s;
            }
        }
        for (d, a) in out.data[y * w * 3..(y + 1) * w * 3].iter_mut().zip(&row) {
            *d = to_u8_f32(*a);
        }
    }
    out
}

/// Adds independent Gaussian noise of standard deviation `sigma` (8-bit
/// levels) to every channel of every pixel, then rounds and clamps to 0..=255.
/// The noise is fixed by `seed` (pixels in row-major order, channels R, G, B).
pub fn add_gaussian_noise(img: &RgbImage, sigma: f64, seed: u64) -> RgbImage {
    if !(sigma.is_finite() && sigma > 0.0) {
        return img.clone();
    }
    let mut rng = Rng::new(seed);
    let mut out = img.clone();
    for v in &mut out.data {
        *v = to_u8(f64::from(*v) + sigma * rng.normal());
    }
    out
}

// BT.601 luma weights.
const KR: f64 = 0.299;
const KB: f64 = 0.114;
const KG: f64 = 1.0 - KR - KB;

/// Y'CbCr (BT.601, limited range: Y' 16..235, Cb/Cr 16..240) of an 8-bit RGB
/// triple, unrounded.
fn rgb_to_ycbcr(rgb: &[u8]) -> [f64; 3] {
    let [r, g, b] = [rgb[0], rgb[1], rgb[2]].map(|v| f64::from(v) / 255.0);
    let y = KR * r + KG * g + KB * b;
    [
        16.0 + 219.0 * y,
        128.0 + 112.0 * (b - y) / (1.0 - KB),
        128.0 + 112.0 * (r - y) / (1.0 - KR),
    ]
}

/// A frame stored as yuv420p the way an encoder's colour conversion stores
/// it: RGB → Y'CbCr BT.601 limited range, Y' rounded per pixel, Cb and Cr
/// averaged over each 2×2 block (blocks cut by an odd edge average the pixels
/// they have; chroma sited at block centres) and rounded. Returns the packed
/// I420 planes (`Y`, then `U`, then `V`, no row padding), which
/// [`Yuv420Ref::packed`] reads.
pub fn rgb_to_i420(img: &RgbImage) -> Vec<u8> {
    let (w, h) = (img.width as usize, img.height as usize);
    let (cw, ch) = (w.div_ceil(2), h.div_ceil(2));
    let mut out = vec![0u8; w * h + 2 * cw * ch];
    let mut sums = vec![[0.0f64; 3]; cw * ch];
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let [yy, cb, cr] = rgb_to_ycbcr(&img.data[i * 3..i * 3 + 3]);
            out[i] = to_u8(yy);
            let s = &mut sums[(y / 2) * cw + x / 2];
            s[0] += cb;
            s[1] += cr;
            s[2] += 1.0;
        }
    }
    for (i, s) in sums.iter().enumerate() {
        out[w * h + i] = to_u8(s[0] / s[2]);
        out[w * h + cw * ch + i] = to_u8(s[1] / s[2]);
    }
    out
}

/// The colour loss of storing a frame as yuv420p (as H.264 proxy videos are)
/// and decoding it again: [`rgb_to_i420`], then the solver's own conversion
/// back ([`yuv420_to_rgb`](crate::yuv::yuv420_to_rgb)), the one every shell
/// decodes real videos with. No compression noise is added: this is only
/// what the pixel format costs.
pub fn chroma_420_round_trip(img: &RgbImage) -> RgbImage {
    if img.width == 0 || img.height == 0 {
        return img.clone();
    }
    let planes = rgb_to_i420(img);
    Yuv420Ref::packed(img.width, img.height, &planes, YuvColour::default())
        .expect("rgb_to_i420 gives the packed layout")
        .to_rgb()
}

/// Global colour drift: every pixel becomes `m · rgb + offset` (8-bit levels,
/// `m` row-major, row `c` gives output channel `c`), rounded and clamped.
pub fn color_transform(img: &RgbImage, m: &[[f64; 3]; 3], offset: [f64; 3]) -> RgbImage {
    let mut out = img.clone();
    for p in out.data.chunks_exact_mut(3) {
        let v = [p[0], p[1], p[2]].map(f64::from);
        for c in 0..3 {
            p[c] = to_u8(m[c][0] * v[0] + m[c][1] * v[1] + m[c][2] * v[2] + offset[c]);
        }
    }
    out
}

/// A `w × h` image of flat-coloured convex polygons on black, in order (a
/// later one adds to an earlier one where they overlap), each pixel the
/// colour times its 4×4-supersampled coverage: hand-made scenes for
/// detector tests (a face cut by the border, a sliver beside a face).
pub fn paint_polygons(
    w: u32,
    h: u32,
    polygons: &[(&[nalgebra::Vector2<f64>], [u8; 3])],
) -> RgbImage {
    let mut acc = vec![0.0f64; (w * h * 3) as usize];
    for (poly, c) in polygons {
        crate::render::polygon_coverage(
            poly,
            w,
            h,
            crate::render::AntiAlias::Supersample(4),
            |x, y, cov| {
                let i = ((y * w + x) * 3) as usize;
                for ch in 0..3 {
                    acc[i + ch] += cov * f64::from(c[ch]);
                }
            },
        )
        .expect("a test polygon of 3 to 8 finite vertices");
    }
    RgbImage {
        width: w,
        height: h,
        data: acc
            .iter()
            .map(|v| v.round().clamp(0.0, 255.0) as u8)
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cube::Face;

    fn flat(w: u32, h: u32, rgb: [u8; 3]) -> RgbImage {
        let mut img = RgbImage::new(w, h);
        img.data
            .chunks_exact_mut(3)
            .for_each(|p| p.copy_from_slice(&rgb));
        img
    }

    /// Left half `a`, right half `b`.
    fn split(w: u32, h: u32, a: [u8; 3], b: [u8; 3]) -> RgbImage {
        let mut img = RgbImage::new(w, h);
        for (i, p) in img.data.chunks_exact_mut(3).enumerate() {
            let x = i % w as usize;
            p.copy_from_slice(if x < w as usize / 2 { &a } else { &b });
        }
        img
    }

    #[test]
    fn rng_is_reproducible_and_roughly_normal() {
        let mut a = Rng::new(42);
        let mut b = Rng::new(42);
        let mut c = Rng::new(43);
        let xa: Vec<u64> = (0..8).map(|_| a.next_u64()).collect();
        let xb: Vec<u64> = (0..8).map(|_| b.next_u64()).collect();
        let xc: Vec<u64> = (0..8).map(|_| c.next_u64()).collect();
        assert_eq!(xa, xb);
        assert_ne!(xa, xc);
        let mut r = Rng::new(0);
        let n = 200_000;
        let z: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let mean = z.iter().sum::<f64>() / n as f64;
        let var = z.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.01, "{mean}");
        assert!((var - 1.0).abs() < 0.02, "{var}");
        let u: Vec<f64> = (0..n).map(|_| r.uniform()).collect();
        assert!(u.iter().all(|&v| (0.0..1.0).contains(&v)));
        assert!((u.iter().sum::<f64>() / n as f64 - 0.5).abs() < 0.01);
    }

    #[test]
    fn blur_keeps_flat_images_and_mass() {
        let img = flat(17, 9, [30, 200, 255]);
        assert_eq!(gaussian_blur(&img, 1.7), img);
        assert_eq!(gaussian_blur(&img, 0.0), img);
        // A single bright pixel spreads symmetrically and keeps its mass.
        let mut dot = RgbImage::new(21, 21);
        let c = (10 * 21 + 10) * 3;
        dot.data[c] = 255;
        let b = gaussian_blur(&dot, 1.0);
        let at = |x: usize, y: usize| b.data[(y * 21 + x) * 3];
        assert!(at(10, 10) > at(11, 10) && at(11, 10) > at(12, 10));
        assert_eq!(at(9, 10), at(11, 10));
        assert_eq!(at(10, 9), at(10, 11));
        let mass: u32 = b.data.iter().step_by(3).map(|&v| u32::from(v)).sum();
        assert!((i64::from(mass) - 255).abs() < 15, "{mass}");
        // Peak of a 2D Gaussian with sigma 1: 255 / (2 pi) ~ 40.6.
        assert!((i32::from(at(10, 10)) - 41).abs() <= 1, "{}", at(10, 10));
        // Tiny and odd images work.
        let one = flat(1, 1, [9, 9, 9]);
        assert_eq!(gaussian_blur(&one, 5.0), one);
    }

    #[test]
    fn noise_is_seeded_and_has_the_requested_sigma() {
        let img = flat(128, 128, [128, 128, 128]);
        let a = add_gaussian_noise(&img, 4.0, 7);
        assert_eq!(a, add_gaussian_noise(&img, 4.0, 7));
        assert_ne!(a, add_gaussian_noise(&img, 4.0, 8));
        let n = a.data.len() as f64;
        let d: Vec<f64> = a.data.iter().map(|&v| f64::from(v) - 128.0).collect();
        let mean = d.iter().sum::<f64>() / n;
        let sd = (d.iter().map(|v| v * v).sum::<f64>() / n).sqrt();
        assert!(mean.abs() < 0.1, "{mean}");
        // Rounding adds 1/12 of a level squared.
        assert!((sd - (16.0f64 + 1.0 / 12.0).sqrt()).abs() < 0.1, "{sd}");
        // Clamping at the ends.
        let white = add_gaussian_noise(&flat(8, 8, [255, 255, 255]), 20.0, 1);
        assert!(white.data.contains(&255));
        assert_eq!(add_gaussian_noise(&img, 0.0, 1), img);
    }

    #[test]
    fn chroma_round_trip_keeps_flat_colours() {
        for face in Face::ALL {
            let c = face.color();
            for (w, h) in [(8, 8), (7, 5)] {
                let out = chroma_420_round_trip(&flat(w, h, c));
                for p in out.data.chunks_exact(3) {
                    for ch in 0..3 {
                        let d = (i32::from(p[ch]) - i32::from(c[ch])).abs();
                        assert!(d <= 2, "{face:?} {c:?} -> {p:?}");
                    }
                }
            }
        }
        for g in [0u8, 16, 128, 255] {
            let out = chroma_420_round_trip(&flat(4, 4, [g, g, g]));
            assert!(out
                .data
                .iter()
                .all(|&v| (i32::from(v) - i32::from(g)).abs() <= 1));
        }
    }

    #[test]
    fn chroma_round_trip_smears_colour_edges_but_not_luma() {
        let red = Face::PosY.color();
        let green = Face::PosX.color();
        // An edge between chroma blocks (x = 8 of 16) and one inside a block (x = 7 of 14).
        for w in [16u32, 14] {
            let img = split(w, 4, red, green);
            let out = chroma_420_round_trip(&img);
            let row: Vec<[u8; 3]> = (0..w as usize)
                .map(|x| [out.data[x * 3], out.data[x * 3 + 1], out.data[x * 3 + 2]])
                .collect();
            let e = w as usize / 2;
            // Far from the edge, colours survive.
            for x in [0, w as usize - 1] {
                let want = if x < e { red } else { green };
                assert!(row[x]
                    .iter()
                    .zip(&want)
                    .all(|(a, b)| (*a as i32 - *b as i32).abs() <= 2));
            }
            // Next to it, they are mixed: the red pixel beside the edge has gained green.
            assert!(row[e - 1][1] > red[1] + 10, "{w}: {:?}", row[e - 1]);
            assert!(row[e][0] > green[0] + 10, "{w}: {:?}", row[e]);
        }
        let img = split(10, 6, red, green);
        assert_eq!(chroma_420_round_trip(&img), chroma_420_round_trip(&img));
        assert_eq!(chroma_420_round_trip(&RgbImage::new(0, 0)).data.len(), 0);
        assert_eq!(chroma_420_round_trip(&flat(1, 1, red)).data.len(), 3);
    }

    #[test]
    fn colour_transform_applies_matrix_and_offset() {
        let img = flat(2, 2, [100, 50, 200]);
        let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        assert_eq!(color_transform(&img, &id, [0.0; 3]), img);
        let m = [[0.9, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.5]];
        let out = color_transform(&img, &m, [2.0, -60.0, 0.0]);
        assert_eq!(&out.data[..3], &[97, 0, 255]);
    }
}
