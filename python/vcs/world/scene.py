"""A robot, its obstacles and the cameras that watch them: the paper's workspace.

The scene is the only place that knows both the pictures and the physics. The learner and the
planner talk to it through :meth:`Scene.observe` ("move the robot and look"); the ground truth
(:meth:`Scene.collides`, :meth:`Scene.robot_mask`, :meth:`Scene.obstacle_mask`) is for tests
and evaluation only.

Image layout: one camera gives ``(H, W, 3)`` uint8 RGB images; several cameras give
``(n_cameras, H, W, 3)``, in the order of :attr:`Scene.cameras` (all cameras of a scene share
one resolution). Masks follow the same layout without the colour axis.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
import pymunk
from numpy.typing import ArrayLike, NDArray

from vcs.errors import InputError
from vcs.world.camera import Camera, OrthographicCamera
from vcs.world.obstacles import Obstacle
from vcs.world.raster import Projected, paint, project_parts, silhouette
from vcs.world.robot import Robot
from vcs.world.scara import Scara

__all__ = ["Scene", "What"]

What = Literal["robot", "obstacles", "both", "empty"]
_WHATS = ("robot", "obstacles", "both", "empty")
FLOOR_COLOUR = (185, 185, 175)


class Scene:
    """A robot among obstacles, seen by one or more cameras.

    Parameters
    ----------
    robot : Robot
        The body being moved.
    obstacles : sequence of Obstacle
        Static obstacles on the floor (none while babbling, paper section I).
    cameras : sequence of Camera, optional
        Default: the SCARA's ceiling pinhole camera, or for planar robots an orthographic
        top-down camera framing the robot's workspace (obstacles are not framed: the view must
        not change when obstacles are brought in).
    resolution : tuple of int
        ``(height, width)`` of the default camera.
    floor_colour : tuple of int
        RGB colour of the empty workspace.
    noise_std : float
        Standard deviation of Gaussian sensor noise added by :meth:`observe`, in grey levels.
    brightness : float
        Lighting gain applied by :meth:`observe` (1 is the lighting of :meth:`background`).
    supersample : int
        Antialiasing factor of the renderer (see :mod:`vcs.world.raster`).
    seed : int
        Seed of the noise drawn when :meth:`observe` is given no generator.
    """

    def __init__(
        self,
        robot: Robot,
        obstacles: Sequence[Obstacle] = (),
        cameras: Sequence[Camera] | None = None,
        *,
        resolution: tuple[int, int] = (64, 64),
        floor_colour: tuple[int, int, int] = FLOOR_COLOUR,
        noise_std: float = 0.0,
        brightness: float = 1.0,
        supersample: int = 4,
        seed: int = 0,
    ) -> None:
        if not isinstance(robot, Robot):
            raise InputError(f"robot must be a vcs.world Robot, got {type(robot).__name__}")
        if cameras is None:
            if isinstance(robot, Scara):
                cameras = [robot.ceiling_camera(resolution=resolution)]
            else:
                bounds = robot.workspace_bounds()
                cameras = [OrthographicCamera.framing(bounds, resolution=resolution)]
        self.cameras: tuple[Camera, ...] = tuple(cameras)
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
        self.robot = robot
        self.obstacles: tuple[Obstacle, ...] = tuple(obstacles)
        self.floor_colour = tuple(int(c) for c in floor_colour)
        self.noise_std = float(noise_std)
        self.brightness = float(brightness)
        self.supersample = int(supersample)
        self._rng = np.random.default_rng(seed)
        h, w = self.cameras[0].resolution
        s = self.supersample
        self._floor = np.empty((h * s, w * s, 3), dtype=np.uint8)
        self._floor[:] = self.floor_colour
        self._obstacle_parts = [p for ob in self.obstacles for p in ob.parts()]
        self._obstacle_views = [project_parts(self._obstacle_parts, c) for c in self.cameras]
        self._build_space()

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

    def _views(self, q: ArrayLike | None, what: str) -> list[list[Projected]]:
        if what not in _WHATS:
            raise InputError(f"what must be one of {_WHATS}, got {what!r}")
        robot_parts = []
        if what in ("robot", "both"):
            if q is None:
                raise InputError(f"what={what!r} needs a pose q")
            robot_parts = self.robot.parts(self.robot.check_q(q))
        views = []
        for cam, obstacle_view in zip(self.cameras, self._obstacle_views, strict=True):
            view = project_parts(robot_parts, cam) if robot_parts else []
            if what in ("obstacles", "both"):
                # Robot parts first: at equal depth the stable sort then draws obstacles last,
                # so a planar robot cannot paint over a floor-standing obstacle.
                view = sorted(view + obstacle_view, key=lambda pr: -pr.depth)
            views.append(view)
        return views

    def _stack(self, per_camera: list[NDArray]) -> NDArray:
        return per_camera[0] if len(per_camera) == 1 else np.stack(per_camera)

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
        views = self._views(q, what)
        return self._stack([paint(self._floor, v, self.supersample) for v in views])

    def observe(
        self,
        q: ArrayLike | None = None,
        what: What = "both",
        rng: np.random.Generator | None = None,
    ) -> NDArray[np.uint8]:
        """What the camera(s) see with the robot at ``q``: :meth:`render` under the scene's
        lighting (``brightness``) and sensor noise (``noise_std``).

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
        if self.noise_std == 0.0 and self.brightness == 1.0:
            return img
        out = img.astype(np.float32)
        if self.brightness != 1.0:
            out *= self.brightness
        if self.noise_std > 0.0:
            gen = self._rng if rng is None else rng
            out += gen.standard_normal(out.shape, dtype=np.float32) * self.noise_std
        return np.clip(np.rint(out), 0, 255).astype(np.uint8)

    def background(self) -> NDArray[np.uint8]:
        """The empty workspace as the cameras see it, noise-free, shape :attr:`image_shape`."""
        return self.render(None, "empty")

    # -- ground truth ---------------------------------------------------------------------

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
        views = self._views(q, "robot")
        res = self.cameras[0].resolution
        return self._stack([silhouette(v, res, conservative) for v in views])

    def obstacle_mask(self, conservative: bool = True) -> NDArray[np.bool_]:
        """Exact silhouette of all obstacles in each camera; see :meth:`robot_mask`."""
        res = self.cameras[0].resolution
        return self._stack([silhouette(v, res, conservative) for v in self._obstacle_views])

    def _build_space(self) -> None:
        self._space = pymunk.Space()
        self._heights: dict[pymunk.Shape, tuple[float, float]] = {}
        for part in self._obstacle_parts:
            shape = pymunk.Poly(self._space.static_body, [tuple(v) for v in part.footprint])
            self._space.add(shape)
            self._heights[shape] = part.z
        self._probe = pymunk.Body(body_type=pymunk.Body.KINEMATIC)

    def collides(self, q: ArrayLike) -> bool:
        """Whether the robot at ``q`` touches an obstacle (ground truth, for tests only).

        Footprints are tested in the plane by pymunk (``Space.shape_query``); a contact counts
        only where the two prisms also share heights, which is what lets the SCARA's tool pass
        over a low box until it is lowered.

        Parameters
        ----------
        q : array_like of shape (n_dof,)

        Returns
        -------
        bool
        """
        q = self.robot.check_q(q)
        if not self._obstacle_parts:
            return False
        for part in self.robot.parts(q):
            shape = pymunk.Poly(self._probe, [tuple(v) for v in part.footprint])
            shape.cache_bb()
            for hit in self._space.shape_query(shape):
                lo, hi = self._heights[hit.shape]
                if part.z[0] <= hi and lo <= part.z[1]:
                    return True
        return False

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

    def __repr__(self) -> str:
        return (
            f"Scene({self.robot!r}, obstacles={[o.name for o in self.obstacles]}, "
            f"cameras={list(self.camera_names)})"
        )
