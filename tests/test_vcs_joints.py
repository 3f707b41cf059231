"""The VCS holds joints that change few pixels: the graph of command neighbours and the
non-harmonic Isomap coordinates, checked against brute force and ground-truth geometry."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from vcs.irep import DiscoverSettings, discover
from vcs.space.graph import command_neighbours
from vcs.space.harmonics import harmonic_residuals, nonharmonic_axes
from vcs.space.isomap import Isomap


@pytest.mark.parametrize("candidates", [None, 7, 20])
def test_command_neighbours_are_the_nearest_in_features_of_the_nearest_commands(candidates):
    rng = np.random.default_rng(0)
    q = rng.uniform(size=(300, 3))
    features = rng.normal(size=(300, 20)).astype(np.float32)
    got = command_neighbours(features, q, 7, candidates)
    dq = cdist(q, q)
    np.fill_diagonal(dq, np.inf)
    df = cdist(features.astype(np.float64), features.astype(np.float64))
    m = 10 if candidates is None else candidates  # 1.5 k by default
    for i in range(len(q)):
        near = np.argsort(dq[i])[:m]
        want = set(near[np.argsort(df[i, near])[:7]])
        assert set(got.indices[i]) == want
        assert np.all(np.diff(got.distances[i]) >= 0)  # nearest in the features first
        np.testing.assert_allclose(got.distances[i], df[i, got.indices[i]], rtol=1e-12)


def test_command_neighbours_leave_out_the_sample_itself_when_commands_repeat():
    q = np.repeat(np.arange(10.0)[:, None], 3, axis=0)  # every command three times
    features = np.arange(30.0, dtype=np.float32)[:, None]
    got = command_neighbours(features, q, 4)
    assert not np.any(got.indices == np.arange(30)[:, None])


def test_a_harmonic_is_explained_by_the_coordinates_before_it():
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-2.5, 2.5, 2500), rng.uniform(-0.5, 0.5, 2500)
    emb = np.column_stack([x, x**2 - np.mean(x**2), np.cos(np.pi * x), y])
    r = harmonic_residuals(emb)
    assert r[0] == 1.0
    assert r[1] < 0.05 and r[2] < 0.05  # functions of x
    assert r[3] > 0.95  # y is new
    np.testing.assert_array_equal(nonharmonic_axes(emb, 2), [0, 3])


def test_isomap_of_a_wide_cylinder_puts_a_harmonic_first_and_the_axes_find_the_height():
    """A cylinder of circumference 2 pi and height 0.8: Isomap's coordinates are cos and sin
    of the angle, then their third harmonics (classical MDS of arc lengths), then the height.
    The leading three miss the height; the non-harmonic three are angle and height."""
    rng = np.random.default_rng(0)
    theta = rng.uniform(0, 2 * np.pi, 3000)
    height = rng.uniform(0, 0.8, 3000)
    pts = np.column_stack([np.cos(theta), np.sin(theta), height])
    emb = Isomap(n_neighbors=10, n_components=6).fit_transform(pts)

    def best_corr(coords, truth):
        return max(abs(np.corrcoef(c, truth)[0, 1]) for c in coords.T)

    axes = nonharmonic_axes(emb, 3)
    chosen = emb[:, axes]
    assert best_corr(emb[:, :3], height) < 0.2
    assert best_corr(emb[:, :3], np.cos(3 * theta)) > 0.9  # the third coordinate is a harmonic
    assert best_corr(chosen, height) > 0.95
    # The angle's pair (any phase: their eigenvalues are equal) stays.
    assert list(axes[:2]) == [0, 1]


@pytest.fixture(scope="module")
def arm3_settings_pair(arm3):
    """The 3-link arm's sightings discovered with the paper's VCS and with today's."""
    scene, irep = arm3
    paper = discover(
        irep.images, irep.q, progress=False, max_epochs=60, neighbourhoods="images", axes="leading"
    )
    return paper, irep


def test_the_default_vcs_keeps_the_last_joint_of_the_3_link_arm(arm3_settings_pair):
    """Inverse map on its validation split, as a share of each joint's range. The paper's VCS
    folds the last joint away (near chance, 29%); today's holds every joint (1200 sightings,
    60 epochs: at 3000 and full training it reaches 1.6/3.0/4.9%, benches/fidelity.py)."""
    paper, today = arm3_settings_pair
    span = today.q.max(0) - today.q.min(0)
    paper_err = paper.inverse_map.validation_rmse_ / span
    today_err = today.inverse_map.validation_rmse_ / span
    assert paper_err[2] > 0.2
    assert np.all(today_err < [0.05, 0.08, 0.12])
    assert today_err[2] < 0.5 * paper_err[2]


def test_the_default_vcs_keeps_the_scara_wrist():
    """The SCARA under its ceiling camera (1500 sightings, 100 epochs): the paper's VCS
    leaves the wrist near chance (27% of its range); today's holds it (8%; 6.4% at 3000
    sightings, benches/fidelity.py). The quill, seen only as a change of scale from above,
    stays poorly resolved either way (13-26%), which joint_fidelity reports."""
    from vcs.world import demo_scene, sample

    s = sample(demo_scene("scara", obstacles=False), 1500, seed=0, progress=False)
    span = s.q.max(0) - s.q.min(0)
    errors = {
        name: discover(s.images, s.q, progress=False, max_epochs=100, **kw)
        for name, kw in (("paper", dict(neighbourhoods="images", axes="leading")), ("today", {}))
    }
    paper, today = (errors[k].inverse_map.validation_rmse_ / span for k in ("paper", "today"))
    assert errors["today"].dof == 4
    assert paper[3] > 0.2
    assert today[3] < 0.12 and today[3] < 0.5 * paper[3]
    assert np.all(today[:2] < 0.05)
    assert errors["today"].fidelity is not None
    assert "q2" in errors["today"].fidelity.unresolved  # the quill


def test_old_files_keep_the_paper_vcs():
    """Settings read from a file written before these fields keep the graph and coordinates
    that file was built with."""
    stored = DiscoverSettings().to_dict()
    del stored["neighbourhoods"], stored["axes"]
    old = DiscoverSettings.from_dict(stored)
    assert (old.neighbourhoods, old.axes) == ("images", "leading")
    assert (DiscoverSettings().neighbourhoods, DiscoverSettings().axes) == (
        "commands",
        "nonharmonic",
    )
