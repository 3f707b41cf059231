//! Squared euclidean distances between image vectors, through the Gram matrix.
//!
//! `|x - y|^2 = |x|^2 + |y|^2 - 2 x.y`, so all pairwise distances cost one matrix product,
//! which faer runs at close to the machine's peak. The identity loses digits in f32 when the
//! vectors are long and close together, so callers that need exact distances (the k-NN edge
//! weights) re-rank the Gram candidates with [`exact_sq_distance`].

use faer::linalg::matmul::matmul;
use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::{Accum, MatMut, MatRef, Par};
use rayon::prelude::*;

use crate::alloc::filled;
use crate::error::{check_len, Error, Result};

/// Below this many output entries the kernels run serially: rayon's overhead would dominate.
pub(crate) const PARALLEL_THRESHOLD: usize = 1 << 14;

/// Squared norm of every row of the row-major `n x d` matrix `x`, accumulated in f64.
pub fn row_sq_norms(x: &[f32], n: usize, d: usize) -> Vec<f32> {
    let norm = |row: &[f32]| exact_sq_norm(row) as f32;
    if n * d < PARALLEL_THRESHOLD {
        x.chunks_exact(d.max(1)).take(n).map(norm).collect()
    } else {
        x.par_chunks_exact(d.max(1)).take(n).map(norm).collect()
    }
}

/// `|a - b|^2` accumulated so that it is exact to f64 rounding for image data.
///
/// Eight f32 lanes over chunks of 256 values let the compiler vectorise the loop; each
/// chunk's partial sum goes to f64 before it can lose digits.
pub fn exact_sq_distance(a: &[f32], b: &[f32]) -> f64 {
    let mut total = 0.0f64;
    for (ca, cb) in a.chunks(256).zip(b.chunks(256)) {
        let mut lanes = [0.0f32; 8];
        let mut ia = ca.chunks_exact(8);
        let mut ib = cb.chunks_exact(8);
        for (xa, xb) in (&mut ia).zip(&mut ib) {
            for l in 0..8 {
                let t = xa[l] - xb[l];
                lanes[l] += t * t;
            }
        }
        let mut rest = 0.0f32;
        for (x, y) in ia.remainder().iter().zip(ib.remainder()) {
            let t = x - y;
            rest += t * t;
        }
        total += lanes.iter().map(|&v| v as f64).sum::<f64>() + rest as f64;
    }
    total
}

fn exact_sq_norm(a: &[f32]) -> f64 {
    a.chunks(256).map(|c| c.iter().map(|&v| v * v).sum::<f32>() as f64).sum()
}

/// Checks the buffer of an `n x d` matrix and that all of it is finite.
pub(crate) fn check_data(name: &str, x: &[f32], n: usize, d: usize) -> Result<()> {
    check_len(name, x.len(), n, d)?;
    if n == 0 || d == 0 {
        return Err(Error::Shape(format!("{name} is empty ({n} x {d})")));
    }
    // The largest magnitude, NaN and infinity read as infinite.
    let largest =
        |c: &[f32]| c.iter().fold(0.0f32, |m, v| if v.is_finite() { m.max(v.abs()) } else { f32::INFINITY });
    let max_abs = if x.len() < PARALLEL_THRESHOLD {
        largest(x)
    } else {
        x.par_chunks(4096).map(largest).reduce(|| 0.0, f32::max)
    };
    if !max_abs.is_finite() {
        return Err(Error::NonFinite(format!("{name} holds NaN or infinite values")));
    }
    // A squared distance sums d squared differences of up to twice the largest value: past
    // this it is infinite in float32, and infinite candidates are never neighbours.
    let limit = (f32::MAX / (4.0 * d as f32)).sqrt();
    if max_abs > limit {
        return Err(Error::InvalidArgument(format!(
            "{name} holds values up to {max_abs:e}; beyond {limit:e} the squared distances of \
             {d} features overflow float32 (scale the data down)"
        )));
    }
    Ok(())
}

/// Writes `dst = a b^T` for row-major `a` (`m x d`) and `b` (`n x d`) into the column-major
/// `m x n` buffer `dst`.
///
/// C-order numpy rows are the columns of faer's column-major view, so `a` is read as the
/// transpose of a `d x m` column-major matrix: no copy.
pub(crate) fn gram_block(a: &[f32], m: usize, b: &[f32], n: usize, d: usize, dst: &mut [f32], par: Par) {
    let a = MatRef::from_row_major_slice(a, m, d);
    let b = MatRef::from_row_major_slice(b, n, d);
    let dst = MatMut::from_column_major_slice_mut(&mut dst[..m * n], m, n);
    matmul(dst, Accum::Replace, a, b.transpose(), 1.0f32, par);
}

/// All pairwise squared euclidean distances of the rows of `x` (`n x d`, row-major).
///
/// Only the lower triangle of the Gram matrix is computed (half the flops of a full
/// product); the result is symmetric, clamped at zero, with an exact zero diagonal.
///
/// # Errors
/// [`Error::Shape`] if `x.len() != n * d` or the matrix is empty, [`Error::NonFinite`] for NaN.
///
/// # Example
/// ```
/// let x = [0.0f32, 0.0, 3.0, 4.0];
/// let d2 = _core::distance::pairwise_sq_distances(&x, 2, 2).unwrap();
/// assert_eq!(d2, vec![0.0, 25.0, 25.0, 0.0]);
/// ```
pub fn pairwise_sq_distances(x: &[f32], n: usize, d: usize) -> Result<Vec<f32>> {
    check_data("x", x, n, d)?;
    let norms = row_sq_norms(x, n, d);
    let mut out = filled(n, n, 0.0f32, "pairwise distances")?;
    {
        let xm = MatRef::from_row_major_slice(x, n, d);
        let dst = MatMut::from_column_major_slice_mut(&mut out, n, n);
        triangular::matmul(
            dst,
            BlockStructure::TriangularLower,
            Accum::Replace,
            xm,
            BlockStructure::Rectangular,
            xm.transpose(),
            BlockStructure::Rectangular,
            1.0f32,
            Par::rayon(0),
        );
    }
    // Column j of the column-major lower triangle holds rows i >= j; turn the Gram entries
    // into distances there, then mirror into the upper triangle.
    let fix_column = |(j, col): (usize, &mut [f32])| {
        col[j] = 0.0;
        for i in j + 1..n {
            col[i] = (norms[i] + norms[j] - 2.0 * col[i]).max(0.0);
        }
    };
    if n * n < PARALLEL_THRESHOLD {
        out.chunks_mut(n).enumerate().for_each(fix_column);
    } else {
        out.par_chunks_mut(n).enumerate().for_each(fix_column);
    }
    for j in 0..n {
        for i in j + 1..n {
            out[i * n + j] = out[j * n + i];
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn brute_force(x: &[f32], n: usize, d: usize) -> Vec<f64> {
        let mut out = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                out[i * n + j] = (0..d).map(|t| (x[i * d + t] as f64 - x[j * d + t] as f64).powi(2)).sum();
            }
        }
        out
    }

    fn random(n: usize, d: usize, seed: u64) -> Vec<f32> {
        let mut rng = crate::rng::SplitMix64::new(seed);
        (0..n * d).map(|_| rng.next_f64() as f32).collect()
    }

    #[test]
    fn pairwise_matches_brute_force() {
        for &(n, d) in &[(1, 1), (7, 3), (50, 129), (300, 40)] {
            let x = random(n, d, 3);
            let fast = pairwise_sq_distances(&x, n, d).unwrap();
            let slow = brute_force(&x, n, d);
            for (a, b) in fast.iter().zip(&slow) {
                assert!((*a as f64 - b).abs() <= 1e-4 * (1.0 + b), "{a} vs {b}");
            }
            for i in 0..n {
                assert_eq!(fast[i * n + i], 0.0);
                for j in 0..n {
                    assert_eq!(fast[i * n + j], fast[j * n + i]);
                }
            }
        }
    }

    #[test]
    fn exact_distance_is_exact_on_integers() {
        let a: Vec<f32> = (0..1000).map(|v| (v % 256) as f32).collect();
        let b: Vec<f32> = (0..1000).map(|v| ((v * 7) % 256) as f32).collect();
        let want: f64 = a.iter().zip(&b).map(|(x, y)| ((x - y) as f64).powi(2)).sum();
        assert_eq!(exact_sq_distance(&a, &b), want);
    }

    #[test]
    fn rejects_bad_input() {
        assert!(matches!(pairwise_sq_distances(&[1.0, 2.0, 3.0], 2, 2), Err(Error::Shape(_))));
        assert!(matches!(pairwise_sq_distances(&[], 0, 2), Err(Error::Shape(_))));
        assert!(matches!(pairwise_sq_distances(&[1.0, f32::NAN], 1, 2), Err(Error::NonFinite(_))));
        assert!(matches!(pairwise_sq_distances(&[1.0, f32::INFINITY], 1, 2), Err(Error::NonFinite(_))));
    }

    #[test]
    fn refuses_values_whose_squared_distances_overflow() {
        // 3e38 is finite, its square is not: every distance would be infinite.
        let x = [3e38f32, 0.0, 0.0, 1.0];
        assert!(
            matches!(pairwise_sq_distances(&x, 2, 2), Err(Error::InvalidArgument(m)) if m.contains("overflow"))
        );
        // Just inside the limit the distances are finite.
        let limit = (f32::MAX / 8.0).sqrt() * 0.99;
        let d = pairwise_sq_distances(&[limit, limit, -limit, -limit], 2, 2).unwrap();
        assert!(d.iter().all(|v| v.is_finite()) && d[1] > 0.0);
    }
}
