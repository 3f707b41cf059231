"""Planar robots of the paper's case studies: the disk in a room, the articulated arm, and the
arm whose hand follows one straight line (sections I, III and figure 2)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs.errors import InputError
from vcs.world.parts import Part, disc, segment_bar
from vcs.world.robot import PALETTE, Robot, limits_array

__all__ = ["DiskRobot", "PlanarArm", "TrajectoryArm", "two_link_ik"]

BASE_COLOUR = (60, 60, 60)
# Planar robots move on the floor; their prisms are this tall. Obstacles standing on the floor
# therefore always share heights with them, and collision is decided in the plane.
PLANAR_HEIGHT = (0.0, 0.1)


class DiskRobot(Robot):
    """A disk that moves in ``x, y`` inside a square room (2 DOF; paper, figure 1).

    Parameters
    ----------
    room_size : float
        Side of the room, whose floor is ``[0, room_size]^2``.
    radius : float
        Radius of the disk; ``q`` is its centre, limited so the disk stays in the room.
    colour : tuple of int
        RGB colour of the disk.
    """

    def __init__(
        self,
        room_size: float = 1.0,
        radius: float = 0.08,
        colour: tuple[int, int, int] = PALETTE[0],
    ) -> None:
        if not 0 < 2 * radius < room_size:
            raise InputError(f"need 0 < 2 * radius < room_size, got {radius=}, {room_size=}")
        self.room_size = float(room_size)
        self.radius = float(radius)
        self.colour = colour
        self.joint_names = ("x", "y")
        self.joint_limits = limits_array([(radius, room_size - radius)] * 2)

    def parts(self, q: ArrayLike) -> list[Part]:
        x, y = np.asarray(q, dtype=np.float64)
        return [Part("disk", disc((x, y), self.radius), PLANAR_HEIGHT, self.colour)]

    def workspace_bounds(self, n_poses: int = 0) -> tuple[float, float, float, float]:
        """The room's floor ``(0, room_size, 0, room_size)``."""
        return (0.0, self.room_size, 0.0, self.room_size)


class PlanarArm(Robot):
    """An articulated planar arm with revolute joints, base at the origin (paper, figure 2).

    Two links give the paper's planar arm, three stand in for its 3-DOF PUMA motion.

    Parameters
    ----------
    n_links : int
        Number of links (and joints), at least 1.
    link_lengths : sequence of float, optional
        Length of each link; default splits a reach of 1.0 equally.
    link_width : float
        Width of the links.
    limit_deg : float or sequence of (float, float)
        Symmetric limit ``(-limit, limit)`` for every joint, or one ``(lo, hi)`` pair per joint,
        in degrees; ``q`` itself is in radians.
    base_radius : float
        Radius of the fixed base disk (part of the robot, always in view).
    """

    def __init__(
        self,
        n_links: int = 2,
        link_lengths: Sequence[float] | None = None,
        link_width: float = 0.16,
        limit_deg: float | Sequence[tuple[float, float]] = 135.0,
        base_radius: float = 0.12,
    ) -> None:
        n_links = int(n_links)
        if n_links < 1:
            raise InputError(f"n_links must be >= 1, got {n_links}")
        if link_lengths is None:
            link_lengths = [1.0 / n_links] * n_links
        lengths = np.asarray(link_lengths, dtype=np.float64)
        if lengths.shape != (n_links,) or np.any(lengths <= 0):
            raise InputError(f"link_lengths must be {n_links} positive numbers, got {lengths}")
        if np.isscalar(limit_deg):
            limit = float(limit_deg)  # type: ignore[arg-type]
            pairs = [(-limit, limit)] * n_links
        else:
            pairs = list(limit_deg)  # type: ignore[arg-type]
        lim = limits_array(pairs)
        if lim.shape != (n_links, 2):
            raise InputError(f"limit_deg must give {n_links} (lo, hi) pairs, got {lim.shape}")
        self.link_lengths = lengths
        self.link_width = float(link_width)
        self.base_radius = float(base_radius)
        self.joint_names = tuple(f"joint{i + 1}" for i in range(n_links))
        self.joint_limits = np.radians(lim)

    @property
    def n_links(self) -> int:
        """Number of links."""
        return len(self.link_lengths)

    def joint_positions(self, q: ArrayLike) -> NDArray[np.float64]:
        """Forward kinematics: base, each joint, then the hand, shape ``(n_links + 1, 2)``."""
        angles = np.cumsum(np.asarray(q, dtype=np.float64))
        steps = self.link_lengths[:, None] * np.column_stack([np.cos(angles), np.sin(angles)])
        return np.vstack([np.zeros(2), np.cumsum(steps, axis=0)])

    def parts(self, q: ArrayLike) -> list[Part]:
        pts = self.joint_positions(q)
        out = [Part("base", disc((0.0, 0.0), self.base_radius), PLANAR_HEIGHT, BASE_COLOUR)]
        for i in range(self.n_links):
            bar = segment_bar(pts[i], pts[i + 1], self.link_width, 0.5 * self.link_width)
            out.append(Part(f"link{i + 1}", bar, PLANAR_HEIGHT, PALETTE[i % len(PALETTE)]))
        return out

    def workspace_bounds(self, n_poses: int = 0) -> tuple[float, float, float, float]:
        """The disk of full reach, plus half a link width."""
        r = float(self.link_lengths.sum()) + self.link_width
        return (-r, r, -r, r)


def two_link_ik(
    targets: ArrayLike, l1: float, l2: float, elbow: int = 1
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Joint angles of a two-link arm (base at the origin) that put its hand on ``targets``.

    Parameters
    ----------
    targets : array_like of shape (n, 2)
        Hand positions.
    l1, l2 : float
        Link lengths.
    elbow : {1, -1}
        Branch: the sign of the elbow angle (``-1`` puts the elbow on the counter-clockwise
        side of the base-to-hand line).

    Returns
    -------
    angles : ndarray of shape (n, 2)
        Shoulder and elbow angles in radians (meaningless where ``reachable`` is False).
    reachable : ndarray of shape (n,), bool

    Notes
    -----
    ``cos(theta2) = (x^2 + y^2 - l1^2 - l2^2) / (2 l1 l2)`` and
    ``theta1 = atan2(y, x) - atan2(l2 sin(theta2), l1 + l2 cos(theta2))``.
    """
    t = np.atleast_2d(np.asarray(targets, dtype=np.float64))
    c2 = (np.einsum("ij,ij->i", t, t) - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    reachable = np.abs(c2) <= 1.0
    th2 = np.sign(elbow) * np.arccos(np.clip(c2, -1.0, 1.0))
    th1 = np.arctan2(t[:, 1], t[:, 0]) - np.arctan2(l2 * np.sin(th2), l1 + l2 * np.cos(th2))
    th1 = (th1 + np.pi) % (2 * np.pi) - np.pi
    return np.column_stack([th1, th2]), reachable


class TrajectoryArm(Robot):
    """A two-link arm whose hand moves along one straight segment (1 DOF; the paper's Nao case).

    ``q = (s,)`` is the distance of the hand from ``start`` along the segment to ``end``; the
    joint angles follow by inverse kinematics on a fixed elbow branch, and the picture shows the
    whole arm.

    Parameters
    ----------
    start, end : tuple of float
        Ends of the hand's segment, both reachable within the joint limits.
    link_lengths : tuple of float
        Upper arm and forearm lengths.
    elbow : {1, -1}
        Elbow branch, see :func:`two_link_ik`.
    link_width, limit_deg, base_radius
        As for :class:`PlanarArm`.
    """

    def __init__(
        self,
        start: tuple[float, float] = (0.85, -0.2),
        end: tuple[float, float] = (0.0, 0.85),
        link_lengths: tuple[float, float] = (0.55, 0.45),
        elbow: int = 1,
        link_width: float = 0.16,
        limit_deg: float = 135.0,
        base_radius: float = 0.12,
    ) -> None:
        self.arm = PlanarArm(2, link_lengths, link_width, limit_deg, base_radius)
        self.start = np.asarray(start, dtype=np.float64)
        self.end = np.asarray(end, dtype=np.float64)
        self.elbow = 1 if elbow >= 0 else -1
        length = float(np.linalg.norm(self.end - self.start))
        if length == 0:
            raise InputError("start and end of the trajectory must differ")
        self.joint_names = ("s",)
        self.joint_limits = limits_array([(0.0, length)])
        # Check the whole segment once, so that every q in the limits has a valid arm pose.
        s = np.linspace(0.0, length, 257)
        angles, ok = self._ik(s)
        lo, hi = self.arm.joint_limits[:, 0], self.arm.joint_limits[:, 1]
        inside = np.all((angles >= lo) & (angles <= hi), axis=1)
        if not np.all(ok & inside):
            raise InputError(
                "the trajectory leaves the arm's reach or joint limits at "
                f"s = {s[~(ok & inside)][0]:.3f}"
            )

    def _ik(self, s: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        direction = (self.end - self.start) / self.joint_limits[0, 1]
        hand = self.start + np.asarray(s, dtype=np.float64).reshape(-1, 1) * direction
        l1, l2 = self.arm.link_lengths
        return two_link_ik(hand, l1, l2, elbow=self.elbow)

    def joint_angles(self, q: ArrayLike) -> NDArray[np.float64]:
        """Shoulder and elbow angles for trajectory positions, ``(n, 1) -> (n, 2)``."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, 1)
        return self._ik(q[:, 0])[0]

    def parts(self, q: ArrayLike) -> list[Part]:
        s = float(np.asarray(q, dtype=np.float64).reshape(-1)[0])
        return self.arm.parts(self._ik(np.array([s]))[0][0])
