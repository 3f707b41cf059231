//! Buffers whose size the input decides, allocated so that one too large for the machine is
//! an error and not an abort: `vec![x; n]` aborts the whole process (and Python with it)
//! when the allocator refuses, as 100000 sightings' 80 GB distance matrix did.

use crate::error::{Error, Result};

/// A `rows x cols` buffer of `value`, or [`Error::TooLarge`] naming `what` when its size
/// overflows or the allocator refuses it.
pub(crate) fn filled<T: Clone>(rows: usize, cols: usize, value: T, what: &str) -> Result<Vec<T>> {
    let too_large = || Error::TooLarge {
        what: format!("{what} ({rows} x {cols})"),
        bytes: rows as u128 * cols as u128 * std::mem::size_of::<T>() as u128,
    };
    let len = rows.checked_mul(cols).ok_or_else(too_large)?;
    let mut out = Vec::new();
    out.try_reserve_exact(len).map_err(|_| too_large())?;
    out.resize(len, value);
    Ok(out)
}

/// Whether a `rows x cols` buffer of `T` can be had now, without touching it: for a
/// library's own allocation (faer's workspace), which aborts where this returns
/// [`Error::TooLarge`].
pub(crate) fn can_allocate<T>(rows: usize, cols: usize, what: &str) -> Result<()> {
    let too_large = || Error::TooLarge {
        what: format!("{what} ({rows} x {cols})"),
        bytes: rows as u128 * cols as u128 * std::mem::size_of::<T>() as u128,
    };
    let len = rows.checked_mul(cols).ok_or_else(too_large)?;
    let mut probe: Vec<T> = Vec::new();
    probe.try_reserve_exact(len).map_err(|_| too_large())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fills_what_fits() {
        assert_eq!(filled(2, 3, 7u8, "x").unwrap(), vec![7u8; 6]);
    }

    #[test]
    fn probes_without_keeping() {
        assert!(can_allocate::<f64>(10, 10, "x").is_ok());
        assert!(matches!(can_allocate::<f64>(1 << 40, 1 << 22, "x"), Err(Error::TooLarge { .. })));
    }

    #[test]
    fn refuses_what_overflows_or_cannot_be_had() {
        for (rows, cols) in [(usize::MAX, 2), (1 << 40, 1 << 22)] {
            match filled(rows, cols, 0.0f64, "distances") {
                Err(Error::TooLarge { what, bytes }) => {
                    assert!(what.starts_with("distances"));
                    assert_eq!(bytes, rows as u128 * cols as u128 * 8);
                }
                other => panic!("expected TooLarge, got {:?}", other.map(|v| v.len())),
            }
        }
    }
}
