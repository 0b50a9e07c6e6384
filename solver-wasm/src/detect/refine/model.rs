//! How an edge's pixel colours are read as inside-membership: against black
//! (luma, or the colour orthogonal to a sliver of another face) and against
//! another face (the colour orthogonal to that face's).

use super::scanline::{Sample, Scanlines};
use super::sliver::sliver_color;
use super::{dot3, median_level, sub3, Labels, LUMA};
use crate::math::max;

/// How far (RGB levels) a window pixel may lie from the segment between the two
/// levels; chroma subsampling smears colour by a few tens of levels.
pub(super) const MIX_RGB_MARGIN: f64 = 90.0;

/// How pixel colours across one edge are read as inside-membership.
pub(super) struct EdgeModel {
    /// Linear functional applied to RGB.
    pub functional: [f64; 3],
    /// Its value outside the face.
    pub offset: f64,
    /// Its value inside minus outside.
    pub scale: f64,
    /// Colours (relative to `origin`) whose non-negative mixtures the edge may show.
    pub basis: [[f64; 3]; 2],
    pub origin: [f64; 3],
    /// Whether windows stop at a second region beyond the edge.
    pub truncate: bool,
    /// The basis's Gram matrix terms, fixed per model: [`EdgeModel::explains`]
    /// runs on every window pixel.
    gram: Gram,
}

/// `a·a`, `b·b`, `a·b` of the basis `[a, b]`, and the reciprocals of the
/// floored values that [`EdgeModel::explains`] would divide by: it runs on
/// every window pixel, and a multiplication is several times quicker than a
/// division (the mixture weights differ in the last bit at most, and only
/// their residual's comparison with the margin is used).
struct Gram {
    aa: f64,
    bb: f64,
    ab: f64,
    /// 1 / `aa` floored at 1e-9 (one basis colour).
    inv_aa: f64,
    /// 1 / the determinant floored at 1e-9 (two basis colours).
    inv_det: f64,
}

impl EdgeModel {
    /// A model of `functional` (`offset` outside, `offset + scale` inside)
    /// whose pixels are mixtures of the `basis` colours relative to `origin`.
    pub fn new(
        functional: [f64; 3],
        offset: f64,
        scale: f64,
        basis: [[f64; 3]; 2],
        origin: [f64; 3],
        truncate: bool,
    ) -> Self {
        let [a, b] = basis;
        let (aa, bb, ab) = (dot3(&a, &a), dot3(&b, &b), dot3(&a, &b));
        EdgeModel {
            functional,
            offset,
            scale,
            basis,
            origin,
            truncate,
            gram: Gram {
                aa,
                bb,
                ab,
                inv_aa: 1.0 / max(aa, 1e-9),
                inv_det: 1.0 / max(aa * bb - ab * ab, 1e-9),
            },
        }
    }

    /// Whether `c` is close to a mixture the model allows. Inlined natively:
    /// it runs on every window pixel, and out of line it cost 8% more of
    /// refinement's instructions (in wasm inlining it made refinement slower
    /// in Node, so the compiler decides there).
    #[cfg_attr(not(target_arch = "wasm32"), inline(always))]
    pub fn explains(&self, c: &[f64; 3]) -> bool {
        let d = sub3(c, &self.origin);
        // Least squares in the span of the (one or two) basis colours.
        let [a, b] = self.basis;
        let Gram {
            aa,
            bb,
            ab,
            inv_aa,
            inv_det,
        } = self.gram;
        let da = dot3(&d, &a);
        if bb < 1e-9 {
            // One basis colour (a face against black): the second's terms
            // are zeros.
            let x = (da * inv_aa).clamp(-0.2, 1.2);
            let r = [d[0] - x * a[0], d[1] - x * a[1], d[2] - x * a[2]];
            return dot3(&r, &r) < MIX_RGB_MARGIN * MIX_RGB_MARGIN;
        }
        let db = dot3(&d, &b);
        let x = ((da * bb - db * ab) * inv_det).clamp(-0.2, 1.2);
        let y = ((db * aa - da * ab) * inv_det).clamp(-0.2, 1.2);
        let r = [
            d[0] - x * a[0] - y * b[0],
            d[1] - x * a[1] - y * b[1],
            d[2] - x * a[2] - y * b[2],
        ];
        dot3(&r, &r) < MIX_RGB_MARGIN * MIX_RGB_MARGIN
    }
}

/// The models of a silhouette edge (this face's levels `inside` against the
/// background's `outside`): luma, and the model past a sliver of another face
/// when [`sliver_color`] finds one.
pub(super) fn silhouette_models(
    lines: &Scanlines<'_>,
    samples: &[Sample],
    inside: &[f64; 3],
    outside: &[f64; 3],
    labels: &Labels<'_>,
    work: &mut Vec<f64>,
    picks: &mut Vec<[f64; 3]>,
) -> (EdgeModel, Option<EdgeModel>) {
    // Face against black: luma, which keeps full resolution in yuv420p
    // video; the window stops short of any third region.
    let diff = sub3(inside, outside);
    let functional = if dot3(&LUMA, &diff).abs() >= 25.0 {
        LUMA
    } else {
        diff
    };
    let luma = EdgeModel::new(
        functional,
        dot3(&functional, outside),
        dot3(&functional, &diff),
        [diff, [0.0; 3]],
        *outside,
        true,
    );
    let mut sliver_model = None;
    if let Some(cs) = sliver_color(lines, samples, &diff, outside, labels, work, picks) {
        // A neighbouring face seen edge-on, too thin to be labelled,
        // lies between this face and the background along part of the
        // edge. Luma would count its pixels as this face's (a yellow
        // or cyan sliver is brighter than a red or blue face), putting
        // the edge on the sliver's far side, px too far out: the
        // functional orthogonal to the sliver's colour reads 0 on both
        // it and the background, as for a labelled neighbour.
        let k_s = dot3(&diff, &cs) / max(dot3(&cs, &cs), 1e-9);
        let perp = [
            diff[0] - k_s * cs[0],
            diff[1] - k_s * cs[1],
            diff[2] - k_s * cs[2],
        ];
        let m = EdgeModel::new(
            perp,
            dot3(&perp, outside),
            dot3(&perp, &diff),
            [diff, cs],
            *outside,
            true,
        );
        if m.scale.abs() >= 10.0 {
            sliver_model = Some(m);
        }
    }
    (luma, sliver_model)
}

/// The model of an edge between this face (levels `inside`) and the face
/// labelled `neighbour`, whose own colour it measures (setting each sample's
/// `neighbour_color`).
///
/// The functional orthogonal to the neighbour's colour reads 1 on this face
/// and 0 on both the neighbour and black, so a thin neighbour with black
/// beyond it (a sliver seen edge-on) does not bias the area sum and the
/// window can run across it. That needs the neighbour's own colour: blur
/// mixes this face into a thin neighbour's pixels, and a neighbour colour
/// with some of this face in it makes the functional read negative across
/// the neighbour, pulling the edge inwards. Mixing with black only scales a
/// colour, so per scanline the neighbour pixel farthest in direction from
/// this face's colour is the least mixed one.
pub(super) fn face_model(
    lines: &Scanlines<'_>,
    labels: &Labels<'_>,
    samples: &mut [Sample],
    inside: &[f64; 3],
    neighbour: u8,
    window: usize,
    work: &mut Vec<u16>,
) -> EdgeModel {
    let (mx, dims) = (lines.mx, lines.dims);
    let in_norm = max(dot3(inside, inside).sqrt(), 1e-9);
    for smp in samples.iter_mut().filter(|s| s.neighbour == neighbour) {
        let mut best = f64::INFINITY;
        let (base, stride) = lines.strip(smp.major, smp.centre);
        for o in 1..=window as isize + 2 {
            let m = smp.centre - lines.s_in as isize * o;
            if m < 0 || m >= dims[mx] {
                break;
            }
            let at = base + o * stride;
            if labels.map[at as usize].min(6) != neighbour {
                continue;
            }
            let c = lines.px_at(at);
            let cos = dot3(&c, inside) / (max(dot3(&c, &c).sqrt(), 1e-9) * in_norm);
            if cos < best {
                best = cos;
                smp.neighbour_color = c;
            }
        }
    }
    let cn: [f64; 3] = std::array::from_fn(|c| {
        let colors = samples
            .iter()
            .filter(|s| s.neighbour == neighbour)
            .map(|s| s.neighbour_color[c]);
        median_level(colors, work)
    });
    let cn2 = max(dot3(&cn, &cn), 1e-9);
    let k_n = dot3(inside, &cn) / cn2;
    let perp = [
        inside[0] - k_n * cn[0],
        inside[1] - k_n * cn[1],
        inside[2] - k_n * cn[2],
    ];
    EdgeModel::new(
        perp,
        0.0,
        dot3(&perp, inside),
        [*inside, cn],
        [0.0; 3],
        false,
    )
}
