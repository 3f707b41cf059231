"""What the simulator says of a plan the Visual Roadmap refused: the judge of ``vcs demo``'s
failures.

A refusal is one of three things:

* **the truth agrees**: the start or goal truly collides, or no truly free route joins the
  pair (on the sightings' k-NN graph with nodes and edges judged by ``scene.collides``, as
  ``benches/roadmap_eval.py`` judges its pairs, and for a robot of two joints on a
  flood-filled grid of its joint space too, which finds the passages the sightings miss);
* **the cameras cannot tell**: the pose is truly free, but its exact silhouette (pixel
  centres) overlaps the obstacles' in every view, so no picture can prove it free (the
  Visual Collision Theorem needs one view in which they miss);
* **the planner's own**: the truth connects a pair the planner refused for any other cause.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage
from scipy.sparse.csgraph import dijkstra

from vcs._joints import joint_span
from vcs.space.graph import NeighbourhoodGraph
from vcs.world import BaseScene

__all__ = ["GroundTruth", "Verdict", "VERDICTS"]

#: How a refusal stands against the ground truth.
Verdict = Literal[
    "truly blocked", "truly disconnected", "cameras cannot tell", "planner: truth connects"
]
VERDICTS: tuple[Verdict, ...] = (
    "truly blocked",
    "truly disconnected",
    "cameras cannot tell",
    "planner: truth connects",
)

#: Reasons that refuse the start or goal pose itself.
_POSE_REASONS = ("start_blocked", "goal_blocked", "not_visible")

#: Cells per joint of the flood-filled grid of a two-joint robot (40 000 collision tests,
#: about 10 s for the 2-link arm).
_GRID = 200


class GroundTruth:
    """``scene.collides`` on poses, straight motions and the sightings' k-NN graph.

    Parameters
    ----------
    scene : BaseScene
        The scene with its obstacles.
    q : array-like of shape (n_sightings, n_dof)
        The sightings' commands: the nodes of the truth's roadmap.
    graph : NeighbourhoodGraph
        Their k-NN graph (the planner's).
    resolution : float, default=0.01
        Motions are checked every this share of each joint's sighted range (twice as fine as
        the planner's default).
    n_connect : int, default=10
        Start and goal join the truly reachable among this many nearest truly free nodes.
    """

    def __init__(
        self,
        scene: BaseScene,
        q: ArrayLike,
        graph: NeighbourhoodGraph,
        *,
        resolution: float = 0.01,
        n_connect: int = 10,
    ) -> None:
        self.scene = scene
        self.q = np.asarray(q, dtype=np.float64)
        self.step = resolution * joint_span(self.q)
        self.n_connect = int(n_connect)
        self.node_free = np.array([not scene.collides(p) for p in self.q])
        rows = np.repeat(np.arange(graph.n_nodes), np.diff(graph.indptr))
        keep = (rows < graph.indices) & self.node_free[rows] & self.node_free[graph.indices]
        self._rows, self._cols = rows[keep], graph.indices[keep]
        # Edge -> truly free, filled lazily: a query checks only the edges of its candidates.
        self._edges: dict[tuple[int, int], bool] = {}
        self._grid: NDArray[np.int32] | None = None

    def free(self, q: ArrayLike) -> bool:
        """Whether the robot at ``q`` is clear of the obstacles."""
        return not self.scene.collides(np.asarray(q, dtype=np.float64))

    def motion_free(self, qa: ArrayLike, qb: ArrayLike) -> bool:
        """Whether every pose of the straight motion ``qa -> qb`` is free, checked at the
        resolution (its ends included)."""
        a, b = np.asarray(qa, dtype=np.float64), np.asarray(qb, dtype=np.float64)
        n = int(np.ceil(np.max(np.abs(b - a) / self.step))) + 1
        t = np.linspace(0.0, 1.0, max(n, 2))[:, None]
        return all(self.free(p) for p in a + t * (b - a))

    def hidden_in_every_view(self, q: ArrayLike) -> bool:
        """Whether the robot's exact silhouette at ``q`` (pixel centres) shares a pixel with
        the obstacles' in every camera: then no picture proves the pose free."""
        robot = np.asarray(self.scene.robot_mask(q, conservative=False), dtype=bool)
        obstacles = np.asarray(self.scene.obstacle_mask(conservative=False), dtype=bool)
        shape = obstacles.shape[-2:]
        robot, obstacles = robot.reshape(-1, *shape), obstacles.reshape(-1, *shape)
        return bool(np.all(np.any(robot & obstacles, axis=(1, 2))))

    def _edge_free(self, i: int, j: int) -> bool:
        key = (min(i, j), max(i, j))
        if key not in self._edges:
            self._edges[key] = self.motion_free(self.q[i], self.q[j])
        return self._edges[key]

    def _reachable(self, q: NDArray[np.float64]) -> list[int]:
        ids = np.flatnonzero(self.node_free)
        order = ids[np.argsort(np.linalg.norm(self.q[ids] - q, axis=1))[: self.n_connect]]
        return [int(i) for i in order if self.motion_free(q, self.q[i])]

    def connects(self, qa: ArrayLike, qb: ArrayLike) -> bool:
        """Whether a truly free route joins ``qa`` to ``qb``: the straight motion, one
        through the truth's roadmap (lazily: the edges of each shortest candidate are
        checked, blocked ones dropped, and the search repeats), or for a robot of two
        joints the same part of the flood-filled grid of its joint space (4-connected
        cells whose centres are free)."""
        a, b = np.asarray(qa, dtype=np.float64), np.asarray(qb, dtype=np.float64)
        if not (self.free(a) and self.free(b)):
            return False
        if self.motion_free(a, b) or self._roadmap_connects(a, b):
            return True
        grid = self._grid_parts()
        if grid is None:
            return False
        ca, cb = self._cell(a), self._cell(b)
        return bool(grid[ca] != 0 and grid[ca] == grid[cb])

    def _grid_parts(self) -> NDArray[np.int32] | None:
        """The flood fill's labels of the free cells (0: colliding), for two joints."""
        limits = getattr(self.scene.robot, "joint_limits", None)
        if limits is None or np.shape(limits) != (2, 2):
            return None
        if self._grid is None:
            axes = [np.linspace(lo, hi, _GRID) for lo, hi in np.asarray(limits)]
            cells = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 2)
            free = np.array([self.free(q) for q in cells]).reshape(_GRID, _GRID)
            self._grid = ndimage.label(free)[0]
        return self._grid

    def _cell(self, q: NDArray[np.float64]) -> tuple[int, int]:
        limits = np.asarray(self.scene.robot.joint_limits, dtype=np.float64)
        share = (q - limits[:, 0]) / (limits[:, 1] - limits[:, 0])
        i, j = np.clip(np.rint(share * (_GRID - 1)).astype(int), 0, _GRID - 1)
        return int(i), int(j)

    def _roadmap_connects(self, a: NDArray[np.float64], b: NDArray[np.float64]) -> bool:
        starts, goals = self._reachable(a), self._reachable(b)
        if not starts or not goals:
            return False
        n = len(self.q)
        while True:
            ok = np.array([self._edges.get((int(i), int(j)), True) for i, j in self._pairs()])
            r, c = self._rows[ok], self._cols[ok]
            w = np.maximum(np.linalg.norm(self.q[r] - self.q[c], axis=1), 1e-12)
            graph = sp.csr_matrix((w, (r, c)), shape=(n, n))
            dist, pred = dijkstra(graph, directed=False, indices=starts, return_predecessors=True)
            best = np.unravel_index(np.argmin(dist[:, goals]), (len(starts), len(goals)))
            if not np.isfinite(dist[best[0], goals[best[1]]]):
                return False
            route, node = [goals[best[1]]], goals[best[1]]
            while node != starts[best[0]]:
                node = int(pred[best[0], node])
                route.append(node)
            if all(self._edge_free(i, j) for i, j in zip(route, route[1:], strict=False)):
                return True

    def _pairs(self) -> zip[tuple[np.int64, np.int64]]:
        return zip(self._rows, self._cols, strict=True)

    def judge(self, qa: ArrayLike, qb: ArrayLike, reason: str) -> Verdict:
        """How a refusal of the pair ``qa -> qb`` for ``reason`` (a
        :class:`~vcs.errors.PlanReason` value) stands against the truth."""
        a, b = np.asarray(qa, dtype=np.float64), np.asarray(qb, dtype=np.float64)
        if not (self.free(a) and self.free(b)):
            return "truly blocked"
        if reason in _POSE_REASONS:
            pose = a if reason.startswith("start") else b
            if reason == "not_visible" or self.hidden_in_every_view(pose):
                return "cameras cannot tell"
            return "planner: truth connects" if self.connects(a, b) else "truly disconnected"
        return "planner: truth connects" if self.connects(a, b) else "truly disconnected"
