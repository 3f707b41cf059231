//! Pairwise squared distances through the Gram matrix (64x64 RGB-sized vectors).

mod common;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

fn bench(c: &mut Criterion) {
    let d = 64 * 64 * 3;
    let mut group = c.benchmark_group("pairwise_sq_distances");
    group.sample_size(10);
    for n in [500usize, 1000, 2000] {
        let x = common::disk_images(n, 111, 1);
        let x: Vec<f32> = x.iter().cycle().take(n * d).copied().collect();
        group.throughput(Throughput::Elements((n * n) as u64));
        group.bench_with_input(BenchmarkId::from_parameter(n), &x, |b, x| {
            b.iter(|| _core::distance::pairwise_sq_distances(x, n, d).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
