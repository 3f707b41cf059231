"""The geometry of a robot or an obstacle: convex prisms with a colour.

One list of :class:`Part` describes a body for everything that looks at it: the renderer
projects each prism through a camera, and the ground-truth collision check hands the same
footprints to pymunk. Keeping a single description is what makes the Visual Collision Theorem
test meaningful: pixels and physics see the same shapes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Part", "rectangle", "segment_bar", "disc"]

# A disc is drawn and collided as a regular polygon circumscribing the circle, so that the
# polygon contains the true disc: collisions and silhouettes are conservative, never optimistic.
DISC_SIDES = 40


@dataclass(frozen=True, eq=False)
class Part:
    """One rigid convex piece of a body, extruded vertically.

    Parameters
    ----------
    name : str
        Name of the piece, e.g. ``"link1"``.
    footprint : ndarray of shape (n_vertices, 2)
        Convex polygon in the workspace plane (x, y), counter-clockwise.
    z : tuple of float
        Bottom and top height of the prism, ``z[0] <= z[1]``.
    colour : tuple of int
        RGB colour, each in 0..255.
    """

    name: str
    footprint: NDArray[np.float64]
    z: tuple[float, float]
    colour: tuple[int, int, int]

    def prism(self) -> NDArray[np.float64]:
        """Vertices of the prism, shape ``(2 * n_vertices, 3)``: bottom ring then top ring."""
        k = len(self.footprint)
        out = np.empty((2 * k, 3))
        out[:k, :2] = self.footprint
        out[k:, :2] = self.footprint
        out[:k, 2] = self.z[0]
        out[k:, 2] = self.z[1]
        return out


def rectangle(
    center: ArrayLike, size: tuple[float, float], angle: float = 0.0
) -> NDArray[np.float64]:
    """Counter-clockwise corners of a rectangle of ``size = (width, height)`` rotated by
    ``angle`` radians about its ``center``."""
    cx, cy = np.asarray(center, dtype=np.float64)
    hw, hh = 0.5 * size[0], 0.5 * size[1]
    local = np.array([[-hw, -hh], [hw, -hh], [hw, hh], [-hw, hh]])
    c, s = np.cos(angle), np.sin(angle)
    return local @ np.array([[c, s], [-s, c]]) + (cx, cy)


def segment_bar(a: ArrayLike, b: ArrayLike, width: float, overhang: float = 0.0):
    """Counter-clockwise corners of a bar of ``width`` from point ``a`` to point ``b``, extended
    by ``overhang`` beyond each end (a link of an arm drawn over its two joints)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    d = b - a
    length = float(np.hypot(d[0], d[1]))
    u = d / length if length > 0 else np.array([1.0, 0.0])
    n = np.array([-u[1], u[0]]) * (0.5 * width)
    a = a - u * overhang
    b = b + u * overhang
    return np.array([a - n, b - n, b + n, a + n])


def disc(center: ArrayLike, radius: float) -> NDArray[np.float64]:
    """Regular polygon circumscribing the circle of ``radius`` about ``center``."""
    t = np.linspace(0.0, 2.0 * np.pi, DISC_SIDES, endpoint=False)
    r = radius / np.cos(np.pi / DISC_SIDES)
    return np.stack([np.cos(t), np.sin(t)], axis=1) * r + np.asarray(center, dtype=np.float64)
