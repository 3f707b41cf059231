"""Any robot described by a URDF file, as a scene: pybullet's tiny renderer is the camera and its
collision test the ground truth (the optional ``urdf`` extra: ``pip install
'visual-cspace[urdf]'``).

Importing this package needs no pybullet; building a scene without it raises
:class:`vcs.MissingDependencyError`.
"""

from vcs.world.urdf.framing import framing_camera, reach_box
from vcs.world.urdf.robot import JointInfo, UrdfRobot
from vcs.world.urdf.scene import Contacts, UrdfScene
from vcs.world.urdf.session import Session, find_urdf

__all__ = [
    "UrdfScene",
    "UrdfRobot",
    "Contacts",
    "JointInfo",
    "Session",
    "find_urdf",
    "framing_camera",
    "reach_box",
]
