//! Per-scanline sampling across one edge: where each scanline's window may
//! run (clear of the face's other edges inwards, within one region outwards)
//! and the inside and outside level pixels at its ends.

use nalgebra::Vector2;

use super::{dot3, outward_normal, Labels, LUMA};
use crate::image::FrameRef;

/// Luma below which an unlabelled pixel counts as background.
const BLACK_LUMA: f64 = 40.0;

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
    /// Bytes from a pixel to the next along x and along y.
    step: [isize; 2],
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
        Some(Scanlines {
            frame,
            a,
            b,
            d,
            n,
            ax,
            mx,
            s_in: -n[mx].signum(),
            dims: [frame.width as isize, frame.height as isize],
            step: [ch, ch * frame.width as isize],
        })
    }

    /// The RGB of the pixel at `major` along the edge and `minor` across it
    /// (both in the image).
    #[inline]
    pub fn px(&self, major: isize, minor: isize) -> [f64; 3] {
        let i = (major * self.step[self.ax] + minor * self.step[self.mx]) as usize;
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
    q: &[Vector2<f64>; 4],
    i: usize,
    window: usize,
    margin: f64,
    samples: &mut Vec<Sample>,
) {
    let (a, b, ax) = (lines.a, lines.b, lines.ax);
    let (lo, hi) = (
        a[ax].min(b[ax]).ceil() as isize,
        a[ax].max(b[ax]).floor() as isize,
    );
    samples.clear();
    samples
        .extend((lo..=hi).filter_map(|k| sample_scanline(lines, labels, q, i, k, window, margin)));
}

/// The sample of scanline `k`, or `None` when it leaves the image, meets the
/// face's other edges within 2 px inwards, or sees a region beyond the edge
/// too thin to measure.
fn sample_scanline(
    lines: &Scanlines<'_>,
    labels: &Labels<'_>,
    q: &[Vector2<f64>; 4],
    i: usize,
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
    let ext_in = inward_extent(q, i, ax, k, pm, s_in)?;
    let cm = pm.round() as isize;
    let si = s_in as isize;
    let wi = inward_width(q, i, lines, k, cm, ext_in, window, margin)?;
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
    let avg2 = |o1: isize, o2: isize| {
        let (c1, c2) = (lines.px(k, cm - si * o1), lines.px(k, cm - si * o2));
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
fn inward_extent(
    q: &[Vector2<f64>; 4],
    i: usize,
    ax: usize,
    k: isize,
    pm: f64,
    s_in: f64,
) -> Option<f64> {
    let mx = 1 - ax;
    let mut ext_in: f64 = f64::INFINITY;
    for j in 1..4 {
        let (p0, p1) = (q[(i + j) % 4], q[(i + j + 1) % 4]);
        let (u0, u1) = (p0[ax] - k as f64, p1[ax] - k as f64);
        if u0 * u1 <= 0.0 && (u0 - u1).abs() > 1e-12 {
            let c = p0[mx] + (p1[mx] - p0[mx]) * (u0 / (u0 - u1));
            ext_in = ext_in.min((c - pm) * s_in);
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
#[allow(clippy::too_many_arguments)]
fn inward_width(
    q: &[Vector2<f64>; 4],
    i: usize,
    lines: &Scanlines<'_>,
    k: isize,
    cm: isize,
    ext_in: f64,
    window: usize,
    margin: f64,
) -> Option<isize> {
    let (ax, mx, s_in) = (lines.ax, lines.mx, lines.s_in);
    let w = window as f64;
    let mut wi = ((ext_in - 2.5).floor().min(w)) as isize;
    let major = (k as f64 - 0.5 - margin, k as f64 + 0.5 + margin);
    let outer = cm as f64 - s_in * (w + 2.0);
    while wi >= 2 {
        let inner = cm as f64 + s_in * (wi as f64 + 2.0);
        let minor = (
            inner.min(outer) - 0.5 - margin,
            inner.max(outer) + 0.5 + margin,
        );
        let hit = (1..4).any(|j| {
            let (p0, p1) = (q[(i + j) % 4], q[(i + j + 1) % 4]);
            segment_hits_box((p0[ax], p0[mx]), (p1[ax], p1[mx]), major, minor)
        });
        if !hit {
            break;
        }
        wi -= 1;
    }
    (wi >= 2).then_some(wi)
}

/// What lies at a pixel next to an edge, for bounding the scanline window.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Region {
    Inside,
    Other(u8),
    Black,
    Mixed,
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
    let width = dims[0] as usize;
    let mut first: Option<Region> = None;
    let mut color = [0.0; 3];
    let code = |r: Option<Region>| match r {
        Some(Region::Other(l)) => l.min(6),
        Some(Region::Black) => 0,
        _ => NEIGHBOUR_UNKNOWN,
    };
    for o in 1..=window + 2 {
        let m = cm - si * o;
        if m < 0 || m >= dims[mx] {
            return None;
        }
        let (x, y) = if ax == 0 { (k, m) } else { (m, k) };
        let lab = labels.map[y as usize * width + x as usize];
        let c = lines.px(k, m);
        let region = if lab == labels.face {
            Region::Inside
        } else if lab != 0 {
            Region::Other(lab)
        } else if dot3(&LUMA, &c) < BLACK_LUMA {
            Region::Black
        } else {
            Region::Mixed
        };
        match (first, region) {
            (_, Region::Mixed) | (_, Region::Inside) => {}
            (None, r) => {
                first = Some(r);
                color = c;
            }
            (Some(f), r) if f == r => {
                // Deeper pixels of the neighbour are purer than the first one,
                // which blur mixes with this face.
                color = c;
            }
            (Some(f), r) if f != r => {
                // A second region starts at `o`: keep its transition (about two
                // pixels) and the two level pixels out of the window.
                let wo = (o - 5).min(window);
                return Some(Beyond {
                    w_out: wo.max(0),
                    neighbour: code(first),
                    color,
                });
            }
            (Some(_), _) => {}
        }
    }
    Some(Beyond {
        w_out: window,
        neighbour: code(first),
        color,
    })
}

/// Separation (px) beyond which [`segment_hits_box`] rejects a segment by its
/// bounding box: far above the rounding of the clipping on image coordinates
/// (under 1e-9 px), so both answers agree.
const BOX_CLEARANCE: f64 = 1e-3;

/// Whether the segment `p0`–`p1` meets the box `x ∈ bx, y ∈ by` (Liang–Barsky).
///
/// A segment whose own box lies clear of the box by more than
/// [`BOX_CLEARANCE`] is answered without the clipping's divisions, which
/// would reject it as well: most of the face's other edges are far from a
/// scanline's window.
fn segment_hits_box(p0: (f64, f64), p1: (f64, f64), bx: (f64, f64), by: (f64, f64)) -> bool {
    let far = |u: f64, v: f64, (lo, hi): (f64, f64)| {
        u.max(v) < lo - BOX_CLEARANCE || u.min(v) > hi + BOX_CLEARANCE
    };
    if far(p0.0, p1.0, bx) || far(p0.1, p1.1, by) {
        return false;
    }
    let (dx, dy) = (p1.0 - p0.0, p1.1 - p0.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-dx, p0.0 - bx.0),
        (dx, bx.1 - p0.0),
        (-dy, p0.1 - by.0),
        (dy, by.1 - p0.1),
    ] {
        if p.abs() < 1e-12 {
            if q < 0.0 {
                return false;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}
