//! Fixtures shared by the cross-crate end-to-end tests: synthetic proxy videos
//! made with the solver's renderer and written with the native video writer,
//! and the generated proxy cases of the browser tests ([`cases`], written by
//! the `make_cases` binary).

pub mod cases;

use std::path::Path;

use nalgebra::{Vector2, Vector3};
use proxypose::video::{VideoWriter, WriterOptions};
use proxypose_solver::pose::so3_exp;
use proxypose_solver::synth::{add_gaussian_noise, gaussian_blur};
use proxypose_solver::{canonical_pose, render, AntiAlias, Cube, Intrinsics, Pose};

/// A smooth 6-DoF trajectory starting at the canonical pose of `query`.
pub fn trajectory(k: &Intrinsics, query: [f64; 2], n: usize) -> Vec<Pose> {
    let p0 = canonical_pose(k, Vector2::new(query[0], query[1]));
    (0..n)
        .map(|i| {
            let s = i as f64;
            let w = Vector3::new(0.02 * s, 0.045 * s, 0.1 * (s / 8.0).sin());
            let dt = Vector3::new(
                0.02 * (s / 10.0).sin(),
                0.015 * (s / 6.0).sin(),
                0.08 * (s / 25.0).sin(),
            );
            Pose::new(so3_exp(&w) * p0.r, p0.t + dt)
        })
        .collect()
}

/// Renders `poses` (2×2 supersampled, blur 1 px, noise 3 levels) and encodes
/// them as H.264 yuv420p at `path`.
pub fn write_proxy_video(path: &Path, k: &Intrinsics, cube: &Cube, poses: &[Pose]) {
    let mut w = VideoWriter::create(path, WriterOptions::default()).unwrap();
    for (i, p) in poses.iter().enumerate() {
        let img = render(cube, p, k, AntiAlias::Supersample(2));
        let img = add_gaussian_noise(&gaussian_blur(&img, 1.0), 3.0, i as u64);
        w.write_frame(&img).unwrap();
    }
    w.finish().unwrap();
}
