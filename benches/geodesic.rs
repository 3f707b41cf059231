//! All-pairs Dijkstra on a k = 10 neighbourhood graph of 2-DOF sightings.

mod common;

use _core::knn::{knn, Graph, DEFAULT_BLOCK};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

fn bench(c: &mut Criterion) {
    let side = 32;
    let mut group = c.benchmark_group("geodesic_all_pairs");
    group.sample_size(10);
    for n in [1000usize, 2000, 4000] {
        let x = common::disk_images(n, side, 3);
        let graph = Graph::from_neighbours(&knn(&x, n, side * side, 10, DEFAULT_BLOCK).unwrap());
        group.throughput(Throughput::Elements((n * n) as u64));
        group.bench_with_input(BenchmarkId::from_parameter(n), &graph, |b, g| {
            b.iter(|| _core::geodesic::all_pairs(g).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
