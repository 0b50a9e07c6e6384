//! Faces cut by the image border: the face's own corners of a colour
//! component that touches the border.
//!
//! The visible part of a face that the border cuts is the convex quad
//! clipped by the image rectangle. Its outline is the face's edges (the
//! *real* edges) joined by one run along the border. Where two real edges
//! meet is a corner of the face; where a real edge meets the border is not.
//! The outline is turned into a quad whose corners are flagged by which they
//! are, refined like any quad, and only its real corners are used.

use nalgebra::Vector2;

use super::polygon::{approx_closed, is_convex_quad, perimeter, signed_area};
use super::refine::{refine_quad, Labels, RefineScratch, SilhouetteShift};
use super::{DetectOptions, Quad};
use crate::cube::Face;
use crate::image::FrameRef;

/// A face corner closer than this (px) to the image border is not used: its
/// edges' scanline windows run off the image, so it is measured no better
/// than the border cut itself.
pub const BORDER_CORNER_MARGIN_PX: f64 = 4.0;

/// The most contour points on the image border that a four-vertex outline
/// with no edge along the border may have (see [`outline_quad`]): a longer
/// cut hidden inside a polygon edge bends the edges next to it.
const MAX_UNCUT_BORDER_PX: usize = 12;

/// A polygon vertex within this (px) of an image side lies on it (the
/// contour runs through the centres of the outermost pixels).
const ON_SIDE_PX: f64 = 1.5;

/// The image sides (bits: left, top, right, bottom) that `p` lies on.
fn sides(p: &Vector2<f64>, w: usize, h: usize) -> u8 {
    let (w, h) = (w as f64, h as f64);
    u8::from(p.x <= ON_SIDE_PX)
        | u8::from(p.y <= ON_SIDE_PX) << 1
        | u8::from(p.x >= w - 1.0 - ON_SIDE_PX) << 2
        | u8::from(p.y >= h - 1.0 - ON_SIDE_PX) << 3
}

/// Whether `p` is at least `margin` px inside the image.
fn inside(p: &Vector2<f64>, w: usize, h: usize, margin: f64) -> bool {
    let (w, h) = (w as f64 - 1.0, h as f64 - 1.0);
    p.x >= margin && p.y >= margin && p.x <= w - margin && p.y <= h - margin
}

/// Where the lines through `a0, a1` and `b0, b1` meet (`None` when nearly
/// parallel).
fn meet(
    a0: &Vector2<f64>,
    a1: &Vector2<f64>,
    b0: &Vector2<f64>,
    b1: &Vector2<f64>,
) -> Option<Vector2<f64>> {
    let (da, db) = (a1 - a0, b1 - b0);
    let det = da.x * db.y - da.y * db.x;
    if det.abs() < 0.05 * da.norm() * db.norm() {
        return None;
    }
    let s = ((b0 - a0).x * db.y - (b0 - a0).y * db.x) / det;
    Some(a0 + da * s)
}

/// The quad of a border-cut outline `v` (a convex polygon in contour order)
/// and which of its corners the border made: the polygon's edges along the
/// border must form one run (or none, for four vertices), and three or four
/// real edges the rest. With four, the corner beyond the border is where
/// the two edges next to the run meet; with three, the run's ends stand in
/// for the two corners. `on_border` counts the contour's points on the
/// border.
fn outline_quad(
    v: &[Vector2<f64>],
    on_border: usize,
    w: usize,
    h: usize,
) -> Option<([Vector2<f64>; 4], [bool; 4])> {
    let n = v.len();
    let border: Vec<bool> = (0..n)
        .map(|i| sides(&v[i], w, h) & sides(&v[(i + 1) % n], w, h) != 0)
        .collect();
    // The first real edge after the border run.
    let starts: Vec<usize> = (0..n)
        .filter(|&i| border[(i + n - 1) % n] && !border[i])
        .collect();
    if starts.is_empty() && n == 4 && !border.iter().any(|&b| b) {
        // The border clips a corner by less than the polygon tolerance: with
        // a cut of a few pixels the outline is the whole quad, and the corner
        // at the border is dropped by its margin after refinement; a longer
        // cut would bend the edges next to it.
        return (on_border <= MAX_UNCUT_BORDER_PX).then(|| ([v[0], v[1], v[2], v[3]], [false; 4]));
    }
    let [s] = starts[..] else { return None };
    let real = (0..n).take_while(|k| !border[(s + k) % n]).count();
    let at = |k: usize| v[(s + k) % n];
    match real {
        4 => {
            let x = meet(&at(3), &at(4), &at(0), &at(1))?;
            // Edges that nearly agree in direction would put it far away.
            if (x - at(0)).norm() > perimeter(v) {
                return None;
            }
            Some(([x, at(1), at(2), at(3)], [true, false, false, false]))
        }
        3 => Some(([at(0), at(1), at(2), at(3)], [true, false, false, true])),
        _ => None,
    }
}

/// The quad of a colour component that touches the image border, with its
/// border-made corners flagged in [`Quad::clipped`]: `None` unless at least
/// two of the face's own corners lie [`BORDER_CORNER_MARGIN_PX`] inside the
/// image with both of their edges measured. `contour` is the component's
/// outer boundary, `labels` the segmentation with its label; the visible
/// area must reach `min_area`.
#[allow(clippy::too_many_arguments)]
pub(super) fn clipped_quad(
    frame: &FrameRef<'_>,
    labels: &Labels<'_>,
    contour: &[Vector2<f64>],
    color: Face,
    pixels: usize,
    o: &DetectOptions,
    min_area: f64,
    scratch: &mut RefineScratch,
) -> Option<Quad> {
    let (w, h) = (frame.width as usize, frame.height as usize);
    if contour.len() < 8 {
        return None;
    }
    // The visible area (of the face's pixels, not of the extended quad).
    let area = signed_area(contour).abs();
    if area < min_area {
        return None;
    }
    let per = perimeter(contour);
    let on_border = contour.iter().filter(|p| !inside(p, w, h, 0.5)).count();
    // From a finer tolerance than a whole face's: a short border run must
    // stay an edge of its own.
    let (coarse, mut clipped) = [0.5, 1.0, 1.5, 2.0].iter().find_map(|scale| {
        let idx = approx_closed(contour, o.approx_epsilon * scale * per);
        if !(4..=7).contains(&idx.len()) {
            return None;
        }
        let v: Vec<_> = idx.iter().map(|&i| contour[i]).collect();
        outline_quad(&v, on_border, w, h).filter(|(q, _)| is_convex_quad(q))
    })?;
    let (corners, lines) = refine_quad(
        frame,
        labels,
        &coarse,
        o.edge_window,
        SilhouetteShift {
            px: o.silhouette_shift_px * super::silhouette_scale(area, o.silhouette_ref_area),
            background_luma: o.silhouette_background_luma,
        },
        scratch,
    )?;
    let corners = if is_convex_quad(&corners) {
        corners
    } else {
        return None;
    };
    for (i, c) in clipped.iter_mut().enumerate() {
        let measured = lines[i].samples > 0 && lines[(i + 3) % 4].samples > 0;
        *c |= !measured || !inside(&corners[i], w, h, BORDER_CORNER_MARGIN_PX);
    }
    if clipped.iter().filter(|c| !**c).count() < 2 {
        return None;
    }
    let edge_rms = (0..4)
        .filter(|&i| !clipped[i] || !clipped[(i + 1) % 4])
        .map(|i| lines[i].rms)
        .fold(0.0, f64::max);
    Some(Quad {
        color,
        corners,
        area,
        pixels,
        refined: true,
        edge_rms,
        lines: Some(lines),
        clipped,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64) -> Vector2<f64> {
        Vector2::new(x, y)
    }

    #[test]
    fn a_cut_corner_is_where_the_edges_next_to_the_border_meet() {
        // A diamond whose left corner (-10, 50) the side x = 0 cuts off.
        let poly = [
            v(0.0, 40.0),
            v(20.0, 20.0),
            v(50.0, 40.0),
            v(20.0, 80.0),
            v(0.0, 60.0),
        ];
        let (q, cut) = outline_quad(&poly, 20, 100, 100).unwrap();
        assert_eq!(cut, [true, false, false, false]);
        assert!((q[0] - v(-10.0, 50.0)).norm() < 1e-9, "{:?}", q[0]);
        // The hidden corner lies on the lines of the two edges by the border.
        let on = |p: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>| {
            let d = b - a;
            ((p - a).x * d.y - (p - a).y * d.x).abs() / d.norm() < 1e-9
        };
        assert!(on(q[0], poly[0], poly[1]) && on(q[0], poly[4], poly[3]));
    }

    #[test]
    fn three_real_edges_leave_two_face_corners() {
        let poly = [v(0.0, 10.0), v(40.0, 12.0), v(45.0, 70.0), v(0.0, 75.0)];
        let (q, cut) = outline_quad(&poly, 20, 100, 100).unwrap();
        assert_eq!(cut, [true, false, false, true]);
        assert_eq!(q, [poly[0], poly[1], poly[2], poly[3]]);
        // Two separate border runs (a face across the whole image) give none.
        let across = [v(0.0, 10.0), v(99.0, 12.0), v(99.0, 60.0), v(0.0, 70.0)];
        assert!(outline_quad(&across, 40, 100, 100).is_none());
    }

    /// A green face (two of its corners off the image's left side) next to a
    /// whole red one, blurred as a video is: the green quad keeps its two
    /// visible corners, to a fraction of a pixel, and flags the other two.
    #[test]
    fn a_face_cut_by_the_border_gives_its_visible_corners() {
        use crate::detect::{DetectOptions, Detector};
        use crate::render::{polygon_coverage, AntiAlias};
        use crate::synth::gaussian_blur;
        use crate::RgbImage;
        let (w, h) = (160u32, 128u32);
        let mut acc = vec![0.0f64; (w * h * 3) as usize];
        let mut paint = |poly: &[Vector2<f64>], c: [u8; 3]| {
            polygon_coverage(poly, w, h, AntiAlias::Supersample(4), |x, y, cov| {
                let i = ((y * w + x) * 3) as usize;
                for ch in 0..3 {
                    acc[i + ch] += cov * f64::from(c[ch]);
                }
            })
            .unwrap();
        };
        let green = [
            v(-20.3, 20.2),
            v(60.7, 25.4),
            v(64.1, 98.3),
            v(-15.6, 104.9),
        ];
        paint(&green, Face::PosX.color());
        paint(
            &[v(60.7, 25.4), v(130.2, 30.1), v(128.5, 96.2), v(64.1, 98.3)],
            Face::PosY.color(),
        );
        let img = RgbImage {
            width: w,
            height: h,
            data: acc
                .iter()
                .map(|v| v.round().clamp(0.0, 255.0) as u8)
                .collect(),
        };
        let img = gaussian_blur(&img, 1.0);
        let quads = Detector::new(DetectOptions::default())
            .unwrap()
            .detect(&img.as_frame());
        let q = quads
            .iter()
            .find(|q| q.color == Face::PosX)
            .expect("the cut face");
        assert_eq!(q.clipped.iter().filter(|c| **c).count(), 2, "{q:?}");
        for (c, _) in q.corners.iter().zip(&q.clipped).filter(|(_, k)| !**k) {
            let d = [green[1], green[2]]
                .iter()
                .map(|g| (g - c).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(d < 0.3, "corner {c:?} is {d} px off");
        }
        let red = quads
            .iter()
            .find(|q| q.color == Face::PosY)
            .expect("the whole face");
        assert!(!red.is_clipped());
        // Without border corners the cut face is dropped, as before.
        let quads = Detector::new(DetectOptions {
            border_corners: false,
            ..DetectOptions::default()
        })
        .unwrap()
        .detect(&img.as_frame());
        assert!(quads.iter().all(|q| q.color != Face::PosX));
    }
}
