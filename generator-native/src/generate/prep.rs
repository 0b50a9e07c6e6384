//! Model inputs from pixels and back: the square crop around the query,
//! resized to the model's side (docs/conventions.md, Generation: Input
//! preparation: the largest square that keeps the query as central as
//! possible, bilinear), pixel values in [−1, 1] laid out
//! `[3, F, H, W]`, the canonical first proxy frame, and decoded clips back to
//! RGB frames.

use image::imageops::FilterType;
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
}

/// Crops `frame` with `crop` and resizes it to the crop's output size with a
/// triangle (bilinear) filter, which averages when shrinking as PIL's
/// bilinear resize does.
pub fn crop_resize(frame: &RgbImage, crop: &CropResize) -> Result<RgbImage> {
    if frame.data.len() != 3 * (frame.width * frame.height) as usize {
        return Err(GenerateError::Invalid(
            "frame buffer has the wrong size".into(),
        ));
    }
    if crop.x0 + crop.width > frame.width || crop.y0 + crop.height > frame.height {
        return Err(GenerateError::Invalid(format!(
            "crop {crop:?} does not fit a {}x{} frame",
            frame.width, frame.height
        )));
    }
    // Only the crop's rows are copied, not the whole frame.
    let (w, x0) = (frame.width as usize, crop.x0 as usize);
    let mut cut = Vec::with_capacity(3 * (crop.width * crop.height) as usize);
    for y in crop.y0..crop.y0 + crop.height {
        let row = y as usize * w;
        cut.extend_from_slice(&frame.data[3 * (row + x0)..3 * (row + x0 + crop.width as usize)]);
    }
    let cut = image::RgbImage::from_raw(crop.width, crop.height, cut).expect("sized above");
    let out = if (crop.width, crop.height) == (crop.out_width, crop.out_height) {
        cut
    } else {
        image::imageops::resize(&cut, crop.out_width, crop.out_height, FilterType::Triangle)
    };
    Ok(RgbImage {
        width: out.width(),
        height: out.height(),
        data: out.into_raw(),
    })
}

/// Writes `img` as channel planes in [−1, 1] into frame `f` of a
/// `[3, frames, H, W]` buffer.
fn put_frame(data: &mut [f32], frames: usize, f: usize, img: &RgbImage) {
    let plane = (img.width * img.height) as usize;
    for (p, px) in img.data.chunks_exact(3).enumerate() {
        for c in 0..3 {
            data[(c * frames + f) * plane + p] = f32::from(px[c]) / 127.5 - 1.0;
        }
    }
}

/// One frame `[3, 1, H, W]` in [−1, 1].
pub fn frame_tensor(img: &RgbImage) -> Vec<f32> {
    let mut data = vec![0.0; 3 * (img.width * img.height) as usize];
    put_frame(&mut data, 1, 0, img);
    data
}

/// Skips `skip` frames of `source`, then reads `frames` frames, crops and
/// resizes each with `crop` and stacks them as `[3, frames, H, W]` in
/// [−1, 1]. A video with fewer frames is padded by repeating its last frame
/// (`frames_read` says how many are real); one with none left is an error.
/// `progress` gets the frames done.
pub fn read_clip(
    source: &mut dyn FrameSource,
    crop: &CropResize,
    skip: usize,
    frames: usize,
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
    let mut last: Option<RgbImage> = None;
    let mut read = 0;
    while read < frames {
        let Some(frame) = decode(source)? else { break };
        let img = crop_resize(&frame, crop)?;
        put_frame(&mut data, frames, read, &img);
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
    for f in read..frames {
        put_frame(&mut data, frames, f, &last);
    }
    Ok(Clip {
        data,
        frames_read: read,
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

/// Frame `f` of a decoded `[3, frames, H, W]` clip in [−1, 1] as RGB8
/// (rounded, clamped).
pub fn clip_frame(data: &[f32], frames: usize, f: usize, width: u32, height: u32) -> RgbImage {
    let plane = (width * height) as usize;
    let mut out = vec![0u8; 3 * plane];
    for p in 0..plane {
        for c in 0..3 {
            let v = data[(c * frames + f) * plane + p];
            out[3 * p + c] = ((v + 1.0) * 127.5).round().clamp(0.0, 255.0) as u8;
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
        // Output pixel 10 covers source columns 120 and 121: mean 120.5.
        let r = out.data[3 * 10];
        assert!((i32::from(r) - 120).abs() <= 1, "{r}");
    }

    #[test]
    fn tensors_round_trip_through_minus_one_one() {
        let img = gradient(8, 4);
        let t = frame_tensor(&img);
        assert!(t.iter().all(|v| (-1.0..=1.0).contains(v)));
        assert_eq!(t[0], -1.0); // red of pixel 0 is 0
        let back = clip_frame(&t, 1, 0, 8, 4);
        assert_eq!(back.data, img.data);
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
