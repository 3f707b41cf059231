//! Silhouette masks packed into bits, and their overlaps: the node test of the Visual Collision
//! Theorem (paper, algorithm 2, step 2: remove node i if `g_i ∩ g_o ≠ ∅`).
//!
//! A 64x64 mask is 64 words; testing it against an obstacle is 64 ANDs and popcounts, so an
//! `N x K` test over thousands of sightings takes well under a millisecond.

use rayon::prelude::*;

use crate::error::{check_len, Error, Result};

/// Words needed for `pixels` bits.
pub fn words_for(pixels: usize) -> usize {
    pixels.div_ceil(64)
}

/// Packs `n` masks of `pixels` bytes each (non-zero = set) into `n x words_for(pixels)` words:
/// pixel `p` is bit `p % 64` of word `p / 64`, least significant bit first, padding bits zero.
///
/// # Errors
/// [`Error::Shape`] if `masks.len() != n * pixels`.
///
/// # Example
/// ```
/// let bits = _core::overlap::pack_masks(&[1, 0, 1, 1], 1, 4).unwrap();
/// assert_eq!(bits, vec![0b1101]);
/// ```
pub fn pack_masks(masks: &[u8], n: usize, pixels: usize) -> Result<Vec<u64>> {
    check_len("masks", masks.len(), n, pixels)?;
    let w = words_for(pixels);
    let mut out = vec![0u64; n * w];
    if pixels == 0 {
        return Ok(out);
    }
    let pack_one = |(row, mask): (&mut [u64], &[u8])| {
        for (word, chunk) in row.iter_mut().zip(mask.chunks(64)) {
            *word = chunk.iter().enumerate().fold(0u64, |acc, (b, &v)| acc | (((v != 0) as u64) << b));
        }
    };
    if n * pixels < crate::distance::PARALLEL_THRESHOLD {
        out.chunks_mut(w).zip(masks.chunks(pixels)).for_each(pack_one);
    } else {
        out.par_chunks_mut(w).zip(masks.par_chunks(pixels)).for_each(pack_one);
    }
    Ok(out)
}

fn check_words(a: &[u64], n: usize, b: &[u64], k: usize, w: usize) -> Result<()> {
    check_len("node masks", a.len(), n, w)?;
    check_len("obstacle masks", b.len(), k, w)?;
    if w == 0 {
        return Err(Error::Shape("masks have no pixels".into()));
    }
    Ok(())
}

/// Number of shared pixels between every node mask (`n x w` words) and every obstacle mask
/// (`k x w`): row-major `n x k`.
///
/// # Errors
/// [`Error::Shape`] if the word counts differ.
pub fn overlap_counts(a: &[u64], n: usize, b: &[u64], k: usize, w: usize) -> Result<Vec<u32>> {
    check_words(a, n, b, k, w)?;
    let mut out = vec![0u32; n * k];
    let count_row = |(row, na): (&mut [u32], &[u64])| {
        for (o, nb) in row.iter_mut().zip(b.chunks_exact(w)) {
            *o = na.iter().zip(nb).map(|(x, y)| (x & y).count_ones()).sum();
        }
    };
    if k == 0 {
        return Ok(out);
    }
    if n * k * w < crate::distance::PARALLEL_THRESHOLD * 4 {
        out.chunks_mut(k).zip(a.chunks_exact(w)).for_each(count_row);
    } else {
        out.par_chunks_mut(k).zip(a.par_chunks_exact(w)).for_each(count_row);
    }
    Ok(out)
}

/// Whether every node mask shares at least one pixel with every obstacle mask: row-major
/// `n x k`. Stops at the first shared word, so free-space nodes cost the most.
///
/// # Errors
/// [`Error::Shape`] if the word counts differ.
pub fn overlap_any(a: &[u64], n: usize, b: &[u64], k: usize, w: usize) -> Result<Vec<bool>> {
    check_words(a, n, b, k, w)?;
    let mut out = vec![false; n * k];
    if k == 0 {
        return Ok(out);
    }
    let test_row = |(row, na): (&mut [bool], &[u64])| {
        for (o, nb) in row.iter_mut().zip(b.chunks_exact(w)) {
            *o = na.iter().zip(nb).any(|(x, y)| x & y != 0);
        }
    };
    if n * k * w < crate::distance::PARALLEL_THRESHOLD * 4 {
        out.chunks_mut(k).zip(a.chunks_exact(w)).for_each(test_row);
    } else {
        out.par_chunks_mut(k).zip(a.par_chunks_exact(w)).for_each(test_row);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    #[test]
    fn overlaps_match_brute_force() {
        let (n, k, pixels) = (37, 5, 64 * 3 + 17);
        let mut rng = SplitMix64::new(2);
        let a: Vec<u8> = (0..n * pixels).map(|_| (rng.next_f64() < 0.05) as u8).collect();
        let b: Vec<u8> = (0..k * pixels).map(|_| (rng.next_f64() < 0.05) as u8).collect();
        let (pa, pb) = (pack_masks(&a, n, pixels).unwrap(), pack_masks(&b, k, pixels).unwrap());
        let w = words_for(pixels);
        let counts = overlap_counts(&pa, n, &pb, k, w).unwrap();
        let any = overlap_any(&pa, n, &pb, k, w).unwrap();
        for i in 0..n {
            for o in 0..k {
                let want = (0..pixels).filter(|&p| a[i * pixels + p] != 0 && b[o * pixels + p] != 0).count();
                assert_eq!(counts[i * k + o] as usize, want);
                assert_eq!(any[i * k + o], want > 0);
            }
        }
    }

    #[test]
    fn padding_bits_stay_clear() {
        let bits = pack_masks(&[1u8; 70], 1, 70).unwrap();
        assert_eq!(bits, vec![u64::MAX, 0b11_1111]);
        assert!(matches!(overlap_counts(&bits, 1, &bits, 1, 3), Err(Error::Shape(_))));
    }
}
