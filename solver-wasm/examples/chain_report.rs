//! Long videos (issue #13): seeded synthetic trajectories of the sample
//! kinds (tests/chain_seq), cut into 49-frame windows overlapping by one,
//! each window rendered as its own proxy re-canonicalised at the previous
//! track's cube centre, tracked, chained (`proxypose_solver::chain`) and
//! scored against the whole ground truth. Prints per trajectory ATE, ARE,
//! RPE-t, RPE-r, 2D-dist, the largest rotation error, the measured drift per
//! 100 frames (slope of the error), the mean rotation error of each 100
//! frames, and the drift the windows' own uncertainties predict:
//! `cargo run --release -p proxypose-solver --example chain_report -- [--frames N]
//! [--seeds S] [--kind clean|soft|diffusion|fast|dropout|slow] [--threads T] [--no-smooth]`.
#[path = "../tests/chain_seq/mod.rs"]
mod chain_seq;
#[path = "../tests/synth_seq/mod.rs"]
mod synth_seq;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use chain_seq::{long_truth, run_chain, KINDS};
use proxypose_solver::chain::{ChainDrift, MeasuredDrift};
use proxypose_solver::metrics::{evaluate, EvalOptions, Metrics};
use proxypose_solver::track::TrackerOptions;
use synth_seq::Kind;

struct Outcome {
    kind: Kind,
    seed: u64,
    windows: usize,
    metrics: Metrics,
    drift: MeasuredDrift,
    predicted: ChainDrift,
    window_are: f64,
    unflagged_above_2: usize,
    seconds: f64,
}

fn run_one(kind: Kind, seed: u64, frames: usize, opts: &TrackerOptions) -> Outcome {
    let t0 = std::time::Instant::now();
    let t = long_truth(kind, seed, frames);
    let (runs, c) = run_chain(&t, opts);
    let metrics = evaluate(&c.poses(), &t.truth, &t.intrinsics, &EvalOptions::default()).unwrap();
    // Each window on its own against its own cube's truth: what the chain
    // starts from.
    let window_are = runs
        .iter()
        .map(|r| {
            evaluate(
                &r.track.poses(),
                &r.window.poses,
                &t.intrinsics,
                &EvalOptions::default(),
            )
            .unwrap()
            .are_deg
        })
        .sum::<f64>()
        / runs.len() as f64;
    let unflagged_above_2 = metrics
        .per_frame
        .iter()
        .zip(&c.track.frames)
        .filter(|(e, f)| e.rot_deg.unwrap_or(0.0) > 2.0 && !f.suspect)
        .count();
    Outcome {
        kind,
        seed,
        windows: runs.len(),
        drift: MeasuredDrift::of(&metrics.per_frame),
        metrics,
        predicted: c.drift,
        window_are,
        unflagged_above_2,
        seconds: t0.elapsed().as_secs_f64(),
    }
}

fn main() {
    let mut frames = 300usize;
    let mut seeds = 1u64;
    let mut kind: Option<Kind> = None;
    let mut threads = 2usize;
    let mut opts = TrackerOptions::default();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut val = || args.next().unwrap_or_else(|| panic!("{a} needs a value"));
        match a.as_str() {
            "--frames" => frames = val().parse().expect("a count"),
            "--seeds" => seeds = val().parse().expect("a count"),
            "--kind" => kind = Some(Kind::parse(&val()).expect("a kind")),
            "--threads" => threads = val().parse().expect("a count"),
            "--no-smooth" => opts.smooth = None,
            _ => panic!("unknown argument {a}"),
        }
    }
    let todo: Vec<(Kind, u64)> = (1..=seeds)
        .flat_map(|s| KINDS.into_iter().map(move |k| (k, s)))
        .filter(|(k, _)| kind.is_none_or(|x| x == *k))
        .collect();
    let next = AtomicUsize::new(0);
    let done = Mutex::new(Vec::new());
    let start = std::time::Instant::now();
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| loop {
                let j = next.fetch_add(1, Ordering::Relaxed);
                let Some(&(k, seed)) = todo.get(j) else { break };
                let o = run_one(k, seed, frames, &opts);
                done.lock().unwrap().push(o);
            });
        }
    });
    let mut outs = done.into_inner().unwrap();
    outs.sort_by_key(|o| (o.seed, KINDS.iter().position(|k| *k == o.kind)));
    println!(
        "{frames} frames a trajectory, windows of 49 overlapping by one{}",
        if opts.smooth.is_none() {
            ", no smoothing"
        } else {
            ""
        }
    );
    println!(
        "{:10} {:>4} {:>3} {:>7} {:>7} {:>7} {:>8} {:>7} {:>7} {:>9} {:>9} {:>9} {:>8} {:>6}  ARE by 100 frames (deg)",
        "kind", "seed", "win", "ATE mm", "ARE deg", "RPEt mm", "RPEr deg", "2D px", "max deg",
        "dR/100 °", "dT/100 mm", "σR/100 °", "win ARE", "unfl>2"
    );
    for o in &outs {
        let m = &o.metrics;
        let by: Vec<String> = o
            .drift
            .rot_deg_by_100
            .iter()
            .map(|v| format!("{v:.2}"))
            .collect();
        println!(
            "{:10} {:>4} {:>3} {:7.2} {:7.3} {:7.3} {:8.3} {:7.2} {:7.2} {:9.3} {:9.2} {:9.3} {:8.3} {:>6}  {}",
            o.kind.name(),
            o.seed,
            o.windows,
            m.ate_mm,
            m.are_deg,
            m.rpe_t_mm,
            m.rpe_r_deg,
            m.dist_2d_px,
            m.max_rot_err_deg,
            o.drift.rot_deg_per_100,
            o.drift.trans_per_100 * 1000.0,
            o.predicted.rot_std_deg_per_100,
            o.window_are,
            o.unflagged_above_2,
            by.join(" ")
        );
    }
    let n = outs.len().max(1) as f64;
    let mean = |f: &dyn Fn(&Outcome) -> f64| outs.iter().map(f).sum::<f64>() / n;
    println!(
        "{:10} {:>4} {:>3} {:7.2} {:7.3} {:7.3} {:8.3} {:7.2} {:7.2} {:9.3} {:9.2} {:9.3} {:8.3}",
        "mean",
        "",
        "",
        mean(&|o| o.metrics.ate_mm),
        mean(&|o| o.metrics.are_deg),
        mean(&|o| o.metrics.rpe_t_mm),
        mean(&|o| o.metrics.rpe_r_deg),
        mean(&|o| o.metrics.dist_2d_px),
        outs.iter()
            .map(|o| o.metrics.max_rot_err_deg)
            .fold(0.0, f64::max),
        mean(&|o| o.drift.rot_deg_per_100),
        mean(&|o| o.drift.trans_per_100 * 1000.0),
        mean(&|o| o.predicted.rot_std_deg_per_100),
        mean(&|o| o.window_are),
    );
    println!(
        "({} trajectories in {:.1} s, {:.1} s each on average; dR/100, dT/100: measured drift, the \
         least-squares slope of the rotation and centre position errors per 100 frames; σR/100: the \
         drift the windows' own 1-σ predict; win ARE: mean ARE of the windows alone against their own \
         cube's truth; unfl>2: frames beyond 2° not flagged suspect)",
        outs.len(),
        start.elapsed().as_secs_f64(),
        mean(&|o| o.seconds)
    );
}
