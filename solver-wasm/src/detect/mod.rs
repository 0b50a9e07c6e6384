//! Per-frame detection of the cube's faces: colour segmentation, outer contours,
//! quadrilateral fitting and sub-pixel corner refinement (paper Supp. A.2).

mod clipped;
pub mod contour;
pub mod partial_rgb;
pub mod polygon;
pub mod refine;
pub mod segment;

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::cube::Face;
use crate::error::SolveError;
use crate::image::FrameRef;
use crate::yuv::Yuv420Ref;

use contour::{components, trace_outer, ComponentScratch};
use partial_rgb::PartialRgb;
use refine::{refine_quad, EdgeLine, RefineScratch};
use segment::Spans;

/// How corners are refined after the polygon fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CornerRefinement {
    /// Keep the polygon vertices (pixel centres on the contour).
    None,
    /// Sub-pixel edge lines and their intersections (see [`refine`]).
    EdgeLines,
}

/// Settings of the face detector. Defaults follow the paper and released code,
/// except the corner refinement (see [`refine`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DetectOptions {
    /// Largest Euclidean RGB distance (0–441) from a face colour for a pixel to
    /// belong to that face.
    pub color_threshold: f64,
    /// Smallest quadrilateral area kept, px² of a 512-pixel-high image; other
    /// sizes scale it by `(height / 512)²`, since the cube's projected size is
    /// proportional to the image height (the cube edge `0.15 h / f` of
    /// docs/conventions.md, Cube).
    /// Measured on the refined quad (the face's area), not on the coarse
    /// polygon through the boundary pixels, which blur erodes (by how much:
    /// docs/measurements.md, History of choices, Notes from source comments).
    pub min_area: f64,
    /// Polygon approximation tolerance as a fraction of the contour perimeter.
    pub approx_epsilon: f64,
    /// Drop contours that touch the image border (their corners are unknown).
    pub reject_border: bool,
    /// With [`Self::reject_border`], keep a border-touching contour for the
    /// face corners it does show ([`Quad::clipped`] flags the others): a
    /// face cut by the border still has real corners and edges.
    pub border_corners: bool,
    /// Corner refinement method.
    pub refinement: CornerRefinement,
    /// Half-width of the scanline window across an edge, px (3–8; larger
    /// tolerates more blur, smaller tolerates thinner faces).
    pub edge_window: usize,
    /// Expected colour of each face in [`Face::ALL`] order (RGB).
    pub colors: [[u8; 3]; 6],
    /// Moves silhouette edges (face against background) inwards by this many
    /// px before corners are computed: corrects a renderer that dilates the
    /// outline. The tracker measures it on the known first frame.
    pub silhouette_shift_px: f64,
    /// Face area (px²) at which the full silhouette shift applies; smaller
    /// faces get it in proportion to their size (a renderer whose cube is a
    /// little larger than nominal dilates a small outline less). 0: constant.
    pub silhouette_ref_area: f64,
    /// Luma (0–255) of the background the silhouette shift was measured
    /// against; silhouette edges against a background far from it get less
    /// or none of the shift (see [`refine::SilhouetteShift::against`]).
    pub silhouette_background_luma: f64,
}

impl Default for DetectOptions {
    fn default() -> Self {
        DetectOptions {
            color_threshold: 70.0,
            min_area: 500.0,
            approx_epsilon: 0.02,
            reject_border: true,
            border_corners: true,
            refinement: CornerRefinement::EdgeLines,
            edge_window: 4,
            colors: segment::default_colors(),
            silhouette_shift_px: 0.0,
            silhouette_ref_area: 0.0,
            silhouette_background_luma: 0.0,
        }
    }
}

/// Image height at which [`DetectOptions::min_area`] is given.
pub const MIN_AREA_REFERENCE_HEIGHT: f64 = 512.0;

impl DetectOptions {
    /// The smallest kept quad area for an image `height` px high, px².
    pub fn min_area_for(&self, height: u32) -> f64 {
        self.min_area * (f64::from(height) / MIN_AREA_REFERENCE_HEIGHT).powi(2)
    }

    /// Checks the ranges of the settings.
    pub fn validate(&self) -> Result<(), SolveError> {
        let bad = |m: String| Err(SolveError::InvalidInput(m));
        if !(self.color_threshold > 0.0 && self.color_threshold <= 442.0) {
            return bad(format!(
                "colour threshold must be in (0, 442], got {}",
                self.color_threshold
            ));
        }
        if !(self.min_area.is_finite() && self.min_area >= 0.0) {
            return bad(format!(
                "minimum area must be >= 0 px², got {}",
                self.min_area
            ));
        }
        if !(self.approx_epsilon > 0.0 && self.approx_epsilon < 0.5) {
            return bad(format!(
                "approximation tolerance must be in (0, 0.5), got {}",
                self.approx_epsilon
            ));
        }
        if !(self.silhouette_shift_px.is_finite() && self.silhouette_shift_px.abs() <= 3.0) {
            return bad(format!(
                "silhouette shift must be within ±3 px, got {}",
                self.silhouette_shift_px
            ));
        }
        if !(0.0..=255.0).contains(&self.silhouette_background_luma) {
            return bad(format!(
                "silhouette background luma must be in [0, 255], got {}",
                self.silhouette_background_luma
            ));
        }
        if !(1..=32).contains(&self.edge_window) {
            return bad(format!(
                "edge window must be 1 to 32 px, got {}",
                self.edge_window
            ));
        }
        Ok(())
    }
}

/// One detected face quadrilateral.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quad {
    /// The face whose colour the pixels matched.
    pub color: Face,
    /// Corners in px, clockwise on screen (y down), sub-pixel when refined.
    pub corners: [Vector2<f64>; 4],
    /// Area of the quadrilateral, px².
    pub area: f64,
    /// Pixels in the colour component.
    pub pixels: usize,
    /// Whether sub-pixel refinement ran on all four edges.
    pub refined: bool,
    /// Largest robust RMS of the four edge fits, px (NaN when not refined).
    pub edge_rms: f64,
    /// The fitted edge lines (edge `i` from corner `i` to `i + 1`), when refined.
    #[serde(skip)]
    pub lines: Option<[EdgeLine; 4]>,
    /// Corners that are not the face's (where the image border cuts it,
    /// see [`DetectOptions::border_corners`]); all `false` for a whole face.
    #[serde(default)]
    pub clipped: [bool; 4],
}

impl Quad {
    /// Whether the image border cuts the face (some corners are not its own).
    pub fn is_clipped(&self) -> bool {
        self.clipped.iter().any(|&c| c)
    }
}

/// Face detector with reusable buffers: create once, call [`Detector::detect`]
/// per frame.
#[derive(Debug, Clone, Default)]
pub struct Detector {
    /// Settings in use.
    pub options: DetectOptions,
    labels: Vec<u8>,
    /// The width of `labels` and the box of its non-background pixels, if
    /// any.
    labelled: Option<(usize, segment::PixelBox)>,
    cc: ComponentScratch,
    contour: Vec<Vector2<f64>>,
    refine: RefineScratch,
}

impl Detector {
    /// A detector with the given settings.
    pub fn new(options: DetectOptions) -> Result<Self, SolveError> {
        options.validate()?;
        Ok(Detector {
            options,
            ..Default::default()
        })
    }

    /// [`detect`](Self::detect) on a YUV 4:2:0 frame, converting to RGB (in
    /// `rgb`, reused between frames) only the blocks that can hold a face and
    /// a margin around them: the quads of [`detect`](Self::detect) on the
    /// whole frame's conversion, bit for bit, at a fraction of the
    /// conversion's cost. When the corner refinement read beyond the
    /// converted part, the rest is converted and the frame detected again.
    pub fn detect_yuv420(&mut self, frame: &Yuv420Ref<'_>, rgb: &mut PartialRgb) -> Vec<Quad> {
        let o = self.options;
        // The scanlines reach the window plus a few pixels past an edge
        // (RefineScratch::note_reads); twice that rarely needs a second pass.
        let margin = 2 * (o.edge_window + 4);
        rgb.convert_for(frame, &o.colors, o.color_threshold, margin);
        let quads = self.detect_within(&rgb.frame(), Some(rgb.spans()));
        if self.refine.take_reads().all(|r| rgb.covers(&r)) {
            return quads;
        }
        rgb.complete(frame);
        self.detect(&rgb.frame())
    }

    /// Finds face quadrilaterals in `frame`: at most one per colour (the largest
    /// valid one), sorted by decreasing area.
    pub fn detect(&mut self, frame: &FrameRef<'_>) -> Vec<Quad> {
        self.detect_within(frame, None)
    }

    /// [`detect`](Self::detect) of a frame that is black outside `within`.
    fn detect_within(&mut self, frame: &FrameRef<'_>, within: Option<Spans<'_>>) -> Vec<Quad> {
        self.refine.take_reads().for_each(drop);
        let o = self.options;
        let (w, h) = (frame.width as usize, frame.height as usize);
        let mut out: Vec<Quad> = Vec::new();
        if w < 3 || h < 3 {
            return out;
        }
        let roi = segment::resegment_within(
            frame,
            &o.colors,
            o.color_threshold,
            within,
            &mut self.labels,
            self.labelled,
        );
        self.labelled = roi.map(|b| (w, b));
        let Some(roi) = roi else {
            return out;
        };
        let comps = components(&self.labels, w, roi, &mut self.cc);
        let min_area = o.min_area_for(frame.height);
        for c in comps {
            // A quad of area A holds about A + perimeter/2 pixels of its colour.
            if (c.pixels as f64) < 0.5 * min_area.max(8.0) {
                continue;
            }
            let at_border = o.reject_border && c.touches_border(w, h);
            if at_border && !o.border_corners {
                continue;
            }
            let Some(face) = Face::from_index(usize::from(c.label) - 1) else {
                continue;
            };
            if out.iter().any(|q| q.color == face && q.pixels >= c.pixels) {
                continue;
            }
            trace_outer(&self.labels, w, h, c.start, &mut self.contour);
            if at_border {
                let labels = refine::Labels {
                    map: &self.labels,
                    face: c.label,
                    colors: &o.colors,
                };
                let q = clipped::clipped_quad(
                    frame,
                    &labels,
                    &self.contour,
                    face,
                    c.pixels,
                    &o,
                    min_area,
                    &mut self.refine,
                );
                if let Some(q) = q {
                    out.retain(|q| q.color != face);
                    out.push(q);
                }
                continue;
            }
            let Some(coarse) = fit_quad(&self.contour, o.approx_epsilon) else {
                continue;
            };
            // The coarse polygon runs through the centres of the boundary
            // pixels, half a pixel inside the face, and blur and the colour
            // threshold erode it further: a face of 630 px² gives a coarse
            // area near 490. It only screens here; the kept area is the
            // refined quad's, below.
            let area = polygon::signed_area(&coarse).abs();
            if area < COARSE_AREA_SCREEN * min_area {
                continue;
            }
            let (corners, lines) = match o.refinement {
                CornerRefinement::EdgeLines => {
                    let labels = refine::Labels {
                        map: &self.labels,
                        face: c.label,
                        colors: &o.colors,
                    };
                    match refine_quad(
                        frame,
                        &labels,
                        &coarse,
                        o.edge_window,
                        refine::SilhouetteShift {
                            px: o.silhouette_shift_px
                                * silhouette_scale(area, o.silhouette_ref_area),
                            background_luma: o.silhouette_background_luma,
                        },
                        &mut self.refine,
                    ) {
                        Some(r) => (r.0, Some(r.1)),
                        None => (coarse, None),
                    }
                }
                CornerRefinement::None => (coarse, None),
            };
            let refined = lines.is_some_and(|l: [EdgeLine; 4]| l.iter().all(|e| e.samples > 0));
            let edge_rms = lines.map_or(f64::NAN, |l| {
                l.iter().map(|e| e.rms).fold(0.0, |a: f64, b| a.max(b))
            });
            let corners = if polygon::is_convex_quad(&corners) {
                corners
            } else {
                coarse
            };
            // The smallest face (docs/conventions.md, Defaults) is measured
            // on the face's area: the refined corners measure it to a few
            // px², where the coarse polygon through the boundary pixels,
            // which blur erodes, falls short.
            let refined_area = polygon::signed_area(&corners).abs();
            if refined_area < min_area {
                continue;
            }
            out.retain(|q| q.color != face);
            out.push(Quad {
                color: face,
                corners,
                area: refined_area,
                pixels: c.pixels,
                refined,
                edge_rms,
                lines,
                clipped: [false; 4],
            });
        }
        out.sort_by(|a, b| b.area.total_cmp(&a.area));
        out
    }
}

/// Fraction of [`DetectOptions::min_area`] that a component's coarse polygon
/// must reach to be refined at all (the refined area decides): below 0.7 the
/// face would need to be about 40 % larger than its coarse polygon, which
/// is beyond what half a pixel of boundary and blur erosion take from a
/// 500 px² face.
const COARSE_AREA_SCREEN: f64 = 0.7;

/// Fraction of the silhouette shift for a face of `area` px².
fn silhouette_scale(area: f64, reference: f64) -> f64 {
    if reference > 0.0 {
        (area / reference).sqrt().min(1.5)
    } else {
        1.0
    }
}

/// Fits a convex quadrilateral to a closed contour: Douglas–Peucker at
/// `eps * perimeter`, retried with a larger tolerance when noise leaves extra
/// vertices; the result must cover the contour's area closely. Where that
/// finds none, the first tolerance's vertices that lie on an edge are dropped
/// ([`polygon::drop_edge_vertices`]).
pub fn fit_quad(contour: &[Vector2<f64>], eps: f64) -> Option<[Vector2<f64>; 4]> {
    if contour.len() < 8 {
        return None;
    }
    let per = polygon::perimeter(contour);
    let contour_area = polygon::signed_area(contour).abs();
    let covers = |q: &[Vector2<f64>; 4]| {
        (polygon::signed_area(q).abs() - contour_area).abs() <= 0.1 * contour_area
    };
    let quad = |idx: &[usize]| -> [Vector2<f64>; 4] { std::array::from_fn(|j| contour[idx[j]]) };
    let mut first = polygon::approx_closed(contour, eps * per);
    for (k, scale) in [1.0, 1.5, 2.0, 2.5].into_iter().enumerate() {
        let retried;
        let idx = if k == 0 {
            &first
        } else {
            retried = polygon::approx_closed(contour, eps * scale * per);
            &retried
        };
        if idx.len() < 4 {
            break;
        }
        if idx.len() > 4 {
            continue;
        }
        let q = quad(idx);
        if !polygon::is_convex_quad(&q) || (k > 0 && !covers(&q)) {
            break;
        }
        return Some(q);
    }
    polygon::drop_edge_vertices(contour, &mut first, EDGE_VERTEX_PX);
    if first.len() != 4 {
        return None;
    }
    let q = quad(&first);
    (polygon::is_convex_quad(&q) && covers(&q)).then_some(q)
}

/// Largest distance (px) from the line through its neighbours at which a
/// Douglas–Peucker vertex is taken to lie on an edge: a pixel staircase's
/// reach.
const EDGE_VERTEX_PX: f64 = 1.0;

#[cfg(test)]
mod tests {
    use super::fit_quad;
    use nalgebra::Vector2;

    /// The outline of a red face of 750 px² in a 256×256 frame (synthetic
    /// lowres, seed 2 #142, frame 15): Douglas–Peucker's first chord ran
    /// nearly parallel to its top edge and kept a point 0.23 px off that
    /// edge as a fifth vertex at every tolerance that kept the true corners,
    /// so the face was lost for four frames.
    #[test]
    fn a_vertex_on_an_edge_does_not_lose_the_quad() {
        #[rustfmt::skip]
        const OUTLINE: [(i16, i16); 110] = [
            (168, 129), (169, 130), (169, 131), (170, 132), (170, 133), (171, 134), (171, 135),
            (172, 136), (173, 137), (173, 138), (174, 139), (175, 140), (175, 141), (176, 142),
            (176, 143), (177, 144), (177, 145), (178, 146), (179, 147), (179, 148), (178, 148),
            (177, 148), (176, 148), (175, 149), (174, 149), (173, 149), (172, 149), (171, 149),
            (170, 149), (169, 150), (168, 150), (167, 150), (166, 150), (165, 150), (164, 151),
            (163, 151), (162, 151), (161, 151), (160, 151), (159, 151), (158, 152), (157, 152),
            (156, 152), (155, 152), (154, 152), (153, 153), (152, 153), (151, 153), (150, 153),
            (149, 153), (148, 153), (147, 154), (146, 154), (145, 154), (144, 154), (143, 154),
            (142, 155), (141, 154), (140, 153), (140, 152), (140, 151), (139, 150), (139, 149),
            (139, 148), (138, 147), (138, 146), (138, 145), (137, 144), (137, 143), (136, 142),
            (136, 141), (136, 140), (135, 139), (135, 138), (134, 137), (134, 136), (134, 135),
            (135, 135), (136, 134), (137, 134), (138, 134), (139, 134), (140, 134), (141, 134),
            (142, 134), (143, 134), (144, 133), (145, 133), (146, 133), (147, 133), (148, 133),
            (149, 132), (150, 132), (151, 132), (152, 132), (153, 132), (154, 132), (155, 131),
            (156, 131), (157, 131), (158, 131), (159, 131), (160, 131), (161, 130), (162, 130),
            (163, 130), (164, 130), (165, 130), (166, 130), (167, 130)
        ];
        let contour: Vec<Vector2<f64>> = OUTLINE
            .iter()
            .map(|&(x, y)| Vector2::new(f64::from(x), f64::from(y)))
            .collect();
        let q = fit_quad(&contour, 0.02).expect("a quad");
        for corner in [
            (134.0, 135.0),
            (168.0, 129.0),
            (179.0, 147.0),
            (141.0, 154.0),
        ] {
            let c = Vector2::new(corner.0, corner.1);
            let d = q
                .iter()
                .map(|p| (p - c).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(d < 1.6, "no corner near {c:?}: {q:?}");
        }
    }
}
