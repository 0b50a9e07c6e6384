//! Time of the one YUV 4:2:0 → RGB conversion every shell uses, per 512×512
//! frame (I420 and NV12), against the floor of one pass over the output.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use proxypose_solver::yuv::yuv420_to_rgb;
use proxypose_solver::{RgbImage, Yuv420Ref, YuvColour};

/// Deterministic plane bytes (a hash of the index), so nothing is constant.
fn bytes(n: usize, seed: u32) -> Vec<u8> {
    (0..n as u32)
        .map(|i| (i.wrapping_mul(2_654_435_761).wrapping_add(seed) >> 24) as u8)
        .collect()
}

fn bench_yuv(c: &mut Criterion) {
    let (w, h) = (512usize, 512usize);
    let y = bytes(w * h, 1);
    let u = bytes(w * h / 4, 2);
    let v = bytes(w * h / 4, 3);
    let uv: Vec<u8> = u.iter().zip(&v).flat_map(|(a, b)| [*a, *b]).collect();
    let colour = YuvColour::default();
    let i420 = Yuv420Ref::new(512, 512, &y, w, &u, &v, w / 2, colour).unwrap();
    let nv12 = Yuv420Ref::nv12(512, 512, &y, w, &uv, w, colour).unwrap();
    let mut out = RgbImage::new(512, 512);
    let mut group = c.benchmark_group("yuv420_to_rgb_512");
    group.throughput(Throughput::Elements(1));
    for (name, f) in [("i420", &i420), ("nv12", &nv12)] {
        group.bench_function(name, |b| {
            b.iter(|| {
                yuv420_to_rgb(std::hint::black_box(f), &mut out);
                std::hint::black_box(&out);
            })
        });
    }
    group.bench_function("fill_only", |b| {
        b.iter(|| {
            out.data.fill(7);
            std::hint::black_box(&out);
        })
    });
    group.finish();
}

criterion_group!(benches, bench_yuv);
criterion_main!(benches);
