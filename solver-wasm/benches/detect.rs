//! Detection + PnP per 512x512 frame (issue target: 1 ms or less on one core;
//! the authors' OpenCV tracker takes about 50 ms per frame on this kind of
//! machine).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::{Vector2, Vector3};
use proxypose_solver::matching::identity_colors;
use proxypose_solver::pose::so3_exp;
use proxypose_solver::synth::{add_gaussian_noise, chroma_420_round_trip, gaussian_blur};
use proxypose_solver::{
    canonical_pose, render, AntiAlias, Cube, DetectOptions, Detector, FrameSolver, Intrinsics,
    Pose, SolveOptions,
};

fn bench(c: &mut Criterion) {
    let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
    let cube = Cube::for_image(512, k.fy);
    let p0 = canonical_pose(&k, Vector2::new(300.0, 200.0));
    let pose = Pose::new(so3_exp(&Vector3::new(0.2, -0.3, 0.1)) * p0.r, p0.t);
    let clean = render(&cube, &pose, &k, AntiAlias::Supersample(2));
    let video = chroma_420_round_trip(&add_gaussian_noise(&gaussian_blur(&clean, 1.0), 3.0, 1));
    let prior = Pose::new(so3_exp(&Vector3::new(0.02, 0.0, 0.01)) * pose.r, pose.t);
    let mut det = Detector::new(DetectOptions::default()).unwrap();
    assert_eq!(det.detect(&video.as_frame()).len(), 3);
    let mut g = c.benchmark_group("frame_512");
    let colors = proxypose_solver::detect::segment::default_colors();
    let mut labels = Vec::new();
    g.bench_function("segment", |b| {
        b.iter(|| {
            black_box(proxypose_solver::detect::segment::segment(
                &video.as_frame(),
                &colors,
                70.0,
                &mut labels,
            ))
        })
    });
    g.bench_function("detect", |b| {
        b.iter(|| black_box(det.detect(&video.as_frame())))
    });
    let mut solver = FrameSolver::new(k, cube, SolveOptions::default()).unwrap();
    g.bench_function("detect_and_pnp", |b| {
        b.iter(|| {
            black_box(
                solver
                    .solve(&video.as_frame(), Some(&prior), &identity_colors())
                    .unwrap(),
            )
        })
    });
    g.bench_function("detect_and_pnp_no_prior", |b| {
        b.iter(|| {
            black_box(
                solver
                    .solve(&video.as_frame(), None, &identity_colors())
                    .unwrap(),
            )
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
