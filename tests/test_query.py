"""Visual querying (algorithm 1, step 5), growing the sighting set, distinguishability."""

from __future__ import annotations

import numpy as np
import pytest

from vcs.errors import InputError, NotFittedError
from vcs.irep.discovery import discover
from vcs.maps.distinguishability import distinguishability, plot_pairs
from vcs.maps.query import VisualQuery, reconstruction_weights
from vcs.world import demo_scene, sample

N_TRAIN = 1500
N_TEST = 200


def _kkt_weights(x: np.ndarray, nb: np.ndarray, reg: float) -> np.ndarray:
    """The constrained least squares solved directly: stationarity of the Lagrangian of
    ``min w^T (C + lambda I) w  s.t.  1^T w = 1`` as one linear system."""
    Z = nb - x
    C = Z @ Z.T
    lam = reg * np.trace(C)
    k = len(nb)
    A = np.zeros((k + 1, k + 1))
    A[:k, :k] = 2 * (C + lam * np.eye(k))
    A[:k, k] = 1.0
    A[k, :k] = 1.0
    rhs = np.zeros(k + 1)
    rhs[k] = 1.0
    return np.linalg.solve(A, rhs)[:k]


def _fraction_of_range(err: np.ndarray, limits: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(err**2, axis=0)) / (limits[:, 1] - limits[:, 0])


# --------------------------------------------------------------------------------------------
# The weights.


@pytest.mark.parametrize(("k", "d"), [(5, 20), (10, 4), (8, 8)])
def test_weights_solve_the_constrained_problem(k, d):
    rng = np.random.default_rng(k * d)
    x = rng.normal(size=(30, d))
    nb = x[:, None, :] + rng.normal(scale=0.3, size=(30, k, d))
    w = reconstruction_weights(x, nb, reg=1e-3)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-12)
    for i in range(len(x)):
        np.testing.assert_allclose(w[i], _kkt_weights(x[i], nb[i], 1e-3), rtol=1e-7, atol=1e-9)


def test_weights_reconstruct_a_point_in_the_affine_hull():
    rng = np.random.default_rng(0)
    nb = rng.normal(size=(1, 4, 10))
    true_w = np.array([0.5, 0.3, -0.1, 0.3])
    x = (true_w @ nb[0])[None]
    w = reconstruction_weights(x, nb, reg=1e-9)
    np.testing.assert_allclose(w[0], true_w, atol=1e-5)


def test_weights_are_invariant_to_translation_and_scale():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(5, 6))
    nb = x[:, None] + rng.normal(size=(5, 7, 6))
    w = reconstruction_weights(x, nb)
    np.testing.assert_allclose(reconstruction_weights(3 * x + 7, 3 * nb + 7), w, rtol=1e-8)


def test_a_point_equal_to_a_neighbour_gets_that_neighbour():
    rng = np.random.default_rng(2)
    nb = rng.normal(size=(1, 5, 3))
    w = reconstruction_weights(nb[:, 2], nb)
    np.testing.assert_array_equal(w[0], [0, 0, 1, 0, 0])


def test_weights_reject_bad_shapes_and_reg():
    with pytest.raises(InputError, match="neighbours"):
        reconstruction_weights(np.zeros((2, 3)), np.zeros((2, 4, 5)))
    with pytest.raises(InputError, match="reg"):
        reconstruction_weights(np.zeros((1, 3)), np.ones((1, 4, 3)), reg=0.0)


def test_querier_needs_fit_and_enough_sightings():
    with pytest.raises(NotFittedError):
        VisualQuery().locate_features(np.zeros((1, 3)))
    with pytest.raises(InputError, match="at least 11"):
        VisualQuery(n_neighbors=10).fit(np.zeros((5, 3)), np.zeros((5, 2)))


# --------------------------------------------------------------------------------------------
# Querying the disk robot (and, slowly, the 2-link arm).


@pytest.fixture(scope="module")
def disk():
    scene = demo_scene("disk", obstacles=False)
    train = sample(scene, N_TRAIN, seed=0, progress=False)
    test = sample(scene, N_TEST, seed=1, progress=False)
    irep = discover(train.images, train.q, progress=False, joint_names=train.joint_names)
    return scene, train, test, irep


def test_disk_held_out_images_give_q(disk):
    scene, _, test, irep = disk
    assert irep.dof == 2
    batch = irep.query_many(test.images)
    frac = _fraction_of_range(batch.q - test.q, scene.robot.joint_limits)
    assert np.all(frac < 0.03), frac
    # Held-out images of the robot are like the sightings.
    assert batch.known.mean() >= 0.97
    assert np.median(batch.residual) < 2.0


def test_query_of_a_sighting_returns_its_own_v_and_q(disk):
    scene, train, _, irep = disk
    for i in (0, 17, 400):
        r = irep.query(train.images[i])
        assert r.neighbours[0] == i and r.weights[0] == 1.0
        np.testing.assert_allclose(r.v, irep.v[i], atol=1e-12)
        assert r.residual == 0.0 and r.known
        span = scene.robot.joint_limits[:, 1] - scene.robot.joint_limits[:, 0]
        assert np.all(np.abs(r.q - train.q[i]) < 0.03 * span)


def test_fitted_sightings_located_from_the_fit_neighbours_equal_a_fresh_search(disk):
    """locate_fitted reuses the fit's neighbour lists; a leave-one-out search finds the same
    neighbours, weights and coordinates."""
    _, train, _, irep = disk
    vq = irep.querier
    probes = np.array([0, 5, 17, 400, len(train) - 1])
    fresh = vq.locate_features(vq.features_[probes], exclude=probes)
    reused = vq.locate_fitted(probes)
    np.testing.assert_array_equal(reused[2], fresh[2])
    for a, b in zip(reused[:2] + reused[3:], fresh[:2] + fresh[3:], strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    assert not np.any(reused[2] == probes[:, None])
    with pytest.raises(InputError, match="fitted sightings"):
        vq.locate_fitted([len(train)])


def test_unlike_images_are_flagged_unknown(disk):
    scene, train, _, irep = disk
    empty = scene.background()
    noise = np.random.default_rng(0).integers(0, 256, size=irep.image_shape, dtype=np.uint8)
    for img in (empty, noise):
        r = irep.query(img)
        assert not r.known
        assert r.residual > irep.querier.threshold_
    # ... and the flag is no accident of the threshold: they are far out in the residual tail.
    assert irep.query(noise).residual > 5 * np.quantile(irep.querier.loo_residuals_, 0.99)


def test_query_rejects_images_of_another_shape(disk):
    irep = disk[3]
    with pytest.raises(InputError, match=r"\(64, 64, 3\)"):
        irep.query(np.zeros((32, 32, 3), np.uint8))
    with pytest.raises(InputError, match="uint8"):
        irep.query(np.zeros((64, 64, 3), np.float32))
    with pytest.raises(InputError, match="query_many"):
        irep.query(np.zeros((2, 64, 64, 3), np.uint8))


def test_new_sightings_join_without_refit(disk):
    scene, train, test, irep0 = disk
    # Work on a copy: the fixture is shared.
    irep = discover(train.images[:600], train.q[:600], progress=False, dof=2)
    v_before, n_edges = irep.v.copy(), len(irep.graph.indices)
    weights_before = irep.inverse_map.to_arrays()[1]["layer0.weight"].copy()
    added = irep.add_sightings(test.images[:50], test.q[:50])
    assert irep.n_sightings == 650 and irep.n_fitted == 600
    assert irep.graph.n_nodes == 650 and len(irep.graph.indices) > n_edges
    np.testing.assert_array_equal(irep.v[:600], v_before)  # the manifold was not refitted
    np.testing.assert_array_equal(irep.inverse_map.to_arrays()[1]["layer0.weight"], weights_before)
    assert added.known.all()
    np.testing.assert_allclose(added.weights.sum(axis=1), 1.0)
    # Every new node has edges, to sightings that are its image-space neighbours.
    for i in range(600, 650):
        assert set(added.neighbours[i - 600]) <= set(irep.graph.neighbours(i))
    # The new sightings can be queried: each is found as itself, at the v it was given.
    for i in (0, 10, 49):
        r = irep.query(test.images[i])
        assert r.neighbours[0] == 600 + i
        np.testing.assert_allclose(r.v, added.v[i])
    # The graph stays symmetric.
    g = irep.graph.to_scipy()
    assert abs(g - g.T).max() == 0
    assert irep.masks.shape == (650, 64, 64)


def test_unknown_sightings_are_refused_and_nothing_changes(disk):
    scene, train, _, _ = disk
    irep = discover(train.images[:300], train.q[:300], progress=False, dof=2)
    noise = np.random.default_rng(3).integers(0, 256, size=(2, 64, 64, 3), dtype=np.uint8)
    with pytest.raises(InputError, match="unlike any sighting"):
        irep.add_sightings(noise, train.q[:2])
    assert irep.n_sightings == 300 and irep.graph.n_nodes == 300
    irep.add_sightings(noise, train.q[:2], allow_unknown=True)
    assert irep.n_sightings == 302
    with pytest.raises(InputError, match="joints"):
        irep.add_sightings(train.images[:2], np.zeros((2, 3)))
    with pytest.raises(InputError, match="finite"):
        irep.add_sightings(train.images[:2], np.full((2, 2), np.nan))


@pytest.mark.slow
def test_arm2_held_out_images_give_q():
    scene = demo_scene("arm2", obstacles=False)
    train = sample(scene, N_TRAIN, seed=0, progress=False)
    test = sample(scene, N_TEST, seed=1, progress=False)
    irep = discover(train.images, train.q, progress=False)
    assert irep.dof == 2
    batch = irep.query_many(test.images)
    known = batch.known
    assert known.mean() >= 0.95
    frac = _fraction_of_range(batch.q[known] - test.q[known], scene.robot.joint_limits)
    assert np.all(frac < 0.03), frac


# --------------------------------------------------------------------------------------------
# Visual distinguishability (figure 3).


def _bar_images(theta: np.ndarray, res: int = 32, shift: np.ndarray | None = None) -> np.ndarray:
    """A uniformly coloured bar through the image centre: theta and theta + pi look alike.
    ``shift`` moves the bar's centre sideways, by up to a tenth of the image either way."""
    yy, xx = (np.mgrid[0:res, 0:res] + 0.5) / res - 0.5
    if shift is not None:
        xx = xx[None] - 0.1 * shift[:, None, None]
    d = np.abs(-np.sin(theta)[:, None, None] * xx + np.cos(theta)[:, None, None] * yy)
    along = np.abs(np.cos(theta)[:, None, None] * xx + np.sin(theta)[:, None, None] * yy)
    bar = np.clip(1.5 - d * res / 1.5, 0, 1) * (along < 0.4)
    img = np.empty((len(theta), res, res, 3), np.float32)
    img[:] = (185, 185, 175)
    img = img * (1 - bar[..., None]) + bar[..., None] * np.array([220, 40, 40])
    return np.rint(img).astype(np.uint8)


def test_symmetric_robot_is_reported(tmp_path):
    # Angles over 1.5 turns' worth of half-turns: [0, pi/2) and [pi, 3 pi/2) look alike, and
    # no pair wraps around the full turn.
    theta = np.random.default_rng(0).uniform(0, 1.5 * np.pi, 600)
    images = _bar_images(theta)
    vq = VisualQuery(n_neighbors=8).fit(
        VisualQuery(blur=0.05).preprocess(images), np.zeros((600, 1))
    )
    report = distinguishability(vq.knn_indices_, vq.knn_distances_, theta)
    assert not report.distinguishable and len(report) > 50
    # The look-alikes are half a turn apart (2/3 of the range), as in figure 3.
    dq = np.abs(theta[report.pairs[:, 0]] - theta[report.pairs[:, 1]])
    np.testing.assert_allclose(dq, np.pi, atol=0.15)
    assert np.all(report.q_distance > 0.2) and np.all(np.diff(report.q_distance) <= 0)
    assert "NOT visually distinguishable" in report.summary()
    np.testing.assert_allclose(report.joint_shares, [1.0])
    assert "most in q0 (100%)" in report.summary()
    assert "visual symmetry in bar" in report.summary(["bar"])
    png = plot_pairs(report, images, tmp_path / "pairs.png", q=theta[:, None])
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_look_alikes_name_the_joint_they_differ_in():
    """The symmetric bar slid sideways too: the slide shows, the half-turn does not, so the
    look-alikes differ in the angle alone, and the verdict names it. Said of a joint the
    joint report could not resolve, the verdict blames the camera, not a symmetry."""
    rng = np.random.default_rng(1)
    theta, slide = rng.uniform(0, 1.5 * np.pi, 900), rng.uniform(-1.0, 1.0, 900)
    images = _bar_images(theta, shift=slide)
    q = np.column_stack([slide, theta])
    vq = VisualQuery(n_neighbors=8).fit(
        VisualQuery(blur=0.05).preprocess(images), np.zeros((900, 1))
    )
    report = distinguishability(vq.knn_indices_, vq.knn_distances_, q)
    assert len(report) > 50
    # Ground truth: the look-alikes are half a turn apart in the angle. (A few are not: a
    # horizontal bar slid along itself moves only its ends.)
    pairs = report.pairs
    half_turn = np.abs(np.abs(theta[pairs[:, 0]] - theta[pairs[:, 1]]) - np.pi) < 0.2
    assert half_turn.mean() > 0.98
    span = q.max(0) - q.min(0)
    squared = (((q[pairs[:, 0]] - q[pairs[:, 1]]) / span) ** 2).sum(axis=0)
    np.testing.assert_allclose(report.joint_shares, squared / squared.sum(), rtol=1e-9)
    assert report.joint_shares[1] > 0.95
    names = ["slide", "angle"]
    text = report.summary(names)
    assert "most in angle (" in text and "slide (" not in text
    assert "visual symmetry in angle" in text
    barely = report.summary(names, unresolved=["angle"])
    assert "angle is not resolved" in barely and "symmetry" not in barely
    with pytest.raises(InputError, match="3 joint names for 2 joints"):
        report.summary(["a", "b", "c"])


def test_disk_is_distinguishable(disk, tmp_path):
    irep = disk[3]
    report = irep.check_distinguishability(plot=tmp_path / "pairs.png")
    assert report.distinguishable, report.summary()
    assert report.n_checked >= irep.n_sightings * 5
    assert (tmp_path / "pairs.png").exists()
