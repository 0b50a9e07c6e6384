//! Time per 512×512 proxy frame at the canonical pose, for both anti-aliasing modes.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use nalgebra::Vector2;
use proxypose_solver::{canonical_pose, AntiAlias, Cube, Intrinsics, Renderer, RgbImage};

fn bench_render(c: &mut Criterion) {
    let k = Intrinsics::from_fov_deg(512, 512, 45.0).unwrap();
    let cube = Cube::for_image(512, k.fy);
    let pose = canonical_pose(&k, Vector2::new(300.0, 200.0));
    let mut group = c.benchmark_group("render_512");
    group.throughput(Throughput::Elements(1));
    for (name, aa) in [
        ("exact", AntiAlias::Exact),
        ("supersample2", AntiAlias::Supersample(2)),
    ] {
        let mut r = Renderer::new();
        let mut out = RgbImage::new(512, 512);
        group.bench_function(name, |b| {
            b.iter(|| {
                r.render_into(&cube, std::hint::black_box(&pose), &k, aa, &mut out);
                std::hint::black_box(&out);
            })
        });
    }
    // The floor: clearing the frame alone.
    let mut out = RgbImage::new(512, 512);
    group.bench_function("clear_only", |b| {
        b.iter(|| {
            out.data.fill(0);
            std::hint::black_box(&out);
        })
    });
    group.finish();
}

criterion_group!(benches, bench_render);
criterion_main!(benches);
