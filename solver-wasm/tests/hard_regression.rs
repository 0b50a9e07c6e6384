//! The harder damage kinds of tests/synth_seq (`Kind::HARD`: decoder ringing,
//! chroma bleed, non-rigid wobble, flicker on a textured background, spin to
//! 20°/frame, motion blur, a blob erasing part of the cube, 256×256, 121
//! frames), two seeded sequences of each as `examples/synthetic_report --set
//! hard` makes them, tracked with the default options: each kind's mean ARE
//! and every frame's rotation error are held, and every frame more than 3°
//! off must be flagged suspect. Bounds are about 1.5× what the tracker gets
//! now (docs/measurements.md, Harder damage).

mod synth_seq;

use proxypose_solver::metrics::{evaluate, EvalOptions, Metrics};
use proxypose_solver::track::{TrackResult, TrackerOptions};
use synth_seq::{generate, spec_in, track, Kind};

/// The report's default base seed: sequence `index` is the same as there.
const BASE_SEED: u64 = 1;

fn run(index: usize) -> (Metrics, TrackResult) {
    run_in(BASE_SEED, index)
}

/// Sequence `index` of the report's `--seed base`.
fn run_in(base: u64, index: usize) -> (Metrics, TrackResult) {
    let (kind, seed) = spec_in(&Kind::HARD, base, index);
    let s = generate(kind, seed);
    let r = track(&s, TrackerOptions::default());
    let m = evaluate(&r.poses(), &s.truth, &s.intrinsics, &EvalOptions::default()).unwrap();
    println!(
        "seed {base} #{index} {}: ATE {:.2} mm, ARE {:.3} deg, RPE-r {:.3} deg, 2D {:.3} px, max {:.2} deg",
        kind.name(),
        m.ate_mm,
        m.are_deg,
        m.rpe_r_deg,
        m.dist_2d_px,
        m.max_rot_err_deg
    );
    (m, r)
}

/// Tracks the first two sequences of `kind` (in the report's order) on two
/// threads and checks: mean ARE below `are_deg`, mean ATE below `ate_mm`,
/// every frame within `max_deg`, and no frame beyond 3° unflagged.
fn check(kind: Kind, ate_mm: f64, are_deg: f64, max_deg: f64) {
    let p = Kind::HARD.iter().position(|&k| k == kind).unwrap();
    let idx = [p, p + Kind::HARD.len()];
    let out: Vec<(Metrics, TrackResult)> = std::thread::scope(|s| {
        let hs = idx.map(|i| s.spawn(move || run(i)));
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let mean = |f: fn(&Metrics) -> f64| out.iter().map(|(m, _)| f(m)).sum::<f64>() / 2.0;
    let (are, ate) = (mean(|m| m.are_deg), mean(|m| m.ate_mm));
    assert!(are < are_deg, "{}: mean ARE {are:.3}", kind.name());
    assert!(ate < ate_mm, "{}: mean ATE {ate:.2}", kind.name());
    for ((m, r), i) in out.iter().zip(idx) {
        assert!(
            m.max_rot_err_deg < max_deg,
            "#{i} {}: max {:.2} deg",
            kind.name(),
            m.max_rot_err_deg
        );
        for (e, f) in m.per_frame.iter().zip(&r.frames) {
            let err = e.rot_deg.unwrap_or(0.0);
            assert!(
                err <= 3.0 || f.suspect,
                "#{i} {} frame {}: {err:.2} deg unflagged",
                kind.name(),
                f.index
            );
        }
    }
}

/// Sequence `index` alone: every frame within `max_deg`, none beyond 3°
/// unflagged.
fn check_one(index: usize, max_deg: f64) {
    check_one_in(BASE_SEED, index, max_deg);
}

/// [`check_one`] on sequence `index` of the report's `--seed base`.
fn check_one_in(base: u64, index: usize, max_deg: f64) {
    let (m, r) = run_in(base, index);
    assert!(
        m.max_rot_err_deg < max_deg,
        "#{index}: max {:.2} deg",
        m.max_rot_err_deg
    );
    assert_eq!(
        unflagged_beyond_3_deg(&m, &r),
        Vec::<usize>::new(),
        "#{index}: frames beyond 3° unflagged"
    );
}

fn unflagged_beyond_3_deg(m: &Metrics, r: &TrackResult) -> Vec<usize> {
    m.per_frame
        .iter()
        .zip(&r.frames)
        .filter(|(e, f)| e.rot_deg.unwrap_or(0.0) > 3.0 && !f.suspect)
        .map(|(_, f)| f.index)
        .collect()
}

#[test]
fn ringing() {
    check(Kind::Ringing, 2.0, 0.2, 2.0);
}

/// And sequence #55: the blurred chroma leaves a band of each face's outer
/// pixels outside the colour threshold (this kind's frame 1 shows 1.6–2.6
/// px, the sample videos about 0.5), and once the cube recedes its faces of
/// 500–900 px² were labelled too thinly to pass as quads: a lone face ended
/// the track 14.4° off. Frame 1's erosion now loosens the threshold
/// (`TrackerOptions::max_color_erosion_px`): 4.51° at worst, in a flagged
/// single-face run.
#[test]
fn bleed() {
    check(Kind::Bleed, 3.0, 0.45, 5.0);
    check_one(55, 5.0);
}

/// Non-rigid corners: the rigid fit cannot follow them, so the bounds are
/// those of what it gets (mean ARE 1.43° on these two), not the 0.5°.
///
/// And sequence #74 of seed 2: its corners are off the same way for tens of
/// frames, which smoothing does not average away, and 31 frames 3–3.9° off
/// read a smoothed uncertainty of 0.3–0.5°, unflagged. The flag now widens
/// the uncertainty for the misfit that persists
/// (`TrackerOptions::suspect_persistent_rot_std_deg`).
#[test]
fn wobble() {
    check(Kind::Wobble, 8.0, 1.7, 4.0);
    check_one_in(2, 74, 5.0);
}

#[test]
fn flicker() {
    check(Kind::Flicker, 1.0, 0.26, 2.0);
}

/// And sequence #103 (14.9°/frame): its final run sees one face nearly
/// face-on, whose tilt the stiff rotation prior extrapolated to 6.37° off by
/// the last frame; the final run's prior now follows the track's own angular
/// acceleration (`TrackerOptions::motion_prior_min_scale`), the 90th
/// percentile of its two-face frames': 2.62°.
#[test]
fn spin() {
    check(Kind::Spin, 1.0, 0.16, 3.0);
    let (m, _) = run(103);
    assert!(
        m.max_rot_err_deg < 5.0,
        "#103: max {:.2}",
        m.max_rot_err_deg
    );
}

#[test]
fn motion_blur() {
    check(Kind::MotionBlur, 3.0, 0.4, 2.0);
}

/// And sequence #79 of seed 2: a cube receding to depth 2.2 in 256×256
/// frames, whose last faces have 11–18 px edges. The margins at both ends of
/// each edge left them few scanlines or none, and the edges that fell back
/// to the coarse polygon put the lone faces 4–6% too far: ATE 26.9 mm. A
/// small face's edges are now retried nearer the corners
/// (`SMALL_FACE_EDGE_PX` in `detect::refine`): 7.0 mm.
#[test]
fn lowres() {
    check(Kind::LowRes, 3.3, 0.55, 5.0);
    let (m, _) = run_in(2, 79);
    assert!(m.ate_mm < 10.0, "seed 2 #79: ATE {:.2} mm", m.ate_mm);
}

#[test]
fn long() {
    check(Kind::Long, 1.0, 0.2, 1.5);
}

/// Sequence #33: a blob erases most of the green face for a few frames and
/// leaves a 561 px² fragment of it; fitted alone it threw the pose 0.6 m off
/// and the velocity with it, and the track came back 90° turned (ARE 53.8°).
/// Fragments far smaller than their face's prediction are now left out
/// (`TrackerOptions::min_area_ratio`): ARE 0.24°, max 2.2°.
///
/// And sequence #87: after the blob, a lone face's re-solve took one of its
/// turns about its normal at random (180°), and the track alternated between
/// the two for the rest of the video, 180° off on every other frame,
/// unflagged. The re-solve now keeps the turn nearest the prediction
/// (`FrameSolver::solve_quads_near`).
///
/// And sequences #69 and #87 again: a fragment of a face (1,154 px² of
/// 1,952; 763 of 1,850), the only quad of a frame after frames without any,
/// was fitted as the whole face, 0.3–0.55 of the depth behind the cube, and
/// the smoothing followed it: ATE 32.3 and 22.4 mm. A lone face that far
/// from the prediction is now left out (`TrackerOptions::max_lone_face_jump`).
#[test]
fn partial() {
    check(Kind::Partial, 1.1, 0.25, 3.5);
    let (m, _) = run(33);
    assert!(m.max_rot_err_deg < 3.5, "#33: max {:.2}", m.max_rot_err_deg);
    check_one(87, 3.0);
    for i in [69, 87] {
        let (m, _) = run(i);
        assert!(m.ate_mm < 5.0, "#{i}: ATE {:.2} mm", m.ate_mm);
    }
}
