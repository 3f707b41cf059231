//! Pairwise squared distances through the Gram matrix (64x64 RGB-sized vectors).

mod common;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

fn bench(c: &mut Criterion) {
    let side = 64;
    let d = side * side * 3;
    let mut group = c.benchmark_group("pairwise_sq_distances");
    group.sample_size(10);
    for n in [500usize, 1000, 2000] {
        let x = common::rgb(&common::disk_images(n, side, 1), side);
        group.throughput(Throughput::Elements((n * n) as u64));
        group.bench_with_input(BenchmarkId::from_parameter(n), &x, |b, x| {
            b.iter(|| _core::distance::pairwise_sq_distances(x, n, d).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
