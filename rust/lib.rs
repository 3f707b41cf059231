//! `vcs._core`: the compute kernels of vcs.
//!
//! Each module is one pure kernel with no Python in it, so that it can be tested and
//! benchmarked from Rust; the thin PyO3 wrappers live in `py/`.

// Index loops over several arrays that share the index read more plainly in numeric kernels
// than zipped iterators.
#![allow(clippy::needless_range_loop)]

mod alloc;
pub mod distance;
pub mod error;
pub mod geodesic;
pub mod geodesic_fm;
pub mod gram_u8;
pub mod graph;
pub mod knn;
pub mod mds;
pub mod overlap;
pub mod pixels;
pub mod pool;
pub mod prepare;
pub mod residual;
pub mod rng;

#[cfg(feature = "python")]
mod py;

#[cfg(feature = "python")]
use pyo3::prelude::*;

/// The extension module `vcs._core`.
#[cfg(feature = "python")]
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    py::register(m)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
