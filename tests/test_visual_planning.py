"""Algorithm 2 from pictures: obstacles, start and goal as images, reaching, several cameras,
judged by the simulator's ground truth (pymunk collisions, exact footprints)."""

from __future__ import annotations

import numpy as np
import pytest

import vcs
from vcs.plan.pictures import PictureRoadmap, PictureSenses
from vcs.plan.senses import CameraSenses, NearestSightingSenses
from vcs.sense.segmentation import BackgroundSubtractor, segment_obstacle
from vcs.world import Box, Scene, demo_scene, obstacle_pictures, sample


@pytest.fixture(scope="module")
def disk():
    """The disk robot's i-representation, sighted in the empty room, and the room with its
    table."""
    sightings = sample(demo_scene("disk", obstacles=False), 1000, seed=0, progress=False)
    irep = vcs.discover(sightings.images, sightings.q, progress=False, max_epochs=300)
    return irep, demo_scene("disk")


@pytest.fixture()
def roadmap(disk):
    irep, scene = disk
    return PictureRoadmap(
        irep, scene.observe(None, "obstacles"), observe=lambda q: scene.observe(q, "both")
    )


def test_plans_from_pictures_are_collision_free(disk, roadmap):
    irep, scene = disk
    truth = np.array([scene.collides(q) for q in irep.q])
    assert not (roadmap.node_free & truth).any()
    poses = scene.free_poses(np.random.default_rng(1), 16)
    planned = 0
    for a, b in zip(poses[::2], poses[1::2], strict=True):
        try:
            path = roadmap.plan(scene.observe(a, "both"), scene.observe(b, "both"))
        except vcs.PlanningError as e:
            # Only a pose within the one-pixel safety margin of the table may be refused.
            assert "overlap an obstacle" in str(e)
            continue
        planned += 1
        # Visual querying put the ends where the robot was (2% of the room's free span).
        span = np.ptp(irep.q, axis=0)
        assert np.all(np.abs(path.q[0] - a) / span < 0.02)
        assert np.all(np.abs(path.q[-1] - b) / span < 0.02)
        assert not any(scene.collides(q) for q in path.q)
        # The route in the VCS too: f of every via-point.
        np.testing.assert_allclose(path.v, irep.forward(path.q))
        # Every command stays within the sighted commands (the joint limits, here).
        assert (path.q >= irep.q.min(axis=0)).all() and (path.q <= irep.q.max(axis=0)).all()
    assert planned >= 6


def test_a_pose_on_the_table_is_refused_and_the_roadmap_stays_usable(disk, roadmap):
    _, scene = disk
    on_table = np.array([0.5, 0.55])
    assert scene.collides(on_table)
    a, b = scene.free_poses(np.random.default_rng(2), 2)
    # The table hides most of the disk under it; what shows overlaps it.
    with pytest.raises(vcs.PlanningError, match="overlap an obstacle"):
        roadmap.plan(scene.observe(on_table, "both"), b)
    with pytest.raises(vcs.PlanningError, match="overlap an obstacle"):
        roadmap.plan(a, on_table)
    # Something the sightings never showed, clear of the table: a big square, not the disk.
    stranger = scene.observe(None, "obstacles")
    stranger[2:22, 2:22] = (230, 40, 200)
    with pytest.raises(vcs.PlanningError, match="goal: the pictured pose is outside") as err:
        roadmap.plan(a, stranger)
    assert (err.value.reason, err.value.side) == (vcs.PlanReason.NOT_LOCATED, "goal")
    with pytest.raises(vcs.InputError, match="start or goal picture must be"):
        roadmap.plan(a, stranger[:32])
    roadmap.plan(a, scene.observe(a + [0.02, 0.0] if a[0] < 0.8 else a - [0.02, 0.0], "both"))


def test_an_unknown_edge_interpolation_is_named(disk):
    irep, scene = disk
    with pytest.raises(vcs.InputError, match="interpolate must be 'q' or 'v', got 'joint'"):
        PictureRoadmap.offline(irep, scene.observe(None, "obstacles"), interpolate="joint")
    with pytest.raises(vcs.InputError, match="interpolate must be 'q' or 'v', got 'joint'"):
        PictureRoadmap(irep, observe=lambda q: scene.observe(q, "both"), interpolate="joint")


def test_obstacle_pictures_may_show_the_robot(disk):
    """A robot that cannot leave the scene: the obstacle is what stays in every picture."""
    irep, scene = disk
    empty = BackgroundSubtractor().fit(irep.background)
    alone = segment_obstacle(scene.observe(None, "obstacles"), empty)
    poses = [[0.15, 0.15], [0.85, 0.85], [0.15, 0.85]]
    with_robot = np.stack([scene.observe(np.asarray(q), "both") for q in poses])
    assert (segment_obstacle(with_robot[0], empty) & ~alone).sum() > 50  # one is not enough
    together = segment_obstacle(with_robot, empty)
    np.testing.assert_array_equal(together, alone)
    # And the roadmap built from them plans as the one built from the empty room.
    look = lambda q: scene.observe(q, "both")  # noqa: E731
    roadmap = PictureRoadmap(irep, with_robot, observe=look)
    np.testing.assert_array_equal(
        roadmap.node_free,
        PictureRoadmap(irep, scene.observe(None, "obstacles"), observe=look).node_free,
    )


def test_obstacles_from_pictures_come_and_go(disk):
    irep, scene = disk
    world = {"now": scene}  # what the camera sees changes as the box is put in and taken out
    roadmap = PictureRoadmap(
        irep, scene.observe(None, "obstacles"), observe=lambda q: world["now"].observe(q, "both")
    )
    box = Box(center=(0.2, 0.2), size=(0.15, 0.15), colour=(200, 40, 40))
    crowded = Scene(scene.robot, (*scene.obstacles, box))
    world["now"] = crowded
    before = roadmap.node_free.copy()
    oid = roadmap.add_obstacle_picture(Scene(scene.robot, (box,)).observe(None, "obstacles"))
    truth = np.array([crowded.collides(q) for q in irep.q])
    assert not (roadmap.node_free & truth).any()
    assert roadmap.node_free.sum() < before.sum()
    # The planner now sees the robot against the room with both obstacles.
    inside_box = np.array([0.2, 0.2])
    assert not roadmap.pose_free(inside_box)
    roadmap.remove_obstacle(oid)
    world["now"] = scene
    np.testing.assert_array_equal(roadmap.node_free, before)
    assert roadmap.pose_free(inside_box)


def test_reaching_a_target_touches_it(disk, roadmap):
    irep, scene = disk
    target = Scene(scene.robot, (Box(center=(0.85, 0.15), size=(0.06, 0.06)),))
    target_mask = segment_obstacle(
        target.observe(None, "obstacles"), BackgroundSubtractor().fit(irep.background)
    )
    start = scene.free_poses(np.random.default_rng(4), 1)[0]
    reach = roadmap.reach(start, target_mask)
    assert reach.touching.size > 0 and reach.node in reach.touching
    # Ground truth: every touching node's disk comes within the one-pixel margin of the
    # target, plus up to half a pixel of quantisation on each silhouette's edge.
    pixel = 1.0 / 64
    gaps = [
        np.hypot(*np.maximum(np.abs(irep.q[i] - [0.85, 0.15]) - 0.03, 0.0)) - scene.robot.radius
        for i in reach.touching
    ]
    assert max(gaps) <= 2 * pixel
    np.testing.assert_array_equal(reach.path.q[-1], irep.q[reach.node])
    assert not any(scene.collides(q) for q in reach.path.q)
    with pytest.raises(vcs.PlanningError, match="no free sighted pose touches"):
        roadmap.reach(start, np.zeros((64, 64), bool))


def test_a_second_camera_frees_poses_the_first_cannot_tell():
    """SCARA under a low box: the ceiling camera sees the arm over the box whether or not the
    quill is lowered; a side camera sees the gap."""
    scene = demo_scene("scara")
    robot = scene.robot
    ceiling = robot.ceiling_camera()
    side = robot.side_camera()
    both = Scene(robot, scene.obstacles, [ceiling, side])
    empty = Scene(robot, (), [ceiling, side])
    s = sample(empty, 1500, seed=0, progress=False)
    irep = vcs.discover(s.view(0), s.q, progress=False, dof=4, max_epochs=100)
    # The SCARA's column cannot leave the scene: the obstacles are pictured with the robot.
    single = PictureRoadmap(
        irep, obstacle_pictures(scene), observe=lambda q: scene.observe(q, "both")
    )
    double = PictureRoadmap(
        irep, obstacle_pictures(both), observe=lambda q: both.observe(q, "both"), views=[s.view(1)]
    )
    truth = np.array([scene.collides(q) for q in s.q])
    for roadmap in (single, double):
        assert not (roadmap.node_free & truth).any()
    # Measured at this seed: 641 and 996 of the 1353 truly free nodes.
    assert double.node_free.sum() > 1.3 * single.node_free.sum()
    assert single.node_free.sum() > 0.3 * (~truth).sum()
    assert (double.node_free | ~single.node_free).all()  # a second view only frees nodes


def test_pictures_are_located_as_if_the_obstacle_were_painted_out_of_everything():
    from vcs.plan.pictures import _LOCATE_CHUNK, _nearest_outside
    from vcs.sense.segmentation import paint_out

    rng = np.random.default_rng(3)
    n = _LOCATE_CHUNK + 77  # a second, partial chunk
    sightings = rng.integers(0, 256, size=(n, 12, 10, 3), dtype=np.uint8)
    sightings[_LOCATE_CHUNK + 5] = sightings[4]  # a tie across chunks: the smaller index wins
    covered = np.zeros((12, 10), dtype=bool)
    covered[3:7, 2:9] = True
    pictures = sightings[[4, n - 3, 31]].copy()
    pictures[:, covered] = rng.integers(0, 256, size=(3, covered.sum(), 3), dtype=np.uint8)
    background = rng.integers(0, 256, size=(12, 10, 3), dtype=np.uint8)
    painted = paint_out(sightings, covered, background).reshape(n, -1).astype(np.int64)
    clean = paint_out(pictures, covered, background).reshape(3, -1).astype(np.int64)
    sq = ((clean[:, None] - painted[None]) ** 2).sum(axis=2)
    want = np.argmin(sq, axis=1)
    np.testing.assert_array_equal(_nearest_outside(pictures, sightings, covered), want)
    assert list(want) == [4, n - 3, 31]


def _brute_force_node_free(roadmap, obstacle_masks):
    """Free nodes by the definition: a node is blocked in a view when its silhouette shares
    a pixel with an obstacle's grown by the margin (one pixel), and deleted when blocked in
    every view."""
    import cv2

    kernel = np.ones((3, 3), np.uint8)
    node_masks = roadmap.workspace.masks
    blocked = np.zeros((roadmap.n_nodes, roadmap.n_cameras), dtype=bool)
    for masks in obstacle_masks:
        for c in range(roadmap.n_cameras):
            grown = cv2.dilate(masks[c].astype(np.uint8), kernel) > 0
            blocked[:, c] |= (node_masks[:, c] & grown).any(axis=(1, 2))
    return ~blocked.all(axis=1)


def test_obstacle_pictures_come_and_go_as_a_brute_force_overlap_says(disk):
    irep, scene = disk
    roadmap = PictureRoadmap(irep, observe=lambda q: scene.observe(q, "both"))
    assert roadmap.node_free.all() and not roadmap.workspace.obstacles

    def picture(box):
        return Scene(scene.robot, (box,)).observe(None, "obstacles")

    boxes = [
        Box(center=(0.25, 0.7), size=(0.1, 0.2), colour=(200, 40, 40)),
        Box(center=(0.7, 0.3), size=(0.2, 0.1), colour=(40, 40, 200)),
        Box(center=(0.75, 0.75), size=(0.12, 0.12), colour=(40, 160, 40)),
    ]
    unpictured = []  # silhouettes given without pictures

    def check():
        pictured = roadmap.workspace.obstacles
        # One record per pictured obstacle, under the mask roadmap's id.
        assert set(pictured) <= set(roadmap.mask_roadmap.obstacle_ids)
        assert len(pictured) + len(unpictured) == len(roadmap.mask_roadmap.obstacle_ids)
        masks = [o.masks for o in pictured.values()] + unpictured
        np.testing.assert_array_equal(roadmap.node_free, _brute_force_node_free(roadmap, masks))

    a = roadmap.add_obstacle_picture(picture(boxes[0]))
    check()
    free_a = roadmap.node_free.copy()
    assert not free_a.all()
    b = roadmap.add_obstacle_picture(picture(boxes[1]))
    check()
    assert roadmap.node_free.sum() < free_a.sum()
    moved = roadmap.move_obstacle_picture(a, picture(boxes[2]))
    check()
    assert moved != a and a not in roadmap.workspace.obstacles
    np.testing.assert_array_equal(
        roadmap.workspace.obstacles[moved].masks[0],
        segment_obstacle(picture(boxes[2]), irep.subtractor()),
    )
    roadmap.remove_obstacle(b)
    check()
    target = np.zeros(irep.image_shape[:2], dtype=bool)
    target[5:9, 50:60] = True
    unpictured.append(target[None])
    m = roadmap.add_obstacle(target)
    check()
    assert m not in roadmap.workspace.obstacles
    roadmap.remove_obstacle(m)
    unpictured.clear()
    check()
    roadmap.remove_obstacle(moved)
    assert roadmap.node_free.all() and not roadmap.workspace.obstacles
    with pytest.raises(vcs.InputError, match=f"no obstacle {moved}"):
        roadmap.remove_obstacle(moved)
    # With the obstacles gone the robot is segmented against the empty room again.
    q = np.array([0.75, 0.75])
    np.testing.assert_array_equal(
        roadmap.senses.silhouettes(q)[0], irep.subtractor().transform(scene.observe(q, "both"))
    )


def test_offline_planning_is_a_senses_object(disk):
    import cv2

    irep, scene = disk
    pictures = scene.observe(None, "obstacles")
    offline = PictureRoadmap.offline(irep, pictures)
    online = PictureRoadmap(irep, pictures, observe=lambda q: scene.observe(q, "both"))
    for r in (offline, online):
        assert isinstance(r.senses, PictureSenses) and r.mask_roadmap.senses is r.senses
    assert isinstance(offline.senses.look, NearestSightingSenses)
    assert isinstance(online.senses.look, CameraSenses)
    # The node tests do not look: both roadmaps delete the same nodes.
    np.testing.assert_array_equal(offline.node_free, online.node_free)
    # Offline, a pose looks like its nearest sighting (joint ranges scaled alike), grown.
    span = np.ptp(irep.q, axis=0)
    kernel = np.ones((3, 3), np.uint8)
    for q in np.random.default_rng(6).uniform(0, 1, size=(5, 2)):
        i = int(np.argmin((((irep.q - q) / span) ** 2).sum(axis=1)))
        want = cv2.dilate(irep.masks[i].astype(np.uint8), kernel) > 0
        np.testing.assert_array_equal(offline.senses.silhouettes(q)[0], want)
    # It plans from commands and pictures without a robot to move (none was given).
    poses = scene.free_poses(np.random.default_rng(7), 10)
    planned = 0
    for a, b in zip(poses[::2], poses[1::2], strict=True):
        try:
            path = offline.plan(scene.observe(a, "both"), b)
        except vcs.PlanningError:
            continue
        planned += 1
        np.testing.assert_allclose(path.v, irep.forward(path.q))
        assert not any(scene.collides(x) for x in path.q)
    assert planned >= 3


def test_a_pictured_pose_is_located_with_its_uncertainty(disk, roadmap):
    irep, scene = disk
    span = irep.q.max(axis=0) - irep.q.min(axis=0)
    for q in scene.free_poses(np.random.default_rng(8), 10):
        pose = roadmap.locate(scene.observe(q, "both"))  # the table in view
        assert pose.known and np.all(pose.spread < 0.02 * span)
        assert np.all(np.abs(pose.q - q) < 3 * np.maximum(pose.spread, 0.002 * span))


def test_a_plan_starts_where_the_robot_is_or_is_refused(arm3):
    """Pictures of the 3-link arm leave its last joint uncertain: a plan from them is refused,
    naming the joint and how to give it, except where the picture pins every joint down; those
    are located within the tolerance."""
    scene, irep = arm3
    roadmap = PictureRoadmap.offline(irep)
    span = irep.q.max(axis=0) - irep.q.min(axis=0)
    poses = scene.free_poses(np.random.default_rng(9), 40)
    goal = poses[-1]
    trusted, refused = [], 0
    for q in poses[:-1]:
        try:
            path = roadmap.plan(scene.observe(q), goal)
        except vcs.PlanningError as e:
            if "located precisely" not in str(e):
                continue  # cut off: not this test's business
            assert str(e).startswith("start:") and "--start-q" in str(e)
            assert "joint" in str(e)
            refused += 1
            continue
        trusted.append((path.q[0], q))
    assert refused > 0
    for start, q in trusted:
        assert np.all(np.abs(start - q) < 0.06 * span)  # within 3 tolerances of the truth
    # the same poses given as commands plan (proprioception needs no picture)
    assert roadmap.plan(poses[0], goal).q.shape[1] == 3


def test_an_obstacle_picture_with_the_bolted_robot_in_it_is_warned_about():
    """A robot whose base is part of every silhouette (the workspace pictured without it)
    and an obstacle picture with the robot standing in it: the obstacle then holds the base,
    which every pose overlaps. The warning says so; a picture of the box alone is quiet."""
    import warnings

    empty, scene = demo_scene("arm2", obstacles=False), demo_scene("arm2")
    s = sample(empty, 400, seed=0, progress=False)
    irep = vcs.discover(
        s.images, s.q, progress=False, max_epochs=5, background=empty.render(None, "empty")
    )
    assert irep.masks.mean(axis=0).max() == 1.0  # the base is in every silhouette
    roadmap = PictureRoadmap.offline(irep)
    with warnings.catch_warnings():
        warnings.simplefilter("error", vcs.ObstaclePictureWarning)
        box = roadmap.add_obstacle_picture(scene.render(None, "obstacles"))
    roadmap.remove_obstacle(box)
    with pytest.warns(vcs.ObstaclePictureWarning, match="fixed base"):
        roadmap.add_obstacle_picture(scene.render(s.q[0], "both"))
    # What the warning foresees: hardly a node is left free.
    assert roadmap.mask_roadmap.node_free.mean() < 0.05
