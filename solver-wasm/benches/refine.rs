//! Sequence refinement timings: temporal smoothing of 49 and 1000 frames of
//! one query and bundle adjustment of 3 queries × 49 frames, each with about
//! 12 corner correspondences per frame, 0.7 px noise, started from per-frame PnP.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Vector2, Vector3};
use proxypose_solver::math;
use proxypose_solver::pnp::{refine_pose, Correspondence, LmOptions};
use proxypose_solver::pose::so3_exp;
use proxypose_solver::refine::{bundle_adjust, smooth_track, BundleTrack, SmoothOptions};
use proxypose_solver::{canonical_pose, Cube, Face, Intrinsics, Pose};

/// SplitMix64 and Box–Muller: deterministic noise without a `rand` dependency.
struct Noise(u64);

impl Noise {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        ((z >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    fn gauss2(&mut self, sigma: f64) -> Vector2<f64> {
        let (u1, u2) = (self.uniform(), self.uniform());
        let r = (-2.0 * math::ln(u1)).sqrt() * sigma;
        let a = std::f64::consts::TAU * u2;
        Vector2::new(r * math::cos(a), r * math::sin(a))
    }
}

/// Body motion in frame `n` relative to frame 0: ~2°/frame of rotation, a
/// slow drift and a push away from the camera.
fn motion(n: usize) -> (Vector3<f64>, Vector3<f64>) {
    let (x, tau) = (n as f64, std::f64::consts::TAU);
    (
        Vector3::new(
            0.35 * math::sin(tau * x / 70.0),
            0.45 * (math::sin(tau * x / 95.0 + 0.5) - math::sin(0.5f64)),
            0.25 * (1.0 - math::cos(tau * x / 60.0)),
        ),
        Vector3::new(
            0.06 * math::sin(tau * x / 80.0),
            -0.04 * math::sin(tau * x / 55.0),
            0.25 * (1.0 - math::cos(tau * x / 90.0)),
        ),
    )
}

/// Tracks of `depths.len()` proxies on one rigid body (proxy q at `depths[q]`
/// times the first's depth, each normalised to depth 1 at frame 0), over `n`
/// frames: corners of the well-seen faces with noise, per-frame PnP starts.
fn rigid_tracks(
    k: &Intrinsics,
    queries: &[(f64, f64)],
    depths: &[f64],
    n: usize,
) -> Vec<BundleTrack> {
    let cube = Cube::for_image(k.height, k.fy);
    let mut noise = Noise(2024);
    let first = canonical_pose(k, Vector2::new(queries[0].0, queries[0].1));
    let body: Vec<Pose> = (0..n)
        .map(|i| {
            let (w, v) = motion(i);
            Pose::new(so3_exp(&w) * first.r, first.t + v)
        })
        .collect();
    queries
        .iter()
        .zip(depths)
        .map(|(q, &d)| {
            let can = canonical_pose(k, Vector2::new(q.0, q.1));
            let rel = body[0].inverse().compose(&Pose::new(can.r, can.t * d));
            let mut correspondences = Vec::with_capacity(n);
            let mut init = Vec::with_capacity(n);
            for (i, b) in body.iter().enumerate() {
                let p = b.compose(&rel);
                let truth = Pose::new(p.r, p.t / d);
                let mut corr = Vec::new();
                for face in Face::ALL {
                    let c = truth.apply(&cube.face_center(face));
                    if -(truth.r * face.normal()).dot(&c) / c.norm() < 0.2 {
                        continue;
                    }
                    for v in cube.face_corners(face) {
                        let px = k.project(&truth.apply(&v)) + noise.gauss2(0.7);
                        corr.push(Correspondence::new(v, px));
                    }
                }
                init.push(if i == 0 {
                    truth
                } else {
                    refine_pose(&corr, k, &truth, &LmOptions::default()).pose
                });
                correspondences.push(corr);
            }
            BundleTrack {
                correspondences,
                init,
            }
        })
        .collect()
}

fn bench_refine(c: &mut Criterion) {
    let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
    let opts = SmoothOptions::default();
    let queries = [(256.0, 256.0), (330.0, 210.0), (190.0, 300.0)];
    let depths = [1.0, 1.3, 0.8];

    for n in [49, 1000] {
        let track = rigid_tracks(&k, &queries[..1], &depths[..1], n).remove(0);
        let per_frame = track.correspondences.iter().map(Vec::len).sum::<usize>() as f64 / n as f64;
        let res = smooth_track(&track.correspondences, &track.init, &k, &opts).unwrap();
        eprintln!(
            "smooth {n} frames: {per_frame:.1} correspondences/frame, {} iterations, converged {}",
            res.iterations, res.converged
        );
        c.bench_function(&format!("smooth_{n}_frames"), |b| {
            b.iter(|| {
                smooth_track(
                    black_box(&track.correspondences),
                    black_box(&track.init),
                    &k,
                    &opts,
                )
            })
        });
    }

    let tracks = rigid_tracks(&k, &queries, &depths, 49);
    let res = bundle_adjust(&tracks, &k, &opts).unwrap();
    eprintln!(
        "bundle 3x49: {} iterations, converged {}, scales {:?}",
        res.iterations, res.converged, res.scales
    );
    c.bench_function("bundle_3x49", |b| {
        b.iter(|| bundle_adjust(black_box(&tracks), &k, &opts))
    });
}

criterion_group!(benches, bench_refine);
criterion_main!(benches);
