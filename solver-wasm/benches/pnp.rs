//! PnP timings: IPPE on one cube face, and Levenberg–Marquardt over the 12
//! corner correspondences of the three faces visible in the canonical pose.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Vector2, Vector3};
use proxypose_solver::math;
use proxypose_solver::pnp::{face_pose_candidates, refine_pose, Correspondence, LmOptions};
use proxypose_solver::{canonical_pose, Cube, Face, Intrinsics};

fn bench_pnp(c: &mut Criterion) {
    let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
    let cube = Cube::for_image(512, k.fy);
    let truth = canonical_pose(&k, Vector2::new(300.0, 200.0));
    let faces = [Face::NegZ, Face::PosX, Face::PosY];
    // Small fixed offsets stand in for corner-detection noise (~0.3 px), so LM
    // has a non-zero residual to work on, as on real frames.
    let corr: Vec<Correspondence> = faces
        .iter()
        .flat_map(|&f| cube.face_corners(f))
        .enumerate()
        .map(|(i, v)| {
            let a = i as f64 * 2.4;
            let noise = Vector2::new(math::cos(a), math::sin(a)) * 0.3;
            Correspondence::new(v, k.project(&truth.apply(&v)) + noise)
        })
        .collect();
    let face_px: [Vector2<f64>; 4] = std::array::from_fn(|i| corr[4 + i].image);

    c.bench_function("ippe_one_face", |b| {
        b.iter(|| face_pose_candidates(&cube, Face::PosX, black_box(&face_px), &k))
    });

    // 10 degrees and 5% of the depth away from the truth.
    let init = truth.perturbed(
        &(Vector3::new(1.0, -2.0, 0.5).normalize() * 10f64.to_radians()),
        &(Vector3::new(0.3, 0.2, -1.0).normalize() * 0.05 * truth.t.norm()),
    );
    let opts = LmOptions::default();
    c.bench_function("lm_12_correspondences", |b| {
        b.iter(|| refine_pose(black_box(&corr), &k, black_box(&init), &opts))
    });
}

criterion_group!(benches, bench_pnp);
criterion_main!(benches);
