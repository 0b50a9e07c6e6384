//! Levenberg–Marquardt refinement of one pose over all of a frame's
//! correspondences, with a robust loss and 1-sigma uncertainties.

use nalgebra::{Matrix6, Vector6};
use serde::{Deserialize, Serialize};

use super::projection::{in_front, project_with_jacobian, reprojection_rms};
use super::uncertainty::uncertainties;
use super::{Correspondence, RobustLoss};
use crate::camera::Intrinsics;
use crate::lm::{self, LeastSquares};
use crate::pose::Pose;

/// Settings of [`refine_pose`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LmOptions {
    /// Most damped linear solves (accepted and rejected steps together).
    pub max_iterations: usize,
    /// Loss on the reprojection error.
    pub loss: RobustLoss,
    /// Stop when a step is below this: radians for the rotation, and relative
    /// to `|t|` for the translation.
    pub step_tolerance: f64,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    pub cost_tolerance: f64,
    /// Initial damping relative to the diagonal of the normal equations.
    pub initial_damping: f64,
    /// Floor on the assumed pixel noise (1-sigma per coordinate, px) for the
    /// reported uncertainties, so that a perfect fit does not claim a perfect pose.
    pub min_pixel_sigma: f64,
}

impl Default for LmOptions {
    fn default() -> Self {
        LmOptions {
            max_iterations: 50,
            loss: RobustLoss::L2,
            step_tolerance: 1e-10,
            cost_tolerance: 1e-12,
            initial_damping: 1e-3,
            min_pixel_sigma: 0.1,
        }
    }
}

/// Outcome of [`refine_pose`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PnpResult {
    /// Refined pose, cube frame → camera.
    pub pose: Pose,
    /// RMS reprojection error over the used correspondences (per point,
    /// Euclidean, unweighted), px; infinite when it cannot be evaluated.
    pub rms_px: f64,
    /// Damped linear solves performed.
    pub iterations: usize,
    /// Whether a stopping criterion (small step or small cost change) was met,
    /// rather than the iteration limit or a failure.
    pub converged: bool,
    /// Largest 1-sigma rotation uncertainty (any axis, camera frame), degrees.
    pub rot_std_deg: f64,
    /// Largest 1-sigma translation uncertainty (any direction), scene units.
    pub trans_std: f64,
}

/// Normal equations of the (IRLS-weighted) problem at one pose.
struct Normal {
    /// Robust cost `Σ w ρ(e²)`, px².
    cost: f64,
    /// `Σ w ρ' e²`, px², for the noise estimate.
    weighted_sq: f64,
    /// `Σ w ρ' JᵀJ`.
    a: Matrix6<f64>,
    /// `Σ w ρ' Jᵀ r`.
    g: Vector6<f64>,
}

#[inline]
fn normal_equations(
    pose: &Pose,
    corr: &[Correspondence],
    k: &Intrinsics,
    loss: RobustLoss,
) -> Option<Normal> {
    let mut out = Normal {
        cost: 0.0,
        weighted_sq: 0.0,
        a: Matrix6::zeros(),
        g: Vector6::zeros(),
    };
    for c in corr {
        let (uv, j) = project_with_jacobian(pose, &c.object, k)?;
        let r = uv - c.image;
        let e2 = r.norm_squared();
        let (rho, w_irls) = loss.eval(e2);
        let w = c.weight * w_irls;
        out.cost += c.weight * rho;
        out.weighted_sq += w * e2;
        out.a += j.transpose() * j * w;
        out.g += j.transpose() * r * w;
    }
    out.cost.is_finite().then_some(out)
}

#[inline]
fn robust_cost(
    pose: &Pose,
    corr: &[Correspondence],
    k: &Intrinsics,
    loss: RobustLoss,
) -> Option<f64> {
    let mut cost = 0.0;
    for c in corr {
        let p = pose.apply(&c.object);
        if !in_front(p.z) {
            return None;
        }
        cost += c.weight * loss.eval((k.project(&p) - c.image).norm_squared()).0;
    }
    cost.is_finite().then_some(cost)
}

/// The pose problem of one frame, as [`lm::minimize`] sees it: the unknowns are
/// a left perturbation `(w, dt)` of the pose.
struct PoseProblem<'a> {
    corr: &'a [Correspondence],
    k: &'a Intrinsics,
    loss: RobustLoss,
}

impl LeastSquares for PoseProblem<'_> {
    type Params = Pose;
    type Normal = Normal;
    type Step = Vector6<f64>;
    type Diagonal = [f64; 6];

    #[inline]
    fn linearize(&self, pose: &Pose) -> Option<Normal> {
        normal_equations(pose, self.corr, self.k, self.loss)
    }

    #[inline]
    fn normal_cost(&self, normal: &Normal) -> f64 {
        normal.cost
    }

    #[inline]
    fn trial_cost(&self, pose: &Pose) -> Option<f64> {
        robust_cost(pose, self.corr, self.k, self.loss)
    }

    #[inline]
    fn diagonal(&self, normal: &Normal) -> [f64; 6] {
        std::array::from_fn(|i| normal.a[(i, i)])
    }

    #[inline]
    fn solve(&self, normal: &Normal, lambda: f64, d: &[f64]) -> Option<Vector6<f64>> {
        let mut damped = normal.a;
        for i in 0..6 {
            damped[(i, i)] += lambda * d[i];
        }
        Some(-damped.cholesky()?.solve(&normal.g))
    }

    #[inline]
    fn predicted_decrease(&self, normal: &Normal, h: &Vector6<f64>, lambda: f64, d: &[f64]) -> f64 {
        // The decrease of the quadratic model 2gᵀh + hᵀAh, with h solving the
        // damped system: λ hᵀDh − gᵀh.
        let d = Vector6::from_column_slice(d);
        h.dot(&(d.component_mul(h) * lambda)) - normal.g.dot(h)
    }

    #[inline]
    fn apply(&self, pose: &Pose, h: &Vector6<f64>) -> Pose {
        pose.perturbed(
            &h.fixed_rows::<3>(0).into_owned(),
            &h.fixed_rows::<3>(3).into_owned(),
        )
    }

    #[inline]
    fn apply_scaled(&self, pose: &Pose, h: &Vector6<f64>, alpha: f64) -> Option<Pose> {
        Some(self.apply(pose, &(h * alpha)))
    }

    #[inline]
    fn is_small(&self, pose: &Pose, h: &Vector6<f64>, tol: f64) -> bool {
        let w = h.fixed_rows::<3>(0).into_owned();
        let dt = h.fixed_rows::<3>(3).into_owned();
        w.norm() <= tol && dt.norm() <= tol * (pose.t.norm() + tol)
    }
}

/// Levenberg–Marquardt refinement of a pose over 2D–3D correspondences.
///
/// Minimises `Σ weight · ρ(|π(R X + t) − x|²)` (px²) over the six parameters of
/// a left perturbation `(w, dt)` as in [`Pose::perturbed`], with the analytic
/// Jacobian of [`project_with_jacobian`], Marquardt scaling of the damping and
/// Nielsen's damping updates. A robust loss (see [`RobustLoss`]) is handled by
/// iteratively reweighted least squares.
///
/// Correspondences with non-finite numbers or a non-positive weight are
/// skipped. With fewer than 3 usable ones, unusable intrinsics or options, an
/// invalid `init`, or a point at or behind the camera at `init`, the result is
/// `init` with `converged = false`, zero iterations and infinite uncertainties.
/// A trial step that moves a point behind the camera is rejected.
///
/// Uncertainties: covariance `σ² (JᵀWJ)⁻¹` at the solution, with the
/// per-coordinate noise `σ = max(sqrt(Σ w e² / (2n − 6)), min_pixel_sigma)`
/// (`σ = min_pixel_sigma` when n = 3).
pub fn refine_pose(
    corr: &[Correspondence],
    k: &Intrinsics,
    init: &Pose,
    opts: &LmOptions,
) -> PnpResult {
    let used: Vec<Correspondence> = corr.iter().copied().filter(|c| c.usable()).collect();
    let failed = |pose: &Pose| PnpResult {
        pose: *pose,
        rms_px: reprojection_rms(pose, &used, k),
        iterations: 0,
        converged: false,
        rot_std_deg: f64::INFINITY,
        trans_std: f64::INFINITY,
    };
    let opts_ok = opts.loss.is_valid()
        && opts.step_tolerance >= 0.0
        && opts.cost_tolerance >= 0.0
        && opts.initial_damping.is_finite()
        && opts.initial_damping > 0.0
        && opts.min_pixel_sigma.is_finite()
        && opts.min_pixel_sigma >= 0.0;
    if used.len() < 3 || k.validate().is_err() || !init.is_valid(1e-6) || !opts_ok {
        return failed(init);
    }
    let problem = PoseProblem {
        corr: &used,
        k,
        loss: opts.loss,
    };
    let Some(normal) = problem.linearize(init) else {
        return failed(init);
    };
    let settings = lm::Settings {
        max_iterations: opts.max_iterations,
        initial_damping: opts.initial_damping,
        step_tolerance: opts.step_tolerance,
        cost_tolerance: opts.cost_tolerance,
    };
    let min = lm::minimize(&problem, *init, normal, &settings);
    let (pose, normal) = (min.params, min.normal);

    let n = used.len();
    let dof = 2 * n as i64 - 6;
    let sigma_fit = if dof > 0 {
        (normal.weighted_sq / dof as f64).sqrt()
    } else {
        0.0
    };
    let sigma = sigma_fit.max(opts.min_pixel_sigma);
    let (rot_std_deg, trans_std) = uncertainties(&normal.a, sigma);
    PnpResult {
        pose,
        rms_px: reprojection_rms(&pose, &used, k),
        iterations: min.iterations,
        converged: min.converged,
        rot_std_deg,
        trans_std,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cube::Face;
    use crate::pnp::face_pose_candidates;
    use crate::pnp::fixtures::{
        canonical, face_correspondences, face_pixels, facing, pose_error, random_pose, setup,
        Gauss, VISIBLE,
    };
    use nalgebra::Vector2;
    use proptest::prelude::*;
    use proptest::test_runner::RngSeed;

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 256,
            rng_seed: RngSeed::Fixed(0x5eed_0001),
            ..ProptestConfig::default()
        })]

        #[test]
        fn lm_recovers_random_pose_from_all_visible_faces(pose in random_pose()) {
            let (k, cube) = setup();
            let faces: Vec<Face> = Face::ALL.into_iter().filter(|&f| facing(&pose, &cube, f) > 0.05).collect();
            let corr = face_correspondences(&pose, &cube, &faces, &k);
            // Start from IPPE on the most frontal face, as the tracker does.
            let front = *faces.iter().max_by(|a, b| facing(&pose, &cube, **a).total_cmp(&facing(&pose, &cube, **b))).unwrap();
            let init = face_pose_candidates(&cube, front, &face_pixels(&pose, &cube, front, &k), &k)[0].0;
            let res = refine_pose(&corr, &k, &init, &LmOptions::default());
            let (er, et) = pose_error(&res.pose, &pose);
            prop_assert!(res.converged);
            prop_assert!(er < 1e-9 && et < 1e-9, "rot {er:e} rad, trans {et:e}");
            prop_assert!(res.rms_px < 1e-9);
        }
    }

    #[test]
    fn lm_converges_from_perturbed_start() {
        let (k, cube) = setup();
        let mut rng = Gauss(7);
        for q in [(256.0, 256.0), (300.0, 200.0), (120.0, 380.0)] {
            let truth = canonical(&k, q);
            let corr = face_correspondences(&truth, &cube, &VISIBLE, &k);
            for _ in 0..10 {
                let w = rng.unit3() * 10f64.to_radians();
                let dt = rng.unit3() * (0.05 * truth.t.norm());
                let init = truth.perturbed(&w, &dt);
                let res = refine_pose(&corr, &k, &init, &LmOptions::default());
                let (er, et) = pose_error(&res.pose, &truth);
                assert!(res.converged && er < 1e-9 && et < 1e-9, "{res:?}");
                assert!(res.iterations < 30, "{} iterations", res.iterations);
                // With noise it still converges, close to the truth.
                let noisy: Vec<Correspondence> = corr
                    .iter()
                    .map(|c| Correspondence {
                        image: c.image + rng.vec2(0.5),
                        ..*c
                    })
                    .collect();
                let res = refine_pose(&noisy, &k, &init, &LmOptions::default());
                let (er, _) = pose_error(&res.pose, &truth);
                assert!(res.converged && er.to_degrees() < 2.0, "{res:?}");
                assert!(res.rms_px < 1.0);
            }
        }
    }

    #[test]
    fn huber_resists_one_gross_outlier() {
        let (k, cube) = setup();
        let truth = canonical(&k, (300.0, 200.0));
        let clean = face_correspondences(&truth, &cube, &VISIBLE, &k);
        let mut rng = Gauss(99);
        let huber = LmOptions {
            loss: RobustLoss::Huber { scale_px: 1.0 },
            ..LmOptions::default()
        };
        let (mut l2_err, mut hub_err) = ((0.0, 0.0), (0.0, 0.0));
        let trials = 50;
        for trial in 0..trials {
            let mut corr: Vec<Correspondence> = clean
                .iter()
                .map(|c| Correspondence {
                    image: c.image + rng.vec2(0.3),
                    ..*c
                })
                .collect();
            // One detected corner is off by 20 px.
            let dir = rng.unit3();
            corr[trial % 12].image += Vector2::new(dir.x, dir.y).normalize() * 20.0;
            let init = truth.perturbed(&(rng.unit3() * 0.05), &(rng.unit3() * 0.01));
            let a = refine_pose(&corr, &k, &init, &LmOptions::default());
            let b = refine_pose(&corr, &k, &init, &huber);
            assert!(a.converged && b.converged);
            let (ar, at) = pose_error(&a.pose, &truth);
            let (br, bt) = pose_error(&b.pose, &truth);
            l2_err.0 += ar.to_degrees() / trials as f64;
            l2_err.1 += at / trials as f64;
            hub_err.0 += br.to_degrees() / trials as f64;
            hub_err.1 += bt / trials as f64;
        }
        eprintln!("mean error with a 20 px outlier: L2 {l2_err:?}, Huber {hub_err:?}");
        assert!(
            hub_err.0 < 0.3 * l2_err.0,
            "rotation: L2 {l2_err:?} Huber {hub_err:?}"
        );
        assert!(
            hub_err.1 < 0.3 * l2_err.1,
            "translation: L2 {l2_err:?} Huber {hub_err:?}"
        );
    }
}
