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
    let mut a = DMatrix::<f64>::zeros(2 * n, 9);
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
    let (sv, v) = dlt_svd(&a)?;
    let mut order: Vec<usize> = (0..sv.len()).collect();
    order.sort_by(|&i, &j| sv[i].total_cmp(&sv[j]));
    let (smallest, second, largest) = (order[0], order[1], order[sv.len() - 1]);
    // A second (near-)zero singular value means a family of homographies fits:
    // collinear or coincident points.
    if sv[second].is_nan() || sv[second] <= 1e-10 * sv[largest] {
        return None;
    }
    let h = v[smallest];
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let t_src = Matrix3::new(ss, 0.0, -ss * cs.x, 0.0, ss, -ss * cs.y, 0.0, 0.0, 1.0);
    let t_dst_inv = Matrix3::new(1.0 / sd, 0.0, cd.x, 0.0, 1.0 / sd, cd.y, 0.0, 0.0, 1.0);
    let hm = t_dst_inv * hn * t_src;
    hm.iter().all(|v| v.is_finite()).then_some(hm)
}

/// Singular values and right singular vectors of a DLT system `a`
/// (`rows × 9`), by [`jacobi_svd`]: on `a` itself for up to four points
/// (padded to 8 rows), else on the `9 × 9` triangle of its QR decomposition,
/// which has the same singular values and right singular vectors.
fn dlt_svd(a: &DMatrix<f64>) -> Option<([f64; 9], [[f64; 9]; 9])> {
    if a.nrows() <= 8 {
        let cols: [[f64; 8]; 9] = std::array::from_fn(|j| {
            std::array::from_fn(|i| if i < a.nrows() { a[(i, j)] } else { 0.0 })
        });
        jacobi_svd(cols)
    } else {
        let r = a.clone().qr().r();
        let cols: [[f64; 9]; 9] = std::array::from_fn(|j| std::array::from_fn(|i| r[(i, j)]));
        jacobi_svd(cols)
    }
}

/// Sweeps of [`jacobi_svd`] after which it gives up; DLT systems take 7 to
/// 9 (the last finding nothing to rotate).
const JACOBI_MAX_SWEEPS: usize = 60;

/// Singular values and right singular vectors (`V[j]` is column `j` of `V`)
/// of the `M × N` matrix whose columns are `a`, by one-sided Jacobi
/// (Hestenes): pairs of columns are rotated until all are orthogonal; the
/// column norms are then the singular values and the accumulated rotations
/// `V`. Unsorted; `None` for non-finite input or no convergence.
///
/// Why not nalgebra's SVD: its 2×2 steps call `f64::hypot`, whose last bit
/// differs between targets (glibc natively, musl's port on wasm32), so the
/// command line's and the page's homographies, and then their tracks, would
/// differ. This uses only `+ − × ÷ sqrt`, the same bits everywhere, and it
/// is as accurate (one-sided Jacobi has high relative accuracy).
fn jacobi_svd<const M: usize, const N: usize>(
    mut a: [[f64; M]; N],
) -> Option<([f64; N], [[f64; N]; N])> {
    if !a.iter().flatten().all(|x| x.is_finite()) {
        return None;
    }
    let mut v = [[0.0; N]; N];
    for (j, col) in v.iter_mut().enumerate() {
        col[j] = 1.0;
    }
    // Columns count as orthogonal when their cosine is below M ε (the
    // rounding of an M-term inner product: a tighter test can cycle), and as
    // zero when their norm is below 10⁻³ ε ‖A‖: rank-deficient columns (the
    // null column of four points' 8 × 9 system) otherwise shrink towards
    // underflow without ever passing the cosine test. The latter is far below
    // the decomposition's rounding, so that the null vector is as accurate as
    // nalgebra's.
    let tol = M.max(1) as f64 * f64::EPSILON;
    let norm2: f64 = a.iter().map(|c| dots(c, c).0).sum();
    let negligible = (1e-3 * f64::EPSILON).powi(2) * norm2;
    for _ in 0..JACOBI_MAX_SWEEPS {
        let mut rotated = false;
        for p in 0..N {
            for q in p + 1..N {
                let (alpha, beta, gamma) = dots(&a[p], &a[q]);
                if alpha.min(beta) <= negligible || gamma.abs() <= tol * (alpha * beta).sqrt() {
                    continue;
                }
                rotated = true;
                // The rotation that zeroes the pair's inner product: t = tan θ
                // is the smaller root of t² + 2ζt − 1 = 0.
                let zeta = (beta - alpha) / (2.0 * gamma);
                let t = zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt());
                let c = 1.0 / (1.0 + t * t).sqrt();
                let s = c * t;
                rotate(&mut a, p, q, c, s);
                rotate(&mut v, p, q, c, s);
            }
        }
        if !rotated {
            return Some((std::array::from_fn(|j| dots(&a[j], &a[j]).0.sqrt()), v));
        }
    }
    None
}

/// `(x·x, y·y, x·y)`, each summed in four interleaved partial sums (short
/// dependency chains; a fixed order, so the same bits everywhere).
#[inline]
fn dots<const M: usize>(x: &[f64; M], y: &[f64; M]) -> (f64, f64, f64) {
    let (mut xx, mut yy, mut xy) = ([0.0; 4], [0.0; 4], [0.0; 4]);
    for i in 0..M {
        xx[i % 4] += x[i] * x[i];
        yy[i % 4] += y[i] * y[i];
        xy[i % 4] += x[i] * y[i];
    }
    let sum = |s: [f64; 4]| (s[0] + s[1]) + (s[2] + s[3]);
    (sum(xx), sum(yy), sum(xy))
}

/// Columns `(p, q) ← (c p − s q, s p + c q)`.
#[inline]
fn rotate<const M: usize, const N: usize>(
    m: &mut [[f64; M]; N],
    p: usize,
    q: usize,
    c: f64,
    s: f64,
) {
    let (x, y) = (m[p], m[q]);
    for i in 0..M {
        m[p][i] = c * x[i] - s * y[i];
        m[q][i] = s * x[i] + c * y[i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// `v` is orthogonal and `a v` has orthogonal columns of norms `sv`: a
    /// singular value decomposition.
    fn assert_svd(a: &DMatrix<f64>, sv: &[f64], v: &DMatrix<f64>) {
        let n = a.ncols();
        let scale = a.norm().max(1e-300);
        assert!((v.transpose() * v - DMatrix::identity(n, n)).norm() < 1e-13);
        let av = a * v;
        for (j, &s) in sv.iter().enumerate().take(n) {
            assert!((av.column(j).norm() - s).abs() < 1e-13 * scale);
            for k in j + 1..n {
                assert!(av.column(j).dot(&av.column(k)).abs() < 1e-13 * scale * scale);
            }
        }
    }

    /// [`jacobi_svd`] of an `M × N` matrix of `seed` values times `scale`
    /// against nalgebra's singular values.
    fn check_jacobi<const M: usize, const N: usize>(seed: &[f64], scale: f64) {
        let a = DMatrix::from_fn(M, N, |i, j| seed[i * N + j] * scale);
        let cols: [[f64; M]; N] = std::array::from_fn(|j| std::array::from_fn(|i| a[(i, j)]));
        let (sv, v) = jacobi_svd(cols).unwrap();
        let v = DMatrix::from_fn(N, N, |i, j| v[j][i]);
        assert_svd(&a, &sv, &v);
        // nalgebra gives min(M, N) values; the rest of ours are 0.
        let ours = sorted(sv);
        let theirs = sorted(a.svd(false, false).singular_values.iter().copied());
        let top = ours[N - 1];
        for (x, y) in ours.iter().rev().zip(theirs.iter().rev()) {
            assert!((x - y).abs() <= 1e-13 * top, "{ours:?} vs {theirs:?}");
        }
        for x in &ours[..N - theirs.len()] {
            assert!(x.abs() <= 1e-13 * top, "{ours:?}");
        }
    }

    fn sorted(v: impl IntoIterator<Item = f64>) -> Vec<f64> {
        let mut v: Vec<f64> = v.into_iter().collect();
        v.sort_by(f64::total_cmp);
        v
    }

    /// `n` points of the square [−1, 1]² and their images under a random
    /// homography near a camera's view of a plane.
    fn dlt_points() -> impl Strategy<Value = (Vec<Vector2<f64>>, Vec<Vector2<f64>>)> {
        (
            prop::collection::vec((-1.0..1.0f64, -1.0..1.0f64), 4..9),
            prop::array::uniform9(-0.3..0.3f64),
        )
            .prop_map(|(pts, d)| {
                let h = Matrix3::new(
                    1.0 + d[0],
                    d[1],
                    d[2],
                    d[3],
                    1.0 + d[4],
                    d[5],
                    d[6],
                    d[7],
                    2.0 + d[8],
                );
                let src: Vec<Vector2<f64>> = pts.iter().map(|&(x, y)| Vector2::new(x, y)).collect();
                let dst = src
                    .iter()
                    .map(|p| {
                        let q = h * p.push(1.0);
                        q.xy() / q.z
                    })
                    .collect();
                (src, dst)
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]

        #[test]
        fn jacobi_svd_is_an_svd_with_nalgebras_singular_values(
            seed in prop::collection::vec(-1.0..1.0f64, 144),
            scale_exp in -20i32..20,
        ) {
            let scale = 10f64.powi(scale_exp);
            // The DLT shapes, square, wide (rank-deficient) and tall ones.
            check_jacobi::<8, 9>(&seed, scale);
            check_jacobi::<9, 9>(&seed, scale);
            check_jacobi::<1, 1>(&seed, scale);
            check_jacobi::<2, 3>(&seed, scale);
            check_jacobi::<3, 7>(&seed, scale);
            check_jacobi::<12, 5>(&seed, scale);
        }

        #[test]
        fn homography_matches_nalgebras_svd((src, dst) in dlt_points()) {
            let h = homography_dlt(&src, &dst).unwrap();
            let h = h / h[(2, 2)];
            // The null vector of the same system by nalgebra's SVD.
            let (cs, ss) = hartley(&src).unwrap();
            let (cd, sd) = hartley(&dst).unwrap();
            let mut a = DMatrix::<f64>::zeros((2 * src.len()).max(9), 9);
            for (i, (s, d)) in src.iter().zip(&dst).enumerate() {
                let (x, y) = ((s.x - cs.x) * ss, (s.y - cs.y) * ss);
                let (u, v) = ((d.x - cd.x) * sd, (d.y - cd.y) * sd);
                let r0 = [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v];
                let r1 = [x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u];
                for j in 0..9 {
                    a[(2 * i, j)] = r0[j];
                    a[(2 * i + 1, j)] = r1[j];
                }
            }
            let svd = a.svd(false, true);
            let k = svd.singular_values.imin();
            let hn = svd.v_t.unwrap().row(k).transpose();
            let t_src = Matrix3::new(ss, 0.0, -ss * cs.x, 0.0, ss, -ss * cs.y, 0.0, 0.0, 1.0);
            let t_dst_inv = Matrix3::new(1.0 / sd, 0.0, cd.x, 0.0, 1.0 / sd, cd.y, 0.0, 0.0, 1.0);
            let hm = Matrix3::from_row_slice(hn.as_slice());
            let theirs = t_dst_inv * hm * t_src;
            let theirs = theirs / theirs[(2, 2)];
            let err = |h: &Matrix3<f64>| {
                src.iter()
                    .zip(&dst)
                    .map(|(s, d)| {
                        let q = h * s.push(1.0);
                        (q.xy() / q.z - d).norm()
                    })
                    .fold(0.0, f64::max)
            };
            // Exact to rounding (nalgebra's: the same to within 3×, either
            // way), and the same homography up to the rounding that badly
            // spread points amplify.
            prop_assert!(err(&h) < 1e-14, "{} (nalgebra {})", err(&h), err(&theirs));
            prop_assert!((h - theirs).norm() < 1e-7 * h.norm(), "{h} vs {theirs}");

        }
    }

    #[test]
    fn jacobi_svd_refuses_non_finite_input() {
        let mut a = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        a[1][2] = f64::NAN;
        assert!(jacobi_svd(a).is_none());
    }

    #[test]
    fn degenerate_points_have_no_homography() {
        // Collinear source points: a family of homographies fits.
        let src: Vec<Vector2<f64>> = (0..4).map(|i| Vector2::new(f64::from(i), 0.0)).collect();
        let dst: Vec<Vector2<f64>> = (0..4)
            .map(|i| Vector2::new(f64::from(i), f64::from(i * i)))
            .collect();
        assert!(homography_dlt(&src, &dst).is_none());
    }
}
