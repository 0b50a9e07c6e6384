//! The per-frame API never panics: degenerate frames, wrong buffers, partial
//! cubes and random bytes give a result or an error.

use nalgebra::{Vector2, Vector3};
use proptest::prelude::*;
use proxypose_solver::matching::identity_colors;
use proxypose_solver::synth::Rng;
use proxypose_solver::{
    canonical_pose, render, solve_frame, AntiAlias, Cube, FrameRef, FrameSolver, FrameStatus,
    Intrinsics, PixelFormat, Pose, SolveOptions,
};

fn camera(w: u32, h: u32) -> (Intrinsics, Cube) {
    let k = Intrinsics::from_fov_deg(w, h, 45.0).unwrap();
    (k, Cube::for_image(h, k.fy))
}

#[test]
fn wrong_buffer_length_is_an_error() {
    let data = vec![0u8; 100];
    assert!(FrameRef::new(10, 10, &data, PixelFormat::Rgb8).is_err());
    assert!(FrameRef::new(5, 5, &data, PixelFormat::Rgba8).is_ok());
    assert!(FrameRef::new(u32::MAX, u32::MAX, &data, PixelFormat::Rgba8).is_err());
    let (k, cube) = camera(512, 512);
    let mut s = FrameSolver::new(k, cube, SolveOptions::default()).unwrap();
    let small = vec![0u8; 16 * 16 * 3];
    let f = FrameRef::new(16, 16, &small, PixelFormat::Rgb8).unwrap();
    assert!(
        s.solve(&f, None, &identity_colors()).is_err(),
        "size differs from the camera"
    );
}

#[test]
fn degenerate_frames_give_no_pose() {
    for (w, h) in [(1, 1), (2, 3), (64, 48)] {
        let (k, cube) = camera(w, h);
        for fill in [0u8, 255, 128] {
            let data = vec![fill; (w * h * 4) as usize];
            let f = FrameRef::new(w, h, &data, PixelFormat::Rgba8).unwrap();
            let r = solve_frame(&f, &k, &cube, None, &SolveOptions::default()).unwrap();
            assert_eq!(r.status, FrameStatus::Lost, "{w}x{h} filled with {fill}");
            let prior = Pose::new(nalgebra::Matrix3::identity(), Vector3::new(0.0, 0.0, 1.0));
            let r = solve_frame(&f, &k, &cube, Some(&prior), &SolveOptions::default()).unwrap();
            assert_eq!(r.status, FrameStatus::Predicted);
        }
    }
}

#[test]
fn noise_frames_do_not_panic() {
    let (k, cube) = camera(256, 256);
    let mut rng = Rng::new(42);
    for _ in 0..5 {
        let data: Vec<u8> = (0..256 * 256 * 3)
            .map(|_| (rng.next_u64() & 0xff) as u8)
            .collect();
        let f = FrameRef::new(256, 256, &data, PixelFormat::Rgb8).unwrap();
        let _ = solve_frame(&f, &k, &cube, None, &SolveOptions::default()).unwrap();
    }
}

#[test]
fn one_face_and_half_outside() {
    let (k, cube) = camera(512, 512);
    // Looking straight at the −z face: one face only.
    let front = Pose::new(nalgebra::Matrix3::identity(), Vector3::new(0.0, 0.0, 1.0));
    let img = render(&cube, &front, &k, AntiAlias::Supersample(2));
    let r = solve_frame(
        &img.as_frame(),
        &k,
        &cube,
        Some(&front),
        &SolveOptions::default(),
    )
    .unwrap();
    assert_eq!(r.status, FrameStatus::Detected);
    assert_eq!(r.faces.len(), 1);
    assert!((r.pose.unwrap().t - front.t).norm() < 2e-3);
    // The cube half outside the image: no panic, and a face the border cuts
    // keeps only its corners inside the image.
    let p = canonical_pose(&k, Vector2::new(505.0, 256.0));
    let img = render(&cube, &p, &k, AntiAlias::Supersample(2));
    let r = solve_frame(
        &img.as_frame(),
        &k,
        &cube,
        Some(&p),
        &SolveOptions::default(),
    )
    .unwrap();
    for q in &r.quads {
        assert!(q
            .corners
            .iter()
            .zip(&q.clipped)
            .all(|(c, cut)| *cut || c.x < 511.0));
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, rng_seed: proptest::test_runner::RngSeed::Fixed(3), ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic(w in 1u32..40, h in 1u32..40, seed in any::<u64>(), rgba in any::<bool>()) {
        let (k, cube) = camera(w, h);
        let fmt = if rgba { PixelFormat::Rgba8 } else { PixelFormat::Rgb8 };
        let mut rng = Rng::new(seed);
        let data: Vec<u8> = (0..(w * h) as usize * fmt.channels())
            .map(|_| if rng.uniform() < 0.5 { 0 } else { (rng.next_u64() & 0xff) as u8 })
            .collect();
        let f = FrameRef::new(w, h, &data, fmt).unwrap();
        let _ = solve_frame(&f, &k, &cube, None, &SolveOptions::default()).unwrap();
    }
}

#[test]
fn small_videos_keep_their_faces() {
    // The minimum face area is given at 512 px height and scales with the
    // image: a 128x128 proxy (faces ~200 px²) is still tracked.
    let (k, cube) = camera(128, 128);
    let p = canonical_pose(&k, Vector2::new(70.0, 60.0));
    let img = render(&cube, &p, &k, AntiAlias::Supersample(2));
    let r = solve_frame(
        &img.as_frame(),
        &k,
        &cube,
        Some(&p),
        &SolveOptions::default(),
    )
    .unwrap();
    assert_eq!(r.status, FrameStatus::Detected);
    assert_eq!(r.faces.len(), 3);
    let e = proxypose_solver::pose::rotation_angle(&r.pose.unwrap().r, &p.r).to_degrees();
    println!("128x128: rotation error {e:.3} deg, rms {:.3} px", r.rms_px);
    // Faces with ~15 px edges leave little room for the edge windows, so the
    // pose is coarser than at 512 px.
    assert!(e < 5.0, "{e}");
}
