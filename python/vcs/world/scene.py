"""A built-in robot, its obstacles and the cameras that watch them: the paper's workspace.

The scene is the only place that knows both the pictures and the physics. The learner and the
planner talk to it through :meth:`Scene.observe` ("move the robot and look"); the ground truth
(:meth:`Scene.collides`, :meth:`Scene.robot_mask`, :meth:`Scene.obstacle_mask`) is for tests
and evaluation only. Its interface, and the image layout, are :class:`BaseScene`'s
(:mod:`vcs.world.base_scene`); here the robot's prisms are drawn by :mod:`vcs.world.raster` and
collided by pymunk.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
import pymunk
from numpy.typing import ArrayLike, NDArray

from vcs.errors import InputError
from vcs.world.base_scene import BaseScene, What
from vcs.world.camera import Camera, OrthographicCamera
from vcs.world.imaging import Imaging
from vcs.world.obstacles import Obstacle
from vcs.world.raster import Projected, paint, project_parts, silhouette
from vcs.world.robot import Robot
from vcs.world.scara import Scara

__all__ = ["Scene", "What"]  # What: re-exported for the modules that import it from here

FLOOR_COLOUR = (185, 185, 175)


class Scene(BaseScene):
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
    floor_texture : float
        Standard deviation, in grey levels, of a fixed mottled pattern on the floor (concrete,
        a worn table): 0 is a floor of one colour. A camera that moves shows it in the
        floor's pattern, which a plain floor cannot.
    noise_std : float
        Standard deviation of Gaussian sensor noise added by :meth:`observe`, in grey levels.
    brightness : float
        Lighting gain applied by :meth:`observe` (1 is the lighting of :meth:`background`).
    supersample : int
        Antialiasing factor of the renderer (see :mod:`vcs.world.raster`).
    seed : int
        Seed of the noise drawn when :meth:`observe` is given no generator.
    imaging : Imaging, optional
        What the camera does to each picture beyond light and noise
        (:class:`~vcs.world.imaging.Imaging`).
    """

    def __init__(
        self,
        robot: Robot,
        obstacles: Sequence[Obstacle] = (),
        cameras: Sequence[Camera] | None = None,
        *,
        resolution: tuple[int, int] = (64, 64),
        floor_colour: tuple[int, int, int] = FLOOR_COLOUR,
        floor_texture: float = 0.0,
        noise_std: float = 0.0,
        brightness: float = 1.0,
        supersample: int = 4,
        seed: int = 0,
        imaging: Imaging | None = None,
    ) -> None:
        if not isinstance(robot, Robot):
            raise InputError(f"robot must be a vcs.world Robot, got {type(robot).__name__}")
        if cameras is None:
            if isinstance(robot, Scara):
                cameras = [robot.ceiling_camera(resolution=resolution)]
            else:
                bounds = robot.workspace_bounds()
                cameras = [OrthographicCamera.framing(bounds, resolution=resolution)]
        self._init_senses(
            cameras,
            noise_std=noise_std,
            brightness=brightness,
            supersample=supersample,
            seed=seed,
            imaging=imaging,
        )
        self.robot: Robot = robot
        self.obstacles = tuple(obstacles)
        self.floor_colour = tuple(int(c) for c in floor_colour)
        h, w = self.cameras[0].resolution
        s = self.supersample
        self._floor = np.empty((h * s, w * s, 3), dtype=np.uint8)
        self._floor[:] = self.floor_colour
        if not 0 <= floor_texture < 128:
            raise InputError(f"floor_texture must be 0 to 128 grey levels, got {floor_texture}")
        self.floor_texture = float(floor_texture)
        if floor_texture > 0:
            self._floor[:] = _mottled(self._floor, self.floor_texture)
        self._obstacle_parts = [p for ob in self.obstacles for p in ob.parts()]
        self._obstacle_views = [project_parts(self._obstacle_parts, c) for c in self.cameras]
        self._build_space()

    # -- what the cameras see ------------------------------------------------------------

    def _views(self, q: ArrayLike | None, what: str) -> list[list[Projected]]:
        pose = self._check_what(q, what)
        robot_parts = [] if pose is None else self.robot.parts(pose)
        views = []
        for cam, obstacle_view in zip(self.cameras, self._obstacle_views, strict=True):
            view = project_parts(robot_parts, cam) if robot_parts else []
            if what in ("obstacles", "both"):
                # Robot parts first: at equal depth the stable sort then draws obstacles last,
                # so a planar robot cannot paint over a floor-standing obstacle.
                view = sorted(view + obstacle_view, key=lambda pr: -pr.depth)
            views.append(view)
        return views

    def render(self, q: ArrayLike | None = None, what: What = "both") -> NDArray[np.uint8]:
        """Noise-free picture of the scene; see :meth:`BaseScene.render`."""
        views = self._views(q, what)
        return self._stack([paint(self._floor, v, self.supersample) for v in views])

    # -- ground truth ---------------------------------------------------------------------

    def robot_mask(self, q: ArrayLike, conservative: bool = True) -> NDArray[np.bool_]:
        """Exact silhouette of the robot at ``q`` in each camera; see
        :meth:`BaseScene.robot_mask`."""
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

    def __repr__(self) -> str:
        return (
            f"Scene({self.robot!r}, obstacles={[o.name for o in self.obstacles]}, "
            f"cameras={list(self.camera_names)})"
        )


def _mottled(floor: NDArray[np.uint8], std: float) -> NDArray[np.uint8]:
    """``floor`` under a fixed pattern of blotches and grain of standard deviation ``std``
    grey levels. The pattern depends only on the floor's size, so the scenes of one robot
    with and without obstacles share their floor."""
    h, w = floor.shape[:2]
    rng = np.random.default_rng(20261225)
    pattern = np.zeros((h, w), np.float32)
    for scale, weight in ((0.08, 1.0), (0.02, 0.5)):
        raw = rng.standard_normal((h, w)).astype(np.float32)
        sigma = max(scale * max(h, w), 0.5)
        blotches = cv2.GaussianBlur(raw, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
        pattern += weight * blotches / max(float(blotches.std()), 1e-6)
    pattern *= std / max(float(pattern.std()), 1e-6)
    out = floor.astype(np.float32) + pattern[..., None]
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)
