"""Fixtures shared by test files: i-representations that take long to discover."""

from __future__ import annotations

import pytest

from vcs.irep import discover
from vcs.world import demo_scene, sample


@pytest.fixture(scope="session")
def arm3():
    """The built-in 3-link arm, its sightings and i-representation (1200 sightings, short map
    training): its last joint moves a third of the arm, which the camera barely resolves."""
    scene = demo_scene("arm3", obstacles=False)
    s = sample(scene, 1200, seed=0, progress=False)
    irep = discover(s.images, s.q, progress=False, max_epochs=60, joint_names=s.joint_names)
    return scene, irep
