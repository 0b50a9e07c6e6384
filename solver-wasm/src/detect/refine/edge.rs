//! One edge's sub-pixel line: sample the scanlines across it, choose how their
//! colours read as inside-membership, take each scanline's area-sum edge
//! point and fit a robust line through them.

use nalgebra::Vector2;

use super::line::{robust_line, LineWork};
use super::model::{face_model, silhouette_models, EdgeModel};
use super::scanline::{sample_scanlines, Sample, Scanlines, NEIGHBOUR_UNKNOWN};
use super::sliver::SLIVER_MIN_BIAS;
use super::{dot3, median, median_level, EdgeLine, Labels, RefineScratch, LUMA};
use crate::image::FrameRef;
use crate::math::max;

/// The line of edge `i` of `q` (centroid `g`) and the edge blur (Gaussian σ,
/// px; NaN when unmeasured or `measure_blur` is false), with scanline
/// windows of half-width `window` kept `margin` px clear of the other edges.
/// `None` when the edge is too short, fewer than 3 scanlines are usable, or
/// the two sides' colours do not separate.
#[allow(clippy::too_many_arguments)]
pub(super) fn fit_edge(
    frame: &FrameRef<'_>,
    labels: &Labels<'_>,
    q: &[Vector2<f64>; 4],
    i: usize,
    g: &Vector2<f64>,
    window: usize,
    margin: f64,
    measure_blur: bool,
    scratch: &mut RefineScratch,
) -> Option<(EdgeLine, f64)> {
    let lines = Scanlines::new(frame, q, i, g)?;
    sample_scanlines(&lines, labels, window, margin, &mut scratch.samples);
    let ns = scratch.samples.len();
    if ns < 3 {
        return None;
    }
    // Levels change slowly along an edge (colour drift is smooth), so one robust
    // pair of levels per edge is steadier than per-scanline levels.
    let inside = median_levels(&scratch.samples, &mut scratch.levels, |s| s.inside);
    let neighbour = majority_neighbour(&scratch.samples);
    // The model of a silhouette edge that borders a sliver, when one is found.
    let mut background_luma = f64::NAN;
    let (model, sliver_model) = if neighbour == 0 {
        let outside = median_levels(&scratch.samples, &mut scratch.levels, |s| s.outside);
        background_luma = dot3(&LUMA, &outside);
        silhouette_models(
            &lines,
            &scratch.samples,
            &inside,
            &outside,
            labels,
            &mut scratch.work,
            &mut scratch.picks,
        )
    } else {
        let model = face_model(
            &lines,
            labels,
            &mut scratch.samples,
            &inside,
            neighbour,
            window,
            &mut scratch.levels,
        );
        (model, None)
    };
    if model.scale.abs() < 10.0 {
        return None;
    }
    let RefineScratch {
        samples,
        line,
        pts,
        spread,
        alt_pts,
        alt_spread,
        ..
    } = scratch;
    // Unmeasured, the spreads stay empty and the blur NaN.
    spread.clear();
    alt_spread.clear();
    let spread_out = measure_blur.then_some(&mut *spread);
    edge_points(&lines, samples, &model, neighbour, window, pts, spread_out);
    if pts.len() < 3 {
        return None;
    }
    let (mut c0, mut c1, mut rms) = robust_line(pts, line)?;
    let mut sliver_edge = false;
    if let Some(alt) = &sliver_model {
        let refit = sliver_refit(
            &lines,
            samples,
            alt,
            neighbour,
            window,
            (c0, c1),
            line,
            (alt_pts, measure_blur.then_some(&mut *alt_spread)),
        );
        if let Some(fit) = refit {
            (c0, c1, rms) = fit;
            // The blur is measured on the line that is kept.
            std::mem::swap(spread, alt_spread);
            sliver_edge = true;
        }
    }
    let (normal, offset) = implicit_line(&lines, c0, c1);
    Some((
        EdgeLine {
            normal,
            offset,
            samples: ns,
            rms,
            // The line found past a sliver is this face's edge against the
            // sliver, an inner edge of the cube that no outline dilation moves.
            silhouette: neighbour == 0 && !sliver_edge,
            background_luma: if sliver_edge {
                f64::NAN
            } else {
                background_luma
            },
        },
        edge_blur(&mut scratch.spread, c1),
    ))
}

/// Per channel, the median over the samples of the colour `level` picks
/// (means of two pixels).
fn median_levels(
    samples: &[Sample],
    work: &mut Vec<u16>,
    level: impl Fn(&Sample) -> [f64; 3],
) -> [f64; 3] {
    std::array::from_fn(|c| median_level(samples.iter().map(|s| level(s)[c]), work))
}

/// The region beyond the edge, by majority over the scanlines: 0 for black,
/// else a face label.
fn majority_neighbour(samples: &[Sample]) -> u8 {
    let mut votes = [0usize; 8];
    for smp in samples {
        votes[usize::from(smp.neighbour.min(7))] += 1;
    }
    (0..8).max_by_key(|&i| votes[i]).unwrap_or(0) as u8
}

/// Edge points `(major, minor)` of the scanlines that see `neighbour`, each
/// the area sum of the membership across its window, and the variance of each
/// membership profile's fall (which measures the edge blur). Scanlines whose
/// window holds a colour that `model` does not explain cross a third region
/// and are left out.
fn edge_points(
    lines: &Scanlines<'_>,
    samples: &[Sample],
    model: &EdgeModel,
    neighbour: u8,
    window: usize,
    pts: &mut Vec<(f64, f64)>,
    mut spread: Option<&mut Vec<f64>>,
) {
    let s_in = lines.s_in;
    pts.clear();
    if let Some(s) = spread.as_deref_mut() {
        s.clear();
    }
    let blur = spread.is_some();
    for smp in samples {
        if smp.neighbour != neighbour && !(neighbour == 0 && smp.neighbour == NEIGHBOUR_UNKNOWN) {
            continue;
        }
        let wo = if model.truncate {
            smp.w_out
        } else {
            window as isize
        };
        let (k, cm) = (smp.major, smp.centre);
        let (base, stride) = lines.strip(k, cm);
        let mut sum = 0.0;
        let mut ok = true;
        // Moments of the membership's fall across the window: its spread
        // measures the edge blur.
        let (mut prev, mut m0, mut m1, mut m2) = (f64::NAN, 0.0, 0.0, 0.0);
        for o in -smp.w_in..=wo {
            let c = lines.px_at(base + o * stride);
            if !model.explains(&c) {
                ok = false;
                break;
            }
            let v = dot3(&model.functional, &c);
            sum += v;
            if blur {
                let alpha = (v - model.offset) / model.scale;
                if prev.is_finite() {
                    let (drop, x) = (prev - alpha, o as f64 - 0.5);
                    m0 += drop;
                    m1 += drop * x;
                    m2 += drop * x * x;
                }
                prev = alpha;
            }
        }
        if !ok {
            continue;
        }
        let n = (smp.w_in + wo + 1) as f64;
        let alpha_sum = (sum - n * model.offset) / model.scale;
        let e = alpha_sum - smp.w_in as f64 - 0.5;
        pts.push((k as f64, cm as f64 - s_in * e));
        if let (Some(s), true) = (spread.as_deref_mut(), m0 > 0.5) {
            let mean = m1 / m0;
            s.push(m2 / m0 - mean * mean);
        }
    }
}

/// The line `(c0, c1, rms)` of the sliver model `alt` (its points and
/// spreads in `sp`, `ss`), when it lies at least [`SLIVER_MIN_BIAS`] inwards
/// of the luma line `luma` (`minor = c0 + c1 · major`) at either end of the
/// edge; `None` keeps the luma line.
#[allow(clippy::too_many_arguments)]
fn sliver_refit(
    lines: &Scanlines<'_>,
    samples: &[Sample],
    alt: &EdgeModel,
    neighbour: u8,
    window: usize,
    (c0, c1): (f64, f64),
    work: &mut LineWork,
    (sp, ss): (&mut Vec<(f64, f64)>, Option<&mut Vec<f64>>),
) -> Option<(f64, f64, f64)> {
    edge_points(lines, samples, alt, neighbour, window, sp, ss);
    if sp.len() < 3 {
        return None;
    }
    let (s0, s1, srms) = robust_line(sp, work)?;
    // Outward distance of the luma line from the sliver model's at the
    // edge's two ends.
    let (a, b, ax, s_in) = (lines.a, lines.b, lines.ax, lines.s_in);
    let at = |x: f64| (c0 + c1 * x - s0 - s1 * x) * -s_in;
    let bias = max(at(a[ax]), at(b[ax]));
    (bias >= SLIVER_MIN_BIAS).then_some((s0, s1, srms))
}

/// The line `minor = c0 + c1 · major` as `normal · p = offset`, the normal
/// pointing out of the face.
fn implicit_line(lines: &Scanlines<'_>, c0: f64, c1: f64) -> (Vector2<f64>, f64) {
    let (p, dvec) = if lines.ax == 0 {
        (Vector2::new(0.0, c0), Vector2::new(1.0, c1))
    } else {
        (Vector2::new(c0, 0.0), Vector2::new(c1, 1.0))
    };
    let mut normal = Vector2::new(dvec.y, -dvec.x).normalize();
    if normal.dot(&lines.n) < 0.0 {
        normal = -normal;
    }
    (normal, normal.dot(&p))
}

/// The edge blur (Gaussian σ, px) from the membership falls' variances
/// `spread` of a line of slope `c1`; NaN without any. A sharp edge's fall
/// spreads over the pixel it crosses (variance 1/6 on average) and, slanted
/// by `c1` across a pixel column, by `c1²/12` more.
fn edge_blur(spread: &mut [f64], c1: f64) -> f64 {
    if spread.is_empty() {
        f64::NAN
    } else {
        max(median(spread) - 1.0 / 6.0 - c1 * c1 / 12.0, 0.0).sqrt()
    }
}
