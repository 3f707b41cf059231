"""The start and the goal of ``vcs plan`` as the report shows them: the picture given beside
the sighting nearest to where the visual query puts it, or, for commands, the sighting nearest
to them; each sighting drawn over the workspace with its obstacles, as the offline local
planner saw it."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs._joints import joint_span
from vcs.app.report.pictures import pictures_figure
from vcs.app.report.story import Figure, Section
from vcs.app.report.words import q_text
from vcs.errors import InputError
from vcs.plan.senses import NearestSightingSenses

if TYPE_CHECKING:
    from vcs.plan.pictures import PictureRoadmap

__all__ = ["PlanEnd", "offline_frames", "ends_section", "within_sightings"]


@dataclass(frozen=True)
class PlanEnd:
    """A start or goal as the user gave it to ``vcs plan``.

    Attributes
    ----------
    side : {"start", "goal"}
    value : ndarray
        A picture of the robot, ``(H, W, 3)`` uint8, or its commands, ``(n_joints,)`` float.
    name : str
        Where it came from, for the caption: the picture's file, or ``""``.
    given : mapping of str to float
        For a picture, the joints given beside it as commands (``--start-q-joint``).
    """

    side: Literal["start", "goal"]
    value: NDArray[np.generic]
    name: str = ""
    given: Mapping[str, float] = field(default_factory=dict)

    @property
    def is_picture(self) -> bool:
        """Given as a picture (uint8 ``(H, W, 3)``), not as commands."""
        return self.value.dtype == np.uint8 and self.value.ndim == 3


def offline_frames(roadmap: PictureRoadmap, q: ArrayLike) -> NDArray[np.uint8]:
    """What the offline local planner saw at each command of ``q`` ``(n, n_joints)``: the
    nearest sighting's robot drawn over the first camera's workspace with its obstacles
    (the sightings were filmed in the empty workspace); ``(n, H, W, 3)`` uint8."""
    irep = roadmap.irep
    senses = NearestSightingSenses(irep.q, irep.masks)
    qs = np.atleast_2d(np.asarray(q, dtype=np.float64))
    nearest = np.array([senses.nearest(qi) for qi in qs])
    scene = roadmap.workspace.scene_picture(0)
    return np.where(irep.masks[nearest][..., None], irep.images[nearest], scene[None])


def within_sightings(q_sighted: NDArray[np.float64], q: NDArray[np.float64]) -> bool:
    """Whether ``q`` lies within the sighted range of every joint: a pose far outside it has
    no sighting near enough to stand for it in a picture."""
    return bool(np.all((q >= q_sighted.min(axis=0)) & (q <= q_sighted.max(axis=0))))


def _end_part(
    folder: Path, roadmap: PictureRoadmap, end: PlanEnd
) -> tuple[str, Figure, NDArray[np.float64] | None]:
    """The sentence, the figure and the commands (given, or located; None when a picture
    does not show the robot) of one end."""
    irep = roadmap.irep
    senses = NearestSightingSenses(irep.q, irep.masks)
    Side = end.side.capitalize()
    if end.is_picture:
        name = Path(end.name).name or "shown"
        panels: list[tuple[ArrayLike, str]] = [(end.value, f"{end.side} as given\n{name}")]
        if not roadmap.senses.pictured(np.asarray(end.value, dtype=np.uint8)).any():
            # Nothing to locate: a query would still answer, with a pose the picture lacks.
            sentence = (
                f"{Side}: given as the picture {name}, in which the robot is not visible "
                "(hidden by an obstacle, or out of view), so it is not located."
            )
            caption = f"The {end.side} picture as given: the robot is not visible in it."
            figure = pictures_figure(panels, folder / f"{end.side}.png")
            return sentence, Figure(figure, caption), None
        pose = roadmap.locate(end.value)
        q = pose.q
        spread = float(np.max(pose.spread / joint_span(irep.q)))
        i = senses.nearest(q)
        where = (
            f"the visual query puts it at q = ({q_text(q)}), to within {100 * spread:.2g}% of "
            "each joint's range (the jackknife spread over the sightings it is located by)"
            if pose.known
            else f"the picture is unlike every sighting (its query residual is "
            f"{pose.residual:.2f}, above the threshold {irep.querier.threshold_:.2f}); the "
            f"query's best guess is q = ({q_text(q)})"
        )
        sentence = (
            f"{Side}: given as the picture {name}; {where}. Beside it, the sighting nearest "
            f"to that, #{i} at q = ({q_text(irep.q[i])})."
        )
        caption = (
            f"The {end.side} picture as given (left) and the sighting nearest to where the "
            f"visual query locates it (right, #{i}), its robot drawn over the workspace with "
            "the obstacles."
        )
    else:
        q = np.asarray(end.value, dtype=np.float64).ravel()
        if q.shape != (len(irep.joint_names),):
            raise InputError(
                f"the {end.side} has {q.size} commands for {len(irep.joint_names)} joints"
            )
        i = senses.nearest(q)
        looks = (
            "shows how the robot looks there"
            if within_sightings(irep.q, q)
            else "is as near as the sightings come: these commands lie outside the range the "
            "robot was sighted in"
        )
        sentence = (
            f"{Side}: given as commands, q = ({q_text(q)}), not as a picture; the sighting "
            f"nearest to them, #{i} at q = ({q_text(irep.q[i])}), {looks}."
        )
        panels = []
        caption = (
            f"The {end.side} was given as commands q = ({q_text(q)}), so there is no picture of "
            f"it: the sighting nearest to them (#{i}), its robot drawn over the workspace with "
            "the obstacles."
        )
    frame = offline_frames(roadmap, irep.q[i])[0]
    panels.append((frame, f"nearest sighting #{i}\nq {q_text(irep.q[i])}"))
    figure = pictures_figure(panels, folder / f"{end.side}.png")
    return sentence, Figure(figure, caption), q


def ends_section(
    folder: Path, roadmap: PictureRoadmap, ends: Sequence[PlanEnd]
) -> tuple[Section, tuple[NDArray[np.float64] | None, ...]]:
    """The start and the goal as given, each beside its nearest sighting (``start.png``,
    ``goal.png``); also returns their commands, given or located, in the order of ``ends``."""
    sentences = [
        "The start and the goal of the plan, as they were given: pictures of the robot are "
        "located by the i-representation's visual query (the obstacles painted out first), "
        "commands are taken as they are."
    ]
    figures, qs = [], []
    for end in ends:
        sentence, figure, q = _end_part(folder, roadmap, end)
        sentences.append(sentence)
        figures.append(figure)
        qs.append(q)
    return Section("ends", "The start and the goal", sentences, figures), tuple(qs)
