"""How the Visual Roadmap sees the robot (paper, algorithm 2 and section V-B).

The roadmap knows the robot only through its senses, as OMPL's planners know theirs only
through a ``StateValidityChecker`` and a ``MotionValidator``. The split is the same: the senses
*see* (the robot's silhouettes at a command, or in a picture of it, and where a picture puts
the robot), and the roadmap *judges* what they saw. A pose is free when its silhouettes miss
the obstacles in at least one view (the Visual Collision Theorem,
:meth:`~vcs.plan.roadmap.MaskRoadmap.silhouettes_free`); a motion is free when every pose its
subdivision checks is (:meth:`~vcs.plan.roadmap.MaskRoadmap.segment_free`).

* :class:`Senses` -- what every roadmap consults: ``silhouettes(q)``, with the number of
  cameras and the size of their masks;
* :class:`LocatingSenses` -- senses that also read pictures of the robot, so that a start or
  goal may be given as a picture (:class:`~vcs.plan.pictures.PictureSenses`);
* :class:`CameraSenses` -- the robot at hand: move it to the command, take the cameras'
  pictures, segment them;
* :class:`NearestSightingSenses` -- no robot at hand (offline planning): the silhouettes of
  the sighting nearest in ``q``, grown by a pixel. An approximation the paper's planner does
  not make: execute such a plan with care, or re-check it with the robot.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs._joints import joint_span
from vcs.errors import InputError
from vcs.sense.masks import dilate_masks

__all__ = [
    "Senses",
    "LocatingSenses",
    "CameraSenses",
    "NearestSightingSenses",
    "Observe",
    "Segment",
]

#: Moves the robot to a command and returns what each camera sees, ``(n_cameras, H, W, 3)``,
#: or ``(H, W, 3)`` for one camera.
Observe = Callable[[NDArray[np.float64]], NDArray[np.uint8]]
#: Turns the cameras' images of the robot into its silhouettes, ``(n_cameras, H, W)`` bool.
Segment = Callable[[NDArray[np.uint8]], NDArray[np.bool_]]


class Senses(Protocol):
    """What the roadmap consults to see the robot at a command.

    Attributes
    ----------
    n_cameras : int
        The views the silhouettes come in.
    mask_shape : (H, W)
        The size of each view's silhouette.

    Senses may also say ``at_hand = True``: each look moves the robot and pictures it, so
    the planner may take pictures at new commands and add them as nodes where the roadmap is
    thin. Senses without it are taken to be offline.
    """

    @property
    def n_cameras(self) -> int: ...

    @property
    def mask_shape(self) -> tuple[int, int]: ...

    def silhouettes(self, q: NDArray[np.float64]) -> NDArray[np.bool_]:
        """The robot's silhouettes at command ``q``, ``(n_cameras, H, W)`` bool: where each
        camera sees it (the local planner's one look at a pose)."""
        ...


@runtime_checkable
class LocatingSenses(Senses, Protocol):
    """Senses that also read pictures of the robot: a roadmap with such senses takes a start
    or goal as a picture (``(H, W, 3)`` uint8, or one per camera).

    The roadmap first asks for the robot's silhouettes in the picture (:meth:`pictured`) and
    refuses a robot it does not see, or sees on an obstacle in every view; then it asks
    where the picture puts the robot (:meth:`locate`).
    """

    def pictured(self, image: NDArray[np.uint8]) -> NDArray[np.bool_]:
        """The robot's silhouettes in a picture of it, ``(n_views, H, W)`` bool for the first
        ``n_views`` cameras (those the picture was taken with).

        Raises
        ------
        InputError
            A picture of the wrong shape.
        """
        ...

    def locate(
        self, image: NDArray[np.uint8], given: Mapping[int, float] | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Where a picture of the robot puts it: its command and VCS coordinates ``(q, v)``;
        the joints in ``given`` (index to command) are known, the picture places the rest.

        Raises
        ------
        PlanningError
            The picture is unlike any sighting, or leaves a joint not given uncertain.
        """
        ...


def _mask_shape(shape: ArrayLike) -> tuple[int, int]:
    dims = tuple(int(s) for s in np.asarray(shape).ravel())
    if len(dims) != 2 or min(dims) < 1:
        raise InputError(f"mask_shape must be (H, W) with H, W >= 1, got {shape!r}")
    return dims[0], dims[1]


class CameraSenses:
    """The robot at hand: move it to the command, look with the cameras, segment the robot.

    Parameters
    ----------
    observe : callable
        ``q -> images``: moves the robot to ``q`` and returns what each camera sees now,
        ``(n_cameras, H, W, 3)``, or ``(H, W, 3)`` for one camera.
    segment : callable
        ``images -> masks``: the robot's silhouettes in one observation, ``(n_cameras, H, W)``
        bool (background subtraction against the workspace with its obstacles, say).
    n_cameras : int, default=1
        The cameras ``observe`` returns images of.
    mask_shape : (H, W)
        Their silhouettes' size.
    """

    def __init__(
        self,
        observe: Observe,
        segment: Segment,
        *,
        n_cameras: int = 1,
        mask_shape: tuple[int, int],
    ) -> None:
        if int(n_cameras) < 1:
            raise InputError(f"n_cameras must be at least 1, got {n_cameras}")
        self.observe = observe
        self.segment = segment
        self._n_cameras = int(n_cameras)
        self._mask_shape = _mask_shape(mask_shape)

    #: Each look moves the robot and pictures it: the planner may add nodes.
    at_hand = True

    @property
    def n_cameras(self) -> int:
        """The cameras ``observe`` returns images of."""
        return self._n_cameras

    @property
    def mask_shape(self) -> tuple[int, int]:
        """``(H, W)`` of every silhouette."""
        return self._mask_shape

    def silhouettes(self, q: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Observe at ``q``, then segment: ``(n_cameras, H, W)`` bool."""
        images = np.asarray(self.observe(q))
        if self.n_cameras == 1 and images.ndim == 3:
            images = images[None]
        return np.asarray(self.segment(images), dtype=bool).reshape(
            self.n_cameras, *self.mask_shape
        )

    def __repr__(self) -> str:
        return f"CameraSenses(n_cameras={self.n_cameras}, mask_shape={self.mask_shape})"


class NearestSightingSenses:
    """No robot at hand (offline planning): the silhouettes of the sighting nearest in ``q``.

    Joint ranges are scaled alike (each joint by its sighted range) to find the nearest
    sighting, and its silhouettes are grown by ``grow`` pixels, so that a pose between
    sightings is covered by its nearest one's silhouette. The paper's local planner moves the
    robot instead: a plan made with these senses is only as safe as the sightings are dense.
    Execute it with care, or re-check it with the robot.

    Parameters
    ----------
    q : array-like of shape (n_sightings, n_dof)
        The sightings' commands.
    masks : array-like of bool, shape (n_sightings, H, W) or (n_sightings, n_cameras, H, W)
        Their silhouettes in each camera.
    grow : int, default=1
        Pixels by which the nearest sighting's silhouettes are dilated (a square kernel of
        side ``2 * grow + 1``); 0 takes them as they are.
    """

    def __init__(self, q: ArrayLike, masks: ArrayLike, *, grow: int = 1) -> None:
        self.q = np.ascontiguousarray(q, dtype=np.float64)
        m = np.asarray(masks, dtype=bool)
        if m.ndim == 3:
            m = m[:, None]
        if self.q.ndim != 2 or not np.isfinite(self.q).all():
            raise InputError(f"q must be a finite (n_sightings, n_dof) array, got {self.q.shape}")
        if m.ndim != 4 or len(m) != len(self.q) or len(m) == 0:
            raise InputError(
                f"masks must be (n_sightings[, n_cameras], H, W) with n_sightings = "
                f"{len(self.q)} >= 1, got shape {np.shape(masks)}"
            )
        if int(grow) < 0:
            raise InputError(f"grow must be at least 0, got {grow}")
        self.masks = m
        self.grow = int(grow)
        self._scale = 1.0 / joint_span(self.q)

    #: Offline: a look at a new command would only copy its nearest sighting.
    at_hand = False

    @property
    def n_cameras(self) -> int:
        """The views of every sighting."""
        return int(self.masks.shape[1])

    @property
    def mask_shape(self) -> tuple[int, int]:
        """``(H, W)`` of every silhouette."""
        return int(self.masks.shape[2]), int(self.masks.shape[3])

    def nearest(self, q: ArrayLike) -> int:
        """The sighting nearest to ``q``, joint ranges scaled alike (ties to the smaller
        index)."""
        qq = np.asarray(q, dtype=np.float64)
        return int(np.argmin(np.sum(((self.q - qq) * self._scale) ** 2, axis=1)))

    def stand_in(self, q: ArrayLike) -> str:
        """What the roadmap judged ``q`` by, for a refusal's words: the nearest sighting and
        how far its commands are from ``q``."""
        qq = np.asarray(q, dtype=np.float64)
        i = self.nearest(qq)
        differ = float(np.max(np.abs(self.q[i] - qq)))
        return (
            f"No robot was at hand: the pose was judged by its nearest sighting ({i}, whose "
            f"commands differ from it by up to {differ:.3g}), its silhouette grown by "
            f"{self.grow} px; the pose itself may be free. Plan with the robot at hand, or "
            "film sightings nearer it"
        )

    def silhouettes(self, q: NDArray[np.float64]) -> NDArray[np.bool_]:
        """The nearest sighting's silhouettes, grown: ``(n_cameras, H, W)`` bool."""
        near = self.masks[self.nearest(q)]
        if self.grow == 0:
            return near.copy()
        return dilate_masks(near, self.grow)

    def __repr__(self) -> str:
        return (
            f"NearestSightingSenses(n_sightings={len(self.q)}, n_cameras={self.n_cameras}, "
            f"mask_shape={self.mask_shape}, grow={self.grow})"
        )
