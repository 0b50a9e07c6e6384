//! End-to-end tracking time per frame: decode (in-process FFmpeg), detect,
//! solve, smooth, for 49-frame 512x512 H.264 proxy videos.
//!
//! `cargo bench -p proxypose --bench track [-- VIDEO...]`: the bundled example
//! and the sample cases in `../shared/data/cases` when present (or the videos
//! given). Prints the median of 7 runs per video and the stage split.

use std::path::{Path, PathBuf};

use proxypose::pipeline::{track_video, TrackSettings};
use proxypose_solver::TrackerOptions;

const RUNS: usize = 7;

fn videos() -> Vec<PathBuf> {
    let args: Vec<PathBuf> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .map(PathBuf::from)
        .collect();
    if !args.is_empty() {
        return args;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut v = vec![root.join("assets/demo/proxy.mp4")];
    let cases = root.join("../../shared/data/cases");
    if let Ok(dir) = std::fs::read_dir(&cases) {
        let mut c: Vec<PathBuf> = dir
            .filter_map(|e| e.ok())
            .map(|e| e.path().join("video.mp4"))
            .filter(|p| p.is_file())
            .collect();
        c.sort();
        v.extend(c);
    } else {
        eprintln!(
            "(sample cases not found at {}; bundled example only)",
            cases.display()
        );
    }
    v
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let settings = TrackSettings {
        camera: Default::default(),
        query: None,
        tracker: TrackerOptions::default(),
    };
    println!(
        "{:<48} {:>6} {:>9} {:>8} {:>8} {:>8}",
        "video", "frames", "ms/frame", "decode", "track", "smooth"
    );
    let mut all = Vec::new();
    for path in videos() {
        // The query is found in frame 1, so any proxy video runs as it is.
        let mut runs = Vec::new();
        for _ in 0..RUNS {
            match track_video(&path, &settings, |_, _| {}) {
                Ok(r) => runs.push(r.timing),
                Err(e) => {
                    eprintln!("{e}");
                    std::process::exit(1);
                }
            }
        }
        let n = runs[0].frames as f64;
        let per = |f: fn(&proxypose::pipeline::Timing) -> f64| {
            median(runs.iter().map(|t| 1e3 * f(t) / n).collect())
        };
        let total = per(|t| t.total_s);
        all.push(total);
        let name = path.display().to_string();
        let short = if name.len() > 48 {
            &name[name.len() - 48..]
        } else {
            &name
        };
        println!(
            "{short:<48} {:>6} {:>9.2} {:>8.2} {:>8.2} {:>8.3}",
            runs[0].frames,
            total,
            per(|t| t.decode_s),
            per(|t| t.track_s),
            per(|t| t.smooth_s)
        );
    }
    println!(
        "mean end-to-end: {:.2} ms per frame over {} videos (median of {RUNS} runs each)",
        all.iter().sum::<f64>() / all.len() as f64,
        all.len()
    );
}
