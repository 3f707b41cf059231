"""The SCARA arm of the paper's second case study (section VI-B, figure 7), with heights.

Two revolute joints swing the links in horizontal planes, a vertical quill lowers the tool, and
the wrist turns it. Seen by a ceiling camera with perspective, lowering the tool takes it away
from the camera, so the quill's translation shows as a change of scale; the tool is an
asymmetric, two-coloured "L" so that its rotation shows too.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs.errors import InputError
from vcs.world.camera import PinholeCamera
from vcs.world.parts import Part, disc, rectangle, segment_bar
from vcs.world.planar import BASE_COLOUR
from vcs.world.robot import PALETTE, Robot, limits_array

__all__ = ["Scara"]


class Scara(Robot):
    """A 4-DOF SCARA: shoulder, elbow, quill (vertical travel) and wrist.

    ``q = (shoulder, elbow, lower, wrist)``: two angles of the links (radians), how far the
    quill has lowered the tool from its top position (metres), and the tool angle relative to
    the forearm (radians).

    Parameters
    ----------
    link_lengths : tuple of float
        Upper arm and forearm lengths (axis to axis).
    column_height : float
        Height of the top of the base column; the upper arm lies just below it, the forearm just
        below the upper arm.
    travel : float
        Quill travel: ``lower`` ranges over ``[0, travel]``.
    limit_deg : tuple of float
        Symmetric limits of the shoulder, elbow and wrist, in degrees. The wrist stays short of
        +-180 so that the tool never hides whole under the forearm.
    tool_length : float
        Length of the tool's long arm; the rest of the "L" scales with it.

    Notes
    -----
    Heights: column ``[0, H]``, upper arm ``[H - t, H]``, forearm ``[H - 2t, H - t]`` with
    ``t = 0.08``; the tool plate is ``0.04`` thick with its bottom at ``H - 2t - 0.06 - lower``.
    An obstacle of height ``h`` touches the tool only when that bottom is below ``h``.

    The defaults (a 1 m reach, 0.5 m of quill travel, like industrial SCARAs of that reach with
    0.4-0.45 m Z strokes) make the quill visible from the 2.5 m ceiling camera: lowering the tool
    shrinks it by about 20% and pulls it towards the image centre by up to 4 px at 64x64. With
    the earlier 0.25 m travel under a 0.5 m column the change was 10%, under a pixel on the tool,
    and the sightings looked 3-dimensional to every estimator (``vcs.estimate_dof``); the tool,
    0.4 m then, is 0.5 m long so that the wrist turns more than a blurred pixel or two.
    """

    thickness = 0.08
    tool_thickness = 0.04

    def __init__(
        self,
        link_lengths: tuple[float, float] = (0.55, 0.45),
        column_height: float = 0.8,
        travel: float = 0.5,
        limit_deg: tuple[float, float, float] = (135.0, 135.0, 120.0),
        tool_length: float = 0.5,
    ) -> None:
        self.tool_length = float(tool_length)
        self.link_lengths = np.asarray(link_lengths, dtype=np.float64)
        self.column_height = float(column_height)
        self.travel = float(travel)
        if self.tool_top(self.travel) - self.tool_thickness < 0:
            raise InputError(
                f"travel={travel} would push the tool through the floor "
                f"(column_height={column_height})"
            )
        a, b, c = (np.radians(x) for x in limit_deg)
        self.joint_names = ("shoulder", "elbow", "lower", "wrist")
        self.joint_limits = limits_array([(-a, a), (-b, b), (0.0, self.travel), (-c, c)])

    def tool_top(self, lower: float) -> float:
        """Height of the top of the tool plate for a quill position ``lower``."""
        return self.column_height - 2 * self.thickness - 0.06 - lower + self.tool_thickness

    def wrist_position(self, q: ArrayLike) -> NDArray[np.float64]:
        """Plane position ``(x, y)`` of the quill axis."""
        t1, t2 = np.asarray(q, dtype=np.float64)[:2]
        l1, l2 = self.link_lengths
        return np.array(
            [l1 * np.cos(t1) + l2 * np.cos(t1 + t2), l1 * np.sin(t1) + l2 * np.sin(t1 + t2)]
        )

    def parts(self, q: ArrayLike) -> list[Part]:
        t1, t2, lower, t4 = np.asarray(q, dtype=np.float64)
        l1, _ = self.link_lengths
        h, t = self.column_height, self.thickness
        elbow = np.array([l1 * np.cos(t1), l1 * np.sin(t1)])
        wrist = self.wrist_position(q)
        top = self.tool_top(lower)
        z_tool = (top - self.tool_thickness, top)
        # The tool's frame: x along the long arm of the "L", y along its short finger.
        phi = t1 + t2 + t4
        ux, uy = np.array([np.cos(phi), np.sin(phi)]), np.array([-np.sin(phi), np.cos(phi)])
        # Sized to stay a few pixels wide at 64x64 and to reach out from under the forearm.
        s = self.tool_length / 0.4
        long_arm = rectangle(wrist + 0.12 * s * ux, (0.4 * s, 0.12 * s), phi)
        finger = rectangle(wrist + s * (0.26 * ux + 0.1 * uy), (0.12 * s, 0.2 * s), phi)
        heel = rectangle(wrist - 0.1 * s * ux, (0.1 * s, 0.12 * s), phi)
        return [
            Part("column", disc((0.0, 0.0), 0.1), (0.0, h), BASE_COLOUR),
            Part("upper_arm", segment_bar((0, 0), elbow, 0.16, 0.08), (h - t, h), PALETTE[1]),
            Part("forearm", segment_bar(elbow, wrist, 0.13, 0.065), (h - 2 * t, h - t), PALETTE[2]),
            Part("quill", disc(wrist, 0.025), (z_tool[1], h - 2 * t), (200, 200, 200)),
            Part("tool_heel", heel, z_tool, PALETTE[5]),
            Part("tool_arm", long_arm, z_tool, PALETTE[3]),
            Part("tool_finger", finger, z_tool, PALETTE[0]),
        ]

    def workspace_bounds(self, n_poses: int = 0) -> tuple[float, float, float, float]:
        """The disk of full reach plus the tool's length."""
        r = float(self.link_lengths.sum()) + 0.35 * self.tool_length / 0.4
        return (-r, r, -r, r)

    def ceiling_camera(
        self, height: float = 2.5, resolution: tuple[int, int] = (64, 64), name: str = "ceiling"
    ) -> PinholeCamera:
        """A pinhole camera above the base, looking down, that sees the whole reach at the
        height of the upper arm (the nearest, hence widest-looking, part)."""
        r = self.workspace_bounds()[1] * 1.02
        depth = height - self.column_height
        fov = 2 * np.degrees(np.arctan(r / depth))
        return PinholeCamera(
            (0.0, 0.0, height), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), fov, resolution, name
        )

    def side_camera(
        self, distance: float = 4.0, resolution: tuple[int, int] = (64, 64), name: str = "side"
    ) -> PinholeCamera:
        """A pinhole camera on the ``-y`` side at mid height, looking horizontally at the base:
        the view in which heights show (a second view for the roadmap, paper section IV)."""
        r = self.workspace_bounds()[1] * 1.05
        zc = 0.5 * self.column_height
        fov = 2 * np.degrees(np.arctan(r / (distance - r)))
        return PinholeCamera(
            (0.0, -distance, zc), (0.0, 0.0, zc), (0.0, 0.0, 1.0), fov, resolution, name
        )
