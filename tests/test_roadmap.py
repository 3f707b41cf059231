"""The Visual Roadmap against ground truth: pymunk collisions of the simulated robots."""

from __future__ import annotations

import numpy as np
import pytest

import vcs
from vcs.manifold import NeighbourhoodGraph
from vcs.roadmap import VisualRoadmap
from vcs.sensing import BackgroundSubtractor, segment_obstacle
from vcs.world import demo_scene, sample


def _roadmap(name: str, n: int = 1200) -> tuple[VisualRoadmap, object, object]:
    scene = demo_scene(name)
    sightings = sample(scene, n, seed=0, progress=False)
    empty = BackgroundSubtractor().fit(scene.observe(None, "empty")[None])
    iso = vcs.Isomap(n_neighbors=10).fit(sightings.images)
    obstacle_image = scene.observe(None, "obstacles")
    # While planning, the camera sees robot and obstacle together: the robot is what differs
    # from the picture of the obstacle alone.
    with_obstacle = BackgroundSubtractor().fit(obstacle_image[None])
    roadmap = VisualRoadmap(
        sightings.q,
        empty.transform(sightings.images),
        iso.graph_,
        observe=lambda q: scene.observe(q, "both"),
        segment=lambda images: np.stack([with_obstacle.transform(i) for i in images]),
    )
    roadmap.add_obstacle(segment_obstacle(obstacle_image, empty))
    return roadmap, scene, sightings


@pytest.fixture(scope="module")
def disk():
    return _roadmap("disk")


@pytest.fixture(scope="module")
def arm2():
    return _roadmap("arm2")


@pytest.mark.parametrize("which", ["disk", "arm2"])
def test_no_colliding_node_survives(which, request):
    roadmap, scene, sightings = request.getfixturevalue(which)
    truth = np.array([scene.collides(q) for q in sightings.q])
    free = roadmap.node_free
    assert not (free & truth).any()  # Visual Collision Theorem
    assert truth.any() and free.any()
    # Conservative, not useless: most truly free nodes are kept.
    assert free.sum() > 0.7 * (~truth).sum()


def _free_pairs(scene, rng, count):
    pairs = []
    while len(pairs) < count:
        a, b = scene.robot.sample_q(rng, 2)
        if not scene.collides(a) and not scene.collides(b):
            pairs.append((a, b))
    return pairs


# The arm's joints stop at +-135 degrees, so the box cuts its free configuration space in two:
# only pairs on one side can be planned.
@pytest.mark.parametrize(("which", "min_found"), [("disk", 3), ("arm2", 4)])
def test_returned_paths_are_collision_free_along_the_route(which, min_found, request):
    roadmap, scene, _ = request.getfixturevalue(which)
    found = 0
    for a, b in _free_pairs(scene, np.random.default_rng(3), 12):
        try:
            path = roadmap.plan(a, b)
        except vcs.PlanningError:
            continue
        found += 1
        np.testing.assert_array_equal(path.q[0], a)
        np.testing.assert_array_equal(path.q[-1], b)
        assert not any(scene.collides(q) for q in path.q)
        # Via-points are dense: no step longer than the planner's resolution allows.
        steps = np.abs(np.diff(path.q, axis=0)) / np.ptp(roadmap.q, axis=0)
        assert steps.max() <= 0.02 + 1e-9
    assert found >= min_found


def test_lazy_and_eager_agree_and_lazy_looks_less():
    roadmap, scene, _ = _roadmap("arm2", n=800)
    pairs = _free_pairs(scene, np.random.default_rng(5), 5)
    lazy, lazy_obs = [], 0
    for a, b in pairs:
        try:
            p = roadmap.plan(a, b, mode="lazy")
            lazy.append(p.length)
            lazy_obs += p.observations
        except vcs.PlanningError:
            lazy.append(None)
    eager_obs = roadmap.check_edges()
    eager = []
    for a, b in pairs:
        try:
            eager.append(roadmap.plan(a, b, mode="eager").length)
        except vcs.PlanningError:
            eager.append(None)
    for x, y in zip(lazy, eager, strict=True):
        assert (x is None) == (y is None)
        if x is not None:
            assert x == pytest.approx(y, rel=1e-9)
    assert lazy_obs < eager_obs


def _toy(n_cameras: int):
    """Four nodes on a line in q; silhouettes drawn by hand, one pixel row per node."""
    q = np.array([[0.0], [1.0], [2.0], [3.0]])
    masks = np.zeros((4, n_cameras, 4, 8), bool)
    for i in range(4):
        masks[i, :, i, 2 * i : 2 * i + 2] = True
    graph = NeighbourhoodGraph.from_edges(4, [0, 1, 2], [1, 2, 3], [1.0, 1.0, 1.0])

    def observe(qq):
        return np.zeros((n_cameras, 4, 8, 3), np.uint8) + np.uint8(qq[0] * 10)

    def segment(images):
        # The "robot" at command x covers row round(x) of every view.
        out = np.zeros((n_cameras, 4, 8), bool)
        x = int(round(images[0, 0, 0, 0] / 10))
        out[:, x, 2 * x : 2 * x + 2] = True
        return out

    return VisualRoadmap(q, masks, graph, observe=observe, segment=segment, margin=0)


def test_free_in_one_view_is_free():
    roadmap = _toy(2)
    obstacle = np.zeros((2, 4, 8), bool)
    obstacle[0, 1, 2:4] = True  # hides node 1 in camera 0 only
    oid = roadmap.add_obstacle(obstacle)
    assert roadmap.node_free.all()
    obstacle[1, 1, 2:4] = True  # now in both views
    roadmap.move_obstacle(oid, obstacle)
    np.testing.assert_array_equal(roadmap.node_free, [True, False, True, True])


def test_obstacles_come_and_go_without_refit():
    roadmap = _toy(1)
    block = np.zeros((4, 8), bool)
    block[2, 4:6] = True
    oid = roadmap.add_obstacle(block)
    np.testing.assert_array_equal(roadmap.node_free, [True, True, False, True])
    with pytest.raises(vcs.PlanningError, match="cut off|no path|overlaps"):
        roadmap.plan([0.0], [3.0])
    roadmap.remove_obstacle(oid)
    path = roadmap.plan([0.0], [3.0])
    assert path.length == pytest.approx(3.0)


def test_bad_input_is_refused_and_the_roadmap_stays_usable():
    roadmap = _toy(1)
    with pytest.raises(vcs.InputError, match="obstacle masks must be"):
        roadmap.add_obstacle(np.zeros((5, 8), bool))
    with pytest.raises(vcs.InputError, match="start equals goal"):
        roadmap.plan([1.0], [1.0])
    with pytest.raises(vcs.InputError, match="start must be 1 finite"):
        roadmap.plan([np.nan], [1.0])
    block = np.zeros((4, 8), bool)
    block[0, 0:2] = True
    roadmap.add_obstacle(block)
    with pytest.raises(vcs.PlanningError, match="start pose overlaps"):
        roadmap.plan([0.0], [3.0])
    assert roadmap.plan([1.0], [3.0]).length == pytest.approx(2.0)
    with pytest.raises(vcs.InputError, match="no obstacle 7"):
        roadmap.remove_obstacle(7)


def test_an_empty_roadmap_is_reported_and_recovers():
    roadmap = _toy(1)
    oid = roadmap.add_obstacle(np.ones((4, 8), bool))
    assert not roadmap.node_free.any()
    with pytest.raises(vcs.PlanningError, match="overlaps an obstacle"):
        roadmap.plan([0.0], [3.0])
    # Start and goal seen free (a pixel the obstacle leaves), the way between them blocked,
    # and no free node to go round by.
    roadmap.remove_obstacle(oid)
    almost = np.ones((4, 8), bool)
    almost[0, 7] = False
    oid = roadmap.add_obstacle(almost)

    def segment(images):
        out = np.zeros((1, 4, 8), bool)
        x = images[0, 0, 0, 0] / 10
        out[0, 0, 7] = not 1 <= x <= 2
        out[0, 1, 1] = 1 <= x <= 2
        return out

    roadmap.segment = segment
    with pytest.raises(vcs.PlanningError, match="roadmap is empty"):
        roadmap.plan([0.4], [2.6])
    roadmap.remove_obstacle(oid)
    assert roadmap.plan([0.0], [3.0]).length == pytest.approx(3.0)


def test_reach_finds_the_touching_node_on_a_line():
    roadmap = _toy(1)
    target = np.zeros((4, 8), bool)
    target[2, 4:6] = True  # node 2's pixels
    reach = roadmap.reach([0.0], target)
    np.testing.assert_array_equal(reach.touching, [2])
    assert reach.node == 2 and reach.path.length == pytest.approx(2.0)


def test_packed_node_masks_give_the_same_roadmap():
    from vcs.sensing import pack_masks

    plain = _toy(1)
    masks = np.zeros((4, 4, 8), bool)
    for i in range(4):
        masks[i, i, 2 * i : 2 * i + 2] = True
    packed = VisualRoadmap(
        plain.q,
        pack_masks(masks),
        plain.graph,
        observe=plain.observe,
        segment=plain.segment,
        margin=0,
        mask_shape=(4, 8),
    )
    block = np.zeros((4, 8), bool)
    block[2, 4:6] = True
    for r in (plain, packed):
        r.add_obstacle(block)
    np.testing.assert_array_equal(packed.node_free, plain.node_free)
    with pytest.raises(vcs.InputError, match="packed robot_masks"):
        VisualRoadmap(
            plain.q,
            pack_masks(masks),
            plain.graph,
            observe=plain.observe,
            segment=plain.segment,
            mask_shape=(16, 8),
        )


def test_shortcutting_shortens_and_stays_free(disk):
    roadmap, scene, _ = disk
    shorter = 0
    for a, b in _free_pairs(scene, np.random.default_rng(11), 8):
        try:
            raw = roadmap.plan(a, b, shortcut=False)
        except vcs.PlanningError:
            continue
        cut = roadmap.plan(a, b)
        assert cut.length <= raw.length + 1e-9
        assert set(cut.nodes.tolist()) <= set(raw.nodes.tolist())
        assert not any(scene.collides(q) for q in cut.q)
        shorter += cut.length < 0.95 * raw.length
    assert shorter >= 2
