//! The Visual Collision Theorem's node test: N packed 64x64 robot masks against K obstacles.

use _core::overlap::{overlap_any, overlap_counts, pack_masks, words_for};
use _core::rng::SplitMix64;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

fn bench(c: &mut Criterion) {
    let pixels = 64 * 64;
    let w = words_for(pixels);
    let mut rng = SplitMix64::new(5);
    let mut group = c.benchmark_group("overlap_64x64");
    for (n, k) in [(4000usize, 1usize), (4000, 4), (16000, 1)] {
        let masks: Vec<u8> = (0..n * pixels).map(|_| (rng.next_f64() < 0.05) as u8).collect();
        let obstacles: Vec<u8> = (0..k * pixels).map(|_| (rng.next_f64() < 0.02) as u8).collect();
        let (a, b) = (pack_masks(&masks, n, pixels).unwrap(), pack_masks(&obstacles, k, pixels).unwrap());
        group.throughput(Throughput::Elements((n * k) as u64));
        group.bench_with_input(BenchmarkId::new("any", format!("{n}x{k}")), &(&a, &b), |bch, (a, b)| {
            bch.iter(|| overlap_any(a, n, b, k, w).unwrap())
        });
        group.bench_with_input(BenchmarkId::new("counts", format!("{n}x{k}")), &(&a, &b), |bch, (a, b)| {
            bch.iter(|| overlap_counts(a, n, b, k, w).unwrap())
        });
    }
    group.bench_function("pack_4000", |bch| {
        let masks: Vec<u8> = (0..4000 * pixels).map(|i| (i % 7 == 0) as u8).collect();
        bch.iter(|| pack_masks(&masks, 4000, pixels).unwrap())
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
