//! Detection's exact output over many rendered frames: every field of every
//! quad, folded bit for bit into one hash, must stay the one recorded. Speed
//! work on detection must not change a single output bit; the golden tracks
//! (tests/bit_parity.rs) cover a few sequences, this covers many poses, blurs,
//! sizes, pixel formats and option sets. After an intended change of the
//! results, print the new hash with
//! `PROXYPOSE_PRINT_HASH=1 cargo test --release -p proxypose-solver --test detect_bits -- --nocapture`.
#![cfg(not(target_arch = "wasm32"))]

use nalgebra::{Vector2, Vector3};
use proxypose_solver::pose::so3_exp;
use proxypose_solver::synth::{add_gaussian_noise, chroma_420_round_trip, gaussian_blur, Rng};
use proxypose_solver::{
    canonical_pose, render, AntiAlias, Cube, DetectOptions, Detector, FrameRef, Intrinsics, Pose,
    Quad,
};

/// The hash the detector gives on x86_64: as recorded before the refinement
/// speed work until small faces' edges were retried with a narrower margin
/// and outlines whose Douglas–Peucker vertices include a point on an edge
/// were kept as quads (2026-12-25: `SMALL_FACE_EDGE_PX` in `detect::refine`,
/// `fit_quad`; 1,412 quads, then 1,415).
const EXPECTED: u64 = 0xf70b_3e75_e3f4_b83b;

/// `rng`'s next uniform draw mapped onto `[lo, hi)`.
fn uniform(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.uniform()
}

/// Folds 64 bits into the hash (order-sensitive).
fn fold(h: &mut u64, v: u64) {
    *h = (h.rotate_left(7) ^ v).wrapping_mul(0x0100_0000_01b3_u64 | 0x9e37_79b9_0000_0000);
}

fn fold_f(h: &mut u64, v: f64) {
    fold(h, v.to_bits());
}

fn fold_quads(h: &mut u64, quads: &[Quad]) {
    fold(h, quads.len() as u64);
    for q in quads {
        fold(h, q.color as u64);
        for c in &q.corners {
            fold_f(h, c.x);
            fold_f(h, c.y);
        }
        fold_f(h, q.area);
        fold(h, q.pixels as u64);
        fold(h, u64::from(q.refined));
        fold_f(h, q.edge_rms);
        for &c in &q.clipped {
            fold(h, u64::from(c));
        }
        match &q.lines {
            None => fold(h, 0xdead),
            Some(lines) => {
                for l in lines {
                    fold_f(h, l.normal.x);
                    fold_f(h, l.normal.y);
                    fold_f(h, l.offset);
                    fold(h, l.samples as u64);
                    fold_f(h, l.rms);
                    fold(h, u64::from(l.silhouette));
                    fold_f(h, l.background_luma);
                }
            }
        }
    }
}

/// RGB bytes as RGBA (alpha varying, which detection ignores).
fn to_rgba(rgb: &[u8]) -> Vec<u8> {
    rgb.chunks_exact(3)
        .enumerate()
        .flat_map(|(i, c)| [c[0], c[1], c[2], (i * 37) as u8])
        .collect()
}

#[test]
fn detection_bits_match_the_recorded_hash() {
    let option_sets = [
        DetectOptions::default(),
        DetectOptions {
            edge_window: 3,
            ..DetectOptions::default()
        },
        DetectOptions {
            edge_window: 6,
            silhouette_shift_px: 0.3,
            silhouette_ref_area: 4000.0,
            silhouette_background_luma: 2.0,
            ..DetectOptions::default()
        },
    ];
    let mut detectors: Vec<Detector> = option_sets
        .iter()
        .map(|o| Detector::new(*o).unwrap())
        .collect();
    let mut rng = Rng::new(0x5eed_cafe);
    let mut h = 0x1234_5678_9abc_def0u64;
    let mut quads_seen = 0usize;
    for frame in 0..200 {
        let (w, hgt) = if frame % 2 == 0 {
            (512, 512)
        } else {
            (640, 360)
        };
        let k = Intrinsics::from_fov_deg(w, hgt, uniform(&mut rng, 40.0, 60.0)).unwrap();
        let cube = Cube::for_image(hgt, k.fy);
        let centre = Vector2::new(
            uniform(&mut rng, 0.3, 0.7) * f64::from(w),
            uniform(&mut rng, 0.3, 0.7) * f64::from(hgt),
        );
        let p0 = canonical_pose(&k, centre);
        let axis = Vector3::new(
            uniform(&mut rng, -1.0, 1.0),
            uniform(&mut rng, -1.0, 1.0),
            uniform(&mut rng, -1.0, 1.0),
        );
        let angle = uniform(&mut rng, 0.0, 1.6);
        let r = so3_exp(&(axis.normalize() * angle)) * p0.r;
        let pose = Pose::new(r, p0.t * uniform(&mut rng, 0.8, 2.0));
        let aa = if frame % 7 == 0 {
            AntiAlias::Exact
        } else if frame % 5 == 0 {
            AntiAlias::Supersample(1)
        } else {
            AntiAlias::Supersample(2)
        };
        let clean = render(&cube, &pose, &k, aa);
        let sigma = [0.0, 0.6, 1.0, 1.5, 2.2][frame % 5];
        let noise = [0.0, 2.0, 3.0, 5.0][frame % 4];
        let mut img = add_gaussian_noise(&gaussian_blur(&clean, sigma), noise, frame as u64);
        if frame % 3 != 0 {
            img = chroma_420_round_trip(&img);
        }
        let rgba = to_rgba(&img.data);
        for det in &mut detectors {
            let quads = det.detect(&img.as_frame());
            quads_seen += quads.len();
            fold_quads(&mut h, &quads);
            if frame % 4 == 1 {
                let f = FrameRef::new(w, hgt, &rgba, proxypose_solver::PixelFormat::Rgba8).unwrap();
                fold_quads(&mut h, &det.detect(&f));
            }
        }
    }
    if std::env::var_os("PROXYPOSE_PRINT_HASH").is_some() {
        println!("detect_bits hash: {h:#018x} over {quads_seen} quads");
        return;
    }
    assert!(quads_seen > 1000, "{quads_seen} quads");
    assert_eq!(h, EXPECTED, "detection output changed: hash {h:#018x}");
}
