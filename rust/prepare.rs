//! Samples in the frame the k-NN search works in: centred, float32, and without the columns
//! that never vary.
//!
//! Subtracting the mean sighting removes the shared background, most of each image's norm,
//! which keeps the Gram identity accurate in float32. A pixel that no pose ever changes (a
//! fixed camera sees the same floor there in every sighting) adds nothing to any distance, so
//! dropping it is exact and saves its share of the Gram flops. One parallel pass gathers the
//! column statistics, a second writes the result: no intermediate float copy of the input.

use rayon::prelude::*;

use crate::error::{check_len, Error, Result};

/// Rows per rayon task in the statistics pass.
const ROWS_PER_TASK: usize = 64;

/// The centred varying columns of a sample matrix.
#[derive(Debug, Clone, PartialEq)]
pub struct Prepared {
    /// Row-major `n x columns.len()`.
    pub data: Vec<f32>,
    /// Mean of every input column (length `d`), in f64 so that new samples can be centred
    /// with exactly the arithmetic used here.
    pub mean: Vec<f64>,
    /// Indices of the columns kept, increasing.
    pub columns: Vec<u32>,
}

#[derive(Clone)]
struct ColumnStats {
    sum: Vec<f64>,
    min: Vec<f64>,
    max: Vec<f64>,
}

impl ColumnStats {
    fn new(d: usize) -> Self {
        Self { sum: vec![0.0; d], min: vec![f64::INFINITY; d], max: vec![f64::NEG_INFINITY; d] }
    }

    fn merge(mut self, o: ColumnStats) -> Self {
        for c in 0..self.sum.len() {
            self.sum[c] += o.sum[c];
            self.min[c] = self.min[c].min(o.min[c]);
            self.max[c] = self.max[c].max(o.max[c]);
        }
        self
    }
}

/// Centres `x` (`n x d`, row-major, any of u8/f32/f64) and keeps its varying columns.
///
/// # Errors
/// [`Error::Shape`] for a buffer of the wrong size or an empty matrix; [`Error::NonFinite`]
/// for NaN or infinity; [`Error::InvalidArgument`] if no column varies (all samples equal).
pub fn centre_varying<T>(x: &[T], n: usize, d: usize) -> Result<Prepared>
where
    T: Copy + Into<f64> + Sync,
{
    check_len("x", x.len(), n, d)?;
    if n == 0 || d == 0 {
        return Err(Error::Shape(format!("x is empty ({n} x {d})")));
    }
    let stats = x
        .par_chunks(ROWS_PER_TASK * d)
        .fold(
            || ColumnStats::new(d),
            |mut acc, rows| {
                for row in rows.chunks_exact(d) {
                    for (c, &v) in row.iter().enumerate() {
                        let v: f64 = v.into();
                        acc.sum[c] += v;
                        acc.min[c] = acc.min[c].min(v);
                        acc.max[c] = acc.max[c].max(v);
                    }
                }
                acc
            },
        )
        .reduce(|| ColumnStats::new(d), ColumnStats::merge);
    if stats.sum.iter().any(|s| !s.is_finite()) {
        return Err(Error::NonFinite("x holds NaN or infinite values".into()));
    }
    let mean64: Vec<f64> = stats.sum.iter().map(|s| s / n as f64).collect();
    let columns: Vec<u32> = (0..d).filter(|&c| stats.max[c] > stats.min[c]).map(|c| c as u32).collect();
    if columns.is_empty() {
        return Err(Error::InvalidArgument(
            "all samples are identical: there is no variation to embed".into(),
        ));
    }
    let kept = columns.len();
    let mut data = vec![0.0f32; n * kept];
    data.par_chunks_mut(kept).zip(x.par_chunks(d)).for_each(|(out, row)| {
        for (o, &c) in out.iter_mut().zip(&columns) {
            let v: f64 = row[c as usize].into();
            *o = (v - mean64[c as usize]) as f32;
        }
    });
    Ok(Prepared { data, mean: mean64, columns })
}

/// The columns `columns` of the byte matrix `x` (`n x d`), each less its mean rounded to an
/// integer, as f32 (row-major `n x columns.len()`).
///
/// Centring removes most of each row's norm, as [`centre_varying`] does, but by a whole
/// number: every value stays an integer in `[-255, 255]`, exact in f32, so distances
/// recomputed from these rows are the exact integer distances of the bytes (the fallback of
/// [`crate::knn::knn_u8`] on CPUs without AVX-512 VNNI). The mean is off by at most 0.5 grey
/// levels, which costs the Gram identity nothing measurable.
pub fn shift_byte_columns(x: &[u8], n: usize, d: usize, columns: &[u32]) -> Vec<f32> {
    let sums = x
        .par_chunks(ROWS_PER_TASK * d.max(1))
        .fold(
            || vec![0u64; columns.len()],
            |mut acc, rows| {
                for row in rows.chunks_exact(d) {
                    for (a, &c) in acc.iter_mut().zip(columns) {
                        *a += u64::from(row[c as usize]);
                    }
                }
                acc
            },
        )
        .reduce(
            || vec![0u64; columns.len()],
            |mut a, b| {
                a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
                a
            },
        );
    let shift: Vec<f32> = sums.iter().map(|&s| (s as f64 / n.max(1) as f64).round() as f32).collect();
    let kept = columns.len();
    let mut data = vec![0.0f32; n * kept];
    data.par_chunks_mut(kept.max(1)).zip(x.par_chunks(d.max(1))).for_each(|(out, row)| {
        for ((o, &c), &m) in out.iter_mut().zip(columns).zip(&shift) {
            *o = f32::from(row[c as usize]) - m;
        }
    });
    data
}

/// Indices of the columns of the byte matrix `x` (`n x d`) that take more than one value.
///
/// # Errors
/// [`Error::InvalidArgument`] if no column varies (all samples equal).
pub fn varying_byte_columns(x: &[u8], n: usize, d: usize) -> Result<Vec<u32>> {
    check_len("x", x.len(), n, d)?;
    let (lo, hi) = x
        .par_chunks(ROWS_PER_TASK * d.max(1))
        .fold(
            || (vec![u8::MAX; d], vec![0u8; d]),
            |(mut lo, mut hi), rows| {
                for row in rows.chunks_exact(d) {
                    // Byte-wide min/max over whole rows: the compiler vectorises this pass.
                    for ((l, h), &v) in lo.iter_mut().zip(hi.iter_mut()).zip(row) {
                        *l = (*l).min(v);
                        *h = (*h).max(v);
                    }
                }
                (lo, hi)
            },
        )
        .reduce(
            || (vec![u8::MAX; d], vec![0u8; d]),
            |(mut lo, mut hi), (lo2, hi2)| {
                lo.iter_mut().zip(lo2).for_each(|(a, b)| *a = (*a).min(b));
                hi.iter_mut().zip(hi2).for_each(|(a, b)| *a = (*a).max(b));
                (lo, hi)
            },
        );
    let columns: Vec<u32> = (0..d).filter(|&c| hi[c] > lo[c]).map(|c| c as u32).collect();
    if columns.is_empty() {
        return Err(Error::InvalidArgument(
            "all samples are identical: there is no variation to embed".into(),
        ));
    }
    Ok(columns)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centres_and_drops_constant_columns() {
        // Column 1 never varies.
        let x: Vec<u8> = vec![1, 7, 3, 5, 7, 9, 9, 7, 0];
        let p = centre_varying(&x, 3, 3).unwrap();
        assert_eq!(p.columns, vec![0, 2]);
        assert_eq!(varying_byte_columns(&x, 3, 3).unwrap(), p.columns);
        assert_eq!(p.mean, vec![5.0, 7.0, 4.0]);
        assert_eq!(p.data, vec![-4.0, -1.0, 0.0, 5.0, 4.0, -4.0]);
        // Distances are those of the full rows.
        let full = |i: usize, j: usize| -> f64 {
            (0..3).map(|c| (x[i * 3 + c] as f64 - x[j * 3 + c] as f64).powi(2)).sum()
        };
        let kept = |i: usize, j: usize| -> f64 {
            (0..2).map(|c| (p.data[i * 2 + c] as f64 - p.data[j * 2 + c] as f64).powi(2)).sum()
        };
        for (i, j) in [(0, 1), (0, 2), (1, 2)] {
            assert_eq!(full(i, j), kept(i, j));
        }
    }

    #[test]
    fn rejects_bad_input() {
        assert!(matches!(centre_varying(&[1.0f64, f64::NAN], 1, 2), Err(Error::NonFinite(_))));
        assert!(matches!(centre_varying(&[2u8, 2, 2, 2], 2, 2), Err(Error::InvalidArgument(_))));
        assert!(matches!(centre_varying::<f32>(&[], 0, 3), Err(Error::Shape(_))));
        assert!(matches!(varying_byte_columns(&[2u8, 2, 2, 2], 2, 2), Err(Error::InvalidArgument(_))));
        assert!(matches!(varying_byte_columns(&[2u8, 2, 2], 2, 2), Err(Error::Shape(_))));
    }
}
