"""Ready-made scenes for the paper's case studies, shared by demos, tests and benchmarks; and
two industrial arms from URDF files (pybullet, the optional ``urdf`` extra)."""

from __future__ import annotations

from vcs.errors import InputError
from vcs.world.base_scene import BaseScene
from vcs.world.carrier import TwoArmCarrier
from vcs.world.obstacles import Box, Obstacle, Table, WallWithHole
from vcs.world.planar import DiskRobot, PlanarArm, TrajectoryArm
from vcs.world.robot import Robot
from vcs.world.scara import Scara
from vcs.world.scene import Scene

__all__ = ["DEMOS", "URDF_DEMOS", "demo_scene"]

#: The paper's case studies, built-in robots drawn as prisms.
DEMOS = ("disk", "arm2", "arm3", "trajectory", "scara", "carrier")
#: Arms from pybullet_data's URDF files, rendered and collided by pybullet (needs the extra).
URDF_DEMOS = ("panda", "xarm")

# The moved joints of the URDF arms turn about y when the others are held at zero, so the
# default camera, looking along +y, sees them move in its picture plane. The ranges keep each
# arm mostly in front of and above its base, for a tighter frame. Within them a link touches
# the ground in 23% (Panda) and 20% (xArm) of uniform draws, and the robot itself in 1% and
# 2%; those poses are not babbled (UrdfScene's feasible_only).
_PANDA_JOINTS = {
    "panda_joint2": (-0.5, 1.2),  # shoulder
    "panda_joint4": (-2.6, -0.8),  # elbow
    "panda_joint6": (0.8, 3.2),  # wrist
}
_XARM_JOINTS = {"joint2": (-1.0, 1.6), "joint3": (-2.8, -0.2)}  # shoulder, elbow


def _urdf_scene(
    name: str, obstacles: bool, resolution: tuple[int, int], **scene_kwargs
) -> BaseScene:
    # Imported here: vcs.world.urdf needs pybullet only once a scene is built, and the
    # built-in demos must not pay for it at all.
    from vcs.world.urdf import UrdfScene

    # A thin pillar in front of the base, as tall as the hand reaches low: 36% (Panda) and
    # 43% (xArm) of the babbled poses touch it, and it blocks the straight line (in q) between
    # 32% and 18% of pairs of free poses, which must go over it.
    urdf, joints, box = {
        "panda": (
            "franka_panda/panda.urdf",
            _PANDA_JOINTS,
            Box(center=(0.7, 0.0), size=(0.1, 0.3), height=0.6, colour=(90, 60, 30)),
        ),
        "xarm": (
            "xarm/xarm6_robot.urdf",
            _XARM_JOINTS,
            Box(center=(0.5, 0.0), size=(0.1, 0.3), height=0.5, colour=(90, 60, 30)),
        ),
    }[name]
    return UrdfScene(
        urdf,
        list(joints),
        limits=joints,
        obstacles=[box] if obstacles else (),
        paint_links=True,
        resolution=resolution,
        **scene_kwargs,
    )


def demo_scene(
    name: str, *, obstacles: bool = True, resolution: tuple[int, int] = (64, 64), **scene_kwargs
) -> BaseScene:
    """The scene of one case study.

    Parameters
    ----------
    name : {"disk", "arm2", "arm3", "trajectory", "scara", "carrier", "panda", "xarm"}
        ``"disk"``: a disk robot in a room with a long table (paper figure 1). ``"arm2"``,
        ``"arm3"``: planar arms with two and three links beside a box (figure 2).
        ``"trajectory"``: the one-line arm (figure 2, Nao) with a box across its path.
        ``"scara"``: the SCARA under a ceiling camera, with a low box and a tall pillar
        (figure 7). ``"carrier"``: the two-arm box carrier under a wall with a hole (figure 8).
        ``"panda"``: a Franka Panda (pybullet_data's URDF) moving its shoulder, elbow and wrist
        (joints 2, 4, 6) in the plane a side camera sees, a thin box in front of it.
        ``"xarm"``: a UFactory xArm6 moving its shoulder and elbow (joints 2, 3), a thin box.
    obstacles : bool
        False gives the same robot and cameras with an empty workspace (for babbling).
    resolution : tuple of int
        ``(height, width)`` of the camera.
    **scene_kwargs
        Passed to :class:`Scene` or :class:`~vcs.world.urdf.UrdfScene` (``noise_std``,
        ``brightness``, ...); the carrier and the trajectory arm default to
        ``supersample=8``, which their small or dense motions need.

    Returns
    -------
    Scene or UrdfScene

    Raises
    ------
    InputError
        Unknown ``name``.
    MissingDependencyError
        ``"panda"`` or ``"xarm"`` without pybullet.
    """
    if name in URDF_DEMOS:
        return _urdf_scene(name, obstacles, resolution, **scene_kwargs)
    robot: Robot
    obs: list[Obstacle]
    if name == "disk":
        robot = DiskRobot()
        obs = [Table(center=(0.5, 0.55), size=(0.5, 0.12))]
    elif name in ("arm2", "arm3"):
        robot = PlanarArm(int(name[-1]))
        obs = [Box(center=(0.55, 0.45), size=(0.25, 0.2), angle=0.3, colour=(90, 60, 30))]
    elif name == "trajectory":
        robot = TrajectoryArm()
        obs = [Box(center=(0.75, 0.55), size=(0.2, 0.2), colour=(90, 60, 30))]
        # One joint filmed densely: the arm's centroid travels 31 px in all, so 4000
        # sightings lie about a hundredth of a pixel apart, finer than the coverage errors
        # of 4x supersampling, which then read as a second dimension (estimate_dof gave 2
        # at 1 grey level of noise); 8x gives 1.
        scene_kwargs.setdefault("supersample", 8)
    elif name == "scara":
        robot = Scara()
        obs = [
            Box(
                center=(0.6, -0.3),
                size=(0.3, 0.3),
                height=0.15,
                colour=(90, 60, 30),
                name="low_box",
            ),
            Box(
                center=(-0.5, 0.55),
                size=(0.15, 0.15),
                height=1.0,  # above the 0.8 m column: the links hit it whatever the quill does
                colour=(110, 70, 160),
                name="pillar",
            ),
        ]
    elif name == "carrier":
        robot = TwoArmCarrier()
        # The hole spans |x| < 0.6: the box and both forearms fit through it together only
        # when the box is near the middle (135 of 286 sighted poses with the box above the
        # wall are free), so the roadmap must find the way through.
        obs = [WallWithHole(start=(-1.6, 0.9), end=(1.6, 0.9), hole=(1.0, 2.2))]
        # The box sweeps only ~25 px of the frame, so 2000 sightings lie ~0.4 px apart. At 4x
        # supersampling OpenCV's antialiased fill leaves coverage errors of that order, which
        # read as extra dimensions (estimate_dof gave 3); a real sensor integrates exactly,
        # and 8x comes close at the same cost.
        scene_kwargs.setdefault("supersample", 8)
    else:
        raise InputError(f"unknown demo {name!r}; choose one of {DEMOS + URDF_DEMOS}")
    return Scene(robot, obs if obstacles else (), resolution=resolution, **scene_kwargs)
