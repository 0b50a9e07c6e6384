//! Long synthetic trajectories cut into generation windows (issue #13), for
//! `examples/chain_report.rs` and `tests/chain_regression.rs`.
//!
//! A trajectory is a smooth random 6-DoF motion of `n` frames (300, 1,000)
//! of the sample kinds' speeds, its depth and image position wandering
//! slowly (depth about 0.55–1.8 of frame 1's), frame 1 the canonical pose of
//! a random query. It is cut into windows of 49 frames overlapping by one
//! (`proxypose_solver::chain::window_ranges`), and each window is rendered
//! as its own proxy, exactly as the chained generation makes them, in order:
//! window `w`'s query `q` is the pixel of the cube centre of window `w − 1`'s
//! *track* at its last frame (window 0's the true query), its cube starts
//! from the canonical pose `C_0 = canonical(q)` at unit depth and then moves
//! rigidly with the surface point under `q` (docs/long-videos.md). That point
//! is taken at the true centre's depth `z_s` on `q`'s ray, `X = z_s C_0.t`,
//! offset `d = R_sᵀ (X − t_s)` from the true centre in the surface's frame
//! (zero when the previous track is exact); with `T_n = (R_n, t_n)` the true
//! pose and `s` the window's first frame, its frame `j` shows
//! `C_j = (R_{s+j} R_sᵀ C_0.R, (t_{s+j} + R_{s+j} d) / z_s)`. The chained
//! track is scored against the true centre, so a query error of one window
//! stays in the track as the real pipeline's does. Each window is degraded
//! as a sequence of `synth_seq` of the same kind, with its own draws: each
//! window is a separate generation.
#![allow(dead_code)]

use nalgebra::{Vector2, Vector3};
use proxypose_solver::chain::{chain_tracks, window_ranges, ChainedTrack, WINDOW_FRAMES};
use proxypose_solver::math;
use proxypose_solver::pose::so3_exp;
use proxypose_solver::synth::Rng;
use proxypose_solver::track::{TrackResult, Tracker, TrackerOptions};
use proxypose_solver::{canonical_pose, Cube, Intrinsics, Pose, RgbImage};

use super::synth_seq::{range, render_proxy, unit, wave, Kind, Params};

/// The kinds of the long trajectories: the sample kinds of motion and
/// damage (a far-receding window makes no sense for a track that wanders
/// in depth).
pub const KINDS: [Kind; 6] = [
    Kind::Clean,
    Kind::Soft,
    Kind::Diffusion,
    Kind::Fast,
    Kind::Dropout,
    Kind::Slow,
];

/// The smooth true trajectory of `n` frames from `p0`.
fn long_motion(rng: &mut Rng, kind: Kind, p0: &Pose, n: usize) -> Vec<Pose> {
    let speed = match kind {
        Kind::Fast => range(rng, 7.0, 13.0),
        Kind::Slow => range(rng, 0.8, 2.0),
        _ => range(rng, 2.5, 5.5),
    };
    let (a0, a1, a2) = (unit(rng), unit(rng), unit(rng));
    let (w1, w2, w3) = (wave(rng), wave(rng), wave(rng));
    let (wx, wy, wz) = (wave(rng), wave(rng), wave(rng));
    let lateral = if kind == Kind::Fast { 0.12 } else { 0.08 };
    let a_start = p0.t.x / p0.t.z;
    let b_start = p0.t.y / p0.t.z;
    let mut r = p0.r;
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let s = i as f64;
        if i > 0 {
            let axis = (a0 + 0.6 * w1(s) * a1 + 0.6 * w2(s) * a2).normalize();
            let w = axis * (speed * (1.0 + 0.3 * w3(s))).to_radians();
            r = so3_exp(&w) * r;
        }
        // Depth and image position wander on periods 3x the waves' (75-360
        // frames), relative to where they start so that frame 1 is canonical.
        let z = math::exp(0.35 * (wz(s / 3.0) - wz(0.0)));
        let a = (a_start + lateral * (wx(s / 3.0) - wx(0.0))).clamp(-0.24, 0.24);
        let b = (b_start + lateral * (wy(s / 3.0) - wy(0.0))).clamp(-0.24, 0.24);
        let t = if i == 0 {
            p0.t
        } else {
            Vector3::new(a * z, b * z, z)
        };
        out.push(Pose::new(if i == 0 { p0.r } else { r }, t));
    }
    out
}

/// A long true trajectory.
pub struct LongTruth {
    pub kind: Kind,
    pub seed: u64,
    pub intrinsics: Intrinsics,
    pub cube: Cube,
    /// Frame 1's query (window 0's).
    pub query: [f64; 2],
    /// True poses of the whole trajectory (window 0's cube).
    pub truth: Vec<Pose>,
}

/// One window's proxy.
pub struct Window {
    /// Source frames `[first, last]`.
    pub frames: [usize; 2],
    /// Its query.
    pub query: [f64; 2],
    /// Its cube's true poses (what its proxy means).
    pub poses: Vec<Pose>,
    /// Its proxy frames.
    pub images: Vec<RgbImage>,
    /// Faded frames (window indices).
    pub dropped: Vec<usize>,
    /// Its degradation draws.
    pub params: Params,
}

/// The true trajectory of `n` frames; the same `(kind, seed, n)` gives the
/// same poses.
pub fn long_truth(kind: Kind, seed: u64, n: usize) -> LongTruth {
    let mut rng = Rng::new(seed ^ 0x00c4_a1e5);
    let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
    let cube = Cube::for_image(512, k.fy);
    let query = [range(&mut rng, 180.0, 332.0), range(&mut rng, 180.0, 332.0)];
    let p0 = canonical_pose(&k, Vector2::new(query[0], query[1]));
    let truth = long_motion(&mut rng, kind, &p0, n);
    LongTruth {
        kind,
        seed,
        intrinsics: k,
        cube,
        query,
        truth,
    }
}

/// The true poses of window `[s, e]`'s proxy cube started at query `q`.
pub fn window_poses(k: &Intrinsics, truth: &[Pose], [s, e]: [usize; 2], q: [f64; 2]) -> Vec<Pose> {
    let c0 = canonical_pose(k, Vector2::new(q[0], q[1]));
    let z = truth[s].t.z;
    let d = truth[s].r.transpose() * (c0.t * z - truth[s].t);
    let turn = truth[s].r.transpose() * c0.r;
    (s..=e)
        .map(|i| {
            if i == s {
                c0
            } else {
                Pose::new(truth[i].r * turn, (truth[i].t + truth[i].r * d) / z)
            }
        })
        .collect()
}

/// Window `w` over `range`, started at `q`, rendered and degraded.
pub fn render_window(t: &LongTruth, w: usize, range: [usize; 2], q: [f64; 2]) -> Window {
    let poses = window_poses(&t.intrinsics, &t.truth, range, q);
    let wseed = t.seed.wrapping_mul(7919).wrapping_add(w as u64);
    let mut rng = Rng::new(wseed);
    let mut params = Params::default();
    let (images, dropped) = render_proxy(
        &mut rng,
        t.kind,
        wseed,
        &t.intrinsics,
        &t.cube,
        &poses,
        &mut params,
    );
    Window {
        frames: range,
        query: q,
        poses,
        images,
        dropped,
        params,
    }
}

/// What one window gave.
pub struct WindowRun {
    /// The window (its images dropped after tracking).
    pub window: Window,
    /// Its track.
    pub track: TrackResult,
}

/// The chained generation and tracking of a long trajectory: the windows in
/// order, each started at the pixel of the previous track's last cube
/// centre, tracked with `opts` (given its query, as the generator knows
/// it), then chained with `opts`.
pub fn run_chain(t: &LongTruth, opts: &TrackerOptions) -> (Vec<WindowRun>, ChainedTrack) {
    let k = t.intrinsics;
    let mut runs: Vec<WindowRun> = Vec::new();
    for (w, range) in window_ranges(WINDOW_FRAMES, t.truth.len())
        .into_iter()
        .enumerate()
    {
        let q = match runs.last() {
            None => t.query,
            Some(prev) => {
                let c = k.project(&prev.track.frames.last().unwrap().pose.t);
                [c.x, c.y]
            }
        };
        let mut window = render_window(t, w, range, q);
        let mut tracker = Tracker::new(k, t.cube, Some(q), *opts).unwrap();
        for f in &window.images {
            tracker.push(&f.as_frame()).unwrap();
        }
        let track = tracker.finish().unwrap();
        window.images = Vec::new();
        runs.push(WindowRun { window, track });
    }
    let tracks: Vec<TrackResult> = runs.iter().map(|r| r.track.clone()).collect();
    let chained = chain_tracks(&tracks, opts).unwrap();
    (runs, chained)
}
