//! All-pairs geodesics on a k = 10 neighbourhood graph of 2-DOF sightings: Dijkstra along
//! the edges, and fast marching across the graph's triangles.

mod common;

use _core::graph::Graph;
use _core::knn::{knn, DEFAULT_BLOCK};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

fn bench(c: &mut Criterion) {
    let side = 32;
    let mut group = c.benchmark_group("geodesic_all_pairs");
    group.sample_size(10);
    let graphs: Vec<(usize, Graph)> = [1000usize, 2000, 4000]
        .into_iter()
        .map(|n| {
            let x = common::disk_images(n, side, 3);
            (n, Graph::from_neighbours(&knn(&x, n, side * side, 10, DEFAULT_BLOCK).unwrap()))
        })
        .collect();
    for (n, graph) in &graphs {
        group.throughput(Throughput::Elements((n * n) as u64));
        group.bench_with_input(BenchmarkId::from_parameter(n), graph, |b, g| {
            b.iter(|| _core::geodesic::all_pairs(g).unwrap())
        });
    }
    group.finish();
    let mut group = c.benchmark_group("geodesic_all_pairs_triangles");
    group.sample_size(10);
    for (n, graph) in &graphs {
        group.throughput(Throughput::Elements((n * n) as u64));
        group.bench_with_input(BenchmarkId::from_parameter(n), graph, |b, g| {
            b.iter(|| _core::geodesic_fm::all_pairs_fast_marching(g).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
