//! Makes the example proxy video that `proxypose demo` tracks:
//! `cargo run --release -p proxypose --example make_demo_asset [-- OUT_DIR]`
//! (default: `generator-native/assets/demo`).
//!
//! A smooth 49-frame, 512x512 trajectory from the canonical pose of a query
//! pixel, rendered by the project's renderer (2x2 supersampling), degraded like
//! a generated proxy (Gaussian blur sigma 1 px, Gaussian noise sigma 3 levels),
//! and encoded as H.264 yuv420p MP4, with its `gt.json` beside it. Everything is
//! seeded, so a rerun gives the same frames (the encoder's output may differ
//! between libx264 versions).

use std::path::PathBuf;

use nalgebra::{Vector2, Vector3};
use proxypose::gt::GroundTruth;
use proxypose::video::{write_atomic, Quality, VideoWriter, WriterOptions};
use proxypose_solver::pose::so3_exp;
use proxypose_solver::synth::{add_gaussian_noise, gaussian_blur};
use proxypose_solver::{canonical_pose, AntiAlias, Cube, Intrinsics, Pose, Renderer};

const FRAMES: usize = 49;
const SIZE: u32 = 512;
const QUERY: [f64; 2] = [284.0, 232.0];
const SEED: u64 = 4049;
const BLUR_PX: f64 = 1.0;
const NOISE_LEVELS: f64 = 3.0;
/// The writer's default: keeps the noise (higher values smooth it away, which
/// would make the example easier than a real proxy) at ~35 KB.
const CRF: u8 = 18;

/// Pose of frame `n`: a rotation about the cube centre (camera-frame
/// axis-angle, radians) and a drift of the centre, both smooth in time and zero
/// at frame 0 so that frame 0 is the canonical pose.
fn pose_at(first: &Pose, n: usize) -> Pose {
    let s = n as f64 / (FRAMES - 1) as f64;
    let pi = std::f64::consts::PI;
    let w = Vector3::new(
        0.22 * (pi * s).sin(),
        -0.30 * s + 0.08 * (2.0 * pi * s).sin(),
        0.15 * (1.0 - (pi * s).cos()),
    );
    let d = Vector3::new(
        0.09 * (pi * s).sin() - 0.03 * s,
        -0.04 * (2.0 * pi * s).sin(),
        0.15 * s * s,
    );
    Pose::new(so3_exp(&w) * first.r, first.t + d)
}

fn main() {
    let out = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/demo"));
    std::fs::create_dir_all(&out).expect("creating the output folder");
    let k = Intrinsics::from_fov_deg(SIZE, SIZE, 45.0).unwrap();
    let cube = Cube::for_image(SIZE, k.fy);
    let first = canonical_pose(&k, Vector2::new(QUERY[0], QUERY[1]));
    let poses: Vec<Pose> = (0..FRAMES).map(|n| pose_at(&first, n)).collect();

    let video = out.join("proxy.mp4");
    let mut writer = VideoWriter::create(
        &video,
        WriterOptions {
            fps: 24.0,
            quality: Quality::Crf(CRF),
            pad_odd: false,
            deterministic: true,
        },
    )
    .unwrap();
    let mut renderer = Renderer::new();
    for (n, p) in poses.iter().enumerate() {
        let clean = renderer.render(&cube, p, &k, AntiAlias::Supersample(2));
        let frame = add_gaussian_noise(
            &gaussian_blur(&clean, BLUR_PX),
            NOISE_LEVELS,
            SEED + n as u64,
        );
        writer.write_frame(&frame).unwrap();
    }
    writer.finish().unwrap();

    let gt = GroundTruth::from_poses(&k, &cube, Some(QUERY), &poses);
    let mut v = serde_json::to_value(&gt).unwrap();
    let o = v.as_object_mut().unwrap();
    o.insert("preset".into(), "demo".into());
    o.insert("seed".into(), SEED.into());
    o.insert(
        "degradation".into(),
        serde_json::json!({"blur_sigma_px": BLUR_PX, "noise_sigma_levels": NOISE_LEVELS,
                           "codec": "h264 yuv420p", "crf": CRF}),
    );
    let text = serde_json::to_string_pretty(&v).unwrap() + "\n";
    write_atomic(out.join("gt.json"), text.as_bytes()).unwrap();
    let size = std::fs::metadata(&video).unwrap().len();
    println!(
        "wrote {} ({FRAMES} frames, {} KB) and gt.json",
        video.display(),
        size / 1024
    );
}
