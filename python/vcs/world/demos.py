"""Ready-made scenes for the paper's case studies, shared by demos, tests and benchmarks."""

from __future__ import annotations

from vcs.errors import InputError
from vcs.world.carrier import TwoArmCarrier
from vcs.world.obstacles import Box, Obstacle, Table, WallWithHole
from vcs.world.planar import DiskRobot, PlanarArm, TrajectoryArm
from vcs.world.robot import Robot
from vcs.world.scara import Scara
from vcs.world.scene import Scene

__all__ = ["DEMOS", "demo_scene"]

DEMOS = ("disk", "arm2", "arm3", "trajectory", "scara", "carrier")


def demo_scene(
    name: str, *, obstacles: bool = True, resolution: tuple[int, int] = (64, 64), **scene_kwargs
) -> Scene:
    """The scene of one case study.

    Parameters
    ----------
    name : {"disk", "arm2", "arm3", "trajectory", "scara", "carrier"}
        ``"disk"``: a disk robot in a room with a long table (paper figure 1). ``"arm2"``,
        ``"arm3"``: planar arms with two and three links beside a box (figure 2).
        ``"trajectory"``: the one-line arm (figure 2, Nao) with a box across its path.
        ``"scara"``: the SCARA under a ceiling camera, with a low box and a tall pillar
        (figure 7). ``"carrier"``: the two-arm box carrier under a wall with a hole (figure 8).
    obstacles : bool
        False gives the same robot and cameras with an empty workspace (for babbling).
    resolution : tuple of int
        ``(height, width)`` of the camera.
    **scene_kwargs
        Passed to :class:`Scene` (``noise_std``, ``brightness``, ...); the carrier and the
        trajectory arm default to ``supersample=8``, which their small or dense motions need.

    Returns
    -------
    Scene
    """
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
        raise InputError(f"unknown demo {name!r}; choose one of {DEMOS}")
    return Scene(robot, obs if obstacles else (), resolution=resolution, **scene_kwargs)
