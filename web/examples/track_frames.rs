//! Native side of the browser tests: the same tracker on the same RGBA bytes
//! the page gets, so the two tracks can be compared number by number.
//!
//! `cargo run --release -p proxypose-web --example track_frames -- synth DIR`
//! writes a degraded synthetic proxy sequence (`DIR/frames.rgba`,
//! `DIR/meta.json`); `... -- track FRAMES.rgba WIDTH HEIGHT CONFIG.json`
//! tracks raw RGBA frames (`track-i420`: raw yuv420p frames, as the page's
//! `pushYuv` takes them) and prints `{"track": <proxypose.track/1>,
//! "per_frame_ms": [...], "total_ms": t}`. CONFIG is the page's tracker
//! settings (the solver's `TrackSettings`: `fov_deg` or `focal_px`, `query`,
//! `cube_edge`, `tracker`), read and checked by the solver as the page's are,
//! and the frames go through the same `TrackSession` the page's `Tracker`
//! wraps.

use std::time::Instant;

use nalgebra::{Vector2, Vector3};
use proxypose_solver::pose::so3_exp;
use proxypose_solver::synth::{add_gaussian_noise, chroma_420_round_trip, gaussian_blur};
use proxypose_solver::{
    canonical_pose, AntiAlias, Cube, FrameRef, Intrinsics, PixelFormat, Pose, Renderer, TrackFile,
    TrackSession, TrackSettings, Yuv420Ref, YuvColour,
};
use serde_json::json;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("synth") if args.len() == 2 => synth(&args[1]),
        Some(kind @ ("track" | "track-i420")) if args.len() == 5 => {
            track(&args[1], &args[2], &args[3], &args[4], kind == "track-i420")
        }
        _ => {
            eprintln!(
                "usage: track_frames synth DIR | track FRAMES.rgba WIDTH HEIGHT CONFIG.json \
                 | track-i420 FRAMES.yuv WIDTH HEIGHT CONFIG.json"
            );
            std::process::exit(2);
        }
    }
}

/// A 49-frame sequence with the degradations of a real proxy: blur, 4:2:0
/// chroma and noise, moving fast enough that every frame needs the tracker.
fn synth(dir: &str) {
    let (w, h, n) = (512u32, 512u32, 49usize);
    let k = Intrinsics::from_fov_deg(w, h, 45.0).unwrap();
    let cube = Cube::for_image(h, k.fy);
    let query = [300.0, 220.0];
    let first = canonical_pose(&k, Vector2::new(query[0], query[1]));
    let mut renderer = Renderer::new();
    let mut bytes = Vec::with_capacity(w as usize * h as usize * 4 * n);
    for i in 0..n {
        let s = i as f64 / (n - 1) as f64;
        // Rotation about a tilted axis through the cube centre plus a drift.
        let dr = so3_exp(&(Vector3::new(0.3, 1.0, 0.2).normalize() * (1.1 * s)));
        let pose = Pose::new(
            dr * first.r,
            first.t + Vector3::new(0.06 * s, -0.04 * s, 0.15 * s),
        );
        let img = renderer.render(&cube, &pose, &k, AntiAlias::Supersample(2));
        let img = gaussian_blur(&img, 0.7);
        let img = chroma_420_round_trip(&img);
        let img = add_gaussian_noise(&img, 2.0, 1000 + i as u64);
        for px in img.data.chunks_exact(3) {
            bytes.extend_from_slice(&[px[0], px[1], px[2], 255]);
        }
    }
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(format!("{dir}/frames.rgba"), &bytes).unwrap();
    let meta = json!({"width": w, "height": h, "frames": n, "query": query, "fov_deg": 45.0});
    std::fs::write(format!("{dir}/meta.json"), meta.to_string()).unwrap();
}

fn track(frames: &str, width: &str, height: &str, config: &str, i420: bool) {
    let (w, h): (u32, u32) = (width.parse().unwrap(), height.parse().unwrap());
    let settings: TrackSettings =
        serde_json::from_str(&std::fs::read_to_string(config).unwrap()).unwrap();
    let data = std::fs::read(frames).unwrap();
    let (wu, hu) = (w as usize, h as usize);
    let size = if i420 {
        wu * hu + 2 * wu.div_ceil(2) * hu.div_ceil(2)
    } else {
        wu * hu * 4
    };
    assert_eq!(
        data.len() % size,
        0,
        "{frames} is not a whole number of frames"
    );
    let start = Instant::now();
    let mut t = TrackSession::new(w, h, &settings).unwrap();
    let mut per_frame_ms = Vec::new();
    // Untagged, as the page gives the planes of an untagged stream.
    let colour = YuvColour::from_tags(None, None);
    for chunk in data.chunks_exact(size) {
        let t0 = Instant::now();
        if i420 {
            t.push_yuv420(&Yuv420Ref::packed(w, h, chunk, colour).unwrap(), 0)
                .unwrap();
        } else {
            t.push(&FrameRef::new(w, h, chunk, PixelFormat::Rgba8).unwrap())
                .unwrap();
        }
        per_frame_ms.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    let result = t.finish().unwrap();
    let total_ms = start.elapsed().as_secs_f64() * 1e3;
    let out = json!({
        "track": TrackFile::from_result(result),
        "per_frame_ms": per_frame_ms,
        "total_ms": total_ms,
    });
    println!("{out}");
}
