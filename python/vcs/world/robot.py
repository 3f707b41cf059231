"""What every simulated robot offers: joint names and limits, valid random poses, and its shape.

A robot is the paper's "unknown motor plant" (section I): the learner only sends it
configurations ``q`` and looks at the pictures. :class:`BaseRobot` is that contract alone (what
sampling, the demos and the planner ask of a robot); :class:`Robot` adds the built-in robots'
shape, the kinematics in :meth:`Robot.parts`, which returns the geometry that both the camera and
the collision check use. A robot described elsewhere (a URDF model in pybullet,
:mod:`vcs.world.urdf`) is a :class:`BaseRobot` whose shape lives in its physics engine.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs.errors import InputError
from vcs.world.parts import Part

__all__ = ["BaseRobot", "Robot", "PALETTE", "limits_array"]

# Saturated colours, far from each other and from the grey floor, so that every part is
# visually distinguishable (paper, note 1) and segmentation thresholds have room.
PALETTE: tuple[tuple[int, int, int], ...] = (
    (220, 40, 40),  # red
    (40, 90, 220),  # blue
    (30, 170, 60),  # green
    (240, 170, 20),  # orange
    (150, 50, 200),  # purple
    (20, 190, 200),  # cyan
    (230, 60, 170),  # magenta
    (120, 80, 30),  # brown
)


class BaseRobot:
    """What every simulated robot offers: named joints with limits, and valid random poses.

    Attributes
    ----------
    n_dof : int
        Number of motor commands, the length of ``q``.
    joint_limits : ndarray of shape (n_dof, 2)
        Lower and upper limit of each joint (radians for revolute joints, metres otherwise).
    joint_names : tuple of str
        One name per joint, used in error messages and files.
    """

    joint_limits: NDArray[np.float64]
    joint_names: tuple[str, ...]

    @property
    def n_dof(self) -> int:
        """Number of degrees of freedom of the motor command."""
        return len(self.joint_names)

    def sample_q(self, rng: np.random.Generator, n: int) -> NDArray[np.float64]:
        """Draw ``n`` valid poses, uniformly within the joint limits.

        Parameters
        ----------
        rng : numpy.random.Generator
            Source of randomness.
        n : int
            Number of poses.

        Returns
        -------
        ndarray of shape (n, n_dof)
        """
        lo, hi = self.joint_limits[:, 0], self.joint_limits[:, 1]
        return lo + (hi - lo) * rng.random((int(n), self.n_dof))

    def check_q(self, q: ArrayLike) -> NDArray[np.float64]:
        """Validate one pose and return it as float64 of shape ``(n_dof,)``.

        Raises
        ------
        InputError
            If ``q`` has the wrong length, is not finite, or a joint is outside its limits
            (the joint is named in the message).
        """
        arr = np.asarray(q, dtype=np.float64)
        if arr.shape != (self.n_dof,):
            raise InputError(
                f"q must have shape ({self.n_dof},) for {type(self).__name__}, got {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise InputError(f"q must be finite, got {arr.tolist()}")
        # A hair of tolerance: poses interpolated between two valid ones, or read back from a
        # text file, may round just past a limit.
        tol = 1e-9
        for i, name in enumerate(self.joint_names):
            lo, hi = self.joint_limits[i]
            if not lo - tol <= arr[i] <= hi + tol:
                raise InputError(
                    f"joint {name!r} (index {i}) = {arr[i]:.6g} is outside its limits "
                    f"[{lo:.6g}, {hi:.6g}]"
                )
        return arr

    def __repr__(self) -> str:
        return f"{type(self).__name__}(n_dof={self.n_dof})"


class Robot(BaseRobot, ABC):
    """Base class of the built-in robots, drawn and collided as convex prisms
    (:class:`~vcs.world.parts.Part`); see :class:`BaseRobot` for the joints."""

    @abstractmethod
    def parts(self, q: ArrayLike) -> list[Part]:
        """The robot's shape at pose ``q``, as convex prisms with colours.

        Parameters
        ----------
        q : array_like of shape (n_dof,)

        Returns
        -------
        list of Part
            Drawn in this order when they lie at the same depth (later ones on top).
        """

    def workspace_bounds(self, n_poses: int = 2000) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` of the plane region the robot's parts occupy over
        ``n_poses`` fixed random valid poses; the default cameras frame it.

        Sampling rather than the full reach keeps the framing tight for constrained robots (the
        carrier never stretches its arms out sideways).
        """
        rng = np.random.default_rng(0)
        pts = np.concatenate(
            [p.footprint for q in self.sample_q(rng, n_poses) for p in self.parts(q)]
        )
        return (
            float(pts[:, 0].min()),
            float(pts[:, 0].max()),
            float(pts[:, 1].min()),
            float(pts[:, 1].max()),
        )


def limits_array(pairs: Sequence[tuple[float, float]]) -> NDArray[np.float64]:
    lim = np.array(pairs, dtype=np.float64).reshape(-1, 2)
    if np.any(lim[:, 0] >= lim[:, 1]):
        raise InputError(f"joint limits must have lower < upper, got {lim.tolist()}")
    return lim
