"""The exception family of vcs.

Every error vcs raises derives from :class:`VcsError`, so ``except vcs.VcsError`` catches them
all. Errors caused by the caller's input also derive from :class:`ValueError`, so code written
against scikit-learn's conventions (``except ValueError``) keeps working.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Any

from sklearn.exceptions import NotFittedError as SklearnNotFittedError

__all__ = [
    "VcsError",
    "InputError",
    "InputTypeError",
    "DisconnectedGraphError",
    "FileFormatError",
    "NotFittedError",
    "PlanningError",
    "PlanReason",
    "KernelError",
    "TooLargeError",
    "MissingDependencyError",
    "ObstaclePictureWarning",
    "DofWarning",
    "SightingsWarning",
]


class VcsError(Exception):
    """Root of all vcs exceptions."""


class InputError(VcsError, ValueError):
    """An argument has the wrong shape, dtype, size or non-finite values."""


class InputTypeError(InputError, TypeError):
    """An argument is of a type that cannot be used at all (sparse matrices, objects)."""


class DisconnectedGraphError(VcsError, ValueError):
    """The neighbourhood graph has several connected components.

    Attributes
    ----------
    component_sizes : list[int]
        Number of nodes in each component, largest first.
    """

    def __init__(self, message: str, component_sizes: list[int] | None = None) -> None:
        super().__init__(message)
        self.component_sizes = list(component_sizes or [])


class FileFormatError(VcsError, ValueError):
    """A file is truncated, corrupt, of another version, or not a vcs file at all."""


class NotFittedError(VcsError, SklearnNotFittedError):
    """A model was used before it was fitted or trained.

    Also a :class:`sklearn.exceptions.NotFittedError` (hence a ValueError and an
    AttributeError), so scikit-learn's tooling recognises it.
    """


class PlanReason(StrEnum):
    """Why no plan was made, for programs to count and act on (:attr:`PlanningError.reason`)."""

    #: The start (goal) overlaps an obstacle, or is hidden by one, in every view.
    START_BLOCKED = "start_blocked"
    GOAL_BLOCKED = "goal_blocked"
    #: None of the start's (goal's) nearest free nodes is reachable by a free motion.
    START_CUT_OFF = "start_cut_off"
    GOAL_CUT_OFF = "goal_cut_off"
    #: Start and goal lie in free regions that no free edge joins.
    DISCONNECTED = "disconnected"
    #: The start or goal is farther from every sighting than the roadmap's edges reach.
    OUTSIDE_SIGHTED_SPACE = "outside_sighted_space"
    #: A picture of the start or goal is unlike the sightings, or leaves a joint uncertain.
    NOT_LOCATED = "not_located"
    #: No robot in the picture of the start or goal (out of view, or hidden).
    NOT_VISIBLE = "not_visible"
    #: Every roadmap node overlaps an obstacle.
    ROADMAP_EMPTY = "roadmap_empty"
    #: No free sighted pose touches the target of :meth:`~vcs.plan.MaskRoadmap.reach`.
    NO_TARGET = "no_target"
    #: The camera changed since the sightings beyond what vcs corrects (it moved, the light
    #: changed in part of the scene, something new is in view).
    CAMERA_CHANGED = "camera_changed"


class PlanningError(VcsError):
    """No plan could be made: start or goal in collision, outside the sighted space, or cut off.

    Attributes
    ----------
    reason : PlanReason
        Why, for a program to read.
    side : {"start", "goal"} or None
        Which end the reason concerns, when it concerns one.
    silhouettes : ndarray of bool, shape (n_cameras, H, W), or None
        For a start or goal refused as blocked, the robot's silhouettes the refusal was
        judged by (what the report shows beside the obstacles).
    """

    def __init__(
        self,
        message: str,
        reason: PlanReason,
        side: str | None = None,
        silhouettes: Any = None,
    ) -> None:
        super().__init__(message)
        self.reason = PlanReason(reason)
        self.side = side
        self.silhouettes = silhouettes

    def __reduce__(self):  # type: ignore[no-untyped-def]
        # Exceptions pickle their args only; keep the reason, side and evidence across
        # processes.
        return (type(self), (str(self), self.reason, self.side, self.silhouettes))


class KernelError(VcsError, RuntimeError):
    """A Rust kernel failed in a way the input checks did not foresee (for example an eigen
    solver that did not converge)."""


class TooLargeError(VcsError, MemoryError):
    """The work asked for needs more memory than this process can have: the message says how
    much, and what would fit. Raised before the allocation, so the process goes on; also a
    :class:`MemoryError`."""


class MissingDependencyError(VcsError, ImportError):
    """An optional library a feature needs is not installed; the message names the extra
    (``pip install 'visual-cspace[ros]'``) that brings it. Also an :class:`ImportError`, as
    Python code expects of a missing module."""


class ObstaclePictureWarning(UserWarning):
    """An obstacle picture's segmented obstacle covers pixels the robot covers in most
    sightings: the robot's fixed base is in it (the robot cannot leave the scene), or the
    picture lacks something every sighting shows. Every pose would then overlap it."""


class DofWarning(UserWarning):
    """The images read more degrees of freedom than the commands move in: impossible for a
    rigid robot under a fixed camera, so :func:`vcs.discover` takes the commands' count. The
    pictures change for some other reason too (point-sampled rendering, a moving background
    or camera, changing light, a second moving body)."""


class SightingsWarning(UserWarning):
    """:func:`vcs.discover` changed the sightings before discovery: their light or camera
    drifted and was corrected, or some frames showed something besides the robot and were
    dropped (:func:`vcs.irep.steady_sightings`; the count is in the message and in
    :attr:`vcs.IRepresentation.sightings_note`)."""
