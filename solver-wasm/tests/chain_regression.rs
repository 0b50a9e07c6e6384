//! Long videos (issue #13): synthetic 300-frame trajectories of the sample
//! kinds, cut into seven 49-frame windows overlapping by one, each rendered
//! as its own proxy re-canonicalised at the previous track's cube centre
//! (tests/chain_seq), tracked, chained and scored against the whole ground
//! truth. Holds the chained track's ARE ≤ 1.5° and no frame beyond 5°.

mod chain_seq;
mod synth_seq;

use chain_seq::{long_truth, run_chain};
use proxypose_solver::chain::MeasuredDrift;
use proxypose_solver::metrics::{evaluate, EvalOptions};
use proxypose_solver::track::TrackerOptions;
use synth_seq::Kind;

/// Seed of the held cases (the report's default).
const SEED: u64 = 1;

fn check(kind: Kind) {
    let t = long_truth(kind, SEED, 300);
    let (runs, c) = run_chain(&t, &TrackerOptions::default());
    assert_eq!(runs.len(), 7);
    assert_eq!(c.track.frames.len(), 300);
    let m = evaluate(&c.poses(), &t.truth, &t.intrinsics, &EvalOptions::default()).unwrap();
    let d = MeasuredDrift::of(&m.per_frame);
    println!(
        "{}: ATE {:.2} mm, ARE {:.3} deg, RPE-t {:.2} mm, RPE-r {:.3} deg, max {:.2} deg, drift \
         {:.3} deg / {:.2} mm per 100 frames (windows' own 1-sigma: {:.3} deg per 100)",
        kind.name(),
        m.ate_mm,
        m.are_deg,
        m.rpe_t_mm,
        m.rpe_r_deg,
        m.max_rot_err_deg,
        d.rot_deg_per_100,
        d.trans_per_100 * 1000.0,
        c.drift.rot_std_deg_per_100
    );
    assert!(m.are_deg <= 1.5, "{}: ARE {}", kind.name(), m.are_deg);
    assert!(
        m.max_rot_err_deg <= 5.0,
        "{}: max {}",
        kind.name(),
        m.max_rot_err_deg
    );
    // Window bookkeeping: every window after the first starts on the last
    // frame of the one before, and its frames say so.
    for (w, cw) in c.windows.iter().enumerate() {
        assert_eq!(cw.frames[0], 48 * w);
        if w > 0 {
            assert!(c.frames[cw.frames[0]].overlap);
            assert_eq!(c.frames[cw.frames[0] + 1].window, w);
        }
    }
}

#[test]
fn long_clean_300() {
    check(Kind::Clean);
}

#[test]
fn long_diffusion_300() {
    check(Kind::Diffusion);
}

#[test]
fn long_dropout_300() {
    check(Kind::Dropout);
}

#[test]
fn long_truth_is_deterministic_and_windows_start_canonical() {
    let a = long_truth(Kind::Soft, SEED, 120);
    let b = long_truth(Kind::Soft, SEED, 120);
    assert_eq!(a.truth, b.truth);
    // A window started at the true centre's pixel shows the true motion
    // relative to its first frame, at unit depth there.
    let k = a.intrinsics;
    let c = k.project(&a.truth[48].t);
    let p = chain_seq::window_poses(&k, &a.truth, [48, 96], [c.x, c.y]);
    let rel = |x: &proxypose_solver::Pose, y: &proxypose_solver::Pose| x.r * y.r.transpose();
    let z = a.truth[48].t.z;
    for j in [1, 20, 48] {
        let want = rel(&a.truth[48 + j], &a.truth[48]);
        assert!((rel(&p[j], &p[0]) - want).norm() < 1e-9);
        assert!((p[j].t * z - a.truth[48 + j].t).norm() < 1e-9);
    }
}
