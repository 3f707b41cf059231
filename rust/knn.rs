//! Exact k-nearest-neighbour search on image vectors (paper, algorithm 1, step 1); the
//! neighbourhood graph built from it is [`crate::graph::Graph`].
//!
//! The search walks the Gram matrix in square blocks so that memory stays `O(n k)` plus one
//! block per thread. For the self-search only blocks on and above the diagonal are multiplied
//! (a block `(I, J)` updates the candidates of the rows of `I` and of `J`), which halves the
//! flops of the one expensive step. Gram distances are rounded in f32, so each row keeps a few
//! spare candidates that are re-ranked with exact distances. Byte images ([`knn_u8`]) get
//! exact integer distances from [`crate::gram_u8`] and need no re-ranking.

use std::sync::Mutex;

use faer::Par;
use rayon::prelude::*;

use crate::distance::{check_data, exact_sq_distance, gram_block, row_sq_norms};
use crate::error::{check_len, Error, Result};
use crate::gram_u8::{PackedBytes, PANEL};

/// Default rows per Gram block: big enough for an efficient matrix product, small enough that
/// there are many blocks to share between threads.
pub const DEFAULT_BLOCK: usize = 384;

/// Spare candidates kept per row for the exact re-ranking.
fn spare_candidates(k: usize) -> usize {
    (k / 2).max(8)
}

/// The `k` nearest neighbours of every row: indices and euclidean distances, row-major
/// `n x k`, each row sorted by distance (ties by index).
#[derive(Debug, Clone, PartialEq)]
pub struct Neighbours {
    pub n: usize,
    pub k: usize,
    pub indices: Vec<u32>,
    pub distances: Vec<f64>,
}

/// A distance key of the candidate lists: f32 Gram estimates, or exact f64 values.
trait Key: Copy + PartialOrd + Send + Sync {
    const INFINITY: Self;
    fn is_finite(self) -> bool;
}

impl Key for f32 {
    const INFINITY: Self = f32::INFINITY;
    fn is_finite(self) -> bool {
        f32::is_finite(self)
    }
}

impl Key for f64 {
    const INFINITY: Self = f64::INFINITY;
    fn is_finite(self) -> bool {
        f64::is_finite(self)
    }
}

/// The `cap` smallest `(distance, index)` pairs seen so far, kept sorted.
///
/// Ties are broken by index, so the result does not depend on the order in which blocks are
/// visited, hence not on the thread count.
#[derive(Debug, Clone)]
struct TopK<K> {
    dist: Vec<K>,
    idx: Vec<u32>,
    cap: usize,
}

impl<K: Key> TopK<K> {
    fn new(cap: usize) -> Self {
        Self { dist: Vec::with_capacity(cap), idx: Vec::with_capacity(cap), cap }
    }

    #[inline]
    fn worse(a: (K, u32), b: (K, u32)) -> bool {
        a.0 > b.0 || (a.0 == b.0 && a.1 > b.1)
    }

    /// The distance a new candidate must not exceed to enter.
    #[inline]
    fn bound(&self) -> K {
        if self.dist.len() < self.cap {
            K::INFINITY
        } else {
            self.dist[self.cap - 1]
        }
    }

    #[inline]
    fn push(&mut self, d: K, i: u32) {
        if !d.is_finite() {
            return; // the excluded self-distance
        }
        let len = self.dist.len();
        if len == self.cap {
            if !Self::worse((self.dist[len - 1], self.idx[len - 1]), (d, i)) {
                return;
            }
            self.dist.pop();
            self.idx.pop();
        }
        let mut pos = self.dist.len();
        while pos > 0 && Self::worse((self.dist[pos - 1], self.idx[pos - 1]), (d, i)) {
            pos -= 1;
        }
        self.dist.insert(pos, d);
        self.idx.insert(pos, i);
    }

    fn merge(&mut self, other: &TopK<K>) {
        for (&d, &i) in other.dist.iter().zip(&other.idx) {
            self.push(d, i);
        }
    }
}

/// Row range of block `b`.
fn block_rows(b: usize, block: usize, n: usize) -> (usize, usize) {
    (b * block, ((b + 1) * block).min(n))
}

/// The `cap` nearest candidates of every sample, itself excluded, from squared distances
/// supplied block by block.
///
/// `fill(rows_i, rows_j, out)` writes the squared distances between two row ranges,
/// row-major. Only blocks on and above the diagonal are asked for: a block `(I, J)` updates
/// the candidates of the rows of `I` and of `J`, which halves the expensive step.
fn upper_triangle_search<K, F>(n: usize, cap: usize, block: usize, fill: F) -> Vec<TopK<K>>
where
    K: Key,
    F: Fn((usize, usize), (usize, usize), &mut [K]) + Sync,
{
    let n_blocks = n.div_ceil(block);
    let candidates: Vec<Mutex<Vec<TopK<K>>>> = (0..n_blocks)
        .map(|b| {
            let (r0, r1) = block_rows(b, block, n);
            Mutex::new(vec![TopK::new(cap); r1 - r0])
        })
        .collect();
    let pairs: Vec<(usize, usize)> =
        (0..n_blocks).flat_map(|bi| (bi..n_blocks).map(move |bj| (bi, bj))).collect();

    let visit = |dist: &mut Vec<K>, &(bi, bj): &(usize, usize)| {
        let (i0, i1) = block_rows(bi, block, n);
        let (j0, j1) = block_rows(bj, block, n);
        let (mi, mj) = (i1 - i0, j1 - j0);
        dist.resize(mi * mj, K::INFINITY);
        fill((i0, i1), (j0, j1), &mut dist[..mi * mj]);
        if bi == bj {
            (0..mi).for_each(|r| dist[r * mj + r] = K::INFINITY); // no sample is its own neighbour
        }
        // Each row's current k-th distance, in a flat array, rejects almost every entry
        // with one contiguous read.
        let mut rows_i = vec![TopK::new(cap); mi];
        for (r, row) in dist.chunks_exact(mj).enumerate() {
            let (top, mut bound) = (&mut rows_i[r], K::INFINITY);
            for (c, &v) in row.iter().enumerate() {
                if v <= bound {
                    top.push(v, (j0 + c) as u32);
                    bound = top.bound();
                }
            }
        }
        merge_into(&candidates[bi], &rows_i);
        if bi != bj {
            let mut rows_j = vec![TopK::new(cap); mj];
            let mut bound = vec![K::INFINITY; mj];
            for (r, row) in dist.chunks_exact(mj).enumerate() {
                for (c, &v) in row.iter().enumerate() {
                    if v <= bound[c] {
                        rows_j[c].push(v, (i0 + r) as u32);
                        bound[c] = rows_j[c].bound();
                    }
                }
            }
            merge_into(&candidates[bj], &rows_j);
        }
    };
    if pairs.len() == 1 {
        visit(&mut Vec::new(), &pairs[0]);
    } else {
        pairs.par_iter().for_each_init(Vec::new, visit);
    }
    candidates.into_iter().flat_map(|m| m.into_inner().unwrap_or_else(|e| e.into_inner())).collect()
}

fn merge_into<K: Key>(slot: &Mutex<Vec<TopK<K>>>, local: &[TopK<K>]) {
    let mut guard = slot.lock().unwrap_or_else(|e| e.into_inner());
    for (global, part) in guard.iter_mut().zip(local) {
        global.merge(part);
    }
}

fn check_k(n: usize, k: usize) -> Result<()> {
    if k == 0 {
        return Err(Error::InvalidArgument("n_neighbors must be at least 1".into()));
    }
    if n < k + 1 {
        return Err(Error::TooFewSamples { n_samples: n, needed: k + 1, what: "a k-NN graph" });
    }
    Ok(())
}

/// The exact `k` nearest neighbours of every row of `x` (`n x d`, row-major), itself excluded.
///
/// # Errors
/// [`Error::TooFewSamples`] if `n < k + 1`; [`Error::Shape`]/[`Error::NonFinite`] for bad data;
/// [`Error::InvalidArgument`] if `k == 0`.
///
/// # Example
/// ```
/// let x = [0.0f32, 1.0, 3.0, 7.0];
/// let nb = _core::knn::knn(&x, 4, 1, 1, 512).unwrap();
/// assert_eq!(nb.indices, vec![1, 0, 1, 2]);
/// assert_eq!(nb.distances, vec![1.0, 1.0, 2.0, 4.0]);
/// ```
pub fn knn(x: &[f32], n: usize, d: usize, k: usize, block: usize) -> Result<Neighbours> {
    check_data("x", x, n, d)?;
    check_k(n, k)?;
    let cap = (k + spare_candidates(k)).min(n - 1);
    let norms = row_sq_norms(x, n, d);
    let candidates = upper_triangle_search(n, cap, block.max(1), |(i0, i1), (j0, j1), out: &mut [f32]| {
        let (mi, mj) = (i1 - i0, j1 - j0);
        // J x I column-major is I x J row-major.
        gram_block(&x[j0 * d..j1 * d], mj, &x[i0 * d..i1 * d], mi, d, out, Par::Seq);
        for (row, &nr) in out.chunks_exact_mut(mj).zip(&norms[i0..i1]) {
            for (g, &nc) in row.iter_mut().zip(&norms[j0..j1]) {
                *g = (nr + nc - 2.0 * *g).max(0.0);
            }
        }
    });
    Ok(rerank(x, x, d, k, &candidates))
}

/// The exact `k` nearest neighbours of every row of the byte matrix `x` (`n x d`), itself
/// excluded: 8-bit images as a camera gives them.
///
/// Columns that never vary are dropped (they add nothing to any distance). Where the CPU
/// has AVX-512 VNNI the distances are exact integer products ([`crate::gram_u8`]), with no
/// candidates to re-rank; elsewhere, and for rows over [`crate::gram_u8::MAX_ROW_BYTES`]
/// varying bytes, the samples are shifted by whole numbers into f32
/// ([`crate::prepare::shift_byte_columns`]) and searched by [`knn`], whose re-ranking then
/// computes the same exact distances. Both give the same neighbours and distances.
///
/// # Errors
/// As [`knn`]; [`Error::InvalidArgument`] if all samples are identical.
pub fn knn_u8(x: &[u8], n: usize, d: usize, k: usize, block: usize) -> Result<Neighbours> {
    check_len("x", x.len(), n, d)?;
    if n == 0 || d == 0 {
        return Err(Error::Shape(format!("x is empty ({n} x {d})")));
    }
    check_k(n, k)?;
    let columns = crate::prepare::varying_byte_columns(x, n, d)?;
    let Some(packed) = PackedBytes::new(x, n, d, &columns) else {
        let shifted = crate::prepare::shift_byte_columns(x, n, d, &columns);
        return knn(&shifted, n, columns.len(), k, block);
    };
    // Blocks of whole panels: the kernel's column ranges start on a panel.
    let block = block.max(1).div_ceil(PANEL) * PANEL;
    let candidates = upper_triangle_search(n, k, block, |rows_i, rows_j, out: &mut [f64]| {
        packed.sq_distances(rows_i, rows_j, out)
    });
    let mut indices = Vec::with_capacity(n * k);
    let mut distances = Vec::with_capacity(n * k);
    for top in &candidates {
        indices.extend_from_slice(&top.idx);
        distances.extend(top.dist.iter().map(|&sq| sq.sqrt()));
    }
    Ok(Neighbours { n, k, indices, distances })
}

/// Replaces the f32 Gram distances of the candidates by exact ones and keeps the best `k`.
fn rerank(queries: &[f32], data: &[f32], d: usize, k: usize, candidates: &[TopK<f32>]) -> Neighbours {
    let m = candidates.len();
    let rows: Vec<(Vec<u32>, Vec<f64>)> = candidates
        .par_iter()
        .enumerate()
        .map(|(q, top)| {
            let qrow = &queries[q * d..(q + 1) * d];
            let mut exact: Vec<(f64, u32)> = top
                .idx
                .iter()
                .map(|&j| (exact_sq_distance(qrow, &data[j as usize * d..(j as usize + 1) * d]), j))
                .collect();
            exact.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            exact.truncate(k);
            (exact.iter().map(|e| e.1).collect(), exact.iter().map(|e| e.0.sqrt()).collect())
        })
        .collect();
    let mut indices = Vec::with_capacity(m * k);
    let mut distances = Vec::with_capacity(m * k);
    for (i, dd) in rows {
        indices.extend(i);
        distances.extend(dd);
    }
    Neighbours { n: m, k, indices, distances }
}

/// The exact `k` nearest rows of `data` (`n x d`) for every row of `queries` (`m x d`).
///
/// Used to place new sightings (visual querying, `transform`). No row is excluded: a query
/// identical to a data row finds it at distance zero.
///
/// # Errors
/// As [`knn`]; [`Error::TooFewSamples`] if `n < k`.
pub fn knn_query(
    queries: &[f32],
    m: usize,
    data: &[f32],
    n: usize,
    d: usize,
    k: usize,
    block: usize,
) -> Result<Neighbours> {
    check_data("queries", queries, m, d)?;
    check_data("data", data, n, d)?;
    if k == 0 {
        return Err(Error::InvalidArgument("n_neighbors must be at least 1".into()));
    }
    if n < k {
        return Err(Error::TooFewSamples { n_samples: n, needed: k, what: "a k-NN query" });
    }
    let block = block.max(1);
    let cap = (k + spare_candidates(k)).min(n);
    let qnorms = row_sq_norms(queries, m, d);
    let dnorms = row_sq_norms(data, n, d);
    let n_qblocks = m.div_ceil(block);
    let n_dblocks = n.div_ceil(block);
    let candidates: Vec<TopK<f32>> = (0..n_qblocks)
        .into_par_iter()
        .flat_map_iter(|bq| {
            let (q0, q1) = block_rows(bq, block, m);
            let mq = q1 - q0;
            let mut tops = vec![TopK::new(cap); mq];
            let mut gram = Vec::new();
            for bd in 0..n_dblocks {
                let (j0, j1) = block_rows(bd, block, n);
                let mj = j1 - j0;
                gram.resize(mq * mj, 0.0);
                gram_block(&queries[q0 * d..q1 * d], mq, &data[j0 * d..j1 * d], mj, d, &mut gram, Par::Seq);
                for c in 0..mj {
                    for (r, top) in tops.iter_mut().enumerate() {
                        let sq = (qnorms[q0 + r] + dnorms[j0 + c] - 2.0 * gram[c * mq + r]).max(0.0);
                        top.push(sq, (j0 + c) as u32);
                    }
                }
            }
            tops
        })
        .collect();
    Ok(rerank(queries, data, d, k, &candidates))
}

/// For every pair of components, the closest pair of points between them, with its exact
/// euclidean distance: the edges scikit-learn's Isomap adds to join a disconnected graph.
///
/// # Errors
/// [`Error::Shape`] if `labels` does not have `n` entries.
pub fn closest_pairs_between_components(
    x: &[f32],
    n: usize,
    d: usize,
    labels: &[u32],
    block: usize,
) -> Result<Vec<(u32, u32, f64)>> {
    check_data("x", x, n, d)?;
    if labels.len() != n {
        return Err(Error::Shape(format!("labels has {} entries, x has {n} rows", labels.len())));
    }
    let c = labels.iter().map(|&l| l as usize + 1).max().unwrap_or(0);
    if c < 2 {
        return Ok(Vec::new());
    }
    let block = block.max(1);
    let norms = row_sq_norms(x, n, d);
    let n_blocks = n.div_ceil(block);
    let pairs: Vec<(usize, usize)> =
        (0..n_blocks).flat_map(|bi| (bi..n_blocks).map(move |bj| (bi, bj))).collect();
    let none = (f32::INFINITY, u32::MAX, u32::MAX);
    let best = pairs
        .par_iter()
        .fold(
            || (vec![none; c * c], Vec::new()),
            |(mut best, mut gram), &(bi, bj)| {
                let (i0, i1) = block_rows(bi, block, n);
                let (j0, j1) = block_rows(bj, block, n);
                let (mi, mj) = (i1 - i0, j1 - j0);
                gram.resize(mi * mj, 0.0);
                gram_block(&x[i0 * d..i1 * d], mi, &x[j0 * d..j1 * d], mj, d, &mut gram, Par::Seq);
                for cc in 0..mj {
                    for r in 0..mi {
                        let (i, j) = (i0 + r, j0 + cc);
                        let (li, lj) = (labels[i] as usize, labels[j] as usize);
                        if li == lj {
                            continue;
                        }
                        let sq = (norms[i] + norms[j] - 2.0 * gram[cc * mi + r]).max(0.0);
                        let (a, b, ia, ib) = if li < lj { (li, lj, i, j) } else { (lj, li, j, i) };
                        let slot = &mut best[a * c + b];
                        if (sq, ia as u32, ib as u32) < *slot {
                            *slot = (sq, ia as u32, ib as u32);
                        }
                    }
                }
                (best, gram)
            },
        )
        .map(|(best, _)| best)
        .reduce(
            || vec![none; c * c],
            |mut a, b| {
                for (x, y) in a.iter_mut().zip(b) {
                    if y < *x {
                        *x = y;
                    }
                }
                a
            },
        );
    let mut edges = Vec::new();
    for a in 0..c {
        for b in a + 1..c {
            let (_, i, j) = best[a * c + b];
            if i != u32::MAX {
                let (iu, ju) = (i as usize, j as usize);
                let dist = exact_sq_distance(&x[iu * d..(iu + 1) * d], &x[ju * d..(ju + 1) * d]).sqrt();
                edges.push((i, j, dist));
            }
        }
    }
    Ok(edges)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    fn random(n: usize, d: usize, seed: u64) -> Vec<f32> {
        let mut rng = SplitMix64::new(seed);
        (0..n * d).map(|_| (rng.next_f64() * 255.0).round() as f32).collect()
    }

    fn brute_knn(x: &[f32], n: usize, d: usize, k: usize) -> Vec<Vec<(f64, u32)>> {
        (0..n)
            .map(|i| {
                let mut all: Vec<(f64, u32)> = (0..n)
                    .filter(|&j| j != i)
                    .map(|j| (exact_sq_distance(&x[i * d..(i + 1) * d], &x[j * d..(j + 1) * d]), j as u32))
                    .collect();
                all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                all.truncate(k);
                all
            })
            .collect()
    }

    #[test]
    fn knn_matches_brute_force_for_any_block_size() {
        let (n, d, k) = (157, 33, 6);
        let x = random(n, d, 11);
        let want = brute_knn(&x, n, d, k);
        for block in [1, 16, 50, 157, 1000] {
            let got = knn(&x, n, d, k, block).unwrap();
            for i in 0..n {
                for t in 0..k {
                    assert_eq!(got.indices[i * k + t], want[i][t].1, "row {i} block {block}");
                    assert!((got.distances[i * k + t] - want[i][t].0.sqrt()).abs() < 1e-9);
                }
            }
        }
    }

    fn random_bytes(n: usize, d: usize, seed: u64) -> Vec<u8> {
        let mut rng = SplitMix64::new(seed);
        // A few columns never vary, as the floor a fixed camera sees.
        (0..n * d).map(|i| if i % d % 7 == 3 { 40 } else { (rng.next_u64() % 256) as u8 }).collect()
    }

    fn check_against_brute_force(got: &Neighbours, x: &[f32], n: usize, d: usize, k: usize) {
        let want = brute_knn(x, n, d, k);
        for i in 0..n {
            for t in 0..k {
                assert_eq!(got.indices[i * k + t], want[i][t].1, "row {i}");
                assert_eq!(got.distances[i * k + t], want[i][t].0.sqrt(), "row {i}");
            }
        }
    }

    #[test]
    fn byte_knn_is_exact_for_any_block_size() {
        let (n, d, k) = (203, 45, 7);
        let x = random_bytes(n, d, 5);
        let xf: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        for block in [1, 64, 100, 1000] {
            check_against_brute_force(&knn_u8(&x, n, d, k, block).unwrap(), &xf, n, d, k);
        }
        // Ties (duplicate samples) are broken by index, as in the f32 search.
        let mut dup = x.clone();
        dup.copy_within(0..d, d);
        let f: Vec<f32> = dup.iter().map(|&v| v as f32).collect();
        assert_eq!(knn_u8(&dup, n, d, k, 64).unwrap().indices, knn(&f, n, d, k, 64).unwrap().indices);
    }

    #[test]
    fn byte_knn_of_rows_too_long_for_the_kernel_falls_back_exactly() {
        let (n, k) = (12, 3);
        // A seventh of the columns are constant: this leaves more varying bytes than the limit.
        let d = crate::gram_u8::MAX_ROW_BYTES * 7 / 6 + 100;
        let x = random_bytes(n, d, 9);
        let xf: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        // Shifted by whole numbers, the fallback's distances are the exact ones too.
        check_against_brute_force(&knn_u8(&x, n, d, k, 384).unwrap(), &xf, n, d, k);
    }

    #[test]
    fn byte_knn_rejects_bad_input() {
        assert!(matches!(knn_u8(&[1, 2, 3], 2, 2, 1, 64), Err(Error::Shape(_))));
        assert!(matches!(knn_u8(&[], 0, 2, 1, 64), Err(Error::Shape(_))));
        assert!(matches!(knn_u8(&[5, 5, 5, 5], 2, 2, 1, 64), Err(Error::InvalidArgument(_))));
        assert!(matches!(knn_u8(&[1, 2, 3, 4], 2, 2, 2, 64), Err(Error::TooFewSamples { .. })));
        assert!(matches!(knn_u8(&[1, 2, 3, 4], 2, 2, 0, 64), Err(Error::InvalidArgument(_))));
    }

    #[test]
    fn query_matches_brute_force() {
        let (n, m, d, k) = (90, 17, 20, 5);
        let data = random(n, d, 1);
        let queries = random(m, d, 2);
        let got = knn_query(&queries, m, &data, n, d, k, 32).unwrap();
        for q in 0..m {
            let mut all: Vec<(f64, u32)> = (0..n)
                .map(|j| {
                    (exact_sq_distance(&queries[q * d..(q + 1) * d], &data[j * d..(j + 1) * d]), j as u32)
                })
                .collect();
            all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            for t in 0..k {
                assert_eq!(got.indices[q * k + t], all[t].1);
            }
        }
    }

    #[test]
    fn closest_pairs_join_the_components() {
        // Two clusters far apart on a line.
        let x: Vec<f32> = vec![0.0, 1.0, 2.0, 100.0, 101.0];
        let bridge = closest_pairs_between_components(&x, 5, 1, &[0, 0, 0, 1, 1], 2).unwrap();
        assert_eq!(bridge, vec![(2, 3, 98.0)]);
        assert_eq!(closest_pairs_between_components(&x, 5, 1, &[0; 5], 2).unwrap(), vec![]);
    }

    #[test]
    fn too_few_samples_is_an_error() {
        let x = random(3, 2, 0);
        assert!(matches!(knn(&x, 3, 2, 3, 512), Err(Error::TooFewSamples { .. })));
        assert!(matches!(knn(&x, 3, 2, 0, 512), Err(Error::InvalidArgument(_))));
    }
}
