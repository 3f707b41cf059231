//! PyO3 wrappers around the kernels: borrow numpy buffers, release the GIL, run the kernel,
//! move the result back into numpy without a copy.
//!
//! The Python layer (`vcs._validation`) checks dtypes, shapes and finiteness first and gives
//! the friendlier messages; these wrappers check again, because `vcs._core` is importable on
//! its own and no input may ever reach a kernel unchecked.

mod convert;
mod functions;

use pyo3::prelude::*;

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    functions::register(m)
}
