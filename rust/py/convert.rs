//! Conversions at the boundary: errors to Python exceptions, numpy views to slices, owned
//! vectors to numpy arrays, and the GIL-free, panic-safe way to run a kernel.

use std::panic::{catch_unwind, AssertUnwindSafe};

use numpy::ndarray::Array2;
use numpy::{Element, IntoPyArray, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;

use crate::error::Error;
use crate::graph::Graph;

// The exception family of `vcs.errors`, imported once, when first raised. `vcs._core` lives
// inside the `vcs` package, whose `__init__` imports `vcs.errors`, so the module is always there.
pyo3::import_exception!(vcs.errors, InputError);
pyo3::import_exception!(vcs.errors, InputTypeError);
pyo3::import_exception!(vcs.errors, DisconnectedGraphError);
pyo3::import_exception!(vcs.errors, KernelError);
pyo3::import_exception!(vcs.errors, TooLargeError);

/// Each kernel error as the matching exception of the `vcs.errors` family, with the kernel's
/// message; a disconnected graph also carries its component sizes (`component_sizes`).
impl From<Error> for PyErr {
    fn from(e: Error) -> Self {
        let msg = e.to_string();
        match e {
            Error::Shape(_)
            | Error::NonFinite(_)
            | Error::TooFewSamples { .. }
            | Error::InvalidArgument(_) => InputError::new_err(msg),
            Error::Disconnected { component_sizes } => {
                DisconnectedGraphError::new_err((msg, component_sizes))
            }
            Error::Eigen(_) => KernelError::new_err(msg),
            Error::TooLarge { .. } => TooLargeError::new_err(msg),
        }
    }
}

/// Runs `kernel` with the GIL released on this process's thread pool ([`crate::pool`], which
/// survives `fork`), turning its errors into Python exceptions and any panic into
/// `vcs.KernelError` (a `RuntimeError`): PyO3's own `PanicException` derives from
/// `BaseException`, which `except Exception` would not catch.
pub(crate) fn run<T: Send>(py: Python<'_>, kernel: impl FnOnce() -> Result<T, Error> + Send) -> PyResult<T> {
    match py.detach(|| crate::pool::install(|| catch_unwind(AssertUnwindSafe(kernel)))) {
        Err(e) => Err(e.into()),
        Ok(Ok(result)) => Ok(result?),
        Ok(Err(panic)) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(KernelError::new_err(format!("internal error in a vcs kernel: {what}")))
        }
    }
}

/// An input error raised before any kernel runs.
pub(crate) fn input_error(msg: String) -> PyErr {
    Error::InvalidArgument(msg).into()
}

/// An argument of a type that cannot be used at all (`vcs.InputTypeError`, also a `TypeError`).
pub(crate) fn input_type_error(msg: String) -> PyErr {
    InputTypeError::new_err(Error::InvalidArgument(msg).to_string())
}

/// Contiguous but refused as a slice: the buffer is not aligned for its dtype (arrays that
/// arrived over a socket, from shared memory or at an odd offset of a memmap).
fn not_a_slice(name: &str) -> PyErr {
    Error::Shape(format!(
        "{name} must be a C-contiguous, aligned array (copy it with numpy.require(a, requirements='CA'))"
    ))
    .into()
}

/// The contiguous buffer of a 2-D array with its shape, without a copy.
pub(crate) fn slice2<'a, T: Element>(
    name: &str,
    a: &'a PyReadonlyArray2<'_, T>,
) -> PyResult<(&'a [T], usize, usize)> {
    let (r, c) = (a.shape()[0], a.shape()[1]);
    // `as_slice` also accepts Fortran order, whose buffer would be read transposed.
    if !a.is_c_contiguous() {
        return Err(Error::Shape(format!("{name} must be a C-contiguous array")).into());
    }
    let s = a.as_slice().map_err(|_| not_a_slice(name))?;
    Ok((s, r, c))
}

/// The contiguous buffer of a 1-D array, without a copy.
pub(crate) fn slice1<'a, T: Element>(name: &str, a: &'a PyReadonlyArray1<'_, T>) -> PyResult<&'a [T]> {
    a.as_slice().map_err(|_| not_a_slice(name))
}

/// Moves a row-major buffer into a new `rows x cols` numpy array (no copy).
pub(crate) fn array2<T: Element>(
    py: Python<'_>,
    data: Vec<T>,
    rows: usize,
    cols: usize,
) -> PyResult<Bound<'_, PyArray2<T>>> {
    let a = Array2::from_shape_vec((rows, cols), data)
        .map_err(|e| PyRuntimeError::new_err(format!("internal shape error: {e}")))?;
    Ok(a.into_pyarray(py))
}

/// A CSR graph handed in from Python as `(indptr, indices, weights)` int64/int64/float64.
pub(crate) fn graph_from_arrays(
    indptr: &PyReadonlyArray1<'_, i64>,
    indices: &PyReadonlyArray1<'_, i64>,
    weights: &PyReadonlyArray1<'_, f64>,
) -> PyResult<Graph> {
    let ip = slice1("indptr", indptr)?;
    let ix = slice1("indices", indices)?;
    let w = slice1("weights", weights)?;
    if ip.is_empty() {
        return Err(input_error("indptr must have n + 1 >= 1 entries".into()));
    }
    if ip.iter().any(|&v| v < 0) || ix.iter().any(|&v| v < 0 || v > u32::MAX as i64) {
        return Err(input_error("indptr and indices must be non-negative".into()));
    }
    let graph = Graph {
        n: ip.len() - 1,
        indptr: ip.iter().map(|&v| v as usize).collect(),
        indices: ix.iter().map(|&v| v as u32).collect(),
        weights: w.to_vec(),
    };
    graph.validate()?;
    Ok(graph)
}
