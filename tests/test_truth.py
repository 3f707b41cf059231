"""vcs demo's judge of refused plans (vcs.app.truth) against independent references: a flood
fill of the 2-link arm's configuration space, and the scene's exact silhouettes."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

import vcs
from vcs.app.truth import GroundTruth
from vcs.world import Scene, demo_scene, sample


def test_the_truth_connects_what_a_flood_fill_connects_and_nothing_else():
    """The 2-link arm's box splits its joint space in two (a flood fill of a 160 x 160 grid
    of ``scene.collides``, 8-connected). Of random free pairs, the truth's roadmap on 1000
    sightings alone joins none that the fill leaves apart and most that it joins (15 of 17:
    the pictures' k-NN graph misses a passage); with its own finer grid the truth agrees
    with the fill on every pair."""
    scene = demo_scene("arm2")
    s = sample(demo_scene("arm2", obstacles=False), 1000, seed=0, progress=False)
    truth = GroundTruth(scene, s.q, vcs.Isomap(n_neighbors=10).fit(s.images).graph_)
    limits = scene.robot.joint_limits
    axes = [np.linspace(lo, hi, 160) for lo, hi in limits]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 2)
    free = ~np.array([scene.collides(q) for q in grid]).reshape(160, 160)
    labels, parts = ndimage.label(free, structure=np.ones((3, 3)))
    assert parts == 2

    def part(q: np.ndarray) -> int:
        cell = np.rint((q - limits[:, 0]) / (limits[:, 1] - limits[:, 0]) * 159).astype(int)
        return int(labels[cell[0], cell[1]])

    rng = np.random.default_rng(3)
    pairs = [scene.free_poses(rng, 2) for _ in range(30)]
    same = [part(a) == part(b) for a, b in pairs]
    on_roadmap = [truth.motion_free(a, b) or truth._roadmap_connects(a, b) for a, b in pairs]
    assert 0 < sum(same) < len(pairs)
    assert not any(j for j, s_ in zip(on_roadmap, same, strict=True) if not s_)
    assert sum(on_roadmap) >= 0.8 * sum(same)
    joined = [truth.connects(a, b) for a, b in pairs]
    assert joined == same
    a, b = next((a, b) for (a, b), s_ in zip(pairs, same, strict=True) if not s_)
    assert truth.judge(a, b, "disconnected") == "truly disconnected"
    a, b = next((a, b) for (a, b), j in zip(pairs, joined, strict=True) if j)
    assert truth.judge(a, b, "disconnected") == "planner: truth connects"
    blocked = next(q for q in scene.robot.sample_q(rng, 500) if scene.collides(q))
    assert truth.judge(blocked, b, "start_blocked") == "truly blocked"


def test_a_free_pose_hidden_in_every_view_is_one_the_cameras_cannot_tell():
    """The SCARA demo's refused start: truly free, yet its exact silhouette overlaps the
    pillar from the ceiling and from the side. With the ceiling camera alone a pose whose
    exact silhouette misses the obstacles there is not hidden."""
    base = demo_scene("scara")
    robot = base.robot
    scene = Scene(robot, base.obstacles, [robot.ceiling_camera(), robot.side_camera()])
    start = np.array([2.10717, 2.17588, 0.32312, -0.92669])
    q = robot.sample_q(np.random.default_rng(0), 50)
    truth = GroundTruth(scene, q, _one_edge(q))
    assert truth.free(start) and truth.hidden_in_every_view(start)
    assert truth.judge(start, q[0], "start_blocked") == "cameras cannot tell"
    ceiling = GroundTruth(Scene(robot, base.obstacles, [robot.ceiling_camera()]), q, _one_edge(q))
    obstacles = ceiling.scene.obstacle_mask(conservative=False)
    clear = next(
        p
        for p in q
        if ceiling.free(p)
        and not (ceiling.scene.robot_mask(p, conservative=False) & obstacles).any()
    )
    assert not ceiling.hidden_in_every_view(clear)


def _one_edge(q: np.ndarray) -> vcs.NeighbourhoodGraph:
    """A graph on ``q`` with one edge: the pose tests need nodes, not a roadmap."""
    return vcs.NeighbourhoodGraph.from_edges(len(q), [0], [1], [1.0])
