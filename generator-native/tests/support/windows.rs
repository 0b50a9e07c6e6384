//! Window proxies of a long synthetic trajectory, rendered as the chained
//! generation makes them (each window re-canonicalised at the true centre's
//! pixel, its cube at unit depth): for `tests/chain.rs` and, through
//! `examples/chain_windows.rs`, the page's chaining test
//! (`www/test/chain.test.mjs`), so that both chain the same files.

#![allow(dead_code)] // each includer uses its own part

use std::path::{Path, PathBuf};

use nalgebra::{Vector2, Vector3};
use proxypose::video::{VideoWriter, WriterOptions};
use proxypose_solver::chain::window_ranges;
use proxypose_solver::pose::so3_exp;
use proxypose_solver::{canonical_pose, render, AntiAlias, Cube, Intrinsics, Pose, RgbImage};

/// The proxies' size, px.
pub const SIZE: u32 = 256;

/// The 45° camera of a `size × size` proxy.
pub fn camera(size: u32) -> Intrinsics {
    Intrinsics::from_fov_deg(size, size, 45.0).unwrap()
}

/// A smooth true trajectory of `n` frames: a steady turn, receding and
/// drifting across.
pub fn truth(n: usize) -> Vec<Pose> {
    let k = camera(SIZE);
    let p0 = canonical_pose(&k, Vector2::new(140.0, 120.0));
    (0..n)
        .map(|i| {
            let s = i as f64;
            let w = Vector3::new(0.3, 1.0, 0.2).normalize() * (2.5f64.to_radians() * s);
            let z = 1.0 + 0.004 * s;
            let t = Vector3::new(p0.t.x + 0.0008 * s, p0.t.y - 0.0004 * s, 1.0) * z;
            Pose::new(so3_exp(&w) * p0.r, t)
        })
        .collect()
}

/// The pixel window `[s, e]`'s proxy is canonicalised at: the true centre's
/// at frame `s`.
pub fn window_query(gt: &[Pose], s: usize, size: u32) -> Vector2<f64> {
    camera(size).project(&gt[s].t)
}

/// Window `[s, e]`'s proxy: the canonical pose at the true centre's pixel,
/// then the true motion relative to frame `s`, at unit depth there.
pub fn write_window(path: &Path, gt: &[Pose], [s, e]: [usize; 2], size: u32) {
    let k = camera(size);
    let cube = Cube::for_image(size, k.fy);
    let c0 = canonical_pose(&k, window_query(gt, s, size));
    let off = gt[s].r.transpose() * c0.r;
    let mut wr = VideoWriter::create(path, WriterOptions::default()).unwrap();
    for i in s..=e {
        let p = if i == s {
            c0
        } else {
            Pose::new(gt[i].r * off, gt[i].t / gt[s].t.z)
        };
        wr.write_frame(&render(&cube, &p, &k, AntiAlias::Supersample(2)))
            .unwrap();
    }
    wr.finish().unwrap();
}

/// The windows of 49 frames overlapping by one of `gt`, as `dir/w{w}.mp4`.
pub fn windows(dir: &Path, gt: &[Pose]) -> Vec<PathBuf> {
    window_ranges(49, gt.len())
        .into_iter()
        .enumerate()
        .map(|(w, r)| {
            let p = dir.join(format!("w{w}.mp4"));
            write_window(&p, gt, r, SIZE);
            p
        })
        .collect()
}

/// A black `SIZE × SIZE` video of `frames` frames: a window with no cube.
pub fn write_black(path: &Path, frames: usize) {
    let mut wr = VideoWriter::create(path, WriterOptions::default()).unwrap();
    for _ in 0..frames {
        wr.write_frame(&RgbImage {
            width: SIZE,
            height: SIZE,
            data: vec![0; (SIZE * SIZE * 3) as usize],
        })
        .unwrap();
    }
    wr.finish().unwrap();
}
