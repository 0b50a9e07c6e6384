//! The camera a depth network's intrinsics give a video: Depth Anything 3
//! estimates intrinsics for the images it processed, which it resizes (e.g.
//! to 504 px on the long side), so its `intrinsics` are in those pixels and
//! are rescaled to the video by the ratio of the sizes, per axis, as the
//! released pipeline does. One rule for `generate --da3`, `track --depth`
//! and the page, which is why it lives in the solver.

use serde::{Deserialize, Serialize};

use crate::camera::CameraSpec;
use crate::error::SolveError;

/// What a file's intrinsics say, rescaled to the video.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Da3Camera {
    /// Focal length, video px: the mean over frames of `(fx sx + fy sy) / 2`
    /// (square pixels), `sx`, `sy` the video-over-processed size ratios.
    pub focal: f64,
    /// The processed image size `(width, height)` the intrinsics are in, px.
    pub processed: (usize, usize),
    /// Frames averaged.
    pub frames: usize,
    /// Frame 0's `[fx, fy, cx, cy]` rescaled to the video, video px: each
    /// row of its matrix scaled by its axis's size ratio (`K[0] · W / w`,
    /// `K[1] · H / h`), the released pipeline's camera.
    pub frame0: [f64; 4],
}

impl Da3Camera {
    /// The camera of `intrinsics`, `frames` row-major 3 × 3 matrices in the
    /// pixels of `processed` = `(width, height)` images, for a `video` =
    /// `(width, height)` video. Errors: a length other than `9 · frames`, an
    /// empty size, a focal length that is not a positive number, a principal
    /// point that is not finite.
    pub fn from_intrinsics(
        intrinsics: &[f32],
        frames: usize,
        processed: (usize, usize),
        video: (u32, u32),
    ) -> Result<Da3Camera, SolveError> {
        let bad = |m: String| Err(SolveError::InvalidInput(m));
        if frames == 0 || intrinsics.len() != 9 * frames {
            return bad(format!(
                "\"intrinsics\" holds {} values, expected 9 per frame for {frames} frames",
                intrinsics.len()
            ));
        }
        if processed.0 == 0 || processed.1 == 0 || video.0 == 0 || video.1 == 0 {
            return bad(format!(
                "image sizes {processed:?} (the intrinsics') and {video:?} (the video's) must \
                 not be empty"
            ));
        }
        let sx = f64::from(video.0) / processed.0 as f64;
        let sy = f64::from(video.1) / processed.1 as f64;
        let mut sum = 0.0;
        for (f, m) in intrinsics.chunks_exact(9).enumerate() {
            let (fx, fy) = (f64::from(m[0]), f64::from(m[4]));
            if !(fx.is_finite() && fy.is_finite() && fx > 0.0 && fy > 0.0) {
                return bad(format!(
                    "frame {f}: focal lengths ({fx}, {fy}) are not positive numbers"
                ));
            }
            sum += 0.5 * (fx * sx + fy * sy);
        }
        let k = intrinsics;
        let (cx, cy) = (f64::from(k[2]) * sx, f64::from(k[5]) * sy);
        if !(cx.is_finite() && cy.is_finite()) {
            return bad(format!(
                "frame 0: principal point ({cx}, {cy}) is not finite"
            ));
        }
        Ok(Da3Camera {
            focal: sum / frames as f64,
            processed,
            frames,
            frame0: [f64::from(k[0]) * sx, f64::from(k[4]) * sy, cx, cy],
        })
    }

    /// The camera a track takes from these intrinsics: the mean focal length
    /// and frame 0's principal point.
    pub fn spec(&self) -> CameraSpec {
        CameraSpec {
            fov_deg: None,
            focal_px: Some(self.focal),
            principal_point: Some([self.frame0[2], self.frame0[3]]),
            cube_edge: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn k(fx: f32, fy: f32, cx: f32, cy: f32) -> [f32; 9] {
        [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]
    }

    #[test]
    fn rescales_each_axis_by_its_size_ratio() {
        // 504 × 280 processed, a 1008 × 700 video: ×2 and ×2.5.
        let mut m = k(400.0, 300.0, 250.0, 140.0).to_vec();
        m.extend(k(420.0, 320.0, 0.0, 0.0));
        let c = Da3Camera::from_intrinsics(&m, 2, (504, 280), (1008, 700)).unwrap();
        assert_eq!(c.frame0, [800.0, 750.0, 500.0, 350.0]);
        assert_eq!(
            c.focal,
            0.5 * (0.5 * (800.0 + 750.0) + 0.5 * (840.0 + 800.0))
        );
        let s = c.spec();
        assert_eq!(s.focal_px, Some(c.focal));
        assert_eq!(s.principal_point, Some([500.0, 350.0]));
    }

    #[test]
    fn bad_intrinsics_are_errors() {
        let good = k(400.0, 400.0, 250.0, 140.0);
        assert!(Da3Camera::from_intrinsics(&good[..8], 1, (504, 280), (1008, 700)).is_err());
        assert!(Da3Camera::from_intrinsics(&good, 1, (0, 280), (1008, 700)).is_err());
        let e = Da3Camera::from_intrinsics(&k(0.0, 1.0, 1.0, 1.0), 1, (5, 5), (5, 5))
            .unwrap_err()
            .to_string();
        assert!(e.contains("not positive"), "{e}");
        let e = Da3Camera::from_intrinsics(&k(1.0, 1.0, f32::NAN, 1.0), 1, (5, 5), (5, 5))
            .unwrap_err()
            .to_string();
        assert!(e.contains("principal point"), "{e}");
    }
}
