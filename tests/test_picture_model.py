"""The picture model: the robot's expected picture at a command, and pictures located through it,
against the commands that drew them."""

import numpy as np
import pytest

from vcs.errors import InputError, NotFittedError
from vcs.maps.picture_model import PictureModel


def _blobs(q: np.ndarray, side: int = 14) -> np.ndarray:
    """A picture of two blurred dots: the first swung round the centre by joint 0, the
    second, smaller and fainter, circling the first by joint 1 (a long link and a short one)."""
    grid = (np.arange(side) + 0.5) / side
    gy, gx = np.meshgrid(grid, grid, indexing="ij")
    elbow = 0.5 + 0.3 * np.stack([np.cos(q[:, 0]), np.sin(q[:, 0])], axis=1)
    tip = elbow + 0.08 * np.stack([np.cos(q[:, 1]), np.sin(q[:, 1])], axis=1)

    def dot(centre: np.ndarray, width: float, brightness: float) -> np.ndarray:
        d2 = (gx[None] - centre[:, 0, None, None]) ** 2 + (gy[None] - centre[:, 1, None, None]) ** 2
        return brightness * np.exp(-d2 / (2 * width**2))

    return (dot(elbow, 0.12, 1.0) + dot(tip, 0.08, 0.8)).reshape(len(q), -1)


@pytest.fixture(scope="module")
def fitted():
    rng = np.random.default_rng(0)
    q = np.column_stack([rng.uniform(-1.5, 1.5, 1200), rng.uniform(-2.0, 2.0, 1200)])
    return PictureModel(random_state=0).fit(q, _blobs(q)), q


def test_locate_finds_the_commands_between_the_sightings(fitted):
    model, q = fitted
    rng = np.random.default_rng(1)
    truth = np.column_stack([rng.uniform(-1.4, 1.4, 200), rng.uniform(-1.9, 1.9, 200)])
    span = q.max(axis=0) - q.min(axis=0)
    # Start as far off as the nearest sightings would leave a query: 5% of each range.
    start = truth + rng.uniform(-0.05, 0.05, truth.shape) * span
    located = model.locate(_blobs(truth), start)
    error = np.sqrt(np.mean((located - truth) ** 2, axis=0)) / span
    assert np.all(error < 0.02), error
    assert np.all(error < np.sqrt(np.mean((start - truth) ** 2, axis=0)) / span / 2)
    # The expected pictures of the located commands are as near as the truth's.
    assert np.mean((model.predict(located) - _blobs(truth)) ** 2) <= 1.5 * np.mean(
        (model.predict(truth) - _blobs(truth)) ** 2
    )


def test_a_held_joint_stays_and_the_other_is_found_with_it(fitted):
    """``fixed={0: value}``: joint 0 is held at its true value exactly while joint 1 is
    searched from a start 3% off in it (and 8% off in joint 0, which the hold corrects):
    joint 1 is found within 1% of its range."""
    model, q = fitted
    rng = np.random.default_rng(2)
    truth = np.column_stack([rng.uniform(-1.2, 1.2, 100), rng.uniform(-1.7, 1.7, 100)])
    span = q.max(axis=0) - q.min(axis=0)
    start = truth + np.array([0.08, 0.03]) * span
    held = np.array(
        [
            model.locate(_blobs(t[None]), s[None], fixed={0: float(t[0])})[0]
            for t, s in zip(truth, start, strict=True)
        ]
    )
    assert np.array_equal(held[:, 0], truth[:, 0])
    free = model.locate(_blobs(truth), start, iterations=0)  # joint 1 as the start left it
    error_held = np.sqrt(np.mean((held[:, 1] - truth[:, 1]) ** 2)) / span[1]
    error_start = np.sqrt(np.mean((free[:, 1] - truth[:, 1]) ** 2)) / span[1]
    assert error_held < 0.01 and error_held < error_start / 3


def test_located_commands_stay_near_the_sighted_range(fitted):
    model, q = fitted
    span = q.max(axis=0) - q.min(axis=0)
    far = np.full((5, 2), 40.0)  # a start far outside every sighting
    located = model.locate(_blobs(q[:5]), far)
    assert np.all(located <= q.max(axis=0) + 0.02 * span + 1e-6)
    assert np.all(located >= q.min(axis=0) - 0.02 * span - 1e-6)


def test_arrays_round_trip_locates_alike(fitted):
    model, q = fitted
    config, arrays = model.to_arrays()
    assert set(arrays) == set(PictureModel.array_shapes(config))
    back = PictureModel.from_arrays(config, arrays)
    pictures, start = _blobs(q[:20]), q[:20] + 0.05
    np.testing.assert_allclose(back.predict(q[:20]), model.predict(q[:20]), atol=1e-6)
    again = back.locate(pictures, start)
    np.testing.assert_allclose(again, model.locate(pictures, start), atol=1e-5)
    del arrays["joint_low"]
    with pytest.raises(InputError, match="joint_low"):
        PictureModel.from_arrays(config, arrays)


def test_bad_input_is_named(fitted):
    model, q = fitted
    with pytest.raises(NotFittedError):
        PictureModel().locate(np.zeros((1, 196)), np.zeros((1, 2)))
    with pytest.raises(InputError, match="features must have shape"):
        model.locate(np.zeros((3, 10)), np.zeros((3, 2)))
    with pytest.raises(InputError, match="start must have shape"):
        model.locate(np.zeros((3, 196)), np.zeros((3, 3)))
    with pytest.raises(InputError, match="q must have shape"):
        PictureModel().fit(np.zeros(10), np.zeros((10, 4)))
    assert model.locate(np.zeros((0, 196)), np.zeros((0, 2))).shape == (0, 2)


def test_a_search_that_misses_is_retried_from_the_alternatives(fitted):
    model, q = fitted
    rng = np.random.default_rng(2)
    truth = np.column_stack([rng.uniform(-1.2, 1.2, 40), rng.uniform(-1.8, 1.8, 40)])
    wrong = truth.copy()
    wrong[:, 0] = -truth[:, 0] - np.sign(truth[:, 0]) * 0.3  # the long link pointing elsewhere
    near = truth + 0.03 * rng.standard_normal(truth.shape)
    pictures = _blobs(truth)
    missed = np.abs(model.locate(pictures, wrong) - truth).max(axis=1)
    assert np.mean(missed > 0.3) > 0.2  # many searches end in the wrong place
    alternatives = np.stack([wrong + 0.5, near], axis=1)
    found = model.locate(pictures, wrong, alternatives=alternatives)
    assert np.abs(found - truth).max() < 0.2  # every search found the right basin
    with pytest.raises(InputError, match="alternatives must have shape"):
        model.locate(pictures, wrong, alternatives=near)


def _propeller(q: np.ndarray, side: int = 14) -> np.ndarray:
    """Two equal dots on a bar turned about the centre by the one joint: turned by pi, the
    bar draws the same picture, as a symmetric link does."""
    grid = (np.arange(side) + 0.5) / side
    gy, gx = np.meshgrid(grid, grid, indexing="ij")
    out = np.zeros((len(q), side, side))
    for sign in (1.0, -1.0):
        centre = 0.5 + sign * 0.3 * np.stack([np.cos(q[:, 0]), np.sin(q[:, 0])], axis=1)
        d2 = (gx[None] - centre[:, 0, None, None]) ** 2 + (gy[None] - centre[:, 1, None, None]) ** 2
        out += np.exp(-d2 / (2 * 0.1**2))
    return out.reshape(len(q), -1)


def test_a_pose_its_look_alike_draws_as_well_is_as_uncertain_as_they_are_apart():
    rng = np.random.default_rng(2)
    q = rng.uniform(0.0, 2 * np.pi, (1200, 1))
    model = PictureModel(random_state=0).fit(q, _propeller(q))
    truth = rng.uniform(0.5, np.pi - 0.5, (20, 1))  # each has its look-alike at + pi inside
    pictures = _propeller(truth)
    located = model.locate(pictures, truth + 0.05)
    assert np.all(np.abs(located - truth) < 0.05)
    near = truth[:, None, :] + rng.uniform(-0.1, 0.1, (20, 4, 1))
    # Starts that all come back to the pose: nothing else draws the picture.
    assert np.all(model.ambiguity(pictures, located, near) < 0.05)
    # A start by the look-alike ends there, fitting as well: the answer is pi uncertain.
    with_twin = np.concatenate([near, truth[:, None, :] + np.pi], axis=1)
    apart = model.ambiguity(pictures, located, with_twin)
    np.testing.assert_allclose(apart, np.pi, atol=0.1)
    with pytest.raises(InputError, match="alternatives"):
        model.ambiguity(pictures, located, near[:, :, :0])


def test_misfit_is_about_one_for_pictures_like_the_sightings(fitted):
    """The model's distance from a picture at its own command, in held-out units: about 1
    for new pictures of the same robot, and far above :data:`MISFIT` at a command a third of
    a range away."""
    from vcs.maps.picture_model import MISFIT

    model, q = fitted
    rng = np.random.default_rng(4)
    truth = np.column_stack([rng.uniform(-1.4, 1.4, 200), rng.uniform(-1.9, 1.9, 200)])
    span = q.max(axis=0) - q.min(axis=0)
    at_truth = model.misfit(_blobs(truth), truth)
    assert 0.3 < np.median(at_truth) < 3 and np.mean(at_truth > MISFIT) < 0.05
    off = np.clip(truth + np.array([0.33, 0.0]) * span, q.min(axis=0), q.max(axis=0))
    assert np.median(model.misfit(_blobs(truth), off)) > 10 * MISFIT
