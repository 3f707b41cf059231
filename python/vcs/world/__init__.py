"""The simulated body and camera: the robots of the paper's case studies, their workspace with
obstacles, cameras that picture them, motor babbling, and sightings files.

It plays the part of the paper's robots and camera. The planner never looks inside: it only
calls :meth:`Scene.observe` and reads :class:`Sightings`; :meth:`Scene.collides` and the
exact masks are ground truth for tests and evaluation. Any robot with a URDF file joins them
through pybullet (:class:`UrdfScene`, the optional ``urdf`` extra), behind the same interface
(:class:`BaseScene`).
"""

from vcs.io.sightings import Sightings, read_q_csv
from vcs.world.base_scene import BaseScene
from vcs.world.camera import Camera, OrthographicCamera, PinholeCamera
from vcs.world.carrier import TwoArmCarrier
from vcs.world.demos import DEMOS, URDF_DEMOS, demo_scene
from vcs.world.imaging import Imaging
from vcs.world.obstacles import Box, Obstacle, Table, WallWithHole
from vcs.world.parts import Part
from vcs.world.planar import DiskRobot, PlanarArm, TrajectoryArm, two_link_ik
from vcs.world.robot import BaseRobot, Robot
from vcs.world.sampling import obstacle_pictures, sample
from vcs.world.scara import Scara
from vcs.world.scene import Scene
from vcs.world.urdf import UrdfScene

__all__ = [
    "BaseRobot",
    "Robot",
    "Part",
    "DiskRobot",
    "PlanarArm",
    "TrajectoryArm",
    "Scara",
    "TwoArmCarrier",
    "two_link_ik",
    "Camera",
    "OrthographicCamera",
    "PinholeCamera",
    "Imaging",
    "Obstacle",
    "Box",
    "Table",
    "WallWithHole",
    "BaseScene",
    "Scene",
    "UrdfScene",
    "sample",
    "obstacle_pictures",
    "Sightings",
    "read_q_csv",
    "DEMOS",
    "URDF_DEMOS",
    "demo_scene",
]
