//! The temporal smoothing alone on real tracks: each track file (`proxypose
//! track` output) is smoothed again as `proxypose track` smooths it (default
//! settings, from the per-frame poses), printing the median time of 21 runs,
//! the Levenberg–Marquardt solves it took, and the cost it started from and
//! ended at.
//!
//! `cargo run --release -p proxypose-solver --example smooth_times -- TRACK.json...`
//!
//! docs/measurements.md ("Extrapolated steps") compares two commits with it.

use proxypose_solver::refine::smooth_track_with_priors;
use proxypose_solver::track::TrackerOptions;
use proxypose_solver::{Pose, TrackFile};

fn main() {
    let paths: Vec<String> = std::env::args().skip(1).collect();
    if paths.is_empty() {
        eprintln!("usage: smooth_times TRACK.json...");
        std::process::exit(2);
    }
    let opts = TrackerOptions::default();
    let smooth = opts.smooth.expect("the default tracker smooths");
    println!(
        "{:>9} {:>7} {:>6} {:>16} {:>16}  track",
        "median ms", "frames", "solves", "initial cost", "final cost"
    );
    for path in &paths {
        let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
        let doc: TrackFile = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"));
        let start = doc.to_result();
        let mut ms: Vec<f64> = (0..21)
            .map(|_| {
                let mut r = start.clone();
                let t = std::time::Instant::now();
                r.resmooth(&opts).unwrap_or_else(|e| panic!("{path}: {e}"));
                std::hint::black_box(&r);
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        ms.sort_by(f64::total_cmp);
        // What resmooth hands the smoother, to read its solves and costs.
        let so = start.noise_scaled_smooth_options(smooth, &opts);
        let init: Vec<Pose> = start.frames.iter().map(|f| f.frame_pose).collect();
        let scale = start.long_run_rot_accel_scale(&opts);
        let k = start.video_intrinsics();
        let s = smooth_track_with_priors(&start.correspondences(), &init, &k, &so, &[], &scale)
            .unwrap_or_else(|e| panic!("{path}: {e}"));
        println!(
            "{:>9.3} {:>7} {:>6} {:>16.9} {:>16.9}  {path}",
            ms[10],
            start.frames.len(),
            s.iterations,
            s.initial_cost,
            s.final_cost
        );
    }
}
