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

/// The contour points on the image border, as one cyclic run `(first,
/// last)` of indices; `None` when there are none, several runs (the border
/// cuts the face twice) or the whole contour.
fn border_run(contour: &[Vector2<f64>], w: usize, h: usize) -> Option<(usize, usize)> {
    let n = contour.len();
    let on = |i: usize| !inside(&contour[i % n], w, h, 0.5);
    let starts: Vec<usize> = (0..n).filter(|&i| on(i) && !on(i + n - 1)).collect();
    let [a] = starts[..] else { return None };
    let len = (0..n).take_while(|k| on(a + k)).count();
    Some((a, (a + len - 1) % n))
}

/// The quad of a border-cut outline and which of its corners the border
/// made. `v` are the outline's vertices from the end of the border run,
/// along the face's edges, to its start: with four edges the corner beyond
/// the border is where the two edges next to the run meet; with three, the
/// run's ends stand in for the two corners the border hides.
fn outline_quad(v: &[Vector2<f64>]) -> Option<([Vector2<f64>; 4], [bool; 4])> {
    match v.len() - 1 {
        4 => {
            let x = meet(&v[3], &v[4], &v[0], &v[1])?;
            // Edges that nearly agree in direction would put it far away.
            if (x - v[0]).norm() > perimeter(v) {
                return None;
            }
            Some(([x, v[1], v[2], v[3]], [true, false, false, false]))
        }
        3 => Some(([v[0], v[1], v[2], v[3]], [true, false, false, true])),
        _ => None,
    }
}

/// The outline's vertices for [`outline_quad`]: the polygon vertices `idx`
/// (contour order) off the border run `(a, b)` and away from its ends,
/// between the run's ends `b` and `a`. The run is always an edge of its own: a polygon tolerance that
/// hid it inside an edge would bend the edges next to it.
fn outline_vertices(
    contour: &[Vector2<f64>],
    idx: &[usize],
    (a, b): (usize, usize),
) -> Vec<Vector2<f64>> {
    let n = contour.len();
    let run = (b + n - a) % n;
    let from_b = |i: usize| (i + n - b) % n;
    // A vertex next to a run end is where the same edge meets the border.
    let near_end = |i: usize| {
        [a, b]
            .iter()
            .any(|&e| (contour[i] - contour[e]).norm() < BORDER_CORNER_MARGIN_PX)
    };
    let mut off: Vec<usize> = idx
        .iter()
        .copied()
        .filter(|&i| (i + n - a) % n > run && !near_end(i))
        .collect();
    off.sort_by_key(|&i| from_b(i));
    std::iter::once(b)
        .chain(off)
        .chain((a != b).then_some(a))
        .map(|i| contour[i])
        .collect()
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
    let run = border_run(contour, w, h)?;
    let (coarse, mut clipped) = [1.0, 1.5, 2.0].iter().find_map(|scale| {
        let idx = approx_closed(contour, o.approx_epsilon * scale * per);
        let v = outline_vertices(contour, &idx, run);
        if v.len() == 4 && run.0 == run.1 {
            // The border touches one corner: the outline is the whole quad,
            // and that corner goes by its margin after refinement.
            let q = [v[0], v[1], v[2], v[3]];
            return is_convex_quad(&q).then_some((q, [false; 4]));
        }
        outline_quad(&v).filter(|(q, _)| is_convex_quad(q))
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
        // A diamond whose left corner (-10, 50) the side x = 0 cuts off,
        // from the run's end (0, 40) round to its start (0, 60).
        let v5 = [
            v(0.0, 40.0),
            v(20.0, 20.0),
            v(50.0, 40.0),
            v(20.0, 80.0),
            v(0.0, 60.0),
        ];
        let (q, cut) = outline_quad(&v5).unwrap();
        assert_eq!(cut, [true, false, false, false]);
        assert!((q[0] - v(-10.0, 50.0)).norm() < 1e-9, "{:?}", q[0]);
        assert_eq!(&q[1..], &v5[1..4]);
    }

    #[test]
    fn three_real_edges_leave_two_face_corners() {
        let v4 = [v(0.0, 10.0), v(40.0, 12.0), v(45.0, 70.0), v(0.0, 75.0)];
        let (q, cut) = outline_quad(&v4).unwrap();
        assert_eq!(cut, [true, false, false, true]);
        assert_eq!(q, v4);
        // Two real edges or five are not a face's outline.
        assert!(outline_quad(&v4[..3]).is_none());
    }

    #[test]
    fn the_border_run_is_an_edge_of_its_own() {
        // A contour along x = 0 from index 8 to 11, then back round: the
        // polygon vertex 10 inside the run goes, the run's ends come in.
        let mut c: Vec<Vector2<f64>> = (0..8).map(|i| v(10.0 + i as f64, 5.0 + i as f64)).collect();
        c.extend((0..4).map(|i| v(0.0, 20.0 - i as f64)));
        assert_eq!(border_run(&c, 100, 100), Some((8, 11)));
        let out = outline_vertices(&c, &[2, 5, 10], (8, 11));
        assert_eq!(out, vec![c[11], c[2], c[5], c[8]]);
        // Two runs: the border cuts the face twice.
        c[3] = v(99.0, 3.0);
        assert!(border_run(&c, 100, 100).is_none());
    }

    /// A green face (two of its corners off the image's left side) next to a
    /// whole red one, blurred as a video is: the green quad keeps its two
    /// visible corners, to a fraction of a pixel, and flags the other two.
    #[test]
    fn a_face_cut_by_the_border_gives_its_visible_corners() {
        use crate::detect::{DetectOptions, Detector};
        use crate::synth::{gaussian_blur, paint_polygons};
        let (w, h) = (160u32, 128u32);
        let green = [
            v(-20.3, 20.2),
            v(60.7, 25.4),
            v(64.1, 98.3),
            v(-15.6, 104.9),
        ];
        let right = [v(60.7, 25.4), v(130.2, 30.1), v(128.5, 96.2), v(64.1, 98.3)];
        let img = paint_polygons(
            w,
            h,
            &[(&green, Face::PosX.color()), (&right, Face::PosY.color())],
        );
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
