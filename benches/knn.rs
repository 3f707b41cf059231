//! Exact k-NN graph of image vectors (blocked Gram, upper-triangle blocks, exact re-ranking).

mod common;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

fn bench(c: &mut Criterion) {
    let side = 64;
    let d = side * side * 3;
    let mut group = c.benchmark_group("knn_k10");
    group.sample_size(10);
    for n in [1000usize, 2000, 4000] {
        // Three channels of the same disk image: 64x64 RGB-sized rows.
        let gray = common::disk_images(n, side, 2);
        let x: Vec<f32> =
            gray.chunks(side * side).flat_map(|img| img.iter().chain(img).chain(img).copied()).collect();
        group.throughput(Throughput::Elements(n as u64));
        group.bench_with_input(BenchmarkId::from_parameter(n), &x, |b, x| {
            b.iter(|| _core::knn::knn(x, n, d, 10, _core::knn::DEFAULT_BLOCK).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
