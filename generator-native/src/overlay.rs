//! Overlay videos of a finished track: the proxy frames with the detected quads,
//! the reprojected cube and its axes drawn over them, optionally beside the
//! source video with the axes at the tracked point.
//!
//! The frames are decoded a second time rather than kept from the tracking
//! pass, so memory stays bounded; only the finished (smoothed) poses are drawn.

use std::path::{Path, PathBuf};

use image::imageops::FilterType;
use nalgebra::Vector2;
use proxypose_solver::camera::CropResize;
use proxypose_solver::frame::FrameStatus;
use proxypose_solver::{Cube, Intrinsics, RgbImage, SolveError, TrackResult, TrackedFrame};

use crate::draw;
use crate::video::{open_video, FrameSource, VideoError, VideoWriter, WriterOptions};

/// The source video beside the proxy, and how the proxy was cut from it.
#[derive(Debug, Clone)]
pub struct SourcePanel {
    /// The source video or frame folder.
    pub path: PathBuf,
    /// The marked pixel in source pixels; it fixes the square crop the proxy
    /// was made from (docs/conventions.md, Generation: Input preparation).
    /// `None`: the crop is centred.
    pub query: Option<[f64; 2]>,
}

/// Why an overlay could not be written. `Display` is one line naming the file.
#[derive(Debug, thiserror::Error)]
pub enum OverlayError {
    /// Reading or writing video failed.
    #[error(transparent)]
    Video(#[from] VideoError),
    /// The inputs do not fit together.
    #[error("{}: {reason}", path.display())]
    Mismatch {
        /// The file concerned.
        path: PathBuf,
        /// What does not fit.
        reason: String,
    },
}

/// Colour of the status box in the top-left corner of each proxy panel.
fn status_color(f: &TrackedFrame) -> draw::Rgb {
    match (f.status, f.suspect) {
        (_, true) => [255, 40, 40],
        (FrameStatus::Detected, false) => [40, 220, 40],
        _ => [255, 200, 0],
    }
}

/// Draws one proxy frame's overlay in place.
pub fn draw_proxy_frame(img: &mut RgbImage, track: &TrackResult, f: &TrackedFrame) {
    let k = track.video_intrinsics();
    let cube = Cube::new(track.cube_edge);
    draw::detected_quads(img, &f.faces);
    draw::cube_edges(img, &cube, &f.pose, &k);
    draw::axes(img, &f.pose, &k, cube.edge, 2.0);
    let s = (img.height.min(img.width) / 40).max(6) as i64;
    draw::fill_rect(img, 4, 4, s, s, status_color(f));
}

/// The source camera, from the proxy camera and the crop the proxy was cut
/// with (the solver's [`proxypose_solver::proxy_geometry::source_camera`]).
fn source_camera(
    proxy: &Intrinsics,
    sw: u32,
    sh: u32,
    query: Option<[f64; 2]>,
) -> Result<Intrinsics, String> {
    if (sw, sh) == (proxy.width, proxy.height) && query.is_none() {
        return Ok(*proxy);
    }
    if proxy.width != proxy.height {
        return Err(format!(
            "the source is {sw}x{sh} but the proxy is {}x{} and not square, so the crop between them is unknown",
            proxy.width, proxy.height
        ));
    }
    let q = query.unwrap_or([0.5 * f64::from(sw) - 0.5, 0.5 * f64::from(sh) - 0.5]);
    let crop = CropResize::square_around(sw, sh, Vector2::new(q[0], q[1]), proxy.width)
        .map_err(|e| e.to_string())?;
    Ok(proxypose_solver::proxy_geometry::source_camera(
        proxy,
        &crop,
        (sw, sh),
    ))
}

/// Intrinsics of an image scaled by `s` (pixel centres map as `(u + 0.5) s − 0.5`).
fn scaled(k: &Intrinsics, s: f64, width: u32, height: u32) -> Intrinsics {
    Intrinsics {
        fx: k.fx * s,
        fy: k.fy * s,
        cx: (k.cx + 0.5) * s - 0.5,
        cy: (k.cy + 0.5) * s - 0.5,
        width,
        height,
    }
}

/// Resizes an RGB frame (bilinear) to `w × h`.
fn resize(img: RgbImage, w: u32, h: u32) -> RgbImage {
    if (img.width, img.height) == (w, h) {
        return img;
    }
    let buf = image::RgbImage::from_raw(img.width, img.height, img.data)
        .expect("RgbImage holds width * height * 3 bytes");
    let out = image::imageops::resize(&buf, w, h, FilterType::Triangle);
    RgbImage {
        width: w,
        height: h,
        data: out.into_raw(),
    }
}

/// Copies `src` into `dst` with its top-left corner at column `x0`.
fn blit(dst: &mut RgbImage, src: &RgbImage, x0: u32) {
    let (dw, sw) = (dst.width as usize * 3, src.width as usize * 3);
    for y in 0..src.height.min(dst.height) as usize {
        let d = y * dw + x0 as usize * 3;
        dst.data[d..d + sw].copy_from_slice(&src.data[y * sw..(y + 1) * sw]);
    }
}

/// Writes the overlay of `track` over the proxy video at `proxy` to `out`
/// (`.mp4`, `.webm` or a PNG folder), optionally with the source beside it.
/// `progress` is called after every frame with the number written.
pub fn write_overlay(
    track: &TrackResult,
    proxy: &Path,
    source: Option<&SourcePanel>,
    out: &Path,
    fps: f64,
    mut progress: impl FnMut(u64),
) -> Result<PathBuf, OverlayError> {
    let mut frames = open_video(proxy)?;
    let (pw, ph) = (frames.info().width, frames.info().height);
    if (pw, ph) != (track.intrinsics.width, track.intrinsics.height) {
        return Err(OverlayError::Mismatch {
            path: proxy.to_path_buf(),
            reason: format!(
                "video is {pw}x{ph} but the track's camera is {}x{}",
                track.intrinsics.width, track.intrinsics.height
            ),
        });
    }
    let mut src: Option<(Box<dyn FrameSource>, Intrinsics, u32)> = None;
    if let Some(panel) = source {
        let s = open_video(&panel.path)?;
        let (sw, sh) = (s.info().width, s.info().height);
        let mismatch = |reason: String| OverlayError::Mismatch {
            path: panel.path.clone(),
            reason,
        };
        let ks = source_camera(&track.intrinsics, sw, sh, panel.query).map_err(mismatch)?;
        // Shown at the proxy's height, so both panels share one frame.
        let scale = f64::from(ph) / f64::from(sh);
        let dw = ((f64::from(sw) * scale).round() as u32).max(1);
        src = Some((s, scaled(&ks, scale, dw, ph), dw));
    }
    let panel_w = src.as_ref().map_or(0, |s| s.2);
    let mut writer = VideoWriter::create(
        out,
        WriterOptions {
            fps,
            pad_odd: true,
            deterministic: false,
            ..Default::default()
        },
    )?;
    let cube = Cube::new(track.cube_edge);
    let mut canvas = RgbImage::new(pw + panel_w, ph);
    for f in &track.frames {
        let Some(mut img) = frames.next_frame()? else {
            break;
        };
        draw_proxy_frame(&mut img, track, f);
        let Some((s, ks, dw)) = src.as_mut() else {
            writer.write_frame(&img)?;
            progress(f.index as u64 + 1);
            continue;
        };
        canvas.data.fill(0);
        blit(&mut canvas, &img, 0);
        // A source shorter than the proxy leaves its panel black.
        if let Some(frame) = s.next_frame()? {
            let mut shown = resize(frame, *dw, ph);
            draw::axes(&mut shown, &f.pose, ks, cube.edge, 3.0);
            blit(&mut canvas, &shown, pw);
        }
        writer.write_frame(&canvas)?;
        progress(f.index as u64 + 1);
    }
    Ok(writer.finish()?)
}

/// The source camera for `proxy`'s intrinsics, for callers that draw on the
/// source themselves (see [`SourcePanel`]).
pub fn source_intrinsics(
    proxy: &Intrinsics,
    source_width: u32,
    source_height: u32,
    source_query: Option<[f64; 2]>,
) -> Result<Intrinsics, SolveError> {
    source_camera(proxy, source_width, source_height, source_query)
        .map_err(SolveError::InvalidInput)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn source_camera_inverts_the_crop() {
        let ks = Intrinsics::from_fov_deg(1280, 720, 60.0).unwrap();
        let q = [900.0, 400.0];
        let crop = CropResize::square_around(1280, 720, Vector2::new(q[0], q[1]), 512).unwrap();
        let kp = ks.through(&crop);
        let back = source_camera(&kp, 1280, 720, Some(q)).unwrap();
        for (a, b) in [
            (back.fx, ks.fx),
            (back.fy, ks.fy),
            (back.cx, ks.cx),
            (back.cy, ks.cy),
        ] {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
    }

    #[test]
    fn scaling_keeps_projections_consistent() {
        let k = Intrinsics::from_fov_deg(100, 80, 50.0).unwrap();
        let s = scaled(&k, 2.0, 200, 160);
        let p = nalgebra::Vector3::new(0.1, -0.05, 1.0);
        let (a, b) = (k.project(&p), s.project(&p));
        assert!(((a.x + 0.5) * 2.0 - 0.5 - b.x).abs() < 1e-12);
        assert!(((a.y + 0.5) * 2.0 - 0.5 - b.y).abs() < 1e-12);
    }
}
