//! Synthetic inputs shared by the benches: "images" of a soft disk moving in a square, so
//! that the k-NN graph and geodesics have the structure of real sightings.

#![allow(dead_code)]

use _core::rng::SplitMix64;

/// `n` images of `side x side` pixels of a Gaussian disk at random positions, row-major f32.
pub fn disk_images(n: usize, side: usize, seed: u64) -> Vec<f32> {
    let mut rng = SplitMix64::new(seed);
    let mut out = Vec::with_capacity(n * side * side);
    for _ in 0..n {
        let (cx, cy) = (0.2 + 0.6 * rng.next_f64(), 0.2 + 0.6 * rng.next_f64());
        for y in 0..side {
            for x in 0..side {
                let (fx, fy) = (x as f64 / side as f64 - cx, y as f64 / side as f64 - cy);
                // Quantised like 8-bit pixels (and free of subnormal floats, which would
                // make the arithmetic, not the algorithm, the thing measured).
                out.push((255.0 * (-(fx * fx + fy * fy) / 0.01).exp()).round() as f32);
            }
        }
    }
    out
}

/// The grey images as three identical channels: rows the size of 64x64 RGB sightings.
pub fn rgb(gray: &[f32], side: usize) -> Vec<f32> {
    gray.chunks(side * side).flat_map(|img| img.iter().chain(img).chain(img).copied()).collect()
}
