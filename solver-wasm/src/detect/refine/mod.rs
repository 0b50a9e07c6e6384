//! Sub-pixel refinement of a quadrilateral's corners from its four edges.
//!
//! The paper refines corners with cornerSubPix on a grey image, which is a poor
//! fit for corners between coloured faces (the grey levels of two faces can be
//! nearly equal, and the corner structure is a T or Y junction, not an isolated
//! corner). Instead each edge is located to sub-pixel accuracy along many
//! scanlines and fitted with a robust line; corners are intersections of
//! adjacent lines.
//!
//! Per scanline the edge position is the *area sum* of the normalised
//! inside-membership `α` across a window: for an area-anti-aliased or
//! symmetrically blurred straight edge, `Σα` over a column of pixels equals the
//! inside length exactly, so the estimate is unbiased for both renders and
//! blurred video. `α` comes from luma by default: in yuv420p video luma keeps
//! full resolution while chroma is subsampled and smeared, and every pair of
//! adjacent face colours differs in luma by at least 60 levels.

mod edge;
mod line;
mod model;
mod scanline;
mod sliver;

use nalgebra::Vector2;

use crate::image::FrameRef;
use crate::math::{max, min};

use edge::fit_edge;
use scanline::Sample;

/// A fitted edge line `{ p : normal · p = offset }` and its quality.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeLine {
    /// Unit normal, pointing out of the face.
    pub normal: Vector2<f64>,
    /// `normal · p` for points on the line, px.
    pub offset: f64,
    /// Number of scanline samples used (0: fallback line through the coarse corners).
    pub samples: usize,
    /// Robust RMS of the samples about the line, px.
    pub rms: f64,
    /// Whether the region beyond the edge is background (a silhouette edge)
    /// rather than another face.
    pub silhouette: bool,
    /// Luma (0–255) of the background just beyond a silhouette edge, the
    /// median over its scanlines; NaN for other edges.
    pub background_luma: f64,
}

/// The silhouette correction of [`refine_quad`]: the outline dilation `px`
/// measured against a background of luma `background_luma`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SilhouetteShift {
    /// Inward shift, px, of a silhouette edge against the measured background.
    pub px: f64,
    /// Luma (0–255) of the background it was measured against.
    pub background_luma: f64,
}

impl SilhouetteShift {
    /// No correction.
    pub const NONE: SilhouetteShift = SilhouetteShift {
        px: 0.0,
        background_luma: 0.0,
    };

    /// The shift of a silhouette edge against a background of luma `luma`:
    /// all of it within 3 levels of the measured background, none beyond 6
    /// levels, linear between.
    ///
    /// The dilation is how the renderer's outline meets the background it was
    /// measured on (frame 1's black); against another background the outline
    /// is not dilated alike (docs/measurements.md, Harder damage).
    pub fn against(&self, luma: f64) -> f64 {
        if !luma.is_finite() {
            return self.px;
        }
        let d = (luma - self.background_luma).abs();
        self.px * (1.0 - (d - 3.0) / 3.0).clamp(0.0, 1.0)
    }
}

/// The segmentation of the frame and the label of the face being refined.
#[derive(Debug, Clone, Copy)]
pub struct Labels<'a> {
    /// One label per pixel, row-major (see [`super::segment`]).
    pub map: &'a [u8],
    /// Label of the face whose quad is refined.
    pub face: u8,
    /// Expected colour of each face, by label − 1 (RGB, as
    /// [`super::DetectOptions::colors`]): tells a sliver's share of this
    /// face's colour from its own.
    pub colors: &'a [[u8; 3]; 6],
}

/// Reusable buffers.
#[derive(Debug, Default, Clone)]
pub struct RefineScratch {
    samples: Vec<Sample>,
    work: Vec<f64>,
    /// Levels as integers, for [`median_level`].
    levels: Vec<u16>,
    line: line::LineWork,
    /// An edge's points and membership spreads, and those of the sliver
    /// model's refit.
    pts: Vec<(f64, f64)>,
    spread: Vec<f64>,
    alt_pts: Vec<(f64, f64)>,
    alt_spread: Vec<f64>,
    /// The sliver colours picked along an edge.
    picks: Vec<[f64; 3]>,
    /// Where refinement read since [`take_reads`](Self::take_reads) last
    /// emptied this.
    reads: Vec<ReadStrip>,
}

/// Pixels within `reach` px (along either axis) of the segment `a`–`b`:
/// what the scanlines across one edge may read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReadStrip {
    /// The edge's end points, px.
    pub a: Vector2<f64>,
    pub b: Vector2<f64>,
    /// How far the reads reach from the edge, px.
    pub reach: f64,
}

impl RefineScratch {
    /// Where refinement read pixels since the last call (strips around the
    /// edges it fitted), emptying the record: a caller that gave
    /// refinement a partly converted frame checks that it read only
    /// converted pixels.
    pub fn take_reads(&mut self) -> std::vec::Drain<'_, ReadStrip> {
        self.reads.drain(..)
    }

    /// Notes the pixels the scanlines across the edge `a`–`b` may read with
    /// windows up to `window`: the window, the two level pixels beyond it
    /// and the rounding of the edge point (see [`scanline::sample_scanlines`]).
    fn note_reads(&mut self, a: Vector2<f64>, b: Vector2<f64>, window: usize) {
        self.reads.push(ReadStrip {
            a,
            b,
            reach: window as f64 + 4.0,
        });
    }
}

const LUMA: [f64; 3] = [0.299, 0.587, 0.114];

fn dot3(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn median(v: &mut [f64]) -> f64 {
    let n = v.len();
    let mid = n / 2;
    v.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    v[mid]
}

/// The median (as [`median`]) of `values` that are whole or half levels
/// (0–255 in steps of 0.5: pixel values and means of two pixels), selected
/// as integers: the same value, several times faster than comparing floats,
/// and these medians run several times on every edge.
fn median_level(values: impl Iterator<Item = f64>, work: &mut Vec<u16>) -> f64 {
    work.clear();
    work.extend(values.map(|v| {
        let k = (v * 2.0) as u16;
        debug_assert_eq!(f64::from(k) * 0.5, v, "not a half level");
        k
    }));
    let mid = work.len() / 2;
    let (_, m, _) = work.select_nth_unstable(mid);
    f64::from(*m) * 0.5
}

fn sub3(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Refines the corners of a convex quad. `coarse` are corner estimates good to
/// about a pixel, in contour order; `window` is the half-width (px) of the
/// scanline window across each edge (larger tolerates more blur). Returns the
/// refined corners and the four edge lines (edge `i` runs from corner `i` to
/// corner `i + 1`), or `None` when the quad is too small to refine.
/// `silhouette_shift` moves silhouette edges inwards before the corners are
/// intersected ([`SilhouetteShift::against`] their background): a renderer
/// that dilates the cube's outline (the tracker measures this on the known
/// first frame) is corrected here.
pub fn refine_quad(
    frame: &FrameRef<'_>,
    labels: &Labels<'_>,
    coarse: &[Vector2<f64>; 4],
    window: usize,
    silhouette_shift: SilhouetteShift,
    scratch: &mut RefineScratch,
) -> Option<([Vector2<f64>; 4], [EdgeLine; 4])> {
    // The coarse corners come from a thresholded mask, which blur shrinks by a
    // pixel or two; windows centred there would clip the outer tail of the edge
    // profile. A second pass centres them on the first pass's lines.
    let (first, _, blur) = refine_pass(frame, labels, coarse, Pass::First, window, scratch);
    let pass = Pass::Recentred {
        guide: &first,
        clearance: recentred_clearance(blur),
        silhouette_shift,
    };
    let (corners, lines, _) = refine_pass(frame, labels, coarse, pass, window, scratch);
    Some((corners, lines))
}

/// Clearance (px) between a scanline window and the other edges of the face
/// while the edge blur is unknown: the reach of a Gaussian blur of σ ≈ 1 px.
const FIRST_PASS_CLEARANCE: f64 = 3.0;

/// A face all of whose coarse edges are shorter than this (px) is small: the
/// margins at both ends of an edge (wider still across a slanted one) leave
/// it a few scanlines or none, and the coarse polygon's line that a failed
/// edge falls back to lies inside the face by the blur's erosion, so a far
/// cube's lone small face reads too far away (docs/measurements.md, Harder
/// damage).
const SMALL_FACE_EDGE_PX: f64 = 32.0;

/// The margin (px) with which a small face's failed edges are retried, in
/// both passes: within a blurred neighbouring edge's reach, whose bias on the
/// end scanlines is smaller than the fallback line's.
const SMALL_FACE_MARGIN: f64 = 1.0;

/// The clearance of the second pass, given the first pass's edge blur (σ, px).
/// Windows must keep clear of the other edges by the blur's reach, and no
/// more: on sharp renders a fixed wide clearance leaves a small face's edges
/// only a few scanlines near their middles, whose line is then extrapolated
/// to the corners.
fn recentred_clearance(blur: Option<f64>) -> f64 {
    blur.map_or(FIRST_PASS_CLEARANCE, |s| {
        min(0.5 + 2.5 * s, FIRST_PASS_CLEARANCE)
    })
}

/// One of the two passes of [`refine_quad`].
#[derive(Clone, Copy)]
enum Pass<'g> {
    /// Windows placed by the coarse corners, with the clearance for an
    /// unknown blur and no silhouette correction.
    First,
    /// Windows placed by the first pass's corners `guide`.
    Recentred {
        guide: &'g [Vector2<f64>; 4],
        clearance: f64,
        silhouette_shift: SilhouetteShift,
    },
}

/// One pass: the four edge lines (windows placed by the pass's guide), the
/// corners they intersect at, and the face's edge blur (σ, px; `None` when no
/// edge measured one, and from the second pass, which does not measure it).
fn refine_pass(
    frame: &FrameRef<'_>,
    labels: &Labels<'_>,
    coarse: &[Vector2<f64>; 4],
    pass: Pass<'_>,
    window: usize,
    scratch: &mut RefineScratch,
) -> ([Vector2<f64>; 4], [EdgeLine; 4], Option<f64>) {
    let (lines, blur) = edge_lines(frame, labels, coarse, pass, window, scratch);
    (intersect_corners(&lines, coarse), lines, blur)
}

/// The four edge lines of a pass (silhouette edges moved inwards by the
/// pass's shift) and the face's edge blur.
fn edge_lines(
    frame: &FrameRef<'_>,
    labels: &Labels<'_>,
    coarse: &[Vector2<f64>; 4],
    pass: Pass<'_>,
    window: usize,
    scratch: &mut RefineScratch,
) -> ([EdgeLine; 4], Option<f64>) {
    // The contour polygon's corners are about a pixel off; the first pass's
    // lines are far closer.
    let (guide, margin, silhouette_shift) = match pass {
        Pass::First => (coarse, FIRST_PASS_CLEARANCE + 1.0, SilhouetteShift::NONE),
        Pass::Recentred {
            guide,
            clearance,
            silhouette_shift,
        } => (guide, clearance + 0.25, silhouette_shift),
    };
    // Only the first pass's blur is used (it sets the second pass's
    // clearance), and measuring it costs a division per window pixel.
    let measure_blur = matches!(pass, Pass::First);
    let g = (guide[0] + guide[1] + guide[2] + guide[3]) / 4.0;
    let mut lines = [EdgeLine {
        normal: Vector2::zeros(),
        offset: 0.0,
        samples: 0,
        rms: 0.0,
        silhouette: false,
        background_luma: f64::NAN,
    }; 4];
    let mut blurs = [f64::NAN; 4];
    // A small face's edges lose most of their scanlines to the margin at
    // both corners: after the face's margin, they are retried closer to the
    // corners rather than fall back to the coarse polygon's line.
    let small = (0..4)
        .map(|j| (coarse[(j + 1) % 4] - coarse[j]).norm())
        .all(|l| l < SMALL_FACE_EDGE_PX);
    let margins: &[f64] = if small && SMALL_FACE_MARGIN < margin {
        &[margin, SMALL_FACE_MARGIN]
    } else {
        &[margin]
    };
    for (i, line) in lines.iter_mut().enumerate() {
        scratch.note_reads(guide[i], guide[(i + 1) % 4], window.max(2));
        // Short edges of small or foreshortened faces cannot hold the full
        // window clear of their corners: retry with narrower ones.
        *line = margins
            .iter()
            .find_map(|&m| {
                (2..=window.max(2)).rev().find_map(|w| {
                    fit_edge(frame, labels, guide, i, &g, w, m, measure_blur, scratch)
                })
            })
            .map(|(l, b)| {
                blurs[i] = b;
                l
            })
            .unwrap_or_else(|| match pass {
                Pass::First => fallback_line(coarse, i, &g, 0.5),
                // The guide holds the first pass's lines, far better than the
                // contour polygon.
                Pass::Recentred { .. } => fallback_line(guide, i, &g, 0.0),
            });
        if line.silhouette {
            line.offset -= silhouette_shift.against(line.background_luma);
        }
    }
    // The edge blur of the face: the largest of its edges' (one soft edge
    // must not see its neighbour's profile).
    let blur = blurs.iter().copied().filter(|b| b.is_finite()).reduce(max);
    (lines, blur)
}

/// The corners where adjacent edge lines meet; a coarse corner is kept where
/// its lines are nearly parallel or meet implausibly far from it.
fn intersect_corners(lines: &[EdgeLine; 4], coarse: &[Vector2<f64>; 4]) -> [Vector2<f64>; 4] {
    let mut out = *coarse;
    for i in 0..4 {
        let (l0, l1) = (&lines[(i + 3) % 4], &lines[i]);
        let det = l0.normal.x * l1.normal.y - l0.normal.y * l1.normal.x;
        if det.abs() < 0.05 {
            continue; // nearly parallel: keep the coarse corner
        }
        let p = Vector2::new(
            (l0.offset * l1.normal.y - l1.offset * l0.normal.y) / det,
            (l0.normal.x * l1.offset - l1.normal.x * l0.offset) / det,
        );
        // Blur and thresholding cut off the acute tips of foreshortened faces,
        // so a corner may move far along its longer edge; a wild intersection
        // (nearly parallel lines, a failed fit) moves farther still.
        let edge = max(
            (coarse[(i + 1) % 4] - coarse[i]).norm(),
            (coarse[(i + 3) % 4] - coarse[i]).norm(),
        );
        if p.iter().all(|v| v.is_finite()) && (p - coarse[i]).norm() < max(3.0, 0.35 * edge) {
            out[i] = p;
        }
    }
    out
}

fn outward_normal(a: &Vector2<f64>, b: &Vector2<f64>, g: &Vector2<f64>) -> Option<Vector2<f64>> {
    let d = b - a;
    let len = d.norm();
    if len < 1e-9 {
        return None;
    }
    let mut n = Vector2::new(d.y, -d.x) / len;
    if n.dot(&(a - g)) < 0.0 {
        n = -n;
    }
    Some(n)
}

/// The line through corners `i` and `i + 1`, moved `outset` px outwards
/// (contour points are centres of the outermost face pixels, about half a
/// pixel inside the true edge).
fn fallback_line(q: &[Vector2<f64>; 4], i: usize, g: &Vector2<f64>, outset: f64) -> EdgeLine {
    let (a, b) = (q[i], q[(i + 1) % 4]);
    let n = outward_normal(&a, &b, g).unwrap_or(Vector2::x());
    EdgeLine {
        normal: n,
        offset: n.dot(&a) + outset,
        samples: 0,
        rms: f64::NAN,
        silhouette: false,
        background_luma: f64::NAN,
    }
}

#[cfg(test)]
mod tests {
    use crate::detect::{DetectOptions, Detector};
    use crate::synth::paint_polygons;
    use crate::synth::{chroma_420_round_trip, gaussian_blur};
    use crate::{Face, RgbImage};
    use nalgebra::Vector2;

    /// A red face with its top edge on y = 40, and beyond it, when `sliver`
    /// is given, a yellow wedge from 0 to `sliver` px wide: blurred and
    /// through the 4:2:0 chroma round trip, as a face whose neighbour is seen
    /// edge-on in a video.
    fn face_with_sliver(sliver: Option<f64>) -> RgbImage {
        let (w, h) = (128u32, 128u32);
        let v = |x: f64, y: f64| Vector2::new(x, y);
        let face = [v(30.3, 40.0), v(95.6, 40.0), v(92.1, 100.4), v(33.2, 97.7)];
        let wedge = sliver.map(|s| [v(30.3, 40.0), v(95.6, 40.0 - s), v(95.6, 40.0)]);
        let mut polygons: Vec<(&[Vector2<f64>], [u8; 3])> = vec![(&face, Face::PosY.color())];
        if let Some(wedge) = &wedge {
            polygons.push((wedge, Face::PosZ.color()));
        }
        let img = paint_polygons(w, h, &polygons);
        chroma_420_round_trip(&gaussian_blur(&img, 1.0))
    }

    /// The corners and edge lines of the quad of `face`'s colour that the
    /// default detector refines in `img`.
    fn detected(img: &RgbImage, face: Face) -> ([Vector2<f64>; 4], [super::EdgeLine; 4]) {
        let mut d = Detector::new(DetectOptions::default()).unwrap();
        let quads = d.detect(&img.as_frame());
        let q = quads
            .iter()
            .find(|q| q.color == face)
            .unwrap_or_else(|| panic!("no {} quad", face.label()));
        (q.corners, q.lines.expect("refined"))
    }

    /// The red face's top edge line: its outward offset from y = 40 at both
    /// ends (px) and whether it was taken for a silhouette.
    fn top_edge(img: &RgbImage) -> ([f64; 2], bool) {
        let (_, lines) = detected(img, Face::PosY);
        let l = lines
            .iter()
            .find(|l| l.normal.y < -0.9)
            .expect("an edge facing up");
        // Points on y = 40 at the ends: how far the line lies beyond them.
        let out = [30.3, 95.6].map(|x| l.offset - l.normal.dot(&Vector2::new(x, 40.0)));
        (out, l.silhouette)
    }

    /// A lone face of 15 and 17 px edges, turned 40° and blurred, as a far
    /// cube's face in a 256-pixel video: its edges keep fitted lines and its
    /// corners their place. With the margins of larger faces three of its
    /// edges fell back to the coarse polygon and a corner was 1.45 px off.
    #[test]
    fn a_small_face_keeps_its_edges() {
        let v = |x: f64, y: f64| Vector2::new(x, y);
        let (s, c) = crate::math::sin_cos(40f64.to_radians());
        let centre = v(120.3, 110.7);
        let truth = [v(-7.5, -8.5), v(7.5, -8.5), v(7.5, 8.5), v(-7.5, 8.5)]
            .map(|p| centre + Vector2::new(c * p.x - s * p.y, s * p.x + c * p.y));
        let img = paint_polygons(256, 256, &[(&truth, Face::NegY.color())]);
        let (corners, lines) = detected(&gaussian_blur(&img, 0.8), Face::NegY);
        let err = corners
            .iter()
            .map(|p| {
                truth
                    .iter()
                    .map(|t| (p - t).norm())
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(0.0, f64::max);
        let samples = lines.map(|l| l.samples);
        eprintln!("samples {samples:?}, worst corner {err:.3} px");
        assert!(samples.iter().all(|&n| n >= 3), "{samples:?}");
        assert!(err < 0.3, "{err}");
    }

    #[test]
    fn silhouette_shift_holds_only_against_the_measured_background() {
        let s = super::SilhouetteShift {
            px: 0.2,
            background_luma: 1.0,
        };
        assert_eq!(s.against(1.0), 0.2);
        assert_eq!(s.against(4.0), 0.2);
        assert!((s.against(5.5) - 0.1).abs() < 1e-12);
        assert_eq!(s.against(7.0), 0.0);
        assert_eq!(s.against(40.0), 0.0);
        // An edge whose background was not measured keeps the shift.
        assert_eq!(s.against(f64::NAN), 0.2);
    }

    #[test]
    fn unlabelled_sliver_does_not_push_the_edge_out() {
        let (plain, sil) = top_edge(&face_with_sliver(None));
        assert!(sil && plain.iter().all(|e| e.abs() < 0.3), "{plain:?}");
        // Too thin for the colour threshold along most of the edge: luma
        // counts it as red, 2.8 times over, and put the edge 3.9 px out at
        // the wide end of the 1.5 px wedge. The sliver's measured colour is
        // a blurred, chroma-averaged one: most, not all, of that goes.
        for width in [1.5, 2.5, 4.0] {
            let (e, sil) = top_edge(&face_with_sliver(Some(width)));
            eprintln!("sliver {width} px: edge offsets {e:?}, silhouette {sil}");
            assert!(!sil, "{width}: {e:?}");
            assert!(e.iter().all(|e| e.abs() < 1.2), "{width}: {e:?}");
        }
    }
}
