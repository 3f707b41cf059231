"""vcs.Isomap against scikit-learn's Isomap and brute-force references."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import synthetic_robots as robots
from scipy.spatial.distance import cdist
from sklearn import manifold
from sklearn.datasets import make_swiss_roll
from sklearn.neighbors import NearestNeighbors
from sklearn.utils.estimator_checks import parametrize_with_checks

import vcs
from vcs import Isomap, _core


def _match_signs(got: np.ndarray, want: np.ndarray) -> np.ndarray:
    signs = np.sign(np.sum(got * want, axis=0))
    return got * signs


def _rel_err(got: np.ndarray, want: np.ndarray) -> float:
    return float(np.linalg.norm(_match_signs(got, want) - want) / np.linalg.norm(want))


@pytest.fixture(scope="module")
def swiss_roll() -> np.ndarray:
    x, _ = make_swiss_roll(900, random_state=0)
    return x


@pytest.fixture(scope="module")
def disk_images() -> np.ndarray:
    """A soft disk moving in a square: 2-DOF 32 x 32 uint8 images."""
    return robots.soft_disk_images()


@pytest.mark.parametrize("which", ["swiss_roll", "disk_images"])
def test_embedding_equals_sklearn_up_to_sign(which, request):
    X = request.getfixturevalue(which)
    ours = Isomap(n_neighbors=10, n_components=3).fit(X)
    flat = X.reshape(len(X), -1).astype(np.float64)
    ref = manifold.Isomap(n_neighbors=10, n_components=3, eigen_solver="dense").fit(flat)
    # Floats are searched in float32, so geodesics agree to float32 rounding; 8-bit images
    # take exact integer distances (where the CPU has AVX-512 VNNI), so theirs agree to
    # float64 rounding.
    exact = X.dtype == np.uint8 and _core.exact_byte_kernel()
    np.testing.assert_allclose(ours.dist_matrix_, ref.dist_matrix_, rtol=1e-12 if exact else 1e-4)
    assert _rel_err(ours.embedding_, ref.embedding_) < (1e-8 if exact else 1e-4)
    np.testing.assert_allclose(ours.eigenvalues_, ref.kernel_pca_.eigenvalues_, rtol=1e-5)
    assert ours.reconstruction_error() == pytest.approx(ref.reconstruction_error(), rel=1e-4)
    # On scikit-learn's own geodesics the MDS step agrees to float64 rounding.
    emb, evals, *_ = _core.classical_mds(ref.dist_matrix_, 3)
    assert _rel_err(emb, ref.embedding_) < 1e-8
    np.testing.assert_allclose(evals, ref.kernel_pca_.eigenvalues_, rtol=1e-10)


def test_transform_equals_sklearn(swiss_roll):
    train, new = swiss_roll[:800], swiss_roll[800:]
    ours = Isomap(n_neighbors=8, n_components=2).fit(train)
    ref = manifold.Isomap(n_neighbors=8, n_components=2, eigen_solver="dense").fit(train)
    got, want = ours.transform(new), ref.transform(new)
    signs = np.sign(np.sum(ours.embedding_ * ref.embedding_, axis=0))
    np.testing.assert_allclose(got * signs, want, rtol=1e-5, atol=1e-6 * np.abs(want).max())
    # A training sample is its own nearest neighbour at distance 0: it lands on its node.
    np.testing.assert_allclose(ours.transform(train[:50]), ours.embedding_[:50], atol=1e-8)


def test_residual_variance_is_one_minus_r_squared(swiss_roll):
    est = Isomap(n_neighbors=10, n_components=4).fit(swiss_roll)
    iu = np.triu_indices(len(swiss_roll), 1)
    for d in range(1, 5):
        emb = est.embedding_[:, :d]
        r = np.corrcoef(est.dist_matrix_[iu], cdist(emb, emb)[iu])[0, 1]
        assert est.residual_variance_[d - 1] == pytest.approx(1 - r**2, abs=1e-10)
    # The swiss roll is a 2-manifold: the curve drops at 2 and stays low.
    rv = est.residual_variance_
    assert rv[1] < 0.1 * rv[0] and rv[1] < 0.02


def test_image_stacks_and_views_are_accepted(disk_images):
    rgb = np.repeat(disk_images[..., None], 3, axis=-1)
    a = Isomap(n_neighbors=8).fit(rgb)
    b = Isomap(n_neighbors=8).fit(rgb.reshape(len(rgb), -1).astype(np.float64))
    np.testing.assert_allclose(a.embedding_, b.embedding_, rtol=1e-6, atol=1e-6)
    assert a.sample_shape_ == (32, 32, 3) and a.n_features_in_ == 32 * 32 * 3
    strided = np.asfortranarray(rgb.reshape(len(rgb), -1))[:, ::1]
    c = Isomap(n_neighbors=8).fit(strided)
    np.testing.assert_allclose(c.embedding_, a.embedding_, rtol=1e-6, atol=1e-6)
    with pytest.raises(vcs.InputError, match="is expecting 3072 features"):
        a.transform(disk_images[:3])


def test_disconnected_graph_is_reported_with_sizes():
    rng = np.random.default_rng(0)
    X = np.vstack([rng.normal(size=(60, 2)), rng.normal(size=(25, 2)) + 100.0])
    with pytest.raises(vcs.DisconnectedGraphError, match="2 connected components") as info:
        Isomap(n_neighbors=5).fit(X)
    assert info.value.component_sizes == [60, 25]
    est = Isomap(n_neighbors=5, disconnected="connect").fit(X)
    assert est.n_connected_components_ == 2 and est.bridges_.shape == (1, 3)
    gap = cdist(X[:60], X[60:]).min()
    assert est.bridges_[0, 2] == pytest.approx(gap, rel=1e-6)
    with warnings.catch_warnings():
        # scikit-learn warns that it connects the graph (and scipy about the CSR edit).
        warnings.simplefilter("ignore")
        ref = manifold.Isomap(n_neighbors=5, n_components=2, eigen_solver="dense").fit(X)
    assert _rel_err(est.embedding_, ref.embedding_) < 1e-4


@pytest.mark.parametrize(
    ("X", "match"),
    [
        (np.full((20, 3), np.nan), "NaN"),
        (np.ones((5, 3)), "n_samples = 5"),
        (np.ones(7), "Reshape your data"),
        (np.ones((0, 3)), "0 sample"),
        (np.ones((20, 4, 4, 3, 2)), "ndim 5"),
        (np.array([["a", "b"]] * 20), "numeric"),
        (np.ones((20, 3)) * 1j, "[Cc]omplex"),
    ],
)
def test_bad_input_raises_input_error(X, match):
    with pytest.raises(vcs.InputError, match=match):
        Isomap(n_neighbors=10).fit(X)


def test_bad_parameters_and_unfitted_use():
    X = np.random.default_rng(0).normal(size=(30, 3))
    with pytest.raises(vcs.InputError, match="n_neighbors"):
        Isomap(n_neighbors=0).fit(X)
    with pytest.raises(vcs.InputError, match="n_components = 40"):
        Isomap(n_components=40).fit(X)
    with pytest.raises(vcs.NotFittedError):
        Isomap().transform(X)


@parametrize_with_checks([Isomap(n_neighbors=5, disconnected="connect")])
def test_sklearn_estimator_checks(estimator, check):
    # disconnected="connect": the checks fit clustered toy data whose k-NN graphs fall apart,
    # which vcs reports as an error by default (see the class docstring).
    check(estimator)


def test_kneighbors_of_new_images_match_sklearn(disk_images):
    # The new images differ from every sighting in pixels that never varied in training (a
    # spot in a corner): those columns are dropped from the Gram product but must still count
    # in the distances.
    est = Isomap(n_neighbors=6).fit(disk_images[:600])
    new = disk_images[600:620].copy()
    new[:, :3, :3] = 200
    dist, idx = est.kneighbors(new)
    flat = disk_images[:600].reshape(600, -1).astype(np.float64)
    ref = NearestNeighbors(n_neighbors=6).fit(flat)
    want_dist, want_idx = ref.kneighbors(new.reshape(20, -1).astype(np.float64))
    np.testing.assert_allclose(dist, want_dist, rtol=1e-5)
    np.testing.assert_array_equal(idx, want_idx)


# Geodesics across the graph's triangles.


def _procrustes_residual(emb: np.ndarray, truth: np.ndarray) -> float:
    """RMS distance of ``emb`` from ``truth`` after the best affine alignment, relative to the
    spread of ``truth``: 0 for an embedding that is the ground truth up to an affine map."""
    A = np.column_stack([emb, np.ones(len(emb))])
    fit = A @ np.linalg.lstsq(A, truth, rcond=None)[0]
    return float(np.sqrt(np.sum((fit - truth) ** 2) / np.sum((truth - truth.mean(0)) ** 2)))


@pytest.fixture(scope="module")
def flat_sheet() -> tuple[np.ndarray, np.ndarray]:
    """A uniform square bent into 3-D along a half cylinder: its geodesics are known, and
    its isometric unrolling is the square itself."""
    uv = np.random.default_rng(4).uniform(size=(900, 2)) * np.array([np.pi, 1.0])
    xyz = np.column_stack([np.cos(uv[:, 0]), np.sin(uv[:, 0]), uv[:, 1]])
    return xyz, uv


def test_triangle_geodesics_are_closer_to_the_true_geodesics(flat_sheet):
    xyz, uv = flat_sheet
    graph = Isomap(n_neighbors=12).fit(xyz).graph_
    truth = cdist(uv, uv)  # arc length on the unit cylinder = distance in the unrolled square
    edges = graph.shortest_paths()
    triangles = graph.shortest_paths(paths="triangles")
    np.testing.assert_array_equal(triangles, triangles.T)
    assert np.all(triangles <= edges + 1e-12)
    far = truth > 0.5
    err_edges = np.abs(edges[far] / truth[far] - 1).mean()
    err_triangles = np.abs(triangles[far] / truth[far] - 1).mean()
    assert err_triangles < 0.7 * err_edges, (err_triangles, err_edges)
    # One-way rows from chosen sources: each pair's symmetric value is the smaller of its
    # two one-way estimates.
    rows = graph.shortest_paths([3, 40], paths="triangles")
    np.testing.assert_array_equal(np.minimum(rows, triangles[:, [3, 40]].T), triangles[[3, 40]])


def test_triangle_geodesics_unroll_the_sheet_more_faithfully(flat_sheet):
    xyz, uv = flat_sheet
    by_edges = Isomap(n_neighbors=12).fit(xyz)
    by_triangles = Isomap(n_neighbors=12, geodesics="triangles").fit(xyz)
    err_edges = _procrustes_residual(by_edges.embedding_, uv)
    err_triangles = _procrustes_residual(by_triangles.embedding_, uv)
    assert err_triangles < 0.8 * err_edges, (err_triangles, err_edges)
    # transform reaches new samples along edges to their neighbours, so training samples land
    # next to their own coordinates rather than exactly on them.
    moved = by_triangles.transform(xyz[:50]) - by_triangles.embedding_[:50]
    assert np.abs(moved).max() < 1e-3 * np.ptp(by_triangles.embedding_, axis=0).min()


def test_bad_geodesics_are_named():
    X = np.random.default_rng(0).normal(size=(30, 3))
    with pytest.raises(vcs.InputError, match="geodesics must be 'edges' or 'triangles'"):
        Isomap(geodesics="fast").fit(X)
    graph = Isomap(n_neighbors=5).fit(X).graph_
    with pytest.raises(vcs.InputError, match="paths must be"):
        graph.shortest_paths(paths="Triangles")


def test_triangle_geodesics_give_a_vcs_closer_to_the_arms_joints():
    from vcs.maps.figure6 import local_linear_rmse
    from vcs.sense.features import preprocess_images
    from vcs.world import demo_scene, sample

    s = sample(demo_scene("arm2", obstacles=False), 2000, seed=0, progress=False)
    features = preprocess_images(s.images)
    errors = {}
    for paths in ("edges", "triangles"):
        v = Isomap(n_neighbors=10, geodesics=paths).fit(features).embedding_
        # How precisely v determines the joints, without a learner's own limits.
        errors[paths] = local_linear_rmse(v[:1600], s.q[:1600], v[1600:], s.q[1600:])
    # Measured: 0.0290 rad along edges, 0.0246 rad across triangles (0.81-0.85 of it for
    # seeds 0-2).
    assert errors["triangles"] < 0.9 * errors["edges"], errors


def test_connect_joins_pieces_of_one_curve_by_a_spanning_set_of_bridges():
    # Ten tight clusters of 12 samples along a semicircle: each cluster holds its 10 nearest
    # neighbours, so the k-NN graph falls into ten pieces of one curve.
    rng = np.random.default_rng(2)
    angle = np.repeat(np.linspace(0, np.pi, 10), 12) + rng.normal(scale=1e-3, size=120)
    X = np.column_stack([np.cos(angle), np.sin(angle), rng.normal(scale=1e-3, size=120)])
    est = Isomap(n_neighbors=10, n_components=1, disconnected="connect").fit(X)
    assert est.n_connected_components_ == 10 and len(est.bridges_) == 9
    # Each bridge is the closest pair between the two pieces it joins (brute force), and the
    # bridges join neighbouring pieces only.
    piece = np.repeat(np.arange(10), 12)
    for i, j, d in est.bridges_:
        a, b = piece[int(i)], piece[int(j)]
        assert abs(a - b) == 1
        assert d == pytest.approx(cdist(X[piece == a], X[piece == b]).min(), rel=1e-6)
    # The geodesic from end to end runs along the curve (arc pi), not across (chord 2),
    # and the embedding orders the samples as the curve does.
    ends = est.dist_matrix_[np.ix_(piece == 0, piece == 9)]
    assert np.all(ends > 0.95 * np.pi)
    assert abs(np.corrcoef(est.embedding_[:, 0], angle)[0, 1]) > 0.999
