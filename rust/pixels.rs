//! Per-pixel kernels over stacks of 8-bit images: the median background and the foreground
//! test of background subtraction (paper, algorithm 2, step 1).
//!
//! Both read a stack `n x pixels` (each image flattened, channels innermost) once. numpy's
//! median sorts along the stack's strided first axis and took 1.4 s on 4000 64 x 64 colour
//! sightings; counting the 256 possible values of a block of pixels at a time reads each
//! image's block as one contiguous run and is a pass over the bytes.

use rayon::prelude::*;

use crate::error::{Error, Result};

/// Pixels counted together: their histograms (64 x 256 counters) stay in the L1/L2 cache.
const BLOCK: usize = 64;

fn check_stack(name: &str, len: usize, n: usize, pixels: usize) -> Result<()> {
    if n.checked_mul(pixels) != Some(len) {
        return Err(Error::Shape(format!("{name} has {len} bytes, expected {n} x {pixels}")));
    }
    Ok(())
}

/// The median of each pixel over a stack of `n` images of `pixels` bytes, rounded to the
/// nearest integer with ties to even (numpy's `rint(median(...))`): for an even `n` the mean
/// of the two middle values.
///
/// # Errors
/// [`Error::Shape`] if `stack` is not `n x pixels` bytes, [`Error::InvalidArgument`] if
/// `n` is 0.
pub fn median_u8(stack: &[u8], n: usize, pixels: usize) -> Result<Vec<u8>> {
    check_stack("stack", stack.len(), n, pixels)?;
    if n == 0 {
        return Err(Error::InvalidArgument("the median of no images".into()));
    }
    let mut out = vec![0u8; pixels];
    out.par_chunks_mut(BLOCK).enumerate().for_each(|(b, block_out)| {
        let first = b * BLOCK;
        let width = block_out.len();
        let mut counts = vec![0u32; width * 256];
        for image in stack.chunks_exact(pixels) {
            for (p, &value) in image[first..first + width].iter().enumerate() {
                counts[p * 256 + value as usize] += 1;
            }
        }
        for (p, o) in block_out.iter_mut().enumerate() {
            let hist = &counts[p * 256..(p + 1) * 256];
            let low = kth(hist, (n - 1) / 2);
            let high = if n % 2 == 1 { low } else { kth(hist, n / 2) };
            *o = mean_to_even(low, high);
        }
    });
    Ok(out)
}

/// The `k`-th smallest value (0-based) of the values counted in `hist`.
fn kth(hist: &[u32], k: usize) -> u8 {
    let mut seen = 0usize;
    for (value, &c) in hist.iter().enumerate() {
        seen += c as usize;
        if seen > k {
            return value as u8;
        }
    }
    255
}

/// `(low + high) / 2` rounded half to even.
fn mean_to_even(low: u8, high: u8) -> u8 {
    let sum = low as u16 + high as u16;
    let half = sum / 2;
    if sum % 2 == 1 && half % 2 == 1 {
        (half + 1) as u8
    } else {
        half as u8
    }
}

/// Foreground of each pixel of `n` images against one background: 1 where some channel
/// differs from the background's by more than `threshold` grey levels, else 0; `n x
/// (pixels / channels)` bytes.
///
/// # Errors
/// [`Error::Shape`] if the sizes disagree or `channels` is 0, [`Error::InvalidArgument`] if
/// `threshold` is NaN.
pub fn foreground_u8(
    images: &[u8],
    n: usize,
    background: &[u8],
    channels: usize,
    threshold: f64,
) -> Result<Vec<u8>> {
    let pixels = background.len();
    if channels == 0 || !pixels.is_multiple_of(channels) {
        return Err(Error::Shape(format!(
            "{pixels} background bytes are not whole {channels}-channel pixels"
        )));
    }
    check_stack("images", images.len(), n, pixels)?;
    if threshold.is_nan() {
        return Err(Error::InvalidArgument("threshold is NaN".into()));
    }
    let per_image = pixels / channels;
    let mut out = vec![0u8; n * per_image];
    if per_image == 0 {
        return Ok(out);
    }
    out.par_chunks_mut(per_image).zip(images.par_chunks_exact(pixels)).for_each(|(mask, image)| {
        for ((m, pixel), bg) in
            mask.iter_mut().zip(image.chunks_exact(channels)).zip(background.chunks_exact(channels))
        {
            let diff = pixel.iter().zip(bg).map(|(&a, &b)| a.abs_diff(b)).max().unwrap_or(0);
            *m = (diff as f64 > threshold) as u8;
        }
    });
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    fn random_stack(n: usize, pixels: usize, levels: u64, seed: u64) -> Vec<u8> {
        let mut rng = SplitMix64::new(seed);
        (0..n * pixels).map(|_| (rng.next_u64() % levels) as u8).collect()
    }

    /// The median by sorting each pixel's values, rounded half to even.
    fn sorted_median(stack: &[u8], n: usize, pixels: usize) -> Vec<u8> {
        (0..pixels)
            .map(|p| {
                let mut v: Vec<u8> = (0..n).map(|i| stack[i * pixels + p]).collect();
                v.sort_unstable();
                let m = (v[(n - 1) / 2] as f64 + v[n / 2] as f64) / 2.0;
                let r = m.round();
                // f64::round rounds half away from zero; numpy's rint to even.
                (if (m - m.floor() - 0.5).abs() < 1e-12 && r % 2.0 == 1.0 { r - 1.0 } else { r }) as u8
            })
            .collect()
    }

    #[test]
    fn median_equals_sorting_for_odd_and_even_stacks() {
        // Few levels make ties and even-stack halves common; 130 pixels leave a short block.
        for (n, levels) in [(1, 256), (2, 256), (7, 5), (10, 4), (301, 256), (64, 3)] {
            let stack = random_stack(n, 130, levels, n as u64);
            assert_eq!(median_u8(&stack, n, 130).unwrap(), sorted_median(&stack, n, 130), "n = {n}");
        }
        // Halves round to even, as numpy's rint: (1 + 2) / 2 -> 2, (2 + 3) / 2 -> 2.
        assert_eq!(median_u8(&[1, 2, 2, 3], 2, 2).unwrap(), vec![2, 2]);
        assert_eq!(median_u8(&[0, 254, 255, 255], 2, 2).unwrap(), vec![128, 254]);
    }

    #[test]
    fn foreground_takes_the_largest_channel_difference() {
        let background = [10u8, 10, 10, 200, 200, 200];
        let images = [10u8, 10, 51, 200, 200, 200, 10, 50, 10, 0, 200, 200];
        assert_eq!(foreground_u8(&images, 2, &background, 3, 40.0).unwrap(), vec![1, 0, 0, 1]);
        assert_eq!(foreground_u8(&images, 2, &background, 3, 40.5).unwrap(), vec![1, 0, 0, 1]);
        assert_eq!(foreground_u8(&images, 2, &background, 3, 41.0).unwrap(), vec![0, 0, 0, 1]);
    }

    #[test]
    fn bad_sizes_are_errors() {
        assert!(matches!(median_u8(&[1, 2, 3], 2, 2), Err(Error::Shape(_))));
        assert!(matches!(median_u8(&[], 0, 4), Err(Error::InvalidArgument(_))));
        assert!(matches!(foreground_u8(&[1, 2], 1, &[1, 2, 3], 3, 1.0), Err(Error::Shape(_))));
        assert!(matches!(foreground_u8(&[1, 2], 1, &[1, 2], 3, 1.0), Err(Error::Shape(_))));
        assert!(matches!(
            foreground_u8(&[1, 2, 3], 1, &[1, 2, 3], 3, f64::NAN),
            Err(Error::InvalidArgument(_))
        ));
    }
}
