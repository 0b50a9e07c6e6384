//! Temporal smoothing of one track (paper eq. 5, with a second-order prior
//! added).

use super::problem::{Problem, State};
use super::{validate_track, DepthTerm, SmoothOptions, SmoothResult};
use crate::camera::Intrinsics;
use crate::error::SolveError;
use crate::pnp::Correspondence;
use crate::pose::Pose;

/// Temporal smoothing of one pose track (paper eq. 5, plus an acceleration
/// prior).
///
/// Minimises, over the poses of frames 2..N (all N when
/// [`SmoothOptions::fix_first`] is false),
///
/// `Σ_n Σ_c weight_c · ρ(|π(R_n X_c + t_n) − x_c|²)
///  + Σ_n [w_t |t_{n+1} − t_n|² + w_r |φ_n|²]
///  + Σ_n [w_at ρ_t(|t_{n+1} − 2t_n + t_{n−1}|²) + w_ar ρ_r(|φ_n − φ_{n−1}|²)]`   (px²)
///
/// with `φ_n = log(R_{n+1} R_nᵀ)`, `ρ` from [`SmoothOptions::loss`], `ρ_t`,
/// `ρ_r` from [`SmoothOptions::accel_loss_t`] and [`SmoothOptions::accel_loss_r`]
/// and `|log(·)|` the norm of the axis-angle vector (see the module
/// documentation for the relation to the paper's Frobenius form and for the
/// defaults). `corr[n]` are frame n's correspondences (cube-frame
/// points, pixels; an empty list for a predicted frame, which the smoothness
/// terms then interpolate, at constant velocity with the acceleration terms
/// alone), `init[n]` its starting pose, e.g. the per-frame
/// PnP solution or the tracker's prediction. Unusable correspondences
/// (non-finite, weight ≤ 0) are skipped.
///
/// Levenberg–Marquardt with analytic Jacobians on block-banded normal
/// equations (bandwidth 2 with the acceleration terms): time and memory are
/// linear in N.
///
/// Errors: `corr` and `init` of different lengths or empty, an invalid pose in
/// `init`, unusable intrinsics or options, or a correspondence at or behind the
/// camera at its initial pose.
pub fn smooth_track(
    corr: &[Vec<Correspondence>],
    init: &[Pose],
    k: &Intrinsics,
    opts: &SmoothOptions,
) -> Result<SmoothResult, SolveError> {
    smooth_track_with_depth(corr, init, k, opts, &[])
}

/// [`smooth_track`] with soft priors on the depth of some frames (see
/// [`DepthTerm`]) added to the cost; unusable terms (non-finite, weight ≤ 0,
/// frame outside the track) are skipped.
pub fn smooth_track_with_depth(
    corr: &[Vec<Correspondence>],
    init: &[Pose],
    k: &Intrinsics,
    opts: &SmoothOptions,
    depth: &[DepthTerm],
) -> Result<SmoothResult, SolveError> {
    smooth_track_with_priors(corr, init, k, opts, depth, &[])
}

/// [`smooth_track_with_depth`] with the rotation acceleration term centred
/// on frame n weighted by `rot_accel_scale[n]` on top of
/// [`SmoothOptions::w_ar`] (1 past the slice's end; non-finite or negative
/// factors count as 1).
pub fn smooth_track_with_priors(
    corr: &[Vec<Correspondence>],
    init: &[Pose],
    k: &Intrinsics,
    opts: &SmoothOptions,
    depth: &[DepthTerm],
    rot_accel_scale: &[f64],
) -> Result<SmoothResult, SolveError> {
    opts.validate()?;
    k.validate()?;
    validate_track(corr, init, "track")?;
    let mut problem = Problem::new(k, *opts, init.len(), 1);
    for (n, frame) in corr.iter().enumerate() {
        for c in frame.iter().filter(|c| c.usable()) {
            problem.push(n, 0, c.object, c);
        }
    }
    problem.set_depth(depth);
    problem.set_rot_accel_scale(rot_accel_scale);
    problem.finish();
    let state = State {
        poses: init.to_vec(),
        log_scales: Vec::new(),
    };
    problem.check_start(&state)?;
    let out = problem.run(state);
    Ok(SmoothResult {
        poses: out.state.poses,
        iterations: out.iterations,
        initial_cost: out.initial.total(),
        final_cost: out.last.total(),
        final_terms: out.last,
        converged: out.converged,
        rot_std_deg: out.rot_std_deg,
        trans_std: out.trans_std,
        sigma_px: out.sigma_px,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pnp::{refine_pose, LmOptions, RobustLoss};
    use crate::pose::{rotation_angle, so3_exp, so3_log};
    use crate::refine::synth::{
        mean_errors, no_prior, observe, per_frame, setup, trajectory, Gauss,
    };
    use crate::refine::AccelLoss;
    use nalgebra::{Vector2, Vector3};

    /// A noisy 49-frame track: truth, correspondences, per-frame PnP start.
    fn noisy_track(
        n: usize,
        sigma: f64,
        seed: u64,
    ) -> (Vec<Pose>, Vec<Vec<Correspondence>>, Vec<Pose>) {
        let (k, cube) = setup();
        let truth = trajectory(&k, (280.0, 230.0), n);
        let mut rng = Gauss(seed);
        let corr: Vec<Vec<Correspondence>> = truth
            .iter()
            .map(|p| observe(p, &cube, &k, &mut rng, sigma))
            .collect();
        let start = per_frame(&corr, &truth, &k);
        (truth, corr, start)
    }

    /// The paper's first-order prior alone, strong enough to smooth the
    /// rotation of the synthetic track (about 2°/frame, 0.5–1 px noise).
    fn first_order() -> SmoothOptions {
        SmoothOptions {
            w_t: 3e4,
            w_r: 4e3,
            ..no_prior()
        }
    }

    #[test]
    fn smoothing_reduces_error_on_noisy_tracks() {
        let (k, _) = setup();
        for (seed, sigma) in [(11, 0.5), (12, 1.0), (13, 1.0)] {
            let (truth, corr, start) = noisy_track(49, sigma, seed);
            let before = mean_errors(&start, &truth);
            let def = smooth_track(&corr, &start, &k, &SmoothOptions::default()).unwrap();
            let accel = mean_errors(&def.poses, &truth);
            // The same loss without smoothness: at 1 px noise Huber at 1.5 px
            // alone costs a little accuracy against the L2 start, which is not
            // the smoothing's doing.
            let base = mean_errors(
                &smooth_track(&corr, &start, &k, &no_prior()).unwrap().poses,
                &truth,
            );
            let res = smooth_track(&corr, &start, &k, &first_order()).unwrap();
            let first = mean_errors(&res.poses, &truth);
            eprintln!(
                "sigma {sigma}: per-frame {before:?}, Huber alone {base:?}, \
                 defaults {accel:?} ({} it), first-order {first:?} ({} it)",
                def.iterations, res.iterations
            );
            assert!(def.converged && res.converged);
            assert!(def.final_cost < def.initial_cost && res.final_cost < res.initial_cost);
            assert_eq!(def.poses[0], start[0]);
            assert!(first.0 < 0.75 * before.0, "{before:?} -> {first:?}");
            assert!(first.1 < 0.7 * before.1, "{before:?} -> {first:?}");
            // The acceleration prior removes most of the noise of both...
            assert!(accel.0 < 0.6 * base.0, "{base:?} -> {accel:?}");
            assert!(accel.1 < 0.6 * base.1, "{base:?} -> {accel:?}");
            // ...and, not biased towards standing still, beats the velocity
            // prior that smooths as hard.
            assert!(
                accel.0 < first.0 && accel.1 < first.1,
                "{first:?} vs {accel:?}"
            );
        }
    }

    #[test]
    fn converges_from_perturbed_starts() {
        let (k, _) = setup();
        let (truth, corr, start) = noisy_track(49, 0.5, 21);
        // Tight enough that both runs reach the minimum, not just its basin.
        let opts = SmoothOptions {
            cost_tolerance: 1e-13,
            ..SmoothOptions::default()
        };
        let reference = smooth_track(&corr, &start, &k, &opts).unwrap();
        let mut rng = Gauss(5);
        for trial in 0..5 {
            // 6° and 4% of the depth per frame, independently.
            let init: Vec<Pose> = truth
                .iter()
                .enumerate()
                .map(|(n, p)| {
                    if n == 0 {
                        *p
                    } else {
                        p.perturbed(
                            &(rng.vec3(1.0).normalize() * 0.1),
                            &(rng.vec3(0.04 / 3f64.sqrt())),
                        )
                    }
                })
                .collect();
            let res = smooth_track(&corr, &init, &k, &opts).unwrap();
            assert!(res.converged, "trial {trial}: {res:?}");
            assert!(
                res.iterations < 60,
                "trial {trial}: {} iterations",
                res.iterations
            );
            for (a, b) in res.poses.iter().zip(&reference.poses) {
                // A cost-based stop resolves a pose to about sqrt(ε F / H):
                // ~1e-8 here, far below the 1e-3 noise.
                assert!(rotation_angle(&a.r, &b.r) < 1e-7, "trial {trial}");
                assert!((a.t - b.t).norm() < 2e-8, "trial {trial}");
            }
            assert!((res.final_cost - reference.final_cost).abs() < 1e-8 * reference.final_cost);
        }
        // Noise-free data without smoothing lands on the truth.
        let (k, cube) = setup();
        let mut rng = Gauss(1);
        let clean: Vec<Vec<Correspondence>> = truth
            .iter()
            .map(|p| observe(p, &cube, &k, &mut rng, 0.0))
            .collect();
        let init: Vec<Pose> = truth
            .iter()
            .map(|p| p.perturbed(&rng.vec3(0.03), &rng.vec3(0.01)))
            .collect();
        let opts = SmoothOptions {
            loss: RobustLoss::L2,
            fix_first: false,
            cost_tolerance: 1e-13,
            ..no_prior()
        };
        let res = smooth_track(&clean, &init, &k, &opts).unwrap();
        assert!(res.converged);
        for (a, b) in res.poses.iter().zip(&truth) {
            assert!(rotation_angle(&a.r, &b.r) < 1e-9 && (a.t - b.t).norm() < 1e-9);
        }
    }

    /// Without smoothness and with L2 the problem separates into per-frame
    /// PnP: same poses as `refine_pose`, and the same uncertainties when both
    /// use the same (floored) pixel noise.
    #[test]
    fn zero_weights_and_l2_equal_per_frame_lm() {
        let (k, _) = setup();
        let (truth, corr, _) = noisy_track(30, 0.7, 31);
        let mut rng = Gauss(9);
        let init: Vec<Pose> = truth
            .iter()
            .map(|p| p.perturbed(&rng.vec3(0.03), &rng.vec3(0.005)))
            .collect();
        let opts = SmoothOptions {
            loss: RobustLoss::L2,
            fix_first: false,
            ..no_prior()
        };
        let res = smooth_track(&corr, &init, &k, &opts).unwrap();
        assert!(res.converged);
        let lm = LmOptions::default();
        for (n, (c, p)) in corr.iter().zip(&init).enumerate() {
            let one = refine_pose(c, &k, p, &lm);
            // Both stop on their own cost tolerance, the joint one on the sum.
            assert!(
                rotation_angle(&one.pose.r, &res.poses[n].r) < 1e-8,
                "frame {n}"
            );
            assert!((one.pose.t - res.poses[n].t).norm() < 1e-9, "frame {n}");
        }
        // Noise-free, with a noise floor above the fit: identical uncertainties.
        let (k, cube) = setup();
        let clean: Vec<Vec<Correspondence>> = truth
            .iter()
            .map(|p| observe(p, &cube, &k, &mut rng, 0.0))
            .collect();
        let floor = SmoothOptions {
            min_pixel_sigma: 0.5,
            ..opts
        };
        let res = smooth_track(&clean, &truth, &k, &floor).unwrap();
        for (n, c) in clean.iter().enumerate() {
            let one = refine_pose(
                c,
                &k,
                &truth[n],
                &LmOptions {
                    min_pixel_sigma: 0.5,
                    ..lm
                },
            );
            let (a, b) = (one.rot_std_deg, res.rot_std_deg[n]);
            assert!((a - b).abs() < 1e-6 * a, "frame {n}: {a} vs {b}");
            let (a, b) = (one.trans_std, res.trans_std[n]);
            assert!((a - b).abs() < 1e-6 * a, "frame {n}: {a} vs {b}");
        }
    }

    #[test]
    fn frames_without_correspondences_are_interpolated() {
        let (k, _) = setup();
        let (truth, mut corr, mut start) = noisy_track(49, 0.5, 41);
        let gap = 20..=25;
        for n in gap.clone().chain(46..49) {
            corr[n].clear();
            // A constant-velocity prediction would be a rough start; use a bad one.
            start[n] = start[n].perturbed(
                &Vector3::new(0.05, -0.03, 0.02),
                &Vector3::new(0.01, 0.0, 0.02),
            );
        }
        let res = smooth_track(&corr, &start, &k, &first_order()).unwrap();
        assert!(res.converged);
        let (a, b) = (res.poses[19], res.poses[26]);
        let step = so3_log(&(b.r * a.r.transpose())) / 7.0;
        for (i, n) in gap.clone().enumerate() {
            let f = (i + 1) as f64;
            let want_r = so3_exp(&(step * f)) * a.r;
            let want_t = a.t + (b.t - a.t) * (f / 7.0);
            let p = res.poses[n];
            // A first-order penalty with no data between: equal steps on the
            // geodesic and the straight line.
            assert!(rotation_angle(&p.r, &want_r) < 1e-6, "frame {n}");
            assert!((p.t - want_t).norm() < 1e-7, "frame {n}");
            // And they are close to the truth, which moves smoothly.
            assert!(
                rotation_angle(&p.r, &truth[n].r).to_degrees() < 3.0,
                "frame {n}"
            );
            assert!(res.rot_std_deg[n] > res.rot_std_deg[19], "frame {n}");
            assert!(res.trans_std[n] > res.trans_std[19], "frame {n}");
        }
        // Trailing frames without data hold the last observed pose.
        for n in 46..49 {
            assert!(rotation_angle(&res.poses[n].r, &res.poses[45].r) < 1e-6);
            assert!((res.poses[n].t - res.poses[45].t).norm() < 1e-7);
        }
        assert!(res.rot_std_deg.iter().all(|v| v.is_finite()));
        assert_eq!((res.rot_std_deg[0], res.trans_std[0]), (0.0, 0.0));
    }

    /// With the acceleration prior alone, frames without data follow a
    /// constant-velocity model: a gap is bridged smoothly (closer to the true
    /// curved motion than the first-order prior's straight steps) and trailing
    /// frames keep the last velocity instead of stopping.
    #[test]
    fn acceleration_prior_bridges_gaps_and_extrapolates() {
        let (k, _) = setup();
        let (truth, mut corr, mut start) = noisy_track(49, 0.5, 41);
        let gap = 20..=25;
        for n in gap.clone().chain(44..49) {
            corr[n].clear();
            start[n] = start[n].perturbed(
                &Vector3::new(0.05, -0.03, 0.02),
                &Vector3::new(0.01, 0.0, 0.02),
            );
        }
        let accel = SmoothOptions {
            accel_loss_t: AccelLoss::L2,
            accel_loss_r: AccelLoss::L2,
            ..SmoothOptions::default()
        };
        let res = smooth_track(&corr, &start, &k, &accel).unwrap();
        let first = smooth_track(&corr, &start, &k, &first_order()).unwrap();
        assert!(res.converged && first.converged);
        let gap_err = |p: &[Pose]| {
            gap.clone()
                .map(|n| rotation_angle(&p[n].r, &truth[n].r).to_degrees())
                .fold(0.0, f64::max)
        };
        let (a, f) = (gap_err(&res.poses), gap_err(&first.poses));
        eprintln!("worst rotation error in the gap: acceleration {a:.3}°, velocity {f:.3}°");
        assert!(a < 1.0 && a < f, "{a} vs {f}");
        // Zero acceleration past the last observed frame 43.
        let p = &res.poses;
        let v = p[43].t - p[42].t;
        let w = so3_log(&(p[43].r * p[42].r.transpose()));
        for n in 44..49 {
            assert!((p[n].t - p[n - 1].t - v).norm() < 1e-7, "frame {n}");
            let step = so3_log(&(p[n].r * p[n - 1].r.transpose()));
            assert!((step - w).norm() < 1e-7, "frame {n}");
            assert!(res.rot_std_deg[n] > res.rot_std_deg[n - 1], "frame {n}");
        }
        assert!(res.rot_std_deg.iter().all(|v| v.is_finite()));
    }

    /// A sudden change of velocity (30 mm/frame towards the camera from frame
    /// 25 on, as the sample videos' jumps) survives the robust acceleration
    /// prior; the same prior in plain least squares spreads it over the
    /// neighbouring frames, worse there than no smoothing at all.
    #[test]
    fn robust_acceleration_loss_keeps_velocity_jumps() {
        let (k, cube) = setup();
        let mut truth = trajectory(&k, (280.0, 230.0), 49);
        for (n, p) in truth.iter_mut().enumerate().skip(25) {
            p.t.z -= 0.03 * (n - 24) as f64;
        }
        let mut rng = Gauss(61);
        let corr: Vec<Vec<Correspondence>> = truth
            .iter()
            .map(|p| observe(p, &cube, &k, &mut rng, 0.5))
            .collect();
        let start = per_frame(&corr, &truth, &k);
        // Mean translation error over frames 21..30, and over all frames.
        let errors = |p: &[Pose]| {
            let near = (21..30).map(|n| (p[n].t - truth[n].t).norm()).sum::<f64>() / 9.0;
            (near, mean_errors(p, &truth).1)
        };
        let base = errors(&smooth_track(&corr, &start, &k, &no_prior()).unwrap().poses);
        let mut errs = Vec::new();
        for accel_loss_t in [
            AccelLoss::L2,
            AccelLoss::Huber { scale: 0.001 },
            AccelLoss::Cauchy { scale: 0.001 },
        ] {
            let opts = SmoothOptions {
                accel_loss_t,
                ..SmoothOptions::default()
            };
            let res = smooth_track(&corr, &start, &k, &opts).unwrap();
            assert!(res.converged);
            errs.push(errors(&res.poses));
        }
        eprintln!("near the jump, overall: none {base:?}; L2, Huber, Cauchy {errs:?}");
        assert!(errs[0].0 > base.0, "{errs:?} vs {base:?}");
        for e in &errs[1..] {
            assert!(
                e.0 < 0.6 * errs[0].0 && e.0 < base.0,
                "{errs:?} vs {base:?}"
            );
            // Robust, the prior still smooths everywhere else.
            assert!(e.1 < 0.6 * base.1, "{e:?} vs {base:?}");
        }
    }

    #[test]
    fn robust_losses_resist_outlier_corners() {
        let (k, _) = setup();
        let (truth, mut corr, _) = noisy_track(49, 0.5, 51);
        let mut rng = Gauss(77);
        // Every third frame has one corner 15 px off.
        for (n, c) in corr.iter_mut().enumerate().skip(1).step_by(3) {
            let i = n % c.len();
            let d = rng.vec3(1.0);
            c[i].image += Vector2::new(d.x, d.y).normalize() * 15.0;
        }
        let start = per_frame(&corr, &truth, &k);
        let mut errs = Vec::new();
        for loss in [
            RobustLoss::L2,
            RobustLoss::Huber { scale_px: 1.5 },
            RobustLoss::Cauchy { scale_px: 1.5 },
        ] {
            let res = smooth_track(
                &corr,
                &start,
                &k,
                &SmoothOptions {
                    loss,
                    ..SmoothOptions::default()
                },
            )
            .unwrap();
            assert!(res.converged);
            errs.push(mean_errors(&res.poses, &truth));
        }
        eprintln!("L2, Huber, Cauchy with outliers: {errs:?}");
        assert!(
            errs[1].0 < 0.8 * errs[0].0 && errs[2].0 < 0.8 * errs[0].0,
            "{errs:?}"
        );
        assert!(errs[2].0 <= errs[1].0 * 1.05, "{errs:?}");
    }

    #[test]
    fn bad_inputs_are_errors() {
        let (k, _) = setup();
        let (_, corr, start) = noisy_track(5, 0.5, 1);
        let o = SmoothOptions::default();
        assert!(smooth_track(&corr, &start[..4], &k, &o).is_err());
        assert!(smooth_track(&[], &[], &k, &o).is_err());
        let mut bad = start.clone();
        bad[2].t.x = f64::NAN;
        assert!(smooth_track(&corr, &bad, &k, &o).is_err());
        let mut behind = start.clone();
        behind[3].t = -behind[3].t;
        assert!(smooth_track(&corr, &behind, &k, &o).is_err());
        for opts in [
            SmoothOptions { w_t: -1.0, ..o },
            SmoothOptions { w_r: f64::NAN, ..o },
            SmoothOptions {
                loss: RobustLoss::Cauchy { scale_px: 0.0 },
                ..o
            },
            SmoothOptions {
                initial_damping: 0.0,
                ..o
            },
        ] {
            assert!(smooth_track(&corr, &start, &k, &opts).is_err(), "{opts:?}");
        }
        let bad_k = Intrinsics { fx: -1.0, ..k };
        assert!(matches!(
            smooth_track(&corr, &start, &bad_k, &o),
            Err(SolveError::InvalidIntrinsics(_))
        ));
        // One frame, held fixed: nothing to do, but a valid answer.
        let one = smooth_track(&corr[..1], &start[..1], &k, &o).unwrap();
        assert!(one.converged && one.iterations == 0 && one.poses[0] == start[0]);
        // Unusable correspondences are skipped.
        let mut mixed = corr.clone();
        mixed[1][0].image.x = f64::NAN;
        mixed[2][0].weight = 0.0;
        assert!(smooth_track(&mixed, &start, &k, &o).unwrap().converged);
    }
}
