//! Per-scanline sampling across one edge: where each scanline's window may
//! run (clear of the face's other edges inwards, within one region outwards)
//! and the inside and outside level pixels at its ends.

use nalgebra::Vector2;

use super::{dot3, outward_normal, Labels, LUMA};
use crate::image::FrameRef;
use crate::math::{max, min};

/// Luma below which an unlabelled pixel counts as background.
const BLACK_LUMA: f64 = 40.0;

/// `x.floor() as isize` without the call to `floor` that x86-64's baseline
/// instructions need (one per scanline); exact while `x` fits `isize` (32
/// bits on wasm32), and `x` is a pixel coordinate.
#[inline]
fn floor_to_isize(x: f64) -> isize {
    let t = x as isize;
    if (t as f64) > x {
        t - 1
    } else {
        t
    }
}

/// `x.round() as isize` (halves away from zero) without the call to `round`:
/// exact where [`floor_to_isize`] is.
#[inline]
fn round_to_isize(x: f64) -> isize {
    let t = x as isize;
    // Exact: `t` and `x` are within 1 of each other.
    let frac = x - t as f64;
    if frac >= 0.5 {
        t + 1
    } else if frac <= -0.5 {
        t - 1
    } else {
        t
    }
}

/// Label code for "no stable region found beyond the edge".
pub(super) const NEIGHBOUR_UNKNOWN: u8 = 7;

/// One scanline across the edge: its window and level pixels.
#[derive(Debug, Clone, Copy)]
pub(super) struct Sample {
    /// The scanline: its pixel index along the major axis.
    pub major: isize,
    /// The pixel across the edge nearest the guide's edge point.
    pub centre: isize,
    /// Inward half-width of the window, clear of the face's other edges.
    pub w_in: isize,
    /// Outward half-width that stays within the first region beyond the edge.
    pub w_out: isize,
    /// What lies just beyond the edge: 0 black, else the neighbour's label.
    pub neighbour: u8,
    /// The neighbouring face's colour on this scanline (its least mixed pixel
    /// once the edge model has picked it).
    pub neighbour_color: [f64; 3],
    /// Mean colour of the two pixels just inside and just outside the window.
    pub inside: [f64; 3],
    pub outside: [f64; 3],
}

/// The scanlines across edge `i` of a quad (from corner `i` to corner `i + 1`):
/// they run along the image axis nearer the edge's normal (the minor axis),
/// one per pixel row or column the edge spans (along the major axis), so that
/// each crosses the edge once, at 45° or steeper.
pub(super) struct Scanlines<'f> {
    frame: &'f FrameRef<'f>,
    /// The edge's end points and its direction `b − a`.
    pub a: Vector2<f64>,
    pub b: Vector2<f64>,
    pub d: Vector2<f64>,
    /// Outward unit normal.
    pub n: Vector2<f64>,
    /// The major axis (0: x, 1: y) and the minor one.
    pub ax: usize,
    pub mx: usize,
    /// The inward direction along the minor axis, ±1.
    pub s_in: f64,
    /// Image width and height.
    pub dims: [isize; 2],
    /// The quad's other three edges (from edge `i + 1` on), their end points
    /// as (major, minor) coordinates: every scanline is bounded by them.
    others: [[(f64, f64); 2]; 3],
    /// Pixels from a pixel to the next along x and along y (1 and the width).
    step: [isize; 2],
    /// Bytes a pixel.
    channels: usize,
}

impl<'f> Scanlines<'f> {
    /// The scanlines of edge `i` of `q`, whose centroid is `g`; `None` for an
    /// edge under 6 px, too short for a line fit.
    pub fn new(
        frame: &'f FrameRef<'f>,
        q: &[Vector2<f64>; 4],
        i: usize,
        g: &Vector2<f64>,
    ) -> Option<Self> {
        let (a, b) = (q[i], q[(i + 1) % 4]);
        let d = b - a;
        let len = d.norm();
        if len < 6.0 {
            return None;
        }
        let n = outward_normal(&a, &b, g)?;
        let ch = frame.format.channels() as isize;
        let ax = if d.x.abs() >= d.y.abs() { 0 } else { 1 };
        let mx = 1 - ax;
        let others = std::array::from_fn(|j| {
            let (p0, p1) = (q[(i + j + 1) % 4], q[(i + j + 2) % 4]);
            [(p0[ax], p0[mx]), (p1[ax], p1[mx])]
        });
        Some(Scanlines {
            others,
            frame,
            a,
            b,
            d,
            n,
            ax,
            mx,
            s_in: -n[mx].signum(),
            dims: [frame.width as isize, frame.height as isize],
            step: [1, frame.width as isize],
            channels: ch as usize,
        })
    }

    /// Where scanline `major`'s pixels lie: the row-major pixel index (into
    /// the frame and the label map alike) of its pixel `centre` across the
    /// edge, and the step to the next pixel outwards. A window's pixels are
    /// then one addition apart, not two multiplications: the window loops
    /// read every pixel of every scanline.
    #[inline]
    pub fn strip(&self, major: isize, centre: isize) -> (isize, isize) {
        (
            major * self.step[self.ax] + centre * self.step[self.mx],
            -(self.s_in as isize) * self.step[self.mx],
        )
    }

    /// The RGB of the pixel at row-major index `i` (from [`Self::strip`]).
    #[inline]
    pub fn px_at(&self, i: isize) -> [f64; 3] {
        let i = i as usize * self.channels;
        let c = &self.frame.data[i..i + 3];
        [f64::from(c[0]), f64::from(c[1]), f64::from(c[2])]
    }
}

/// Samples every scanline across the edge into `samples`. Every scanline the
/// edge spans is a candidate; [`sample_scanline`] keeps those whose window
/// stays clear of the other edges and of a third region.
pub(super) fn sample_scanlines(
    lines: &Scanlines<'_>,
    labels: &Labels<'_>,
    window: usize,
    margin: f64,
    samples: &mut Vec<Sample>,
) {
    let (a, b, ax) = (lines.a, lines.b, lines.ax);
    let (lo, hi) = (
        min(a[ax], b[ax]).ceil() as isize,
        max(a[ax], b[ax]).floor() as isize,
    );
    samples.clear();
    samples.extend((lo..=hi).filter_map(|k| sample_scanline(lines, labels, k, window, margin)));
}

/// The sample of scanline `k`, or `None` when it leaves the image, meets the
/// face's other edges within 2 px inwards, or sees a region beyond the edge
/// too thin to measure.
fn sample_scanline(
    lines: &Scanlines<'_>,
    labels: &Labels<'_>,
    k: isize,
    window: usize,
    margin: f64,
) -> Option<Sample> {
    let (a, d, ax, mx, s_in, dims) = (lines.a, lines.d, lines.ax, lines.mx, lines.s_in, lines.dims);
    if k < 0 || k >= dims[ax] {
        return None;
    }
    let t = (k as f64 - a[ax]) / d[ax];
    let pm = a[mx] + t * d[mx];
    let ext_in = inward_extent(lines, k, pm)?;
    let cm = round_to_isize(pm);
    let si = s_in as isize;
    let wi = inward_width(lines, k, cm, ext_in, window, margin)?;
    // Outwards the window must cover one neighbouring region only: past a
    // thin neighbour (a sliver of another face, then black) the levels of a
    // third region would bias the area sum.
    let beyond = outer_extent(lines, labels, k, cm, window as isize)?;
    let wo = beyond.w_out;
    // Offsets o run along the outward minor direction: pixel = cm - s_in * o.
    let reach = (window as isize).max(wo) + 2;
    let (lo_m, hi_m) = (cm + si * (wi + 2), cm - si * reach);
    if lo_m.min(hi_m) < 0 || lo_m.max(hi_m) >= dims[mx] {
        return None;
    }
    let (base, stride) = lines.strip(k, cm);
    let avg2 = |o1: isize, o2: isize| {
        let (c1, c2) = (
            lines.px_at(base + o1 * stride),
            lines.px_at(base + o2 * stride),
        );
        [
            0.5 * (c1[0] + c2[0]),
            0.5 * (c1[1] + c2[1]),
            0.5 * (c1[2] + c2[2]),
        ]
    };
    Some(Sample {
        major: k,
        centre: cm,
        w_in: wi,
        w_out: wo,
        neighbour: beyond.neighbour,
        neighbour_color: beyond.color,
        inside: avg2(-wi - 1, -wi - 2),
        outside: avg2(wo + 1, wo + 2),
    })
}

/// How far (px) the face extends inwards from the edge point `pm` along
/// scanline `k`: the nearest crossing of the other three edges; `None` when
/// the scanline meets none of them.
fn inward_extent(lines: &Scanlines<'_>, k: isize, pm: f64) -> Option<f64> {
    let mut ext_in: f64 = f64::INFINITY;
    for &[(u0, v0), (u1, v1)] in &lines.others {
        let (u0, u1) = (u0 - k as f64, u1 - k as f64);
        if u0 * u1 <= 0.0 && (u0 - u1).abs() > 1e-12 {
            let c = v0 + (v1 - v0) * (u0 / (u0 - u1));
            ext_in = min(ext_in, (c - pm) * lines.s_in);
        }
    }
    ext_in.is_finite().then_some(ext_in)
}

/// The inward half-width of scanline `k`'s window (centred on pixel `cm`
/// across the edge): the widest, up to the window and 2.5 px short of
/// `ext_in`, whose box meets no other edge; `None` below 2 px.
///
/// The area sum is exact only while no other edge's profile reaches the
/// window (its pixels and the two inside-level pixels, grown by `margin` for
/// blur and the guide's error): a fixed trim along the edge, sized for the
/// widest window and blur, left the short edges of small faces a few
/// scanlines near their middles, whose line was then extrapolated to the
/// corners. Instead each scanline keeps the widest inward extent whose box
/// meets no other edge.
fn inward_width(
    lines: &Scanlines<'_>,
    k: isize,
    cm: isize,
    ext_in: f64,
    window: usize,
    margin: f64,
) -> Option<isize> {
    let s_in = lines.s_in;
    let w = window as f64;
    let mut wi = floor_to_isize(ext_in - 2.5).min(window as isize);
    if wi < 2 {
        return None;
    }
    let major = (k as f64 - 0.5 - margin, k as f64 + 0.5 + margin);
    // The box's rows along the edge do not depend on its inward width: each
    // other edge's extent across them is found once, and each narrower box
    // is then a comparison per edge.
    let spans = lines.others.map(|[p0, p1]| segment_span(p0, p1, major));
    let outer = cm as f64 - s_in * (w + 2.0);
    while wi >= 2 {
        let inner = cm as f64 + s_in * (wi as f64 + 2.0);
        let minor = (
            min(inner, outer) - 0.5 - margin,
            max(inner, outer) + 0.5 + margin,
        );
        let hit = spans
            .iter()
            .flatten()
            .any(|&(lo, hi)| hi >= minor.0 && lo <= minor.1);
        if !hit {
            break;
        }
        wi -= 1;
    }
    (wi >= 2).then_some(wi)
}

/// A region beyond an edge, for bounding the scanline window. Pixels of this
/// face and unlabelled bright ones (a mixed edge pixel) belong to none.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Region {
    Other(u8),
    Black,
}

/// What lies beyond an edge along one scanline.
struct Beyond {
    /// Largest outward half-width (≤ the window) within the first region.
    w_out: isize,
    /// 0 for black, the neighbour's label, or [`NEIGHBOUR_UNKNOWN`].
    neighbour: u8,
    /// Colour of the first pixel of a neighbouring face, if one was found.
    color: [f64; 3],
}

/// Walks outwards from the edge at scanline `k`; `None` when the first region
/// is too thin to measure against black.
fn outer_extent(
    lines: &Scanlines<'_>,
    labels: &Labels<'_>,
    k: isize,
    cm: isize,
    window: isize,
) -> Option<Beyond> {
    let (ax, dims) = (lines.ax, lines.dims);
    let si = lines.s_in as isize;
    let mx = 1 - ax;
    let (base, stride) = lines.strip(k, cm);
    let mut first: Option<Region> = None;
    let mut color = [0.0; 3];
    let code = |r: Option<Region>| match r {
        Some(Region::Other(l)) => l.min(6),
        Some(Region::Black) => 0,
        None => NEIGHBOUR_UNKNOWN,
    };
    for o in 1..=window + 2 {
        let m = cm - si * o;
        if m < 0 || m >= dims[mx] {
            return None;
        }
        let at = base + o * stride;
        let lab = labels.map[at as usize];
        if lab == labels.face {
            continue;
        }
        // This face's pixels end no region, so their colour is not read.
        let c = lines.px_at(at);
        let region = if lab != 0 {
            Region::Other(lab)
        } else if dot3(&LUMA, &c) < BLACK_LUMA {
            Region::Black
        } else {
            continue;
        };
        match first {
            None => {
                first = Some(region);
                color = c;
            }
            Some(f) if f == region => {
                // Deeper pixels of the neighbour are purer than the first one,
                // which blur mixes with this face.
                color = c;
            }
            Some(_) => {
                // A second region starts at `o`: keep its transition (about two
                // pixels) and the two level pixels out of the window.
                let wo = (o - 5).min(window);
                return Some(Beyond {
                    w_out: wo.max(0),
                    neighbour: code(first),
                    color,
                });
            }
        }
    }
    Some(Beyond {
        w_out: window,
        neighbour: code(first),
        color,
    })
}

/// The extent `(lo, hi)` along the second coordinate of the segment
/// `p0`–`p1` where its first coordinate lies in `band`; `None` when it does
/// not enter the band. A box `band × [lo', hi']` meets the segment exactly
/// when `[lo, hi]` overlaps `[lo', hi']`.
fn segment_span(p0: (f64, f64), p1: (f64, f64), band: (f64, f64)) -> Option<(f64, f64)> {
    let du = p1.0 - p0.0;
    let (t0, t1) = if du.abs() < 1e-12 {
        // Along the second axis: wholly in the band or wholly out.
        if p0.0 < band.0 || p0.0 > band.1 {
            return None;
        }
        (0.0, 1.0)
    } else {
        let (ta, tb) = ((band.0 - p0.0) / du, (band.1 - p0.0) / du);
        (max(min(ta, tb), 0.0), min(max(ta, tb), 1.0))
    };
    if t0 > t1 {
        return None;
    }
    let dv = p1.1 - p0.1;
    let (v0, v1) = (p0.1 + t0 * dv, p0.1 + t1 * dv);
    Some((min(v0, v1), max(v0, v1)))
}

#[cfg(test)]
mod tests {
    use super::{floor_to_isize, round_to_isize, segment_span};
    use proptest::prelude::*;

    proptest! {
        /// The span's box test agrees with points sampled along the segment
        /// wherever the box's edges are not within a hair of the segment.
        #[test]
        fn segment_span_finds_the_segment_s_points_in_a_box(
            p0 in (-50.0..50.0f64, -50.0..50.0f64),
            p1 in (-50.0..50.0f64, -50.0..50.0f64),
            b in (-40.0..40.0f64, 0.0..30.0f64),
            m in (-40.0..40.0f64, 0.0..30.0f64),
        ) {
            let (band, minor) = ((b.0, b.0 + b.1), (m.0, m.0 + m.1));
            let hit = segment_span(p0, p1, band)
                .is_some_and(|(lo, hi)| hi >= minor.0 && lo <= minor.1);
            // Sampled: a point inside the box shrunk by 1e-3 means a hit; no
            // point inside it grown by 1e-2 (more than the samples' spacing)
            // means none.
            let (mut inside, mut near) = (false, false);
            for s in 0..=20_000 {
                let t = f64::from(s) / 20_000.0;
                let (u, v) = (p0.0 + t * (p1.0 - p0.0), p0.1 + t * (p1.1 - p0.1));
                let within = |x: f64, (lo, hi): (f64, f64), e: f64| x >= lo - e && x <= hi + e;
                inside |= within(u, band, -1e-3) && within(v, minor, -1e-3);
                near |= within(u, band, 1e-2) && within(v, minor, 1e-2);
            }
            if inside {
                prop_assert!(hit);
            }
            if !near {
                prop_assert!(!hit);
            }
        }

        #[test]
        fn integer_floor_and_round_match_the_float_ones(x in -1e6..1e6f64) {
            prop_assert_eq!(floor_to_isize(x), x.floor() as isize);
            prop_assert_eq!(round_to_isize(x), x.round() as isize);
        }
    }

    #[test]
    fn integer_round_takes_halves_away_from_zero() {
        for x in [
            0.5,
            -0.5,
            2.5,
            -2.5,
            0.49999999999999994,
            -0.49999999999999994,
            3.0,
            -3.0,
        ] {
            assert_eq!(round_to_isize(x), x.round() as isize, "{x}");
            assert_eq!(floor_to_isize(x), x.floor() as isize, "{x}");
        }
    }
}
