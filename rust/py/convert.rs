//! Conversions at the boundary: errors to Python exceptions, numpy views to slices, owned
//! vectors to numpy arrays, and the GIL-free, panic-safe way to run a kernel.

use std::panic::{catch_unwind, AssertUnwindSafe};

use numpy::ndarray::Array2;
use numpy::{Element, IntoPyArray, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyType;

use crate::error::Error;
use crate::knn::Graph;

/// The exception class of `vcs.errors` named `name`, if that module can be imported.
fn vcs_exception<'py>(py: Python<'py>, name: &str) -> Option<Bound<'py, PyType>> {
    let module = py.import("vcs.errors").ok()?;
    module.getattr(name).ok()?.cast_into::<PyType>().ok()
}

/// Maps each kernel error to the matching exception of the `vcs.errors` family (plain
/// `ValueError`/`RuntimeError` if `vcs` itself is not importable).
pub(crate) fn to_pyerr(py: Python<'_>, e: Error) -> PyErr {
    let msg = e.to_string();
    let (name, fallback_is_value) = match &e {
        Error::Shape(_) | Error::NonFinite(_) | Error::TooFewSamples { .. } | Error::InvalidArgument(_) => {
            ("InputError", true)
        }
        Error::Disconnected { .. } => ("DisconnectedGraphError", true),
        Error::Eigen(_) => ("KernelError", false),
    };
    match vcs_exception(py, name) {
        Some(cls) => match &e {
            Error::Disconnected { component_sizes } => PyErr::from_type(cls, (msg, component_sizes.clone())),
            _ => PyErr::from_type(cls, msg),
        },
        None if fallback_is_value => PyValueError::new_err(msg),
        None => PyRuntimeError::new_err(msg),
    }
}

/// Runs `kernel` with the GIL released, turning its errors into Python exceptions and any
/// panic into `vcs.KernelError` (a `RuntimeError`): PyO3's own `PanicException` derives from
/// `BaseException`, which `except Exception` would not catch.
pub(crate) fn run<T: Send>(py: Python<'_>, kernel: impl FnOnce() -> Result<T, Error> + Send) -> PyResult<T> {
    match py.detach(|| catch_unwind(AssertUnwindSafe(kernel))) {
        Ok(Ok(value)) => Ok(value),
        Ok(Err(e)) => Err(to_pyerr(py, e)),
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            let msg = format!("internal error in a vcs kernel: {what}");
            Err(match vcs_exception(py, "KernelError") {
                Some(cls) => PyErr::from_type(cls, msg),
                None => PyRuntimeError::new_err(msg),
            })
        }
    }
}

/// An input error raised before any kernel runs.
pub(crate) fn input_error(py: Python<'_>, msg: String) -> PyErr {
    to_pyerr(py, Error::InvalidArgument(msg))
}

/// The contiguous buffer of a 2-D array with its shape, without a copy.
/// Contiguous but refused as a slice: the buffer is not aligned for its dtype (arrays that
/// arrived over a socket, from shared memory or at an odd offset of a memmap).
fn not_a_slice(py: Python<'_>, name: &str) -> PyErr {
    to_pyerr(
        py,
        Error::Shape(format!(
            "{name} must be a C-contiguous, aligned array (copy it with numpy.require(a, \
             requirements='CA'))"
        )),
    )
}

pub(crate) fn slice2<'a, T: Element>(
    py: Python<'_>,
    name: &str,
    a: &'a PyReadonlyArray2<'_, T>,
) -> PyResult<(&'a [T], usize, usize)> {
    let (r, c) = (a.shape()[0], a.shape()[1]);
    // `as_slice` also accepts Fortran order, whose buffer would be read transposed.
    if !a.is_c_contiguous() {
        return Err(to_pyerr(py, Error::Shape(format!("{name} must be a C-contiguous array"))));
    }
    let s = a.as_slice().map_err(|_| not_a_slice(py, name))?;
    Ok((s, r, c))
}

pub(crate) fn slice1<'a, T: Element>(
    py: Python<'_>,
    name: &str,
    a: &'a PyReadonlyArray1<'_, T>,
) -> PyResult<&'a [T]> {
    a.as_slice().map_err(|_| not_a_slice(py, name))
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
    py: Python<'_>,
    indptr: &PyReadonlyArray1<'_, i64>,
    indices: &PyReadonlyArray1<'_, i64>,
    weights: &PyReadonlyArray1<'_, f64>,
) -> PyResult<Graph> {
    let ip = slice1(py, "indptr", indptr)?;
    let ix = slice1(py, "indices", indices)?;
    let w = slice1(py, "weights", weights)?;
    if ip.is_empty() {
        return Err(input_error(py, "indptr must have n + 1 >= 1 entries".into()));
    }
    if ip.iter().any(|&v| v < 0) || ix.iter().any(|&v| v < 0 || v > u32::MAX as i64) {
        return Err(input_error(py, "indptr and indices must be non-negative".into()));
    }
    let graph = Graph {
        n: ip.len() - 1,
        indptr: ip.iter().map(|&v| v as usize).collect(),
        indices: ix.iter().map(|&v| v as u32).collect(),
        weights: w.to_vec(),
    };
    graph.validate().map_err(|e| to_pyerr(py, e))?;
    Ok(graph)
}
