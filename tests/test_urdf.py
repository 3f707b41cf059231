"""URDF robots through pybullet: the scene's pictures, masks and ground truth against pybullet's
own queries and forward kinematics, and the whole pipeline on a Franka Panda."""

from __future__ import annotations

import pickle
import sys

import numpy as np
import pytest

pytest.importorskip("pybullet")

import vcs  # noqa: E402
from vcs.plan.pictures import PictureRoadmap  # noqa: E402
from vcs.world import (  # noqa: E402
    BaseRobot,
    BaseScene,
    Box,
    PinholeCamera,
    demo_scene,
    obstacle_pictures,
    sample,
)
from vcs.world.planar import BASE_COLOUR  # noqa: E402
from vcs.world.urdf import Contacts, UrdfScene, framing_camera  # noqa: E402

PANDA = "franka_panda/panda.urdf"
# Shoulder and elbow of the Panda, moving in the plane the default camera (looking along +y)
# sees; the ranges keep the arm in front of its base.
TWO = {"panda_joint2": (-0.3, 1.1), "panda_joint4": (-2.4, -0.9)}
BOX = Box(center=(0.6, 0.0), size=(0.16, 0.3), height=0.3, colour=(90, 60, 30))


@pytest.fixture(scope="module")
def empty():
    return UrdfScene(PANDA, list(TWO), limits=TWO, paint_links=True, resolution=(40, 40))


@pytest.fixture(scope="module")
def boxed(empty):
    # The same camera as the empty scene's: the view must not change with the obstacles.
    return UrdfScene(
        PANDA, list(TWO), limits=TWO, paint_links=True, obstacles=[BOX], cameras=empty.cameras
    )


def _hand(scene, q):
    """World position of the Panda's hand at ``q``, by pybullet's forward kinematics."""
    scene.robot.set_pose(q)
    hand = next(j.index for j in scene.robot.joints if j.link == "panda_hand")
    return np.array(scene.session.call("getLinkState", scene.robot.body, hand)[4])


def test_the_scene_offers_the_scene_interface(empty):
    assert isinstance(empty, BaseScene) and isinstance(empty.robot, BaseRobot)
    robot = empty.robot
    assert robot.joint_names == tuple(TWO) and robot.n_dof == 2
    np.testing.assert_array_equal(robot.joint_limits, list(TWO.values()))
    q = robot.sample_q(np.random.default_rng(0), 50)
    assert q.shape == (50, 2) and q.dtype == np.float64
    assert np.all((q >= robot.joint_limits[:, 0]) & (q <= robot.joint_limits[:, 1]))
    # Held joints: the others at zero where their limits allow it (joint 4's stop short of
    # zero would not matter here: it is moved).
    assert robot.held["panda_joint1"] == 0.0 and "panda_joint2" not in robot.held
    with pytest.raises(vcs.InputError, match="panda_joint4"):
        empty.observe([0.0, 0.5])
    with pytest.raises(vcs.InputError, match="no joint 'elbow'"):
        UrdfScene(PANDA, ["elbow"])
    with pytest.raises(vcs.InputError, match="leaves the URDF"):
        UrdfScene(PANDA, ["panda_joint4"], limits=[(-1.0, 1.0)])


def test_pictures_and_masks_have_the_scene_layout(empty, boxed):
    q = np.array([0.4, -1.6])
    for scene in (empty, boxed):
        for what in ("robot", "obstacles", "both", "empty"):
            img = scene.render(None if what in ("obstacles", "empty") else q, what)
            assert img.shape == scene.image_shape == (40, 40, 3) and img.dtype == np.uint8
        mask = scene.robot_mask(q)
        assert mask.shape == (40, 40) and mask.dtype == bool
    bg = boxed.background()
    np.testing.assert_array_equal(bg, empty.background())
    robot, obstacles = boxed.render(q, "robot"), boxed.render(None, "obstacles")
    changed = lambda img: np.any(img != bg, axis=-1)  # noqa: E731
    # Pixels that change with the robot are the robot's; the mask is pybullet's segmentation.
    assert changed(robot).sum() > 40
    assert not (changed(robot) & ~boxed.robot_mask(q)).any()
    # The box's pixels lie between its two masks: those it half covers and those it touches.
    assert boxed.obstacle_mask(conservative=False).sum() > 10
    assert not (boxed.obstacle_mask(conservative=False) & ~changed(obstacles)).any()
    assert not (changed(obstacles) & ~boxed.obstacle_mask()).any()
    # Sensor noise as for the built-in scenes (measured off the white sky, where it clips).
    noisy = UrdfScene(
        PANDA, list(TWO), limits=TWO, cameras=empty.cameras, noise_std=5.0, paint_links=True
    )
    clean = empty.render(q).astype(float)
    residual = noisy.observe(q, rng=np.random.default_rng(0)).astype(float) - clean
    inside = (clean > 30) & (clean < 225)
    assert 4.5 < residual[inside].std() < 5.5 and abs(residual[inside].mean()) < 0.5


def test_several_cameras_stack_their_pictures(empty):
    front = framing_camera(
        np.array([[-0.5, -0.5, 0.0], [1.0, 0.5, 1.2]]),
        direction=(1.0, 0.0, 0.0),
        resolution=(40, 40),
        name="front",
    )
    scene = UrdfScene(PANDA, list(TWO), limits=TWO, cameras=[empty.cameras[0], front])
    q = np.array([0.4, -1.6])
    assert scene.render(q).shape == scene.image_shape == (2, 40, 40, 3)
    assert scene.robot_mask(q).shape == (2, 40, 40)
    assert scene.camera_names == ("side", "front")
    with pytest.raises(vcs.InputError, match="PinholeCamera"):
        UrdfScene(PANDA, list(TWO), limits=TWO, cameras=[vcs.world.OrthographicCamera()])


def test_the_camera_projects_links_where_pybullet_draws_them(empty):
    # vcs's pinhole model and pybullet's matrices agree: the hand's origin projects into the
    # robot's silhouette, and a mask of the hand alone lies around that point.
    cam = empty.cameras[0]
    for q in empty.robot.sample_q(np.random.default_rng(3), 5):
        u, v = cam.project(_hand(empty, q)[None])[0]
        mask = empty.robot_mask(q)
        i, j = int(round(v)), int(round(u))
        assert mask[max(i - 1, 0) : i + 2, max(j - 1, 0) : j + 2].any(), (q, u, v)


def test_collides_agrees_with_forward_kinematics(empty):
    rng = np.random.default_rng(4)
    q = empty.robot.sample_q(rng, 1)[0]
    hand = _hand(empty, q)
    # A small box around the hand collides; the same box a metre behind the base does not.
    on_hand = Box(center=(hand[0], hand[1]), size=(0.1, 0.1), height=hand[2] + 0.05)
    behind = Box(center=(-1.0, 0.0), size=(0.1, 0.1), height=0.3)
    hit = UrdfScene(PANDA, list(TWO), limits=TWO, obstacles=[on_hand], cameras=empty.cameras)
    miss = UrdfScene(PANDA, list(TWO), limits=TWO, obstacles=[behind], cameras=empty.cameras)
    assert hit.collides(q) and hit.contacts(q).obstacle
    assert not miss.collides(q)
    # A robot bolted to the ground does not collide with it; its hand pushed into it does.
    assert not empty.collides(q) and not empty.contacts(q).ground
    # The upper arm held out forward, the elbow bending the forearm down into the floor and
    # then back onto the upper arm.
    low = UrdfScene(PANDA, ["panda_joint4"], held={"panda_joint2": 1.5}, feasible_only=False)
    up, down, folded = [-0.1], [-1.55], [-3.0]
    assert _hand(low, up)[2] > 0.2 and _hand(low, down)[2] < 0.0
    assert low.contacts(up) == Contacts(obstacle=False, ground=False, itself=False)
    assert low.contacts(down).ground and low.collides(down)
    assert low.contacts(folded).itself
    # Babbling goes only where the robot can stand: not into the floor or itself.
    standing = UrdfScene(PANDA, ["panda_joint4"], held={"panda_joint2": 1.5}, cameras=low.cameras)
    feasible = standing.robot.feasible
    assert feasible is not None and low.robot.feasible is None
    assert feasible(np.array(up)) and not feasible(np.array(down))
    babbled = standing.robot.sample_q(np.random.default_rng(0), 20)
    assert not any(standing.contacts(q) for q in babbled)


def test_a_floating_box_collides_only_where_it_is_and_is_pictured_off_the_floor(empty):
    """Boxes round the hand's place: floating over the whole arm it does not collide, the
    same box standing on the floor (up to the same top) does, and so does one floating round
    the hand alone (pybullet's test against forward kinematics). The side camera sees no box
    below a floating box's underside."""
    rng = np.random.default_rng(4)
    q = empty.robot.sample_q(rng, 1)[0]
    hand = _hand(empty, q)
    empty.robot.set_pose(q)
    top_of_arm = max(
        empty.session.call("getLinkState", empty.robot.body, j.index)[4][2]
        for j in empty.robot.joints
    )
    where = {"center": (hand[0], hand[1]), "size": (0.1, 0.1)}
    floating = Box(**where, height=top_of_arm + 0.4, bottom=top_of_arm + 0.2)
    standing = Box(**where, height=top_of_arm + 0.4)
    round_hand = Box(**where, height=hand[2] + 0.05, bottom=hand[2] - 0.05)
    scenes = {
        box: UrdfScene(PANDA, list(TWO), limits=TWO, obstacles=[box], cameras=empty.cameras)
        for box in (floating, standing, round_hand)
    }
    assert not scenes[floating].collides(q)
    assert scenes[standing].collides(q) and scenes[round_hand].collides(q)
    over = scenes[floating]
    box = np.any(over.observe(None, "obstacles") != over.observe(None, "empty"), axis=-1)
    rows = np.flatnonzero(box.any(axis=1))
    camera = empty.cameras[0]
    underside = camera.project(np.array([[hand[0], hand[1], top_of_arm + 0.2]]))[0, 1]
    assert rows.size and rows.max() <= underside + 1.5  # nothing of it below its underside
    with pytest.raises(vcs.InputError, match="bottom must lie in"):
        Box(center=(0.0, 0.0), size=(0.1, 0.1), height=0.3, bottom=0.3)


def test_collides_agrees_with_pybullets_contact_pass(boxed):
    # The independent reference: pybullet's broad- and narrow-phase contact pass
    # (performCollisionDetection, getContactPoints), not the closest-point query collides uses.
    call, body = boxed.session.call, boxed.robot.body
    box_body = boxed._obstacle_bodies[0]
    agree, n = 0, 60
    qs = boxed.robot.sample_q(np.random.default_rng(5), n)
    for q in qs:
        c = boxed.contacts(q)
        call("performCollisionDetection")
        depth = min([p[8] for p in call("getContactPoints", body, box_body)], default=1.0)
        # Within a millimetre of touching the two queries may round differently.
        agree += c.obstacle == (depth <= 0.0) or abs(depth) < 1e-3
    assert agree == n
    assert 0.1 < np.mean([boxed.collides(q) for q in qs]) < 0.9


def test_painted_links_have_distinct_colours(empty, boxed):
    robot = empty.robot
    moved = {link: c for link, c in robot.link_colours.items() if link in robot.moved_links}
    still = {link: c for link, c in robot.link_colours.items() if link not in robot.moved_links}
    assert len(moved) >= 7 and len(set(moved.values())) == len(moved)
    assert set(still.values()) == {BASE_COLOUR} and -1 in still
    assert BOX.colour not in moved.values()
    # What pybullet holds is what was painted.
    for shape in empty.session.call("getVisualShapeData", robot.body):
        expected = np.array([*robot.link_colours[shape[1]], 255]) / 255
        np.testing.assert_allclose(shape[7], expected, atol=1e-6)


def test_scenes_do_not_interfere_and_pickle(empty):
    q = np.array([0.2, -2.0])
    before = empty.render(q)
    other = UrdfScene(PANDA, list(TWO), limits=TWO, obstacles=[BOX], cameras=empty.cameras)
    other.render(np.array([1.0, -1.0]))
    assert empty.session.client != other.session.client
    np.testing.assert_array_equal(empty.render(q), before)
    copy = pickle.loads(pickle.dumps(empty))
    assert copy.session.client != empty.session.client
    np.testing.assert_array_equal(copy.render(q), before)


def test_missing_pybullet_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "pybullet", None)
    with pytest.raises(vcs.MissingDependencyError, match=r"visual-cspace\[urdf\]"):
        UrdfScene(PANDA, list(TWO))


def test_the_demo_scenes_build():
    for name, n_dof in (("panda", 3), ("xarm", 2)):
        scene, empty = demo_scene(name), demo_scene(name, obstacles=False)
        assert scene.robot.n_dof == n_dof and len(scene.obstacles) == 1 and not empty.obstacles
        assert scene.cameras == empty.cameras
        assert isinstance(scene.cameras[0], PinholeCamera)


@pytest.fixture(scope="module")
def discovered(empty):
    sightings = sample(empty, 300, seed=0, progress=False)
    irep = vcs.discover(sightings.images, sightings.q, progress=False, max_epochs=100)
    return irep


def test_discover_finds_the_moved_joints(empty, discovered):
    irep = discovered
    assert irep.dof == 2
    # Visual querying of new pictures: the pose, to a few percent of each joint's range.
    q = empty.robot.sample_q(np.random.default_rng(7), 30)
    located = irep.query_many(np.stack([empty.observe(x, "robot") for x in q]))
    error = np.sqrt(np.mean((located.q - q) ** 2, axis=0)) / np.ptp(empty.robot.joint_limits, 1)
    assert np.all(error < 0.05), error


def test_a_visual_plan_is_collision_free_by_pybullet(boxed, discovered):
    irep, scene = discovered, boxed
    look = lambda q: scene.observe(q, "both")  # noqa: E731
    roadmap = PictureRoadmap(irep, obstacle_pictures(scene, seed=0), observe=look)
    truth = np.array([scene.collides(q) for q in irep.q])
    assert truth.any() and not (roadmap.node_free & truth).any()
    rng = np.random.default_rng(8)
    planned = 0
    for _ in range(6):
        a, b = scene.free_poses(rng, 2)
        try:
            path = roadmap.plan(a, b)
        except vcs.PlanningError:
            continue
        planned += 1
        # Dense: twenty steps between consecutive via-points, every one free by pybullet.
        t = np.linspace(0.0, 1.0, 21)[:, None, None]
        dense = (path.q[:-1] + t * (path.q[1:] - path.q[:-1])).reshape(-1, 2)
        assert not any(scene.collides(q) for q in dense)
    assert planned >= 3
