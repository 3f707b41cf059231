"""The Visual Roadmap: obstacles from pictures, a subdivision local planner, and paths
(paper, algorithm 2).

The roadmap's nodes are the sightings and its edges those of their k-NN graph. An obstacle is
known only by its silhouette in each camera. A node is deleted when its robot silhouette
overlaps the obstacle's in every view (Visual Collision Theorem: a pose whose silhouette misses
the obstacle in at least one view is free). Edges are checked by a local planner that moves the
robot to interpolated commands, looks, and tests the silhouettes, subdividing until the commands
of neighbouring checks differ by less than a resolution. Planning runs Dijkstra on what remains;
in lazy mode (as OMPL's LazyPRM) only the edges of candidate shortest paths are checked.

Nothing here knows the robot's geometry or kinematics: it sees masks and commands only.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray
from scipy.sparse.csgraph import dijkstra

from vcs import _core
from vcs.errors import InputError, PlanningError
from vcs.manifold import NeighbourhoodGraph

__all__ = ["VisualRoadmap", "RoadmapPath"]

#: Observes the robot at a command: what each camera sees, ``(n_cameras, H, W, 3)`` or
#: ``(H, W, 3)`` for one camera.
Observe = Callable[[NDArray[np.float64]], NDArray[np.uint8]]
#: Turns the cameras' images of the robot into its silhouettes, ``(n_cameras, H, W)`` bool.
Segment = Callable[[NDArray[np.uint8]], NDArray[np.bool_]]


@dataclass(frozen=True)
class RoadmapPath:
    """A planned motion.

    Attributes
    ----------
    nodes : ndarray of int64
        Roadmap node ids from the start's connection to the goal's (may be empty when start
        and goal connect directly).
    q : ndarray of shape (n_points, n_dof)
        Joint via-points for the controller: start, the interpolated points of every edge,
        and goal.
    length : float
        Length of the route in q (sum of euclidean steps).
    observations : int
        Pictures the local planner took for this query.
    """

    nodes: NDArray[np.int64]
    q: NDArray[np.float64]
    length: float
    observations: int


@dataclass
class _Obstacle:
    bits: NDArray[np.uint64]  # (n_cameras, n_words)
    node_hits: NDArray[np.bool_]  # (n_nodes, n_cameras)


@dataclass
class _Counters:
    observations: int = 0


class VisualRoadmap:
    """Roadmap on the sightings, with obstacles given as pictures.

    Parameters
    ----------
    q : array-like of shape (n_nodes, n_dof)
        The command of every node (the sightings' q).
    robot_masks : array-like of bool, shape (n_nodes, H, W) or (n_nodes, n_cameras, H, W)
        The robot's silhouette in every sighting, per camera (background subtraction,
        algorithm 2 step 1).
    graph : NeighbourhoodGraph
        The k-NN graph of the sightings (``Isomap.graph_``).
    observe : callable
        Moves the robot to a command and returns the cameras' images (the local planner's
        eyes).
    segment : callable
        Images of one observation to the robot's silhouettes, ``(n_cameras, H, W)`` bool.
    resolution : float, default=0.02
        The local planner subdivides an edge until neighbouring checked commands differ by
        less than this fraction of each joint's sighted range.
    margin : int, default=1
        Pixels by which obstacle silhouettes are dilated before any test: absorbs the
        quantisation of both silhouettes.
    """

    def __init__(
        self,
        q: ArrayLike,
        robot_masks: ArrayLike,
        graph: NeighbourhoodGraph,
        *,
        observe: Observe,
        segment: Segment,
        resolution: float = 0.02,
        margin: int = 1,
    ) -> None:
        self.q = np.ascontiguousarray(q, dtype=np.float64)
        if self.q.ndim != 2 or not np.isfinite(self.q).all():
            raise InputError(f"q must be a finite (n_nodes, n_dof) array, got shape {self.q.shape}")
        masks = np.asarray(robot_masks, dtype=bool)
        if masks.ndim == 3:
            masks = masks[:, None]
        if masks.ndim != 4 or len(masks) != len(self.q):
            raise InputError(
                f"robot_masks must be (n_nodes[, n_cameras], H, W) with n_nodes = {len(self.q)}, "
                f"got shape {np.shape(robot_masks)}"
            )
        if graph.n_nodes != len(self.q):
            raise InputError(f"graph has {graph.n_nodes} nodes, q has {len(self.q)} rows")
        if not 0 < resolution < 1:
            raise InputError(f"resolution must lie in (0, 1), got {resolution}")
        self.n_cameras = masks.shape[1]
        self.mask_shape = masks.shape[2:]
        flat = np.ascontiguousarray(masks.reshape(len(masks) * self.n_cameras, *self.mask_shape))
        self._node_bits = _core.pack_masks(flat.view(np.uint8)).reshape(
            len(masks), self.n_cameras, -1
        )
        self.graph = graph
        self.observe = observe
        self.segment = segment
        self.margin = int(margin)
        span = np.ptp(self.q, axis=0)
        self._step = resolution * np.where(span > 0, span, 1.0)
        self._obstacles: dict[int, _Obstacle] = {}
        self._next_id = 0
        self._edges_free: dict[tuple[int, int], bool] = {}

    # -- obstacles -------------------------------------------------------------------------

    def _obstacle_bits(self, masks: ArrayLike) -> NDArray[np.uint64]:
        m = np.asarray(masks, dtype=bool)
        if m.ndim == 2:
            m = m[None]
        if m.shape != (self.n_cameras, *self.mask_shape):
            raise InputError(
                f"obstacle masks must be ({self.n_cameras}, {self.mask_shape[0]}, "
                f"{self.mask_shape[1]}) (one per camera), got {np.shape(masks)}"
            )
        if self.margin > 0:
            kernel = np.ones((2 * self.margin + 1,) * 2, np.uint8)
            m = np.stack([cv2.dilate(c.astype(np.uint8), kernel) > 0 for c in m])
        return _core.pack_masks(np.ascontiguousarray(m).view(np.uint8))

    def add_obstacle(self, masks: ArrayLike) -> int:
        """Add an obstacle by its silhouette in each camera (``(n_cameras, H, W)`` bool, or
        ``(H, W)`` for one camera). Returns its id. The manifold is not refitted: only the
        node tests of this obstacle run (algorithm 2, step 2)."""
        bits = self._obstacle_bits(masks)
        hits = np.stack(
            [
                _core.overlap_any(np.ascontiguousarray(self._node_bits[:, c]), bits[c : c + 1])[
                    :, 0
                ]
                for c in range(self.n_cameras)
            ],
            axis=1,
        )
        oid = self._next_id
        self._next_id += 1
        self._obstacles[oid] = _Obstacle(bits, hits)
        # Edges found free may now be blocked; edges found blocked stay blocked.
        self._edges_free = {e: ok for e, ok in self._edges_free.items() if not ok}
        return oid

    def remove_obstacle(self, oid: int) -> None:
        """Remove an obstacle; edges found blocked are checked again when next needed."""
        if oid not in self._obstacles:
            raise InputError(f"no obstacle {oid}; obstacles are {sorted(self._obstacles)}")
        del self._obstacles[oid]
        self._edges_free = {e: ok for e, ok in self._edges_free.items() if ok}

    def move_obstacle(self, oid: int, masks: ArrayLike) -> int:
        """Replace an obstacle's silhouettes (it moved); returns the new id."""
        self.remove_obstacle(oid)
        return self.add_obstacle(masks)

    @property
    def node_free(self) -> NDArray[np.bool_]:
        """Nodes whose silhouette misses every obstacle in at least one view."""
        if not self._obstacles:
            return np.ones(len(self.q), dtype=bool)
        blocked_in_view = np.logical_or.reduce([o.node_hits for o in self._obstacles.values()])
        return ~blocked_in_view.all(axis=1)

    # -- the local planner -------------------------------------------------------------------

    def pose_free(self, q: ArrayLike, counters: _Counters | None = None) -> bool:
        """Move the robot to ``q``, look, and test its silhouettes against the obstacles."""
        qq = np.asarray(q, dtype=np.float64)
        images = np.asarray(self.observe(qq))
        if self.n_cameras == 1 and images.ndim == 3:
            images = images[None]
        masks = np.asarray(self.segment(images), dtype=bool).reshape(
            self.n_cameras, *self.mask_shape
        )
        if counters is not None:
            counters.observations += 1
        return self._masks_free(masks)

    def _masks_free(self, masks: NDArray[np.bool_]) -> bool:
        if not self._obstacles:
            return True
        bits = _core.pack_masks(np.ascontiguousarray(masks).view(np.uint8))
        for c in range(self.n_cameras):
            obstacles = np.stack([o.bits[c] for o in self._obstacles.values()])
            if not _core.overlap_any(bits[c : c + 1], obstacles).any():
                return True  # free in this view: free (Visual Collision Theorem)
        return False

    def _subdivision(self, qa: NDArray[np.float64], qb: NDArray[np.float64]) -> NDArray[np.float64]:
        """Interior points of the segment qa-qb in the order the planner tests them: the
        midpoint, then the quarter points, and so on (a collision near the middle of an edge
        is found after few pictures)."""
        levels = int(np.ceil(np.log2(max(np.max(np.abs(qb - qa) / self._step), 1.0))))
        n = 2**levels
        order = []
        for level in range(1, levels + 1):
            stride = n >> level
            order.extend(range(stride, n, 2 * stride))
        t = np.asarray(order, dtype=np.float64) / n
        return qa + t[:, None] * (qb - qa)

    def segment_free(self, qa: ArrayLike, qb: ArrayLike, counters: _Counters | None = None) -> bool:
        """Local planner: whether the straight motion qa -> qb in q is free, testing
        interpolated poses by subdivision (paper, section V-B)."""
        a, b = np.asarray(qa, dtype=np.float64), np.asarray(qb, dtype=np.float64)
        return all(self.pose_free(p, counters) for p in self._subdivision(a, b))

    def _edge_free(self, i: int, j: int, counters: _Counters) -> bool:
        key = (min(i, j), max(i, j))
        if key not in self._edges_free:
            self._edges_free[key] = self.segment_free(self.q[i], self.q[j], counters)
        return self._edges_free[key]

    def check_edges(self) -> int:
        """Eager mode: check every edge between free nodes now (algorithm 2, step 3).
        Returns the pictures taken."""
        counters = _Counters()
        free = self.node_free
        g = self.graph
        for i in np.flatnonzero(free):
            for j in g.neighbours(int(i)):
                if j > i and free[j]:
                    self._edge_free(int(i), int(j), counters)
        return counters.observations

    # -- planning ----------------------------------------------------------------------------

    def _free_graph(self) -> sp.csr_matrix:
        """The graph on free nodes without the edges found blocked, weighted by length in q."""
        free = self.node_free
        g = self.graph
        n = g.n_nodes
        rows = np.repeat(np.arange(n), np.diff(g.indptr))
        cols = g.indices
        keys = np.minimum(rows, cols) * n + np.maximum(rows, cols)
        blocked = np.fromiter(
            (a * n + b for (a, b), ok in self._edges_free.items() if not ok), dtype=np.int64
        )
        keep = free[rows] & free[cols] & ~np.isin(keys, blocked)
        weights = np.linalg.norm(self.q[rows[keep]] - self.q[cols[keep]], axis=1)
        # Zero-length edges (duplicate sightings) must survive as edges in a sparse matrix.
        weights = np.maximum(weights, 1e-12)
        return sp.csr_matrix((weights, (rows[keep], cols[keep])), shape=(n, n))

    def _connect(self, q: NDArray[np.float64], side: str, counters: _Counters, k: int) -> list[int]:
        """Free nodes that ``q`` reaches through the local planner, nearest first in q."""
        if not self.pose_free(q, counters):
            raise PlanningError(f"the {side} pose overlaps an obstacle in every view")
        free = np.flatnonzero(self.node_free)
        if free.size == 0:
            raise PlanningError("every roadmap node overlaps an obstacle: the roadmap is empty")
        order = free[np.argsort(np.linalg.norm(self.q[free] - q, axis=1))[:k]]
        reached = [int(i) for i in order if self.segment_free(q, self.q[i], counters)]
        if not reached:
            raise PlanningError(
                f"the {side} pose is cut off: none of its {len(order)} nearest free nodes can be "
                "reached without overlapping an obstacle"
            )
        return reached

    def plan(
        self,
        start: ArrayLike,
        goal: ArrayLike,
        *,
        mode: Literal["lazy", "eager"] = "lazy",
        n_connect: int = 10,
    ) -> RoadmapPath:
        """Plan from command ``start`` to command ``goal`` (algorithm 2, steps 4-6).

        Start and goal are each joined to free nodes near them by the local planner; Dijkstra
        runs on the free graph; in ``"lazy"`` mode only the edges of a candidate path are
        checked, blocked ones are deleted and the search repeats.

        Raises
        ------
        PlanningError
            Start or goal overlaps the obstacles, cannot reach any free node, or the two are
            cut off from each other (the message says which).
        InputError
            Start or goal of the wrong length or non-finite, or start equal to goal.
        """
        qs, qg = (self._command(x, name) for x, name in ((start, "start"), (goal, "goal")))
        if np.array_equal(qs, qg):
            raise InputError("start equals goal: there is nothing to plan")
        if mode not in ("lazy", "eager"):
            raise InputError(f"mode must be 'lazy' or 'eager', got {mode!r}")
        counters = _Counters()
        lazy = mode == "lazy"
        if not lazy:
            self.check_edges()
        if self.segment_free(qs, qg, counters) and self.pose_free(qg, counters):
            return self._path([], qs, qg, counters)
        starts = self._connect(qs, "start", counters, n_connect)
        goals = self._connect(qg, "goal", counters, n_connect)
        while True:
            graph = self._free_graph()
            dist, pred, source = dijkstra(
                graph, directed=False, indices=starts, return_predecessors=True, min_only=True
            )
            reachable = [g for g in goals if np.isfinite(dist[g])]
            if not reachable:
                raise PlanningError(self._cut_off_reason(graph, starts, goals))
            end = min(reachable, key=lambda g: dist[g] + np.linalg.norm(self.q[g] - qg))
            nodes = [end]
            while nodes[-1] != source[end]:
                nodes.append(int(pred[nodes[-1]]))
            nodes.reverse()
            blocked = [
                (a, b)
                for a, b in zip(nodes, nodes[1:], strict=False)
                if not self._edge_free(a, b, counters)
            ]
            if not blocked:
                return self._path(nodes, qs, qg, counters)

    def _cut_off_reason(self, graph: sp.csr_matrix, starts: list[int], goals: list[int]) -> str:
        from scipy.sparse.csgraph import connected_components

        _, labels = connected_components(graph, directed=False)
        size = np.bincount(labels)
        return (
            "no path: the start's free region has "
            f"{int(size[labels[starts[0]]])} nodes and the goal's "
            f"{int(size[labels[goals[0]]])}, and no free edge joins them"
        )

    def _command(self, q: ArrayLike, name: str) -> NDArray[np.float64]:
        qq = np.asarray(q, dtype=np.float64).ravel()
        if qq.shape != (self.q.shape[1],) or not np.isfinite(qq).all():
            raise InputError(
                f"{name} must be {self.q.shape[1]} finite joint values, got {np.asarray(q)!r}"
            )
        return qq

    def _path(self, nodes: Sequence[int], qs: NDArray, qg: NDArray, c: _Counters) -> RoadmapPath:
        waypoints = [qs, *(self.q[i] for i in nodes), qg]
        points = [qs]
        for a, b in zip(waypoints, waypoints[1:], strict=False):
            inner = self._subdivision(a, b)
            t = np.argsort(np.linalg.norm(inner - a, axis=1))
            points.extend(inner[t])
            points.append(b)
        q = np.asarray(points)
        length = float(np.sum(np.linalg.norm(np.diff(q, axis=0), axis=1)))
        return RoadmapPath(np.asarray(nodes, dtype=np.int64), q, length, c.observations)
