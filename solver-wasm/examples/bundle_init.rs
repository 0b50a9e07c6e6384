//! Which poses should start the multi-query bundle adjustment: the tracks'
//! smoothed poses or their per-frame ones? Renders pairs of proxies of one
//! rigid surface (a seeded synthetic sequence of tests/synth_seq and a second
//! proxy rigidly attached to it at another query pixel and depth, degraded
//! alike), tracks each with the default tracker, bundles them with both
//! starts and prints the errors against the truth, iterations and costs:
//! `cargo run --release -p proxypose-solver --example bundle_init -- [--n N] [--seed S]`.
#[path = "../tests/synth_seq/mod.rs"]
mod synth_seq;

use nalgebra::Vector2;
use proxypose_solver::math;
use proxypose_solver::metrics::{evaluate, EvalOptions};
use proxypose_solver::synth::{add_gaussian_noise, chroma_420_round_trip, gaussian_blur, Rng};
use proxypose_solver::track_bundle::{bundle_tracks_from, BundleInit, BundledTracks};
use proxypose_solver::{
    canonical_pose, AntiAlias, Pose, Renderer, TrackResult, Tracker, TrackerOptions,
};
use synth_seq::{generate, Kind};

const KINDS: [Kind; 6] = [
    Kind::Clean,
    Kind::Soft,
    Kind::Diffusion,
    Kind::Fast,
    Kind::Dropout,
    Kind::Slow,
];

fn track(
    frames: &[proxypose_solver::RgbImage],
    s: &synth_seq::Sequence,
    q: [f64; 2],
) -> TrackResult {
    let mut t = Tracker::new(s.intrinsics, s.cube, Some(q), TrackerOptions::default()).unwrap();
    for f in frames {
        t.push(&f.as_frame()).unwrap();
    }
    t.finish().unwrap()
}

/// The poses of a proxy at `query` whose true depth is `scale` times the
/// first's, moving rigidly with it, drawn at unit depth (as generated).
fn companion(s: &synth_seq::Sequence, query: [f64; 2], scale: f64) -> Option<Vec<Pose>> {
    let k = &s.intrinsics;
    let p0 = canonical_pose(k, Vector2::new(query[0], query[1]));
    let real0 = Pose::new(p0.r, p0.t * scale);
    let inv = s.truth[0].inverse();
    let poses: Vec<Pose> = s
        .truth
        .iter()
        .map(|p| {
            let real = p.compose(&inv).compose(&real0);
            Pose::new(real.r, real.t / scale)
        })
        .collect();
    let inside = poses.iter().all(|p| {
        s.cube.vertices().iter().all(|v| {
            let x = p.apply(v);
            let px = k.project(&x);
            x.z > 0.1
                && px.x > 6.0
                && px.y > 6.0
                && px.x < f64::from(k.width) - 6.0
                && px.y < f64::from(k.height) - 6.0
        })
    });
    inside.then_some(poses)
}

struct Scores {
    scale_err: f64,
    are: [f64; 2],
    ate_mm: [f64; 2],
    iterations: usize,
    final_cost: f64,
    converged: bool,
}

fn score(b: &BundledTracks, truth: [&[Pose]; 2], scale: f64) -> Scores {
    let k = b.tracks[0].intrinsics;
    let m: Vec<_> = (0..2)
        .map(|q| evaluate(&b.tracks[q].poses(), truth[q], &k, &EvalOptions::default()).unwrap())
        .collect();
    Scores {
        scale_err: (b.scales[1] - scale).abs() / scale,
        are: [m[0].are_deg, m[1].are_deg],
        ate_mm: [m[0].ate_mm, m[1].ate_mm],
        iterations: b.iterations,
        final_cost: b.final_cost,
        converged: b.converged,
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str, default: u64| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .and_then(|v| v.parse().ok())
            .unwrap_or(default)
    };
    let n = arg("--n", 24) as usize;
    let base = arg("--seed", 7);
    let opts = TrackerOptions::default();
    let mut sums = [[0.0f64; 6]; 2];
    let mut worse_cost = [0usize; 2];
    let mut not_converged = [0usize; 2];
    let mut done = 0;
    println!(
        "{:<10} {:>5} {:>6} | {:>9} {:>13} {:>13} {:>5} {:>10} | {:>9} {:>13} {:>13} {:>5} {:>10}",
        "kind",
        "seed",
        "scale",
        "smoothed:Δs",
        "ARE 0/1 °",
        "ATE 0/1 mm",
        "it",
        "cost",
        "per-frame:Δs",
        "ARE 0/1 °",
        "ATE 0/1 mm",
        "it",
        "cost"
    );
    let mut i = 0u64;
    while done < n {
        let kind = KINDS[done % KINDS.len()];
        let seed = base * 1000 + i;
        i += 1;
        let s = generate(kind, seed);
        let mut rng = Rng::new(seed ^ 0x5eed);
        let scale = 0.8 + 0.5 * rng.uniform();
        let dir = std::f64::consts::TAU * rng.uniform();
        let dist = 40.0 + 40.0 * rng.uniform();
        let q2 = [
            s.query[0] + dist * math::cos(dir),
            s.query[1] + dist * math::sin(dir),
        ];
        let Some(poses2) = companion(&s, q2, scale) else {
            continue;
        };
        let mut renderer = Renderer::new();
        let frames2: Vec<_> = poses2
            .iter()
            .enumerate()
            .map(|(f, p)| {
                let img = renderer.render(&s.cube, p, &s.intrinsics, AntiAlias::Supersample(2));
                let img = gaussian_blur(&img, s.params.blur);
                let img = add_gaussian_noise(&img, s.params.noise, seed * 7919 + f as u64);
                chroma_420_round_trip(&img)
            })
            .collect();
        let tracks = [track(&s.frames, &s, s.query), track(&frames2, &s, q2)];
        let truth = [s.truth.as_slice(), poses2.as_slice()];
        let out: Vec<Scores> = [BundleInit::Smoothed, BundleInit::PerFrame]
            .iter()
            .map(|&init| {
                score(
                    &bundle_tracks_from(&tracks, &opts, init).unwrap(),
                    truth,
                    scale,
                )
            })
            .collect();
        let line = |s: &Scores| {
            format!(
                "{:>9.4} {:>6.3}/{:<6.3} {:>6.2}/{:<6.2} {:>5} {:>10.1}{}",
                s.scale_err,
                s.are[0],
                s.are[1],
                s.ate_mm[0],
                s.ate_mm[1],
                s.iterations,
                s.final_cost,
                if s.converged { " " } else { "!" }
            )
        };
        println!(
            "{:<10} {:>5} {:>6.3} | {} | {}",
            kind.name(),
            seed,
            scale,
            line(&out[0]),
            line(&out[1])
        );
        for (j, o) in out.iter().enumerate() {
            let v = [
                o.scale_err,
                o.are[0],
                o.are[1],
                o.ate_mm[0],
                o.ate_mm[1],
                o.iterations as f64,
            ];
            for (a, b) in sums[j].iter_mut().zip(v) {
                *a += b;
            }
            if !o.converged {
                not_converged[j] += 1;
            }
        }
        let (c0, c1) = (out[0].final_cost, out[1].final_cost);
        if c0 > c1 * (1.0 + 1e-6) {
            worse_cost[0] += 1;
        }
        if c1 > c0 * (1.0 + 1e-6) {
            worse_cost[1] += 1;
        }
        done += 1;
    }
    for (j, name) in ["smoothed", "per-frame"].iter().enumerate() {
        let m: Vec<f64> = sums[j].iter().map(|v| v / done as f64).collect();
        println!(
            "{name:<10} mean over {done} pairs: |Δs|/s {:.4}, ARE {:.3}/{:.3}°, ATE {:.2}/{:.2} mm, \
             {:.1} iterations; higher final cost than the other start on {} pairs; not converged on {}",
            m[0], m[1], m[2], m[3], m[4], m[5], worse_cost[j], not_converged[j]
        );
    }
}
