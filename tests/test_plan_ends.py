"""Starts and goals given partly as pictures and partly as commands, and joints a picture
cannot place found by looking (vcs.plan.pictures), against the simulator's ground truth.

The built-in 3-link arm's last joint moves a third of the arm: its pictures' nearest
sightings do not agree on it (the joint report calls it unresolved).
"""

from __future__ import annotations

import numpy as np
import pytest

import vcs
from vcs.errors import PlanReason
from vcs.plan.pictures import PictureRoadmap
from vcs.world import demo_scene, obstacle_pictures


@pytest.fixture(scope="module")
def arm(arm3):
    _, irep = arm3
    room = demo_scene("arm3")
    span = np.ptp(irep.q, axis=0)
    poses = np.array(room.free_poses(np.random.default_rng(11), 40))
    # Poses whose picture leaves a joint uncertain: the ones a joint must be given or looked
    # for.
    offline = PictureRoadmap.offline(irep, obstacle_pictures(room))
    vague = []
    for pose in poses:
        located = offline.locate(room.observe(pose, "both"))
        if np.any(located.spread / span > offline.senses.locate_tolerance):
            vague.append(pose)
    assert len(vague) >= 8, len(vague)
    return irep, room, span, offline, np.array(vague)


def test_offline_a_vague_picture_is_refused_naming_the_joint_to_give(arm):
    irep, room, _, offline, vague = arm
    with pytest.raises(vcs.PlanningError) as err:
        offline.senses.locate(room.observe(vague[0], "both"))
    assert err.value.reason is PlanReason.NOT_LOCATED
    assert "--goal-q-joint NAME=VALUE" in str(err.value)
    assert any(f"Give {name}" in str(err.value) for name in irep.joint_names)


def test_a_joint_given_as_a_command_beside_the_picture_places_the_pose(arm):
    """The picture places the joints it can; the uncertain ones given as commands are taken
    as given, and the pose is then trusted: within 2% of every joint's range."""
    irep, room, span, offline, vague = arm
    placed = 0
    for pose in vague:
        located = offline.locate(room.observe(pose, "both"))
        uncertain = np.flatnonzero(located.spread / span > offline.senses.locate_tolerance)
        given = {int(j): float(pose[j]) for j in uncertain}
        try:
            q, _ = offline.senses.locate(room.observe(pose, "both"), given=given)
        except vcs.PlanningError:
            continue
        placed += 1
        for j, value in given.items():
            assert q[j] == value
        assert np.all(np.abs(q - pose) / span < 0.02), (q, pose)
    assert placed >= 0.8 * len(vague)


def test_with_the_robot_at_hand_a_vague_joint_is_found_by_looking(arm):
    """The robot moves to commands about the located pose and the camera's pictures are
    compared with the goal's: every vague pose is then located within 2% of each joint's
    range, where the picture alone left a joint beyond it."""
    irep, room, span, _, vague = arm
    at_hand = PictureRoadmap(
        irep, obstacle_pictures(room), observe=lambda q: room.observe(q, "both")
    )
    errors = []
    for pose in vague:
        q, _ = at_hand.senses.locate(room.observe(pose, "both"))
        errors.append(np.abs(q - pose) / span)
    errors = np.array(errors)
    assert np.all(errors < 0.02), errors.max(axis=0)


def test_a_plan_to_a_goal_given_as_a_picture_and_a_joint(arm):
    """``PictureRoadmap.plan(start, goal_picture, goal_q={name: value})``: the path ends at
    the given joint's value and within 2% of the others, and is collision-free by the
    simulator's test."""
    irep, room, span, offline, vague = arm
    at_hand = PictureRoadmap(
        irep, obstacle_pictures(room), observe=lambda q: room.observe(q, "both")
    )
    start = np.array(room.free_poses(np.random.default_rng(2), 1)[0])
    last = irep.joint_names[-1]
    for goal in vague[:4]:
        try:
            path = at_hand.plan(start, room.observe(goal, "both"), goal_q={last: float(goal[-1])})
        except vcs.PlanningError as exc:
            assert exc.reason is not PlanReason.NOT_LOCATED, str(exc)
            continue
        assert path.q[-1, -1] == pytest.approx(goal[-1])
        assert np.all(np.abs(path.q[-1] - goal) / span < 0.02)
        dense = np.concatenate(
            [np.linspace(a, b, 10) for a, b in zip(path.q, path.q[1:], strict=False)]
        )
        assert not any(room.collides(x) for x in dense)
    with pytest.raises(vcs.InputError, match="not joints of this i-representation"):
        at_hand.plan(start, room.observe(vague[0], "both"), goal_q={"elbow?": 0.1})
    with pytest.raises(vcs.InputError, match="is commands already"):
        at_hand.plan(start, vague[0], goal_q={last: 0.1})


def test_looking_cannot_place_a_joint_that_does_not_change_the_picture():
    """The disk robot with a third commanded joint that moves nothing in view: looking
    changes no picture along it, so it stays uncertain and the plan is refused, naming it."""
    from vcs.irep import discover
    from vcs.world import sample

    empty = demo_scene("disk", obstacles=False)
    s = sample(empty, 600, seed=0, progress=False)
    rng = np.random.default_rng(0)
    q3 = np.column_stack([s.q, rng.uniform(0.0, 1.0, len(s.q))])
    irep = discover(s.images, q3, progress=False, max_epochs=60, dof=2)
    room = demo_scene("disk")
    at_hand = PictureRoadmap(
        irep, obstacle_pictures(room), observe=lambda q: room.observe(q[:2], "both")
    )
    picture = room.observe(np.array([0.2, 0.25]), "both")
    with pytest.raises(vcs.PlanningError) as err:
        at_hand.senses.locate(picture)
    assert err.value.reason is PlanReason.NOT_LOCATED and "Give q2 as commands" in str(err.value)
    q, _ = at_hand.senses.locate(picture, given={2: 0.5})
    assert q[2] == 0.5 and np.all(np.abs(q[:2] - [0.2, 0.25]) < 0.02 * np.ptp(s.q, axis=0))
