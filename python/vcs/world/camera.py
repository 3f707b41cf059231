"""Cameras that look at the workspace: orthographic top-down and pinhole perspective.

Pixel convention (OpenCV's): the centre of the pixel in row ``i`` and column ``j`` has image
coordinates ``(u, v) = (j, i)``; the pixel covers ``[j - 1/2, j + 1/2] x [i - 1/2, i + 1/2]``.
The workspace frame has ``x`` to the right, ``y`` away from the viewer of a top-down picture
(up in the image) and ``z`` towards a ceiling camera.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs.errors import InputError

__all__ = ["Camera", "OrthographicCamera", "PinholeCamera"]


def _resolution(resolution: tuple[int, int]) -> tuple[int, int]:
    h, w = (int(x) for x in resolution)
    if h < 1 or w < 1:
        raise InputError(f"resolution must be (height, width) >= 1, got {resolution}")
    return h, w


class Camera:
    """Common interface: a name, a resolution, and a projection of 3-D points to pixels."""

    name: str
    resolution: tuple[int, int]
    orthographic: bool

    def project(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Image coordinates ``(u, v)`` of workspace points, shape ``(k, 3) -> (k, 2)``."""
        raise NotImplementedError

    def depth(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Distance of workspace points along the viewing direction (larger is farther)."""
        raise NotImplementedError


@dataclass(frozen=True)
class OrthographicCamera(Camera):
    """A camera looking straight down the ``-z`` axis with parallel rays.

    For a planar robot this is the camera of the Visual Collision Theorem at its tightest: the
    projection forgets only ``z``, so silhouettes overlap whenever footprints do.

    Parameters
    ----------
    center : tuple of float
        Workspace point ``(x, y)`` seen at the image centre.
    extent : float
        Width of workspace seen across the image width (metres); the height follows from the
        aspect ratio, so pixels are square.
    resolution : tuple of int
        ``(height, width)`` in pixels.
    name : str
        Camera name, used to label the views of a scene.
    """

    center: tuple[float, float] = (0.0, 0.0)
    extent: float = 2.0
    resolution: tuple[int, int] = (64, 64)
    name: str = "top"
    orthographic: bool = field(default=True, init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "resolution", _resolution(self.resolution))
        if not np.isfinite(self.extent) or self.extent <= 0:
            raise InputError(f"extent must be a positive number, got {self.extent}")

    @classmethod
    def framing(
        cls,
        bounds: tuple[float, float, float, float],
        *,
        resolution: tuple[int, int] = (64, 64),
        margin: float = 0.05,
        name: str = "top",
    ) -> OrthographicCamera:
        """A camera that sees the box ``bounds = (xmin, xmax, ymin, ymax)`` whole, with a
        ``margin`` (fraction of the larger side) all around."""
        xmin, xmax, ymin, ymax = bounds
        h, w = _resolution(resolution)
        side = max(xmax - xmin, (ymax - ymin) * w / h) * (1.0 + 2.0 * margin)
        return cls(((xmin + xmax) / 2, (ymin + ymax) / 2), side, (h, w), name)

    @property
    def pixel_size(self) -> float:
        """Workspace metres per pixel."""
        return self.extent / self.resolution[1]

    def project(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        h, w = self.resolution
        s = self.pixel_size
        pts = np.asarray(points, dtype=np.float64)
        u = (pts[:, 0] - self.center[0]) / s + (w - 1) / 2
        v = (self.center[1] - pts[:, 1]) / s + (h - 1) / 2
        return np.stack([u, v], axis=1)

    def depth(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        return -np.asarray(points, dtype=np.float64)[:, 2]


@dataclass(frozen=True)
class PinholeCamera(Camera):
    """A perspective camera at ``position`` looking at ``look_at``.

    Parameters
    ----------
    position : tuple of float
        Optical centre ``(x, y, z)``.
    look_at : tuple of float
        A point on the optical axis.
    up : tuple of float
        World direction that points up in the image (must not be parallel to the axis).
    fov : float
        Horizontal field of view in degrees.
    resolution : tuple of int
        ``(height, width)`` in pixels.
    name : str
        Camera name.

    Notes
    -----
    A point ``p`` with camera coordinates ``(X, Y, Z) = R (p - c)`` maps to
    ``u = f X / Z + (W - 1) / 2`` and ``v = f Y / Z + (H - 1) / 2`` with
    ``f = (W / 2) / tan(fov / 2)``. The rows of ``R`` are right, down and forward.
    """

    position: tuple[float, float, float] = (0.0, 0.0, 2.0)
    look_at: tuple[float, float, float] = (0.0, 0.0, 0.0)
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)
    fov: float = 60.0
    resolution: tuple[int, int] = (64, 64)
    name: str = "ceiling"
    orthographic: bool = field(default=False, init=False)
    rotation: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "resolution", _resolution(self.resolution))
        if not 0.0 < self.fov < 179.0:
            raise InputError(f"fov must be in (0, 179) degrees, got {self.fov}")
        c = np.asarray(self.position, dtype=np.float64)
        forward = np.asarray(self.look_at, dtype=np.float64) - c
        if np.linalg.norm(forward) == 0:
            raise InputError("look_at must differ from position")
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, np.asarray(self.up, dtype=np.float64))
        if np.linalg.norm(right) < 1e-9:
            raise InputError("up must not be parallel to the viewing direction")
        right /= np.linalg.norm(right)
        down = np.cross(forward, right)
        object.__setattr__(self, "rotation", np.stack([right, down, forward]))

    @property
    def focal(self) -> float:
        """Focal length in pixels."""
        return (self.resolution[1] / 2) / np.tan(np.radians(self.fov) / 2)

    def _camera_coords(self, points: ArrayLike) -> NDArray[np.float64]:
        pts = np.asarray(points, dtype=np.float64) - np.asarray(self.position)
        return pts @ self.rotation.T

    def project(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        h, w = self.resolution
        xyz = self._camera_coords(points)
        z = xyz[:, 2]
        if np.any(z <= 1e-9):
            raise InputError(f"camera {self.name!r}: a point lies behind the camera")
        f = self.focal
        return np.stack([f * xyz[:, 0] / z + (w - 1) / 2, f * xyz[:, 1] / z + (h - 1) / 2], axis=1)

    def depth(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        return self._camera_coords(points)[:, 2]
