//! 1-sigma uncertainties from an information matrix, as every optimiser
//! reports them.

use nalgebra::{Matrix3, Matrix6, SymmetricEigen};

/// Largest standard deviation of a 3×3 covariance block; infinite when it is
/// not finite, so that a singular problem reads as unknown, not as exact.
pub(crate) fn largest_sigma(m: Matrix3<f64>) -> f64 {
    let m = (m + m.transpose()) * 0.5;
    let v = SymmetricEigen::new(m).eigenvalues.max().max(0.0).sqrt();
    if v.is_finite() {
        v
    } else {
        f64::INFINITY
    }
}

/// Largest standard deviations (rotation in degrees, translation in scene
/// units) from the information matrix `a` and per-coordinate pixel noise `sigma`.
pub(super) fn uncertainties(a: &Matrix6<f64>, sigma: f64) -> (f64, f64) {
    let Some(inv) = a.cholesky().map(|c| c.inverse()) else {
        return (f64::INFINITY, f64::INFINITY);
    };
    let cov = inv * (sigma * sigma);
    let rot = largest_sigma(cov.fixed_view::<3, 3>(0, 0).into_owned()).to_degrees();
    let trans = largest_sigma(cov.fixed_view::<3, 3>(3, 3).into_owned());
    (rot, trans)
}
