"""Approximate k-NN (random projections, exact re-ranking) against exact references: the Rust
exact search, scikit-learn's NearestNeighbors and brute-force distances."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from sklearn.neighbors import NearestNeighbors

from vcs import _core
from vcs.errors import DisconnectedGraphError, InputError
from vcs.space.approx_knn import approximate_knn, approximate_knn_graph, knn_recall
from vcs.space.graph import centre_varying, knn_graph
from vcs.world import demo_scene, sample

K = 10


@pytest.fixture(scope="module")
def arm2():
    """3000 64x64 renders of the two-link arm and their exact 10-NN (Rust, exact)."""
    images = sample(demo_scene("arm2", obstacles=False), 3000, seed=0, progress=False).images
    centred, _, _ = centre_varying(images.reshape(len(images), -1))
    exact = knn_graph(centred, K)
    return images, exact.indices, exact.distances, exact


@pytest.fixture(scope="module")
def defaults(arm2):
    return approximate_knn(arm2[0], K)


def test_recall_with_defaults(arm2, defaults):
    _, exact_idx, exact_dist, _ = arm2
    idx, dist = defaults
    assert idx.shape == dist.shape == (3000, K)
    assert idx.dtype == np.int64 and dist.dtype == np.float64
    # Measured: 1.0 (every neighbour of every render found, in the exact order).
    assert knn_recall(idx, exact_idx) >= 0.99
    assert not (idx == np.arange(3000)[:, None]).any()
    assert np.all(np.diff(dist, axis=1) >= 0)
    # Where the sets agree the distances agree with the exact search (float32 there).
    same = (idx == exact_idx).all(axis=1)
    np.testing.assert_allclose(dist[same], exact_dist[same], rtol=1e-5, atol=1e-4)


def test_distances_are_exact_for_the_returned_indices(arm2, defaults):
    images = arm2[0]
    idx, dist = defaults
    rows = np.arange(0, 3000, 29)
    # uint8 images are differenced in integers: equal to float64 brute force to rounding.
    x = images.reshape(3000, -1)
    for i in rows:
        diff = x[idx[i]].astype(np.float64) - x[i]
        np.testing.assert_allclose(dist[i], np.sqrt((diff**2).sum(axis=1)), rtol=1e-12, atol=0)


def test_forest_recall(arm2):
    images, exact_idx, _, _ = arm2
    # Leaves of 256-511 renders: 8 leaves per tree, so the forest, not one leaf, is tested.
    idx, dist = approximate_knn(images, K, method="forest", leaf_size=256)
    # Measured: 0.9989.
    assert knn_recall(idx, exact_idx) >= 0.98
    assert not (idx == np.arange(3000)[:, None]).any()
    assert all(len(set(row)) == K for row in idx[:200].tolist())
    assert np.all(np.diff(dist, axis=1) >= 0)


def test_recall_grows_with_candidates_and_projections(arm2):
    images, exact_idx, _, _ = arm2
    sub = images[:1500]
    centred, _, _ = centre_varying(sub.reshape(len(sub), -1))
    exact, _ = _core.knn(centred, K, 384)
    # Measured on these 1500 renders (p = 8): about 0.55, 0.72, 0.86 for c = 10, 20, 40;
    # the candidate sets of one projection are nested, so recall cannot fall with c.
    by_c = [
        knn_recall(approximate_knn(sub, K, n_projections=8, candidates=c)[0], exact)
        for c in (10, 20, 40)
    ]
    assert by_c[0] + 0.05 < by_c[1] and by_c[1] + 0.05 < by_c[2]
    by_p = [
        knn_recall(approximate_knn(sub, K, n_projections=p, candidates=20)[0], exact)
        for p in (4, 16, 64)
    ]
    assert by_p[0] + 0.1 < by_p[1] < by_p[2]
    assert by_p[2] >= 0.99


def test_all_candidates_is_exact_against_sklearn():
    rng = np.random.default_rng(3)
    x = rng.standard_normal((400, 30))
    idx, dist = approximate_knn(x, 5, n_projections=8, candidates=399)
    ref_dist, ref_idx = NearestNeighbors(n_neighbors=6).fit(x).kneighbors(x)
    np.testing.assert_array_equal(idx, ref_idx[:, 1:])
    np.testing.assert_allclose(dist, ref_dist[:, 1:], rtol=1e-12)


def test_float_input_distances_are_exact():
    rng = np.random.default_rng(4)
    x = (rng.standard_normal((600, 40)) * 3 + 100).astype(np.float32)
    xd = x.astype(np.float64)
    ref_dist, ref_idx = NearestNeighbors(n_neighbors=8).fit(xd).kneighbors(xd)
    # Unstructured 40-D noise: 16 random directions say little about who is nearest (recall
    # measured 0.46), while 40 are a rotation and lose nothing but float32 rounding.
    for p, least in ((16, 0.3), (40, 0.99)):
        idx, dist = approximate_knn(x, 7, n_projections=p)
        want = np.linalg.norm(xd[idx] - xd[:, None, :], axis=-1)
        np.testing.assert_allclose(dist, want, rtol=1e-12)
        assert knn_recall(idx, ref_idx[:, 1:]) >= least


@pytest.mark.parametrize("method", ["brute", "forest"])
def test_memmap_gives_identical_results(tmp_path, arm2, method):
    images = arm2[0][:1200]
    mm = np.lib.format.open_memmap(tmp_path / "images.npy", "w+", np.uint8, images.shape)
    mm[:] = images
    mm.flush()
    del mm
    on_disk = np.load(tmp_path / "images.npy", mmap_mode="r")
    assert isinstance(on_disk, np.memmap)
    kw = dict(method=method, leaf_size=200)
    a_idx, a_dist = approximate_knn(images, K, **kw)
    b_idx, b_dist = approximate_knn(on_disk, K, **kw)
    np.testing.assert_array_equal(a_idx, b_idx)
    np.testing.assert_array_equal(a_dist, b_dist)
    # Flattened rows and small chunks change nothing either.
    c_idx, c_dist = approximate_knn(images.reshape(len(images), -1), K, chunk=37, **kw)
    np.testing.assert_array_equal(a_idx, c_idx)
    np.testing.assert_array_equal(a_dist, c_dist)


def test_seed_determinism(arm2):
    images = arm2[0][:800]
    kw = dict(n_projections=4, candidates=12)
    a = approximate_knn(images, K, random_state=5, **kw)
    b = approximate_knn(images, K, random_state=5, **kw)
    c = approximate_knn(images, K, random_state=6, **kw)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    # With 4 projections the candidates depend on the directions drawn.
    assert (a[0] != c[0]).any()
    f1 = approximate_knn(images, K, method="forest", leaf_size=100, random_state=5)
    f2 = approximate_knn(images, K, method="forest", leaf_size=100, random_state=5)
    np.testing.assert_array_equal(f1[0], f2[0])


def test_bad_input_is_refused():
    x = np.random.default_rng(0).standard_normal((50, 6))
    bad = x.copy()
    bad[17, 2] = np.nan
    with pytest.raises(InputError, match="row 17"):
        approximate_knn(bad, 3)
    bad[17, 2] = np.inf
    with pytest.raises(InputError, match="finite"):
        approximate_knn(bad, 3)
    with pytest.raises(InputError, match="n_neighbors"):
        approximate_knn(x, 50)
    with pytest.raises(InputError, match="n_neighbors"):
        approximate_knn(x, 0)
    with pytest.raises(InputError, match="n_neighbors"):
        approximate_knn(x, True)
    with pytest.raises(InputError, match="ndim 1"):
        approximate_knn(x[:, 0], 3)
    with pytest.raises(InputError, match="ndim 5"):
        approximate_knn(np.zeros((4, 2, 2, 2, 3), np.uint8), 2)
    with pytest.raises(InputError, match="empty"):
        approximate_knn(np.zeros((5, 0)), 2)
    with pytest.raises(InputError, match="candidates"):
        approximate_knn(x, 5, candidates=4)
    with pytest.raises(InputError, match="n_projections"):
        approximate_knn(x, 5, n_projections=0)
    with pytest.raises(InputError, match="method"):
        approximate_knn(x, 5, method="kd")
    with pytest.raises(InputError, match="complex"):
        approximate_knn(x.astype(np.complex128), 3)
    with pytest.raises(InputError, match="sparse"):
        approximate_knn(sp.csr_matrix(x), 3)
    with pytest.raises(InputError, match="disconnected"):
        approximate_knn_graph(x, 3, disconnected="ignore")


def test_constant_and_duplicate_samples():
    # All samples equal: every distance is 0, neighbours are the lowest other indices.
    idx, dist = approximate_knn(np.full((6, 5), 7, np.uint8), 2)
    assert np.all(dist == 0)
    np.testing.assert_array_equal(idx[0], [1, 2])
    # Boolean data is read as 0/1.
    x = np.random.default_rng(1).random((40, 9)) > 0.5
    a, da = approximate_knn(x, 3, candidates=39)
    b, db = approximate_knn(x.astype(np.float64), 3, candidates=39)
    np.testing.assert_array_equal(da, db)


def test_graph_matches_the_exact_graph(arm2, defaults):
    images, exact_idx, _, exact = arm2
    idx, _ = defaults
    assert (idx == exact_idx).all()  # measured: the same neighbour lists, in order
    approx = approximate_knn_graph(images, K)
    assert approx.n_components == exact.n_components == 1
    np.testing.assert_array_equal(approx.indices, exact.indices)
    np.testing.assert_array_equal(approx.graph.indptr, exact.graph.indptr)
    np.testing.assert_array_equal(approx.graph.indices, exact.graph.indices)
    np.testing.assert_allclose(approx.graph.weights, exact.graph.weights, rtol=1e-5, atol=1e-3)
    assert approx.bridges.shape == (0, 3)


def test_disconnected_graph_raises_or_connects(tmp_path):
    rng = np.random.default_rng(2)
    x = np.concatenate([rng.random((60, 20)), rng.random((40, 20)) + 10.0]).astype(np.float32)
    with pytest.raises(DisconnectedGraphError) as info:
        approximate_knn_graph(x, 4)
    assert info.value.component_sizes == [60, 40]
    g = approximate_knn_graph(x, 4, disconnected="connect")
    assert g.n_components == 2 and g.bridges.shape == (1, 3)
    assert int(g.graph.components().max()) == 0
    i, j, d = g.bridges[0]
    i, j = int(i), int(j)
    assert (i < 60) != (j < 60)
    xd = x.astype(np.float64)
    assert d == pytest.approx(np.linalg.norm(xd[i] - xd[j]), rel=1e-12)
    # A short cross edge: within a few percent of the closest pair between the two groups.
    closest = np.sqrt(((xd[:60, None, :] - xd[None, 60:, :]) ** 2).sum(-1)).min()
    assert closest * (1 - 1e-12) <= d <= 1.1 * closest
    # The same bridge from a memmap.
    mm = np.lib.format.open_memmap(tmp_path / "x.npy", "w+", np.float32, x.shape)
    mm[:] = x
    mm.flush()
    g2 = approximate_knn_graph(
        np.load(tmp_path / "x.npy", mmap_mode="r"), 4, disconnected="connect"
    )
    np.testing.assert_array_equal(g2.bridges, g.bridges)


def test_knn_recall():
    exact = np.array([[1, 2, 3], [0, 2, 3]])
    assert knn_recall(exact, exact) == 1.0
    assert knn_recall(exact[:, ::-1], exact) == 1.0  # order does not matter
    assert knn_recall(np.array([[1, 9, 8], [7, 6, 5]]), exact) == pytest.approx(1 / 6)
    with pytest.raises(InputError, match="shape"):
        knn_recall(exact[:, :2], exact)
    with pytest.raises(InputError, match="integers"):
        knn_recall(exact.astype(float), exact)
