//! Time of the temporal smoothing alone on real tracks: each track file
//! (`proxypose track` output) is re-smoothed with the default settings, as
//! `proxypose track` smooths it, and the median time of 21 runs printed.
//!
//! `cargo run --release -p proxypose-solver --example smooth_times -- TRACK.json...`
//!
//! Build it at two commits to compare them (docs/measurements.md,
//! "Extrapolated steps").

use proxypose_solver::track::TrackerOptions;
use proxypose_solver::TrackFile;

fn main() {
    let paths: Vec<String> = std::env::args().skip(1).collect();
    if paths.is_empty() {
        eprintln!("usage: smooth_times TRACK.json...");
        std::process::exit(2);
    }
    let opts = TrackerOptions::default();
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
        println!("{:>8.3} ms  {} frames  {path}", ms[10], start.frames.len());
    }
}
