"""Joints that turn full circles: found from the commands and the pictures, compared the
shorter way round, located across the seam, and kept in files."""

from __future__ import annotations

import numpy as np
import pytest
import synthetic_robots as sr

from vcs._joints import JointPeriods
from vcs.app.cli import _periods_option
from vcs.errors import FileFormatError, InputError
from vcs.irep import discover, refit
from vcs.irep.representation import IRepresentation
from vcs.maps.distinguishability import distinguishability
from vcs.maps.picture_model import PictureModel
from vcs.maps.turns import full_turns, joint_periods
from vcs.sense.features import preprocess_images
from vcs.space.graph import exact_neighbours

TURN = 2 * np.pi


def _uint8(images: np.ndarray) -> np.ndarray:
    return np.round(np.clip(images, 0, 1) * 255).astype(np.uint8)


def _image_neighbours(images: np.ndarray, k: int = 10) -> np.ndarray:
    return exact_neighbours(preprocess_images(_uint8(images), 0.08), k).indices


# -- the arithmetic, against brute force ------------------------------------------------------


def test_difference_is_the_shortest_of_every_whole_turn_apart():
    rng = np.random.default_rng(0)
    periods = JointPeriods.of([0.0, TURN, 360.0], np.zeros((1, 3)))
    a = rng.uniform(-10, 10, (200, 3)) * [1, 1, 60]
    b = rng.uniform(-10, 10, (200, 3)) * [1, 1, 60]
    d = periods.difference(a, b)
    np.testing.assert_array_equal(d[:, 0], a[:, 0] - b[:, 0])  # a plain joint: as numbers
    for j, p in ((1, TURN), (2, 360.0)):
        shifts = a[:, j, None] - b[:, j, None] + p * np.arange(-5, 6)[None]
        brute = shifts[np.arange(200), np.argmin(np.abs(shifts), axis=1)]
        np.testing.assert_allclose(d[:, j], brute, atol=1e-9)


def test_mean_across_the_seam_is_the_mean_of_the_turned_cluster():
    rng = np.random.default_rng(1)
    periods = JointPeriods.of([TURN], np.array([[-np.pi], [np.pi]]))
    # Clusters of 8 commands within 0.3 rad of the seam, on both of its sides as numbers.
    centre = np.pi + rng.uniform(-0.2, 0.2, 50)
    q = centre[:, None] + rng.uniform(-0.3, 0.3, (50, 8))
    w = rng.dirichlet(np.ones(8), 50)
    as_sighted = np.mod(q + np.pi, TURN) - np.pi  # in [-pi, pi): split by the seam
    got = periods.mean(w, as_sighted[:, :, None])[:, 0]
    # Reference: the same cluster away from any seam, averaged as numbers.
    want = np.mod(np.einsum("nk,nk->n", w, q) + np.pi, TURN) - np.pi
    np.testing.assert_allclose(periods.difference(got, want), 0.0, atol=1e-9)
    assert np.all((got >= -np.pi) & (got < np.pi))
    # Averaged as numbers, they land about half a turn away: what the seam used to do.
    assert np.median(np.abs(np.einsum("nk,nk->n", w, as_sighted) - want)) > 1.0


def test_encode_decode_round_trip_and_wrap_into_the_sighted_turn():
    q = np.array([[0.3, 0.0, 350.0], [-1.0, 7.0, -20.0]])
    periods = JointPeriods.of([0.0, TURN, 360.0], np.array([[0, -np.pi, 0], [0, np.pi, 359]]))
    enc = periods.encode(q)
    assert enc.shape == (2, 5) and periods.n_encoded == 5
    # The period over 2 pi is the circle's radius: a small move keeps its length.
    np.testing.assert_allclose(np.hypot(enc[:, 2], enc[:, 4]), 360 / TURN)
    back = periods.decode(enc)
    np.testing.assert_allclose(periods.difference(back, q), 0.0, atol=1e-9)
    np.testing.assert_allclose(back, [[0.3, 0.0, 350.0], [-1.0, 7.0 - TURN, 340.0]], atol=1e-9)
    none = JointPeriods.none(3)
    assert none.encode(q) is not None and np.array_equal(none.decode(none.encode(q)), q)


# -- found from the commands and the pictures -------------------------------------------------


@pytest.mark.parametrize(
    "robot, want",
    [
        (lambda: sr.rigid_body(1500, 48, seed=3), [0, 0, TURN]),
        (lambda: sr.planar_arm(1500, 2, 48, seed=3, joint_range=180), [TURN, TURN]),
        (
            lambda: sr.planar_arm(
                1500,
                2,
                56,
                seed=21,
                lengths=[0.22, 0.16],
                widths=[0.06, 0.035],
                joint_range=[180, 120],
                colours=[(0.2, 0.6, 0.2), (0.9, 0.4, 0.1)],
            ),
            [TURN, 0],
        ),
        # stops at +-175 degrees: the babbling never fills the gap at the seam
        (lambda: sr.rigid_body(1500, 48, seed=3, rotation_range=175), [0, 0, 0]),
        (lambda: sr.planar_arm(1500, 3, 48, seed=3), [0, 0, 0]),
    ],
    ids=["rigid body", "arm2 no stops", "arm2 base without stops", "rigid body +-175", "arm3"],
)
def test_full_turns_are_found_where_the_commands_and_pictures_close(robot, want):
    images, q = robot()
    nbrs = _image_neighbours(images)
    np.testing.assert_allclose(full_turns(q, nbrs), want)
    in_degrees = np.where(np.asarray(want) > 0, 360.0, 0.0)
    np.testing.assert_allclose(full_turns(np.rad2deg(q), nbrs), in_degrees)


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_full_turns_from_800_sightings(seed):
    """Fewer sightings: each end's neighbours are fewer, and the count is noisier."""
    for stops, want in ((180, TURN), (175, 0.0), (170, 0.0)):
        images, q = sr.rigid_body(800, 48, seed=seed, rotation_range=stops)
        assert full_turns(q, _image_neighbours(images))[2] == want, stops


def test_a_prismatic_joint_whose_range_measures_a_turn_is_not_one():
    images, q = sr.telescoping_arm(1500, 48, seed=4)
    q = q.copy()
    q[:, 1] = (q[:, 1] - q[:, 1].min()) / np.ptp(q[:, 1]) * TURN * (1 - 1e-4)  # a turn long
    assert full_turns(q, _image_neighbours(images))[1] == 0.0


def test_periods_given_by_name_or_per_joint_and_refused_when_wrong():
    q = np.zeros((4, 2))
    names = ("a", "b")
    assert list(joint_periods({"b": 360.0}, q, names).periods) == [0.0, 360.0]
    assert list(joint_periods([TURN, 0.0], q, names).periods) == [TURN, 0.0]
    assert not joint_periods(None, q, names).any
    with pytest.raises(InputError, match="unknown joints"):
        joint_periods({"c": 1.0}, q, names)
    with pytest.raises(InputError, match="positive finite"):
        joint_periods({"a": -1.0}, q, names)
    with pytest.raises(InputError, match="2 joints"):
        joint_periods([1.0], q, names)
    with pytest.raises(InputError, match="image neighbours"):
        joint_periods("auto", q, names)
    assert _periods_option("wrist=6.5, base=360") == {"wrist": 6.5, "base": 360.0}
    assert _periods_option("none") is None and _periods_option("auto") == "auto"
    with pytest.raises(InputError, match="NAME=PERIOD"):
        _periods_option("wrist")


def test_look_alikes_across_the_seam_are_not_reported():
    images, q = sr.rigid_body(1500, 48, seed=3)
    nb = exact_neighbours(preprocess_images(_uint8(images), 0.08), 10)
    as_numbers = distinguishability(nb.indices, nb.distances, q)
    turned = distinguishability(
        nb.indices, nb.distances, q, periods=JointPeriods.of([0, 0, TURN], q)
    )
    kept = {tuple(p) for p in turned.pairs}
    dropped = [p for p in map(tuple, as_numbers.pairs) if p not in kept]
    assert kept <= {tuple(p) for p in as_numbers.pairs}
    assert len(dropped) >= 10  # the seam's pairs, a turn apart as numbers ...
    seam = [abs(q[a, 2] - q[b, 2]) > np.pi for a, b in dropped]
    assert all(seam)  # ... and only they


# -- located across the seam -------------------------------------------------------------------


@pytest.fixture(scope="module")
def spinning():
    """A rigid body spinning without stops: 2000 sightings and 300 held-out pictures."""
    images, q = sr.rigid_body(2300, 48, seed=12)
    return _uint8(images), q


@pytest.fixture(scope="module")
def spinning_irep(spinning):
    images, q = spinning
    return discover(images[:2000], q[:2000], progress=False, picture_model="always")


def test_a_spinning_body_is_located_within_2_percent_on_every_joint(spinning, spinning_irep):
    images, q = spinning
    irep = spinning_irep
    assert irep.picture_model.map_.n_epochs_ == irep.settings.picture_epochs == 300
    np.testing.assert_allclose(irep.periods.periods, [0, 0, TURN])
    span = np.ptp(q[:2000], axis=0)
    found = irep.query_many(images[2000:])
    err = np.sqrt(np.mean((irep.periods.difference(found.q, q[2000:]) / span) ** 2, axis=0))
    assert np.all(err < 0.02), err
    local = irep.periods.difference(found.q_local, q[2000:]) / span
    assert np.sqrt(np.mean(local**2, axis=0))[2] < 0.02
    assert all(j.resolved for j in irep.fidelity.joints)
    assert np.all((found.q[:, 2] >= q[:2000, 2].min()) & (found.q[:, 2] < q[:2000, 2].min() + TURN))


def test_without_periods_the_seam_puts_pictures_half_a_turn_away(spinning):
    images, q = spinning
    irep = discover(images[:2000], q[:2000], progress=False, periods=None, picture_model="never")
    found = irep.query_many(images[2000:])
    worst = np.max(np.abs(found.q_local[:, 2] - q[2000:, 2])) / TURN
    assert worst > 0.25  # the bug periods fix: neighbours from both sides averaged
    assert not irep.fidelity.joints[2].resolved


def test_the_picture_model_searches_across_the_seam(spinning, spinning_irep):
    images, q = spinning
    model = spinning_irep.picture_model
    feats = spinning_irep.querier.preprocess(images[2000:])
    near_seam = np.flatnonzero(np.abs(q[2000:, 2]) > np.pi - 0.15)
    assert near_seam.size >= 5
    start = q[2000:][near_seam].copy()
    start[:, 2] = -start[:, 2]  # the same offset, on the seam's other side
    found = model.locate(feats[near_seam], start)
    miss = spinning_irep.periods.difference(found, q[2000:][near_seam])[:, 2]
    assert np.max(np.abs(miss)) < 0.02 * TURN
    plain = PictureModel(max_epochs=1).fit(q[:50], feats[:50])
    assert not plain.periods_.any


def test_commands_counting_whole_turns_are_kept_within_one_when_periods_are_given(spinning):
    images, q = spinning
    counted = q.copy()
    turns = np.random.default_rng(3).integers(-3, 4, size=len(q))
    counted[:, 2] += TURN * turns  # an encoder that counts turns: the same poses
    irep = discover(
        images[:2000], counted[:2000], progress=False, picture_model="never", periods=[0, 0, TURN]
    )
    assert np.ptp(irep.q[:, 2]) < TURN
    np.testing.assert_allclose(irep.periods.difference(irep.q, counted[:2000]), 0.0, atol=1e-9)
    found = irep.query_many(images[2000:])
    err = irep.periods.difference(found.q, counted[2000:]) / np.ptp(irep.q, axis=0)
    assert np.all(np.sqrt(np.mean(err**2, axis=0)) < 0.02)
    # Left to find them, discover does not: the commands span seven turns, not one.
    assert not discover(
        images[:600], counted[:600], progress=False, dof=3, max_epochs=1, picture_model="never"
    ).periods.any


def test_periods_survive_the_file_and_old_files_wrap_nothing(spinning_irep, tmp_path):
    path = spinning_irep.save(tmp_path / "spin.vcs")
    back = IRepresentation.load(path)
    np.testing.assert_array_equal(back.periods.periods, spinning_irep.periods.periods)
    np.testing.assert_array_equal(back.picture_model.periods_.periods, [0, 0, TURN])
    probe = spinning_irep.images[:20]
    np.testing.assert_allclose(back.query_many(probe).q, spinning_irep.query_many(probe).q)


def test_periods_change_nothing_where_no_joint_turns():
    images, q = sr.planar_arm(900, 2, 40, seed=2)
    images = _uint8(images)
    auto = discover(images, q, progress=False, max_epochs=20, picture_model="never")
    none = discover(images, q, progress=False, max_epochs=20, picture_model="never", periods=None)
    assert not auto.periods.any
    np.testing.assert_array_equal(auto.v, none.v)
    np.testing.assert_array_equal(auto.query_many(images[:30]).q, none.query_many(images[:30]).q)
    # refit keeps a representation's periods unless told otherwise
    told = refit(auto, progress=False, periods={"q1": TURN})
    assert list(told.periods.periods) == [0.0, TURN]
    assert list(refit(told, progress=False).periods.periods) == [0.0, TURN]
    # sightings added later are kept within the turn too
    told.add_sightings(images[:5], q[:5] + [0.0, 3 * TURN], allow_unknown=True)
    np.testing.assert_allclose(told.q[-5:], told.periods.wrap(q[:5]))
    assert np.ptp(told.q[:, 1]) < TURN


def test_a_file_with_bad_periods_is_refused(spinning_irep, tmp_path):
    from test_irep import _header, _members, _with_header, _write

    path = spinning_irep.save(tmp_path / "spin.vcs")
    members = _members(path)
    for bad in ([1.0], [0, 0, -1.0], "turn"):
        header = _header(members)
        header["joint_periods"] = bad
        _write(path, _with_header(members, header))
        with pytest.raises(FileFormatError, match="joint_periods"):
            IRepresentation.load(path)
    header = _header(members)
    header["joint_periods"] = [0, 0, 0]  # the picture model reads cosine and sine
    _write(path, _with_header(members, header))
    with pytest.raises(FileFormatError, match="picture model"):
        IRepresentation.load(path)
