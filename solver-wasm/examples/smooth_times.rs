//! The temporal smoothing alone on real tracks: each track file (`proxypose
//! track` output) is smoothed again as `proxypose track` smooths it (default
//! settings, from the per-frame poses), printing the median time of 21 runs,
//! the Levenberg–Marquardt solves it took, and the cost it started from and
//! ended at.
//!
//! `cargo run --release -p proxypose-solver --example smooth_times -- TRACK.json...`
//!
//! docs/measurements.md ("Extrapolated steps") compares two commits with it.

use proxypose_solver::track::TrackerOptions;
use proxypose_solver::TrackFile;

fn main() {
    if let Err(e) = run() {
        eprintln!("smooth_times: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), String> {
    let paths: Vec<String> = std::env::args().skip(1).collect();
    if paths.is_empty() {
        return Err("usage: smooth_times TRACK.json...".into());
    }
    let opts = TrackerOptions::default();
    println!(
        "{:>9} {:>7} {:>6} {:>16} {:>16}  track",
        "median ms", "frames", "solves", "initial cost", "final cost"
    );
    for path in &paths {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
        let doc: TrackFile = serde_json::from_str(&text).map_err(|e| format!("{path}: {e}"))?;
        let start = doc.to_result();
        let mut ms = Vec::with_capacity(21);
        for _ in 0..21 {
            let mut r = start.clone();
            let t = std::time::Instant::now();
            r.resmooth(&opts).map_err(|e| format!("{path}: {e}"))?;
            std::hint::black_box(&r);
            ms.push(t.elapsed().as_secs_f64() * 1e3);
        }
        ms.sort_by(f64::total_cmp);
        let s = start
            .smoothing(&opts, &[])
            .map_err(|e| format!("{path}: {e}"))?
            .ok_or_else(|| format!("{path}: one frame, nothing to smooth"))?;
        println!(
            "{:>9.3} {:>7} {:>6} {:>16.9} {:>16.9}  {path}",
            ms[10],
            start.frames.len(),
            s.iterations,
            s.initial_cost,
            s.final_cost
        );
    }
    Ok(())
}
