//! The `#[pyfunction]`s of `vcs._core`. Signatures and documentation are mirrored in
//! `python/vcs/_core.pyi`.

use numpy::ndarray::{Array1, ArrayD, IxDyn};
use numpy::{
    Element, IntoPyArray, PyArray1, PyArray2, PyArrayDescrMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyReadonlyArrayDyn, PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use super::convert::{array2, graph_from_arrays, input_error, input_type_error, run, slice1, slice2};
use crate::graph::Graph;
use crate::knn::Neighbours;
use crate::{geodesic, geodesic_fm, knn, mds, overlap, pixels, prepare, residual};

type Py2<'py, T> = Bound<'py, PyArray2<T>>;
type Py1<'py, T> = Bound<'py, PyArray1<T>>;

/// The buffer of a square float64 matrix and its size.
fn square<'a>(name: &str, a: &'a PyReadonlyArray2<'_, f64>) -> PyResult<(&'a [f64], usize)> {
    let (s, n, c) = slice2(name, a)?;
    if n != c {
        return Err(input_error(format!("{name} must be square, got {n} x {c}")));
    }
    Ok((s, n))
}

fn neighbours_out(py: Python<'_>, nb: Neighbours) -> PyResult<(Py2<'_, i64>, Py2<'_, f64>)> {
    let idx: Vec<i64> = nb.indices.iter().map(|&i| i as i64).collect();
    Ok((array2(py, idx, nb.n, nb.k)?, array2(py, nb.distances, nb.n, nb.k)?))
}

fn graph_out(py: Python<'_>, g: Graph) -> (Py1<'_, i64>, Py1<'_, i64>, Py1<'_, f64>) {
    let indptr: Vec<i64> = g.indptr.iter().map(|&v| v as i64).collect();
    let indices: Vec<i64> = g.indices.iter().map(|&v| v as i64).collect();
    (
        Array1::from(indptr).into_pyarray(py),
        Array1::from(indices).into_pyarray(py),
        Array1::from(g.weights).into_pyarray(py),
    )
}

/// Exact k nearest neighbours of every row (itself excluded) of a uint8 or float32 (n, d)
/// array: (indices int64, distances float64). Bytes take exact integer arithmetic where the
/// CPU allows (AVX-512 VNNI), floats a float32 search with exact re-ranking; other dtypes are
/// refused.
#[pyfunction(name = "knn")]
#[pyo3(signature = (x, n_neighbors, block = 384))]
fn knn_py<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    n_neighbors: usize,
    block: usize,
) -> PyResult<(Py2<'py, i64>, Py2<'py, f64>)> {
    let Ok(array) = x.cast::<PyUntypedArray>() else {
        return Err(input_type_error(format!("x must be a numpy array, got {}", x.get_type().name()?)));
    };
    if array.ndim() != 2 {
        return Err(input_error(format!("x must be a 2-D (n, d) array, got ndim {}", array.ndim())));
    }
    let dtype = array.dtype();
    let nb = if dtype.is_equiv_to(&numpy::dtype::<u8>(py)) {
        let a = x.extract::<PyReadonlyArray2<'py, u8>>()?;
        let (xs, n, d) = slice2("x", &a)?;
        run(py, || knn::knn_u8(xs, n, d, n_neighbors, block))?
    } else if dtype.is_equiv_to(&numpy::dtype::<f32>(py)) {
        let a = x.extract::<PyReadonlyArray2<'py, f32>>()?;
        let (xs, n, d) = slice2("x", &a)?;
        run(py, || knn::knn(xs, n, d, n_neighbors, block))?
    } else {
        return Err(input_error(format!("x must be a uint8 or float32 array, got dtype {dtype}")));
    };
    neighbours_out(py, nb)
}

/// Whether the exact 8-bit kernel runs on this CPU (AVX-512 VNNI). Exposed so that the tests
/// can tell which path `knn` takes on uint8 samples (the integer kernel or the float32
/// fallback) and hold it to that path's tolerance.
#[pyfunction(name = "exact_byte_kernel")]
fn exact_byte_kernel_py() -> bool {
    crate::gram_u8::available()
}

/// Exact k nearest rows of `data` for every row of `queries`.
#[pyfunction(name = "knn_query")]
#[pyo3(signature = (queries, data, n_neighbors, block = 384))]
fn knn_query_py<'py>(
    py: Python<'py>,
    queries: PyReadonlyArray2<'py, f32>,
    data: PyReadonlyArray2<'py, f32>,
    n_neighbors: usize,
    block: usize,
) -> PyResult<(Py2<'py, i64>, Py2<'py, f64>)> {
    let (qs, m, dq) = slice2("queries", &queries)?;
    let (ds, n, d) = slice2("data", &data)?;
    if dq != d {
        return Err(input_error(format!("queries have {dq} features, data has {d}")));
    }
    let nb = run(py, || knn::knn_query(qs, m, ds, n, d, n_neighbors, block))?;
    neighbours_out(py, nb)
}

/// The symmetric graph (CSR: indptr, indices, weights) of undirected edges (rows, cols, weights).
#[pyfunction(name = "graph_from_edges")]
fn graph_from_edges_py<'py>(
    py: Python<'py>,
    n: usize,
    rows: PyReadonlyArray1<'py, i64>,
    cols: PyReadonlyArray1<'py, i64>,
    weights: PyReadonlyArray1<'py, f64>,
) -> PyResult<(Py1<'py, i64>, Py1<'py, i64>, Py1<'py, f64>)> {
    let (r, c, w) = (slice1("rows", &rows)?, slice1("cols", &cols)?, slice1("weights", &weights)?);
    if r.len() != c.len() || r.len() != w.len() {
        return Err(input_error("rows, cols and weights must have the same length".into()));
    }
    if r.iter().chain(c).any(|&v| v < 0 || v as u64 >= n as u64) {
        return Err(input_error(format!("an edge endpoint is out of range 0..{n}")));
    }
    if w.iter().any(|v| !v.is_finite() || *v < 0.0) {
        return Err(input_error("edge weights must be finite and non-negative".into()));
    }
    let g = run(py, || {
        let edges = r.iter().zip(c).zip(w).map(|((&i, &j), &wt)| (i as u32, j as u32, wt));
        Ok(Graph::from_edges(n, edges))
    })?;
    Ok(graph_out(py, g))
}

/// Connected-component labels (int64, 0 = largest component) of a CSR graph.
#[pyfunction(name = "graph_components")]
fn graph_components_py<'py>(
    py: Python<'py>,
    indptr: PyReadonlyArray1<'py, i64>,
    indices: PyReadonlyArray1<'py, i64>,
    weights: PyReadonlyArray1<'py, f64>,
) -> PyResult<Py1<'py, i64>> {
    let g = graph_from_arrays(&indptr, &indices, &weights)?;
    let labels = run(py, || Ok(g.components()))?;
    Ok(Array1::from(labels.iter().map(|&l| l as i64).collect::<Vec<_>>()).into_pyarray(py))
}

/// For each pair of components, the closest pair of rows between them: (rows, cols, distances).
#[pyfunction(name = "closest_pairs_between_components")]
#[pyo3(signature = (x, labels, block = 384))]
fn closest_pairs_py<'py>(
    py: Python<'py>,
    x: PyReadonlyArray2<'py, f32>,
    labels: PyReadonlyArray1<'py, i64>,
    block: usize,
) -> PyResult<(Py1<'py, i64>, Py1<'py, i64>, Py1<'py, f64>)> {
    let (xs, n, d) = slice2("x", &x)?;
    let lab = slice1("labels", &labels)?;
    if lab.iter().any(|&l| l < 0 || l as u64 >= n as u64) {
        return Err(input_error("labels must lie in 0..n".into()));
    }
    let lab: Vec<u32> = lab.iter().map(|&l| l as u32).collect();
    let edges = run(py, || knn::closest_pairs_between_components(xs, n, d, &lab, block))?;
    let rows: Vec<i64> = edges.iter().map(|e| e.0 as i64).collect();
    let cols: Vec<i64> = edges.iter().map(|e| e.1 as i64).collect();
    let dist: Vec<f64> = edges.iter().map(|e| e.2).collect();
    Ok((
        Array1::from(rows).into_pyarray(py),
        Array1::from(cols).into_pyarray(py),
        Array1::from(dist).into_pyarray(py),
    ))
}

/// A count a kernel adds to while it runs without the GIL, for another Python thread to read
/// (the rows of a long geodesic search, for a progress bar).
#[pyclass(name = "Counter", frozen)]
pub(crate) struct Counter {
    done: Arc<AtomicUsize>,
}

#[pymethods]
impl Counter {
    #[new]
    fn new() -> Self {
        Self { done: Arc::new(AtomicUsize::new(0)) }
    }

    /// What the kernel has counted so far.
    #[getter]
    fn value(&self) -> usize {
        self.done.load(Ordering::Relaxed)
    }
}

/// Dijkstra distances (float64, (n_sources, n); inf where unreachable) from `sources`
/// (all nodes when None) on a CSR graph; with `through_triangles`, also across the graph's
/// triangles (fast marching), symmetrised by the smaller estimate when all nodes are sources.
/// `counter`, when given, counts the rows finished.
#[pyfunction(name = "shortest_paths")]
#[pyo3(signature = (indptr, indices, weights, sources=None, through_triangles=false, counter=None))]
fn shortest_paths_py<'py>(
    py: Python<'py>,
    indptr: PyReadonlyArray1<'py, i64>,
    indices: PyReadonlyArray1<'py, i64>,
    weights: PyReadonlyArray1<'py, f64>,
    sources: Option<PyReadonlyArray1<'py, i64>>,
    through_triangles: bool,
    counter: Option<Bound<'py, Counter>>,
) -> PyResult<Py2<'py, f64>> {
    let done = counter.map_or_else(|| Arc::new(AtomicUsize::new(0)), |c| c.get().done.clone());
    let g = graph_from_arrays(&indptr, &indices, &weights)?;
    let src: Vec<usize> = match &sources {
        None => (0..g.n).collect(),
        Some(s) => {
            let s = slice1("sources", s)?;
            if s.iter().any(|&v| v < 0) {
                return Err(input_error("sources must be non-negative".into()));
            }
            s.iter().map(|&v| v as usize).collect()
        }
    };
    let n = g.n;
    let all = sources.is_none();
    let out = if through_triangles {
        run(py, || {
            let mut d = geodesic_fm::shortest_paths_fast_marching_counted(&g, &src, &done)?;
            if all {
                geodesic_fm::symmetrise_min(&mut d, n);
            }
            Ok(d)
        })?
    } else {
        run(py, || geodesic::shortest_paths_counted(&g, &src, &done))?
    };
    array2(py, out, src.len(), n)
}

/// Double centring of -1/2 G^2: (B, column means of K, grand mean of K). Exposed so that the
/// tests can compare the explicit B (the dense path of classical_mds, which returns only its
/// eigenpairs) with scikit-learn's KernelCenterer entry by entry.
#[pyfunction(name = "double_centre")]
fn double_centre_py<'py>(
    py: Python<'py>,
    g: PyReadonlyArray2<'py, f64>,
) -> PyResult<(Py2<'py, f64>, Py1<'py, f64>, f64)> {
    let (gs, n) = square("geodesic distances", &g)?;
    let out = run(py, || mds::double_centre(gs, n))?;
    Ok((
        array2(py, out.b, n, n)?,
        Array1::from(out.centring.col_means).into_pyarray(py),
        out.centring.grand_mean,
    ))
}

/// The `n_components` algebraically largest eigenpairs of a symmetric matrix:
/// (values descending, vectors (n, n_components)). Exposed so that the tests can compare the
/// block Krylov eigensolver with numpy.linalg.eigh directly, on matrices of both signs that
/// no distance matrix gives.
#[pyfunction(name = "top_eigenpairs")]
#[pyo3(signature = (b, n_components, seed=0))]
fn top_eigenpairs_py<'py>(
    py: Python<'py>,
    b: PyReadonlyArray2<'py, f64>,
    n_components: usize,
    seed: u64,
) -> PyResult<(Py1<'py, f64>, Py2<'py, f64>)> {
    let (bs, n) = square("matrix", &b)?;
    let pairs = run(py, || mds::top_eigenpairs(bs, n, n_components, seed))?;
    Ok((Array1::from(pairs.values).into_pyarray(py), array2(py, pairs.vectors, n, n_components)?))
}

/// Classical MDS of geodesic distances:
/// (embedding (n, m), eigenvalues (m,), eigenvectors (n, m), K column means (n,), K grand mean).
#[pyfunction(name = "classical_mds")]
#[pyo3(signature = (g, n_components, seed=0))]
#[allow(clippy::type_complexity)]
fn classical_mds_py<'py>(
    py: Python<'py>,
    g: PyReadonlyArray2<'py, f64>,
    n_components: usize,
    seed: u64,
) -> PyResult<(Py2<'py, f64>, Py1<'py, f64>, Py2<'py, f64>, Py1<'py, f64>, f64)> {
    let (gs, n) = square("geodesic distances", &g)?;
    let (emb, pairs, centred) = run(py, || mds::classical_mds(gs, n, n_components, seed))?;
    Ok((
        array2(py, emb, n, n_components)?,
        Array1::from(pairs.values).into_pyarray(py),
        array2(py, pairs.vectors, n, n_components)?,
        Array1::from(centred.col_means).into_pyarray(py),
        centred.grand_mean,
    ))
}

/// A sample matrix of one of the dtypes images come in.
#[derive(FromPyObject)]
enum Samples<'py> {
    U8(PyReadonlyArray2<'py, u8>),
    F32(PyReadonlyArray2<'py, f32>),
    F64(PyReadonlyArray2<'py, f64>),
}

/// [`prepare::centre_varying`] of one dtype's samples, with their number of rows.
fn centre<T: Element + Copy + Into<f64> + Sync>(
    py: Python<'_>,
    a: &PyReadonlyArray2<'_, T>,
) -> PyResult<(prepare::Prepared, usize)> {
    let (s, n, d) = slice2("x", a)?;
    Ok((run(py, || prepare::centre_varying(s, n, d))?, n))
}

/// Centred float32 samples without their constant columns: (data (n, d_kept), mean (d,),
/// kept column indices (d_kept,)). Accepts uint8, float32 or float64 (n, d).
#[pyfunction(name = "centre_varying")]
#[allow(clippy::type_complexity)]
fn centre_varying_py<'py>(
    py: Python<'py>,
    x: Samples<'py>,
) -> PyResult<(Py2<'py, f32>, Py1<'py, f64>, Py1<'py, i64>)> {
    let (p, n) = match &x {
        Samples::U8(a) => centre(py, a)?,
        Samples::F32(a) => centre(py, a)?,
        Samples::F64(a) => centre(py, a)?,
    };
    let kept = p.columns.len();
    let columns: Vec<i64> = p.columns.iter().map(|&c| c as i64).collect();
    Ok((
        array2(py, p.data, n, kept)?,
        Array1::from(p.mean).into_pyarray(py),
        Array1::from(columns).into_pyarray(py),
    ))
}

/// Residual variance 1 - R^2 for d = 1..m from one (n, m) embedding.
#[pyfunction(name = "residual_variance")]
fn residual_variance_py<'py>(
    py: Python<'py>,
    g: PyReadonlyArray2<'py, f64>,
    embedding: PyReadonlyArray2<'py, f64>,
) -> PyResult<Py1<'py, f64>> {
    let (gs, n, c) = slice2("geodesic distances", &g)?;
    let (es, ne, m) = slice2("embedding", &embedding)?;
    if n != c || ne != n {
        return Err(input_error(format!(
            "geodesic distances ({n} x {c}) and embedding ({ne} x {m}) do not match"
        )));
    }
    let rv = run(py, || residual::residual_variance(gs, n, es, m))?;
    Ok(Array1::from(rv).into_pyarray(py))
}

/// Packs uint8 masks (n, ...) into uint64 words (n, ceil(pixels / 64)), LSB first.
#[pyfunction(name = "pack_masks")]
fn pack_masks_py<'py>(py: Python<'py>, masks: PyReadonlyArrayDyn<'py, u8>) -> PyResult<Py2<'py, u64>> {
    let shape = masks.shape().to_vec();
    if shape.len() < 2 {
        return Err(input_error(format!(
            "masks must have shape (n, ...) with pixels, got ndim {}",
            shape.len()
        )));
    }
    let n = shape[0];
    let pixels: usize = shape[1..].iter().product();
    if !masks.is_c_contiguous() {
        return Err(input_error("masks must be a C-contiguous array".into()));
    }
    let data = masks.as_slice().map_err(|_| input_error("masks must be a C-contiguous array".into()))?;
    let bits = run(py, || overlap::pack_masks(data, n, pixels))?;
    array2(py, bits, n, overlap::words_for(pixels))
}

/// The bytes of a C-contiguous uint8 array of at least one axis, and its shape.
fn contiguous_bytes<'a>(name: &str, a: &'a PyReadonlyArrayDyn<'_, u8>) -> PyResult<(&'a [u8], Vec<usize>)> {
    let shape = a.shape().to_vec();
    if shape.is_empty() {
        return Err(input_error(format!("{name} must have at least one axis")));
    }
    let data = a.as_slice().map_err(|_| input_error(format!("{name} must be a C-contiguous array")))?;
    Ok((data, shape))
}

/// `data` as a numpy array of `shape`, without a copy.
fn shaped<'py, T: Element>(
    py: Python<'py>,
    data: Vec<T>,
    shape: &[usize],
) -> PyResult<Bound<'py, numpy::PyArrayDyn<T>>> {
    let array =
        ArrayD::from_shape_vec(IxDyn(shape), data).map_err(|e| input_error(format!("result shape: {e}")))?;
    Ok(array.into_pyarray(py))
}

/// Per-pixel median of a uint8 stack (n, ...) over its first axis, rounded half to even:
/// uint8 of shape (...).
#[pyfunction(name = "median_u8")]
fn median_u8_py<'py>(py: Python<'py>, stack: PyReadonlyArrayDyn<'py, u8>) -> PyResult<Bound<'py, PyAny>> {
    let (data, shape) = contiguous_bytes("stack", &stack)?;
    let pixels: usize = shape[1..].iter().product();
    let median = run(py, || pixels::median_u8(data, shape[0], pixels))?;
    Ok(shaped(py, median, &shape[1..])?.into_any())
}

/// Foreground of uint8 images (n, h, w, c) against a background (h, w, c): bool (n, h, w),
/// true where some channel differs by more than `threshold`.
#[pyfunction(name = "foreground_u8")]
fn foreground_u8_py<'py>(
    py: Python<'py>,
    images: PyReadonlyArrayDyn<'py, u8>,
    background: PyReadonlyArrayDyn<'py, u8>,
    threshold: f64,
) -> PyResult<Bound<'py, PyAny>> {
    let (data, shape) = contiguous_bytes("images", &images)?;
    let (bg, bg_shape) = contiguous_bytes("background", &background)?;
    if shape.len() != 4 || bg_shape[..] != shape[1..] {
        return Err(input_error(format!(
            "images must be (n, h, w, c) and the background (h, w, c) of the same size, got {shape:?} and {bg_shape:?}"
        )));
    }
    let mask = run(py, || pixels::foreground_u8(data, shape[0], bg, shape[3], threshold))?;
    let flags: Vec<bool> = mask.into_iter().map(|m| m != 0).collect();
    Ok(shaped(py, flags, &shape[..3])?.into_any())
}

#[allow(clippy::type_complexity)]
fn word_args<'a>(
    a: &'a PyReadonlyArray2<'_, u64>,
    b: &'a PyReadonlyArray2<'_, u64>,
) -> PyResult<(&'a [u64], usize, &'a [u64], usize, usize)> {
    let (sa, n, wa) = slice2("node masks", a)?;
    let (sb, k, wb) = slice2("obstacle masks", b)?;
    if wa != wb {
        return Err(input_error(format!(
            "node masks have {wa} words, obstacle masks {wb}: the masks differ in size"
        )));
    }
    Ok((sa, n, sb, k, wa))
}

/// Whether each packed node mask shares any pixel with each packed obstacle mask (bool, (n, k)).
#[pyfunction(name = "overlap_any")]
fn overlap_any_py<'py>(
    py: Python<'py>,
    nodes: PyReadonlyArray2<'py, u64>,
    obstacles: PyReadonlyArray2<'py, u64>,
) -> PyResult<Py2<'py, bool>> {
    let (a, n, b, k, w) = word_args(&nodes, &obstacles)?;
    let out = run(py, || overlap::overlap_any(a, n, b, k, w))?;
    array2(py, out, n, k)
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(knn_py, m)?)?;
    m.add_function(wrap_pyfunction!(exact_byte_kernel_py, m)?)?;
    m.add_function(wrap_pyfunction!(knn_query_py, m)?)?;
    m.add_function(wrap_pyfunction!(graph_from_edges_py, m)?)?;
    m.add_function(wrap_pyfunction!(graph_components_py, m)?)?;
    m.add_function(wrap_pyfunction!(closest_pairs_py, m)?)?;
    m.add_function(wrap_pyfunction!(shortest_paths_py, m)?)?;
    m.add_function(wrap_pyfunction!(double_centre_py, m)?)?;
    m.add_function(wrap_pyfunction!(top_eigenpairs_py, m)?)?;
    m.add_function(wrap_pyfunction!(classical_mds_py, m)?)?;
    m.add_function(wrap_pyfunction!(centre_varying_py, m)?)?;
    m.add_function(wrap_pyfunction!(residual_variance_py, m)?)?;
    m.add_function(wrap_pyfunction!(pack_masks_py, m)?)?;
    m.add_class::<Counter>()?;
    m.add_function(wrap_pyfunction!(median_u8_py, m)?)?;
    m.add_function(wrap_pyfunction!(foreground_u8_py, m)?)?;
    m.add_function(wrap_pyfunction!(overlap_any_py, m)?)?;
    Ok(())
}
