"""The Visual Roadmap against ground truth: pymunk collisions of the simulated robots."""

from __future__ import annotations

import numpy as np
import pytest

import vcs
from vcs.plan.roadmap import _ESCAPE_PIXELS, MaskRoadmap, VisualRoadmap
from vcs.plan.senses import CameraSenses, NearestSightingSenses
from vcs.sense.masks import unpack_masks
from vcs.sense.segmentation import BackgroundSubtractor, segment_obstacle
from vcs.space.graph import NeighbourhoodGraph
from vcs.world import demo_scene, sample


def _roadmap(name: str, n: int = 1200) -> tuple[MaskRoadmap, object, object]:
    scene = demo_scene(name)
    sightings = sample(scene, n, seed=0, progress=False)
    empty = BackgroundSubtractor().fit(scene.observe(None, "empty")[None])
    iso = vcs.Isomap(n_neighbors=10).fit(sightings.images)
    obstacle_image = scene.observe(None, "obstacles")
    # While planning, the camera sees robot and obstacle together: the robot is what differs
    # from the picture of the obstacle alone.
    with_obstacle = BackgroundSubtractor().fit(obstacle_image[None])
    senses = CameraSenses(
        lambda q: scene.observe(q, "both"),
        lambda images: np.stack([with_obstacle.transform(i) for i in images]),
        mask_shape=obstacle_image.shape[:2],
    )
    roadmap = MaskRoadmap(sightings.q, empty.transform(sightings.images), iso.graph_, senses=senses)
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
    return [tuple(scene.free_poses(rng, 2)) for _ in range(count)]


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


def test_lazy_joins_give_the_route_checking_every_join_gives_for_fewer_pictures():
    """With every roadmap edge already checked, a plan's pictures are its joins to the
    start's and goal's nearest nodes and its shortcuts: joining only the nodes a candidate
    route uses must find the same route as joining all ten first (eager mode). The disk
    goes round the table, where straight motions are blocked."""
    lazy_map, scene, _ = _roadmap("disk", n=800)
    eager_map, _, _ = _roadmap("disk", n=800)
    lazy_map.check_edges()
    eager_map.check_edges()
    found, fewer, lazy_obs, eager_obs = 0, 0, 0, 0
    for a, b in _free_pairs(scene, np.random.default_rng(11), 30):
        try:
            eager = eager_map.plan(a, b, mode="eager")
        except vcs.PlanningError as exc:
            with pytest.raises(vcs.PlanningError) as lazy_exc:
                lazy_map.plan(a, b)
            assert lazy_exc.value.reason == exc.reason
            continue
        lazy = lazy_map.plan(a, b)
        np.testing.assert_array_equal(lazy.q, eager.q)
        assert lazy.observations <= eager.observations
        found += 1
        fewer += lazy.observations < eager.observations
        lazy_obs += lazy.observations
        eager_obs += eager.observations
    assert found >= 20 and fewer >= 5
    assert lazy_obs < 0.9 * eager_obs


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

    # The observe= and segment= convenience: the roadmap makes them a CameraSenses.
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
    with pytest.raises(vcs.PlanningError, match="start: the pose's pictures overlap") as err:
        roadmap.plan([0.0], [3.0])
    assert (err.value.reason, err.value.side) == (vcs.PlanReason.START_BLOCKED, "start")
    assert roadmap.plan([1.0], [3.0]).length == pytest.approx(2.0)
    with pytest.raises(vcs.InputError, match="no obstacle 7"):
        roadmap.remove_obstacle(7)


def test_a_pose_beyond_the_sightings_is_refused_not_planned_to():
    """Nodes at q = 0..3 joined by edges of 1: a goal more than an edge from every node is
    outside what was sighted; one within an edge of the last node is planned to."""
    import pickle

    roadmap = _toy(1)
    with pytest.raises(vcs.PlanningError, match="goal: the pose is outside the sighted") as err:
        roadmap.plan([0.0], [4.5])
    assert (err.value.reason, err.value.side) == (vcs.PlanReason.OUTSIDE_SIGHTED_SPACE, "goal")
    assert "[" not in str(err.value)  # no arrays in messages
    with pytest.raises(vcs.PlanningError) as err:
        roadmap.plan([-50.0], [3.0])
    assert err.value.reason == "outside_sighted_space" and err.value.side == "start"
    back = pickle.loads(pickle.dumps(err.value))  # across processes (Dask) too
    assert (back.reason, back.side, str(back)) == (err.value.reason, "start", str(err.value))
    assert roadmap.plan([0.0], [3.4]).q[-1, 0] == pytest.approx(3.4)  # within an edge: planned


def test_an_empty_roadmap_is_reported_and_recovers():
    roadmap = _toy(1)
    oid = roadmap.add_obstacle(np.ones((4, 8), bool))
    assert not roadmap.node_free.any()
    with pytest.raises(vcs.PlanningError, match="overlap an obstacle"):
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

    roadmap.senses = CameraSenses(roadmap.senses.observe, segment, mask_shape=(4, 8))
    with pytest.raises(vcs.PlanningError, match="roadmap is empty") as err:
        roadmap.plan([0.4], [2.6])
    assert err.value.reason is vcs.PlanReason.ROADMAP_EMPTY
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
    from vcs.sense.masks import pack_masks

    plain = _toy(1)
    masks = np.zeros((4, 4, 8), bool)
    for i in range(4):
        masks[i, i, 2 * i : 2 * i + 2] = True
    packed = MaskRoadmap(
        plain.q, pack_masks(masks), plain.graph, senses=plain.senses, margin=0, mask_shape=(4, 8)
    )
    block = np.zeros((4, 8), bool)
    block[2, 4:6] = True
    for r in (plain, packed):
        r.add_obstacle(block)
    np.testing.assert_array_equal(packed.node_free, plain.node_free)
    with pytest.raises(vcs.InputError, match="packed robot_masks"):
        MaskRoadmap(
            plain.q, pack_masks(masks), plain.graph, senses=plain.senses, mask_shape=(16, 8)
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


# -- the senses ----------------------------------------------------------------------------------


def test_the_mask_roadmap_keeps_its_old_name():
    assert VisualRoadmap is MaskRoadmap
    assert vcs.VisualRoadmap is MaskRoadmap and vcs.plan.MaskRoadmap is MaskRoadmap


def test_nearest_sighting_senses_give_the_nearest_sightings_grown_silhouettes():
    import cv2

    rng = np.random.default_rng(0)
    # Joints of very different ranges: the nearest sighting is found with them scaled alike.
    q = rng.uniform(0, 1, size=(300, 3)) * [1.0, 10.0, 0.1]
    masks = rng.random((300, 2, 12, 16)) > 0.9
    senses = NearestSightingSenses(q, masks)
    assert (senses.n_cameras, senses.mask_shape) == (2, (12, 16))
    span = np.ptp(q, axis=0)
    kernel = np.ones((3, 3), np.uint8)
    for x in rng.uniform(0, 1, size=(25, 3)) * [1.0, 10.0, 0.1]:
        d = [np.sum(((q[i] - x) / span) ** 2) for i in range(len(q))]  # brute force
        i = int(np.argmin(d))
        assert senses.nearest(x) == i
        want = np.stack([cv2.dilate(m.astype(np.uint8), kernel) > 0 for m in masks[i]])
        got = senses.silhouettes(x)
        assert got.dtype == bool
        np.testing.assert_array_equal(got, want)
        assert (got >= masks[i]).all() and got.sum() > masks[i].sum()
    as_is = NearestSightingSenses(q, masks, grow=0)
    np.testing.assert_array_equal(as_is.silhouettes(q[7]), masks[7])
    one_camera = NearestSightingSenses(q, masks[:, 0])
    assert one_camera.silhouettes(q[3]).shape == (1, 12, 16)
    with pytest.raises(vcs.InputError, match="masks must be"):
        NearestSightingSenses(q, masks[:10])


# A disk of radius _R on the unit square, seen from above on a _G x _G raster, among a box: the
# ground truth is geometry. Both shapes are drawn generously (every pixel whose centre lies
# within 0.75 pixel of the shape), so a pixel holding a point of both is set in both.
_G, _R = 48, 0.08
_BOX = ((0.42, 0.0), (0.58, 0.65))
_CENTRES = (np.arange(_G) + 0.5) / _G


def _disk_mask(q):
    x, y = np.meshgrid(_CENTRES, _CENTRES)
    return np.hypot(x - q[0], y - q[1]) <= _R + 0.75 / _G


def _box_mask():
    x, y = np.meshgrid(_CENTRES, _CENTRES)
    (x0, y0), (x1, y1) = _BOX
    grow = 0.75 / _G
    return (x >= x0 - grow) & (x <= x1 + grow) & (y >= y0 - grow) & (y <= y1 + grow)


def _disk_hits_box(q, clearance=0.0):
    (x0, y0), (x1, y1) = _BOX
    gap = np.hypot(max(x0 - q[0], 0, q[0] - x1), max(y0 - q[1], 0, q[1] - y1))
    return gap <= _R + clearance


class _DiskSenses:
    """A custom senses object: renders the disk, and counts how often it was asked."""

    n_cameras = 1
    mask_shape = (_G, _G)

    def __init__(self):
        self.calls = 0

    def silhouettes(self, q):
        self.calls += 1
        return _disk_mask(q)[None]


def _disk_world(n=700, k=8):
    rng = np.random.default_rng(1)
    q = rng.uniform(0, 1, size=(n, 2))
    d = np.linalg.norm(q[:, None] - q[None], axis=2)
    nearest = np.argsort(d, axis=1)[:, 1 : k + 1]
    rows = np.repeat(np.arange(n), k)
    graph = NeighbourhoodGraph.from_edges(n, rows, nearest.ravel(), d[rows, nearest.ravel()])
    masks = np.stack([_disk_mask(x) for x in q])
    senses = _DiskSenses()
    return MaskRoadmap(q, masks, graph, senses=senses), senses, rng


def test_a_custom_senses_object_is_what_the_planner_consults():
    roadmap, senses, rng = _disk_world()
    roadmap.add_obstacle(_box_mask())
    truth = np.array([_disk_hits_box(x) for x in roadmap.q])
    assert truth.any() and not (roadmap.node_free & truth).any()
    assert senses.calls == 0  # node tests use the sightings' masks, not the senses
    # Pairs clear of the box by more than the margins (a pixel each), and one that must go
    # round it.
    pairs = [(np.array([0.2, 0.3]), np.array([0.8, 0.3]))]
    while len(pairs) < 10:
        a, b = rng.uniform(0.05, 0.95, size=(2, 2))
        if not _disk_hits_box(a, 3 / _G) and not _disk_hits_box(b, 3 / _G):
            pairs.append((a, b))
    for a, b in pairs:
        before = senses.calls
        path = roadmap.plan(a, b)
        # Every picture the plan counts is one look of these senses, and nothing else looked.
        assert path.observations == senses.calls - before > 0
        assert not any(_disk_hits_box(x) for x in path.q)
    round_the_box = roadmap.plan(*pairs[0])
    assert round_the_box.q[:, 1].max() > _BOX[1][1] + _R  # over the top of the box
    # The senses decide: senses that see the disk everywhere (on the box, too) find no pose
    # free, not even one the roadmap has planned through.
    everywhere = _DiskSenses()
    everywhere.silhouettes = lambda q: np.ones((1, _G, _G), bool)
    roadmap.senses = everywhere
    assert not roadmap.pose_free(pairs[0][0])
    with pytest.raises(vcs.PlanningError, match="start: the pose's pictures overlap"):
        roadmap.plan(*pairs[0])


def test_senses_are_checked_against_the_roadmap():
    roadmap, senses, _ = _disk_world(n=60)
    q, graph = roadmap.q, roadmap.graph
    masks = np.stack([_disk_mask(x) for x in q])
    with pytest.raises(vcs.InputError, match="senses see 1 camera"):
        MaskRoadmap(q, np.stack([masks, masks], axis=1), graph, senses=senses)
    with pytest.raises(vcs.InputError, match="give the roadmap its senses"):
        MaskRoadmap(q, masks, graph)
    with pytest.raises(vcs.InputError, match="not both"):
        MaskRoadmap(q, masks, graph, senses=senses, observe=lambda x: x, segment=lambda x: x)
    wrong = _DiskSenses()
    wrong.mask_shape = (_G, _G + 1)
    with pytest.raises(vcs.InputError, match="senses see"):
        roadmap.senses = wrong
    assert roadmap.senses is senses
    # Senses that cannot read pictures: a picture as start is refused, naming why.
    with pytest.raises(vcs.InputError, match="do not locate pictures"):
        roadmap.plan(np.zeros((_G, _G, 3), np.uint8), [0.5, 0.9])


def test_silhouettes_free_is_the_visual_collision_theorem():
    roadmap = _toy(2)
    obstacle = np.zeros((2, 4, 8), bool)
    obstacle[0, 1, 2:4] = True
    roadmap.add_obstacle(obstacle)
    seen = np.zeros((2, 4, 8), bool)
    seen[:, 1, 2:4] = True  # node 1's silhouettes: on the obstacle in camera 0 only
    assert roadmap.silhouettes_free(seen)
    assert not roadmap.silhouettes_free(seen, cameras=[0])
    assert not roadmap.silhouettes_free(seen[:1])  # the first camera alone
    hidden = seen.copy()
    hidden[1] = False  # not seen in camera 1 at all: no evidence of freedom there
    assert not roadmap.silhouettes_free(hidden)
    with pytest.raises(vcs.InputError, match="silhouettes must be"):
        roadmap.silhouettes_free(np.zeros((3, 4, 8), bool))


def test_offline_senses_plug_into_the_mask_roadmap():
    roadmap = _toy(1)
    masks = np.zeros((4, 4, 8), bool)
    for i in range(4):
        masks[i, i, 2 * i : 2 * i + 2] = True
    offline = MaskRoadmap(
        roadmap.q,
        masks,
        roadmap.graph,
        senses=NearestSightingSenses(roadmap.q, masks, grow=0),
        margin=0,
    )
    block = np.zeros((4, 8), bool)
    block[2, 4:6] = True
    for r in (roadmap, offline):
        r.add_obstacle(block)
    assert offline.pose_free([0.9]) and not offline.pose_free([2.2])
    with pytest.raises(vcs.PlanningError, match="cut off|no path|overlaps"):
        offline.plan([0.0], [3.0])
    assert offline.plan([0.0], [1.4]).length == pytest.approx(roadmap.plan([0.0], [1.4]).length)


def _bar_world(margin: int):
    """Nodes at q = 0..3 on a line; the robot at command x is the pixel column round(2 x) of
    a 4 x 8 view, so the obstacle in column 7 touches the robot at x >= 3.25 and its
    one-pixel margin x >= 2.75."""
    q = np.array([[0.0], [1.0], [2.0], [3.0]])

    def silhouette(x: float) -> np.ndarray:
        m = np.zeros((1, 4, 8), bool)
        m[0, :, int(np.floor(2 * x + 0.5))] = True
        return m

    masks = np.stack([silhouette(x) for x in q[:, 0]])
    graph = NeighbourhoodGraph.from_edges(4, [0, 1, 2], [1, 2, 3], [1.0, 1.0, 1.0])
    roadmap = VisualRoadmap(
        q,
        masks,
        graph,
        observe=lambda qq: np.full((1, 4, 8, 3), qq[0] * 40, np.uint8),
        segment=lambda images: silhouette(images[0, 0, 0, 0] / 40),
        margin=margin,
        resolution=0.05,
    )
    wall = np.zeros((4, 8), bool)
    wall[:, 7] = True
    roadmap.add_obstacle(wall)
    return roadmap


def test_a_goal_within_the_margin_is_planned_by_leaving_the_margin():
    """The roadmap's nodes keep a pixel from the obstacle; the robot's own goal need not: it
    is tested as pictured, and the motion to it may cross the margin through poses free as
    pictured (MoveIt's FixStartStateCollision). Ground truth: the robot touches the wall
    only at x >= 3.25."""
    roadmap = _bar_world(margin=1)
    np.testing.assert_array_equal(roadmap.node_free, [True, True, True, False])
    path = roadmap.plan([0.0], [3.1])
    assert path.q[-1, 0] == pytest.approx(3.1)
    assert np.all(np.floor(2 * path.q[:, 0] + 0.5) < 7)  # never in the wall's column
    # A motion between two own poses that stays within the margin, free as pictured.
    assert roadmap.plan([2.8], [3.1]).length == pytest.approx(0.3)
    with pytest.raises(vcs.PlanningError) as err:
        roadmap.plan([0.0], [3.3])  # in the wall as pictured
    assert err.value.reason is vcs.PlanReason.GOAL_BLOCKED
    # Nodes still keep the margin: the local planner between nodes refuses x >= 2.75.
    assert not roadmap.segment_free([2.0], [3.0])


def _pixel_roadmap(q, skip=(), *, shape, resolution) -> VisualRoadmap:
    """A pixel robot: at q = (x, y) it is pixel (round(2 y), round(2 x)) of one view of
    ``shape``; nodes at ``q`` joined to those one unit away, but for the pairs in ``skip``."""

    def silhouette(x: float, y: float) -> np.ndarray:
        m = np.zeros((1, *shape), bool)
        m[0, int(np.floor(2 * y + 0.5)), int(np.floor(2 * x + 0.5))] = True
        return m

    rows, cols = [], []
    for i, a in enumerate(q):
        for j in range(i + 1, len(q)):
            pair = {tuple(a), tuple(q[j])}
            if np.abs(q[j] - a).sum() == 1 and not any(pair == set(s) for s in skip):
                rows.append(i)
                cols.append(j)
    return VisualRoadmap(
        q,
        np.stack([silhouette(*p) for p in q]),
        NeighbourhoodGraph.from_edges(len(q), rows, cols, np.ones(len(rows))),
        observe=lambda qq: np.asarray(qq, np.float64).reshape(1, 1, 2),
        segment=lambda images: silhouette(*np.ravel(images)[:2]),
        margin=1,
        resolution=resolution,
    )


def test_leaving_the_robots_own_pose_cannot_slide_along_the_margin():
    """A pixel robot at q = (x, y) is pixel (round(2 y), round(2 x)) of an 8 x 8 view, beside
    a wall in column 7 whose margin is column 6 (2.75 <= x < 3.25). Start and goal both stand
    in the margin, free as pictured; the straight motion between them slides along it, where
    a picture cannot tell grazing the wall from clearing it. The escape from each end may
    stay in the margin for a few steps only, so the plan goes round through the nodes."""
    xs, ys = np.meshgrid(np.arange(4.0), np.arange(4.0), indexing="ij")
    q = np.column_stack([xs.ravel(), ys.ravel()])
    roadmap = _pixel_roadmap(q, shape=(8, 8), resolution=0.05)
    wall = np.zeros((8, 8), bool)
    wall[:, 7] = True
    roadmap.add_obstacle(wall)
    assert not roadmap.segment_free([3.0, 0.0], [3.0, 3.0])
    path = roadmap.plan([3.0, 0.0], [3.0, 3.0])
    in_margin = np.floor(2 * path.q[:, 0] + 0.5) >= 6
    assert np.all(np.floor(2 * path.q[:, 0] + 0.5) < 7)
    # The route leaves the margin; only poses pictured next to the ends stand in it.
    assert path.q[:, 0].min() < 2.75
    pixel = np.floor(2 * path.q + 0.5)
    from_ends = np.minimum(
        np.linalg.norm(pixel - pixel[0], axis=1), np.linalg.norm(pixel - pixel[-1], axis=1)
    )
    assert in_margin[0] and in_margin[-1]
    assert np.all(from_ends[in_margin] <= roadmap.margin + _ESCAPE_PIXELS)


def _square_world():
    """A 5 x 5 px robot square in a 16 x 32 view: rows 6-10, columns round(2 x) ..
    round(2 x) + 4; nodes at x = 0 .. 10."""
    q = np.arange(11.0)[:, None]

    def silhouette(x: float) -> np.ndarray:
        m = np.zeros((1, 16, 32), bool)
        left = int(np.floor(2 * x + 0.5))
        m[0, 6:11, left : left + 5] = True
        return m

    graph = NeighbourhoodGraph.from_edges(11, range(10), range(1, 11), np.ones(10))
    return VisualRoadmap(
        q,
        np.stack([silhouette(x) for x in q[:, 0]]),
        graph,
        observe=lambda qq: np.full((1, 1, 1, 3), 0, np.uint8) + np.uint8(round(20 * qq[0])),
        segment=lambda images: silhouette(images.reshape(-1)[0] / 20),
        margin=1,
        resolution=0.02,
    ), silhouette


def test_the_robots_own_pose_may_touch_an_obstacle_but_not_stand_in_it():
    """A box in columns 20-27: a robot square at x = 8 covers columns 16-20 and shares the
    box's edge column, a touch the pixels cannot tell from a sliver of clearance. Its own
    start there is planned, leaving by a motion; one pixel deeper (x = 8.5) it shares the
    box's inside and is refused, and a one-pixel pole has no inside to judge a touch by."""
    roadmap, silhouette = _square_world()
    box = np.zeros((16, 32), bool)
    box[4:13, 20:28] = True
    roadmap.add_obstacle(box)
    touch, deeper = silhouette(8.0), silhouette(8.5)
    assert not roadmap.silhouettes_free(touch, exact=True)
    assert roadmap.silhouettes_free(touch, contact=True)
    assert not roadmap.silhouettes_free(deeper, contact=True)
    path = roadmap.plan([8.0], [2.0])
    assert path.q[0, 0] == 8.0 and path.q[-1, 0] == 2.0
    with pytest.raises(vcs.PlanningError) as err:
        roadmap.plan([8.5], [2.0])
    assert err.value.reason is vcs.PlanReason.START_BLOCKED
    # A thin pole across the robot's edge: nothing inside it to tell a touch by.
    roadmap, silhouette = _square_world()
    pole = np.zeros((16, 32), bool)
    pole[:, 20] = True
    roadmap.add_obstacle(pole)
    assert not roadmap.silhouettes_free(silhouette(8.0), contact=True)
    assert roadmap.silhouettes_free(silhouette(7.5), contact=True)


def test_parts_the_graph_leaves_apart_are_bridged_by_a_free_motion():
    """A pixel robot at q = (x, y) is pixel (round(2 y), round(2 x)) of a 12 x 16 view; a
    wall hangs from the top in columns 7-8 down to row 6. Nodes stand on a U round it (x = 0,
    y = 5, x = 7) and the k-NN graph lacks the edge (3, 5)-(4, 5), as near an obstacle whose
    margin deleted the nodes between. The planner tries the straight motion between the
    nearest nodes of the two parts, finds it free by pictures, and plans round the wall.
    With the bottom walled off too the parts stay apart: refused as disconnected."""
    u = [(0.0, y) for y in range(5)] + [(x, 5.0) for x in range(8)] + [(7.0, y) for y in range(5)]
    q = np.array(u, dtype=np.float64)
    index = {tuple(p): i for i, p in enumerate(q.tolist())}

    def roadmap():
        gap = [((3.0, 5.0), (4.0, 5.0))]
        r = _pixel_roadmap(q, gap, shape=(12, 16), resolution=0.02)
        wall = np.zeros((12, 16), bool)
        wall[:7, 7:9] = True
        r.add_obstacle(wall)
        return r

    path = roadmap().plan([0.0, 0.0], [7.0, 0.0], shortcut=False)
    assert path.q[0].tolist() == [0.0, 0.0] and path.q[-1].tolist() == [7.0, 0.0]
    nodes = list(path.nodes)
    left, right = index[(3.0, 5.0)], index[(4.0, 5.0)]
    assert right in nodes and nodes.index(right) == nodes.index(left) + 1
    walled = roadmap()
    bottom = np.zeros((12, 16), bool)
    bottom[7:, 7:9] = True
    walled.add_obstacle(bottom)
    with pytest.raises(vcs.PlanningError) as err:
        walled.plan([0.0, 0.0], [7.0, 0.0])
    assert err.value.reason is vcs.PlanReason.DISCONNECTED


def _s_corridor(budget: int, *, offline: bool = False) -> tuple[MaskRoadmap, np.ndarray]:
    """A pixel robot at q = (x, y) is pixel (round(2 y), round(2 x)) of a 24 x 40 view.
    Sightings fill two rooms, x = 0 .. 3 and x = 16 .. 19 (y = 0 .. 11), joined to those one
    unit away; between them a wall (columns 8-31) with an S-shaped corridor through it, 7 px
    wide: along the top (rows 16-22) to x = 10, down (columns 14-20), along the bottom
    (rows 2-8) to the right room. No sighting stands in the corridor, and every straight
    motion between the rooms crosses the wall. Returns the roadmap and the wall."""
    left = [(x, y) for x in range(4) for y in range(12)]
    right = [(x, y) for x in range(16, 20) for y in range(12)]
    q = np.array(left + right, dtype=np.float64)
    wall = np.zeros((24, 40), bool)
    wall[:, 8:32] = True
    wall[16:23, 8:21] = False
    wall[2:23, 14:21] = False
    wall[2:9, 14:32] = False
    roadmap = _pixel_roadmap(q, shape=(24, 40), resolution=0.02)
    if offline:
        masks = unpack_masks(roadmap._node_bits[:, 0], (24, 40))
        roadmap.senses = NearestSightingSenses(q, masks, grow=0)
    roadmap.node_budget = budget
    roadmap.add_obstacle(wall)
    return roadmap, wall


def _on_wall(wall: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Ground truth of the pixel robot: which commands ``(n, 2)`` put it on a wall pixel."""
    pixel = np.floor(2 * np.atleast_2d(q) + 0.5).astype(int)
    return wall[pixel[:, 1], pixel[:, 0]]


def test_the_planner_adds_nodes_in_a_passage_the_sightings_miss():
    """The S-shaped corridor of :func:`_s_corridor`: the free graph leaves the rooms apart
    and no straight bridge between them is free, so with no pictures to spend on new nodes
    the plan is refused as disconnected. With them the planner pictures the robot at new
    commands in the gap, adds the free ones as nodes and plans through the corridor: the
    route never touches the wall (checked every 0.01 of a unit), nor does any added node."""
    roadmap, wall = _s_corridor(0)
    start, goal = [0.0, 10.0], [19.0, 2.0]
    assert not roadmap.segment_free([3.0, 10.0], [17.0, 10.0])
    with pytest.raises(vcs.PlanningError) as err:
        roadmap.plan(start, goal)
    assert err.value.reason is vcs.PlanReason.DISCONNECTED
    assert roadmap.added.size == 0

    roadmap, wall = _s_corridor(256)
    path = roadmap.plan(start, goal, shortcut=False)
    assert path.q[0].tolist() == start and path.q[-1].tolist() == goal
    added = roadmap.added
    assert path.new_nodes == added.size > 0
    assert roadmap.n_nodes == roadmap.n_sightings + added.size == 96 + added.size
    # The route runs through added nodes (ids past the sightings), in the corridor.
    through = path.nodes[path.nodes >= roadmap.n_sightings]
    assert (
        through.size > 0
        and np.all(roadmap.q[through, 0] > 4)
        and np.all(roadmap.q[through, 0] < 16)
    )
    steps = np.linspace(0.0, 1.0, 101)[:, None]
    dense = np.concatenate([a + steps * (b - a) for a, b in zip(path.q, path.q[1:], strict=False)])
    assert not _on_wall(wall, dense).any()
    assert not _on_wall(wall, roadmap.q[added]).any()
    assert roadmap.node_free[added].all()
    # The nodes stay for the next plan, which then needs no new ones ...
    again = roadmap.plan(start, goal)
    assert again.new_nodes == 0 and roadmap.added.size == added.size
    assert not _on_wall(
        wall,
        np.concatenate([a + steps * (b - a) for a, b in zip(again.q, again.q[1:], strict=False)]),
    ).any()
    # ... until an obstacle changes: their silhouettes were taken with the old ones in view.
    roadmap.add_obstacle(np.zeros((24, 40), bool))
    assert roadmap.added.size == 0 and roadmap.n_nodes == 96


def test_offline_planning_adds_no_nodes():
    """With the sightings' silhouettes for senses (no robot at hand) a new picture would only
    copy the nearest sighting's: the planner adds nothing and refuses the S corridor as
    disconnected, whatever its budget."""
    roadmap, _ = _s_corridor(256, offline=True)
    assert not roadmap.senses.at_hand
    with pytest.raises(vcs.PlanningError) as err:
        roadmap.plan([0.0, 10.0], [19.0, 2.0])
    assert err.value.reason is vcs.PlanReason.DISCONNECTED
    assert roadmap.added.size == 0 and roadmap.n_nodes == 96


def test_a_round_robot_may_touch_an_obstacles_corner():
    """The disk demo's refused start (0.3 px from the table's corner, free by its exact
    silhouette) as the camera pictured it: the disk's edge passes the table's corner as a
    staircase two pixels deep and shares the corner pixel alone, two pixels from the disk's
    inside. That is a touch (the rule before took it for overlap, as a shared pixel had to
    border the robot's inside); two pixels further right the disk reaches into the table's
    inside and is refused."""
    picture = [
        "RRR.................",
        "RRRR................",
        "RRRR................",
        "RRRRR...............",
        "RRRRXOOOOOOOOOOOOOOO",
        "RRRROOOOOOOOOOOOOOOO",
        "RRRROOOOOOOOOOOOOOOO",
        "RRRROOOOOOOOOOOOOOOO",
        "RRR.OOOOOOOOOOOOOOOO",
        "....OOOOOOOOOOOOOOOO",
        "....OOOOOOOOOOOOOOOO",
        "....OOOOOOOOOOOOOOOO",
        "....................",
    ]
    chars = np.array([list(row) for row in picture])
    robot, table = np.isin(chars, ["R", "X"]), np.isin(chars, ["O", "X"])
    roadmap = _pixel_roadmap(np.array([[0.0, 0.0], [1.0, 0.0]]), shape=robot.shape, resolution=0.1)
    roadmap.add_obstacle(table)
    assert not roadmap.silhouettes_free(robot, exact=True)
    assert roadmap.silhouettes_free(robot, contact=True)
    assert not roadmap.silhouettes_free(np.roll(robot, 2, axis=1), contact=True)
