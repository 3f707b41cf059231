"""A default camera for a URDF robot: from one side, framing everywhere its links go."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vcs.errors import InputError
from vcs.world.camera import PinholeCamera
from vcs.world.urdf.robot import UrdfRobot
from vcs.world.urdf.session import Session

__all__ = ["reach_box", "framing_camera"]


def reach_box(session: Session, robot: UrdfRobot, n_poses: int = 200) -> NDArray[np.float64]:
    """Corners ``(lower, upper)``, shape ``(2, 3)``, of the axis-aligned box holding every link
    over ``n_poses`` fixed random valid poses (pybullet's link bounding boxes); the pose the
    session holds is changed."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for q in robot.sample_q(np.random.default_rng(0), n_poses):
        robot.set_pose(q)
        for link in robot.links:
            a, b = session.call("getAABB", robot.body, link)
            lo, hi = np.minimum(lo, a), np.maximum(hi, b)
    return np.stack([lo, hi])


def framing_camera(
    box: NDArray[np.float64],
    *,
    direction: tuple[float, float, float] = (0.0, 1.0, 0.0),
    up: tuple[float, float, float] = (0.0, 0.0, 1.0),
    resolution: tuple[int, int] = (64, 64),
    distance: float | None = None,
    margin: float = 0.05,
    name: str = "side",
) -> PinholeCamera:
    """A pinhole camera looking along ``direction`` at the centre of ``box`` from ``distance``
    (default three times the box's diagonal), its field of view just wide enough to see the
    whole box, with ``margin`` (a fraction of the field) to spare.

    The default looks along ``+y`` with ``z`` up: an arm whose moved joints turn about ``y``
    moves in the picture's plane, the paper's side view.
    """
    box = np.asarray(box, dtype=np.float64)
    centre = box.mean(axis=0)
    d = np.asarray(direction, dtype=np.float64)
    if np.linalg.norm(d) == 0:
        raise InputError("direction must not be zero")
    d /= np.linalg.norm(d)
    dist = 3.0 * float(np.linalg.norm(box[1] - box[0])) if distance is None else float(distance)
    eye = tuple(float(x) for x in centre - dist * d)
    target = tuple(float(x) for x in centre)
    probe = PinholeCamera(eye, target, up, 60.0, resolution, name)  # type: ignore[arg-type]
    corners = np.array(
        [[box[i, 0], box[j, 1], box[k, 2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)]
    )
    xyz = probe._camera_coords(corners)
    if np.any(xyz[:, 2] <= 0):
        raise InputError("the camera is inside the robot's reach: give a larger distance")
    h, w = probe.resolution
    # The half-width each corner needs, horizontally and (scaled to horizontal) vertically.
    need = max(np.abs(xyz[:, 0] / xyz[:, 2]).max(), np.abs(xyz[:, 1] / xyz[:, 2]).max() * w / h)
    fov = 2.0 * np.degrees(np.arctan(need * (1.0 + 2.0 * margin)))
    return PinholeCamera(eye, target, up, float(fov), resolution, name)  # type: ignore[arg-type]
