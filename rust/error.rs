//! The one error type of the kernels. Every kernel validates what it is given and returns
//! `Result`, so that the bindings can turn each case into a typed Python exception instead of
//! letting a panic cross the boundary.

use std::fmt;

/// What can go wrong in a kernel.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// An array has a shape that does not fit the others (message names which).
    Shape(String),
    /// An input holds NaN or infinity.
    NonFinite(String),
    /// Fewer samples than the algorithm needs.
    TooFewSamples { n_samples: usize, needed: usize, what: &'static str },
    /// The neighbourhood graph falls apart; sizes of the components, largest first.
    Disconnected { component_sizes: Vec<usize> },
    /// The eigensolver failed or did not converge.
    Eigen(String),
    /// Any other argument out of its domain.
    InvalidArgument(String),
    /// A buffer the input asks for is larger than can be allocated.
    TooLarge { what: String, bytes: u128 },
}

/// Shorthand used throughout the crate.
pub type Result<T> = std::result::Result<T, Error>;

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Shape(m) => write!(f, "shape mismatch: {m}"),
            Error::NonFinite(m) => write!(f, "non-finite values: {m}"),
            Error::TooFewSamples { n_samples, needed, what } => {
                write!(f, "too few samples: {what} needs at least {needed} samples, got {n_samples}")
            }
            Error::Disconnected { component_sizes } => {
                let shown: Vec<String> = component_sizes.iter().take(10).map(|s| s.to_string()).collect();
                let more = if component_sizes.len() > 10 { ", ..." } else { "" };
                write!(
                    f,
                    "the neighbourhood graph is disconnected: {} components of sizes [{}{}]; \
                     raise n_neighbors, sample more densely, or connect the components",
                    component_sizes.len(),
                    shown.join(", "),
                    more
                )
            }
            Error::Eigen(m) => write!(f, "eigendecomposition failed: {m}"),
            Error::InvalidArgument(m) => write!(f, "invalid argument: {m}"),
            Error::TooLarge { what, bytes } => {
                write!(f, "{what} needs {:.3} GB, more than this process can allocate", *bytes as f64 / 1e9)
            }
        }
    }
}

impl std::error::Error for Error {}

/// Checks that a flat buffer holds `rows * cols` values.
pub(crate) fn check_len(name: &str, len: usize, rows: usize, cols: usize) -> Result<()> {
    if rows.checked_mul(cols) != Some(len) {
        return Err(Error::Shape(format!("{name} has {len} values, expected {rows} x {cols}")));
    }
    Ok(())
}
