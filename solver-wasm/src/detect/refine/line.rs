//! The robust line through a scanline's edge points.

use crate::math::max;

/// Reusable buffers of [`robust_line`]: the weights, the residuals and a copy
/// of them to take the median of.
#[derive(Debug, Default, Clone)]
pub(super) struct LineWork {
    weights: Vec<f64>,
    res: Vec<f64>,
    /// The residuals' bits: residuals are absolute values, and non-negative
    /// floats order as their bits do, so the median is selected on integers
    /// (faster than comparing floats, the same value).
    sorted: Vec<u64>,
}

/// Huber-weighted least squares fit of `minor = c0 + c1 * major`; returns
/// `(c0, c1, robust rms)`.
pub(super) fn robust_line(pts: &[(f64, f64)], work: &mut LineWork) -> Option<(f64, f64, f64)> {
    let LineWork {
        weights: work,
        res,
        sorted,
    } = work;
    let n = pts.len();
    let mean_x = pts.iter().map(|p| p.0).sum::<f64>() / n as f64;
    work.clear();
    work.resize(n, 1.0);
    let mut c = (0.0, 0.0);
    for iter in 0..5 {
        let (mut sw, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (p, &wt) in pts.iter().zip(work.iter()) {
            let x = p.0 - mean_x;
            sw += wt;
            sx += wt * x;
            sy += wt * p.1;
            sxx += wt * x * x;
            sxy += wt * x * p.1;
        }
        let det = sw * sxx - sx * sx;
        if det.abs() < 1e-12 || sw < 1e-9 {
            return None;
        }
        let c1 = (sw * sxy - sx * sy) / det;
        let c0 = (sy - c1 * sx) / sw;
        c = (c0, c1);
        if iter == 4 {
            break;
        }
        // Huber weights with a scale floor: edge points scatter ~0.1 px on
        // clean renders, far more where another edge or noise intrudes.
        res.clear();
        res.extend(pts.iter().map(|p| (p.1 - (c0 + c1 * (p.0 - mean_x))).abs()));
        sorted.clear();
        sorted.extend(res.iter().map(|r| r.to_bits()));
        let mid = sorted.len() / 2;
        let mad = f64::from_bits(*sorted.select_nth_unstable(mid).1) * 1.4826;
        let delta = max(1.5 * mad, 0.15);
        let mut changed = false;
        for (wt, r) in work.iter_mut().zip(res.iter_mut()) {
            let w = if *r <= delta { 1.0 } else { delta / *r };
            changed |= w.to_bits() != wt.to_bits();
            *wt = w;
        }
        // The same weights give the same line again, and so on to the last
        // iteration: the fit has converged (on clean edges, at once).
        if !changed {
            break;
        }
    }
    let (c0, c1) = c;
    let (mut num, mut den) = (0.0, 0.0);
    for (p, &wt) in pts.iter().zip(work.iter()) {
        let r = p.1 - (c0 + c1 * (p.0 - mean_x));
        num += wt * r * r;
        den += wt;
    }
    Some((c0 - c1 * mean_x, c1, (num / max(den, 1e-12)).sqrt()))
}
