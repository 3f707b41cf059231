//! Classical multidimensional scaling of the geodesic distances: the Isomap embedding
//! (paper, algorithm 1, steps 2-3).
//!
//! `B = -1/2 J G∘G J` is double-centred and its top eigenpairs give the embedding
//! `U sqrt(lambda)`. Only a handful of eigenpairs are wanted from an `n x n` matrix, so a block
//! Krylov method with Rayleigh-Ritz extraction and explicit restarts is used: every step is a
//! matrix product (faer, all cores) that reads `B` once for a whole block of vectors. The dense
//! decomposition is kept for small matrices and as the fallback.

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par, Side};
use nalgebra::DMatrix;
use rayon::prelude::*;

use crate::alloc::{can_allocate, filled};
use crate::error::{check_len, Error, Result};
use crate::rng::SplitMix64;

/// Below this size the dense eigendecomposition is as fast and simpler.
const DENSE_LIMIT: usize = 400;
/// Relative residual `|B y - theta y| / |theta_1|` at which a Ritz pair counts as converged.
const TOLERANCE: f64 = 1e-10;
const MAX_RESTARTS: usize = 40;

/// The centring statistics of `K = -1/2 G∘G`, enough to apply or build `B = J K J`.
#[derive(Debug, Clone)]
pub struct Centring {
    /// Column means of `K` (scikit-learn's `KernelCenterer.K_fit_rows_`).
    pub col_means: Vec<f64>,
    /// Mean of all entries of `K` (`K_fit_all_`).
    pub grand_mean: f64,
}

/// `B = -1/2 J (G∘G) J`, materialised, with its centring statistics.
#[derive(Debug, Clone)]
pub struct Centred {
    /// Row-major (and symmetric) `n x n`.
    pub b: Vec<f64>,
    pub centring: Centring,
}

/// Centring statistics of the squared distance matrix `g` (`n x n`).
///
/// # Errors
/// [`Error::Shape`] unless `g` is `n x n`; [`Error::NonFinite`] for infinite distances (a
/// disconnected graph).
pub fn centring(g: &[f64], n: usize) -> Result<Centring> {
    check_len("geodesic distances", g.len(), n, n)?;
    if n == 0 {
        return Err(Error::Shape("geodesic distances are empty".into()));
    }
    if g.par_iter().any(|v| !v.is_finite()) {
        return Err(Error::NonFinite(
            "geodesic distances must be finite (is the graph disconnected?)".into(),
        ));
    }
    let col_means: Vec<f64> =
        g.par_chunks(n).map(|row| row.iter().map(|v| -0.5 * v * v).sum::<f64>() / n as f64).collect();
    let grand_mean = col_means.iter().sum::<f64>() / n as f64;
    Ok(Centring { col_means, grand_mean })
}

/// Double-centres the squared distance matrix into a new `n x n` buffer.
///
/// # Errors
/// As [`centring`].
pub fn double_centre(g: &[f64], n: usize) -> Result<Centred> {
    let c = centring(g, n)?;
    let mut b = filled(n, n, 0.0, "double-centred distances")?;
    b.par_chunks_mut(n).zip(g.par_chunks(n)).enumerate().for_each(|(i, (brow, grow))| {
        for j in 0..n {
            brow[j] = -0.5 * grow[j] * grow[j] - c.col_means[i] - c.col_means[j] + c.grand_mean;
        }
    });
    Ok(Centred { b, centring: c })
}

/// A symmetric `n x n` operator, applied to blocks of vectors.
trait SymmetricOperator: Sync {
    fn n(&self) -> usize;
    /// `y = A x` for column-major `x`, `y` of `n x p`.
    fn apply(&self, x: MatRef<'_, f64>, y: MatMut<'_, f64>);
}

/// An explicit symmetric matrix.
struct Dense<'a> {
    b: &'a [f64],
    n: usize,
}

impl SymmetricOperator for Dense<'_> {
    fn n(&self) -> usize {
        self.n
    }

    fn apply(&self, x: MatRef<'_, f64>, y: MatMut<'_, f64>) {
        // Row-major and symmetric: the buffer is its own column-major view.
        let b = MatRef::from_column_major_slice(self.b, self.n, self.n);
        matmul(y, Accum::Replace, b, x, 1.0, Par::rayon(0));
    }
}

/// `B = J K J` with `K = -1/2 G∘G`, applied without forming `B`: squaring a block of rows of
/// `G` on the fly costs the same memory traffic as reading `B`, and saves an `n x n` buffer
/// (2 GiB at n = 16000).
struct CentredSquared<'a> {
    g: &'a [f64],
    n: usize,
    centring: &'a Centring,
}

/// Rows of `G` squared at a time: a few MB of scratch per thread.
const SQUARE_ROWS: usize = 128;

impl SymmetricOperator for CentredSquared<'_> {
    fn n(&self) -> usize {
        self.n
    }

    fn apply(&self, x: MatRef<'_, f64>, mut y: MatMut<'_, f64>) {
        let (n, p) = (self.n, x.ncols());
        // K x, block of rows by block of rows, each on its own thread.
        let blocks: Vec<(usize, Vec<f64>)> = (0..n.div_ceil(SQUARE_ROWS))
            .into_par_iter()
            .map(|blk| {
                let (r0, r1) = (blk * SQUARE_ROWS, ((blk + 1) * SQUARE_ROWS).min(n));
                let rows = r1 - r0;
                let squared: Vec<f64> = self.g[r0 * n..r1 * n].iter().map(|v| -0.5 * v * v).collect();
                let k = MatRef::from_row_major_slice(&squared, rows, n);
                let mut out = vec![0.0; rows * p];
                matmul(
                    MatMut::from_column_major_slice_mut(&mut out, rows, p),
                    Accum::Replace,
                    k,
                    x,
                    1.0,
                    Par::Seq,
                );
                (r0, out)
            })
            .collect();
        for (r0, out) in blocks {
            let rows = out.len() / p.max(1);
            for j in 0..p {
                for r in 0..rows {
                    y[(r0 + r, j)] = out[j * rows + r];
                }
            }
        }
        // B x = K x - c (1^T x) - 1 (c^T x) + g 1 (1^T x).
        let c = &self.centring.col_means;
        for j in 0..p {
            let col = x.col(j);
            let (mut sum, mut cdot) = (0.0, 0.0);
            for i in 0..n {
                sum += col[i];
                cdot += c[i] * col[i];
            }
            for i in 0..n {
                y[(i, j)] += -c[i] * sum - cdot + self.centring.grand_mean * sum;
            }
        }
    }
}

/// The `m` algebraically largest eigenpairs of a symmetric matrix.
#[derive(Debug, Clone)]
pub struct Eigenpairs {
    /// Descending.
    pub values: Vec<f64>,
    /// Row-major `n x m`, orthonormal columns, each signed so that its largest-magnitude
    /// entry is positive (scikit-learn's `svd_flip` rule, for deterministic output).
    pub vectors: Vec<f64>,
    /// Matrix products spent (0 for the dense path); for benchmarks and tests.
    pub products: usize,
}

/// Top `m` eigenpairs of the symmetric `n x n` row-major matrix `b`.
///
/// # Errors
/// [`Error::InvalidArgument`] if `m == 0` or `m > n`; [`Error::Eigen`] if the solver fails.
pub fn top_eigenpairs(b: &[f64], n: usize, m: usize, seed: u64) -> Result<Eigenpairs> {
    check_len("matrix", b.len(), n, n)?;
    if m == 0 || m > n {
        return Err(Error::InvalidArgument(format!("asked for {m} eigenpairs of a {n} x {n} matrix")));
    }
    let mut pairs = if n <= DENSE_LIMIT {
        dense(b, n, m)?
    } else {
        match block_krylov(&Dense { b, n }, m, seed) {
            Some(pairs) => pairs,
            None => dense(b, n, m)?, // did not converge: the dense solver always does
        }
    };
    fix_signs(&mut pairs.vectors, n, m);
    Ok(pairs)
}

fn dense(b: &[f64], n: usize, m: usize) -> Result<Eigenpairs> {
    // faer allocates its workspace (the eigenvectors and a reduction of about n x n each)
    // with an abort on failure: ask for as much first, and refuse softly if it is not there.
    can_allocate::<f64>(3 * n, n, "the dense eigensolver's workspace")?;
    let mat = MatRef::from_column_major_slice(b, n, n);
    let evd = mat
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| Error::Eigen(format!("dense eigendecomposition: {e:?}")))?;
    let s = evd.S().column_vector();
    let u = evd.U();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &c| s[c].total_cmp(&s[a]));
    let values = order[..m].iter().map(|&i| s[i]).collect();
    let mut vectors = vec![0.0; n * m];
    for (t, &col) in order[..m].iter().enumerate() {
        for r in 0..n {
            vectors[r * m + t] = u[(r, col)];
        }
    }
    Ok(Eigenpairs { values, vectors, products: 0 })
}

fn fix_signs(v: &mut [f64], n: usize, m: usize) {
    for t in 0..m {
        let (mut best, mut sign) = (0.0f64, 1.0f64);
        for r in 0..n {
            let x = v[r * m + t];
            if x.abs() > best {
                best = x.abs();
                sign = x.signum();
            }
        }
        if sign < 0.0 {
            for r in 0..n {
                v[r * m + t] = -v[r * m + t];
            }
        }
    }
}

/// Column-major `n x cols` view of a slice of a basis buffer.
fn cols(buf: &[f64], n: usize, from: usize, to: usize) -> MatRef<'_, f64> {
    MatRef::from_column_major_slice(&buf[from * n..to * n], n, to - from)
}

fn cols_mut(buf: &mut [f64], n: usize, from: usize, to: usize) -> MatMut<'_, f64> {
    MatMut::from_column_major_slice_mut(&mut buf[from * n..to * n], n, to - from)
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Makes the `p` columns of `w` (column-major, `n x p`) orthonormal and orthogonal to the
/// first `c` columns of `basis`. Columns that vanish (the Krylov space became invariant, as it
/// does for a low-rank `B`) are replaced by random directions so that the block keeps its size.
fn orthonormalise(w: &mut [f64], n: usize, p: usize, basis: &[f64], c: usize, rng: &mut SplitMix64) {
    let norm = |v: &[f64]| dot(v, v).sqrt();
    let original: Vec<f64> = (0..p).map(|j| norm(&w[j * n..(j + 1) * n])).collect();
    // Two passes of block classical Gram-Schmidt as matrix products ("twice is enough",
    // Giraud et al. 2005).
    if c > 0 {
        let q = cols(basis, n, 0, c);
        let mut coeff = vec![0.0; c * p];
        for _ in 0..2 {
            let h = MatMut::from_column_major_slice_mut(&mut coeff, c, p);
            matmul(h, Accum::Replace, q.transpose(), cols(w, n, 0, p), 1.0, Par::rayon(0));
            let h = MatRef::from_column_major_slice(&coeff, c, p);
            matmul(cols_mut(w, n, 0, p), Accum::Add, q, h, -1.0, Par::rayon(0));
        }
    }
    for j in 0..p {
        let (done, rest) = w.split_at_mut(j * n);
        let col = &mut rest[..n];
        let project_out = |col: &mut [f64], from_basis: bool| {
            let others = done.chunks_exact(n).take(j);
            let olds = basis.chunks_exact(n).take(if from_basis { c } else { 0 });
            for q in olds.chain(others) {
                let h = dot(q, col);
                col.iter_mut().zip(q).for_each(|(x, y)| *x -= h * y);
            }
        };
        let mut reference = original[j];
        let mut from_basis = false;
        for _attempt in 0..8 {
            project_out(col, from_basis);
            project_out(col, from_basis);
            let mut after = norm(col);
            if after > 1e-6 * reference && after > 0.0 {
                if after < 0.5 * reference {
                    // Heavy cancellation: one more full pass keeps orthogonality to rounding.
                    project_out(col, true);
                    after = norm(col);
                }
                col.iter_mut().for_each(|x| *x /= after);
                break;
            }
            // Deflation: this direction is already in the space; take a random one instead.
            col.iter_mut().for_each(|x| *x = rng.next_normal());
            reference = norm(col);
            from_basis = true;
        }
    }
}

/// Block Krylov eigensolver with Rayleigh-Ritz extraction and restarts from the best Ritz
/// vectors.
/// `None` if it does not converge within its restarts.
fn block_krylov(op: &impl SymmetricOperator, m: usize, seed: u64) -> Option<Eigenpairs> {
    let n = op.n();
    let p = (m + 6).max(8).min(n / 4).max(m);
    let max_cols = (16 * p).min(n / 2).max(2 * p);
    let mut rng = SplitMix64::new(seed);
    let mut basis = vec![0.0; n * max_cols];
    let mut aq = vec![0.0; n * max_cols];
    let mut t = vec![0.0; max_cols * max_cols];
    let mut products = 0usize;

    let mut start: Vec<f64> = (0..n * p).map(|_| rng.next_normal()).collect();
    orthonormalise(&mut start, n, p, &basis, 0, &mut rng);

    for _restart in 0..MAX_RESTARTS {
        basis[..n * p].copy_from_slice(&start);
        let mut c = 0usize;
        loop {
            // Extend: AQ for the newest block, then the new columns of T = Q^T B Q.
            op.apply(cols(&basis, n, c, c + p), cols_mut(&mut aq, n, c, c + p));
            products += 1;
            let mut tcol = vec![0.0; (c + p) * p];
            matmul(
                MatMut::from_column_major_slice_mut(&mut tcol, c + p, p),
                Accum::Replace,
                cols(&basis, n, 0, c + p).transpose(),
                cols(&aq, n, c, c + p),
                1.0,
                Par::rayon(0),
            );
            for jj in 0..p {
                for i in 0..c + p {
                    let v = tcol[jj * (c + p) + i];
                    t[(c + jj) * max_cols + i] = v;
                    t[i * max_cols + c + jj] = v;
                }
            }
            for a in 0..p {
                for bb in 0..a {
                    let v = 0.5 * (tcol[a * (c + p) + c + bb] + tcol[bb * (c + p) + c + a]);
                    t[(c + a) * max_cols + c + bb] = v;
                    t[(c + bb) * max_cols + c + a] = v;
                }
            }
            c += p;

            // Rayleigh-Ritz on the current space.
            let tm = DMatrix::from_fn(c, c, |i, j| t[j * max_cols + i]);
            let eig = tm.symmetric_eigen();
            let mut order: Vec<usize> = (0..c).collect();
            order.sort_by(|&a, &bb| eig.eigenvalues[bb].total_cmp(&eig.eigenvalues[a]));
            let keep = p.min(c);
            let mut s = vec![0.0; c * keep];
            for (tt, &col) in order[..keep].iter().enumerate() {
                for i in 0..c {
                    s[tt * c + i] = eig.eigenvectors[(i, col)];
                }
            }
            let smat = MatRef::from_column_major_slice(&s, c, keep);
            let mut y = vec![0.0; n * keep];
            let mut ay = vec![0.0; n * keep];
            matmul(
                MatMut::from_column_major_slice_mut(&mut y, n, keep),
                Accum::Replace,
                cols(&basis, n, 0, c),
                smat,
                1.0,
                Par::rayon(0),
            );
            matmul(
                MatMut::from_column_major_slice_mut(&mut ay, n, keep),
                Accum::Replace,
                cols(&aq, n, 0, c),
                smat,
                1.0,
                Par::rayon(0),
            );
            let theta: Vec<f64> = order[..keep].iter().map(|&i| eig.eigenvalues[i]).collect();
            let scale = theta.iter().fold(0.0f64, |a, v| a.max(v.abs())).max(f64::MIN_POSITIVE);
            let converged = (0..m).all(|tt| {
                let r: f64 =
                    (0..n).map(|i| (ay[tt * n + i] - theta[tt] * y[tt * n + i]).powi(2)).sum::<f64>().sqrt();
                r <= TOLERANCE * scale
            });
            if converged {
                let mut vectors = vec![0.0; n * m];
                for tt in 0..m {
                    for i in 0..n {
                        vectors[i * m + tt] = y[tt * n + i];
                    }
                }
                return Some(Eigenpairs { values: theta[..m].to_vec(), vectors, products });
            }
            if c + p > max_cols {
                // Restart from the best `p` Ritz vectors: orthonormal already, up to rounding.
                start.copy_from_slice(&y[..n * p]);
                orthonormalise(&mut start, n, p, &basis, 0, &mut rng);
                break;
            }
            let mut w = aq[(c - p) * n..c * n].to_vec();
            orthonormalise(&mut w, n, p, &basis, c, &mut rng);
            basis[c * n..(c + p) * n].copy_from_slice(&w);
        }
    }
    None
}

/// The Isomap embedding of geodesic distances: `(n x m row-major embedding, pairs, centring)`.
///
/// `B` is never formed for large `n`: the eigensolver applies it from `G` directly. Eigenvalues
/// below zero (geodesics are not exactly euclidean) give zero columns, as in scikit-learn's
/// `KernelPCA`.
///
/// # Errors
/// As [`centring`] and [`top_eigenpairs`].
pub fn classical_mds(g: &[f64], n: usize, m: usize, seed: u64) -> Result<(Vec<f64>, Eigenpairs, Centring)> {
    let stats = centring(g, n)?;
    if m == 0 || m > n {
        return Err(Error::InvalidArgument(format!("asked for {m} eigenpairs of a {n} x {n} matrix")));
    }
    let implicit = if n <= DENSE_LIMIT {
        None
    } else {
        block_krylov(&CentredSquared { g, n, centring: &stats }, m, seed)
    };
    let mut pairs = match implicit {
        Some(pairs) => pairs,
        None => dense(&double_centre(g, n)?.b, n, m)?,
    };
    fix_signs(&mut pairs.vectors, n, m);
    let mut embedding = pairs.vectors.clone();
    for row in embedding.chunks_mut(m) {
        for (x, &l) in row.iter_mut().zip(&pairs.values) {
            *x *= l.max(0.0).sqrt();
        }
    }
    Ok((embedding, pairs, stats))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random_symmetric(n: usize, seed: u64) -> Vec<f64> {
        let mut rng = SplitMix64::new(seed);
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..=i {
                let v = rng.next_normal();
                a[i * n + j] = v;
                a[j * n + i] = v;
            }
        }
        a
    }

    fn check_against_dense(a: &[f64], n: usize, m: usize) {
        let want = dense(a, n, m).unwrap();
        let got = block_krylov(&Dense { b: a, n }, m, 7).unwrap();
        for t in 0..m {
            assert!((got.values[t] - want.values[t]).abs() < 1e-8 * want.values[0].abs(), "{t}");
            let d: f64 = (0..n).map(|i| got.vectors[i * m + t] * want.vectors[i * m + t]).sum();
            assert!((d.abs() - 1.0).abs() < 1e-6, "eigenvector {t}: |cos| = {}", d.abs());
        }
    }

    #[test]
    fn krylov_matches_dense_on_separated_spectrum() {
        // Eight dominant directions over a random bulk, like an MDS kernel: distinct top
        // eigenvalues, a gap, then noise.
        let n = 500;
        let mut a = random_symmetric(n, 1);
        a.iter_mut().for_each(|v| *v *= 0.05);
        let mut rng = SplitMix64::new(8);
        for t in 0..8 {
            let u: Vec<f64> = (0..n).map(|_| rng.next_normal()).collect();
            let scale = (80.0 - 8.0 * t as f64) / n as f64;
            for i in 0..n {
                for j in 0..n {
                    a[i * n + j] += scale * u[i] * u[j];
                }
            }
        }
        check_against_dense(&a, n, 6);
    }

    #[test]
    fn clustered_spectrum_falls_back_to_dense() {
        // A random symmetric matrix has no gap at the top: whatever the Krylov solver does,
        // top_eigenpairs must return the dense answer.
        let n = 450;
        let a = random_symmetric(n, 1);
        let got = top_eigenpairs(&a, n, 4, 0).unwrap();
        let want = dense(&a, n, 4).unwrap();
        for t in 0..4 {
            assert!((got.values[t] - want.values[t]).abs() < 1e-8 * want.values[0].abs());
        }
    }

    #[test]
    fn implicit_kernel_equals_explicit_double_centring() {
        let n = 300;
        let mut rng = SplitMix64::new(3);
        let pts: Vec<f64> = (0..n * 3).map(|_| rng.next_normal()).collect();
        let mut g = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                g[i * n + j] = (0..3).map(|t| (pts[i * 3 + t] - pts[j * 3 + t]).powi(2)).sum::<f64>().sqrt();
            }
        }
        let explicit = double_centre(&g, n).unwrap();
        let x: Vec<f64> = (0..n * 5).map(|_| rng.next_normal()).collect();
        let xm = MatRef::from_column_major_slice(&x, n, 5);
        let (mut y1, mut y2) = (vec![0.0; n * 5], vec![0.0; n * 5]);
        Dense { b: &explicit.b, n }.apply(xm, MatMut::from_column_major_slice_mut(&mut y1, n, 5));
        CentredSquared { g: &g, n, centring: &explicit.centring }
            .apply(xm, MatMut::from_column_major_slice_mut(&mut y2, n, 5));
        let scale = y1.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for (a, b) in y1.iter().zip(&y2) {
            assert!((a - b).abs() < 1e-10 * scale);
        }
    }

    #[test]
    fn krylov_matches_dense_on_low_rank_matrix() {
        // A rank-3 matrix plus tiny noise: the Krylov space becomes invariant early.
        let n = 450;
        let mut rng = SplitMix64::new(5);
        let u: Vec<f64> = (0..n * 3).map(|_| rng.next_normal()).collect();
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                a[i * n + j] = (0..3).map(|t| (3 - t) as f64 * 10.0 * u[i * 3 + t] * u[j * 3 + t]).sum();
            }
        }
        let got = top_eigenpairs(&a, n, 5, 3).unwrap();
        let want = dense(&a, n, 5).unwrap();
        for t in 0..3 {
            assert!((got.values[t] - want.values[t]).abs() < 1e-8 * want.values[0]);
        }
    }

    #[test]
    fn mds_recovers_planar_points() {
        // Euclidean distances of points in the plane: classical MDS returns them up to a rigid
        // motion, with two positive eigenvalues and the rest zero.
        let n = 450;
        let mut rng = SplitMix64::new(9);
        let pts: Vec<(f64, f64)> = (0..n).map(|_| (rng.next_f64() * 4.0, rng.next_f64())).collect();
        let mut g = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                g[i * n + j] = ((pts[i].0 - pts[j].0).powi(2) + (pts[i].1 - pts[j].1).powi(2)).sqrt();
            }
        }
        let (emb, pairs, _) = classical_mds(&g, n, 3, 0).unwrap();
        assert!(pairs.values[2].abs() < 1e-8 * pairs.values[0]);
        for i in 0..n {
            for j in 0..n {
                let d =
                    ((emb[i * 3] - emb[j * 3]).powi(2) + (emb[i * 3 + 1] - emb[j * 3 + 1]).powi(2)).sqrt();
                assert!((d - g[i * n + j]).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn rejects_bad_input() {
        assert!(matches!(top_eigenpairs(&[1.0; 4], 2, 3, 0), Err(Error::InvalidArgument(_))));
        assert!(matches!(
            double_centre(&[0.0, f64::INFINITY, f64::INFINITY, 0.0], 2),
            Err(Error::NonFinite(_))
        ));
        assert!(matches!(double_centre(&[0.0; 3], 2), Err(Error::Shape(_))));
    }
}
