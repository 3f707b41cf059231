"""What every scene offers, whatever draws its pictures and decides its collisions.

The learner, the planner, the demos and the tests talk to a scene through this interface only:
:meth:`BaseScene.observe` ("move the robot and look"), and the ground truth
(:meth:`BaseScene.collides`, :meth:`BaseScene.robot_mask`, :meth:`BaseScene.obstacle_mask`) for
tests and evaluation. Two implementations: :class:`vcs.world.Scene`, the built-in robots drawn
as prisms, and :class:`vcs.world.urdf.UrdfScene`, any URDF model rendered and collided by
pybullet.

Image layout: one camera gives ``(H, W, 3)`` uint8 RGB images; several cameras give
``(n_cameras, H, W, 3)``, in the order of :attr:`BaseScene.cameras` (all cameras of a scene
share one resolution). Masks follow the same layout without the colour axis.
"""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs.errors import InputError
from vcs.world.camera import Camera
from vcs.world.imaging import Imaging
from vcs.world.obstacles import Obstacle
from vcs.world.robot import BaseRobot

__all__ = ["BaseScene", "What", "WHATS"]

What = Literal["robot", "obstacles", "both", "empty"]
WHATS = ("robot", "obstacles", "both", "empty")


class BaseScene(ABC):
    """A robot among obstacles, seen by one or more cameras: the common part of every scene.

    Subclasses call :meth:`_init_senses` from their constructor, set :attr:`robot` and
    :attr:`obstacles`, and implement :meth:`render`, :meth:`robot_mask`,
    :meth:`obstacle_mask` and :meth:`collides`.

    Attributes
    ----------
    robot : BaseRobot
        The body being moved: its joint names, limits and valid random poses.
    obstacles : tuple of Obstacle
        Static obstacles in the workspace (none while babbling, paper section I).
    cameras : tuple of Camera
        The fixed cameras, in image order.
    noise_std : float
        Standard deviation of the Gaussian sensor noise :meth:`observe` adds, in grey levels.
    brightness : float
        Lighting gain :meth:`observe` applies (1 is the lighting of :meth:`background`).
    supersample : int
        Antialiasing factor of the renderer: pictures are drawn this many times finer and
        averaged down.
    imaging : Imaging
        What the camera does to each picture beyond light and noise: exposure drift, white
        balance, a nudge or jitter of the camera, JPEG, a person reaching into the view
        (:class:`~vcs.world.imaging.Imaging`; the default does nothing).
    """

    robot: BaseRobot
    obstacles: tuple[Obstacle, ...]
    cameras: tuple[Camera, ...]
    noise_std: float
    brightness: float
    supersample: int
    imaging: Imaging

    def _init_senses(
        self,
        cameras: Sequence[Camera],
        *,
        noise_std: float,
        brightness: float,
        supersample: int,
        seed: int,
        imaging: Imaging | None = None,
    ) -> None:
        """Check and keep what every scene's pictures share: the cameras, the sensor."""
        self.cameras = tuple(cameras)
        if not self.cameras:
            raise InputError("a scene needs at least one camera")
        names = [c.name for c in self.cameras]
        if len(set(names)) != len(names):
            raise InputError(f"camera names must be distinct, got {names}")
        if len({c.resolution for c in self.cameras}) != 1:
            raise InputError(
                f"all cameras must share one resolution, got {[c.resolution for c in self.cameras]}"
            )
        if noise_std < 0 or brightness <= 0 or int(supersample) < 1:
            raise InputError(
                f"need noise_std >= 0, brightness > 0, supersample >= 1; got {noise_std}, "
                f"{brightness}, {supersample}"
            )
        self.noise_std = float(noise_std)
        self.brightness = float(brightness)
        self.supersample = int(supersample)
        if imaging is not None and not isinstance(imaging, Imaging):
            raise InputError(f"imaging must be a vcs.world.Imaging, got {type(imaging).__name__}")
        self.imaging = Imaging() if imaging is None else imaging
        self._rng = np.random.default_rng(seed)

    # -- what the cameras see ------------------------------------------------------------

    @property
    def camera_names(self) -> tuple[str, ...]:
        """Names of the cameras, in image order."""
        return tuple(c.name for c in self.cameras)

    @property
    def image_shape(self) -> tuple[int, ...]:
        """Shape of one observation: ``(H, W, 3)`` or ``(n_cameras, H, W, 3)``."""
        h, w = self.cameras[0].resolution
        return (h, w, 3) if len(self.cameras) == 1 else (len(self.cameras), h, w, 3)

    def _stack(self, per_camera: list[NDArray]) -> NDArray:
        return per_camera[0] if len(per_camera) == 1 else np.stack(per_camera)

    def _check_what(self, q: ArrayLike | None, what: str) -> NDArray[np.float64] | None:
        """The validated pose the picture ``what`` needs, or None when it shows no robot."""
        if what not in WHATS:
            raise InputError(f"what must be one of {WHATS}, got {what!r}")
        if what not in ("robot", "both"):
            return None
        if q is None:
            raise InputError(f"what={what!r} needs a pose q")
        return self.robot.check_q(q)

    @abstractmethod
    def render(self, q: ArrayLike | None = None, what: What = "both") -> NDArray[np.uint8]:
        """Noise-free picture of the scene.

        Parameters
        ----------
        q : array_like of shape (n_dof,), optional
            Robot pose; needed unless ``what`` is ``"obstacles"`` or ``"empty"``.
        what : {"robot", "obstacles", "both", "empty"}
            What to put in the picture: the robot alone in the empty workspace, the obstacles
            alone, both, or neither (the background).

        Returns
        -------
        ndarray of uint8, shape :attr:`image_shape`

        Raises
        ------
        InputError
            Bad ``what``, missing or invalid ``q`` (joint outside its limits, named).
        """

    def observe(
        self,
        q: ArrayLike | None = None,
        what: What = "both",
        rng: np.random.Generator | None = None,
    ) -> NDArray[np.uint8]:
        """What the camera(s) see with the robot at ``q``: :meth:`render` under the scene's
        lighting (``brightness``), its camera's :attr:`imaging` and sensor noise
        (``noise_std``).

        This is the "move the robot and look" of the local planner (paper, section V-B).

        Parameters
        ----------
        q, what
            As for :meth:`render`.
        rng : numpy.random.Generator, optional
            Source of the sensor noise; default the scene's own (seeded) generator.
        """
        img = self.render(q, what)
        return self._sense(img, rng)

    def _sense(self, img: NDArray[np.uint8], rng: np.random.Generator | None) -> NDArray[np.uint8]:
        gen = self._rng if rng is None else rng
        if not self.imaging.is_ideal:
            views = img if img.ndim == 4 else img[None]
            seen = np.stack(
                [
                    self.imaging.take(
                        v, brightness=self.brightness, noise_std=self.noise_std, rng=gen
                    )
                    for v in views
                ]
            )
            return seen if img.ndim == 4 else seen[0]
        if self.noise_std == 0.0 and self.brightness == 1.0:
            return img
        out = img.astype(np.float32)
        if self.brightness != 1.0:
            out *= self.brightness
        if self.noise_std > 0.0:
            out += gen.standard_normal(out.shape, dtype=np.float32) * self.noise_std
        return np.clip(np.rint(out), 0, 255).astype(np.uint8)

    def seen_with(self, imaging: Imaging) -> BaseScene:
        """The same scene, its pictures taken by a camera that does ``imaging`` to them:
        a shallow copy that shares the robot, obstacles and renderer (``noise_std`` and
        ``brightness`` stay)."""
        if not isinstance(imaging, Imaging):
            raise InputError(f"imaging must be a vcs.world.Imaging, got {type(imaging).__name__}")
        other = copy.copy(self)
        other.imaging = imaging
        return other

    def background(self) -> NDArray[np.uint8]:
        """The empty workspace as the cameras see it, noise-free, shape :attr:`image_shape`."""
        return self.render(None, "empty")

    # -- ground truth ---------------------------------------------------------------------

    @abstractmethod
    def robot_mask(self, q: ArrayLike, conservative: bool = True) -> NDArray[np.bool_]:
        """Exact silhouette of the robot at ``q`` in each camera.

        Parameters
        ----------
        q : array_like of shape (n_dof,)
        conservative : bool
            True: every pixel the robot covers any part of (geometric overlap implies pixel
            overlap). False: pixels whose centre the robot covers.

        Returns
        -------
        ndarray of bool, shape ``(H, W)`` or ``(n_cameras, H, W)``
        """

    @abstractmethod
    def obstacle_mask(self, conservative: bool = True) -> NDArray[np.bool_]:
        """Exact silhouette of all obstacles in each camera; see :meth:`robot_mask`."""

    @abstractmethod
    def collides(self, q: ArrayLike) -> bool:
        """Whether the robot at ``q`` touches an obstacle (ground truth, for tests only).

        Parameters
        ----------
        q : array_like of shape (n_dof,)

        Returns
        -------
        bool
        """

    def free_poses(self, rng: np.random.Generator, count: int) -> list[NDArray[np.float64]]:
        """``count`` commands drawn one at a time from the joint limits, keeping those that
        do not collide (ground truth): start and goal poses for tests, demos and benchmarks.
        """
        out: list[NDArray[np.float64]] = []
        while len(out) < count:
            q = self.robot.sample_q(rng, 1)[0]
            if not self.collides(q):
                out.append(q)
        return out
