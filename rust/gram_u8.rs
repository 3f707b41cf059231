//! Exact squared distances between 8-bit images, at four times the multiply-adds of f32.
//!
//! Sightings from a camera are bytes. AVX-512 VNNI's `vpdpbusd` multiplies 64 unsigned bytes
//! by 64 signed bytes and adds each group of four products into one of sixteen i32 lanes: four
//! times the multiply-adds of an f32 FMA per instruction, and no rounding. With the signed
//! operand holding `y - 128`,
//!
//! ```text
//! x.y = sum_k x_k (y_k - 128) + 128 sum_k x_k,
//! ```
//!
//! so dot products and squared distances `|x|^2 + |y|^2 - 2 x.y` are exact integers: the
//! neighbours found need no re-ranking, and ties are real ties.
//!
//! The samples are packed once, as rows (the unsigned operand, broadcast four bytes at a time)
//! and as panels of [`PANEL`] samples interleaved four bytes at a time (the signed operand,
//! four registers per step). A tile of [`TILE_ROWS`] rows against one panel keeps its 24
//! accumulators in registers over the whole row; a panel of image rows fits in L2, so the
//! pixels need no further blocking.
//!
//! `unsafe` is confined to the register kernel: intrinsics behind a runtime CPU-feature check
//! and pointer reads whose bounds are asserted before the loop. It is there because it is
//! measured to matter: on the 2-link arm's sightings (N = 4000, 7060 varying bytes) the k-NN
//! search drops from 0.85 s with f32 products to the figures in `docs/benchmarks.md`.

use rayon::prelude::*;

/// Samples per packed panel: four 512-bit registers of sixteen i32 lanes.
pub const PANEL: usize = 64;

/// Rows per register tile: 6 x 4 accumulators plus the 4 panel registers fit in 32.
const TILE_ROWS: usize = 6;

/// Longest packed row, in bytes, whose i32 accumulators cannot overflow: each byte adds at
/// most `255 * 128` in magnitude, and `65536 * 255 * 128 < 2^31`.
pub const MAX_ROW_BYTES: usize = 65536;

/// Whether this CPU runs the kernel (AVX-512 F and VNNI).
pub fn available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f") && std::arch::is_x86_feature_detected!("avx512vnni")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Samples packed for the kernel: the chosen columns of each, padded to whole 4-byte groups.
pub struct PackedBytes {
    n: usize,
    groups: usize,
    /// Row-major `n x 4 groups`, zero padded: the unsigned operand.
    rows: Vec<u8>,
    /// `ceil(n / PANEL)` panels, each `[groups][PANEL][4]` of `value - 128`: the signed
    /// operand. Padding samples of the last panel are zero; padding columns meet zeros in
    /// `rows`, so they add nothing.
    panels: Vec<i8>,
    sums: Vec<i64>,
    sq_norms: Vec<i64>,
}

impl PackedBytes {
    /// Packs the columns `columns` of the row-major `n x d` byte matrix `x`.
    ///
    /// Returns `None` when the kernel cannot run: no AVX-512 VNNI on this CPU, or rows longer
    /// than [`MAX_ROW_BYTES`].
    pub fn new(x: &[u8], n: usize, d: usize, columns: &[u32]) -> Option<Self> {
        assert_eq!(x.len(), n * d, "x must hold n x d bytes");
        assert!(columns.iter().all(|&c| (c as usize) < d), "column out of range");
        let groups = columns.len().div_ceil(4).max(1);
        let row_bytes = 4 * groups;
        if !available() || row_bytes > MAX_ROW_BYTES {
            return None;
        }
        let mut rows = vec![0u8; n * row_bytes];
        rows.par_chunks_mut(row_bytes).zip(x.par_chunks(d)).for_each(|(dst, src)| {
            for (o, &c) in dst.iter_mut().zip(columns) {
                *o = src[c as usize];
            }
        });
        let n_panels = n.div_ceil(PANEL);
        let mut panels = vec![0i8; n_panels * groups * PANEL * 4];
        panels.par_chunks_mut(groups * PANEL * 4).enumerate().for_each(|(p, panel)| {
            let first = p * PANEL;
            for s in 0..PANEL.min(n - first) {
                let row = &rows[(first + s) * row_bytes..(first + s + 1) * row_bytes];
                for (g, four) in row.chunks_exact(4).enumerate() {
                    let at = (g * PANEL + s) * 4;
                    for (o, &v) in panel[at..at + 4].iter_mut().zip(four) {
                        *o = (v ^ 0x80) as i8; // v - 128, as a signed byte
                    }
                }
            }
        });
        let (sums, sq_norms) = rows
            .par_chunks(row_bytes)
            .map(|row| {
                row.iter().fold((0i64, 0i64), |(s, q), &v| (s + v as i64, q + (v as i64) * (v as i64)))
            })
            .unzip();
        Some(Self { n, groups, rows, panels, sums, sq_norms })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Exact squared distances between samples `i0..i1` and `j0..j1`, row-major into `out`
    /// (`(i1 - i0) x (j1 - j0)`), as f64 (exact: the integers stay far below 2^53).
    ///
    /// `j0` must start a panel (a multiple of [`PANEL`]).
    pub fn sq_distances(&self, (i0, i1): (usize, usize), (j0, j1): (usize, usize), out: &mut [f64]) {
        assert!(i0 <= i1 && i1 <= self.n && j0 <= j1 && j1 <= self.n, "sample range out of bounds");
        assert_eq!(j0 % PANEL, 0, "j0 must start a panel");
        let (mi, mj) = (i1 - i0, j1 - j0);
        assert!(out.len() >= mi * mj, "out too small");
        let row_bytes = 4 * self.groups;
        let panel_len = self.groups * PANEL * 4;
        let mut tile = [[0i32; PANEL]; TILE_ROWS];
        for p in j0 / PANEL..j1.div_ceil(PANEL) {
            let c0 = p * PANEL;
            let width = PANEL.min(j1 - c0);
            let panel = &self.panels[p * panel_len..(p + 1) * panel_len];
            for r0 in (i0..i1).step_by(TILE_ROWS) {
                let mr = TILE_ROWS.min(i1 - r0);
                let rows = &self.rows[r0 * row_bytes..(r0 + mr) * row_bytes];
                dot_tile(rows, mr, self.groups, panel, &mut tile);
                for (r, dots) in tile[..mr].iter().enumerate() {
                    let i = r0 + r;
                    let (shift, sq_i) = (128 * self.sums[i], self.sq_norms[i]);
                    let dst = &mut out[(i - i0) * mj + (c0 - j0)..][..width];
                    for ((o, &dot), &sq_j) in dst.iter_mut().zip(dots).zip(&self.sq_norms[c0..c0 + width]) {
                        *o = (sq_i + sq_j - 2 * (dot as i64 + shift)) as f64;
                    }
                }
            }
        }
    }
}

/// `tile[r][s] = sum_k rows[r][k] * panel[s][k]` for the first `mr` rows.
fn dot_tile(rows: &[u8], mr: usize, groups: usize, panel: &[i8], tile: &mut [[i32; PANEL]; TILE_ROWS]) {
    assert!(mr <= TILE_ROWS && rows.len() >= mr * 4 * groups && panel.len() >= groups * PANEL * 4);
    #[cfg(target_arch = "x86_64")]
    {
        assert!(available(), "dot_tile needs AVX-512 VNNI");
        // SAFETY: the CPU features were checked just above; the kernel reads `mr` rows of
        // `4 groups` bytes from `rows` and `groups` steps of `4 PANEL` bytes from `panel`,
        // both asserted to be in bounds.
        unsafe {
            let (a, b) = (rows.as_ptr(), panel.as_ptr());
            match mr {
                6 => vnni::tile::<6>(a, groups, b, tile),
                5 => vnni::tile::<5>(a, groups, b, tile),
                4 => vnni::tile::<4>(a, groups, b, tile),
                3 => vnni::tile::<3>(a, groups, b, tile),
                2 => vnni::tile::<2>(a, groups, b, tile),
                1 => vnni::tile::<1>(a, groups, b, tile),
                _ => {}
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (rows, mr, groups, panel, tile);
        unreachable!("PackedBytes::new refuses CPUs without AVX-512 VNNI");
    }
}

#[cfg(target_arch = "x86_64")]
mod vnni {
    use std::arch::x86_64::*;

    use super::{PANEL, TILE_ROWS};

    /// `MR` rows (each `groups` 4-byte groups, contiguous) against one panel.
    ///
    /// # Safety
    /// AVX-512 F and VNNI present; `a` valid for `MR * 4 * groups` bytes and `b` for
    /// `groups * 4 * PANEL` bytes.
    #[target_feature(enable = "avx512f,avx512vnni")]
    pub(super) unsafe fn tile<const MR: usize>(
        a: *const u8,
        groups: usize,
        b: *const i8,
        out: &mut [[i32; PANEL]; TILE_ROWS],
    ) {
        let lda = 4 * groups;
        let mut acc = [[_mm512_setzero_si512(); 4]; MR];
        for g in 0..groups {
            let step = b.add(g * 4 * PANEL) as *const __m512i;
            let panel = [
                _mm512_loadu_si512(step),
                _mm512_loadu_si512(step.add(1)),
                _mm512_loadu_si512(step.add(2)),
                _mm512_loadu_si512(step.add(3)),
            ];
            for (r, acc_r) in acc.iter_mut().enumerate() {
                let four = (a.add(r * lda + 4 * g) as *const i32).read_unaligned();
                let x = _mm512_set1_epi32(four);
                for (acc_rc, &p) in acc_r.iter_mut().zip(&panel) {
                    *acc_rc = _mm512_dpbusd_epi32(*acc_rc, x, p);
                }
            }
        }
        for (acc_r, out_r) in acc.iter().zip(out.iter_mut()) {
            for (c, &v) in acc_r.iter().enumerate() {
                _mm512_storeu_si512(out_r.as_mut_ptr().add(16 * c) as *mut __m512i, v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    fn random_bytes(n: usize, d: usize, seed: u64) -> Vec<u8> {
        let mut rng = SplitMix64::new(seed);
        (0..n * d).map(|_| (rng.next_u64() % 256) as u8).collect()
    }

    fn brute(x: &[u8], d: usize, i: usize, j: usize, columns: &[u32]) -> f64 {
        columns
            .iter()
            .map(|&c| {
                let t = x[i * d + c as usize] as i64 - x[j * d + c as usize] as i64;
                t * t
            })
            .sum::<i64>() as f64
    }

    #[test]
    fn distances_are_exact_integers() {
        if !available() {
            eprintln!("no AVX-512 VNNI here: nothing to test");
            return;
        }
        // Sizes that leave partial tiles, partial panels and a partial 4-byte group; extreme
        // bytes (0 and 255) test the offset arithmetic.
        for (n, d, seed) in [(1, 1, 0), (7, 5, 1), (70, 13, 2), (131, 64, 3), (200, 301, 4)] {
            let mut x = random_bytes(n, d, seed);
            x[0] = 255;
            if x.len() > 1 {
                x[1] = 0;
            }
            let all: Vec<u32> = (0..d as u32).collect();
            let some: Vec<u32> = (0..d as u32).filter(|c| c % 3 != 1).collect();
            for columns in [&all, &some] {
                let p = PackedBytes::new(&x, n, d, columns).unwrap();
                for (i0, i1, j0, j1) in [(0, n, 0, n), (n / 3, n, 0, n.min(PANEL + 5))] {
                    let mut out = vec![f64::NAN; (i1 - i0) * (j1 - j0)];
                    p.sq_distances((i0, i1), (j0, j1), &mut out);
                    for i in i0..i1 {
                        for j in j0..j1 {
                            let want = brute(&x, d, i, j, columns);
                            assert_eq!(out[(i - i0) * (j1 - j0) + (j - j0)], want, "n {n} d {d} ({i}, {j})");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn longest_rows_do_not_overflow() {
        if !available() {
            return;
        }
        // Rows of MAX_ROW_BYTES bytes of 255 against 0: the extreme accumulator values.
        let d = MAX_ROW_BYTES;
        let mut x = vec![255u8; 2 * d];
        x[d..].fill(0);
        let all: Vec<u32> = (0..d as u32).collect();
        let p = PackedBytes::new(&x, 2, d, &all).unwrap();
        let mut out = vec![0.0; 4];
        p.sq_distances((0, 2), (0, 2), &mut out);
        let far = (255.0f64 * 255.0) * d as f64;
        assert_eq!(out, vec![0.0, far, far, 0.0]);
        assert!(
            PackedBytes::new(&vec![0u8; d + 8], 1, d + 8, &(0..(d + 8) as u32).collect::<Vec<_>>()).is_none()
        );
    }
}
