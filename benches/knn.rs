//! Exact k-NN graph of image vectors: float32 (blocked Gram, upper-triangle blocks, exact
//! re-ranking) and bytes (exact integer products, `gram_u8`), on the same images.

mod common;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

fn bench(c: &mut Criterion) {
    let side = 64;
    let d = side * side * 3;
    let mut f32_group = c.benchmark_group("knn_k10");
    f32_group.sample_size(10);
    let sizes = [1000usize, 2000, 4000];
    // Three channels of the same disk image: 64x64 RGB-sized rows, quantised like pixels.
    let images: Vec<Vec<f32>> =
        sizes.iter().map(|&n| common::rgb(&common::disk_images(n, side, 2), side)).collect();
    for (&n, x) in sizes.iter().zip(&images) {
        f32_group.throughput(Throughput::Elements(n as u64));
        f32_group.bench_with_input(BenchmarkId::from_parameter(n), x, |b, x| {
            b.iter(|| _core::knn::knn(x, n, d, 10, _core::knn::DEFAULT_BLOCK).unwrap())
        });
    }
    f32_group.finish();

    let mut u8_group = c.benchmark_group("knn_u8_k10");
    u8_group.sample_size(10);
    for (&n, x) in sizes.iter().zip(&images) {
        let bytes: Vec<u8> = x.iter().map(|&v| v as u8).collect();
        u8_group.throughput(Throughput::Elements(n as u64));
        u8_group.bench_with_input(BenchmarkId::from_parameter(n), &bytes, |b, x| {
            b.iter(|| _core::knn::knn_u8(x, n, d, 10, _core::knn::DEFAULT_BLOCK).unwrap())
        });
    }
    u8_group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
