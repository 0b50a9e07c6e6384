//! Decode speed: `cargo run --release --example decode_bench -- VIDEO...`
//!
//! Decodes each input completely, three times, and prints the time to open it
//! (which includes decoding the first frame) and the mean time per frame over
//! the whole file, RGB conversion included.

use std::time::Instant;

use proxypose::video::open_video;

fn main() {
    let paths: Vec<String> = std::env::args().skip(1).collect();
    if paths.is_empty() {
        eprintln!("usage: decode_bench VIDEO_OR_FOLDER...");
        std::process::exit(2);
    }
    for path in &paths {
        let mut best = f64::INFINITY;
        let mut open_ms = 0.0;
        let mut frames = 0u64;
        for _ in 0..3 {
            let t0 = Instant::now();
            let mut src = match open_video(path) {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("{e}");
                    std::process::exit(1);
                }
            };
            let opened = t0.elapsed().as_secs_f64() * 1e3;
            let mut n = 0u64;
            loop {
                match src.next_frame() {
                    Ok(Some(_)) => n += 1,
                    Ok(None) => break,
                    Err(e) => {
                        eprintln!("{e}");
                        std::process::exit(1);
                    }
                }
            }
            let per_frame = t0.elapsed().as_secs_f64() * 1e3 / n as f64;
            if per_frame < best {
                best = per_frame;
                open_ms = opened;
                frames = n;
            }
        }
        println!("{path}: {frames} frames, open {open_ms:.1} ms, {best:.2} ms/frame (best of 3)");
    }
}
