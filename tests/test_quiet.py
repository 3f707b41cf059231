"""The floor's noise taken out of pictures before they become features (vcs.sense.quiet).

The references are the renders: a quieted picture's floor is compared with the empty
workspace, its robot with the noise-free render's silhouette, the located poses with the
poses the pictures were rendered at.
"""

from __future__ import annotations

import copy
import dataclasses
import warnings

import cv2
import numpy as np
import pytest

import vcs
from vcs.sense.quiet import quiet_floor
from vcs.world import Imaging, demo_scene, sample


def _taken(scene, q: np.ndarray, noise: float, imaging: Imaging | None = None) -> np.ndarray:
    seen = copy.copy(scene if imaging is None else scene.seen_with(imaging))
    seen.noise_std = noise
    rng = np.random.default_rng(7)
    return np.stack([seen.observe(x, "robot", rng) for x in q])


def _truth(scene, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where the robot is (its render differs from the floor by more than 20 grey levels) and
    the floor at least ``reach`` pixels from anything the render shows."""
    bg = scene.background().astype(np.int16)
    renders = np.stack([scene.observe(x) for x in q]).astype(np.int16)
    robot = np.abs(renders - bg).max(axis=3) > 20
    anything = (np.abs(renders - bg).max(axis=3) > 0).astype(np.uint8)
    far = np.stack([~cv2.dilate(a, np.ones((9, 9), np.uint8)).astype(bool) for a in anything])
    return robot, far


@pytest.mark.parametrize("texture", [0.0, 12.0])
def test_a_render_passes_unchanged(texture):
    scene = demo_scene("arm3", obstacles=False, floor_texture=texture)
    q = scene.robot.sample_q(np.random.default_rng(0), 8)
    pictures = np.stack([scene.observe(x) for x in q])
    quieted, kept = quiet_floor(pictures, scene.background())
    assert kept is None and quieted is pictures


@pytest.mark.parametrize("texture", [0.0, 12.0])
def test_the_floor_becomes_the_background_and_the_robot_stays(texture):
    scene = demo_scene("arm3", obstacles=False, floor_texture=texture)
    q = scene.robot.sample_q(np.random.default_rng(0), 32)
    noisy = _taken(scene, q, 5.0)
    quieted, kept = quiet_floor(noisy, scene.background())
    assert kept is not None
    robot, far = _truth(scene, q)
    bg = scene.background()
    floor_quiet = np.all(quieted == bg, axis=3)[far].mean()
    assert floor_quiet > 0.99, floor_quiet
    # Every robot pixel keeps its picture's value, noise and all.
    assert kept[robot].all()
    assert np.array_equal(quieted[kept], noisy[kept])


def test_a_jpeg_of_a_noisy_picture_keeps_its_floor_quiet():
    # A JPEG's noise comes in blocks the blur does not thin as it thins white noise: the
    # threshold is read on the picture's own floor.
    scene = demo_scene("arm3", obstacles=False)
    q = scene.robot.sample_q(np.random.default_rng(0), 32)
    taken = _taken(scene, q, 5.0, Imaging(jpeg_quality=70))
    robot, far = _truth(scene, q)
    never = ~np.stack([scene.robot_mask(x) for x in q]).any(axis=0)
    _, kept = quiet_floor(taken, scene.background(), never)
    assert kept is not None
    assert kept[far].mean() < 0.02, kept[far].mean()
    assert kept[robot].mean() > 0.995


def test_noisy_sightings_locate_every_joint_of_the_three_link_arm():
    # The target for noise 5: without the floor quieted, the third joint was located
    # to 9.6% of its range (0.8% clean); the floor's noise had buried the third link.
    scene = demo_scene("arm3", obstacles=False)
    noisy = copy.copy(scene)
    noisy.noise_std = 5.0
    s = sample(noisy, 2000, seed=0, progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        irep = vcs.discover(s.images, s.q, progress=False)
    assert irep.dof == 3
    test_q = scene.robot.sample_q(np.random.default_rng(1), 150)
    res = irep.query_many(_taken(scene, test_q, 5.0))
    assert res.known.mean() >= 0.95
    err = 100 * np.sqrt(np.mean((res.q - test_q) ** 2, axis=0)) / np.ptp(s.q, axis=0)
    assert np.all(err < 2.0), err


def test_files_fitted_before_the_quiet_floor_query_as_they_were_fitted():
    # A file's features were made without quieting: its later pictures must be too.
    assert vcs.DiscoverSettings().quiet_floor is True
    assert vcs.DiscoverSettings.from_dict({}).quiet_floor is False
    stored = dataclasses.asdict(vcs.DiscoverSettings())
    assert vcs.DiscoverSettings.from_dict(stored).quiet_floor is True
    with pytest.raises(vcs.InputError, match="quiet_floor"):
        vcs.DiscoverSettings(quiet_floor="yes")  # type: ignore[arg-type]


def test_a_floor_lit_otherwise_than_the_background_is_left_as_taken():
    # Sightings taken as given under drifting light: no pixel is the background within its
    # noise, so none may be set to it (patches of a darker floor set back to the background
    # would be features no pose makes).
    scene = demo_scene("arm3", obstacles=False)
    q = scene.robot.sample_q(np.random.default_rng(0), 8)
    darker = _taken(scene, q, 5.0, Imaging(exposure=0.8))
    quieted, kept = quiet_floor(darker, scene.background())
    assert kept is None and quieted is darker
