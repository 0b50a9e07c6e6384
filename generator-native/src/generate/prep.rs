//! Model inputs from pixels and back, by the released pipeline's rules
//! (docs/generation.md, Fidelity): the square crop around the query
//! ([`CropResize::square_around`]), resized to the model's side with
//! OpenCV's `INTER_LINEAR` ([`resize_linear`]), pixel values in [−1, 1] laid
//! out `[3, F, H, W]`, the canonical first proxy frame, and decoded clips
//! back to RGB frames ([`clip_frame`], truncating). The query in proxy
//! pixels is the solver's [`CropResize::released_query`].

use nalgebra::Vector2;
use proxypose_solver::{canonical_pose, AntiAlias, CropResize, Cube, Intrinsics, RgbImage};

use super::{GenerateError, Result};
use crate::video::FrameSource;

/// A source clip ready for the VAE encoder.
#[derive(Debug, Clone)]
pub struct Clip {
    /// `[3, F, H, W]` values in [−1, 1], row-major.
    pub data: Vec<f32>,
    /// Frames taken from the video (the rest, if any, repeat the last one).
    pub frames_read: usize,
    /// The frames read, after crop and resize, when asked for.
    pub images: Vec<RgbImage>,
}

/// Fractional bits of OpenCV's fixed-point resize weights
/// (`INTER_RESIZE_COEF_BITS`).
const COEF_BITS: u32 = 11;

/// For each of `out` output pixels along one axis of `len` source pixels:
/// the two source indices and their fixed-point weights, as OpenCV's
/// `resize` computes them for `INTER_LINEAR`: the centre
/// `(d + 0.5)·len/out − 0.5` (in `f32`), floored, indices clamped to the
/// image; weights `1 − f` and `f` rounded to 11 bits. Along x (`clamp_x`)
/// OpenCV also moves a centre outside the image onto the edge pixel with
/// weights (1, 0); along y it keeps the weights and reads the edge row twice,
/// which rounds differently by up to 1.
fn linear_taps(len: usize, out: usize, clamp_x: bool) -> Vec<([usize; 2], [i32; 2])> {
    let scale = 1.0 / (out as f64 / len as f64);
    let one = (1 << COEF_BITS) as f32;
    let last = len as i64 - 1;
    (0..out)
        .map(|d| {
            let f = ((d as f64 + 0.5) * scale - 0.5) as f32;
            let mut s = f.floor() as i64;
            let mut f = f - s as f32;
            if clamp_x && s < 0 {
                (s, f) = (0, 0.0);
            }
            if clamp_x && s >= last {
                (s, f) = (last, 0.0);
            }
            let w0 = ((1.0 - f) * one).round_ties_even() as i32;
            let w1 = (f * one).round_ties_even() as i32;
            let at = |i: i64| i.clamp(0, last) as usize;
            ([at(s), at(s + 1)], [w0, w1])
        })
        .collect()
}

/// Resizes the `w × h` window at `(x0, y0)` of `src` to `out_w × out_h` as
/// OpenCV's `cv2.resize(..., interpolation=cv2.INTER_LINEAR)` does for 8-bit
/// images, bit for bit: bilinear with half-pixel centres, edge pixels
/// repeated, 11-bit fixed-point weights, no averaging when shrinking. The
/// released pipeline resizes its crops this way, so the model saw this
/// sampling (aliasing included) in training.
pub fn resize_linear(
    src: &RgbImage,
    (x0, y0, w, h): (u32, u32, u32, u32),
    out_w: u32,
    out_h: u32,
) -> RgbImage {
    let (sw, x0, y0) = (src.width as usize, x0 as usize, y0 as usize);
    let (w, h, ow, oh) = (w as usize, h as usize, out_w as usize, out_h as usize);
    let xt = linear_taps(w, ow, true);
    let yt = linear_taps(h, oh, false);
    // Horizontal pass of one source row into 3·ow values scaled by 2^11.
    let row = |y: usize, buf: &mut Vec<i32>| {
        buf.clear();
        let line = &src.data[3 * (y0 + y) * sw + 3 * x0..][..3 * w];
        for &([s, s1], [a0, a1]) in &xt {
            for c in 0..3 {
                let (p0, p1) = (i32::from(line[3 * s + c]), i32::from(line[3 * s1 + c]));
                buf.push(p0 * a0 + p1 * a1);
            }
        }
    };
    let mut data = Vec::with_capacity(3 * ow * oh);
    let (mut r0, mut r1) = (Vec::with_capacity(3 * ow), Vec::with_capacity(3 * ow));
    for &([s0, s1], [b0, b1]) in &yt {
        row(s0, &mut r0);
        row(s1, &mut r1);
        // OpenCV's VResizeLinear for 8 bits: the rows shifted by 4, each
        // product shifted by 16, then rounded by 2 bits.
        for (&p0, &p1) in r0.iter().zip(&r1) {
            let v = ((b0 * (p0 >> 4)) >> 16) + ((b1 * (p1 >> 4)) >> 16) + 2;
            data.push((v >> 2).clamp(0, 255) as u8);
        }
    }
    RgbImage {
        width: out_w,
        height: out_h,
        data,
    }
}

/// Crops `frame` with `crop` and resizes it to the crop's output size with
/// [`resize_linear`].
pub fn crop_resize(frame: &RgbImage, crop: &CropResize) -> Result<RgbImage> {
    if frame.data.len() != 3 * (frame.width * frame.height) as usize {
        return Err(GenerateError::Invalid(
            "frame buffer has the wrong size".into(),
        ));
    }
    if crop.x0 + crop.width > frame.width
        || crop.y0 + crop.height > frame.height
        || crop.width == 0
        || crop.height == 0
    {
        return Err(GenerateError::Invalid(format!(
            "crop {crop:?} does not fit a {}x{} frame",
            frame.width, frame.height
        )));
    }
    Ok(resize_linear(
        frame,
        (crop.x0, crop.y0, crop.width, crop.height),
        crop.out_width,
        crop.out_height,
    ))
}

/// Writes `img` as channel planes in [−1, 1] into frame `f` of a
/// `[3, frames, H, W]` buffer.
fn put_frame(data: &mut [f32], frames: usize, f: usize, img: &RgbImage) {
    let plane = (img.width * img.height) as usize;
    for (p, px) in img.data.chunks_exact(3).enumerate() {
        for c in 0..3 {
            // The released encoder's arithmetic, in f32: x / 255 · 2 − 1.
            data[(c * frames + f) * plane + p] = f32::from(px[c]) / 255.0 * 2.0 - 1.0;
        }
    }
}

/// One frame `[3, 1, H, W]` in [−1, 1].
pub fn frame_tensor(img: &RgbImage) -> Vec<f32> {
    let mut data = vec![0.0; 3 * (img.width * img.height) as usize];
    put_frame(&mut data, 1, 0, img);
    data
}

/// What [`read_clip`] does with a video that ends before the clip is full.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ShortClip {
    /// Refuse, naming the frames needed: the model's graphs have a fixed
    /// clip length, and the released pipeline never pads, so a padded clip
    /// is an input the model never saw.
    #[default]
    Refuse,
    /// Repeat the last frame to the model's length.
    PadLast,
}

/// Skips `skip` frames of `source`, then reads `frames` frames, crops and
/// resizes each with `crop` and stacks them as `[3, frames, H, W]` in
/// [−1, 1]. A video that ends early is refused or padded as `short` says
/// (`frames_read` says how many frames are real); one with none left is an
/// error. With `keep`, the resized frames are returned too (`images`).
/// `progress` gets the frames done.
pub fn read_clip(
    source: &mut dyn FrameSource,
    crop: &CropResize,
    skip: usize,
    frames: usize,
    short: ShortClip,
    keep: bool,
    mut progress: impl FnMut(usize),
) -> Result<Clip> {
    let decode = |source: &mut dyn FrameSource| {
        source
            .next_frame()
            .map_err(|e| GenerateError::Invalid(e.to_string()))
    };
    for skipped in 0..skip {
        if decode(source)?.is_none() {
            return Err(GenerateError::Invalid(format!(
                "{}: --start {skip}: the video has only {skipped} frames",
                source.path().display()
            )));
        }
    }
    let (w, h) = (crop.out_width as usize, crop.out_height as usize);
    let mut data = vec![0.0f32; 3 * frames * w * h];
    let mut images = vec![];
    let mut last: Option<RgbImage> = None;
    let mut read = 0;
    while read < frames {
        let Some(frame) = decode(source)? else { break };
        let img = crop_resize(&frame, crop)?;
        put_frame(&mut data, frames, read, &img);
        if keep {
            images.push(img.clone());
        }
        last = Some(img);
        read += 1;
        progress(read);
    }
    let Some(last) = last else {
        return Err(GenerateError::Invalid(if skip > 0 {
            format!(
                "{}: --start {skip}: the video has only {skip} frames",
                source.path().display()
            )
        } else {
            format!("{}: the video has no frames", source.path().display())
        }));
    };
    if read < frames && short == ShortClip::Refuse {
        let from = if skip > 0 {
            format!(" from --start {skip}")
        } else {
            String::new()
        };
        return Err(GenerateError::Invalid(format!(
            "{}: the video has {read} frames{from}; this model folder needs {frames} (its \
             graphs have a fixed clip length): use a longer clip, an earlier --start, or \
             --pad-short to repeat the last frame",
            source.path().display()
        )));
    }
    for f in read..frames {
        put_frame(&mut data, frames, f, &last);
    }
    Ok(Clip {
        data,
        frames_read: read,
        images,
    })
}

/// The canonical first proxy frame for `query` (proxy pixels) in the proxy
/// camera `k`, rendered as the released renderer does: 2 × 2 supersampling,
/// area averaging.
pub fn first_proxy_frame(k: &Intrinsics, query: Vector2<f64>) -> RgbImage {
    let cube = Cube::for_image(k.height, k.fy);
    let pose = canonical_pose(k, query);
    proxypose_solver::render(&cube, &pose, k, AntiAlias::Supersample(2))
}

/// Frame `f` of a decoded `[3, frames, H, W]` clip in [−1, 1] as RGB8 by the
/// released pipeline's rule, `((v + 1) / 2 · 255)` in `f32`, clipped to
/// [0, 255] and truncated (NumPy's `astype(uint8)`), so that a proxy's colours
/// are the ones the released tracker was tuned on.
pub fn clip_frame(data: &[f32], frames: usize, f: usize, width: u32, height: u32) -> RgbImage {
    let plane = (width * height) as usize;
    let mut out = vec![0u8; 3 * plane];
    for p in 0..plane {
        for c in 0..3 {
            let v = data[(c * frames + f) * plane + p];
            out[3 * p + c] = ((v + 1.0) / 2.0 * 255.0).clamp(0.0, 255.0) as u8;
        }
    }
    RgbImage {
        width,
        height,
        data: out,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gradient(w: u32, h: u32) -> RgbImage {
        let mut data = Vec::with_capacity((3 * w * h) as usize);
        for y in 0..h {
            for x in 0..w {
                data.extend_from_slice(&[(x % 256) as u8, (y % 256) as u8, 200]);
            }
        }
        RgbImage {
            width: w,
            height: h,
            data,
        }
    }

    #[test]
    fn crop_takes_the_square_around_the_query() {
        let img = gradient(300, 200);
        let crop = CropResize::square_around(300, 200, Vector2::new(250.0, 100.0), 200).unwrap();
        assert_eq!((crop.x0, crop.y0, crop.width), (100, 0, 200));
        let out = crop_resize(&img, &crop).unwrap();
        // No resize at equal size: pixel (0, 0) is source (100, 0).
        assert_eq!(&out.data[..3], &[100, 0, 200]);
        let half = CropResize {
            out_width: 100,
            out_height: 100,
            ..crop
        };
        let out = crop_resize(&img, &half).unwrap();
        assert_eq!((out.width, out.height), (100, 100));
        // Output pixel 10 sits at source column 100 + 20.5: 120.5, rounded.
        let r = out.data[3 * 10];
        assert!((i32::from(r) - 120).abs() <= 1, "{r}");
    }

    fn row(values: &[u8]) -> RgbImage {
        RgbImage {
            width: values.len() as u32,
            height: 1,
            data: values.iter().flat_map(|&v| [v, v, v]).collect(),
        }
    }

    /// Values OpenCV's fixed-point INTER_LINEAR gives (worked through its
    /// arithmetic by hand): edges repeated when enlarging, no averaging when
    /// shrinking.
    #[test]
    fn resize_is_opencv_inter_linear() {
        let up = resize_linear(&row(&[0, 255]), (0, 0, 2, 1), 4, 1);
        let r: Vec<u8> = up.data.iter().step_by(3).copied().collect();
        assert_eq!(r, [0, 64, 191, 255]);
        // 3 -> 1 samples the middle pixel; an area filter would give 80.
        let down = resize_linear(&row(&[10, 200, 30]), (0, 0, 3, 1), 1, 1);
        assert_eq!(down.data, [200, 200, 200]);
        // A 3x3 grey image to 4x5, as cv2.resize gives it (OpenCV 4.14 and
        // 5.1): the top row reads row 0 twice with weights (1/8, 7/8), so it
        // has 60 where the row alone resized gives 61.
        let grey = [48u8, 68, 100, 249, 67, 40, 127, 45, 33];
        let img = RgbImage {
            width: 3,
            height: 3,
            data: grey.iter().flat_map(|&v| [v, v, v]).collect(),
        };
        let out = resize_linear(&img, (0, 0, 3, 3), 4, 5);
        let got: Vec<u8> = out.data.iter().step_by(3).copied().collect();
        let want = [
            48, 60, 80, 100, 128, 90, 71, 76, 249, 135, 57, 40, 176, 99, 47, 36, 127, 76, 40, 33,
        ];
        assert_eq!(got, want);
        let top = resize_linear(&row(&grey[..3]), (0, 0, 3, 1), 4, 1);
        assert_eq!(top.data[3], 61);
        // Equal size is a copy of the window.
        let img = gradient(40, 30);
        let same = resize_linear(&img, (5, 3, 20, 20), 20, 20);
        assert_eq!(&same.data[..3], &img.data[3 * (3 * 40 + 5)..][..3]);
    }

    #[test]
    fn tensors_round_trip_through_minus_one_one() {
        let img = gradient(8, 4);
        let t = frame_tensor(&img);
        assert!(t.iter().all(|v| (-1.0..=1.0).contains(v)));
        assert_eq!(t[0], -1.0); // red of pixel 0 is 0
        let back = clip_frame(&t, 1, 0, 8, 4);
        // Decoding truncates, so a value can come back one lower.
        for (b, o) in back.data.iter().zip(&img.data) {
            assert!(*b == *o || *b + 1 == *o, "{b} vs {o}");
        }
        let v = clip_frame(&[0.999, -1.5, 2.0], 1, 0, 1, 1);
        assert_eq!(v.data, [254, 0, 255]);
    }

    #[test]
    fn first_frame_puts_the_cube_corner_on_the_query() {
        let k = Intrinsics::from_fov_deg(64, 64, 45.0).unwrap();
        let img = first_proxy_frame(&k, Vector2::new(31.5, 31.5));
        let lit = img
            .data
            .chunks_exact(3)
            .filter(|p| p.iter().any(|&c| c > 40))
            .count();
        assert!(lit > 100, "cube covers {lit} px");
        let centre = &img.data[3 * (32 * 64 + 32)..][..3];
        assert!(centre.iter().any(|&c| c > 40), "{centre:?}");
    }
}
