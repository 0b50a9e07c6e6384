//! The normalised DLT homography that IPPE starts from.

use nalgebra::{DMatrix, Matrix2, Matrix3, Vector2};

/// Smallest/largest eigenvalue ratio of a point set's 2×2 scatter below which
/// the set counts as collinear (a width ratio of 1e-6).
const COLLINEAR_RATIO: f64 = 1e-12;

/// Hartley normalisation: centroid to the origin, mean distance to √2.
/// Returns `(centroid, scale)`, or `None` when the points coincide.
fn hartley(points: &[Vector2<f64>]) -> Option<(Vector2<f64>, f64)> {
    let n = points.len() as f64;
    let c = points.iter().sum::<Vector2<f64>>() / n;
    let mean_dist = points.iter().map(|p| (p - c).norm()).sum::<f64>() / n;
    if !(mean_dist.is_finite() && mean_dist > f64::MIN_POSITIVE * 1e3) {
        return None;
    }
    Some((c, std::f64::consts::SQRT_2 / mean_dist))
}

/// Whether the points span a plane region rather than a line or a point.
pub(super) fn spans_2d(points: &[Vector2<f64>], centroid: &Vector2<f64>) -> bool {
    let mut s = Matrix2::zeros();
    for p in points {
        let d = p - centroid;
        s += d * d.transpose();
    }
    let e = s.symmetric_eigenvalues();
    let (lo, hi) = (e.min(), e.max());
    hi > 0.0 && lo > COLLINEAR_RATIO * hi
}

/// Normalised DLT homography mapping `src` (plane coordinates) to `dst`
/// (normalised image coordinates), up to scale. Exact for four points in
/// general position. `None` when the solution is not unique.
pub(super) fn homography_dlt(src: &[Vector2<f64>], dst: &[Vector2<f64>]) -> Option<Matrix3<f64>> {
    let (cs, ss) = hartley(src)?;
    let (cd, sd) = hartley(dst)?;
    let n = src.len();
    // Four points give 8 equations; pad to 9 rows so that the SVD returns the
    // full right singular basis, null vector included.
    let rows = (2 * n).max(9);
    let mut a = DMatrix::<f64>::zeros(rows, 9);
    for (i, (s, d)) in src.iter().zip(dst).enumerate() {
        let (x, y) = ((s.x - cs.x) * ss, (s.y - cs.y) * ss);
        let (u, v) = ((d.x - cd.x) * sd, (d.y - cd.y) * sd);
        let r0 = 2 * i;
        let r1 = r0 + 1;
        for (j, val) in [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v]
            .into_iter()
            .enumerate()
        {
            a[(r0, j)] = val;
        }
        for (j, val) in [x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u]
            .into_iter()
            .enumerate()
        {
            a[(r1, j)] = val;
        }
    }
    let svd = a.try_svd(false, true, f64::EPSILON, 0)?;
    let v_t = svd.v_t?;
    let sv = &svd.singular_values;
    let mut order: Vec<usize> = (0..sv.len()).collect();
    order.sort_by(|&i, &j| sv[i].total_cmp(&sv[j]));
    let (smallest, second, largest) = (order[0], order[1], order[sv.len() - 1]);
    // A second (near-)zero singular value means a family of homographies fits:
    // collinear or coincident points.
    if sv[second].is_nan() || sv[second] <= 1e-10 * sv[largest] {
        return None;
    }
    let h = v_t.row(smallest);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let t_src = Matrix3::new(ss, 0.0, -ss * cs.x, 0.0, ss, -ss * cs.y, 0.0, 0.0, 1.0);
    let t_dst_inv = Matrix3::new(1.0 / sd, 0.0, cd.x, 0.0, 1.0 / sd, cd.y, 0.0, 0.0, 1.0);
    let hm = t_dst_inv * hn * t_src;
    hm.iter().all(|v| v.is_finite()).then_some(hm)
}
