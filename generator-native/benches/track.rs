//! End-to-end tracking time per frame: decode (in-process FFmpeg), detect,
//! solve, smooth, for 512x512 H.264 proxy videos, in four ways in one run:
//! `1 thread` (`--threads 1`: decoding and tracking on one thread),
//! `ffmpeg threads` (FFmpeg's frame threads, tracking after each frame on the
//! calling thread: the path before overlapping), `1 detector` (decoding and
//! detection on a thread each, ahead of the matching) and `overlapped` (the
//! default: as `1 detector` with one detecting thread a core), plus decoding
//! alone with one thread and with FFmpeg's.
//!
//! `cargo bench -p proxypose --bench track [-- VIDEO...]`: the bundled example
//! and the sample cases in `../shared/data/cases` when present (or the videos
//! given). Prints the median of 5 runs per video and way (the ways
//! interleaved, so that load from other processes falls on all of them),
//! ms a frame, and the overlapped run's speed-up over one thread.

use std::path::{Path, PathBuf};
use std::time::Instant;

use proxypose::pipeline::{track_video_with, Parallel, Timing, TrackSettings};
use proxypose::video::open_video_with_threads;
use proxypose_solver::TrackerOptions;

const RUNS: usize = 5;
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

/// Seconds to decode every frame of `path` with `threads` FFmpeg threads,
/// as tracking's decoding thread does: 4:2:0 frames left as planes (the
/// detector converts the part it reads).
fn decode_only(path: &Path, threads: usize) -> f64 {
    let t0 = Instant::now();
    let mut src = open_video_with_threads(path, threads).unwrap_or_else(|e| fail(e));
    while src.next_picture().unwrap_or_else(|e| fail(e)).is_some() {}
    t0.elapsed().as_secs_f64()
}

fn fail(e: impl std::fmt::Display) -> ! {
    eprintln!("{e}");
    std::process::exit(1);
}

fn main() {
    let settings = TrackSettings {
        camera: Default::default(),
        query: None,
        tracker: TrackerOptions::default(),
    };
    let ways = [
        ("1 thread", Parallel::threads(1)),
        (
            "ffmpeg threads",
            Parallel {
                decoder_threads: 0,
                overlap: false,
                detectors: 1,
            },
        ),
        (
            "1 detector",
            Parallel {
                detectors: 1,
                ..Parallel::default()
            },
        ),
        ("overlapped", Parallel::default()),
    ];
    println!(
        "{:<40} {:>6} {:>14} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "video", "frames", "way", "ms/frame", "decode", "track", "smooth", "speed-up"
    );
    let mut speedups = Vec::new();
    for path in videos() {
        // The query is found in frame 1, so any proxy video runs as it is.
        let mut runs: Vec<Vec<Timing>> = vec![Vec::new(); ways.len()];
        let mut decodes = [Vec::new(), Vec::new()];
        for _ in 0..RUNS {
            for (i, (_, parallel)) in ways.iter().enumerate() {
                let r = track_video_with(&path, &settings, *parallel, |_, _| {})
                    .unwrap_or_else(|e| fail(e));
                runs[i].push(r.timing);
            }
            decodes[0].push(decode_only(&path, 1));
            decodes[1].push(decode_only(&path, 0));
        }
        let n = runs[0][0].frames as f64;
        let name = path.display().to_string();
        let short = if name.len() > 40 {
            &name[name.len() - 40..]
        } else {
            &name
        };
        let base = median(runs[0].iter().map(|t| t.total_s).collect());
        for ((way, _), timings) in ways.iter().zip(&runs) {
            let per =
                |f: fn(&Timing) -> f64| median(timings.iter().map(|t| 1e3 * f(t) / n).collect());
            let total = median(timings.iter().map(|t| t.total_s).collect());
            println!(
                "{short:<40} {:>6} {way:>14} {:>9.2} {:>9.2} {:>9.2} {:>9.3} {:>8.2}x",
                timings[0].frames,
                per(|t| t.total_s),
                per(|t| t.decode_s),
                per(|t| t.track_s),
                per(|t| t.smooth_s),
                base / total
            );
        }
        speedups.push(base / median(runs[ways.len() - 1].iter().map(|t| t.total_s).collect()));
        for (way, d) in ["decode, 1 thread", "decode, ffmpeg"].iter().zip(decodes) {
            println!(
                "{short:<40} {:>6} {way:>14} {:>9.2}",
                runs[0][0].frames,
                1e3 * median(d) / n
            );
        }
    }
    println!(
        "(decode and track are each stage's busy time; overlapped, they run at once, so they \
         add up to more than ms/frame)"
    );
    println!(
        "mean speed-up of overlapped over 1 thread, end to end: {:.2}x over {} videos \
         (median of {RUNS} runs each)",
        speedups.iter().sum::<f64>() / speedups.len() as f64,
        speedups.len()
    );
}
