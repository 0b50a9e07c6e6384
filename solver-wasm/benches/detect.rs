//! Detection + PnP per 512x512 frame (issue target: 1 ms or less on one core;
//! the authors' OpenCV tracker takes about 50 ms per frame on this kind of
//! machine), and detection stage by stage against the floor of one pass over
//! the frame's bytes (issue 17: a 512×512 RGB frame is 0.8 MB, so one pass is
//! well under 0.1 ms). After the criterion groups the bench prints each
//! stage's median time and its multiple of that floor.

use std::time::Instant;

mod stages;
use stages::Stages;

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::{Vector2, Vector3};
use proxypose_solver::detect::partial_rgb::PartialRgb;
use proxypose_solver::detect::segment::{default_colors, segment};
use proxypose_solver::matching::identity_colors;
use proxypose_solver::pose::so3_exp;
use proxypose_solver::synth::{
    add_gaussian_noise, chroma_420_round_trip, gaussian_blur, rgb_to_i420,
};
use proxypose_solver::{
    canonical_pose, render, AntiAlias, Cube, DetectOptions, Detector, FrameSolver, Intrinsics,
    Pose, RgbImage, SolveOptions, Yuv420Ref, YuvColour,
};

/// The bench frame: three faces, blurred, noised and through 4:2:0 chroma.
fn video_frame() -> (RgbImage, Intrinsics, Cube, Pose) {
    let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
    let cube = Cube::for_image(512, k.fy);
    let p0 = canonical_pose(&k, Vector2::new(300.0, 200.0));
    let pose = Pose::new(so3_exp(&Vector3::new(0.2, -0.3, 0.1)) * p0.r, p0.t);
    let clean = render(&cube, &pose, &k, AntiAlias::Supersample(2));
    let video = chroma_420_round_trip(&add_gaussian_noise(&gaussian_blur(&clean, 1.0), 3.0, 1));
    (video, k, cube, pose)
}

/// One pass over the frame's bytes: their sum.
fn floor_sum(data: &[u8]) -> u64 {
    data.chunks(4096)
        .map(|c| c.iter().map(|&b| u32::from(b)).sum::<u32>() as u64)
        .sum()
}

/// Median time of `f`, ms: 15 batches, each long enough for the clock.
fn median_ms(mut f: impl FnMut()) -> f64 {
    let t0 = Instant::now();
    let mut reps = 0u32;
    while t0.elapsed().as_secs_f64() < 0.02 {
        f();
        reps += 1;
    }
    let mut v: Vec<f64> = (0..15)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..reps {
                f();
            }
            t.elapsed().as_secs_f64() * 1e3 / f64::from(reps)
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn bench(c: &mut Criterion) {
    let (video, k, cube, pose) = video_frame();
    let prior = Pose::new(so3_exp(&Vector3::new(0.02, 0.0, 0.01)) * pose.r, pose.t);
    let mut det = Detector::new(DetectOptions::default()).unwrap();
    assert_eq!(det.detect(&video.as_frame()).len(), 3);
    let mut g = c.benchmark_group("frame_512");
    g.bench_function("floor_sum", |b| {
        b.iter(|| floor_sum(black_box(&video.data)))
    });
    let colors = default_colors();
    let mut labels = Vec::new();
    g.bench_function("segment", |b| {
        b.iter(|| black_box(segment(&video.as_frame(), &colors, 70.0, &mut labels)))
    });
    let mut st = Stages::new(video.as_frame());
    assert_eq!(st.faces(), 3);
    g.bench_function("stage/components", |b| {
        b.iter(|| black_box(st.components()))
    });
    g.bench_function("stage/trace", |b| b.iter(|| black_box(st.trace())));
    g.bench_function("stage/trace_fit", |b| b.iter(|| black_box(st.fit())));
    g.bench_function("stage/refine", |b| b.iter(|| black_box(st.refine())));
    g.bench_function("detect", |b| {
        b.iter(|| black_box(det.detect(&video.as_frame())))
    });
    let planes = rgb_to_i420(&video);
    let yuv = Yuv420Ref::packed(512, 512, &planes, YuvColour::default()).unwrap();
    let mut partial = PartialRgb::new();
    g.bench_function("detect_yuv420", |b| {
        b.iter(|| black_box(det.detect_yuv420(&yuv, &mut partial)))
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
    stage_summary(&video);
}

/// Prints each detection stage's median time and its multiple of the floor.
fn stage_summary(video: &RgbImage) {
    let mut st = Stages::new(video.as_frame());
    let mut det = Detector::new(DetectOptions::default()).unwrap();
    let floor = median_ms(|| {
        black_box(floor_sum(black_box(&video.data)));
    });
    let seg = median_ms(|| {
        black_box(st.segment());
    });
    let comp = median_ms(|| {
        black_box(st.components());
    });
    let trace = median_ms(|| {
        black_box(st.trace());
    });
    let trace_fit = median_ms(|| {
        black_box(st.fit());
    });
    let refine = median_ms(|| {
        black_box(st.refine());
    });
    let detect = median_ms(|| {
        black_box(det.detect(&video.as_frame()));
    });
    // From the decoder's planes: the whole conversion then detection, and
    // detection converting only where faces can be.
    let planes = rgb_to_i420(video);
    let (w, h) = (video.width, video.height);
    let yuv = Yuv420Ref::packed(w, h, &planes, YuvColour::default()).unwrap();
    let mut rgb = RgbImage::new(w, h);
    let convert = median_ms(|| {
        yuv.to_rgb_into(&mut rgb);
        black_box(&rgb);
    });
    let convert_detect = median_ms(|| {
        yuv.to_rgb_into(&mut rgb);
        black_box(det.detect(&rgb.as_frame()));
    });
    let mut partial = PartialRgb::new();
    let from_planes = median_ms(|| {
        black_box(det.detect_yuv420(&yuv, &mut partial));
    });
    println!(
        "\ndetection stages, 512x512 frame (median ms; x = multiple of the floor, \
         one pass over the {} bytes):",
        video.data.len()
    );
    let fit = trace_fit - trace;
    let rest = detect - seg - comp - trace_fit - refine;
    for (name, t) in [
        ("floor: one pass (sum)", floor),
        ("segmentation", seg),
        ("components", comp),
        ("contour tracing", trace),
        ("polygon fitting", fit),
        ("sub-pixel refinement", refine),
        ("rest (screens, sort)", rest),
        ("detect, all", detect),
    ] {
        println!("  {name:<22} {t:>8.4} ms  {:>7.1} x", t / floor);
    }
    println!("from I420 planes (the decoder's):");
    for (name, t) in [
        ("whole conversion", convert),
        ("conversion + detect", convert_detect),
        ("detect_yuv420", from_planes),
    ] {
        println!("  {name:<22} {t:>8.4} ms  {:>7.1} x", t / floor);
    }
    println!(
        "  (detect_yuv420 converts {:.1}% of the pixels; {:.1}x faster than \
         conversion + detect)",
        100.0 * partial.converted_fraction(),
        convert_detect / from_planes
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
