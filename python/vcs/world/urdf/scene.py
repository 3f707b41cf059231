"""A URDF robot among box obstacles, seen by fixed cameras: a scene rendered and collided by
pybullet, behind the same interface as the built-in robots' (:class:`~vcs.world.BaseScene`).

The robot's base is bolted to the ground and stays in every picture, the paper's case of a
robot that cannot leave the scene: the background is then the median of the sightings, and the
obstacles are photographed with the robot moved between pictures
(:func:`vcs.world.obstacle_pictures`), as for the built-in arms, whose bases stay in view too.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs.errors import InputError
from vcs.world.base_scene import BaseScene, What
from vcs.world.camera import Camera
from vcs.world.imaging import Imaging
from vcs.world.obstacles import Obstacle
from vcs.world.parts import Part
from vcs.world.scene import FLOOR_COLOUR
from vcs.world.urdf.collision import CollisionTest
from vcs.world.urdf.framing import framing_camera, reach_box
from vcs.world.urdf.render import Renderer
from vcs.world.urdf.robot import JointLimits, UrdfRobot
from vcs.world.urdf.session import Session

__all__ = ["UrdfScene", "Contacts"]

# Where a body goes to leave the pictures: far beyond every camera's far plane.
_AWAY = (1.0e4, 1.0e4, -1.0e4)


@dataclass(frozen=True)
class Contacts:
    """What the robot touches at one pose (ground truth).

    Attributes
    ----------
    obstacle : bool
        An obstacle.
    ground : bool
        The ground, with a link some moved joint moves (the base stands on it).
    itself : bool
        Itself, two links that can come together.
    """

    obstacle: bool
    ground: bool
    itself: bool

    def __bool__(self) -> bool:
        return self.obstacle or self.ground or self.itself


def _box_of(part: Part) -> tuple[tuple[float, float, float], tuple[float, float, float], float]:
    """Half extents, centre and yaw of a prism whose footprint is a rectangle."""
    fp = np.asarray(part.footprint, dtype=np.float64)
    edges = np.roll(fp, -1, axis=0) - fp
    # A rectangle: a parallelogram (its diagonals share a midpoint) with one right angle.
    scale = float(np.abs(fp).max()) + 1.0
    if len(fp) != 4 or (
        np.abs(fp[0] + fp[2] - fp[1] - fp[3]).max() > 1e-9 * scale
        or abs(float(edges[0] @ edges[1])) > 1e-9 * scale**2
    ):
        raise InputError(f"obstacle part {part.name!r}: a URDF scene takes boxes (rectangles)")
    width, depth = np.linalg.norm(edges[0]), np.linalg.norm(edges[1])
    z0, z1 = part.z
    centre = fp.mean(axis=0)
    yaw = float(np.arctan2(edges[0, 1], edges[0, 0]))
    half = (0.5 * float(width), 0.5 * float(depth), 0.5 * (z1 - z0))
    return half, (float(centre[0]), float(centre[1]), 0.5 * (z0 + z1)), yaw


class UrdfScene(BaseScene):
    """A robot from a URDF file, box obstacles and fixed cameras, in a pybullet world of its own.

    Parameters
    ----------
    urdf : str or path-like
        The model: a file, or a path inside pybullet_data (``"franka_panda/panda.urdf"``).
    joints : sequence of str or int
        The joints ``q`` moves, by URDF name or pybullet index, in the order of ``q``.
    limits : mapping or sequence, optional
        Their ranges, ``(lower, upper)`` per joint (a mapping by name, or a sequence in the
        order of ``joints``; None for the URDF's limits, the default). A continuous joint
        defaults to ``(-pi, pi)``.
    held : mapping of str or int to float, optional
        Values of the other movable joints; those not named are held at zero (or the middle
        of their range where zero is outside it).
    obstacles : sequence of Obstacle
        Obstacles whose prisms are boxes (:class:`~vcs.world.Box`, on the floor or floating
        with ``bottom``, :class:`~vcs.world.Table`, :class:`~vcs.world.WallWithHole`); none
        while babbling.
    cameras : sequence of PinholeCamera, optional
        Default: one camera (``"side"``) looking along ``+y``, framing everywhere the robot's
        links go (:func:`~vcs.world.urdf.framing_camera`). The view must not depend on the
        obstacles, so pass the same cameras to a scene with and without them.
    resolution : tuple of int
        ``(height, width)`` of the default camera.
    paint_links : bool
        Paint every link a flat colour of its own, textures dropped (the links no moved joint
        moves in dark grey), so that the parts are told apart (paper, note 1).
    ground : bool
        Stand the robot on a ground plane, coloured ``floor_colour``; it collides with the
        links that move.
    self_collision : bool
        Count the robot touching itself as a collision.
    feasible_only : bool
        Babble only where the robot can go: ``robot.sample_q`` (hence :func:`vcs.world.sample`
        and :meth:`free_poses`) rejects poses where a moving link touches the ground or the
        robot touches itself. Paths between such poses may still touch, and
        :meth:`collides` says so.
    base_position, base_orientation
        Where the base is bolted (a quaternion ``(x, y, z, w)``).
    floor_colour : tuple of int
        RGB of the ground.
    noise_std, brightness, seed, imaging
        The sensor, as for :class:`~vcs.world.Scene`.
    supersample : int
        Pictures are drawn this many times finer and averaged down (the tiny renderer does not
        antialias).

    Attributes
    ----------
    robot : UrdfRobot
    session : Session
        The pybullet server, for references beside the scene's own (tests).

    Notes
    -----
    Every call passes the scene's own ``physicsClientId``, so scenes in one process do not
    interfere; a scene is not for two threads at once on the same pose, so each picture and
    collision test holds the session's lock. Pickling a scene pickles its arguments: the copy
    builds a server of its own.
    """

    def __init__(
        self,
        urdf: str | os.PathLike[str],
        joints: Sequence[str | int],
        *,
        limits: JointLimits | None = None,
        held: Mapping[str | int, float] | None = None,
        obstacles: Sequence[Obstacle] = (),
        cameras: Sequence[Camera] | None = None,
        resolution: tuple[int, int] = (64, 64),
        paint_links: bool = False,
        ground: bool = True,
        self_collision: bool = True,
        feasible_only: bool = True,
        base_position: tuple[float, float, float] = (0.0, 0.0, 0.0),
        base_orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0),
        floor_colour: tuple[int, int, int] = FLOOR_COLOUR,
        noise_std: float = 0.0,
        brightness: float = 1.0,
        supersample: int = 2,
        seed: int = 0,
        imaging: Imaging | None = None,
    ) -> None:
        self._args: dict[str, Any] = {
            "urdf": urdf,
            "joints": list(joints),
            "limits": limits,
            "held": held,
            "obstacles": list(obstacles),
            "cameras": None if cameras is None else list(cameras),
            "resolution": resolution,
            "paint_links": paint_links,
            "ground": ground,
            "self_collision": self_collision,
            "feasible_only": feasible_only,
            "base_position": base_position,
            "base_orientation": base_orientation,
            "floor_colour": floor_colour,
            "noise_std": noise_std,
            "brightness": brightness,
            "supersample": supersample,
            "seed": seed,
            "imaging": imaging,
        }
        self.session = Session()
        self.robot: UrdfRobot = UrdfRobot(
            self.session,
            urdf,
            joints,
            limits=limits,
            held=held,
            base_position=base_position,
            base_orientation=base_orientation,
            paint_links=paint_links,
        )
        self.obstacles = tuple(obstacles)
        self.floor_colour = tuple(int(c) for c in floor_colour)
        self._ground = self._load_ground() if ground else None
        self._obstacle_bodies = [self._load_box(p) for ob in self.obstacles for p in ob.parts()]
        self._home = {
            b: self.session.call("getBasePositionAndOrientation", b) for b in self._bodies
        }
        self._shown: tuple[bool, bool] | None = None
        self._collision = CollisionTest(
            self.session, self.robot, self._obstacle_bodies, self._ground, self_collision
        )
        self._obstacle_mask: dict[bool, NDArray[np.bool_]] = {}
        if feasible_only:
            self.robot.feasible = self._feasible
        if cameras is None:
            # Framed after the robot learns where it can go: the reach under the floor would
            # only waste the picture.
            box = reach_box(self.session, self.robot)
            cameras = [framing_camera(box, resolution=resolution)]
        self._init_senses(
            cameras,
            noise_std=noise_std,
            brightness=brightness,
            supersample=supersample,
            seed=seed,
            imaging=imaging,
        )
        self._renderer = Renderer(self.session, self.cameras, self.supersample)

    # -- building the world ---------------------------------------------------------------

    @property
    def _bodies(self) -> list[int]:
        return [self.robot.body, *self._obstacle_bodies]

    def _load_ground(self) -> int:
        plane = int(self.session.call("loadURDF", "plane.urdf", useFixedBase=True))
        rgba = [c / 255 for c in self.floor_colour] + [1.0]
        self.session.call("changeVisualShape", plane, -1, rgbaColor=rgba, textureUniqueId=-1)
        return plane

    def _load_box(self, part: Part) -> int:
        half, centre, yaw = _box_of(part)
        call = self.session.call
        shape = call("createCollisionShape", self.session.pb.GEOM_BOX, halfExtents=half)
        rgba = [c / 255 for c in part.colour] + [1.0]
        look = call("createVisualShape", self.session.pb.GEOM_BOX, halfExtents=half, rgbaColor=rgba)
        orientation = call("getQuaternionFromEuler", (0.0, 0.0, yaw))
        return int(
            call(
                "createMultiBody",
                baseMass=0.0,
                baseCollisionShapeIndex=shape,
                baseVisualShapeIndex=look,
                basePosition=centre,
                baseOrientation=orientation,
            )
        )

    def _show(self, robot: bool, obstacles: bool) -> None:
        """Put the robot and the obstacles in the world or far away (out of every picture)."""
        if self._shown == (robot, obstacles):
            return
        for body, shown in [(self.robot.body, robot)] + [
            (b, obstacles) for b in self._obstacle_bodies
        ]:
            position, orientation = self._home[body]
            where = position if shown else _AWAY
            self.session.call("resetBasePositionAndOrientation", body, where, orientation)
        self._shown = (robot, obstacles)

    # -- what the cameras see -------------------------------------------------------------

    def render(self, q: ArrayLike | None = None, what: What = "both") -> NDArray[np.uint8]:
        """Noise-free picture of the scene; see :meth:`BaseScene.render`."""
        pose = self._check_what(q, what)
        with self.session.lock:
            if pose is not None:
                self.robot.set_pose(pose)
            self._show(pose is not None, what in ("obstacles", "both"))
            return self._stack(self._renderer.colour())

    # -- ground truth ---------------------------------------------------------------------

    def _mask(self, coverage: list[NDArray[np.float64]], conservative: bool) -> NDArray[np.bool_]:
        # Coverage is measured on the sub-pixels: any of them for a conservative mask, half of
        # them standing in for "the pixel's centre" otherwise.
        return self._stack([c > 0.0 if conservative else c >= 0.5 for c in coverage])

    def robot_mask(self, q: ArrayLike, conservative: bool = True) -> NDArray[np.bool_]:
        """Silhouette of the robot at ``q`` in each camera, from pybullet's segmentation mask
        at the drawing resolution; see :meth:`BaseScene.robot_mask`."""
        pose = self.robot.check_q(q)
        with self.session.lock:
            self.robot.set_pose(pose)
            self._show(True, False)
            return self._mask(self._renderer.coverage([self.robot.body]), conservative)

    def obstacle_mask(self, conservative: bool = True) -> NDArray[np.bool_]:
        """Silhouette of all obstacles in each camera; see :meth:`BaseScene.obstacle_mask`."""
        if conservative not in self._obstacle_mask:
            with self.session.lock:
                self._show(False, True)
                cover = self._renderer.coverage(self._obstacle_bodies)
            self._obstacle_mask[conservative] = self._mask(cover, conservative)
        return self._obstacle_mask[conservative].copy()

    def contacts(self, q: ArrayLike) -> Contacts:
        """What the robot at ``q`` touches: an obstacle, the ground, itself (ground truth)."""
        pose = self.robot.check_q(q)
        with self.session.lock:
            self.robot.set_pose(pose)
            self._show(True, True)
            test = self._collision
            return Contacts(test.obstacle_contact(), test.ground_contact(), test.self_contact())

    def _feasible(self, q: NDArray[np.float64]) -> bool:
        with self.session.lock:
            self.robot.set_pose(q)
            self._show(True, True)
            return not (self._collision.ground_contact() or self._collision.self_contact())

    def collides(self, q: ArrayLike) -> bool:
        """Whether the robot at ``q`` touches an obstacle, the ground (a moving link) or itself,
        by pybullet's closest-point test (ground truth, for tests only)."""
        pose = self.robot.check_q(q)
        with self.session.lock:
            self.robot.set_pose(pose)
            self._show(True, True)
            return self._collision()

    # -- copies ---------------------------------------------------------------------------

    def __getstate__(self) -> dict[str, Any]:
        # A pybullet server cannot be pickled: the copy is built again from the arguments.
        return dict(self._args)

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(**state)  # type: ignore[misc]

    def __repr__(self) -> str:
        return (
            f"UrdfScene({self.robot.urdf.name!r}, joints={list(self.robot.joint_names)}, "
            f"obstacles={[o.name for o in self.obstacles]}, cameras={list(self.camera_names)})"
        )
