"""Every joint the camera sees, located within 2% of its range, and a clear word for the joints it
cannot: held-out pictures of the built-in 3-link arm and SCARA against the commands that drew
them."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from vcs.errors import PlanningError, PlanReason
from vcs.irep import discover
from vcs.plan.pictures import PictureRoadmap
from vcs.world import demo_scene, sample

#: The project's fidelity target: RMS error per joint as a share of its sighted range.
TARGET = 0.02


def _shares(predicted: np.ndarray, truth: np.ndarray, span: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean((predicted - truth) ** 2, axis=0)) / span


@functools.lru_cache(maxsize=2)
def _discovered(robot: str):
    scene = demo_scene(robot, obstacles=False)
    sightings = sample(scene, 3000, seed=0, progress=False)
    held_out = sample(scene, 300, seed=1, progress=False)
    irep = discover(sightings.images, sightings.q, progress=False)
    span = sightings.q.max(axis=0) - sightings.q.min(axis=0)
    return irep, irep.query_many(held_out.images), held_out.q, span


@pytest.mark.slow
def test_every_joint_of_the_3_link_arm_within_2_percent():
    irep, located, truth, span = _discovered("arm3")
    query = _shares(located.q, truth, span)
    assert np.all(query < TARGET), query
    assert np.all(irep.inverse_map.validation_rmse_ / span < TARGET)
    # The neighbours alone leave the last joint far off: the picture model placed it.
    assert irep.picture_model is not None
    assert _shares(located.q_local, truth, span)[-1] > 2 * query[-1]
    assert irep.fidelity is not None and irep.fidelity.unresolved == ()


@pytest.mark.slow
def test_the_scara_joints_are_located_or_said_to_be_unresolved():
    """Seen from the ceiling, the SCARA's quill (a vertical slide) changes the picture only by
    perspective: it is not located, and discover says so instead of trusting it. Shoulder,
    elbow and wrist are (the wrist turns the small tool: 1.7-1.9% over three seeds of
    sightings, 2.3% with a picture model half as wide)."""
    irep, located, truth, span = _discovered("scara")
    query = _shares(located.q, truth, span)
    inverse = irep.inverse_map.validation_rmse_ / span
    seen = [0, 1, 3]  # shoulder, elbow, wrist
    assert np.all(query[seen] < TARGET) and np.all(inverse < TARGET), (query, inverse)
    report = irep.fidelity
    assert report is not None
    for joint, share in zip(report.joints, query, strict=True):
        if share > TARGET:  # never a wrong joint without a word
            assert joint.name in report.unresolved, (joint.name, share)
    quill = report.joints[2]
    assert quill.name in report.unresolved and quill.name in report.summary()
    # Image-space neighbours far apart in q differ mostly in the quill: the verdict blames
    # the camera, which cannot tell its values apart, not a symmetry.
    looks = report.distinguishability
    assert int(np.argmax(looks.joint_shares)) == 2 and looks.joint_shares[2] > 0.5
    assert f"{quill.name} is not resolved (the joint report)" in report.summary()


@pytest.mark.slow
def test_plans_start_where_the_pictured_arm_is_or_say_which_joint_they_cannot_place():
    """Pictures of the 3-link arm beside its box: each is located within 2% of every joint,
    or refused naming the joints. Among 200, one draws like another pose 93% of the last
    joint's range away; the held-out error alone would have trusted it."""
    irep, _, _, span = _discovered("arm3")
    scene = demo_scene("arm3")
    senses = PictureRoadmap.offline(irep, scene.render(None, "obstacles")).senses
    poses = np.array(scene.free_poses(np.random.default_rng(5), 200))
    kept, located = [], []
    for pose in poses:
        try:
            q, _ = senses.locate(scene.render(pose, "both"))
        except PlanningError as exc:
            assert exc.reason == PlanReason.NOT_LOCATED
            assert any(name in str(exc) for name in irep.joint_names), str(exc)
            continue
        kept.append(pose)
        located.append(q)
    assert len(kept) >= 190
    assert np.all(_shares(np.array(located), np.array(kept), span) < TARGET)
