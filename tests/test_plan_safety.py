"""A returned plan never comes closer to an obstacle than the pictures allow.

The made-up robot is a bar, 10 x 3 pixels, that translates in the picture plane beside a box
that stands *in front* of it: where the bar passes behind the box the camera does not see it,
so its silhouette ends at the box's edge however deep the bar goes. That is how a real arm's
last link looks when it enters an obstacle (a KUKA iiwa's went 15 mm into a box, half a
pixel, behind a start 6.8 mm clear of it, sharing two pixels with it). Both are drawn with
sub-pixel geometry (8 x 8 samples a pixel) and segmented by a coverage threshold, as a
camera's background subtraction would; the ground truth is the rectangles' geometry.
"""

from __future__ import annotations

import numpy as np
import pytest

import vcs
from vcs.plan.roadmap import MaskRoadmap
from vcs.plan.senses import NearestSightingSenses
from vcs.space.graph import NeighbourhoodGraph

H, W, SAMPLES = 24, 32, 8
LENGTH, THICKNESS = 10.0, 3.0
#: The box: left, top, right, bottom (pixels; y grows down). Its edges fall between pixel
#: centres, so its edge pixels are part box, part whatever is behind.
BOX = (20.4, 8.3, 30.0, 24.0)
COVERED = 0.25  # a pixel this much covered differs from the background


def _coverage(inside) -> np.ndarray:
    ys = (np.arange(H * SAMPLES) + 0.5) / SAMPLES
    xs = (np.arange(W * SAMPLES) + 0.5) / SAMPLES
    x, y = np.meshgrid(xs, ys)
    return inside(x, y).reshape(H, SAMPLES, W, SAMPLES).mean(axis=(1, 3))


def _in_box(x, y):
    return (x >= BOX[0]) & (x <= BOX[2]) & (y >= BOX[1]) & (y <= BOX[3])


def _in_bar(q):
    tip, centre = q
    return lambda x, y: (x >= tip - LENGTH) & (x <= tip) & (np.abs(y - centre) <= THICKNESS / 2)


BOX_MASK = _coverage(_in_box) >= COVERED


def silhouette(q, in_front=_in_box) -> np.ndarray:
    """The bar as the camera sees it: its part in front of nothing, what stands in front of
    it (the box) hiding the rest."""
    bar = _in_bar(q)
    return _coverage(lambda x, y: bar(x, y) & ~in_front(x, y)) >= COVERED


def true_gap(q) -> float:
    """Pixels between the bar and the box (negative: how deep it is in)."""
    tip, centre = q
    below_top = BOX[1] - (centre + THICKNESS / 2)
    return float(max(BOX[0] - tip, below_top, (centre - THICKNESS / 2) - BOX[3]))


class _Camera:
    """The robot at hand: each look renders the bar and segments it."""

    n_cameras = 1
    mask_shape = (H, W)
    at_hand = True

    def __init__(self, in_front=_in_box):
        self.in_front = in_front

    def silhouettes(self, q):
        return silhouette(q, self.in_front)[None]


def _sightings(n: int, lo=(11, 2), hi=(30, 22), seed: int = 0):
    """Bar poses drawn uniformly, the silhouettes of an empty scene, and their k-NN graph."""
    q = np.random.default_rng(seed).uniform(lo, hi, size=(n, 2))
    d = np.linalg.norm(q[:, None] - q[None], axis=2)
    k = 8
    nearest = np.argsort(d, axis=1)[:, 1 : k + 1]
    rows = np.repeat(np.arange(n), k)
    graph = NeighbourhoodGraph.from_edges(n, rows, nearest.ravel(), d[rows, nearest.ravel()])
    masks = np.stack([silhouette(x, lambda x, y: np.zeros_like(x, bool)) for x in q])
    return q, masks, graph


def _roadmap(n: int = 900, margin: int = 1) -> MaskRoadmap:
    roadmap = MaskRoadmap(*_sightings(n), senses=_Camera(), margin=margin)
    roadmap.add_obstacle(BOX_MASK)
    return roadmap


def _brute_gap(robot: np.ndarray, obstacle: np.ndarray) -> int:
    """The chessboard pixels between two silhouettes, pixel pair by pixel pair: the empty
    pixels between them, or minus the depth of the robot's deepest pixel in the obstacle."""
    r, o = np.argwhere(robot), np.argwhere(obstacle)
    outside = np.argwhere(~obstacle)
    gaps = []
    for p in r:
        if obstacle[tuple(p)]:
            gaps.append(-int(np.abs(outside - p).max(axis=1).min()))
        else:
            gaps.append(int(np.abs(o - p).max(axis=1).min()) - 1)
    return min(gaps)


@pytest.fixture(scope="module")
def roadmap() -> MaskRoadmap:
    return _roadmap()


def test_a_motion_off_a_start_never_slides_behind_the_box(roadmap):
    """The 15 mm case. The start is 0.04 px clear of the box (as pictured, touching it);
    the straight motion to the goal passes the box's corner, the bar 0.45 px behind it for
    several poses, where its silhouette ends at the box's edge and shares no more pixels
    than the start's. The planner used to return that motion; now it goes round."""
    start, goal = np.array([20.363, 8.507]), np.array([21.183, 6.498])
    straight = start + np.linspace(0, 1, 200)[:, None] * (goal - start)
    assert 0 < true_gap(start) < 0.05 and true_gap(goal) > 0
    assert min(true_gap(x) for x in straight) < -0.4  # the straight motion goes 0.45 px in
    path = roadmap.plan(start, goal)
    dense = np.concatenate(
        [np.linspace(a, b, 20) for a, b in zip(path.q, path.q[1:], strict=False)]
    )
    assert min(true_gap(x) for x in dense) > 0


def test_every_pose_keeps_the_margin_but_the_ends_which_are_left_without_coming_closer(roadmap):
    """Starts within a pixel of the box, goals anywhere free: each returned path's poses
    keep the margin in their pictures, but those next to a start or goal within it, which
    are no closer than that end (chessboard pixels, counted pixel by pixel); and the path's
    clearance is the least of its poses'."""
    rng = np.random.default_rng(3)
    planned = 0
    margin = roadmap.margin
    for _ in range(40):
        start = np.array([rng.uniform(BOX[0] - 1.2, BOX[0]), rng.uniform(6.0, 12.0)])
        goal = np.array([rng.uniform(12, 19), rng.uniform(2, 22)])
        if true_gap(start) <= 0 or true_gap(goal) <= 0:
            continue
        try:
            path = roadmap.plan(start, goal)
        except vcs.PlanningError:
            continue
        planned += 1
        gaps = np.array([_brute_gap(silhouette(x), BOX_MASK) for x in path.q])
        assert path.clearance == {0: gaps.min()}
        inside = np.flatnonzero(gaps < margin)
        # Within the margin: a run off the start and a run into the goal, no closer than it.
        lead = inside[inside == np.arange(len(inside))]
        trail = np.setdiff1d(inside, lead)
        assert np.all(gaps[lead] >= gaps[0])
        if trail.size:
            assert np.array_equal(trail, np.arange(len(gaps) - len(trail), len(gaps)))
            assert np.all(gaps[trail] >= gaps[-1])
    assert planned >= 30


def test_clearance_reads_the_pixels_between_robot_and_obstacle(roadmap):
    """:meth:`MaskRoadmap.clearance` against the pixel-pair count, and against the node test
    it stands beside: a pose is free with a margin of m exactly where its clearance is m or
    more."""
    rng = np.random.default_rng(5)
    for _ in range(60):
        q = np.array([rng.uniform(14, 24), rng.uniform(4, 14)])
        masks = silhouette(q)[None]
        if not masks.any():
            continue
        gap = roadmap.clearance(masks)[0]
        assert gap == _brute_gap(masks[0], BOX_MASK)
        assert roadmap.silhouettes_free(masks) == (gap >= roadmap.margin)
    # A robot the camera does not see is no evidence of clearance.
    assert roadmap.clearance(np.zeros((1, H, W), bool)) == {0: -np.inf}


def test_a_blocked_start_says_the_pixels_it_shares_and_keeps_its_silhouettes(roadmap):
    """A start 1.2 px deep in the box, seen in front of it (nothing hides it): the refusal
    counts the pixels it shares with the box and how deep, as pixel-pair counting does, and
    carries the silhouettes it was judged by."""
    start = np.array([BOX[0] + 1.2, 10.0])
    seen = silhouette(start, lambda x, y: np.zeros_like(x, bool))
    camera = _Camera(in_front=lambda x, y: np.zeros_like(x, bool))
    in_view = MaskRoadmap(
        roadmap.q, roadmap._node_bits, roadmap.graph, senses=camera, mask_shape=(H, W)
    )
    in_view.add_obstacle(BOX_MASK)
    with pytest.raises(vcs.PlanningError) as err:
        in_view.plan(start, [14.0, 4.0])
    shared = int(np.count_nonzero(seen & BOX_MASK))
    depth = -_brute_gap(seen, BOX_MASK)
    assert err.value.reason is vcs.PlanReason.START_BLOCKED
    assert f"camera 0: {shared} px shared with obstacle 0, {depth} px deep" in str(err.value)
    np.testing.assert_array_equal(err.value.silhouettes, seen[None])


def test_offline_a_refusal_names_the_sighting_that_stood_in(roadmap):
    """Offline, a start 1.5 px or more clear of the box is judged by its nearest sighting, which
    overlaps the box: the refusal says so, names that sighting and how far its commands are,
    and does not call the pose itself blocked."""
    q, masks, graph = _sightings(40, seed=4)
    offline = MaskRoadmap(q, masks, graph, senses=NearestSightingSenses(q, masks, grow=1))
    offline.add_obstacle(BOX_MASK)
    scale = 1 / (q.max(axis=0) - q.min(axis=0))
    for start in np.random.default_rng(6).uniform([14, 9], [BOX[0] - 1.5, 22], size=(400, 2)):
        nearest = int(np.argmin((((q - start) * scale) ** 2).sum(axis=1)))
        if true_gap(start) > 1.5 and true_gap(q[nearest]) < 0:
            break
    else:
        pytest.fail("no clear start whose nearest sighting is in the box")
    with pytest.raises(vcs.PlanningError) as err:
        offline.plan(start, [14.0, 4.0])
    differ = np.max(np.abs(q[nearest] - start))
    assert err.value.reason is vcs.PlanReason.START_BLOCKED
    assert (
        f"judged by its nearest sighting ({nearest}, whose commands differ from it by up to "
        f"{differ:.3g})" in str(err.value)
    )
    assert "the pose itself may be free" in str(err.value)


def _slot(x, y):
    """Two boxes leaving a slot 4.8 px high (9.6 < y < 14.4) for x in [12, 16]."""
    return (x >= 12) & (x <= 16) & ((y <= 9.6) | (y >= 14.4))


def test_a_passage_narrower_than_the_margin_is_refused_at_that_margin_and_planned_below_it():
    """The 3 px bar fits the 4.8 px slot with 0.9 px to spare on each side: in the pictures
    its silhouette (4 rows) touches both boxes (0 px between), inside a 1 px margin. At
    margin 1 the refusal says it holds at this resolution and margin, and names the nearest
    miss; at margin 0 the plan goes through the slot, and the ground truth says it is
    free."""
    slot_mask = _coverage(_slot) >= COVERED
    start, goal = np.array([10.0, 12.0]), np.array([29.0, 12.0])

    def gap(q):
        tip, centre = q
        if tip < 12 or tip - LENGTH > 16:
            return np.inf
        return min(centre - THICKNESS / 2 - 9.6, 14.4 - centre - THICKNESS / 2)

    results = {}
    for margin in (1, 0):
        rm = MaskRoadmap(
            *_sightings(600, lo=(8, 2), hi=(32, 22), seed=2), senses=_Camera(_slot), margin=margin
        )
        rm.add_obstacle(slot_mask)
        try:
            results[margin] = rm.plan(start, goal)
        except vcs.PlanningError as exc:
            results[margin] = exc
    refusal = results[1]
    assert isinstance(refusal, vcs.PlanningError), "margin 1 must refuse the slot"
    assert refusal.reason is vcs.PlanReason.DISCONNECTED
    assert "at this resolution (steps of 2% of each joint's range) and margin (1 px)" in str(
        refusal
    )
    assert "nearest miss the planner pictured touches obstacle 0" in str(refusal)
    path = results[0]
    assert isinstance(path, vcs.RoadmapPath), f"margin 0 must plan the slot: {path}"
    dense = np.concatenate(
        [np.linspace(a, b, 20) for a, b in zip(path.q, path.q[1:], strict=False)]
    )
    assert min(gap(x) for x in dense) > 0
    assert path.min_clearance == 0  # it touches in the pictures, as the margin allows
