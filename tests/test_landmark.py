"""vcs.space.landmark.LandmarkIsomap against exact Isomap (vcs and scikit-learn), scipy's Dijkstra
and brute force."""

from __future__ import annotations

import numpy as np
import pytest
import synthetic_robots as robots
from scipy.linalg import orthogonal_procrustes
from scipy.sparse.csgraph import dijkstra
from sklearn import manifold
from sklearn.datasets import make_swiss_roll
from sklearn.utils.estimator_checks import parametrize_with_checks

import vcs
from vcs import Isomap
from vcs.space.landmark import LandmarkIsomap, _residual_variance_sample


def _match_signs(got: np.ndarray, want: np.ndarray) -> np.ndarray:
    return got * np.sign(np.sum(got * want, axis=0))


def _rel_err(got: np.ndarray, want: np.ndarray) -> float:
    return float(np.linalg.norm(_match_signs(got, want) - want) / np.linalg.norm(want))


def _procrustes_errors(got: np.ndarray, want: np.ndarray) -> tuple[float, float]:
    """Relative Frobenius error and largest per-sample error (relative to the RMS radius) of
    ``got`` after the best translation, rotation and reflection onto ``want``.

    No scaling: triangulation preserves distances, so the landmark embedding has Isomap's
    scale, and a scale error would be an error."""
    a, b = got - got.mean(axis=0), want - want.mean(axis=0)
    rotation, _ = orthogonal_procrustes(a, b)
    residual = a @ rotation - b
    rms_radius = np.sqrt(np.mean(np.sum(b * b, axis=1)))
    return (
        float(np.linalg.norm(residual) / np.linalg.norm(b)),
        float(np.linalg.norm(residual, axis=1).max() / rms_radius),
    )


@pytest.fixture(scope="module")
def swiss_roll() -> np.ndarray:
    x, _ = make_swiss_roll(2000, random_state=0)
    return x


@pytest.fixture(scope="module")
def disk_images() -> np.ndarray:
    """A soft disk moving in a square: 2-DOF 32 x 32 uint8 images."""
    return robots.soft_disk_images()


@pytest.fixture(scope="module")
def exact(swiss_roll, disk_images) -> dict[str, Isomap]:
    return {
        "swiss_roll": Isomap(n_neighbors=10).fit(swiss_roll),
        "disk_images": Isomap(n_neighbors=10).fit(disk_images),
    }


# -- n_landmarks = n_samples is exact Isomap -------------------------------------------------


@pytest.mark.parametrize("which", ["swiss_roll", "disk_images"])
def test_all_samples_as_landmarks_is_exact_isomap(which, request, exact):
    X = request.getfixturevalue(which)
    n = len(X)
    est = LandmarkIsomap(n_neighbors=10, n_landmarks=n).fit(X)
    ref = exact[which]
    assert sorted(est.landmarks_.tolist()) == list(range(n))
    # One Dijkstra row per landmark, the same rows as exact Isomap's all-pairs matrix.
    np.testing.assert_allclose(
        est.landmark_geodesics_, ref.dist_matrix_[est.landmarks_], rtol=1e-12, atol=1e-9
    )
    assert est.coverage_radius_ == 0.0
    # Measured: 1.1e-10 (swiss roll) and below on the images; the eigensolver's tolerance.
    assert _rel_err(est.embedding_, ref.embedding_) < 1e-6
    np.testing.assert_allclose(est.eigenvalues_, ref.eigenvalues_, rtol=1e-8)
    # scikit-learn, an independent implementation in float64 (vcs is float32 in the k-NN
    # search): measured 2.2e-8 (swiss roll) and 3.9e-9 (images).
    flat = X.reshape(n, -1).astype(np.float64)
    sk = manifold.Isomap(n_neighbors=10, n_components=2, eigen_solver="dense").fit(flat)
    assert _rel_err(est.embedding_, sk.embedding_) < 1e-6
    # All samples are landmarks, so the pairs are a uniform sample of all pairs and only
    # sampling separates the estimate from the exact curve (measured |z| <= 0.5).
    z = (est.residual_variance_ - ref.residual_variance_) / est.residual_variance_std_
    assert np.all(np.abs(z) < 3.0), z
    assert np.all(est.residual_variance_std_ < 0.1 * est.residual_variance_)


def test_transform_with_all_landmarks_equals_isomap_transform(swiss_roll):
    # With L = N, -1/2 L# (delta - delta_mu) is scikit-learn's kernel-PCA projection of the
    # centred kernel row: the constant terms of the centring are orthogonal to the
    # eigenvectors.
    train, new = swiss_roll[:1800], swiss_roll[1800:]
    est = LandmarkIsomap(n_neighbors=10, n_landmarks=len(train)).fit(train)
    ours = Isomap(n_neighbors=10).fit(train)
    sk = manifold.Isomap(n_neighbors=10, n_components=2, eigen_solver="dense").fit(train)
    got = est.transform(new)
    signs = np.sign(np.sum(est.embedding_ * ours.embedding_, axis=0))
    want = ours.transform(new)
    assert np.linalg.norm(got * signs - want) / np.linalg.norm(want) < 1e-6  # measured 4e-12
    signs = np.sign(np.sum(est.embedding_ * sk.embedding_, axis=0))
    want = sk.transform(new)
    assert np.linalg.norm(got * signs - want) / np.linalg.norm(want) < 1e-6  # measured 3e-8


def test_new_images_use_the_columns_that_never_varied(disk_images):
    # A spot in a corner that no training image has: those columns are dropped from the
    # k-NN search but must still count in the distances (Isomap's frame, shared).
    train, new = disk_images[:600], disk_images[600:620].copy()
    new[:, :3, :3] = 200
    est = LandmarkIsomap(n_neighbors=8, n_landmarks=600).fit(train)
    ref = Isomap(n_neighbors=8).fit(train)
    signs = np.sign(np.sum(est.embedding_ * ref.embedding_, axis=0))
    want = ref.transform(new)
    got = est.transform(new) * signs
    assert np.linalg.norm(got - want) / np.linalg.norm(want) < 1e-6
    assert est.sample_shape_ == (32, 32) and est.n_features_in_ == 1024


# -- landmark selection -----------------------------------------------------------------------


def test_maxmin_picks_the_farthest_sample_each_step():
    rng = np.random.default_rng(3)
    t = rng.uniform(0, 3 * np.pi, 150)
    X = np.column_stack([t * np.cos(t), t * np.sin(t), rng.uniform(0, 5, 150)])
    est = LandmarkIsomap(n_neighbors=6, n_landmarks=40, random_state=5).fit(X)
    # scipy's Dijkstra on the same graph: an independent all-pairs reference.
    full = dijkstra(est.graph_.to_scipy(), directed=False)
    lm = est.landmarks_
    np.testing.assert_allclose(est.landmark_geodesics_, full[lm], rtol=1e-12, atol=1e-12)
    assert len(set(lm.tolist())) == len(lm)
    for i in range(1, len(lm)):
        nearest = full[lm[:i]].min(axis=0)
        nearest[lm[:i]] = -np.inf
        # The chosen sample is at the largest distance from the landmarks so far (argmax up
        # to ties, which are equal distances whichever is taken).
        assert nearest[lm[i]] == pytest.approx(nearest.max(), rel=1e-12), i
    assert est.coverage_radius_ == pytest.approx(full[lm].min(axis=0).max(), rel=1e-12)
    # A different seed starts elsewhere; the random selection draws distinct samples.
    other = LandmarkIsomap(n_neighbors=6, n_landmarks=40, random_state=6).fit(X)
    assert other.landmarks_[0] != lm[0]
    rnd = LandmarkIsomap(n_neighbors=6, n_landmarks=40, landmark_selection="random").fit(X)
    assert len(set(rnd.landmarks_.tolist())) == 40
    np.testing.assert_allclose(rnd.landmark_geodesics_, full[rnd.landmarks_], atol=1e-12)


@pytest.mark.parametrize("which", ["swiss_roll", "disk_images"])
def test_200_landmarks_are_close_to_exact_isomap(which, request, exact):
    X = request.getfixturevalue(which)
    ref = exact[which]
    for seed in (0, 1):
        est = LandmarkIsomap(n_neighbors=10, n_landmarks=200, random_state=seed).fit(X)
        rel, worst = _procrustes_errors(est.embedding_, ref.embedding_)
        # Measured over 5 seeds: rel 0.0035-0.0043 and worst 0.013 (swiss roll), 0.0022 and
        # 0.006 (images). The bound 1% is below what any 2-D embedding can reproduce
        # anyway: residual variances RV(2) = 2.4e-4 and 1.7e-3 mean relative distance
        # errors near sqrt(RV) = 1.5% and 4% for exact Isomap itself.
        assert rel < 0.01, (seed, rel)
        assert worst < 0.03, (seed, worst)


@pytest.mark.parametrize("which", ["swiss_roll", "disk_images"])
def test_maxmin_covers_the_samples_better_than_random(which, request):
    X = request.getfixturevalue(which)
    for seed in (0, 1, 2):
        mm = LandmarkIsomap(n_neighbors=10, n_landmarks=200, random_state=seed).fit(X)
        rnd = LandmarkIsomap(
            n_neighbors=10, n_landmarks=200, landmark_selection="random", random_state=seed
        ).fit(X)
        # Measured: 2.4 against 5.0-6.9 (swiss roll), 276-286 against 494-796 (images).
        assert mm.coverage_radius_ < 0.75 * rnd.coverage_radius_


def test_maxmin_triangulates_better_than_random(disk_images, exact):
    ref = exact["disk_images"]
    worst = {}
    for selection in ("maxmin", "random"):
        worst[selection] = np.mean(
            [
                _procrustes_errors(
                    LandmarkIsomap(
                        n_neighbors=10,
                        n_landmarks=50,
                        landmark_selection=selection,
                        random_state=seed,
                    )
                    .fit(disk_images)
                    .embedding_,
                    ref.embedding_,
                )[1]
                for seed in (0, 1, 2)
            ]
        )
    # Measured mean worst-sample error 0.016 (maxmin) against 0.029 (random): random
    # landmarks leave gaps that the triangulation must extrapolate across. (On the swiss
    # roll MaxMin's worst sample is a little farther from exact Isomap than random's at
    # L = 200, 0.013 against 0.010: MaxMin spreads landmarks evenly in arc length where the
    # samples crowd the inner turns, so its MDS weighs the manifold differently from
    # Isomap's; against the true unrolled coordinates the two are equally good.)
    assert worst["maxmin"] < 0.8 * worst["random"], worst


# -- residual variance ------------------------------------------------------------------------


def test_residual_variance_of_random_landmarks_agrees_with_exact(swiss_roll, exact):
    ref = exact["swiss_roll"]
    for seed in (0, 1, 2):
        est = LandmarkIsomap(
            n_neighbors=10, n_landmarks=200, landmark_selection="random", random_state=seed
        ).fit(swiss_roll)
        # The cluster bootstrap covers which landmarks were drawn (measured |z| <= 2.3 over
        # seeds 0-4 for both dimensions, <= 1.3 for these three).
        z = (est.residual_variance_ - ref.residual_variance_) / est.residual_variance_std_
        assert np.all(np.abs(z) < 3.0), (seed, z)
    assert est.residual_variance_[1] < 0.05 * est.residual_variance_[0]


def test_residual_variance_standard_error_is_calibrated(swiss_roll):
    # With every sample a landmark, redrawing the pairs is the only randomness: the spread of
    # the estimates over redraws must match the standard error each one reports. The
    # cluster bootstrap also counts which landmarks the pairs hit, so it may be somewhat
    # conservative (measured spread / SE = 0.7 for d = 1, 1.0 for d = 2).
    est = LandmarkIsomap(n_neighbors=10, n_landmarks=len(swiss_roll)).fit(swiss_roll)
    draws = [
        _residual_variance_sample(
            est.landmark_geodesics_,
            est.landmarks_,
            est.embedding_,
            20000,
            np.random.default_rng(100 + s),
        )
        for s in range(30)
    ]
    estimates = np.array([d[0] for d in draws])
    errors = np.array([d[1] for d in draws])
    ratio = estimates.std(axis=0, ddof=1) / errors.mean(axis=0)
    assert np.all((ratio > 0.5) & (ratio < 1.5)), ratio


# -- transform --------------------------------------------------------------------------------


@pytest.mark.parametrize("which", ["swiss_roll", "disk_images"])
def test_transform_of_training_samples_is_their_embedding(which, request):
    X = request.getfixturevalue(which)
    est = LandmarkIsomap(n_neighbors=10, n_landmarks=200).fit(X)
    got = est.transform(X)
    scale = np.abs(est.embedding_).max()
    assert np.abs(got - est.embedding_).max() < 1e-6 * scale  # measured 1e-15


def test_transform_consistency_with_duplicates(swiss_roll):
    # Pairs and triples of identical samples, and one sample repeated more often than
    # n_neighbors: a query ties with its duplicates at distance 0 and may be answered by a
    # duplicate instead of itself, whose geodesics must be the same.
    X = np.vstack([swiss_roll[:1000], swiss_roll[:40], swiss_roll[:10], *[swiss_roll[5:6]] * 14])
    est = LandmarkIsomap(n_neighbors=10, n_landmarks=150).fit(X)
    scale = np.abs(est.embedding_).max()
    assert np.abs(est.transform(X) - est.embedding_).max() < 1e-6 * scale
    np.testing.assert_allclose(est.embedding_[1000:1040], est.embedding_[:40], atol=1e-9 * scale)
    # MaxMin never picks a sample twice, even once only duplicates of landmarks are left.
    full = LandmarkIsomap(n_neighbors=10, n_landmarks=len(X)).fit(X)
    assert len(set(full.landmarks_.tolist())) == len(X)


def test_image_stacks_and_flat_rows_agree(disk_images):
    flat = disk_images.reshape(len(disk_images), -1)
    a = LandmarkIsomap(n_neighbors=8, n_landmarks=100).fit(disk_images)
    b = LandmarkIsomap(n_neighbors=8, n_landmarks=100).fit(flat)
    np.testing.assert_array_equal(a.embedding_, b.embedding_)
    # Bytes take the exact integer k-NN, floats the float32 one: neighbours agree, the
    # distances to float32 rounding of the centred pixels.
    c = LandmarkIsomap(n_neighbors=8, n_landmarks=100).fit(flat.astype(np.float64))
    np.testing.assert_array_equal(a.landmarks_, c.landmarks_)
    np.testing.assert_allclose(a.embedding_, c.embedding_, rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(a.transform(disk_images[:5]), a.embedding_[:5], atol=1e-6)


# -- disconnected graphs and errors -----------------------------------------------------------


def test_disconnected_graph_raises_or_is_connected_as_isomap():
    rng = np.random.default_rng(0)
    X = np.vstack([rng.normal(size=(60, 2)), rng.normal(size=(25, 2)) + 100.0])
    with pytest.raises(vcs.DisconnectedGraphError, match="2 connected components") as info:
        LandmarkIsomap(n_neighbors=5, n_landmarks=20).fit(X)
    assert info.value.component_sizes == [60, 25]
    est = LandmarkIsomap(n_neighbors=5, n_landmarks=len(X), disconnected="connect").fit(X)
    ref = Isomap(n_neighbors=5, disconnected="connect").fit(X)
    assert est.n_connected_components_ == 2
    np.testing.assert_allclose(est.bridges_, ref.bridges_)
    assert _rel_err(est.embedding_, ref.embedding_) < 1e-6


@pytest.mark.parametrize(
    ("X", "match"),
    [
        (np.full((40, 3), np.nan), "NaN"),
        (np.ones((5, 3)), "n_samples = 5"),
        (np.ones(7), "Reshape your data"),
        (np.ones((0, 3)), "0 sample"),
        (np.ones((40, 4, 4, 3, 2)), "ndim 5"),
        (np.array([["a", "b"]] * 40), "numeric"),
        (np.ones((40, 3)) * 1j, "[Cc]omplex"),
        (np.random.default_rng(0).normal(size=(30, 3)), "n_landmarks = 35 exceeds n_samples"),
    ],
)
def test_bad_input_raises_input_error(X, match):
    with pytest.raises(vcs.InputError, match=match):
        LandmarkIsomap(n_neighbors=10, n_landmarks=35).fit(X)


@pytest.mark.parametrize(
    ("params", "match"),
    [
        ({"n_landmarks": 2, "n_components": 2}, "at least n_components \\+ 1 = 3"),
        ({"n_landmarks": 0}, "n_landmarks must be a positive integer"),
        ({"n_neighbors": 0}, "n_neighbors"),
        ({"n_pairs": 1.5}, "n_pairs"),
        ({"landmark_selection": "kmeans"}, "landmark_selection"),
        ({"disconnected": "ignore"}, "disconnected"),
        ({"random_state": -1}, "random_state"),
    ],
)
def test_bad_parameters_raise_input_error(params, match):
    X = np.random.default_rng(0).normal(size=(50, 3))
    with pytest.raises(vcs.InputError, match=match):
        LandmarkIsomap(**{"n_landmarks": 20, **params}).fit(X)


def test_transform_errors(disk_images):
    with pytest.raises(vcs.NotFittedError, match="not fitted"):
        LandmarkIsomap().transform(disk_images[:3])
    est = LandmarkIsomap(n_neighbors=8, n_landmarks=30).fit(disk_images[:200])
    with pytest.raises(vcs.InputError, match="is expecting 1024 features"):
        est.transform(disk_images[:3, :16])
    bad = disk_images[:3].astype(np.float64)
    bad[0, 0, 0] = np.nan
    with pytest.raises(vcs.InputError, match="NaN"):
        est.transform(bad)


@parametrize_with_checks([LandmarkIsomap(n_neighbors=5, n_landmarks=5, disconnected="connect")])
def test_sklearn_estimator_checks(estimator, check):
    # disconnected="connect" as for vcs.Isomap: the checks fit clustered toy data; 5 landmarks
    # fit the smallest data sets they use.
    check(estimator)


def test_fit_graph_equals_fit_on_the_same_graph():
    from vcs.errors import NotFittedError

    X, _ = make_swiss_roll(800, random_state=0)
    fitted = LandmarkIsomap(n_landmarks=100, random_state=3).fit(X)
    again = LandmarkIsomap(n_landmarks=100, random_state=3).fit_graph(fitted.graph_)
    np.testing.assert_allclose(again.embedding_, fitted.embedding_, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(again.landmarks_, fitted.landmarks_)
    with pytest.raises(NotFittedError, match="fitted on a graph"):
        again.transform(X[:3])
