//! Writes the window proxies that `tests/chain.rs` chains, for the page's
//! chaining test (`www/test/chain.test.mjs`) to chain with the page and with
//! `proxypose chain`:
//! `cargo run --release -p proxypose --example chain_windows -- DIR [FRAMES]`.
//!
//! `DIR/w0.mp4`, `DIR/w1.mp4`, … (49-frame windows overlapping by one of a
//! `FRAMES`-frame trajectory, default 120), `DIR/windows.json` (their
//! `proxypose.windows/1` manifest: each window uncropped, in its own 45°
//! camera, which is also the source's) and two bad windows: `DIR/big.mp4`
//! (window 1 at 320 px) and `DIR/black.mp4` (no cube).

use std::path::PathBuf;

use proxypose::video::write_atomic;
use proxypose_solver::chain::window_ranges;
use proxypose_solver::windows_manifest::{WindowEntry, WindowsManifest, WINDOWS_FORMAT};
use proxypose_solver::CropResize;

#[path = "../tests/support/windows.rs"]
mod support;
use support::{camera, truth, window_query, windows, write_black, write_window, SIZE};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(dir), rest) = (args.first(), &args[args.len().min(1)..]) else {
        eprintln!("usage: chain_windows DIR [FRAMES]");
        std::process::exit(2);
    };
    let n: usize = rest
        .first()
        .map_or(120, |s| s.parse().expect("FRAMES: a number"));
    let dir = PathBuf::from(dir);
    std::fs::create_dir_all(&dir).unwrap();
    let gt = truth(n);
    let files = windows(&dir, &gt);
    let k = camera(SIZE);
    let whole = CropResize {
        x0: 0,
        y0: 0,
        width: SIZE,
        height: SIZE,
        out_width: SIZE,
        out_height: SIZE,
    };
    let entries = window_ranges(49, n)
        .into_iter()
        .zip(&files)
        .enumerate()
        .map(|(w, (r, f))| {
            let q = window_query(&gt, r[0], SIZE);
            WindowEntry {
                index: w,
                frames: r,
                proxy: f.file_name().unwrap().to_string_lossy().into_owned(),
                query: [q.x, q.y],
                proxy_query: [q.x, q.y],
                crop: whole,
                camera: k.into(),
            }
        })
        .collect();
    let m = WindowsManifest {
        format: WINDOWS_FORMAT.into(),
        source: None,
        source_frames: n,
        window_frames: 49,
        source_camera: k.into(),
        windows: entries,
    };
    let json = serde_json::to_string_pretty(&m).unwrap();
    write_atomic(dir.join("windows.json"), json.as_bytes()).unwrap();
    write_window(&dir.join("big.mp4"), &gt, window_ranges(49, n)[1], 320);
    write_black(&dir.join("black.mp4"), 5);
    println!("{}", dir.display());
}
