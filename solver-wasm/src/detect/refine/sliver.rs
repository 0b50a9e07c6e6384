//! Slivers: a neighbouring face seen edge-on, too thin to be labelled, just
//! beyond a silhouette edge, whose colour luma would count as this face's.

use super::model::MIX_RGB_MARGIN;
use super::scanline::{Sample, Scanlines, NEIGHBOUR_UNKNOWN};
use super::{dot3, median, sub3, Labels};
use crate::math::max;

/// Smallest share of another face's colour, and largest share of this
/// face's, for a pixel beyond a silhouette edge to count as showing a sliver.
/// 4:2:0 chroma subsampling desaturates the last pixels of a face against
/// black, which then read as this face plus some white or grey: but those
/// pixels are mostly this face (a share of 0.6 or more), while a sliver's
/// pixels lie beyond the edge.
const SLIVER_MIN_SHARE: f64 = 0.2;
const SLIVER_MAX_FACE_SHARE: f64 = 0.5;

/// Least residual (RGB levels, orthogonal to this face's colour) of a sliver
/// pixel: above noise and the chroma smear of a face's edge against black.
const SLIVER_RESIDUAL: f64 = 40.0;

/// Smallest outward shift (px, at either end of the edge) of the luma line
/// from the sliver model's for the latter to be used. Past a sliver the luma
/// line lies outwards by about the sliver's width times its luma over this
/// face's (a yellow sliver on a red face: 2.8 times). The colour functional
/// has biases of its own that luma, at full resolution in yuv420p video, does
/// not: the chroma clipped at a face's edge against black reads as a few
/// tenths of a pixel less face, and a sliver colour measured on blurred
/// pixels is approximate. So the sliver line replaces the luma line only
/// where they differ by more than those biases (the shifts measured and the
/// smaller threshold tried: docs/measurements.md, History of choices, Notes
/// from source comments).
pub(super) const SLIVER_MIN_BIAS: f64 = 1.5;

/// Fewest scanlines that must show a sliver before an edge is read as
/// bordering one, in all and as a fraction of the edge's scanlines. The face
/// across an edge runs along all of it, as a strip or a wedge, and shows on
/// most scanlines; the grey and coloured fringes of compressed video at a
/// face's edge against black show on scattered ones (the fractions measured:
/// docs/measurements.md, History of choices, Notes from source comments).
const SLIVER_MIN_SCANLINES: usize = 3;
const SLIVER_MIN_FRACTION: f64 = 0.3;

/// The colour (relative to the background level `outside`) of an unlabelled
/// sliver of another face just beyond a silhouette edge, with this face's
/// share removed, when enough scanlines show one (at least
/// [`SLIVER_MIN_SCANLINES`] and [`SLIVER_MIN_FRACTION`] of them).
///
/// Each outside pixel `c` is explained as a mixture `a · diff + b · p` of
/// this face's colour `diff` and the expected colour `p` of another face
/// (both relative to the background); it shows a sliver when that fits to
/// [`MIX_RGB_MARGIN`], `b ≥` [`SLIVER_MIN_SHARE`], `a ≤`
/// [`SLIVER_MAX_FACE_SHARE`] and `c − a · diff` stands out from this face's
/// colour by [`SLIVER_RESIDUAL`]. Per scanline the pixel with the largest `b`
/// (the purest) gives `c − a · diff`, and the result is the per-channel
/// median over the scanlines. Blur leaves a sliver one or two pixels wide
/// with no pure pixel, and a colour that still held some of this face would
/// make a functional orthogonal to it read the sliver as negative membership,
/// pulling the edge inwards. The measured colour rather than the expected
/// one: on a red face a yellow and a green sliver span nearly the same plane
/// with red, so 4:2:0 chroma, which averages a thin sliver's colour with its
/// surroundings, leaves no reliable vote between them, while the measured
/// colour is what the pixels hold.
pub(super) fn sliver_color(
    lines: &Scanlines<'_>,
    samples: &[Sample],
    diff: &[f64; 3],
    outside: &[f64; 3],
    labels: &Labels<'_>,
    work: &mut Vec<f64>,
    picks: &mut Vec<[f64; 3]>,
) -> Option<[f64; 3]> {
    let dd = dot3(diff, diff);
    if dd < 1e-9 {
        return None;
    }
    // The other faces' colours and the 2×2 normal matrices of the mixtures
    // (one per other colour, in a fixed array: this runs on every edge).
    let mut others = [([0.0; 3], 0.0, 0.0, 0.0); 6];
    let mut n_others = 0;
    for (i, col) in labels.colors.iter().enumerate() {
        if i + 1 == usize::from(labels.face) {
            continue;
        }
        let p = sub3(&col.map(f64::from), outside);
        let (pp, dp) = (dot3(&p, &p), dot3(diff, &p));
        let det = dd * pp - dp * dp;
        if det > 1e-6 * dd * pp {
            others[n_others] = (p, pp, dp, det);
            n_others += 1;
        }
    }
    let others = &others[..n_others];
    picks.clear();
    let mut scanlines = 0usize;
    for smp in samples
        .iter()
        .filter(|s| s.neighbour == 0 || s.neighbour == NEIGHBOUR_UNKNOWN)
    {
        scanlines += 1;
        let mut best: Option<(f64, [f64; 3])> = None;
        let (base, stride) = lines.strip(smp.major, smp.centre);
        for o in 0..=smp.w_out {
            let c = sub3(&lines.px_at(base + o * stride), outside);
            let cd = dot3(&c, diff);
            // The part of `c` orthogonal to this face's colour is the same
            // whatever share of this face a mixture removes, so the residual
            // test comes first: it rejects the background and this face's own
            // fringe, most of the window, before the per-colour solves.
            let along = cd / dd;
            let r = [
                c[0] - along * diff[0],
                c[1] - along * diff[1],
                c[2] - along * diff[2],
            ];
            if dot3(&r, &r) < SLIVER_RESIDUAL * SLIVER_RESIDUAL {
                continue;
            }
            for (p, pp, dp, det) in others {
                let cp = dot3(&c, p);
                let a = (cd * pp - cp * dp) / det;
                let b = (cp * dd - cd * dp) / det;
                if b < SLIVER_MIN_SHARE
                    || a > SLIVER_MAX_FACE_SHARE
                    || best.is_some_and(|x| b <= x.0)
                {
                    continue;
                }
                let fit = [
                    c[0] - a * diff[0] - b * p[0],
                    c[1] - a * diff[1] - b * p[1],
                    c[2] - a * diff[2] - b * p[2],
                ];
                if dot3(&fit, &fit) > MIX_RGB_MARGIN * MIX_RGB_MARGIN {
                    continue;
                }
                let a = max(a, 0.0);
                let own = [c[0] - a * diff[0], c[1] - a * diff[1], c[2] - a * diff[2]];
                best = Some((b, own));
            }
        }
        if let Some((_, c)) = best {
            picks.push(c);
        }
    }
    if picks.len() < SLIVER_MIN_SCANLINES
        || (picks.len() as f64) < SLIVER_MIN_FRACTION * scanlines as f64
    {
        return None;
    }
    Some(std::array::from_fn(|ch| {
        work.clear();
        work.extend(picks.iter().map(|p| p[ch]));
        median(work)
    }))
}
