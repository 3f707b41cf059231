"""Obstacles: boxes (on the floor, or floating above it), tables and walls with a hole.

An obstacle is a set of convex prisms between two heights, in a colour of its own
(so that it can be told from the robot and segmented against the empty workspace, paper
algorithm 2, step 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vcs.errors import InputError
from vcs.world.parts import Part, rectangle

__all__ = ["Obstacle", "Box", "Table", "WallWithHole"]


class Obstacle:
    """Base class: a named, coloured set of convex prisms (:meth:`parts`)."""

    name: str
    colour: tuple[int, int, int]
    height: float

    def parts(self) -> list[Part]:
        """The obstacle's prisms, standing on the floor (``z`` from 0 to ``height``)."""
        raise NotImplementedError

    def _check(self) -> None:
        if not np.isfinite(self.height) or self.height <= 0:
            raise InputError(f"obstacle {self.name!r}: height must be positive, got {self.height}")


@dataclass(frozen=True)
class Box(Obstacle):
    """A rectangular block, standing on the floor or floating above it (a shelf, a beam, a
    lamp: what a robot may pass under).

    Parameters
    ----------
    center : tuple of float
        Centre ``(x, y)`` of its footprint.
    size : tuple of float
        Footprint ``(width, depth)`` before rotation.
    angle : float
        Rotation of the footprint, radians.
    height : float
        Height of its top above the floor.
    colour : tuple of int
        RGB.
    name : str
    bottom : float
        Height of its underside above the floor: 0 stands on it, more floats.
    """

    center: tuple[float, float]
    size: tuple[float, float]
    angle: float = 0.0
    height: float = 0.3
    colour: tuple[int, int, int] = (90, 60, 30)
    name: str = "box"
    bottom: float = 0.0

    def __post_init__(self) -> None:
        self._check()
        if min(self.size) <= 0:
            raise InputError(f"obstacle {self.name!r}: size must be positive, got {self.size}")
        if not (np.isfinite(self.bottom) and 0 <= self.bottom < self.height):
            raise InputError(
                f"obstacle {self.name!r}: bottom must lie in [0, height = {self.height}), got "
                f"{self.bottom}"
            )

    def parts(self) -> list[Part]:
        fp = rectangle(self.center, self.size, self.angle)
        return [Part(self.name, fp, (float(self.bottom), self.height), self.colour)]


@dataclass(frozen=True)
class Table(Box):
    """A long desk (the disk robot's obstacle, paper figure 1): a box, long and waist-high."""

    size: tuple[float, float] = (0.6, 0.15)
    height: float = 0.75
    colour: tuple[int, int, int] = (110, 70, 160)
    name: str = "table"


@dataclass(frozen=True)
class WallWithHole(Obstacle):
    """A straight wall from ``start`` to ``end`` with a gap in it (paper figure 8).

    Parameters
    ----------
    start, end : tuple of float
        Ends of the wall's centre line.
    hole : tuple of float
        Where the gap starts and ends, as distances from ``start`` along the wall.
    thickness : float
        Wall thickness.
    height : float
        Wall height.
    colour : tuple of int
        RGB.
    name : str
    """

    start: tuple[float, float]
    end: tuple[float, float]
    hole: tuple[float, float]
    thickness: float = 0.12
    height: float = 1.0
    colour: tuple[int, int, int] = (70, 70, 120)
    name: str = "wall"

    def __post_init__(self) -> None:
        self._check()
        length = float(np.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1]))
        a, b = self.hole
        if not 0 <= a < b <= length:
            raise InputError(
                f"obstacle {self.name!r}: hole must satisfy 0 <= start < end <= {length:.3g}, "
                f"got {self.hole}"
            )

    def parts(self) -> list[Part]:
        p0 = np.asarray(self.start, dtype=np.float64)
        d = np.asarray(self.end, dtype=np.float64) - p0
        length = float(np.hypot(*d))
        u = d / length
        angle = float(np.arctan2(u[1], u[0]))
        out = []
        for k, (s0, s1) in enumerate([(0.0, self.hole[0]), (self.hole[1], length)]):
            if s1 - s0 <= 0:
                continue
            centre = p0 + u * (0.5 * (s0 + s1))
            fp = rectangle(centre, (s1 - s0, self.thickness), angle)
            out.append(Part(f"{self.name}[{k}]", fp, (0.0, self.height), self.colour))
        return out
