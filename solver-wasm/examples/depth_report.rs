//! Metric depth from a depth map (issue #19): seeded synthetic tracks of the
//! sample kinds (tests/synth_seq, 49 frames; tests/chain_seq, chained
//! windows of a long trajectory) with depth maps made from the ground truth
//! (tests/depth_seq: a random true scale of 0.5–3 m, 3–10 % per-pixel noise,
//! a 2 % smooth bias, holes). Prints per track:
//! - the metric ATE without any alignment (mm) with the map setting the
//!   scale only, and with the map's per-frame prior as well;
//! - the mean metric depth error `|s z / (s_true z_true) − 1|` (%), scale
//!   only and with the prior (which also refines the scale);
//! - the mean relative depth error `|z / z_true − 1|` (%) without a map
//!   (the unitless track against the unitless truth), with a good map's
//!   prior, and with a map wrongly scaled by 20 % from the middle frame on;
//! - the frames whose prior was on (good map, wrong map).
//!
//! `--samples` adds the six sample proxy videos (`../shared/data/cases`,
//! decoded with the ffmpeg command line), their `gt.json` poses making the
//! maps.
//!
//! `--proxy-drift X` renders each 49-frame proxy from poses whose depth
//! drifts from the truth, linearly to a factor 1 + X at the last frame (a
//! generated cube that grows or shrinks against the surface it follows),
//! still scored against the truth: the error a map can correct.
//!
//! `cargo run --release -p proxypose-solver --example depth_report -- [--seeds S]
//! [--kind clean|soft|diffusion|fast|dropout|slow|far] [--chain-frames N] [--chain-seeds S]
//! [--threads T] [--proxy-drift X] [--samples]` (`--chain-frames 0` skips the chained tracks).
#[path = "../tests/chain_seq/mod.rs"]
mod chain_seq;
#[path = "../tests/common/mod.rs"]
mod common;
#[path = "../tests/depth_seq/mod.rs"]
mod depth_seq;
#[path = "../tests/synth_seq/mod.rs"]
mod synth_seq;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use chain_seq::{long_truth, run_chain};
use depth_seq::{depth_error, depth_maps, metric_ate_mm, MapSpec};
use proxypose_solver::chain::{chain_tracks_with_depth, ChainDepth};
use proxypose_solver::synth::Rng;
use proxypose_solver::track::{TrackResult, TrackerOptions};
use proxypose_solver::{DepthInfo, DepthMaps, DepthOptions, Intrinsics, Pose};
use synth_seq::{generate, render_proxy, Kind, Params};

struct Row {
    what: String,
    kind: String,
    seed: u64,
    true_scale: f64,
    ate_scale_only: f64,
    ate_prior: f64,
    mdz_scale_only: f64,
    mdz_prior: f64,
    err_none: f64,
    err_good: f64,
    err_wrong: f64,
    used_good: usize,
    used_wrong: usize,
    frames: usize,
}

/// Mean metric depth error `|s z / (s_true z_true) − 1|`: the track's depth
/// error once a map has made it metric (its scale's error included).
fn metric_depth_error(poses: &[Pose], scale: f64, truth: &[Pose], true_scale: f64) -> f64 {
    poses
        .iter()
        .zip(truth)
        .map(|(p, t)| (scale * p.t.z / (true_scale * t.t.z) - 1.0).abs())
        .sum::<f64>()
        / poses.len() as f64
}

/// The track of one map (`prior` on or off): poses and what the map did.
type Applied = (Vec<Pose>, DepthInfo);

fn single(track: &TrackResult, k: &Intrinsics, maps: &DepthMaps, prior: bool) -> Applied {
    let mut t = track.clone();
    let opts = DepthOptions {
        prior,
        ..DepthOptions::default()
    };
    let info = t
        .apply_depth(k, maps, &TrackerOptions::default(), &opts)
        .unwrap();
    (t.poses(), info)
}

fn row(
    what: &str,
    kind: &str,
    seed: u64,
    truth: &[Pose],
    plain: &[Pose],
    k: &Intrinsics,
    apply: &dyn Fn(&DepthMaps, bool) -> Applied,
) -> Row {
    let salt = kind
        .bytes()
        .fold(0u64, |h, b| h.wrapping_mul(131).wrapping_add(u64::from(b)));
    let mut rng = Rng::new(seed ^ 0x5ca1e ^ (salt << 20) ^ truth.len() as u64);
    let good = MapSpec::good(&mut rng);
    let wrong = MapSpec {
        wrong_from: Some((truth.len() / 2, 1.2)),
        ..good
    };
    let good_maps = depth_maps(k, truth, &good, seed);
    let wrong_maps = depth_maps(k, truth, &wrong, seed);
    let (only, only_info) = apply(&good_maps, false);
    let (with, with_info) = apply(&good_maps, true);
    let (bad, bad_info) = apply(&wrong_maps, true);
    Row {
        what: what.into(),
        kind: kind.into(),
        seed,
        true_scale: good.scale_m,
        ate_scale_only: metric_ate_mm(&only, only_info.scale_m, truth, good.scale_m),
        ate_prior: metric_ate_mm(&with, with_info.scale_m, truth, good.scale_m),
        mdz_scale_only: metric_depth_error(&only, only_info.scale_m, truth, good.scale_m),
        mdz_prior: metric_depth_error(&with, with_info.scale_m, truth, good.scale_m),
        err_none: depth_error(plain, truth),
        err_good: depth_error(&with, truth),
        err_wrong: depth_error(&bad, truth),
        used_good: with_info.used,
        used_wrong: bad_info.used,
        frames: truth.len(),
    }
}

fn run_single(kind: Kind, seed: u64, drift: f64) -> Row {
    let mut s = generate(kind, seed);
    if drift != 0.0 {
        let last = (s.truth.len() - 1) as f64;
        let drifted: Vec<Pose> = s
            .truth
            .iter()
            .enumerate()
            .map(|(n, p)| Pose::new(p.r, p.t * (1.0 + drift * n as f64 / last)))
            .collect();
        let mut rng = Rng::new(seed ^ 0xd71f);
        s.frames = render_proxy(
            &mut rng,
            kind,
            seed,
            &s.intrinsics,
            &s.cube,
            &drifted,
            &mut Params::default(),
        )
        .0;
    }
    let opts = TrackerOptions::default();
    let track = synth_seq::track(&s, opts);
    let k = s.intrinsics;
    row(
        "49",
        kind.name(),
        seed,
        &s.truth,
        &track.poses(),
        &k,
        &|maps, prior| single(&track, &k, maps, prior),
    )
}

fn run_chained(kind: Kind, seed: u64, frames: usize) -> Row {
    let t = long_truth(kind, seed, frames);
    let opts = TrackerOptions::default();
    let (runs, plain) = run_chain(&t, &opts);
    let windows: Vec<TrackResult> = runs.iter().map(|r| r.track.clone()).collect();
    let k = t.intrinsics;
    row(
        &format!("{frames}c"),
        kind.name(),
        seed,
        &t.truth,
        &plain.poses(),
        &k,
        &|maps, prior| {
            let d = ChainDepth {
                maps,
                camera: k,
                options: DepthOptions {
                    prior,
                    ..DepthOptions::default()
                },
            };
            let c = chain_tracks_with_depth(&windows, &opts, Some(d)).unwrap();
            let info = c.depth.clone().unwrap();
            (c.poses(), info)
        },
    )
}

fn run_sample(case: &common::Case) -> Row {
    let frames = common::decode(&case.video, case.intrinsics.width, case.intrinsics.height);
    let opts = TrackerOptions::default();
    let track = common::pushed(case, &frames, opts).finish().unwrap();
    let k = case.intrinsics;
    row(
        "sample",
        &case.name,
        1,
        &case.poses,
        &track.poses(),
        &k,
        &|maps, prior| single(&track, &k, maps, prior),
    )
}

fn main() {
    let mut seeds = 2u64;
    let mut chain_frames = 300usize;
    let mut chain_seeds = 1u64;
    let mut kind: Option<Kind> = None;
    let mut threads = 2usize;
    let mut drift = 0.0f64;
    let mut samples = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut val = || args.next().unwrap_or_else(|| panic!("{a} needs a value"));
        match a.as_str() {
            "--seeds" => seeds = val().parse().expect("a count"),
            "--chain-frames" => chain_frames = val().parse().expect("a count"),
            "--chain-seeds" => chain_seeds = val().parse().expect("a count"),
            "--kind" => kind = Some(Kind::parse(&val()).expect("a kind")),
            "--threads" => threads = val().parse().expect("a count"),
            "--proxy-drift" => drift = val().parse().expect("a number"),
            "--samples" => samples = true,
            _ => panic!("unknown argument {a}"),
        }
    }
    let wanted = |k: &Kind| kind.is_none_or(|x| x == *k);
    // (kind, seed, chained frames or 0)
    let mut todo: Vec<(Kind, u64, usize)> = (1..=seeds)
        .flat_map(|s| Kind::ALL.into_iter().map(move |k| (k, s, 0)))
        .filter(|(k, _, _)| wanted(k))
        .collect();
    if chain_frames > 0 {
        todo.extend(
            (1..=chain_seeds)
                .flat_map(|s| {
                    chain_seq::KINDS
                        .into_iter()
                        .map(move |k| (k, s, chain_frames))
                })
                .filter(|(k, _, _)| wanted(k)),
        );
    }
    let cases = if samples {
        common::load_cases()
    } else {
        Vec::new()
    };
    let singles = todo.len();
    let next = AtomicUsize::new(0);
    let done = Mutex::new(Vec::new());
    let start = std::time::Instant::now();
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| loop {
                let j = next.fetch_add(1, Ordering::Relaxed);
                if let Some(case) = j.checked_sub(singles).and_then(|i| cases.get(i)) {
                    let r = run_sample(case);
                    done.lock().unwrap().push((j, r));
                    continue;
                }
                let Some(&(k, seed, frames)) = todo.get(j) else {
                    break;
                };
                let r = if frames == 0 {
                    run_single(k, seed, drift)
                } else {
                    run_chained(k, seed, frames)
                };
                done.lock().unwrap().push((j, r));
            });
        }
    });
    let mut rows = done.into_inner().unwrap();
    rows.sort_by_key(|(j, _)| *j);
    println!(
        "{:6} {:10} {:>4} {:>7} {:>10} {:>10} {:>9} {:>9} {:>9} {:>11}",
        "frames",
        "kind",
        "seed",
        "scale m",
        "ATE s mm",
        "ATE s+p mm",
        "dz none%",
        "dz good%",
        "dz wrong%",
        "used g/w/n"
    );
    for (_, r) in &rows {
        println!(
            "{:6} {:10} {:>4} {:7.3} {:10.2} {:10.2} {:9.2} {:9.2} {:9.2} {:9.2} {:9.2} {:>11}",
            r.what,
            r.kind,
            r.seed,
            r.true_scale,
            r.ate_scale_only,
            r.ate_prior,
            100.0 * r.mdz_scale_only,
            100.0 * r.mdz_prior,
            100.0 * r.err_none,
            100.0 * r.err_good,
            100.0 * r.err_wrong,
            format!("{}/{}/{}", r.used_good, r.used_wrong, r.frames)
        );
    }
    for what in ["49", &format!("{chain_frames}c"), "sample"] {
        let sel: Vec<&Row> = rows
            .iter()
            .map(|(_, r)| r)
            .filter(|r| r.what == what)
            .collect();
        if sel.is_empty() {
            continue;
        }
        let n = sel.len() as f64;
        let mean = |f: &dyn Fn(&Row) -> f64| sel.iter().map(|r| f(r)).sum::<f64>() / n;
        println!(
            "{:6} {:10} {:>4} {:7} {:10.2} {:10.2} {:9.2} {:9.2} {:9.2} {:9.2} {:9.2}",
            what,
            "mean",
            "",
            "",
            mean(&|r| r.ate_scale_only),
            mean(&|r| r.ate_prior),
            100.0 * mean(&|r| r.mdz_scale_only),
            100.0 * mean(&|r| r.mdz_prior),
            100.0 * mean(&|r| r.err_none),
            100.0 * mean(&|r| r.err_good),
            100.0 * mean(&|r| r.err_wrong),
        );
    }
    println!(
        "({} tracks in {:.1} s; ATE s: metric ATE, no alignment, map scale only; s+p: with the \
         prior; mdz: mean metric depth error |s z/(s_true z_true) - 1|, scale only / with the \
         prior; dz: mean |z/z_true - 1| without a map, with a good map's prior, with a map 20 % \
         too deep from the middle frame on; used: frames whose prior was on, good/wrong map, of \
         all)",
        rows.len(),
        start.elapsed().as_secs_f64()
    );
}
