//! PnP: the cube's pose from 2D–3D correspondences.
//!
//! IPPE on one face to start, then all correspondences:
//!
//! - [`ippe`] / [`face_pose_candidates`]: Infinitesimal Plane-based Pose
//!   Estimation (Collins & Bartoli 2014) for one planar target, from a
//!   normalised DLT homography, giving both candidate poses of the classic
//!   planar two-fold ambiguity;
//! - [`refine_pose`]: Levenberg–Marquardt over every correspondence of a frame,
//!   with an optional robust loss ([`RobustLoss`]: Huber or Cauchy) and 1-sigma
//!   uncertainties.
//!
//! [`project_with_jacobian`] is the shared projection model (pixel position and
//! its derivative with respect to a left perturbation of the pose) that the
//! temporal smoothing and the bundle adjustment reuse.
//!
//! Units: pixels for image quantities, the cube's scene units for translations,
//! radians inside the optimiser, degrees only in reported uncertainties.

mod correspondence;
#[cfg(test)]
mod fixtures;
mod homography;
mod ippe;
mod loss;
mod projection;
mod refine;
mod uncertainty;

pub use correspondence::Correspondence;
pub use ippe::{face_pose_candidates, ippe};
pub use loss::RobustLoss;
pub use projection::{project_with_jacobian, reprojection_rms};
pub use refine::{refine_pose, LmOptions, PnpResult};

pub(crate) use projection::in_front;
pub(crate) use uncertainty::largest_sigma;

/// IPPE and the refinement together, as the frame solver runs them.
#[cfg(test)]
mod tests {
    use super::fixtures::{
        canonical, face_correspondences, face_pixels, facing, pose_error, setup, Gauss, VISIBLE,
    };
    use super::*;
    use crate::camera::Intrinsics;
    use crate::cube::Face;
    use crate::pose::Pose;
    use nalgebra::{Matrix3, Vector2, Vector3};

    #[test]
    fn canonical_pose_from_faces_and_all_visible_corners() {
        let (k, cube) = setup();
        for q in [(256.0, 256.0), (300.0, 200.0), (60.0, 450.0)] {
            let truth = canonical(&k, q);
            let visible: Vec<Face> = Face::ALL
                .into_iter()
                .filter(|&f| facing(&truth, &cube, f) > 0.0)
                .collect();
            assert_eq!(visible, VISIBLE);
            let corr = face_correspondences(&truth, &cube, &VISIBLE, &k);
            assert_eq!(corr.len(), 12);
            let mut distinct: Vec<usize> = VISIBLE.iter().flat_map(|f| f.vertices()).collect();
            distinct.sort_unstable();
            distinct.dedup();
            assert_eq!(distinct.len(), 7);
            for face in VISIBLE {
                let cands =
                    face_pose_candidates(&cube, face, &face_pixels(&truth, &cube, face, &k), &k);
                // Both branches of the planar ambiguity show the face from the front
                // here, and the data separate them clearly.
                assert_eq!(cands.len(), 2, "{face:?}");
                assert!(
                    cands[1].1 > 1e3 * cands[0].1.max(1e-9),
                    "{face:?}: {cands:?}"
                );
                let (er, et) = pose_error(&cands[0].0, &truth);
                assert!(er < 1e-9 && et < 1e-9, "{q:?} {face:?}: {er:e} {et:e}");
                // The other branch is a genuinely different pose.
                assert!(pose_error(&cands[1].0, &truth).0 > 0.1);
                for start in [cands[0].0, cands[1].0] {
                    let res = refine_pose(&corr, &k, &start, &LmOptions::default());
                    let (er, et) = pose_error(&res.pose, &truth);
                    assert!(
                        res.converged && er < 1e-9 && et < 1e-9,
                        "{q:?} {face:?}: {res:?}"
                    );
                    assert!(res.rms_px < 1e-9, "{res:?}");
                    // A perfect fit reports the uncertainty of the noise floor.
                    assert!(res.rot_std_deg > 0.0 && res.rot_std_deg < 0.2, "{res:?}");
                    assert!(res.trans_std > 0.0 && res.trans_std < 0.01, "{res:?}");
                }
            }
        }
    }

    /// Results of [`noise_study`]: RMS errors, rotation in degrees and
    /// translation as a fraction of the depth.
    #[derive(Debug)]
    struct NoiseStats {
        /// IPPE on one face, the branch nearer the truth.
        ippe_rot: f64,
        ippe_trans: f64,
        /// Fraction of frames where the lower-RMS branch is the wrong one.
        ippe_flips: f64,
        /// LM over all 12 corners, started from IPPE's best branch.
        lm_rot: f64,
        lm_trans: f64,
        /// Mean reported largest 1-sigma of LM.
        lm_rot_std: f64,
        lm_trans_std: f64,
    }

    fn noise_study(sigma: f64, trials: usize, seed: u64) -> NoiseStats {
        let (k, cube) = setup();
        let truth = canonical(&k, (300.0, 200.0));
        let depth = truth.t.norm();
        let clean = face_correspondences(&truth, &cube, &VISIBLE, &k);
        let mut rng = Gauss(seed);
        let mut acc = [0.0; 7];
        for _ in 0..trials {
            let corr: Vec<Correspondence> = clean
                .iter()
                .map(|c| Correspondence {
                    image: c.image + rng.vec2(sigma),
                    ..*c
                })
                .collect();
            // Corners 4..8 are the +x face's.
            let face: [Vector2<f64>; 4] = std::array::from_fn(|i| corr[4 + i].image);
            let cands = face_pose_candidates(&cube, Face::PosX, &face, &k);
            let errs: Vec<(f64, f64)> = cands.iter().map(|c| pose_error(&c.0, &truth)).collect();
            let nearest = (0..errs.len())
                .min_by(|&i, &j| errs[i].0.total_cmp(&errs[j].0))
                .unwrap();
            acc[0] += errs[nearest].0.to_degrees().powi(2);
            acc[1] += (errs[nearest].1 / depth).powi(2);
            acc[2] += f64::from(u8::from(nearest != 0));
            let res = refine_pose(&corr, &k, &cands[0].0, &LmOptions::default());
            assert!(res.converged, "{res:?}");
            let (er, et) = pose_error(&res.pose, &truth);
            acc[3] += er.to_degrees().powi(2);
            acc[4] += (et / depth).powi(2);
            acc[5] += res.rot_std_deg;
            acc[6] += res.trans_std / depth;
        }
        let n = trials as f64;
        NoiseStats {
            ippe_rot: (acc[0] / n).sqrt(),
            ippe_trans: (acc[1] / n).sqrt(),
            ippe_flips: acc[2] / n,
            lm_rot: (acc[3] / n).sqrt(),
            lm_trans: (acc[4] / n).sqrt(),
            lm_rot_std: acc[5] / n,
            lm_trans_std: acc[6] / n,
        }
    }

    #[test]
    fn pixel_noise_degrades_gracefully() {
        let levels = [0.25, 0.5, 1.0];
        let stats: Vec<NoiseStats> = levels.iter().map(|&s| noise_study(s, 300, 42)).collect();
        for (s, st) in levels.iter().zip(&stats) {
            eprintln!("sigma {s} px: {st:?}");
        }
        // sigma 0.5 px on a ~77 px face seen at 55 degrees.
        let half = &stats[1];
        assert!(half.ippe_rot < 1.0, "{half:?}");
        assert!(half.ippe_trans < 0.01, "{half:?}");
        assert!(half.ippe_flips < 0.02, "{half:?}");
        assert!(half.lm_rot < 0.5, "{half:?}");
        assert!(half.lm_trans < 0.005, "{half:?}");
        assert!(
            half.lm_rot < half.ippe_rot,
            "all corners must beat one face"
        );
        // Errors scale about linearly with the noise: no threshold effects
        // (except the planar ambiguity of one face, which LM removes).
        for w in stats.windows(2) {
            for (a, b) in [
                (w[0].ippe_rot, w[1].ippe_rot),
                (w[0].ippe_trans, w[1].ippe_trans),
                (w[0].lm_rot, w[1].lm_rot),
                (w[0].lm_trans, w[1].lm_trans),
            ] {
                let ratio = b / a;
                assert!((1.6..2.5).contains(&ratio), "{a} -> {b}: ratio {ratio}");
            }
        }
        // The reported largest 1-sigma must match the actual errors: the RMS
        // rotation angle over three axes lies between 1 and √3 largest sigmas.
        for st in &stats {
            for (err, std) in [(st.lm_rot, st.lm_rot_std), (st.lm_trans, st.lm_trans_std)] {
                let r = err / std;
                assert!((0.8..2.0).contains(&r), "error {err} vs reported {std}");
            }
        }
    }

    #[test]
    fn degenerate_inputs_fail_cleanly() {
        let (k, cube) = setup();
        let truth = canonical(&k, (256.0, 256.0));
        let good = face_pixels(&truth, &cube, Face::PosX, &k);
        let square: Vec<Vector2<f64>> = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
            .iter()
            .map(|&(x, y)| Vector2::new(x, y) * 0.06)
            .collect();
        let img = good.to_vec();
        assert!(ippe(&square[..3], &img[..3], &k).is_err());
        assert!(ippe(&square, &img[..3], &k).is_err());
        let line: Vec<Vector2<f64>> = (0..4)
            .map(|i| Vector2::new(0.02 * f64::from(i), 0.01 * f64::from(i)))
            .collect();
        assert!(ippe(&line, &img, &k).is_err());
        assert!(ippe(&[Vector2::zeros(); 4], &img, &k).is_err());
        assert!(ippe(&square, &[img[0]; 4], &k).is_err());
        let img_line: Vec<Vector2<f64>> = (0..4)
            .map(|i| Vector2::new(200.0 + 10.0 * f64::from(i), 250.0 + 3.0 * f64::from(i)))
            .collect();
        assert!(ippe(&square, &img_line, &k).is_err());
        let mut nan = img.clone();
        nan[2].x = f64::NAN;
        assert!(ippe(&square, &nan, &k).is_err());
        let bad_k = Intrinsics { fx: f64::NAN, ..k };
        assert!(ippe(&square, &img, &bad_k).is_err());

        let same = [Vector2::new(100.0, 100.0); 4];
        assert!(face_pose_candidates(&cube, Face::PosX, &same, &k).is_empty());
        let mut pts = good;
        pts[1] = Vector2::new(f64::INFINITY, 0.0);
        assert!(face_pose_candidates(&cube, Face::PosX, &pts, &k).is_empty());
        // Corners in mirrored order would show the face from behind.
        let mirrored = [good[0], good[3], good[2], good[1]];
        assert!(face_pose_candidates(&cube, Face::PosX, &mirrored, &k).is_empty());

        let corr = face_correspondences(&truth, &cube, &VISIBLE, &k);
        let opts = LmOptions::default();
        for (what, res) in [
            ("empty", refine_pose(&[], &k, &truth, &opts)),
            ("two points", refine_pose(&corr[..2], &k, &truth, &opts)),
            (
                "NaN pose",
                refine_pose(
                    &corr,
                    &k,
                    &Pose::new(truth.r, Vector3::new(f64::NAN, 0.0, 1.0)),
                    &opts,
                ),
            ),
            (
                "behind camera",
                refine_pose(&corr, &k, &Pose::new(truth.r, -truth.t), &opts),
            ),
            (
                "bad intrinsics",
                refine_pose(&corr, &k.with_nan(), &truth, &opts),
            ),
            (
                "bad Huber scale",
                refine_pose(
                    &corr,
                    &k,
                    &truth,
                    &LmOptions {
                        loss: RobustLoss::Huber { scale_px: 0.0 },
                        ..opts
                    },
                ),
            ),
        ] {
            assert!(!res.converged && res.iterations == 0, "{what}: {res:?}");
            assert!(res.rot_std_deg.is_infinite(), "{what}");
        }
        assert!(reprojection_rms(&truth, &[], &k).is_infinite());
        assert!(reprojection_rms(&Pose::new(truth.r, -truth.t), &corr, &k).is_infinite());

        // Unusable correspondences are skipped, not fatal.
        let mut mixed = corr.clone();
        mixed[0].image.x = f64::NAN;
        mixed[1].weight = 0.0;
        mixed[2].weight = -1.0;
        mixed[3].object.z = f64::INFINITY;
        let init = truth.perturbed(&Vector3::new(0.05, 0.0, 0.0), &Vector3::zeros());
        let res = refine_pose(&mixed, &k, &init, &opts);
        assert!(
            res.converged && pose_error(&res.pose, &truth).0 < 1e-9,
            "{res:?}"
        );
        assert!(res.rms_px < 1e-9, "{res:?}");

        // Three coplanar collinear points: rank-deficient, must not panic.
        let col: Vec<Correspondence> = (0..3)
            .map(|i| {
                Correspondence::new(
                    Vector3::new(0.01 * f64::from(i), 0.0, 0.0),
                    Vector2::new(256.0 + 5.0 * f64::from(i), 256.0),
                )
            })
            .collect();
        let res = refine_pose(
            &col,
            &k,
            &Pose::new(Matrix3::identity(), Vector3::new(0.0, 0.0, 1.0)),
            &opts,
        );
        assert!(res.pose.is_valid(1e-6));
    }

    trait WithNan {
        fn with_nan(self) -> Self;
    }

    impl WithNan for Intrinsics {
        fn with_nan(self) -> Self {
            Intrinsics {
                cx: f64::NAN,
                ..self
            }
        }
    }
}
