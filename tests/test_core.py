"""The Rust kernels against independent references: scipy, numpy, scikit-learn, brute force."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import shortest_path
from scipy.spatial.distance import cdist
from sklearn.neighbors import NearestNeighbors

import vcs
from vcs import _core
from vcs.space.graph import NeighbourhoodGraph


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.mark.parametrize("block", [7, 64, 512])
def test_knn_matches_sklearn_brute_force(rng, block):
    x = rng.integers(0, 256, size=(400, 150)).astype(np.float32)
    idx, dist = _core.knn(x, 9, block)
    ref = NearestNeighbors(n_neighbors=9, algorithm="brute").fit(x.astype(np.float64))
    want_dist, want_idx = ref.kneighbors()
    np.testing.assert_array_equal(idx, want_idx)
    np.testing.assert_allclose(dist, want_dist, rtol=1e-10)


def test_knn_is_exact_where_float32_gram_is_not(rng):
    # Long vectors far from the origin and close to each other: |x|^2 + |y|^2 - 2xy loses all
    # digits in float32. The exact re-ranking must still give the right neighbours.
    base = rng.integers(100, 200, size=(1, 4096)).astype(np.float64)
    x = base + rng.integers(0, 3, size=(200, 4096))
    idx, dist = _core.knn(x.astype(np.float32), 5)
    ref = NearestNeighbors(n_neighbors=6, algorithm="brute").fit(x)
    want_dist, want_idx = ref.kneighbors()
    np.testing.assert_allclose(dist, want_dist[:, :5], rtol=1e-12)
    # Ties are possible among integer data (also with the 6th neighbour): compare indices
    # where the distance is distinct from both of its neighbours in the ranking.
    gaps = np.diff(want_dist, axis=1, prepend=-1)
    distinct = (gaps[:, :5] > 0) & (gaps[:, 1:] > 0)
    np.testing.assert_array_equal(idx[distinct], want_idx[:, :5][distinct])


@pytest.mark.parametrize("block", [1, 64, 384])
def test_byte_knn_is_exact_integer_arithmetic(rng, block):
    # Constant columns (a floor the camera always sees), bytes at both extremes, and a
    # duplicated sample, whose tie must be broken by the smaller index.
    x = rng.integers(0, 256, size=(300, 203), dtype=np.uint8)
    x[:, ::5] = 17
    x[0, 1], x[1, 1] = 0, 255
    x[7] = x[3]
    idx, dist = _core.knn(x, 8, block)
    sq = cdist(x.astype(np.float64), x.astype(np.float64), "sqeuclidean")  # exact integers
    np.fill_diagonal(sq, np.inf)
    columns = np.broadcast_to(np.arange(300), sq.shape)
    want_idx = np.lexsort((columns, sq), axis=1)[:, :8]  # by distance, then by index
    np.testing.assert_array_equal(idx, want_idx)
    np.testing.assert_array_equal(dist, np.sqrt(np.take_along_axis(sq, want_idx, axis=1)))
    f_idx, f_dist = _core.knn(x.astype(np.float32), 8, block)
    np.testing.assert_array_equal(idx, f_idx)
    np.testing.assert_allclose(dist, f_dist, rtol=1e-9)
    assert isinstance(_core.exact_byte_kernel(), bool)


def test_byte_knn_errors_are_typed(rng):
    with pytest.raises(vcs.InputError, match="identical"):
        _core.knn(np.full((5, 4), 9, dtype=np.uint8), 2)
    with pytest.raises(vcs.InputError, match="samples"):
        _core.knn(rng.integers(0, 256, size=(3, 4), dtype=np.uint8), 3)


def test_knn_query_matches_sklearn(rng):
    data = rng.normal(size=(250, 40)).astype(np.float32)
    queries = rng.normal(size=(31, 40)).astype(np.float32)
    idx, dist = _core.knn_query(queries, data, 6, 32)
    want_dist, want_idx = NearestNeighbors(n_neighbors=6).fit(data).kneighbors(queries)
    np.testing.assert_array_equal(idx, want_idx)
    np.testing.assert_allclose(dist, want_dist, rtol=1e-5)


def test_graph_is_the_symmetric_union_of_knn_edges(rng):
    x = rng.normal(size=(120, 5)).astype(np.float32)
    idx, dist = _core.knn(x, 4)
    rows = np.repeat(np.arange(120), 4)
    graph = NeighbourhoodGraph.from_edges(120, rows, idx.ravel(), dist.ravel())
    directed = sp.csr_matrix((dist.ravel(), (rows, idx.ravel())), shape=(120, 120))
    union = directed.maximum(directed.T).toarray()
    np.testing.assert_allclose(graph.to_scipy().toarray(), union)


def test_shortest_paths_match_scipy_dijkstra(rng):
    x = rng.normal(size=(500, 3)).astype(np.float32)
    idx, dist = _core.knn(x, 6)
    graph = NeighbourhoodGraph.from_edges(
        500, np.repeat(np.arange(500), 6), idx.ravel(), dist.ravel()
    )
    want = shortest_path(graph.to_scipy(), method="D", directed=False)
    np.testing.assert_allclose(graph.shortest_paths(), want, rtol=1e-12)
    sources = np.array([3, 0, 499])
    np.testing.assert_allclose(graph.shortest_paths(sources), want[sources], rtol=1e-12)


def test_unreachable_nodes_are_infinite():
    graph = NeighbourhoodGraph.from_edges(4, [0, 2], [1, 3], [1.0, 2.0])
    d = graph.shortest_paths()
    assert np.isinf(d[0, 2]) and d[0, 1] == 1.0 and d[3, 2] == 2.0
    np.testing.assert_array_equal(graph.components(), [0, 0, 1, 1])


@pytest.mark.parametrize("n", [150, 700])
def test_top_eigenpairs_match_numpy_eigh(rng, n):
    a = rng.normal(size=(n, n))
    a = a + a.T
    values, vectors = _core.top_eigenpairs(a, 6, 0)
    w, v = np.linalg.eigh(a)
    np.testing.assert_allclose(values, w[::-1][:6], rtol=1e-9)
    for t in range(6):
        cos = abs(vectors[:, t] @ v[:, -1 - t])
        assert cos == pytest.approx(1.0, abs=1e-7)
        assert np.abs(vectors[:, t]).argmax() == np.argmax(np.abs(vectors[:, t]))
        assert vectors[np.abs(vectors[:, t]).argmax(), t] > 0  # sign rule of svd_flip


def test_double_centre_matches_sklearn_kernel_centerer(rng):
    from sklearn.preprocessing import KernelCenterer

    g = cdist(rng.normal(size=(60, 3)), rng.normal(size=(60, 3)))
    g = (g + g.T) / 2
    b, col_means, grand = _core.double_centre(g)
    centerer = KernelCenterer().fit(-0.5 * g**2)
    np.testing.assert_allclose(b, centerer.transform(-0.5 * g**2), atol=1e-12)
    np.testing.assert_allclose(col_means, centerer.K_fit_rows_)
    assert grand == pytest.approx(centerer.K_fit_all_)


def test_residual_variance_matches_brute_force(rng):
    emb = rng.normal(size=(80, 4))
    g = cdist(emb[:, :2], emb[:, :2]) * (1 + 0.05 * rng.random((80, 80)))
    g = (g + g.T) / 2
    np.fill_diagonal(g, 0)
    got = _core.residual_variance(g, emb)
    iu = np.triu_indices(80, 1)
    for d in range(1, 5):
        r = np.corrcoef(g[iu], cdist(emb[:, :d], emb[:, :d])[iu])[0, 1]
        assert got[d - 1] == pytest.approx(1 - r**2, abs=1e-12)


def test_pack_masks_and_overlaps_match_numpy(rng):
    masks = rng.random((50, 33, 31)) < 0.1
    obstacles = rng.random((4, 33, 31)) < 0.1
    bits = _core.pack_masks(masks.view(np.uint8))
    packed = np.packbits(masks.reshape(50, -1), axis=1, bitorder="little")
    padded = np.zeros((50, bits.shape[1] * 8), np.uint8)
    padded[:, : packed.shape[1]] = packed
    np.testing.assert_array_equal(bits, padded.view("<u8"))
    obits = _core.pack_masks(obstacles.view(np.uint8))
    want = np.einsum(
        "np,kp->nk", masks.reshape(50, -1).astype(int), obstacles.reshape(4, -1).astype(int)
    )
    np.testing.assert_array_equal(_core.overlap_any(bits, obits), want > 0)


def test_kernel_errors_are_typed_python_exceptions(rng):
    x = rng.normal(size=(10, 3)).astype(np.float32)
    with pytest.raises(vcs.InputError, match="too few samples"):
        _core.knn(x, 10)
    bad = x.copy()
    bad[3, 1] = np.nan
    with pytest.raises(vcs.InputError, match="NaN"):
        _core.knn(bad, 3)
    with pytest.raises(vcs.InputError, match="C-contiguous"):
        _core.knn(np.asfortranarray(x), 3)
    with pytest.raises(vcs.InputError, match="uint8 or float32 array, got dtype float64"):
        _core.knn(x.astype(np.float64), 3)
    with pytest.raises(vcs.InputError, match="2-D"):
        _core.knn(x[0], 3)
    with pytest.raises(vcs.InputTypeError, match="numpy array, got list"):
        _core.knn(x.tolist(), 3)
    with pytest.raises(vcs.InputError, match="differ in size"):
        _core.overlap_any(np.zeros((2, 3), np.uint64), np.zeros((2, 4), np.uint64))
    with pytest.raises(vcs.InputError, match="out of range"):
        _core.shortest_paths(np.array([0, 1, 1]), np.array([5]), np.array([1.0]))
    with pytest.raises(vcs.InputError, match="non-negative"):
        NeighbourhoodGraph.from_edges(2, [0], [1], [-1.0])
    with pytest.raises(vcs.InputError, match="square"):
        _core.classical_mds(np.zeros((3, 4)), 2)
    with pytest.raises(vcs.InputError):
        _core.top_eigenpairs(np.eye(3), 4)
    images = np.zeros((2, 4, 5, 3), np.uint8)
    with pytest.raises(vcs.InputError, match="same size"):
        _core.foreground_u8(images, np.zeros((4, 4, 3), np.uint8), 10.0)
    with pytest.raises(vcs.InputError, match="NaN"):
        _core.foreground_u8(images, images[0], float("nan"))
    with pytest.raises(vcs.InputError, match="C-contiguous"):
        _core.median_u8(images[:, ::2])
    with pytest.raises(vcs.InputError, match="no images"):
        _core.median_u8(images[:0])
    # Every kernel error belongs to the vcs family and to ValueError.
    assert issubclass(vcs.InputError, ValueError) and issubclass(vcs.InputError, vcs.VcsError)


def test_a_misaligned_buffer_is_refused_with_a_clear_message():
    # Contiguous but one byte off its float32 alignment, as an array from a socket or an
    # odd memmap offset can be.
    raw = np.zeros(4 * 60 + 1, dtype=np.uint8)
    x = raw[1:].view(np.float32).reshape(12, 5)
    assert x.flags.c_contiguous and not x.flags.aligned
    with pytest.raises(vcs.InputError, match="aligned"):
        _core.knn(x, 3)


@pytest.mark.parametrize("through_triangles", [False, True])
def test_geodesic_searches_count_their_rows_for_a_progress_bar(rng, through_triangles, monkeypatch):
    """A counter handed to the search ends at the number of sources (edge paths count their
    derived rows too), and the searched rows are those of a search without one; the bar's
    path (the search in a worker thread, polled) gives the same matrix."""
    import vcs._progress as progress_module

    x = rng.normal(size=(300, 3)).astype(np.float32)
    idx, dist = _core.knn(x, 8)
    g = NeighbourhoodGraph.from_edges(300, np.repeat(np.arange(300), 8), idx.ravel(), dist.ravel())
    args = (g.indptr, g.indices, g.weights)
    counter = _core.Counter()
    assert counter.value == 0
    sources = np.arange(0, 300, 3, dtype=np.int64)
    counted = _core.shortest_paths(*args, sources, through_triangles, counter=counter)
    assert counter.value == len(sources)
    np.testing.assert_array_equal(counted, _core.shortest_paths(*args, sources, through_triangles))
    paths = "triangles" if through_triangles else "edges"
    monkeypatch.setattr(progress_module, "shows_progress", lambda enabled: bool(enabled))
    np.testing.assert_array_equal(
        g.shortest_paths(paths=paths, progress=True), g.shortest_paths(paths=paths)
    )
