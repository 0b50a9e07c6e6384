//! The projection model shared by PnP, the smoothing and the bundle
//! adjustment: a cube-frame point's pixel and its derivative with respect to a
//! left perturbation of the pose, and the reprojection RMS that every stage reports.

use nalgebra::{Matrix2x3, Matrix2x6, Vector2, Vector3};

use super::Correspondence;
use crate::camera::Intrinsics;
use crate::pose::{skew, Pose};

/// Whether a camera-frame depth is strictly in front of the camera; false for NaN.
#[inline]
pub(crate) fn in_front(z: f64) -> bool {
    z > 0.0
}

/// Projects the cube-frame point `x` under `pose` and `k`, with the Jacobian of
/// the pixel position with respect to a left perturbation of the pose.
///
/// Returns the pixel `(u, v)` and the 2×6 Jacobian `d(u, v) / d(w, dt)`, where
/// the perturbed pose is [`Pose::perturbed`]`(w, dt)` = `(exp(w) R, t + dt)`:
/// columns 0..3 are per radian of `w` (camera-frame axis-angle), columns 3..6
/// per scene unit of `dt`. Returns `None` when the point is at or behind the
/// camera (`z <= 0` in the camera frame) or the result is not finite.
#[inline]
pub fn project_with_jacobian(
    pose: &Pose,
    x: &Vector3<f64>,
    k: &Intrinsics,
) -> Option<(Vector2<f64>, Matrix2x6<f64>)> {
    let rx = pose.r * x;
    let p = rx + pose.t;
    if !in_front(p.z) {
        return None;
    }
    let iz = 1.0 / p.z;
    let (xn, yn) = (p.x * iz, p.y * iz);
    let uv = Vector2::new(k.fx * xn + k.cx, k.fy * yn + k.cy);
    let dproj = Matrix2x3::new(
        k.fx * iz,
        0.0,
        -k.fx * xn * iz,
        0.0,
        k.fy * iz,
        -k.fy * yn * iz,
    );
    // exp(w) R x ≈ R x + w × (R x) = R x − [R x]× w.
    let drot = dproj * (-skew(&rx));
    let mut jac = Matrix2x6::zeros();
    jac.fixed_view_mut::<2, 3>(0, 0).copy_from(&drot);
    jac.fixed_view_mut::<2, 3>(0, 3).copy_from(&dproj);
    if uv.iter().chain(jac.iter()).all(|v| v.is_finite()) {
        Some((uv, jac))
    } else {
        None
    }
}

/// RMS reprojection error (px; per point, Euclidean, unweighted) of `pose` over
/// the usable correspondences (finite, positive weight). Infinite when none is
/// usable or one lies at or behind the camera.
pub fn reprojection_rms(pose: &Pose, corr: &[Correspondence], k: &Intrinsics) -> f64 {
    let mut sum = 0.0;
    let mut n = 0usize;
    for c in corr.iter().filter(|c| c.usable()) {
        let p = pose.apply(&c.object);
        if !in_front(p.z) {
            return f64::INFINITY;
        }
        sum += (k.project(&p) - c.image).norm_squared();
        n += 1;
    }
    if n == 0 {
        return f64::INFINITY;
    }
    let rms = (sum / n as f64).sqrt();
    if rms.is_finite() {
        rms
    } else {
        f64::INFINITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pnp::fixtures::{setup, vec3};
    use nalgebra::Vector6;
    use proptest::prelude::*;
    use proptest::test_runner::RngSeed;

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 256,
            rng_seed: RngSeed::Fixed(0x5eed_0001),
            ..ProptestConfig::default()
        })]

        #[test]
        fn jacobian_matches_central_differences(
            w in vec3(3.0), t in vec3(1.0), z in 1.5..5.0f64, x in vec3(0.5),
        ) {
            let (k, _) = setup();
            let pose = Pose::from_axis_angle(w, Vector3::new(t.x, t.y, z));
            let (uv, jac) = project_with_jacobian(&pose, &x, &k).unwrap();
            prop_assert!((uv - k.project(&pose.apply(&x))).norm() < 1e-12);
            let h = 1e-6;
            for i in 0..6 {
                let mut d = Vector6::zeros();
                d[i] = h;
                let shift = |d: &Vector6<f64>| {
                    let p = pose.perturbed(&d.fixed_rows::<3>(0).into(), &d.fixed_rows::<3>(3).into());
                    k.project(&p.apply(&x))
                };
                let fd = (shift(&d) - shift(&-d)) / (2.0 * h);
                let col = jac.column(i);
                prop_assert!((fd - col).norm() < 1e-5 * (1.0 + col.norm()), "column {i}: fd {fd:?} vs {col:?}");
            }
        }
    }

    #[test]
    fn projection_rejects_points_at_or_behind_camera() {
        let (k, _) = setup();
        let pose = Pose::identity();
        assert!(project_with_jacobian(&pose, &Vector3::new(0.1, 0.0, 0.0), &k).is_none());
        assert!(project_with_jacobian(&pose, &Vector3::new(0.1, 0.0, -1.0), &k).is_none());
        assert!(project_with_jacobian(&pose, &Vector3::new(f64::NAN, 0.0, 1.0), &k).is_none());
        assert!(project_with_jacobian(&pose, &Vector3::new(0.0, 0.0, f64::NAN), &k).is_none());
        let (uv, _) = project_with_jacobian(&pose, &Vector3::new(0.0, 0.0, 1.0), &k).unwrap();
        assert!((uv - Vector2::new(k.cx, k.cy)).norm() < 1e-12);
    }
}
