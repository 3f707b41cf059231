//! Residual variance of an embedding, `1 - R^2(geodesic distances, embedding distances)`
//! (Tenenbaum, de Silva and Langford 2000), for every target dimension `d = 1..m` from one
//! embedding (paper, algorithm 1, step 2).
//!
//! The classical MDS coordinates are nested: the `d`-dimensional embedding is the first `d`
//! columns of the `m`-dimensional one. So one pass over the pairs accumulates the correlation
//! sums of all `m` dimensions at once, with no refit per dimension.

use rayon::prelude::*;

use crate::error::{check_len, Error, Result};

/// Sums over pairs that give a correlation coefficient.
#[derive(Clone)]
struct Moments {
    count: f64,
    x: f64,
    xx: f64,
    y: Vec<f64>,
    yy: Vec<f64>,
    xy: Vec<f64>,
}

impl Moments {
    fn new(m: usize) -> Self {
        Self { count: 0.0, x: 0.0, xx: 0.0, y: vec![0.0; m], yy: vec![0.0; m], xy: vec![0.0; m] }
    }

    fn add(mut self, o: Moments) -> Self {
        self.count += o.count;
        self.x += o.x;
        self.xx += o.xx;
        for t in 0..self.y.len() {
            self.y[t] += o.y[t];
            self.yy[t] += o.yy[t];
            self.xy[t] += o.xy[t];
        }
        self
    }
}

/// Walks the pairs `i < j` of row `i`, handing each pair's geodesic and its embedding
/// distances for `d = 1..m` to `visit`.
fn for_pairs_of_row(
    g: &[f64],
    emb: &[f64],
    n: usize,
    m: usize,
    i: usize,
    mut visit: impl FnMut(f64, &[f64]),
) {
    let mut dist = vec![0.0; m];
    let yi = &emb[i * m..(i + 1) * m];
    for j in i + 1..n {
        let yj = &emb[j * m..(j + 1) * m];
        let mut acc = 0.0;
        for t in 0..m {
            acc += (yi[t] - yj[t]).powi(2);
            dist[t] = acc.sqrt();
        }
        visit(g[i * n + j], &dist);
    }
}

/// Residual variance for `d = 1..m`, `1 - r^2` with `r` Pearson's correlation over the pairs
/// `i < j` between the geodesic distances `g` (`n x n`) and the euclidean distances of the
/// first `d` columns of `embedding` (`n x m`, row-major).
///
/// Two passes (means first, then centred sums) keep the sums accurate over millions of pairs.
///
/// # Errors
/// [`Error::Shape`] for mismatched sizes, [`Error::TooFewSamples`] below 3 points,
/// [`Error::NonFinite`] for infinite geodesics.
pub fn residual_variance(g: &[f64], n: usize, embedding: &[f64], m: usize) -> Result<Vec<f64>> {
    check_len("geodesic distances", g.len(), n, n)?;
    check_len("embedding", embedding.len(), n, m)?;
    if n < 3 {
        return Err(Error::TooFewSamples { n_samples: n, needed: 3, what: "a residual variance" });
    }
    if g.iter().any(|v| !v.is_finite()) || embedding.iter().any(|v| !v.is_finite()) {
        return Err(Error::NonFinite("geodesic distances and embedding must be finite".into()));
    }
    let means = (0..n)
        .into_par_iter()
        .fold(
            || Moments::new(m),
            |mut acc, i| {
                for_pairs_of_row(g, embedding, n, m, i, |x, ys| {
                    acc.count += 1.0;
                    acc.x += x;
                    for t in 0..m {
                        acc.y[t] += ys[t];
                    }
                });
                acc
            },
        )
        .reduce(|| Moments::new(m), Moments::add);
    let mx = means.x / means.count;
    let my: Vec<f64> = means.y.iter().map(|v| v / means.count).collect();
    let sums = (0..n)
        .into_par_iter()
        .fold(
            || Moments::new(m),
            |mut acc, i| {
                for_pairs_of_row(g, embedding, n, m, i, |x, ys| {
                    let dx = x - mx;
                    acc.xx += dx * dx;
                    for t in 0..m {
                        let dy = ys[t] - my[t];
                        acc.yy[t] += dy * dy;
                        acc.xy[t] += dx * dy;
                    }
                });
                acc
            },
        )
        .reduce(|| Moments::new(m), Moments::add);
    Ok((0..m)
        .map(|t| {
            let denom = sums.xx * sums.yy[t];
            if denom <= 0.0 {
                1.0 // a constant embedding explains nothing
            } else {
                (1.0 - sums.xy[t] * sums.xy[t] / denom).max(0.0)
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    fn pearson_brute(a: &[f64], b: &[f64]) -> f64 {
        let n = a.len() as f64;
        let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
        let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
        let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
        let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
        cov / (va * vb).sqrt()
    }

    #[test]
    fn matches_brute_force_pearson() {
        let (n, m) = (40, 4);
        let mut rng = SplitMix64::new(4);
        let emb: Vec<f64> = (0..n * m).map(|_| rng.next_normal()).collect();
        let mut g = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                g[i * n + j] =
                    ((emb[i * m] - emb[j * m]).powi(2) + (emb[i * m + 1] - emb[j * m + 1]).powi(2)).sqrt()
                        * (1.0 + 0.1 * ((i + j) % 3) as f64);
            }
        }
        let got = residual_variance(&g, n, &emb, m).unwrap();
        for d in 1..=m {
            let mut xs = Vec::new();
            let mut ys = Vec::new();
            for i in 0..n {
                for j in i + 1..n {
                    xs.push(g[i * n + j]);
                    ys.push((0..d).map(|t| (emb[i * m + t] - emb[j * m + t]).powi(2)).sum::<f64>().sqrt());
                }
            }
            let r = pearson_brute(&xs, &ys);
            assert!((got[d - 1] - (1.0 - r * r)).abs() < 1e-12);
        }
    }

    #[test]
    fn perfect_embedding_has_zero_residual() {
        let n = 30;
        let emb: Vec<f64> = (0..n).map(|i| i as f64).collect();
        let g: Vec<f64> = (0..n * n).map(|p| ((p / n) as f64 - (p % n) as f64).abs()).collect();
        let rv = residual_variance(&g, n, &emb, 1).unwrap();
        assert!(rv[0] < 1e-12);
    }
}
