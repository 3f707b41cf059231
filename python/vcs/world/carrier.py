"""Two planar arms carrying a box of water that must stay upright (paper, section VI-C, fig. 8).

Four joints, but the closed chain (both hands hold the box) and the verticality of the box
leave two degrees of freedom: the box's position. Poses are therefore made from a box position
by inverse kinematics of each arm, never by drawing joint angles at random.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs.errors import InputError
from vcs.world.parts import Part, disc, rectangle, segment_bar
from vcs.world.planar import BASE_COLOUR, PLANAR_HEIGHT, two_link_ik
from vcs.world.robot import PALETTE, Robot, limits_array

__all__ = ["TwoArmCarrier"]

BOX_COLOUR = (150, 100, 50)
WATER_COLOUR = (20, 190, 200)


class TwoArmCarrier(Robot):
    """Two two-link arms, bases on the floor apart, holding a level box between their hands.

    The picture is a front view of the arms' vertical plane: ``x`` right, ``y`` up (gravity is
    ``-y``). ``q = (left_shoulder, left_elbow, right_shoulder, right_elbow)`` in radians; the
    left hand holds the middle of the box's left side, the right hand its right side.

    Parameters
    ----------
    base_separation : float
        Distance between the two shoulders, centred on ``x = 0``.
    link_lengths : tuple of float
        Upper arm and forearm lengths (both arms alike).
    box_size : tuple of float
        Width and height of the box.
    box_region : tuple of float
        ``(xmin, xmax, ymin, ymax)`` for the box centre; sampling keeps the reachable part.
    link_width : float
        Width of the links.
    limit_deg : tuple of float
        Symmetric limits of shoulders and elbows, degrees.

    Attributes
    ----------
    manifold_dim : int
        Dimension of the set of poses the robot can take (2: the box position), which is what
        :func:`vcs.estimate_dof` measures from sightings; ``n_dof`` stays the joint count 4.

    Notes
    -----
    The elbows point outwards (the left arm's elbow on the counter-clockwise side of its
    shoulder-to-hand line, the right arm's mirrored), one fixed branch of the inverse
    kinematics, so that each box position has exactly one pose.
    """

    manifold_dim = 2

    def __init__(
        self,
        base_separation: float = 0.8,
        link_lengths: tuple[float, float] = (0.7, 0.6),
        box_size: tuple[float, float] = (0.34, 0.24),
        box_region: tuple[float, float, float, float] = (-0.5, 0.5, 0.35, 1.4),
        link_width: float = 0.12,
        limit_deg: tuple[float, float] = (170.0, 150.0),
    ) -> None:
        self.bases = np.array([[-0.5 * base_separation, 0.0], [0.5 * base_separation, 0.0]])
        self.link_lengths = np.asarray(link_lengths, dtype=np.float64)
        self.box_size = (float(box_size[0]), float(box_size[1]))
        self.box_region = tuple(float(v) for v in box_region)
        self.link_width = float(link_width)
        a, b = np.radians(limit_deg)
        self.joint_names = ("left_shoulder", "left_elbow", "right_shoulder", "right_elbow")
        self.joint_limits = limits_array([(-a, a), (-b, b)] * 2)
        rng = np.random.default_rng(0)
        if not self._feasible_box_positions(rng, 1000)[1].any():
            raise InputError("no box position in box_region is reachable by both arms")

    def q_from_box(self, xy: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Joint angles that hold the box level with its centre at ``xy``.

        Parameters
        ----------
        xy : array_like of shape (n, 2)
            Box centres.

        Returns
        -------
        q : ndarray of shape (n, 4)
        feasible : ndarray of shape (n,), bool
            Both hands reach and every joint is inside its limits.
        """
        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        half = 0.5 * self.box_size[0]
        left = xy - [half, 0.0] - self.bases[0]
        right = xy + [half, 0.0] - self.bases[1]
        l1, l2 = self.link_lengths
        ql, okl = two_link_ik(left, l1, l2, elbow=-1)
        qr, okr = two_link_ik(right, l1, l2, elbow=1)
        q = np.hstack([ql, qr])
        lim = self.joint_limits
        inside = np.all((q >= lim[:, 0]) & (q <= lim[:, 1]), axis=1)
        return q, okl & okr & inside

    def _feasible_box_positions(self, rng: np.random.Generator, n: int):
        xmin, xmax, ymin, ymax = self.box_region
        xy = np.column_stack([rng.uniform(xmin, xmax, n), rng.uniform(ymin, ymax, n)])
        q, ok = self.q_from_box(xy)
        return q, ok

    def sample_q(self, rng: np.random.Generator, n: int) -> NDArray[np.float64]:
        """Draw ``n`` feasible poses: box centres uniform over the reachable part of
        ``box_region`` (by rejection), each solved by inverse kinematics."""
        n = int(n)
        chunks, have = [], 0
        while have < n:
            q, ok = self._feasible_box_positions(rng, max(2 * (n - have), 64))
            chunks.append(q[ok])
            have += int(ok.sum())
        return np.vstack(chunks)[:n] if chunks else np.empty((0, 4))

    def hands(self, q: ArrayLike) -> NDArray[np.float64]:
        """Forward kinematics of the two hands, shape ``(2, 2)`` (left, right)."""
        q = np.asarray(q, dtype=np.float64)
        l1, l2 = self.link_lengths
        out = np.empty((2, 2))
        for k in range(2):
            a, b = q[2 * k], q[2 * k] + q[2 * k + 1]
            out[k] = self.bases[k] + [
                l1 * np.cos(a) + l2 * np.cos(b),
                l1 * np.sin(a) + l2 * np.sin(b),
            ]
        return out

    def box_pose(self, q: ArrayLike) -> tuple[float, float, float]:
        """``(x, y, angle)`` of the box held by the hands at pose ``q`` (angle in radians, 0 when
        level). The box hangs between the hands, so a pose that breaks the closed chain shows a
        tilted box rather than an error: interpolated poses stay drawable."""
        left, right = self.hands(q)
        c = 0.5 * (left + right)
        d = right - left
        return float(c[0]), float(c[1]), float(np.arctan2(d[1], d[0]))

    def parts(self, q: ArrayLike) -> list[Part]:
        q = np.asarray(q, dtype=np.float64)
        l1 = self.link_lengths[0]
        w = self.link_width
        out = [
            Part(f"{s}_base", disc(b, 0.09), PLANAR_HEIGHT, BASE_COLOUR)
            for s, b in zip(("left", "right"), self.bases, strict=True)
        ]
        hands = self.hands(q)
        for k, side in enumerate(("left", "right")):
            elbow = self.bases[k] + l1 * np.array([np.cos(q[2 * k]), np.sin(q[2 * k])])
            out.append(
                Part(
                    f"{side}_upper",
                    segment_bar(self.bases[k], elbow, w, 0.5 * w),
                    PLANAR_HEIGHT,
                    PALETTE[2 * k],
                )
            )
            out.append(
                Part(
                    f"{side}_fore",
                    segment_bar(elbow, hands[k], w, 0.5 * w),
                    PLANAR_HEIGHT,
                    PALETTE[2 * k + 1],
                )
            )
        x, y, angle = self.box_pose(q)
        bw, bh = self.box_size
        c, s = np.cos(angle), np.sin(angle)
        # The water fills the lower part of the box; its level line shows the box's tilt.
        water_centre = (x + 0.2 * bh * s, y - 0.2 * bh * c)
        out.append(Part("box", rectangle((x, y), (bw, bh), angle), PLANAR_HEIGHT, BOX_COLOUR))
        out.append(
            Part(
                "water",
                rectangle(water_centre, (0.8 * bw, 0.45 * bh), angle),
                PLANAR_HEIGHT,
                WATER_COLOUR,
            )
        )
        return out
