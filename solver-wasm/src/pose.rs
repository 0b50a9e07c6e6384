//! Rigid poses and the SO(3)/SE(3) maps the tracker and the optimisers need,
//! with the SO(3) residuals of the smoothness priors and their Jacobians.
//!
//! A [`Pose`] maps cube coordinates to camera coordinates: `X_cam = R * X_cube + t`.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::math;

/// A rigid transform `X_cam = r * X_cube + t`; `r` is a proper rotation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Rotation (det +1).
    pub r: Matrix3<f64>,
    /// Translation, scene units (the cube's units).
    pub t: Vector3<f64>,
}

impl Default for Pose {
    fn default() -> Self {
        Pose::identity()
    }
}

/// Skew-symmetric matrix of `w`, so that `skew(w) * v = w × v`.
#[inline]
pub fn skew(w: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// Rotation matrix of the axis-angle vector `w` (radians), Rodrigues' formula
/// with a Taylor expansion near zero.
pub fn so3_exp(w: &Vector3<f64>) -> Matrix3<f64> {
    let th2 = w.norm_squared();
    let th = th2.sqrt();
    let (a, b) = if th < 1e-4 {
        (1.0 - th2 / 6.0, 0.5 - th2 / 24.0)
    } else {
        (math::sin(th) / th, (1.0 - math::cos(th)) / th2)
    };
    let k = skew(w);
    Matrix3::identity() + k * a + k * k * b
}

/// Axis-angle vector (radians, angle in [0, π]) of a rotation matrix. Stable near
/// 0 and near π (goes through a unit quaternion).
pub fn so3_log(r: &Matrix3<f64>) -> Vector3<f64> {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    let (w, v) = (q.w, q.imag());
    // q and -q are the same rotation; take w >= 0 so the angle is in [0, π].
    let (w, v) = if w < 0.0 { (-w, -v) } else { (w, v) };
    let s = v.norm();
    if s < 1e-12 {
        return v * 2.0;
    }
    let angle = 2.0 * math::atan2(s, w);
    v * (angle / s)
}

/// Geodesic angle between two rotations, radians.
pub fn rotation_angle(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    so3_log(&(a * b.transpose())).norm()
}

/// Coefficient of `[φ]×²` in the inverse left Jacobian,
/// `1/θ² − (1 + cos θ) / (2 θ sin θ)`, with its series near 0 where the closed
/// form cancels catastrophically.
fn jinv_coefficient(theta: f64) -> f64 {
    if theta < 1e-2 {
        let t2 = theta * theta;
        1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0
    } else {
        1.0 / (theta * theta) - (1.0 + math::cos(theta)) / (2.0 * theta * math::sin(theta))
    }
}

/// Inverse left Jacobian of SO(3) at the axis-angle vector `phi` (radians):
/// `log(exp(δ) exp(φ)) ≈ φ + J_l⁻¹(φ) δ` for a small left increment `δ`.
/// Defined for `|φ| < 2π`; the smoothing uses it for inter-frame rotations,
/// far below π.
pub(crate) fn so3_left_jacobian_inv(phi: &Vector3<f64>) -> Matrix3<f64> {
    let k = skew(phi);
    Matrix3::identity() - k * 0.5 + k * k * jinv_coefficient(phi.norm())
}

/// Inverse right Jacobian of SO(3): `log(exp(φ) exp(δ)) ≈ φ + J_r⁻¹(φ) δ`.
/// Equal to `J_l⁻¹(−φ) = J_l⁻¹(φ)ᵀ`.
pub(crate) fn so3_right_jacobian_inv(phi: &Vector3<f64>) -> Matrix3<f64> {
    so3_left_jacobian_inv(&(-phi))
}

/// Rotation smoothness residual `φ = log(R_next R_prevᵀ)` (axis-angle, radians)
/// and its Jacobians with respect to left perturbations of both rotations
/// (`R ← exp(w) R`, as in [`Pose::perturbed`]).
///
/// Perturbing `R_next` gives `exp(w) exp(φ)`, hence `∂φ/∂w_next = J_l⁻¹(φ)`;
/// perturbing `R_prev` gives `exp(φ) exp(−w)`, hence `∂φ/∂w_prev = −J_r⁻¹(φ)`.
pub(crate) fn rotation_step(
    r_prev: &Matrix3<f64>,
    r_next: &Matrix3<f64>,
) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
    let phi = so3_log(&(r_next * r_prev.transpose()));
    let j_next = so3_left_jacobian_inv(&phi);
    let j_prev = -so3_right_jacobian_inv(&phi);
    (phi, j_prev, j_next)
}

/// Rotation acceleration residual `a = φ₊ − φ₋` with `φ₋ = log(R_1 R_0ᵀ)`,
/// `φ₊ = log(R_2 R_1ᵀ)` (axis-angle, radians per frame²), and its Jacobians
/// with respect to left perturbations of `R_0`, `R_1`, `R_2`.
///
/// Chain rule on [`rotation_step`]: `R_0` enters `φ₋` only,
/// `∂a/∂w_0 = J_r⁻¹(φ₋)`; `R_2` enters `φ₊` only, `∂a/∂w_2 = J_l⁻¹(φ₊)`; `R_1`
/// is the earlier rotation of `φ₊` and the later of `φ₋`,
/// `∂a/∂w_1 = −J_r⁻¹(φ₊) − J_l⁻¹(φ₋)`.
///
/// The solver calls [`rotation_accel_from_steps`] with the steps it already
/// has; this form is what the tests check against finite differences.
#[cfg(test)]
pub(crate) fn rotation_accel(
    r0: &Matrix3<f64>,
    r1: &Matrix3<f64>,
    r2: &Matrix3<f64>,
) -> (Vector3<f64>, [Matrix3<f64>; 3]) {
    rotation_accel_from_steps(&rotation_step(r0, r1), &rotation_step(r1, r2))
}

/// [`rotation_accel`] from the two [`rotation_step`]s (earlier, later), which
/// the solver has at hand from the velocity terms.
pub(crate) fn rotation_accel_from_steps(
    (phi_m, jm_prev, jm_next): &(Vector3<f64>, Matrix3<f64>, Matrix3<f64>),
    (phi_p, jp_prev, jp_next): &(Vector3<f64>, Matrix3<f64>, Matrix3<f64>),
) -> (Vector3<f64>, [Matrix3<f64>; 3]) {
    (phi_p - phi_m, [-jm_prev, jp_prev - jm_next, *jp_next])
}

/// Nearest rotation (in the Frobenius sense) to an arbitrary 3x3 matrix.
pub fn orthonormalize(m: &Matrix3<f64>) -> Matrix3<f64> {
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
    let mut d = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    u * d * vt
}

impl Pose {
    /// The identity transform.
    pub fn identity() -> Self {
        Pose {
            r: Matrix3::identity(),
            t: Vector3::zeros(),
        }
    }

    /// Pose from a rotation and a translation.
    pub fn new(r: Matrix3<f64>, t: Vector3<f64>) -> Self {
        Pose { r, t }
    }

    /// Pose from an axis-angle rotation (radians) and a translation.
    pub fn from_axis_angle(w: Vector3<f64>, t: Vector3<f64>) -> Self {
        Pose { r: so3_exp(&w), t }
    }

    /// Pose from row-major rotation rows and a translation, as stored in files.
    pub fn from_rows(r: [[f64; 3]; 3], t: [f64; 3]) -> Self {
        Pose {
            r: Matrix3::from_row_slice(&[
                r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
            ]),
            t: Vector3::from(t),
        }
    }

    /// Rotation as row-major rows, as stored in files.
    pub fn rows(&self) -> [[f64; 3]; 3] {
        std::array::from_fn(|i| std::array::from_fn(|j| self.r[(i, j)]))
    }

    /// Applies the pose to a point.
    #[inline]
    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.r * p + self.t
    }

    /// `self ∘ other`: first `other`, then `self`.
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose {
            r: self.r * other.r,
            t: self.r * other.t + self.t,
        }
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Pose {
        let rt = self.r.transpose();
        Pose {
            r: rt,
            t: -(rt * self.t),
        }
    }

    /// Axis-angle vector of the rotation, radians.
    pub fn axis_angle(&self) -> Vector3<f64> {
        so3_log(&self.r)
    }

    /// Unit quaternion of the rotation as `(x, y, z, w)`, w >= 0.
    pub fn quaternion_xyzw(&self) -> [f64; 4] {
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(self.r));
        let s = if q.w < 0.0 { -1.0 } else { 1.0 };
        [s * q.i, s * q.j, s * q.k, s * q.w]
    }

    /// Left perturbation: `exp(w) R`, `t + dt`.
    pub fn perturbed(&self, w: &Vector3<f64>, dt: &Vector3<f64>) -> Pose {
        Pose {
            r: so3_exp(w) * self.r,
            t: self.t + dt,
        }
    }

    /// Whether all numbers are finite and the rotation is proper to `tol`.
    pub fn is_valid(&self, tol: f64) -> bool {
        self.r.iter().all(|x| x.is_finite())
            && self.t.iter().all(|x| x.is_finite())
            && (self.r * self.r.transpose() - Matrix3::identity()).norm() < tol
            && (self.r.determinant() - 1.0).abs() < tol
    }
}

/// Constant-velocity motion between consecutive frames: rotation increment as an
/// axis-angle vector (left, `R_next = exp(w) R`) and translation increment.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Velocity {
    /// Rotation increment per frame, radians (axis-angle, applied on the left).
    pub w: Vector3<f64>,
    /// Translation increment per frame, scene units.
    pub v: Vector3<f64>,
}

impl Velocity {
    /// The velocity that carries `prev` to `cur` in one frame.
    pub fn between(prev: &Pose, cur: &Pose) -> Velocity {
        Velocity {
            w: so3_log(&(cur.r * prev.r.transpose())),
            v: cur.t - prev.t,
        }
    }

    /// `pose` advanced by one frame.
    pub fn predict(&self, pose: &Pose) -> Pose {
        pose.perturbed(&self.w, &self.v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use proptest::test_runner::RngSeed;

    fn vec3() -> impl Strategy<Value = Vector3<f64>> {
        (-3.0..3.0f64, -3.0..3.0f64, -3.0..3.0f64).prop_map(|(a, b, c)| Vector3::new(a, b, c))
    }

    fn pose() -> impl Strategy<Value = Pose> {
        (vec3(), vec3()).prop_map(|(w, t)| Pose::from_axis_angle(w, t))
    }

    #[test]
    fn log_near_pi_and_zero() {
        for axis in [
            Vector3::x(),
            Vector3::y(),
            Vector3::new(1.0, 2.0, -0.5).normalize(),
        ] {
            for angle in [0.0, 1e-9, 1e-5, 0.3, 3.0, std::f64::consts::PI - 1e-7] {
                let w = axis * angle;
                let back = so3_log(&so3_exp(&w));
                assert!((back - w).norm() < 1e-7, "{w:?} -> {back:?}");
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, rng_seed: proptest::test_runner::RngSeed::Fixed(7), ..ProptestConfig::default() })]

        #[test]
        fn exp_is_a_rotation(w in vec3()) {
            let r = so3_exp(&w);
            prop_assert!(Pose::new(r, Vector3::zeros()).is_valid(1e-12));
        }

        #[test]
        fn exp_log_round_trip(w in vec3()) {
            prop_assume!(w.norm() < std::f64::consts::PI - 1e-6);
            prop_assert!((so3_log(&so3_exp(&w)) - w).norm() < 1e-9);
        }

        #[test]
        fn compose_with_inverse_is_identity(p in pose(), x in vec3()) {
            let id = p.compose(&p.inverse());
            prop_assert!((id.apply(&x) - x).norm() < 1e-9);
            prop_assert!((p.inverse().apply(&p.apply(&x)) - x).norm() < 1e-9);
        }

        #[test]
        fn compose_is_associative_and_acts_in_order(a in pose(), b in pose(), c in pose(), x in vec3()) {
            let l = a.compose(&b).compose(&c);
            let r = a.compose(&b.compose(&c));
            prop_assert!((l.apply(&x) - r.apply(&x)).norm() < 1e-9);
            prop_assert!((a.compose(&b).apply(&x) - a.apply(&b.apply(&x))).norm() < 1e-9);
        }

        #[test]
        fn velocity_reproduces_step(a in pose(), b in pose()) {
            let v = Velocity::between(&a, &b);
            let p = v.predict(&a);
            prop_assert!(rotation_angle(&p.r, &b.r) < 1e-9);
            prop_assert!((p.t - b.t).norm() < 1e-9);
        }

        #[test]
        fn quaternion_matches_rotation(p in pose()) {
            let [x, y, z, w] = p.quaternion_xyzw();
            let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
            prop_assert!((q.to_rotation_matrix().into_inner() - p.r).norm() < 1e-9);
        }

        #[test]
        fn orthonormalize_is_idempotent_on_rotations(p in pose()) {
            prop_assert!((orthonormalize(&p.r) - p.r).norm() < 1e-9);
        }
    }
    fn vec3_within(r: f64) -> impl Strategy<Value = Vector3<f64>> {
        (-r..r, -r..r, -r..r).prop_map(|(a, b, c)| Vector3::new(a, b, c))
    }

    /// Central differences of `f` along the three left-perturbation axes.
    fn numeric(f: impl Fn(&Vector3<f64>) -> Vector3<f64>) -> Matrix3<f64> {
        let h = 1e-6;
        let mut j = Matrix3::zeros();
        for a in 0..3 {
            let mut e = Vector3::zeros();
            e[a] = h;
            j.set_column(a, &((f(&e) - f(&(-e))) / (2.0 * h)));
        }
        j
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 256,
            rng_seed: RngSeed::Fixed(0x50_07),
            ..ProptestConfig::default()
        })]

        #[test]
        fn jacobian_inverses_linearise_log(phi in vec3_within(1.7), tiny in 0.0..1.0f64) {
            // Also probe the series branch near zero.
            for phi in [phi, phi * (tiny * 1e-3)] {
                prop_assume!(phi.norm() < 3.0);
                let r = so3_exp(&phi);
                let jl = numeric(|d| so3_log(&(so3_exp(d) * r)));
                let jr = numeric(|d| so3_log(&(r * so3_exp(d))));
                prop_assert!((so3_left_jacobian_inv(&phi) - jl).norm() < 1e-7);
                prop_assert!((so3_right_jacobian_inv(&phi) - jr).norm() < 1e-7);
            }
        }

        #[test]
        fn rotation_step_jacobians_match_central_differences(
            a in vec3_within(3.0), step in vec3_within(0.8),
        ) {
            let r_prev = so3_exp(&a);
            let r_next = so3_exp(&step) * r_prev;
            let (phi, j_prev, j_next) = rotation_step(&r_prev, &r_next);
            prop_assert!((phi - so3_log(&so3_exp(&step))).norm() < 1e-9);
            let np = numeric(|d| rotation_step(&(so3_exp(d) * r_prev), &r_next).0);
            let nn = numeric(|d| rotation_step(&r_prev, &(so3_exp(d) * r_next)).0);
            prop_assert!((j_prev - np).norm() < 1e-7, "{j_prev} vs {np}");
            prop_assert!((j_next - nn).norm() < 1e-7, "{j_next} vs {nn}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 256,
            rng_seed: RngSeed::Fixed(0xacce1),
            ..ProptestConfig::default()
        })]

        #[test]
        fn rotation_accel_jacobians_match_central_differences(
            a in vec3_within(3.0), s1 in vec3_within(0.8), s2 in vec3_within(0.8), tiny in 0.0..1.0f64,
        ) {
            // Also steps near zero (the series branch of J⁻¹) and equal steps
            // (zero acceleration).
            for (s1, s2) in [(s1, s2), (s1 * tiny * 1e-3, s2 * tiny * 1e-3), (s1, s1)] {
                let r0 = so3_exp(&a);
                let r1 = so3_exp(&s1) * r0;
                let r2 = so3_exp(&s2) * r1;
                let (acc, j) = rotation_accel(&r0, &r1, &r2);
                let want = so3_log(&so3_exp(&s2)) - so3_log(&so3_exp(&s1));
                prop_assert!((acc - want).norm() < 1e-9);
                let num = [
                    numeric(|d| rotation_accel(&(so3_exp(d) * r0), &r1, &r2).0),
                    numeric(|d| rotation_accel(&r0, &(so3_exp(d) * r1), &r2).0),
                    numeric(|d| rotation_accel(&r0, &r1, &(so3_exp(d) * r2)).0),
                ];
                for (i, (a, n)) in j.iter().zip(&num).enumerate() {
                    prop_assert!((a - n).norm() < 1e-7, "frame {i}: {a} vs {n}");
                }
            }
        }
    }

    #[test]
    fn coefficient_branches_agree() {
        let a = jinv_coefficient(1e-2 - 1e-12);
        let b = jinv_coefficient(1e-2 + 1e-12);
        assert!((a - b).abs() < 1e-12, "{a} {b}");
        assert!((jinv_coefficient(0.0) - 1.0 / 12.0).abs() < 1e-15);
    }
}
