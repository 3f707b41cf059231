"""The Visual Roadmap on silhouettes and commands: obstacles as masks, a subdivision local
planner, and paths (paper, algorithm 2).

The roadmap's nodes are the sightings and its edges those of their k-NN graph. An obstacle is
known only by its silhouette in each camera. A node is deleted when its robot silhouette
overlaps the obstacle's in every view (Visual Collision Theorem: a pose whose silhouette misses
the obstacle in at least one view is free). Edges are checked by a local planner that has the
robot's senses (:mod:`vcs.plan.senses`) look at interpolated commands and tests the
silhouettes, subdividing until the commands of neighbouring checks differ by less than a
resolution. Planning runs Dijkstra on what remains; in lazy mode (as OMPL's LazyPRM) only the
edges of candidate shortest paths are checked.

Where the free graph leaves the start apart from the goal, the planner first tries straight
motions between the nearest nodes of the two parts (bridges); and with the robot at hand it
then takes pictures at new commands in the gap between the parts and adds the free ones as
nodes of their own (:meth:`MaskRoadmap.plan`), as a PRM grows its roadmap where it is thin.

As in OMPL, where a planner consults a ``StateValidityChecker`` and a ``MotionValidator``, the
roadmap keeps the two tests apart: :meth:`MaskRoadmap.silhouettes_free` and
:meth:`MaskRoadmap.pose_free` judge one pose, :meth:`MaskRoadmap.segment_free` a motion.

Nothing here knows the robot's geometry or kinematics: it sees masks and commands only. Edges
are straight in q by default; given the sensorimotor maps they follow the straight line in the
VCS instead, mapped back through ``f^-1``, which keeps a closed chain (the two-arm carrier)
closed along the way.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Literal

import cv2
import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from vcs import _core
from vcs._joints import joint_span
from vcs.errors import InputError, PlanningError, PlanReason
from vcs.plan.senses import CameraSenses, LocatingSenses, Observe, Segment, Senses
from vcs.sense.masks import dilate_masks, erode_masks, unpack_masks
from vcs.space.graph import NeighbourhoodGraph

__all__ = ["MaskRoadmap", "VisualRoadmap", "RoadmapPath", "Reach", "Observe", "Segment"]

#: Waypoints ahead that shortcutting tries to jump to (furthest first).
_SHORTCUT_WINDOW = 12

#: How far (pixels, beyond the margin) the robot's silhouette may move from its own start or
#: goal while a motion leaves the margin. Inside the margin a picture cannot tell a pose that
#: clears the obstacle by a sliver from one that grazes it, so only the poses next to one the
#: robot truly stands in are trusted (a box carried along a hole's edge at constant margin
#: depth is free as pictured and collides).
_ESCAPE_PIXELS = 1.5
#: And at most this many poses, for a joint that moves the robot without moving its picture.
_ESCAPE_STEPS = 16

#: When the free graph cuts the start off from the goal, the local planner tries straight
#: motions between the nearest nodes of the two parts, at most this many per plan...
_BRIDGE_TRIES = 32
#: ... joining nodes at most this many times the longest k-NN edge apart (commands scaled by
#: their ranges). The k-NN graph joins each sighting to its nearest in the picture; near an
#: obstacle the margin deletes some, and a pocket of free nodes may hang on edges through
#: the margin while a longer straight motion beside it is free (2-link arm, 3 of 108 pairs).
_BRIDGE_REACH = 3.0

#: Pictures the planner may take per plan to add nodes in a passage the sightings miss (the
#: new poses and the motions that join them): the default ``node_budget``. About three plans'
#: worth of pictures on the built-in scenes (a lazy plan takes 20 to 160).
_NODE_PICTURES = 256
#: A new node's command is chosen toward a target this often among the other part's nodes
#: nearest to the gap (RRT-Connect's goal bias), else uniformly in the box round the gap.
_NODE_GOAL_BIAS = 0.5
#: The other part's nearest nodes a new node tries to join, at most one k-NN edge away.
_NODE_JOIN = 3
#: Added nodes at most, as a share of the sightings, until an obstacle changes: each pair
#: that is truly cut off spends the whole budget, and the roadmap must not grow without end.
_NODE_SHARE = 1.0

#: A sensorimotor map applied to rows: ``(m, n_dof) -> (m, dof)`` or back.
Map = Callable[[NDArray[np.float64]], NDArray[np.float64]]


@dataclass(frozen=True)
class RoadmapPath:
    """A planned motion.

    Attributes
    ----------
    nodes : ndarray of int64
        Roadmap node ids from the start's connection to the goal's (may be empty when start
        and goal connect directly). Ids below the roadmap's ``n_sightings`` are sightings;
        those at or past it are nodes the planner added from new pictures
        (:attr:`MaskRoadmap.added`), whose commands are ``roadmap.q[id]``.
    q : ndarray of shape (n_points, n_dof)
        Joint via-points for the controller: start, the interpolated points of every edge,
        and goal.
    length : float
        Length of the route in q (sum of euclidean steps).
    observations : int
        Pictures the local planner took for this query.
    v : ndarray of shape (n_points, dof) or None
        The via-points in the VCS, ``f(q)``, when the roadmap knows the maps (an
        i-representation's always does).
    new_nodes : int
        Nodes this plan added to the roadmap (their pictures count in ``observations``).
    clearance : mapping of int to float
        Per obstacle id, the fewest pixels the pictures showed between the robot and the
        obstacle at any pose the local planner checked along the path, start and goal
        included, in the view that frees each pose (chessboard pixels between the two
        silhouettes: 0 where they touch, negative where they share pixels, ``-n`` for a
        pose ``n`` pixels deep). Every pose but the start and goal keeps at least the
        roadmap's ``margin``; a start or goal within it is left without coming closer.
    """

    nodes: NDArray[np.int64]
    q: NDArray[np.float64]
    length: float
    observations: int
    v: NDArray[np.float64] | None = None
    new_nodes: int = 0
    clearance: Mapping[int, float] = field(default_factory=dict)

    @property
    def min_clearance(self) -> float:
        """The smallest of :attr:`clearance` (pixels), ``inf`` with no obstacles."""
        return min(self.clearance.values(), default=float("inf"))


@dataclass(frozen=True)
class Reach:
    """Poses that touch a target, and a plan to the nearest of them along the roadmap.

    Attributes
    ----------
    touching : ndarray of int64
        Free roadmap nodes whose silhouette (or chosen part) touches the target in every view.
    node : int
        The one the path ends at.
    path : RoadmapPath
    """

    touching: NDArray[np.int64]
    node: int
    path: RoadmapPath


@dataclass(frozen=True)
class _End:
    """An end of a motion: its command and, when the maps are known, its VCS coordinates.
    ``own`` marks the robot's own start or goal (not a roadmap node): it may stand within
    the safety margin of an obstacle, and a motion from it may leave the margin."""

    q: NDArray[np.float64]
    v: NDArray[np.float64] | None
    own: bool = False
    # An own pose's silhouettes, once looked at: every motion from it starts from them.
    masks: NDArray[np.bool_] | None = field(default=None, compare=False, repr=False)


@dataclass
class _Obstacle:
    bits: NDArray[np.uint64]  # (n_cameras, n_words), grown by the margin
    node_hits: NDArray[np.bool_]  # (n_nodes, n_cameras)
    exact_bits: NDArray[np.uint64]  # (n_cameras, n_words), as given
    given: NDArray[np.bool_]  # (n_cameras, H, W)
    core: NDArray[np.bool_]  # (n_cameras, H, W): as given less its one-pixel edge
    near_core: NDArray[np.bool_]  # (n_cameras, H, W): the core grown by a pixel
    grown: NDArray[np.bool_]  # (n_cameras, H, W): as given and its margin
    gap: NDArray[np.int32]  # (n_cameras, H, W): _gap_field of the silhouette as given


def _gap_field(masks: NDArray[np.bool_]) -> NDArray[np.int32]:
    """Per ``(H, W)`` obstacle silhouette, the clearance a robot pixel at each place has:
    outside, the pixels between it and the nearest obstacle pixel (chessboard distance less
    one: 0 beside it); inside, minus its depth (-1 on the obstacle's edge). A silhouette
    clears the obstacle with a margin of ``m`` pixels (the dilation by a square of side
    ``2 m + 1`` that node tests use) exactly where its pixels' least value is ``m`` or more.
    A view without the obstacle reads a large clearance everywhere."""
    out = np.empty(masks.shape, dtype=np.int32)
    far = int(sum(masks.shape[1:]))
    for c, m in enumerate(masks):
        if not m.any():
            out[c] = far
            continue
        outside = cv2.distanceTransform((~m).astype(np.uint8), cv2.DIST_C, 3)
        # An obstacle over the whole view has no outside to measure depth to.
        inside = np.minimum(cv2.distanceTransform(m.astype(np.uint8), cv2.DIST_C, 3), far)
        out[c] = np.where(m, -inside, outside - 1).astype(np.int32)
    return out


#: Per obstacle id, the least clearance (pixels) of the poses a check looked at.
Gaps = dict[int, float]


def _least(a: Gaps, b: Gaps) -> Gaps:
    return {o: min(a.get(o, np.inf), b.get(o, np.inf)) for o in a.keys() | b.keys()}


def _motion_key(a: _End, b: _End) -> tuple[bytes, bytes]:
    """A motion's ends, in either direction."""
    x, y = a.q.tobytes(), b.q.tobytes()
    return (x, y) if x <= y else (y, x)


def _leaves(before: NDArray[np.bool_], now: NDArray[np.bool_], zone: NDArray[np.bool_]) -> bool:
    """Whether a silhouette, one step on from ``before``, shows the robot leaving the
    obstacles' ``zone`` (their pixels and margin): no pixel in the zone that was not in it
    before, and either fewer there, or as many with no pixel of the robot lost anywhere. A
    robot that slides behind an obstacle keeps the same pixels at its edge and loses them
    where it comes from; one that draws back from it loses them at the edge first."""
    was, near = before & zone, now & zone
    if np.any(near & ~was):
        return False
    return bool(np.count_nonzero(near) < np.count_nonzero(was) or not np.any(before & ~now))


@dataclass
class _Counters:
    observations: int = 0
    new_nodes: int = 0
    # The clearances of the motions this plan found free, by their ends' commands.
    motions: dict[tuple[bytes, bytes], Gaps] = field(default_factory=dict)
    # The blocked pose this plan pictured clearest of the obstacles: (pixels, obstacle id).
    near_miss: tuple[float, int] | None = None

    def blocked(self, gaps: Gaps) -> None:
        """Keep a blocked pose's clearance if it is the nearest miss yet."""
        if gaps:
            oid = min(gaps, key=lambda o: gaps[o])
            if self.near_miss is None or gaps[oid] > self.near_miss[0]:
                self.near_miss = (gaps[oid], oid)


@dataclass
class _Side:
    """One end of a plan and the roadmap nodes a route may leave it by (the start's) or
    arrive at it by (the goal's), with the route's remaining cost from each.

    A start or goal is joined to its nearest free nodes by the local planner, whose pictures
    are the plan's cost: in lazy mode each join is checked only when a candidate route uses
    it (``unchecked``), as the roadmap's own edges are. Nodes found cut off are dropped, so
    the route found is the one checking every join first would give, for fewer pictures
    (the Panda demo's 60 plans took 2274 pictures joining every node first, 1462 so)."""

    end: _End | None  # None when the nodes are the ends themselves (reach's targets)
    name: str
    nodes: list[int]
    cost: NDArray[np.float64]
    unchecked: set[int]
    taken: int  # nearest free nodes the end was offered, for the message


class MaskRoadmap:
    """Roadmap on the sightings' silhouettes and commands, with obstacles given as masks.

    Parameters
    ----------
    q : array-like of shape (n_nodes, n_dof)
        The command of every node (the sightings' q).
    robot_masks : array-like of bool, shape (n_nodes, H, W) or (n_nodes, n_cameras, H, W)
        The robot's silhouette in every sighting, per camera (background subtraction,
        algorithm 2 step 1).
    graph : NeighbourhoodGraph
        The k-NN graph of the sightings (``Isomap.graph_``).
    senses : Senses, optional
        How the local planner sees the robot at a command (:mod:`vcs.plan.senses`): a
        :class:`~vcs.plan.senses.CameraSenses` moves it and looks, a
        :class:`~vcs.plan.senses.NearestSightingSenses` plans offline. Senses that also
        locate pictures (:class:`~vcs.plan.senses.LocatingSenses`) let :meth:`plan` and
        :meth:`reach` take pictures of the robot as start and goal (visual querying). They
        must see ``n_cameras`` views of ``(H, W)``, as ``robot_masks``.
    observe, segment : callable, optional
        Instead of ``senses``: ``q -> images`` (moves the robot and returns the cameras'
        images) and ``images -> (n_cameras, H, W)`` bool silhouettes, the
        :class:`~vcs.plan.senses.CameraSenses` these two make.
    resolution : float, default=0.02
        The local planner subdivides an edge until neighbouring checked commands differ by
        less than this fraction of each joint's sighted range.
    margin : int, default=1
        Pixels by which obstacle silhouettes are dilated before any test: absorbs the
        quantisation of both silhouettes.
    v : array-like of shape (n_nodes, dof), optional
        VCS coordinates of the nodes. With ``maps`` it makes edges straight in the VCS.
    maps : (forward, inverse), optional
        ``f: q -> v`` and ``f^-1: v -> q`` on rows. Edges then follow ``f^-1`` of the straight
        line in the VCS, corrected to meet both ends' commands exactly.
    mask_shape : (H, W), optional
        Given, ``robot_masks`` are already packed bitmasks, uint64 ``(n_nodes[, n_cameras],
        words)`` as :func:`vcs.sense.masks.pack_masks` makes them (a sighting store's): a
        large roadmap then never holds its silhouettes unpacked.
    node_budget : int, default=256
        Pictures a plan may take to add nodes where the free graph leaves the start apart
        from the goal and no straight bridge joins them. Only senses with the robot at hand
        (``senses.at_hand``, :class:`~vcs.plan.senses.CameraSenses`) add nodes; 0 never
        does. The added nodes stay until an obstacle changes, at most as many as the
        sightings.

    Raises
    ------
    InputError
        Inconsistent shapes, both or neither of ``senses`` and ``observe``/``segment``, or
        senses that see other cameras or another mask size than ``robot_masks``.
    """

    def __init__(
        self,
        q: ArrayLike,
        robot_masks: ArrayLike,
        graph: NeighbourhoodGraph,
        *,
        senses: Senses | None = None,
        observe: Observe | None = None,
        segment: Segment | None = None,
        resolution: float = 0.02,
        margin: int = 1,
        v: ArrayLike | None = None,
        maps: tuple[Map, Map] | None = None,
        mask_shape: tuple[int, int] | None = None,
        node_budget: int = _NODE_PICTURES,
    ) -> None:
        self.q = np.ascontiguousarray(q, dtype=np.float64)
        if self.q.ndim != 2 or not np.isfinite(self.q).all():
            raise InputError(f"q must be a finite (n_nodes, n_dof) array, got shape {self.q.shape}")
        if mask_shape is not None:
            # Already packed (a sighting store's masks): (n_nodes[, n_cameras], n_words).
            bits = np.asarray(robot_masks)
            if bits.ndim == 2:
                bits = bits[:, None]
            words = -(-int(mask_shape[0]) * int(mask_shape[1]) // 64)
            if bits.dtype != np.uint64 or bits.ndim != 3 or bits.shape[::2] != (len(self.q), words):
                raise InputError(
                    f"packed robot_masks must be uint64 (n_nodes[, n_cameras], {words}) for "
                    f"{tuple(mask_shape)} masks and n_nodes = {len(self.q)}, got "
                    f"{bits.dtype} {np.shape(robot_masks)}"
                )
            n_cameras, shape = bits.shape[1], (int(mask_shape[0]), int(mask_shape[1]))
        else:
            masks = np.asarray(robot_masks, dtype=bool)
            if masks.ndim == 3:
                masks = masks[:, None]
            if masks.ndim != 4 or len(masks) != len(self.q):
                raise InputError(
                    f"robot_masks must be (n_nodes[, n_cameras], H, W) with n_nodes = "
                    f"{len(self.q)}, got shape {np.shape(robot_masks)}"
                )
            n_cameras, shape = masks.shape[1], (masks.shape[2], masks.shape[3])
        if graph.n_nodes != len(self.q):
            raise InputError(f"graph has {graph.n_nodes} nodes, q has {len(self.q)} rows")
        if not 0 < resolution < 1:
            raise InputError(f"resolution must lie in (0, 1), got {resolution}")
        if int(node_budget) < 0:
            raise InputError(f"node_budget must be at least 0, got {node_budget}")
        if (
            isinstance(margin, bool)
            or not isinstance(margin, int | np.integer)
            or not 0 <= margin <= max(shape)
        ):
            # Past the picture's side every pose is in every obstacle's margin; the dilation
            # a margin of a million asked for was 3.6 TiB.
            raise InputError(
                f"margin must be a whole number of pixels from 0 to {max(shape)} (the "
                f"silhouettes' larger side), got {margin!r}"
            )
        self.node_budget = int(node_budget)
        self.resolution = float(resolution)
        self._n_sightings = len(self.q)
        # Draws the commands of added nodes: seeded, so that a plan is repeatable.
        self._rng = np.random.default_rng(0)
        self.n_cameras: int = int(n_cameras)
        self.mask_shape: tuple[int, int] = shape
        if mask_shape is not None:
            self._node_bits = np.ascontiguousarray(bits)
        else:
            self._node_bits = self._pack_nodes(masks, "robot_masks")
        self.graph = graph
        self.margin = int(margin)
        self._step = resolution * joint_span(self.q)
        # The commands the robot was sighted at bound every command it is sent: a located
        # pose or a point of f^-1 may stray past them (past a joint limit, even).
        self._q_lo, self._q_hi = self.q.min(axis=0), self.q.max(axis=0)
        self._sighted: tuple[cKDTree, NDArray[np.float64], float] | None = None
        self._obstacles: dict[int, _Obstacle] = {}
        self._next_id = 0
        self._edges_free: dict[tuple[int, int], bool] = {}
        # The clearances of the edges found free (per obstacle, pixels), for the paths.
        self._edge_gaps: dict[tuple[int, int], Gaps] = {}
        # Edges the planner added between parts the k-NN graph left apart (bridges), and
        # those of the nodes it added.
        self._bridges: set[tuple[int, int]] = set()
        if (v is None) != (maps is None):
            raise InputError("v and maps go together: give both or neither")
        self.v: NDArray[np.float64] | None = None
        self._maps = maps
        if v is not None:
            self.v = np.ascontiguousarray(v, dtype=np.float64)
            if self.v.ndim != 2 or len(self.v) != len(self.q) or not np.isfinite(self.v).all():
                raise InputError(
                    f"v must be a finite (n_nodes, dof) array with n_nodes = {len(self.q)}, "
                    f"got shape {self.v.shape}"
                )
        if senses is None:
            if observe is None or segment is None:
                raise InputError(
                    "give the roadmap its senses: senses=, or observe= and segment= together"
                )
            senses = CameraSenses(
                observe, segment, n_cameras=self.n_cameras, mask_shape=self.mask_shape
            )
        elif observe is not None or segment is not None:
            raise InputError("give senses= or observe= and segment=, not both")
        self._senses = self._check_senses(senses)

    @property
    def n_nodes(self) -> int:
        """Roadmap nodes: the sightings, then the nodes the planner added."""
        return len(self.q)

    @property
    def n_sightings(self) -> int:
        """The sightings: nodes ``0 .. n_sightings - 1``, whose order is the k-NN graph's."""
        return self._n_sightings

    @property
    def added(self) -> NDArray[np.int64]:
        """The nodes the planner added from new pictures (ids ``n_sightings`` on). They stay
        until an obstacle is added, moved or removed: their silhouettes were segmented with
        the obstacles of their time in view, which may hide a part of the robot."""
        return np.arange(self._n_sightings, len(self.q), dtype=np.int64)

    @property
    def senses(self) -> Senses:
        """How the local planner sees the robot. Replacing them forgets the edges checked
        with the old ones."""
        return self._senses

    @senses.setter
    def senses(self, senses: Senses) -> None:
        self._senses = self._check_senses(senses)
        self._edges_free = {}
        self._edge_gaps = {}

    def _check_senses(self, senses: Senses) -> Senses:
        seen = (int(senses.n_cameras), tuple(int(s) for s in senses.mask_shape))
        if seen != (self.n_cameras, self.mask_shape):
            raise InputError(
                f"the senses see {seen[0]} camera(s) of {seen[1]} masks, the roadmap's robot "
                f"masks {self.n_cameras} of {self.mask_shape}"
            )
        return senses

    def _pack_nodes(self, masks: ArrayLike, name: str) -> NDArray[np.uint64]:
        m = np.asarray(masks, dtype=bool)
        if m.ndim == 3:
            m = m[:, None]
        n = self._n_sightings
        if m.shape != (n, self.n_cameras, *self.mask_shape):
            raise InputError(
                f"{name} must be ({n}, {self.n_cameras}, {self.mask_shape[0]}, "
                f"{self.mask_shape[1]}) (node, camera, H, W), got {np.shape(masks)}"
            )
        flat = np.ascontiguousarray(m.reshape(-1, *self.mask_shape))
        return _core.pack_masks(flat.view(np.uint8)).reshape(len(m), self.n_cameras, -1)

    # -- obstacles -------------------------------------------------------------------------

    def _obstacle_bits(self, masks: ArrayLike, grow: bool = True) -> NDArray[np.uint64]:
        m = np.asarray(masks, dtype=bool)
        if m.ndim == 2:
            m = m[None]
        if m.shape != (self.n_cameras, *self.mask_shape):
            raise InputError(
                f"obstacle masks must be ({self.n_cameras}, {self.mask_shape[0]}, "
                f"{self.mask_shape[1]}) (one per camera), got {np.shape(masks)}"
            )
        if grow and self.margin > 0:
            m = dilate_masks(m, self.margin)
        return _core.pack_masks(np.ascontiguousarray(m).view(np.uint8))

    def add_obstacle(self, masks: ArrayLike) -> int:
        """Add an obstacle by its silhouette in each camera (``(n_cameras, H, W)`` bool, or
        ``(H, W)`` for one camera). Returns its id. The manifold is not refitted: only the
        node tests of this obstacle run (algorithm 2, step 2). The nodes the planner added
        are forgotten (:attr:`added`)."""
        bits = self._obstacle_bits(masks)
        self._forget_added()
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
        exact = self._obstacle_bits(masks, grow=False)
        given = np.asarray(masks, dtype=bool).reshape(self.n_cameras, *self.mask_shape)
        grown = unpack_masks(bits, self.mask_shape) if self.margin > 0 else given
        core = erode_masks(given)
        self._obstacles[oid] = _Obstacle(
            bits, hits, exact, given, core, dilate_masks(core), grown, _gap_field(given)
        )
        # Edges found free may now be blocked; edges found blocked stay blocked.
        self._edges_free = {e: ok for e, ok in self._edges_free.items() if not ok}
        self._edge_gaps = {}
        return oid

    def remove_obstacle(self, oid: int) -> None:
        """Remove an obstacle; edges found blocked are checked again when next needed."""
        if oid not in self._obstacles:
            raise InputError(f"no obstacle {oid}; obstacles are {sorted(self._obstacles)}")
        self._forget_added()
        del self._obstacles[oid]
        self._edges_free = {e: ok for e, ok in self._edges_free.items() if ok}
        for gaps in self._edge_gaps.values():
            gaps.pop(oid, None)

    def move_obstacle(self, oid: int, masks: ArrayLike) -> int:
        """Replace an obstacle's silhouettes (it moved); returns the new id."""
        self.remove_obstacle(oid)
        return self.add_obstacle(masks)

    def _forget_added(self) -> None:
        """Drop the added nodes and every edge of theirs."""
        n = self._n_sightings
        if len(self.q) == n:
            return
        self.q, self._node_bits = self.q[:n], self._node_bits[:n]
        if self.v is not None:
            self.v = self.v[:n]
        for o in self._obstacles.values():
            o.node_hits = o.node_hits[:n]
        self._edges_free = {e: ok for e, ok in self._edges_free.items() if e[1] < n}
        self._edge_gaps = {e: g for e, g in self._edge_gaps.items() if e[1] < n}
        self._bridges = {e for e in self._bridges if e[1] < n}

    @property
    def obstacle_ids(self) -> list[int]:
        """The ids of the obstacles present, in the order they were added."""
        return list(self._obstacles)

    @property
    def node_free(self) -> NDArray[np.bool_]:
        """Nodes whose silhouette misses every obstacle in at least one view."""
        if not self._obstacles:
            return np.ones(len(self.q), dtype=bool)
        blocked_in_view = np.logical_or.reduce([o.node_hits for o in self._obstacles.values()])
        return ~blocked_in_view.all(axis=1)

    # -- one pose (the state validity checker) ------------------------------------------------

    def silhouettes_free(
        self,
        masks: ArrayLike,
        cameras: Sequence[int] | range | None = None,
        *,
        exact: bool = False,
        contact: bool = False,
    ) -> bool:
        """Whether silhouettes miss every obstacle in at least one view (the Visual Collision
        Theorem).

        Parameters
        ----------
        masks : array-like of bool, shape (n_views, H, W), or (H, W) for one view
            The robot's silhouettes in the first ``n_views <= n_cameras`` cameras.
        cameras : sequence of int, optional
            The views to consider, default all of ``masks``'. A view in which the robot is
            not seen at all (hidden under a table, say) is no evidence of freedom.
        exact : bool, default=False
            Test against the obstacles as pictured, without the safety margin.
        contact : bool, default=False
            Test as pictured, but let a view count as free where the robot and an obstacle
            share only pixels on the edges of both (:func:`_in_contact`): for the robot's
            own start and goal. Two silhouettes that clear each other by less than a pixel
            may share the pixel between them (2-link arm starts 0.3 px from a box did);
            a pose a pixel deep in an obstacle, or across a thin one, shares more.

        Returns
        -------
        bool
            True when free in one of ``cameras`` (always, with no obstacles).
        """
        m = np.asarray(masks, dtype=bool)
        if m.ndim == 2:
            m = m[None]
        if m.ndim != 3 or not 1 <= len(m) <= self.n_cameras or m.shape[1:] != self.mask_shape:
            raise InputError(
                f"silhouettes must be (n_views, {self.mask_shape[0]}, {self.mask_shape[1]}) "
                f"with 1 <= n_views <= {self.n_cameras}, got {np.shape(masks)}"
            )
        views = range(len(m)) if cameras is None else cameras
        if not self._obstacles:
            return True
        if contact:
            return any(m[c].any() and self._in_contact(m[c], c) for c in views)
        bits = _core.pack_masks(np.ascontiguousarray(m).view(np.uint8))
        for c in views:
            if not m[c].any():
                # Not seen at all (hidden under a table, say): no evidence of freedom.
                continue
            obstacles = np.stack(
                [
                    (o.core_bits if contact else o.exact_bits if exact else o.bits)[c]
                    for o in self._obstacles.values()
                ]
            )
            if not _core.overlap_any(bits[c : c + 1], obstacles).any():
                return True  # free in this view: free (Visual Collision Theorem)
        return False

    def _in_contact(self, robot: NDArray[np.bool_], camera: int) -> bool:
        """Whether the robot's silhouette in one view meets the obstacles at most along
        the edges of both: every shared pixel is on the edge of each, borders the inside of
        the obstacle and lies within two pixels of the robot's inside. Then the view cannot
        tell a touch, or a sliver of clearance, from overlap. A part or an obstacle too thin
        to have an inside (under three pixels) is never judged in contact: there sharing a
        pixel may be lying across it. Two pixels on the robot's side: where a round robot
        passes an obstacle's corner its edge is a diagonal staircase two pixels deep (the
        disk demo's start 0.3 px from the table's corner, free by its exact silhouette,
        shared the corner pixel two pixels from its inside)."""
        inside = erode_masks(robot[None])[0]
        near_inside = dilate_masks(inside[None], 2)[0]
        for o in self._obstacles.values():
            shared = robot & o.given[camera]
            if not shared.any():
                continue
            on_edges = ~(o.core[camera] | inside)
            if np.any(shared & ~(on_edges & near_inside & o.near_core[camera])):
                return False
        return True

    def pose_free(self, q: ArrayLike, counters: _Counters | None = None) -> bool:
        """Have the senses look at the robot at ``q`` and test its silhouettes against the
        obstacles (:meth:`silhouettes_free`)."""
        masks = self._look(np.asarray(q, dtype=np.float64))
        if counters is not None:
            counters.observations += 1
        return self.silhouettes_free(masks)

    def _look(self, q: NDArray[np.float64]) -> NDArray[np.bool_]:
        """The senses' silhouettes of the robot at ``q``, checked: ``(n_cameras, H, W)``."""
        masks = np.asarray(self._senses.silhouettes(q), dtype=bool)
        want = (self.n_cameras, *self.mask_shape)
        if masks.shape != want:
            if masks.size != np.prod(want):
                raise InputError(
                    f"the senses' silhouettes must be {want} (camera, H, W), got {masks.shape}"
                )
            masks = masks.reshape(want)
        return masks

    # -- one motion (the motion validator) ---------------------------------------------------

    def _subdivision(self, qa: NDArray[np.float64], qb: NDArray[np.float64]) -> NDArray[np.float64]:
        """Fractions along the segment qa-qb in the order the planner tests them: the
        midpoint, then the quarter points, and so on (a collision near the middle of an edge
        is found after few pictures). Neighbouring points differ by less than the resolution
        in every joint."""
        levels = int(np.ceil(np.log2(max(np.max(np.abs(qb - qa) / self._step), 1.0))))
        n = 2**levels
        order: list[int] = []
        for level in range(1, levels + 1):
            stride = n >> level
            order.extend(range(stride, n, 2 * stride))
        return np.asarray(order, dtype=np.float64) / n

    def _between(self, a: _End, b: _End, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """Commands at fractions ``t`` of the motion a -> b."""
        straight = a.q + t[:, None] * (b.q - a.q)
        if self._maps is None or a.v is None or b.v is None or t.size == 0:
            return straight
        inverse = self._maps[1]
        ends = inverse(np.stack([a.v, b.v]))
        on_map = inverse(a.v + t[:, None] * (b.v - a.v))
        # f^-1 is accurate to a percent or so; adding back its error at either end, blended
        # along the way, makes the motion start and finish at the exact commands.
        along = on_map + (1 - t)[:, None] * (a.q - ends[0]) + t[:, None] * (b.q - ends[1])
        return np.clip(along, self._q_lo, self._q_hi)

    def _motion_free(self, a: _End, b: _End, counters: _Counters | None) -> bool:
        """Whether the motion a -> b is free; its clearance is kept in ``counters``."""
        gaps = self._motion_gaps(a, b, counters)
        if gaps is not None and counters is not None:
            counters.motions[_motion_key(a, b)] = gaps
        return gaps is not None

    def _motion_gaps(self, a: _End, b: _End, counters: _Counters | None) -> Gaps | None:
        """The local planner on a -> b: the least clearance per obstacle of the poses it
        checked, or None when one is not free."""
        t = self._subdivision(a.q, b.q)
        gaps: Gaps = {}
        if not (a.own or b.own):
            for p in self._between(a, b, t):
                found = self._free_gaps(p, counters)
                if found is None:
                    return None
                gaps = _least(gaps, found)
            return gaps
        # The robot's own start or goal may stand within the margin of an obstacle: the
        # motion leaves it through poses that come no closer (:meth:`_escape`), and from the
        # first pose clear of the margin on it keeps the margin (MoveIt's
        # FixStartStateCollision adapter).
        t = np.sort(t)
        points = self._between(a, b, t)
        looked: dict[int, NDArray[np.bool_]] = {}
        n = len(t)
        first, last = 0, n  # points[first:last] must keep the margin
        if a.own:
            i, gaps = self._escape(a, points, range(n), looked, counters)
            if i < 0:
                return None
            first = i + 1
        if b.own:
            # Back from the goal to the pose the start's walk cleared, or over every pose
            # when none did: a motion that stays within the margin must leave both ends.
            down = range(n - 1, first - 1 if first <= n else -1, -1)
            j, from_b = self._escape(b, points, down, looked, counters)
            if j < 0:
                return None
            gaps, last = _least(gaps, from_b), n - 1 - j
        # Nearest the middle first, as the subdivision order: a blocked pose is found soon.
        middle = range(first, max(first, last))
        for i in sorted(middle, key=lambda k: abs(t[k] - 0.5)):
            found = self._free_gaps(points[i], counters)
            if found is None:
                return None
            gaps = _least(gaps, found)
        return gaps

    def _free_gaps(self, q: NDArray[np.float64], counters: _Counters | None) -> Gaps | None:
        """Look at the robot at ``q``: its clearance when free with the margin, else None."""
        masks = self._look(q)
        if counters is None:
            return self.clearance(masks) if self.silhouettes_free(masks) else None
        counters.observations += 1
        if self.silhouettes_free(masks):
            return self.clearance(masks)
        counters.blocked(self.clearance(masks))
        return None

    def _escape(
        self,
        own: _End,
        points: NDArray[np.float64],
        order: range,
        looked: dict[int, NDArray[np.bool_]],
        counters: _Counters | None,
    ) -> tuple[int, Gaps]:
        """Walk ``points`` in ``order`` away from the robot's own pose ``own``, which may
        stand within the margin. Returns the position in ``order`` of the first pose clear of
        the margin (``len(order)`` when none is), or -1 when a pose before it might come
        closer to an obstacle than ``own``; and the clearance of the poses walked.

        Inside the margin a picture cannot tell grazing an obstacle from clearing it, nor a
        part that slides behind it (hidden, its silhouette ends at the obstacle's edge and
        shares no more pixels) from one that stops there. So a pose is let through only
        while some view that shows ``own`` free as the robot's own poses are (in contact at
        most, :meth:`silhouettes_free`) shows the robot leaving: its silhouette there the
        pose before's, or grown away from the obstacles only, or its pixels on or beside the
        obstacles (within the margin) fewer and none new (:func:`_leaves`). Its clearance
        (:meth:`clearance`) then never falls below ``own``'s. At most :data:`_ESCAPE_STEPS`
        poses, pictured within ``margin +`` :data:`_ESCAPE_PIXELS` of ``own``'s silhouette.
        Poses looked at are kept in ``looked`` (by index in ``points``) for a second walk.
        """
        own_masks = own.masks
        if own_masks is None:
            own_masks = self._look(own.q)
            if counters is not None:
                counters.observations += 1
        zone = self._zone()
        trail = {
            c: own_masks[c]
            for c in range(self.n_cameras)
            if own_masks[c].any() and self._in_contact(own_masks[c], c)
        }
        # Distance of every pixel to the own pose's silhouette, per view followed.
        away = {
            c: cv2.distanceTransform((~m).astype(np.uint8), cv2.DIST_L2, 3)
            for c, m in trail.items()
        }
        reach = self.margin + _ESCAPE_PIXELS
        gaps: Gaps = {}
        for k, i in enumerate(order):
            if k == _ESCAPE_STEPS or not trail:
                return -1, gaps
            masks = looked.get(i)
            if masks is None:
                masks = looked[i] = self._look(points[i])
                if counters is not None:
                    counters.observations += 1
            gaps = _least(gaps, self.clearance(masks))
            if self.silhouettes_free(masks):
                return k, gaps
            trail = {
                c: masks[c]
                for c, before in trail.items()
                if masks[c].any()
                and _leaves(before, masks[c], zone[c])
                and float(away[c][masks[c]].max()) <= reach
                and self._in_contact(masks[c], c)
            }
            if not trail:
                return -1, gaps
        return len(order), gaps

    def _zone(self) -> NDArray[np.bool_]:
        """Per camera, the obstacles' pixels and those within the margin, ``(n_cameras, H,
        W)``."""
        return np.logical_or.reduce([o.grown for o in self._obstacles.values()])

    def clearance(self, masks: ArrayLike) -> Gaps:
        """How far silhouettes are from each obstacle, in pixels, in the view that shows them
        clearest (the Visual Collision Theorem frees a pose by its best view).

        Parameters
        ----------
        masks : array-like of bool, shape (n_views, H, W), or (H, W) for one view

        Returns
        -------
        dict of int to float
            Per obstacle id, the pixels between the silhouette and the obstacle's as given
            (chessboard distance: 0 where they touch, ``-n`` where the robot reaches ``n``
            pixels into it), in the view whose nearest obstacle is farthest; ``-inf`` for
            each when no view sees the robot. With ``margin = m`` a pose is free exactly when
            each value is ``m`` or more (:meth:`silhouettes_free`).
        """
        m = np.asarray(masks, dtype=bool)
        if m.ndim == 2:
            m = m[None]
        if not self._obstacles:
            return {}
        ids = list(self._obstacles)
        per_view = np.full((len(m), len(ids)), -np.inf)
        for c, view in enumerate(m):
            if view.any():
                for k, o in enumerate(self._obstacles.values()):
                    per_view[c, k] = o.gap[c][view].min()
        best = int(np.argmax(per_view.min(axis=1)))
        return {oid: float(g) for oid, g in zip(ids, per_view[best], strict=True)}

    def segment_free(self, qa: ArrayLike, qb: ArrayLike, counters: _Counters | None = None) -> bool:
        """Local planner: whether the motion qa -> qb is free, testing interpolated poses by
        subdivision (paper, section V-B). Straight in q (or in the VCS, given the maps)."""
        a, b = self._end(qa, "qa", own=False), self._end(qb, "qb", own=False)
        return self._motion_free(a, b, counters)

    def _node(self, i: int) -> _End:
        return _End(self.q[i], None if self.v is None else self.v[i])

    def _edge_free(self, i: int, j: int, counters: _Counters) -> bool:
        key = (min(i, j), max(i, j))
        if key not in self._edges_free:
            gaps = self._motion_gaps(self._node(i), self._node(j), counters)
            self._edges_free[key] = gaps is not None
            if gaps is not None:
                self._edge_gaps[key] = gaps
        return self._edges_free[key]

    def check_edges(self) -> int:
        """Eager mode: check every edge between free nodes now (algorithm 2, step 3).
        Returns the pictures taken."""
        counters = _Counters()
        free = self.node_free
        g = self.graph
        for i in np.flatnonzero(free[: self._n_sightings]):
            for j in g.neighbours(int(i)):
                if j > i and free[j]:
                    self._edge_free(int(i), int(j), counters)
        for a, b in self._bridges:
            if free[a] and free[b]:
                self._edge_free(a, b, counters)
        return counters.observations

    # -- planning ----------------------------------------------------------------------------

    def _free_graph(self) -> sp.csr_matrix:
        """The graph on free nodes without the edges found blocked, weighted by length in q."""
        free = self.node_free
        g = self.graph
        n = self.n_nodes
        rows = np.repeat(np.arange(g.n_nodes), np.diff(g.indptr))
        cols = g.indices
        if self._bridges:
            extra = np.array(sorted(self._bridges), dtype=np.int64)
            rows = np.concatenate([rows, extra[:, 0], extra[:, 1]])
            cols = np.concatenate([cols, extra[:, 1], extra[:, 0]])
        keys = np.minimum(rows, cols) * n + np.maximum(rows, cols)
        blocked = np.fromiter(
            (a * n + b for (a, b), ok in self._edges_free.items() if not ok), dtype=np.int64
        )
        keep = free[rows] & free[cols] & ~np.isin(keys, blocked)
        weights = np.linalg.norm(self.q[rows[keep]] - self.q[cols[keep]], axis=1)
        # Zero-length edges (duplicate sightings) must survive as edges in a sparse matrix.
        weights = np.maximum(weights, 1e-12)
        return sp.csr_matrix((weights, (rows[keep], cols[keep])), shape=(n, n))

    def _side(self, end: _End, name: str, k: int, *, cost: bool) -> _Side:
        """``end``'s ``k`` nearest free nodes in q, not yet joined to it; with ``cost`` the
        route's remaining length from each (the goal's side)."""
        free = np.flatnonzero(self.node_free)
        if free.size == 0:
            raise PlanningError(
                "every roadmap node overlaps an obstacle: the roadmap is empty",
                PlanReason.ROADMAP_EMPTY,
            )
        gaps = np.linalg.norm(self.q[free] - end.q, axis=1)
        near = np.argsort(gaps, kind="stable")[:k]
        nodes = [int(i) for i in free[near]]
        remaining = gaps[near] if cost else np.zeros(len(nodes))
        return _Side(end, name, nodes, remaining, set(nodes), len(nodes))

    def _targets(self, targets: NDArray[np.int64]) -> _Side:
        """Nodes that are ends themselves, nothing to join (:meth:`reach`'s)."""
        nodes = [int(i) for i in targets]
        return _Side(None, "goal", nodes, np.zeros(len(nodes)), set(), len(nodes))

    def _joined(self, side: _Side, i: int, counters: _Counters) -> bool:
        """Whether the local planner joins ``side``'s end to node ``i``, checked once; a node
        cut off leaves the side, and a side left with none is cut off."""
        if i not in side.unchecked:
            return True
        side.unchecked.discard(i)
        assert side.end is not None  # ends without joins have nothing unchecked
        if self._motion_free(side.end, self._node(i), counters):
            return True
        keep = [k for k, j in enumerate(side.nodes) if j != i]
        side.nodes = [side.nodes[k] for k in keep]
        side.cost = side.cost[keep]
        if not side.nodes:
            raise PlanningError(
                f"{side.name}: the pose is cut off {self._scale_words()}: none of its "
                f"{side.taken} nearest free nodes is reached by a motion whose pictures keep "
                f"the margin (and, off the {side.name} itself, come no closer to an obstacle "
                f"than it)" + self._near_miss_words(counters),
                PlanReason.START_CUT_OFF if side.name == "start" else PlanReason.GOAL_CUT_OFF,
                side.name,
            )
        return False

    def _join_all(self, side: _Side, counters: _Counters) -> None:
        """Check every join of ``side`` (eager mode, and before the search widens the
        roadmap: bridges and new nodes are only worth their pictures between joined ends)."""
        for i in list(side.nodes):
            self._joined(side, i, counters)

    def _shortest(self, start: _Side, goal: _Side, lazy: bool, counters: _Counters) -> list[int]:
        """Nodes of the shortest free route from a node of ``start`` to one of ``goal``
        (plus the goal node's remaining cost). Lazy mode checks the joins and edges of each
        candidate route, deletes the blocked ones and searches again."""
        if not lazy:
            self._join_all(start, counters)
            self._join_all(goal, counters)
            self.check_edges()
        tries, pictures = [_BRIDGE_TRIES], [self.node_budget]
        while True:
            graph = self._free_graph()
            dist, pred, source = dijkstra(
                graph, directed=False, indices=start.nodes, return_predecessors=True, min_only=True
            )
            total = dist[goal.nodes] + goal.cost
            if not np.isfinite(total).any():
                self._join_all(start, counters)
                self._join_all(goal, counters)
                if self._bridge(graph, start.nodes, goal.nodes, tries, counters):
                    continue
                if self._grow(graph, start.nodes, goal.nodes, pictures, counters):
                    continue
                raise PlanningError(
                    self._cut_off_reason(graph, start.nodes, goal.nodes)
                    + self._near_miss_words(counters),
                    PlanReason.DISCONNECTED,
                )
            end = goal.nodes[int(np.argmin(total))]
            nodes = [end]
            while nodes[-1] != source[end]:
                nodes.append(int(pred[nodes[-1]]))
            nodes.reverse()
            if not (self._joined(start, nodes[0], counters) and self._joined(goal, end, counters)):
                continue
            blocked = [
                (a, b)
                for a, b in zip(nodes, nodes[1:], strict=False)
                if not self._edge_free(a, b, counters)
            ]
            if not blocked:
                return nodes

    def _bridge(
        self,
        graph: sp.csr_matrix,
        starts: list[int],
        goals: list[int],
        tries: list[int],
        counters: _Counters,
    ) -> bool:
        """Join the start's part of the free graph to the goal's by a straight motion the
        local planner finds free, nearest pairs of nodes first (new pictures along it, the
        way a PRM adds edges); ``tries[0]`` is the motions left to try. Whether one was
        added."""
        from scipy.sparse.csgraph import connected_components

        _, labels = connected_components(graph, directed=False)
        ours = np.flatnonzero(np.isin(labels, labels[starts]))
        theirs = np.flatnonzero(np.isin(labels, labels[goals]))
        small, large = (ours, theirs) if len(ours) <= len(theirs) else (theirs, ours)
        _, span, reach = self._sighted_index()
        scaled = self.q / span
        k = min(4, len(large))
        gap, nearest = cKDTree(scaled[large]).query(scaled[small], k=k)
        gap, nearest = np.reshape(gap, (len(small), k)), np.reshape(nearest, (len(small), k))
        for flat in np.argsort(gap, axis=None, kind="stable"):
            if tries[0] <= 0 or gap.flat[flat] > _BRIDGE_REACH * reach:
                return False
            i, j = int(small[flat // k]), int(large[nearest.flat[flat]])
            key = (min(i, j), max(i, j))
            if key in self._edges_free:
                continue  # tried before (a graph edge, or a bridge found blocked)
            tries[0] -= 1
            if self._edge_free(i, j, counters):
                self._bridges.add(key)
                return True
        return False

    def _grow(
        self,
        graph: sp.csr_matrix,
        starts: list[int],
        goals: list[int],
        pictures: list[int],
        counters: _Counters,
    ) -> bool:
        """Add nodes in the gap between the start's part of the free graph and the goal's,
        from new pictures, until a free motion joins the two parts; ``pictures[0]`` is what
        this plan may still spend. Whether they were joined.

        The parts grow toward each other in turn, as RRT-Connect's trees: a target is drawn
        (one of the other part's nodes nearest the gap, or a point of the box round the
        gap), the part's node nearest to it steps at most one k-NN edge toward it, and the
        robot is pictured there. A pose free in one view, with the margin, as a node must
        be, reached by a free motion, becomes a node; it then tries to join the other
        part's nearest nodes. Where the maps are known the steps are straight in the VCS
        and mapped back by ``f^-1``, as edges are (a closed chain stays closed)."""
        room = int(_NODE_SHARE * self._n_sightings) - (len(self.q) - self._n_sightings)
        if pictures[0] <= 0 or room <= 0 or not getattr(self._senses, "at_hand", False):
            return False  # offline: a new node could only copy its nearest sighting
        from scipy.sparse.csgraph import connected_components

        _, labels = connected_components(graph, directed=False)
        parts = [
            [int(i) for i in np.flatnonzero(np.isin(labels, labels[ends]))]
            for ends in (starts, goals)
        ]
        x, lo, hi, step = self._gap_units()
        gap, nearest = cKDTree(x[parts[1]]).query(x[parts[0]])
        closest = np.argsort(gap, kind="stable")[:8]
        # The nodes on either side of the gap, targets for the other side's growth.
        rims = [np.asarray(parts[0])[closest], np.asarray(parts[1])[nearest[closest]]]
        ends = x[np.concatenate(rims)]
        widen = max(float(gap[closest].max()), step)
        lo, hi = np.maximum(ends.min(axis=0) - widen, lo), np.minimum(ends.max(axis=0) + widen, hi)
        spent_before, side = counters.observations, 0
        while counters.observations - spent_before < pictures[0] and room > 0:
            mine, other = parts[side], parts[1 - side]
            side = 1 - side
            if self._rng.random() < _NODE_GOAL_BIAS:
                target = x[int(self._rng.choice(rims[side]))]
            else:
                target = self._rng.uniform(lo, hi)
            d = np.linalg.norm(x[mine] - target, axis=1)
            near = mine[int(np.argmin(d))]
            if d.min() < 1e-9:
                continue
            new = self._gap_end(x[near] + min(1.0, step / d.min()) * (target - x[near]))
            masks = self._look(new.q)
            counters.observations += 1
            if not self.silhouettes_free(masks):
                continue
            joined = self._motion_gaps(self._node(near), new, counters)
            if joined is None:
                continue
            i = self._add_node(new, masks)
            counters.new_nodes += 1
            room -= 1
            self._edges_free[(near, i)] = True
            self._edge_gaps[(near, i)] = _least(joined, self.clearance(masks))
            self._bridges.add((near, i))
            mine.append(i)
            x = self._gap_units()[0]
            d = np.linalg.norm(x[other] - x[i], axis=1)
            for k in np.argsort(d, kind="stable")[:_NODE_JOIN]:
                j = other[int(k)]
                if d[k] > 2 * step:
                    break
                if self._edge_free(i, j, counters):
                    self._bridges.add((j, i))
                    pictures[0] -= counters.observations - spent_before
                    return True
        pictures[0] = 0
        return False

    def _gap_units(
        self,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float]:
        """Where new nodes are drawn: every node's commands, or its VCS coordinates when the
        maps are known, scaled by the sightings' ranges; the sightings' bounds in them; and
        the longest k-NN edge in those units."""
        n = self._n_sightings
        if self._maps is None or self.v is None:
            _, span, reach = self._sighted_index()
            x = self.q / span
        else:
            span = joint_span(self.v[:n])
            x = self.v / span
            rows = np.repeat(np.arange(n), np.diff(self.graph.indptr))
            reach = float(np.max(np.linalg.norm(x[rows] - x[self.graph.indices], axis=1)))
        return x, x[:n].min(axis=0), x[:n].max(axis=0), reach

    def _gap_end(self, x: NDArray[np.float64]) -> _End:
        """The motion end at scaled coordinates ``x`` of :meth:`_gap_units`."""
        n = self._n_sightings
        if self._maps is None or self.v is None:
            return _End(np.clip(x * joint_span(self.q[:n]), self._q_lo, self._q_hi), None)
        forward, inverse = self._maps
        q = np.clip(inverse((x * joint_span(self.v[:n]))[None])[0], self._q_lo, self._q_hi)
        return _End(q, forward(q[None])[0])

    def _add_node(self, end: _End, masks: NDArray[np.bool_]) -> int:
        """Make a pictured pose a node: its command, silhouettes, obstacle hits and VCS
        coordinates join the roadmap's. Returns its id."""
        bits = _core.pack_masks(np.ascontiguousarray(masks).view(np.uint8))[None]
        for o in self._obstacles.values():
            hits = [
                _core.overlap_any(np.ascontiguousarray(bits[:, c]), o.bits[c : c + 1])[:, 0]
                for c in range(self.n_cameras)
            ]
            o.node_hits = np.vstack([o.node_hits, np.stack(hits, axis=1)])
        self._node_bits = np.concatenate([self._node_bits, bits])
        self.q = np.vstack([self.q, end.q])
        if self.v is not None and end.v is not None:
            self.v = np.vstack([self.v, end.v])
        return len(self.q) - 1

    def _check_free(self, end: _End, side: str, counters: _Counters) -> _End:
        """``end``, with the silhouettes it was judged by, when it is free as the robot's
        own pose; else the planning error."""
        masks = self._look(end.q) if end.masks is None else end.masks
        counters.observations += end.masks is None
        if not self.silhouettes_free(masks, contact=True):
            seen = self._stand_in(end.q)
            raise PlanningError(
                f"{side}: the pose's pictures overlap an obstacle (or are hidden by one) in "
                f"every view, beyond a touch: {self.overlap_words(masks)}"
                + (f". {seen}" if seen else ""),
                PlanReason.START_BLOCKED if side == "start" else PlanReason.GOAL_BLOCKED,
                side,
                silhouettes=masks,
            )
        return replace(end, masks=masks)

    def _stand_in(self, q: NDArray[np.float64]) -> str | None:
        """What stood in for the robot at ``q``, when the senses did not look at it."""
        stand_in = getattr(self._senses, "stand_in", None)
        return None if stand_in is None else stand_in(q)

    def overlap_words(self, masks: ArrayLike) -> str:
        """What silhouettes show of the obstacles, per view, for a person: ``"camera 0: 12 px
        shared with obstacle 0, 2 px deep"``, ``"camera 1: touches obstacle 0"``, ``"camera 2:
        the robot is not seen"``, ``"camera 0: clear"``. Obstacles beyond the margin are not
        named."""
        m = np.asarray(masks, dtype=bool)
        if m.ndim == 2:
            m = m[None]
        views = []
        for c, view in enumerate(m):
            if not view.any():
                views.append(f"camera {c}: the robot is not seen (hidden, or out of view)")
                continue
            seen = []
            for oid, o in self._obstacles.items():
                gap = int(o.gap[c][view].min())
                shared = int(np.count_nonzero(view & o.given[c]))
                if shared:
                    seen.append(f"{shared} px shared with obstacle {oid}, {-gap} px deep")
                elif gap == 0:
                    seen.append(f"touches obstacle {oid}")
                elif gap < self.margin:
                    seen.append(f"{gap} px from obstacle {oid}, within the margin")
            views.append(f"camera {c}: " + (", ".join(seen) if seen else "clear"))
        return "; ".join(views)

    def _scale_words(self) -> str:
        """The resolution and margin every refusal holds at."""
        return (
            f"at this resolution (steps of {100 * self.resolution:g}% of each joint's range) "
            f"and margin ({self.margin} px)"
        )

    def _near_miss_words(self, counters: _Counters) -> str:
        """The narrowest gap a blocked pose of this plan showed, when it is in the margin."""
        if counters.near_miss is None or counters.near_miss[0] < 0:
            return ""
        gap, oid = counters.near_miss
        if gap == 0:
            return (
                f". The nearest miss the planner pictured touches obstacle {oid}: a passage "
                "there, if there is one, is narrower than a pixel (a finer camera may show it)"
            )
        return (
            f". The nearest miss the planner pictured is {gap:.0f} px from obstacle {oid}, "
            f"inside the {self.margin} px margin: a narrower margin, or a finer camera, may "
            "pass there"
        )

    def _check_mode(self, mode: str) -> bool:
        if mode not in ("lazy", "eager"):
            raise InputError(f"mode must be 'lazy' or 'eager', got {mode!r}")
        return mode == "lazy"

    def plan(
        self,
        start: ArrayLike,
        goal: ArrayLike,
        *,
        mode: Literal["lazy", "eager"] = "lazy",
        n_connect: int = 10,
        shortcut: bool = True,
        start_q: Mapping[int, float] | None = None,
        goal_q: Mapping[int, float] | None = None,
    ) -> RoadmapPath:
        """Plan from ``start`` to ``goal`` (algorithm 2, steps 4-6).

        Start and goal are commands, or pictures of the robot (``(H, W, 3)`` uint8, or one
        per camera) when the senses locate pictures (:class:`~vcs.plan.senses.LocatingSenses`):
        they are then found in the VCS by visual querying. ``start_q`` / ``goal_q`` give some
        joints of a pictured end as commands (joint index to value): the picture places the
        others, and only theirs must be certain. Each is joined to free nodes near
        it by the local planner; Dijkstra runs on the free graph; in ``"lazy"`` mode only the
        edges of a candidate path are checked, blocked ones are deleted and the search
        repeats. With ``shortcut`` the route is then shortened greedily: each waypoint jumps
        to the furthest of the next few that the local planner can reach straight (its
        pictures count in ``observations``).

        Raises
        ------
        PlanningError
            Start or goal overlaps the obstacles, cannot reach any free node, lies outside the
            sighted space, or the two are cut off from each other (the message says which).
        InputError
            Start or goal of the wrong length or non-finite, or start equal to goal.
        """
        lazy = self._check_mode(mode)
        s, g = self._end(start, "start", given=start_q), self._end(goal, "goal", given=goal_q)
        if np.array_equal(s.q, g.q):
            raise InputError("start equals goal: there is nothing to plan")
        counters = _Counters()
        s = self._check_free(s, "start", counters)
        g = self._check_free(g, "goal", counters)
        if self._motion_free(s, g, counters):
            return self._path([], s, g, counters)
        start_side = self._side(s, "start", n_connect, cost=False)
        goal_side = self._side(g, "goal", n_connect, cost=True)
        nodes = self._shortest(start_side, goal_side, lazy, counters)
        return self._path(nodes, s, g, counters, shortcut)

    def touching(
        self, target_masks: ArrayLike, part_masks: ArrayLike | None = None
    ) -> NDArray[np.int64]:
        """Free nodes whose robot silhouette, or ``part_masks`` (the same nodes' masks of one
        part, such as the end effector), overlaps the target's silhouette in every view.

        ``target_masks`` is ``(n_cameras, H, W)`` or ``(H, W)`` bool; it is dilated by the
        margin, so that a part beside the target touches it."""
        target = self._obstacle_bits(target_masks)
        bits = self._node_bits if part_masks is None else self._pack_nodes(part_masks, "part_masks")
        hits = np.zeros(self.n_nodes, dtype=np.bool_)
        # Part masks are the sightings': the added nodes have no parts to tell.
        hits[: len(bits)] = np.stack(
            [
                _core.overlap_any(np.ascontiguousarray(bits[:, c]), target[c : c + 1])[:, 0]
                for c in range(self.n_cameras)
            ],
            axis=1,
        ).all(axis=1)
        return np.flatnonzero(hits & self.node_free).astype(np.int64)

    def reach(
        self,
        start: ArrayLike,
        target_masks: ArrayLike,
        *,
        part_masks: ArrayLike | None = None,
        mode: Literal["lazy", "eager"] = "lazy",
        n_connect: int = 10,
        shortcut: bool = True,
    ) -> Reach:
        """Plan from ``start`` (a command, or a picture when the senses locate) to the pose
        nearest along the roadmap among those that touch a target (see :meth:`touching`).

        Raises
        ------
        PlanningError
            No free pose touches the target, or none can be reached from the start.
        """
        lazy = self._check_mode(mode)
        s = self._end(start, "start")
        targets = self.touching(target_masks, part_masks)
        if targets.size == 0:
            raise PlanningError("no free sighted pose touches the target", PlanReason.NO_TARGET)
        counters = _Counters()
        s = self._check_free(s, "start", counters)
        start_side = self._side(s, "start", n_connect, cost=False)
        nodes = self._shortest(start_side, self._targets(targets), lazy, counters)
        end = nodes[-1]
        path = self._path(nodes[:-1], s, self._node(end), counters, shortcut, goal_node=end)
        return Reach(targets, end, path)

    def _cut_off_reason(self, graph: sp.csr_matrix, starts: list[int], goals: list[int]) -> str:
        from scipy.sparse.csgraph import connected_components

        _, labels = connected_components(graph, directed=False)
        size = np.bincount(labels)
        return (
            f"no path {self._scale_words()}: the start's free region has "
            f"{int(size[labels[starts[0]]])} nodes and the goal's "
            f"{int(size[labels[goals[0]]])}, and no motion between them that the local "
            "planner checked keeps the margin in its pictures"
        )

    def _end(
        self,
        x: ArrayLike,
        name: str,
        *,
        own: bool = True,
        given: Mapping[int, float] | None = None,
    ) -> _End:
        """A start or goal given as a command, or as a picture when the senses locate (with
        the joints ``given`` as commands)."""
        arr = np.asarray(x)
        picture = arr.dtype == np.uint8 and arr.ndim >= 3
        if given and not picture:
            raise InputError(
                f"{name}_q gives joints of a pictured {name}; this {name} is commands already"
            )
        if picture:
            if not isinstance(self._senses, LocatingSenses):
                raise InputError(
                    f"{name} is an image, but this roadmap's senses do not locate pictures "
                    "(a PictureRoadmap's do; or give senses with pictured() and locate())"
                )
            robot = np.asarray(self._senses.pictured(arr), dtype=bool)
            if not robot.any():
                raise PlanningError(
                    f"{name}: the robot is not visible in the picture: hidden by an obstacle, "
                    "or out of view",
                    PlanReason.NOT_VISIBLE,
                    name,
                )
            if not self.silhouettes_free(robot, contact=True):
                raise PlanningError(
                    f"{name}: the pictured pose's silhouettes overlap an obstacle in every view "
                    f"it was pictured in, beyond a touch: {self.overlap_words(robot)}",
                    PlanReason.START_BLOCKED if name == "start" else PlanReason.GOAL_BLOCKED,
                    name,
                    silhouettes=robot,
                )
            try:
                q, v = self._senses.locate(arr, given=self._given(given, name))
            except PlanningError as exc:
                raise PlanningError(f"{name}: {exc}", exc.reason, name) from None
            qq = np.clip(self._command(q, name), self._q_lo, self._q_hi)
            return _End(qq, np.asarray(v, dtype=np.float64), own=own)
        qq = self._command(x, name)
        if own:
            self._check_sighted(qq, name)
        v_end = None if self._maps is None else self._maps[0](qq[None])[0]
        return _End(qq, v_end, own=own)

    def _given(self, given: Mapping[int, float] | None, name: str) -> dict[int, float]:
        """Joints of a pictured end given as commands, checked: index to finite value."""
        out: dict[int, float] = {}
        for j, value in (given or {}).items():
            if not (isinstance(j, int | np.integer) and 0 <= j < self.q.shape[1]):
                raise InputError(
                    f"{name}_q: joint {j!r} is not one of the {self.q.shape[1]} joints"
                )
            out[int(j)] = float(value)
            if not np.isfinite(out[int(j)]):
                raise InputError(f"{name}_q: joint {j} must be finite, got {value!r}")
        return out

    def _command(self, q: ArrayLike, name: str) -> NDArray[np.float64]:
        qq = np.asarray(q, dtype=np.float64).ravel()
        if qq.shape != (self.q.shape[1],) or not np.isfinite(qq).all():
            raise InputError(
                f"{name} must be {self.q.shape[1]} finite joint values, got shape "
                f"{np.asarray(q).shape}" + ("" if np.isfinite(qq).all() else " with NaN or inf")
            )
        return qq

    def _check_sighted(self, q: NDArray[np.float64], name: str) -> None:
        """Refuse a command farther from every sighting than the roadmap's edges reach: the
        sightings say nothing of what the robot looks like there, so neither its collisions
        nor a motion to it can be checked (offline), nor trusted to the nearest node."""
        tree, span, reach = self._sighted_index()
        gap, nearest = tree.query(q / span)
        if gap > reach:
            raise PlanningError(
                f"{name}: the pose is outside the sighted space: the nearest sighting is "
                f"{gap:.3g} away in commands scaled by their ranges, and the roadmap's edges "
                f"reach {reach:.3g}. Film sightings there, or plan to a pose inside",
                PlanReason.OUTSIDE_SIGHTED_SPACE,
                name,
            )

    def _sighted_index(self) -> tuple[cKDTree, NDArray[np.float64], float]:
        """The sightings' commands scaled by their ranges (a k-d tree), the ranges, and the
        longest k-NN edge in those units."""
        if self._sighted is None:
            sighted = self.q[: self._n_sightings]
            span = joint_span(sighted)
            scaled = sighted / span
            rows = np.repeat(np.arange(self.graph.n_nodes), np.diff(self.graph.indptr))
            reach = float(np.max(np.linalg.norm(scaled[rows] - scaled[self.graph.indices], axis=1)))
            self._sighted = (cKDTree(scaled), span, reach)
        return self._sighted

    def _shortcut(self, ends: list[_End], counters: _Counters) -> list[int]:
        """Greedy shortcutting: from each kept waypoint, jump to the furthest of the next
        ``_SHORTCUT_WINDOW`` that the local planner finds a free straight motion to. Returns
        the indices of the waypoints kept. Roadmap edges follow the image-space k-NN graph,
        not the shortest motions, so a route through them zig-zags in q."""
        kept, i, last = [0], 0, len(ends) - 1
        while i < last:
            j = min(last, i + _SHORTCUT_WINDOW)
            while j > i + 1 and not self._motion_free(ends[i], ends[j], counters):
                j -= 1
            kept.append(j)
            i = j
        return kept

    def _path(
        self,
        nodes: Sequence[int],
        s: _End,
        g: _End,
        c: _Counters,
        shortcut: bool = False,
        goal_node: int | None = None,
    ) -> RoadmapPath:
        ends = [s, *(self._node(i) for i in nodes), g]
        ids = list(nodes)
        if shortcut and len(ends) > 2:
            kept = self._shortcut(ends, c)
            ends = [ends[k] for k in kept]
            ids = [nodes[k - 1] for k in kept[1:-1]]
        points = [s.q]
        for a, b in zip(ends, ends[1:], strict=False):
            t = np.sort(self._subdivision(a.q, b.q))
            points.extend(self._between(a, b, t))
            points.append(b.q)
        q = np.asarray(points)
        length = float(np.sum(np.linalg.norm(np.diff(q, axis=0), axis=1)))
        return RoadmapPath(
            np.asarray(ids, dtype=np.int64),
            q,
            length,
            c.observations,
            new_nodes=c.new_nodes,
            clearance=self._path_clearance(ends, [None, *ids, goal_node], c),
        )

    def _path_clearance(self, ends: list[_End], ids: list[int | None], c: _Counters) -> Gaps:
        """The least clearance of the poses checked along a route: its own ends' and every
        motion's, each found free by this plan or, between nodes, by an earlier one."""
        gaps: Gaps = {}
        for end in (ends[0], ends[-1]):
            if end.masks is not None:
                gaps = _least(gaps, self.clearance(end.masks))
        for (a, b), (i, j) in zip(
            zip(ends, ends[1:], strict=False), zip(ids, ids[1:], strict=False), strict=True
        ):
            motion = c.motions.get(_motion_key(a, b))
            if motion is None and i is not None and j is not None:
                motion = self._edge_gaps.get((min(i, j), max(i, j)))
            if motion is None:
                raise AssertionError(f"the route's motion {i} -> {j} was never checked")
            gaps = _least(gaps, motion)
        return gaps


#: The mask roadmap under its earlier name, kept for existing code.
VisualRoadmap = MaskRoadmap
