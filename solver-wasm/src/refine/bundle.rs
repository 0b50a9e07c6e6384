//! Multi-query bundle adjustment (paper Sec. 3.3, Supp. eq. S1).

use nalgebra::Vector3;

use super::problem::{Problem, State};
use super::{validate_track, BundleResult, BundleTrack, SmoothOptions};
use crate::camera::Intrinsics;
use crate::error::SolveError;
use crate::math;
use crate::pose::Pose;

/// Bundle adjustment of Q tracks of one rigid surface (paper eq. S1).
///
/// Every track is a proxy cube that moves rigidly with the first one. The
/// shared motion is the first track's pose sequence; track q's pose is
/// `R_{q,n} = R_{1,n} ΔR_q`, `t_{q,n} = R_{1,n} Δt_q + t_{1,n}` with
/// `ΔR_q = R_{1,1}ᵀ R_{q,1}` and `Δt_q = R_{1,1}ᵀ (s_q t_{q,1} − t_{1,1})` from the
/// initial frame-1 poses, and its cube points are scaled by the depth scalar
/// `s_q` (`s_1 = 1`): each proxy was generated at unit depth, so `s_q` is its
/// true depth (and size) relative to the first. Scaling the cube and the
/// frame-1 depth together leaves its frame-1 image unchanged; the motion in
/// the other frames determines `s_q`.
///
/// Unknowns: the first track's poses in frames 2..N (1..N without
/// [`SmoothOptions::fix_first`]) and `s_2..s_Q`, `6(N−1) + (Q−1)` in all,
/// started from the first track's initial poses and `s_q = 1`. The scalars are
/// optimised as `ln s_q`, so they stay positive without bounds or clamping.
/// The cost is [`super::smooth_track`]'s summed over all tracks, with the
/// smoothness terms (velocity and acceleration) on the shared motion; with
/// Q = 1 it is the smoothing.
///
/// The initial poses of tracks 2..Q other than frame 1 are not used (they are
/// what the adjustment replaces). The frame-1 poses stay the rigid offsets
/// even when the first frame is free.
///
/// Errors: no tracks, tracks of different lengths, a malformed track (see
/// [`super::smooth_track`]), unusable intrinsics or options, or a
/// correspondence at or behind the camera at the start.
pub fn bundle_adjust(
    tracks: &[BundleTrack],
    k: &Intrinsics,
    opts: &SmoothOptions,
) -> Result<BundleResult, SolveError> {
    opts.validate()?;
    k.validate()?;
    let Some(reference) = tracks.first() else {
        return Err(SolveError::InvalidInput(
            "bundle adjustment needs at least one track".into(),
        ));
    };
    let n_frames = reference.init.len();
    for (q, tr) in tracks.iter().enumerate() {
        validate_track(&tr.correspondences, &tr.init, &format!("track {q}"))?;
        if tr.init.len() != n_frames {
            return Err(SolveError::InvalidInput(format!(
                "track {q} has {} frames, track 0 has {n_frames}",
                tr.init.len()
            )));
        }
    }
    let q_count = tracks.len();
    let t11 = reference.init[0];
    let r11t = t11.r.transpose();
    let mut problem = Problem::new(k, *opts, n_frames, q_count);
    for (q, tr) in tracks.iter().enumerate() {
        let first = tr.init[0];
        if q > 0 {
            problem.set_offset(q, r11t * t11.t);
        }
        for (n, frame) in tr.correspondences.iter().enumerate() {
            for c in frame.iter().filter(|c| c.usable()) {
                // The point of proxy q in the first proxy's frame at frame 1,
                // before depth scaling: Y = s a − b.
                let a = if q == 0 {
                    c.object
                } else {
                    r11t * first.apply(&c.object)
                };
                problem.push(n, q, a, c);
            }
        }
    }
    problem.finish();
    let state = State {
        poses: reference.init.clone(),
        log_scales: vec![0.0; q_count - 1],
    };
    problem.check_start(&state)?;
    let out = problem.run(state);

    let mut scales = vec![1.0];
    scales.extend(out.state.log_scales.iter().map(|&l| math::exp(l)));
    let mut scale_std = vec![0.0];
    scale_std.extend(
        out.log_scale_std
            .iter()
            .zip(&scales[1..])
            .map(|(sd, s)| sd * s),
    );
    let motion = &out.state.poses;
    let poses: Vec<Vec<Pose>> = tracks
        .iter()
        .enumerate()
        .map(|(q, tr)| {
            if q == 0 {
                return motion.clone();
            }
            let s = scales[q];
            let first = tr.init[0];
            let d_r = r11t * first.r;
            let d_t: Vector3<f64> = r11t * (first.t * s - t11.t);
            motion
                .iter()
                .map(|p| Pose::new(p.r * d_r, (p.r * d_t + p.t) / s))
                .collect()
        })
        .collect();
    Ok(BundleResult {
        poses,
        scales,
        scale_std,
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
    use crate::pnp::{Correspondence, RobustLoss};
    use crate::pose::rotation_angle;
    use crate::refine::smooth_track;
    use crate::refine::synth::{mean_errors, per_frame, rigid_body, setup};

    const QUERIES: [(f64, f64); 3] = [(256.0, 256.0), (330.0, 210.0), (190.0, 300.0)];
    const DEPTHS: [f64; 3] = [1.0, 1.3, 0.8];

    /// Tracks as the per-query pipeline would hand them over: correspondences
    /// and per-frame PnP poses, frame 1 exact (the canonical pose).
    fn tracks(q: usize, n: usize, sigma: f64, seed: u64) -> (Vec<Vec<Pose>>, Vec<BundleTrack>) {
        let (k, _) = setup();
        let data = rigid_body(&QUERIES[..q], &DEPTHS[..q], n, sigma, seed);
        let truths = data.iter().map(|d| d.0.clone()).collect();
        let tracks = data
            .into_iter()
            .map(|(truth, correspondences)| {
                let init = per_frame(&correspondences, &truth, &k);
                BundleTrack {
                    correspondences,
                    init,
                }
            })
            .collect();
        (truths, tracks)
    }

    #[test]
    fn recovers_depth_scalars_and_beats_single_query_smoothing() {
        let (k, _) = setup();
        let opts = SmoothOptions::default();
        for q in [2, 3] {
            for (seed, sigma) in [(1, 0.5), (2, 1.0), (3, 1.0)] {
                let (truth, tr) = tracks(q, 49, sigma, seed);
                let ba = bundle_adjust(&tr, &k, &opts).unwrap();
                let single = smooth_track(&tr[0].correspondences, &tr[0].init, &k, &opts).unwrap();
                let ba_err = mean_errors(&ba.poses[0], &truth[0]);
                let single_err = mean_errors(&single.poses, &truth[0]);
                eprintln!(
                    "Q {q}, sigma {sigma}: scales {:?} ± {:?} ({} it); rotation error BA {:.3}°, \
                     single {:.3}°",
                    ba.scales, ba.scale_std, ba.iterations, ba_err.0, single_err.0
                );
                assert!(ba.converged && ba.final_cost < ba.initial_cost);
                assert_eq!(ba.scales[0], 1.0);
                for (j, depth) in DEPTHS.iter().enumerate().take(q).skip(1) {
                    let err = (ba.scales[j] - depth).abs();
                    assert!(
                        err < 0.02 * depth,
                        "Q {q} track {j}: {} vs {depth}",
                        ba.scales[j]
                    );
                    // The reported uncertainty is in line with the actual error.
                    assert!(err < 5.0 * ba.scale_std[j]);
                }
                assert!(
                    ba_err.0 < 0.8 * single_err.0,
                    "{ba_err:?} vs {single_err:?}"
                );
                for j in 0..q {
                    // Frame 1 is held: every track keeps its canonical pose.
                    assert!((ba.poses[j][0].t - tr[j].init[0].t).norm() < 1e-12);
                    assert!(rotation_angle(&ba.poses[j][0].r, &tr[j].init[0].r) < 1e-12);
                    let per_frame = mean_errors(&tr[j].init, &truth[j]);
                    let fused = mean_errors(&ba.poses[j], &truth[j]);
                    assert!(fused.0 < per_frame.0 && fused.1 < per_frame.1, "track {j}");
                }
            }
        }
    }

    #[test]
    fn noise_free_data_give_exact_scalars_and_motion() {
        let (k, _) = setup();
        let (truth, mut tr) = tracks(3, 20, 0.0, 4);
        // Start the shared motion away from the truth.
        let mut rng = crate::refine::synth::Gauss(8);
        for p in tr[0].init.iter_mut().skip(1) {
            *p = p.perturbed(&rng.vec3(0.03), &rng.vec3(0.01));
        }
        let opts = SmoothOptions {
            loss: RobustLoss::L2,
            ..crate::refine::synth::no_prior()
        };
        let ba = bundle_adjust(&tr, &k, &opts).unwrap();
        assert!(ba.converged, "{ba:?}");
        for j in 0..3 {
            assert!((ba.scales[j] - DEPTHS[j]).abs() < 1e-9, "{:?}", ba.scales);
            for (a, b) in ba.poses[j].iter().zip(&truth[j]) {
                assert!(rotation_angle(&a.r, &b.r) < 1e-9 && (a.t - b.t).norm() < 1e-9);
            }
        }
        // The first frame may be freed too; it stays where the data put it.
        let free = SmoothOptions {
            fix_first: false,
            ..opts
        };
        let ba = bundle_adjust(&tr, &k, &free).unwrap();
        assert!(ba.converged);
        assert!((ba.scales[1] - DEPTHS[1]).abs() < 1e-8, "{:?}", ba.scales);
        assert!(ba.rot_std_deg[0] > 0.0 && ba.rot_std_deg[0].is_finite());
    }

    #[test]
    fn one_track_is_the_smoothing() {
        let (k, _) = setup();
        let (_, tr) = tracks(1, 30, 0.8, 6);
        let opts = SmoothOptions::default();
        let ba = bundle_adjust(&tr, &k, &opts).unwrap();
        let sm = smooth_track(&tr[0].correspondences, &tr[0].init, &k, &opts).unwrap();
        assert_eq!(ba.poses[0], sm.poses);
        assert_eq!(ba.final_cost, sm.final_cost);
        assert_eq!(ba.rot_std_deg, sm.rot_std_deg);
        assert_eq!(ba.scales, vec![1.0]);
    }

    #[test]
    fn malformed_tracks_are_errors() {
        let (k, _) = setup();
        let (_, tr) = tracks(2, 10, 0.5, 7);
        let opts = SmoothOptions::default();
        assert!(bundle_adjust(&[], &k, &opts).is_err());
        let mut short = tr.clone();
        short[1].init.pop();
        short[1].correspondences.pop();
        assert!(bundle_adjust(&short, &k, &opts).is_err());
        let mut mismatch = tr.clone();
        mismatch[1]
            .correspondences
            .push(Vec::<Correspondence>::new());
        assert!(bundle_adjust(&mismatch, &k, &opts).is_err());
        let mut nan = tr.clone();
        nan[1].init[0].r[(0, 0)] = f64::NAN;
        assert!(bundle_adjust(&nan, &k, &opts).is_err());
    }
}
