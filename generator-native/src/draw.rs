//! Small drawing helpers for overlay videos: anti-aliased thick lines, dots and
//! filled boxes on an [`RgbImage`], and the overlays built from them (detected
//! face quads, the reprojected cube's edges, its axes).
//!
//! Coordinates are pixels in the project's convention (pixel centres at
//! integers). Everything is clipped to the image, so any finite input draws
//! without panicking; non-finite points are skipped.

use nalgebra::{Vector2, Vector3};
use proxypose_solver::cube::{Cube, Face};
use proxypose_solver::frame::FaceObservation;
use proxypose_solver::render::visible_faces;
use proxypose_solver::{Intrinsics, Pose, RgbImage};

/// An RGB colour.
pub type Rgb = [u8; 3];

/// Colour of the reprojected cube's edges (magenta: absent from the palette).
pub const CUBE_EDGE: Rgb = [255, 0, 255];
/// Colour of the detected quads' outlines.
pub const DETECTED: Rgb = [255, 255, 255];
/// Colours of the cube's x, y and z axes.
pub const AXES: [Rgb; 3] = [[255, 40, 40], [40, 230, 40], [60, 120, 255]];

/// Blends `color` into pixel `(x, y)` with opacity `alpha` (0..1).
#[inline]
fn blend(img: &mut RgbImage, x: i64, y: i64, color: Rgb, alpha: f64) {
    if x < 0 || y < 0 || x >= i64::from(img.width) || y >= i64::from(img.height) || alpha <= 0.0 {
        return;
    }
    let i = (y as usize * img.width as usize + x as usize) * 3;
    let a = alpha.min(1.0);
    for (d, &c) in img.data[i..i + 3].iter_mut().zip(&color) {
        let v = f64::from(*d);
        *d = (v + (f64::from(c) - v) * a + 0.5) as u8;
    }
}

/// Clips segment `a`–`b` to the rectangle `[lo, hi]` (Liang–Barsky); `None`
/// when nothing is left.
fn clip(
    a: Vector2<f64>,
    b: Vector2<f64>,
    lo: Vector2<f64>,
    hi: Vector2<f64>,
) -> Option<(Vector2<f64>, Vector2<f64>)> {
    let d = b - a;
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-d.x, a.x - lo.x),
        (d.x, hi.x - a.x),
        (-d.y, a.y - lo.y),
        (d.y, hi.y - a.y),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    (t0 <= t1).then(|| (a + d * t0, a + d * t1))
}

/// Draws an anti-aliased line of `width` px from `a` to `b` with round caps.
///
/// Coverage of a pixel is its centre's distance to the segment against the
/// half width, with a one-pixel ramp; only the band around the segment is
/// visited, so a long line costs its length times its width.
pub fn line(img: &mut RgbImage, a: Vector2<f64>, b: Vector2<f64>, width: f64, color: Rgb) {
    let r = 0.5 * width.max(0.5);
    let m = r + 1.0;
    let lo = Vector2::new(-m, -m);
    let hi = Vector2::new(
        f64::from(img.width) - 1.0 + m,
        f64::from(img.height) - 1.0 + m,
    );
    if !(a.iter().chain(b.iter()).all(|v| v.is_finite())) {
        return;
    }
    let Some((a, b)) = clip(a, b, lo, hi) else {
        return;
    };
    let d = b - a;
    let len2 = d.norm_squared();
    let coverage = |p: Vector2<f64>| {
        let t = if len2 > 0.0 {
            ((p - a).dot(&d) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let dist = (p - (a + d * t)).norm();
        (r + 0.5 - dist).clamp(0.0, 1.0)
    };
    // Walk the major axis; across it the band is at most r / cos(angle) + 1 wide.
    let steep = d.y.abs() > d.x.abs();
    let (major, minor) = if steep { (1, 0) } else { (0, 1) };
    let lo_m = (a[major].min(b[major]) - m).floor() as i64;
    let hi_m = (a[major].max(b[major]) + m).ceil() as i64;
    let slope = if d[major] != 0.0 {
        d[minor] / d[major]
    } else {
        0.0
    };
    let half = m * (1.0 + slope * slope).sqrt() + 1.0;
    for i in lo_m..=hi_m {
        let s = (i as f64 - a[major]).clamp(0.0_f64.min(d[major]) - m, 0.0_f64.max(d[major]) + m);
        let c = a[minor] + s * slope;
        for j in (c - half).floor() as i64..=(c + half).ceil() as i64 {
            let (x, y) = if steep { (j, i) } else { (i, j) };
            let cov = coverage(Vector2::new(x as f64, y as f64));
            if cov > 0.0 {
                blend(img, x, y, color, cov);
            }
        }
    }
}

/// Draws a line with a dark halo one pixel wider on each side, so it stays
/// visible over faces of its own colour.
pub fn outlined_line(img: &mut RgbImage, a: Vector2<f64>, b: Vector2<f64>, width: f64, color: Rgb) {
    line(img, a, b, width + 2.0, [0, 0, 0]);
    line(img, a, b, width, color);
}

/// Draws a filled anti-aliased disc of radius `radius` px.
pub fn dot(img: &mut RgbImage, c: Vector2<f64>, radius: f64, color: Rgb) {
    line(img, c, c, 2.0 * radius, color);
}

/// Fills the axis-aligned box `[x0, x0 + w) × [y0, y0 + h)` (clipped).
pub fn fill_rect(img: &mut RgbImage, x0: i64, y0: i64, w: i64, h: i64, color: Rgb) {
    for y in y0.max(0)..(y0 + h).min(i64::from(img.height)) {
        for x in x0.max(0)..(x0 + w).min(i64::from(img.width)) {
            blend(img, x, y, color, 1.0);
        }
    }
}

/// Outlines the observed faces of a frame, with a dot on each corner.
pub fn detected_quads(img: &mut RgbImage, faces: &[FaceObservation]) {
    for f in faces {
        for i in 0..4 {
            line(img, f.corners[i], f.corners[(i + 1) % 4], 1.0, DETECTED);
        }
        for c in &f.corners {
            dot(img, *c, 3.0, [0, 0, 0]);
            dot(img, *c, 2.0, DETECTED);
        }
    }
}

/// Projects a camera-frame point, or `None` at or behind the camera (where a
/// projection means nothing).
fn project(k: &Intrinsics, p: &Vector3<f64>, near: f64) -> Option<Vector2<f64>> {
    (p.z > near).then(|| k.project(p))
}

/// Draws the cube's twelve edges at `pose` under `k`: edges of faces that face
/// the camera thick, the hidden ones thin.
pub fn cube_edges(img: &mut RgbImage, cube: &Cube, pose: &Pose, k: &Intrinsics) {
    let near = 1e-3 * cube.edge;
    let front: Vec<Face> = visible_faces(cube, pose, k)
        .into_iter()
        .map(|(f, _)| f)
        .collect();
    let cam = cube.vertices().map(|v| pose.apply(&v));
    // Vertices i and j share an edge when their indices differ in one bit.
    for i in 0..8usize {
        for bit in [1usize, 2, 4] {
            let j = i | bit;
            if j == i {
                continue;
            }
            let (Some(a), Some(b)) = (project(k, &cam[i], near), project(k, &cam[j], near)) else {
                continue;
            };
            let on_front = front.iter().any(|f| {
                let v = f.vertices();
                v.contains(&i) && v.contains(&j)
            });
            if on_front {
                outlined_line(img, a, b, 1.5, CUBE_EDGE);
            } else {
                line(img, a, b, 1.0, CUBE_EDGE);
            }
        }
    }
}

/// Draws the cube frame's axes (x red, y green, z blue) from the cube centre,
/// each `length` scene units long.
pub fn axes(img: &mut RgbImage, pose: &Pose, k: &Intrinsics, length: f64, width: f64) {
    let near = 1e-3 * length;
    let Some(o) = project(k, &pose.t, near) else {
        return;
    };
    for (axis, color) in AXES.iter().enumerate() {
        let mut e = Vector3::zeros();
        e[axis] = length;
        if let Some(p) = project(k, &pose.apply(&e), near) {
            outlined_line(img, o, p, width, *color);
        }
    }
    dot(img, o, 0.5 * width + 1.0, [255, 255, 255]);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn px(img: &RgbImage, x: usize, y: usize) -> [u8; 3] {
        let i = (y * img.width as usize + x) * 3;
        [img.data[i], img.data[i + 1], img.data[i + 2]]
    }

    #[test]
    fn horizontal_line_covers_its_row_only() {
        let mut img = RgbImage::new(20, 10);
        line(
            &mut img,
            Vector2::new(2.0, 5.0),
            Vector2::new(17.0, 5.0),
            1.0,
            [255, 255, 255],
        );
        assert_eq!(px(&img, 10, 5), [255, 255, 255]);
        assert_eq!(px(&img, 10, 3), [0, 0, 0]);
        assert_eq!(px(&img, 10, 7), [0, 0, 0]);
        assert_eq!(px(&img, 0, 5), [0, 0, 0]);
    }

    #[test]
    fn steep_and_far_away_lines_are_clipped_without_panic() {
        let mut img = RgbImage::new(16, 16);
        line(
            &mut img,
            Vector2::new(-1e9, -3e8),
            Vector2::new(1e9, 4e8),
            3.0,
            [9, 9, 9],
        );
        line(
            &mut img,
            Vector2::new(8.0, -50.0),
            Vector2::new(8.0, 50.0),
            2.0,
            [200, 0, 0],
        );
        assert_eq!(px(&img, 8, 8)[0], 200);
        line(
            &mut img,
            Vector2::new(f64::NAN, 0.0),
            Vector2::new(1.0, 1.0),
            2.0,
            [1, 1, 1],
        );
    }

    #[test]
    fn diagonal_line_is_continuous() {
        let mut img = RgbImage::new(32, 32);
        line(
            &mut img,
            Vector2::new(1.0, 3.0),
            Vector2::new(30.0, 27.0),
            1.0,
            [255, 255, 255],
        );
        for x in 2..30 {
            let lit = (0..32).any(|y| px(&img, x, y)[0] > 100);
            assert!(lit, "column {x} has no line pixel");
        }
    }

    #[test]
    fn cube_overlay_draws_inside_its_projection() {
        let k = Intrinsics::from_fov_deg(128, 128, 45.0).unwrap();
        let cube = Cube::for_image(128, k.fy);
        let pose = proxypose_solver::canonical_pose(&k, Vector2::new(64.0, 64.0));
        let mut img = RgbImage::new(128, 128);
        cube_edges(&mut img, &cube, &pose, &k);
        axes(&mut img, &pose, &k, cube.edge, 2.0);
        let lit = img.data.iter().filter(|&&v| v > 0).count();
        assert!(lit > 100, "{lit}");
        // Far corners stay black: the cube covers the middle of the image.
        assert_eq!(px(&img, 2, 2), [0, 0, 0]);
    }
}
