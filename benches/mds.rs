//! Classical MDS of geodesic distances (double centring + top-6 eigenpairs) and the residual
//! variance curve d = 1..6 from the one embedding.

mod common;

use _core::graph::Graph;
use _core::knn::{knn, DEFAULT_BLOCK};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

fn bench(c: &mut Criterion) {
    let side = 32;
    let mut mds = c.benchmark_group("classical_mds_m6");
    mds.sample_size(10);
    let mut inputs = Vec::new();
    for n in [1000usize, 2000, 4000] {
        let x = common::disk_images(n, side, 4);
        let graph = Graph::from_neighbours(&knn(&x, n, side * side, 10, DEFAULT_BLOCK).unwrap());
        let g = _core::geodesic::all_pairs(&graph).unwrap();
        mds.throughput(Throughput::Elements((n * n) as u64));
        mds.bench_with_input(BenchmarkId::from_parameter(n), &g, |b, g| {
            b.iter(|| _core::mds::classical_mds(g, n, 6, 0).unwrap())
        });
        inputs.push((n, g));
    }
    mds.finish();
    let mut rv = c.benchmark_group("residual_variance_m6");
    rv.sample_size(10);
    for (n, g) in &inputs {
        let (emb, _, _) = _core::mds::classical_mds(g, *n, 6, 0).unwrap();
        rv.throughput(Throughput::Elements((n * n / 2) as u64));
        rv.bench_with_input(BenchmarkId::from_parameter(n), &(g, emb), |b, (g, emb)| {
            b.iter(|| _core::residual::residual_variance(g, *n, emb, 6).unwrap())
        });
    }
    rv.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
