"""Tangent smoothing of an embedding, against brute-force local PCA and ground-truth
coordinates."""

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve
from sklearn.neighbors import NearestNeighbors

from vcs.errors import InputError
from vcs.maps.figure6 import local_linear_rmse
from vcs.sense.features import preprocess_images
from vcs.space.isomap import Isomap
from vcs.space.smoothing import smooth_embedding, tangent_alignment_matrix, tangent_confidence
from vcs.world import demo_scene, sample


def _neighbours(X, k):
    return NearestNeighbors(n_neighbors=k + 1).fit(X).kneighbors(X)[1][:, 1:]


@pytest.fixture(scope="module")
def bent_sheet():
    """A strip bent into a quarter cylinder in 3-D, lifted into 40-D by a random rotation:
    its intrinsic coordinates (arc length, height) are known exactly."""
    rng = np.random.default_rng(3)
    n = 900
    arc, height = rng.uniform(0, np.pi / 2, n), rng.uniform(0, 1, n)
    xyz = np.column_stack([np.cos(arc), np.sin(arc), height])
    rotation, _ = np.linalg.qr(rng.normal(size=(40, 40)))
    X = np.hstack([xyz, np.zeros((n, 37))]) @ rotation.T
    return X, np.column_stack([arc, height]), _neighbours(X, 10)


def _alignment_by_loops(X, neighbours, dim):
    """LTSA's alignment matrix, one neighbourhood at a time with an SVD in feature space,
    each term weighted by the square of the ratio of its last tangent to its first normal
    variance over 10, at most 1."""
    n = len(X)
    B = np.zeros((n, n))
    for i in range(n):
        hood = np.concatenate([[i], neighbours[i]])
        centred = X[hood] - X[hood].mean(axis=0)
        left, singular, _ = np.linalg.svd(centred, full_matrices=False)
        basis = np.column_stack([np.full(len(hood), len(hood) ** -0.5), left[:, :dim]])
        ratio = (singular[dim - 1] / singular[dim]) ** 2
        weight = min(1.0, ratio / 10.0) ** 2
        B[np.ix_(hood, hood)] += weight * (np.eye(len(hood)) - basis @ basis.T)
    return B


def test_alignment_matrix_matches_a_loop_over_neighbourhoods():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(120, 7)).astype(np.float32)
    nb = _neighbours(X, 8)
    B = tangent_alignment_matrix(X, nb, 2)
    assert sp.issparse(B)
    np.testing.assert_allclose(B.toarray(), _alignment_by_loops(X.astype(float), nb, 2), atol=1e-5)
    np.testing.assert_allclose(B.toarray(), B.toarray().T, atol=1e-12)
    assert np.linalg.eigvalsh(B.toarray()).min() > -1e-9


def test_alignment_matrix_is_chunked_without_changing_it(monkeypatch):
    rng = np.random.default_rng(1)
    X = rng.normal(size=(90, 5))
    nb = _neighbours(X, 6)
    whole = tangent_alignment_matrix(X, nb, 2).toarray()
    monkeypatch.setattr("vcs.space.smoothing._PATCH_BYTES", 8 * 7 * 5 * 4)  # four patches at a time
    np.testing.assert_allclose(tangent_alignment_matrix(X, nb, 2).toarray(), whole, atol=1e-12)


def test_locally_affine_coordinates_are_left_as_they_are():
    rng = np.random.default_rng(2)
    t = rng.uniform(0, 1, (400, 2))
    X = np.hstack([t, np.zeros((400, 3))])
    affine = t @ np.array([[2.0, 0.5], [-0.3, 1.5]]) + np.array([4.0, -1.0])
    out = smooth_embedding(X, affine, _neighbours(X, 10), strength=1e4)
    np.testing.assert_allclose(out, affine, atol=1e-8)


def test_smoothing_removes_jitter_from_the_coordinates_of_a_bent_sheet(bent_sheet):
    X, truth, nb = bent_sheet
    rng = np.random.default_rng(4)
    noisy = truth + rng.normal(0, 0.01, truth.shape)
    out = smooth_embedding(X, noisy, nb)
    before = np.sqrt(np.mean((noisy - truth) ** 2))
    after = np.sqrt(np.mean((out - truth) ** 2))
    assert after < before / 4


def test_smoothing_does_not_shrink_the_sheet_where_a_graph_laplacian_does(bent_sheet):
    """The alignment cost is zero for locally affine coordinates; a graph Laplacian penalises
    gradients, so at the same strength it pulls the border in."""
    X, truth, nb = bent_sheet
    out = smooth_embedding(X, truth, nb, strength=100.0)
    n = len(X)
    rows = np.repeat(np.arange(n), nb.shape[1])
    adjacency = sp.coo_matrix((np.ones(nb.size), (rows, nb.ravel())), shape=(n, n))
    adjacency = ((adjacency + adjacency.T) > 0).astype(float)
    laplacian = sp.diags(np.asarray(adjacency.sum(axis=1)).ravel()) - adjacency
    by_laplacian = spsolve((sp.identity(n) + 100.0 * laplacian).tocsc(), truth)
    span = np.ptp(truth, axis=0)
    assert np.all(np.abs(np.ptp(out, axis=0) / span - 1) < 0.01)
    assert np.all(np.ptp(by_laplacian, axis=0) / span < 0.8)


def test_alignment_weights_neighbourhoods_by_how_clear_their_tangent_is():
    assert tangent_confidence(np.array([20.0]), np.array([1.0]))[0] == 1.0
    np.testing.assert_allclose(tangent_confidence(np.array([5.0]), np.array([1.0])), [0.25])
    np.testing.assert_array_equal(tangent_confidence(np.array([1.0, 0.0]), np.zeros(2)), [1, 0])


def test_neighbourhoods_dominated_by_noise_do_not_add_jitter(monkeypatch):
    """A 1-D curve in 20-D whose features carry noise that rivals the sample spacing: Isomap
    is off by 0.024, and smoothing that trusted every neighbourhood's principal direction
    would more than double that."""
    rng = np.random.default_rng(7)
    t = np.sort(rng.uniform(0, 1, 600))
    curve = np.column_stack([np.cos(2 * t), np.sin(2 * t), t, np.zeros((600, 17))])
    X = curve + rng.normal(0, 0.01, curve.shape)
    iso = Isomap(n_neighbors=10, n_components=1, geodesics="triangles").fit(X)
    v = iso.embedding_[:, 0]
    design = np.column_stack([t, np.ones(600)])

    def off_affine(y):
        return np.sqrt(np.mean((design @ np.linalg.lstsq(design, y, rcond=None)[0] - y) ** 2))

    smoothed = smooth_embedding(X, v, iso.knn_indices_)
    assert off_affine(smoothed) < 1.05 * off_affine(v)
    # trust every neighbourhood
    monkeypatch.setattr("vcs.space.smoothing.CLEAR_TANGENT_RATIO", 1e-9)
    assert off_affine(smooth_embedding(X, v, iso.knn_indices_)) > 2 * off_affine(v)


@pytest.fixture(scope="module")
def disk_sightings():
    return sample(demo_scene("disk", obstacles=False), 800, seed=0, progress=False)


@pytest.mark.parametrize("noise_grey_levels", [0, 5])
def test_smoothing_makes_the_disk_robots_vcs_determine_its_position_more_precisely(
    disk_sightings, noise_grey_levels
):
    """Measured 10x more precise on clean renders and 5x with 5 grey levels of camera noise."""
    s = disk_sightings
    noise = np.random.default_rng(1).normal(0, noise_grey_levels, s.images.shape)
    images = np.clip(s.images + noise, 0, 255).astype(np.uint8)
    X = preprocess_images(images)
    iso = Isomap(n_neighbors=10, n_components=2).fit(X)
    smoothed = smooth_embedding(X, iso.embedding_, iso.knn_indices_)
    train, test = np.arange(600), np.arange(600, 800)

    def precision(v):
        return local_linear_rmse(v[train], s.q[train], v[test], s.q[test])

    assert precision(smoothed) < precision(iso.embedding_) / 3


def test_one_dimensional_embeddings_keep_their_shape_and_strength_zero_copies():
    rng = np.random.default_rng(5)
    t = np.sort(rng.uniform(0, 1, 200))
    X = np.column_stack([np.cos(t), np.sin(t)])
    v = t + rng.normal(0, 0.01, 200)
    out = smooth_embedding(X, v, _neighbours(X, 6))
    assert out.shape == (200,)
    assert np.sqrt(np.mean((out - t) ** 2)) < 0.5 * np.sqrt(np.mean((v - t) ** 2))
    same = smooth_embedding(X, v, _neighbours(X, 6), strength=0)
    np.testing.assert_array_equal(same, v)
    assert same is not v


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(embedding=np.zeros((10, 2))), "one row each"),
        (dict(neighbours=np.zeros((30, 2), dtype=int)), "at least 3 neighbours"),
        (dict(neighbours=np.full((30, 5), 30)), "index the 30 samples"),
        (dict(neighbours=np.zeros((30, 5))), "integer"),
        (dict(neighbours=np.zeros((29, 5), dtype=int)), r"shape \(30, k\)"),
        (dict(strength=-1.0), "strength"),
        (dict(strength=float("nan")), "strength"),
        (dict(embedding=np.full((30, 2), np.nan)), "NaN"),
        (dict(X=np.full((30, 3), np.inf)), "NaN or infinite"),
    ],
)
def test_bad_input_is_named(kwargs, match):
    rng = np.random.default_rng(6)
    X = rng.normal(size=(30, 3))
    args = dict(X=X, embedding=X[:, :2], neighbours=_neighbours(X, 5), strength=10.0)
    args.update(kwargs)
    with pytest.raises(InputError, match=match):
        smooth_embedding(**args)


def test_the_docstring_example_runs():
    import doctest

    import vcs.space.smoothing

    failed, attempted = doctest.testmod(vcs.space.smoothing)
    assert attempted > 0 and failed == 0
