"""``vcs demo``'s report (the whole paper on a simulated robot, judged by its ground truth),
put together from the stage sections, and the parts it shares with ``vcs plan --report``'s
(:mod:`.plan_runs`)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from vcs.app.report.irep_sections import (
    distinguishability_section,
    dof_section,
    figure6_section,
    sightings_section,
    vcs_section,
)
from vcs.app.report.plan_sections import (
    Trials,
    execution_section,
    obstacle_section,
    roadmap_section,
    trials_section,
)
from vcs.app.report.story import Section, write_story
from vcs.app.report.words import q_text

if TYPE_CHECKING:
    from vcs.irep.representation import IRepresentation
    from vcs.maps.figure6 import Figure6Result
    from vcs.plan.pictures import PictureRoadmap
    from vcs.plan.roadmap import RoadmapPath

__all__ = ["DemoRun", "write_demo_report", "irep_stage_sections", "report_files"]


@dataclass(frozen=True)
class DemoRun:
    """What a ``vcs demo`` run measured, for its report.

    Attributes
    ----------
    name, paper : str
        The robot and what the paper shows of it.
    irep : IRepresentation
    n_cameras : int
    true_dof : int
    roadmap : PictureRoadmap
    colliding : ndarray of bool, shape (n_nodes,)
        The simulator's ground truth per roadmap node.
    trials : Trials
    figure6 : tuple of (Figure6Result, Path, int) or None
        The result, its figure and the epochs trained, when measured.
    path : RoadmapPath or None
        The plan shown, between two pictures; None when none could be planned.
    frames : ndarray of uint8 or None
        What the cameras saw along ``path`` in the simulator, with the obstacles.
    start_q, goal_q : ndarray or None
        The true commands of the start and goal pictures.
    detour : float or None
        The route's length over the straight distance.
    executed_free : bool or None
        The simulator's verdict on the executed route.
    route_refusals : mapping of str to int
        Why the pairs of pictures tried for the route shown were refused, by
        :class:`~vcs.errors.PlanReason` value.
    """

    name: str
    paper: str
    irep: IRepresentation
    n_cameras: int
    true_dof: int
    roadmap: PictureRoadmap
    colliding: NDArray[np.bool_]
    trials: Trials
    figure6: tuple[Figure6Result, Path, int] | None = None
    path: RoadmapPath | None = None
    frames: NDArray[np.uint8] | None = None
    start_q: NDArray[np.float64] | None = None
    goal_q: NDArray[np.float64] | None = None
    detour: float | None = None
    executed_free: bool | None = None
    route_refusals: Mapping[str, int] = field(default_factory=dict)


def irep_stage_sections(
    folder: Path, irep: IRepresentation, *, n_cameras: int = 1, true_dof: int | None = None
) -> list[Section]:
    """The sections of algorithm 1, read from the i-representation: the sightings, the DOF,
    the VCS and the distinguishability check."""
    return [
        sightings_section(folder, irep, n_cameras=n_cameras),
        dof_section(folder, irep, true_dof=true_dof),
        vcs_section(folder, irep),
        distinguishability_section(folder, irep),
    ]


def report_files(folder: Path, names: Mapping[str, str]) -> list[tuple[str, Path]]:
    """The footer's links, ``(what, folder / name)``, to those of the files that exist."""
    return [(what, folder / name) for what, name in names.items() if (folder / name).is_file()]


def write_demo_report(folder: str | Path, run: DemoRun) -> Path:
    """Write ``index.html`` of a demo run into ``folder`` (which already holds its
    ``summary.json``), with every stage's figures; returns the page."""
    folder = Path(folder)
    irep, t = run.irep, run.trials
    sections = irep_stage_sections(folder, irep, n_cameras=run.n_cameras, true_dof=run.true_dof)
    if run.figure6 is not None:
        result, figure, epochs = run.figure6
        sections.append(figure6_section(folder, result, figure, epochs, irep.joint_names))
    sections.append(obstacle_section(folder, run.roadmap))
    sections.append(
        roadmap_section(
            folder,
            run.roadmap,
            run.path,
            colliding=run.colliding,
            detour=run.detour,
            refusals=run.route_refusals,
        )
    )
    if run.path is not None and run.frames is not None:
        verdict = "collision-free" if run.executed_free else "COLLIDING somewhere along it"
        ends = ""
        if run.start_q is not None and run.goal_q is not None:
            ends = (
                f" The start and the goal were given as pictures of the robot at q = "
                f"({q_text(run.start_q)}) and ({q_text(run.goal_q)}); located from them, the "
                f"route starts at ({q_text(run.path.q[0])}) and ends at "
                f"({q_text(run.path.q[-1])})."
            )
        sections.append(
            execution_section(
                folder,
                run.frames,
                run.path.q,
                sentences=[
                    "The route was executed in the simulator, with the obstacle in view, and "
                    f"the simulator's ground truth (every via-point and the midpoint of each "
                    f"step) finds it {verdict}.{ends}"
                ],
            )
        )
    sections.append(trials_section(folder, t))
    found = t.safe + t.unsafe
    lead = [
        f"{run.paper[0].upper()}{run.paper[1:]}." if run.paper else "",
        f"From {irep.n_sightings} pictures the robot found {irep.dof} degrees of freedom "
        f"(the simulated robot has {run.true_dof}) and planned {found} of {t.pairs} random "
        f"start/goal pairs, {t.safe} of them collision-free by the simulator's ground truth.",
    ]
    if run.path is None:
        lead.append(
            "No route between two pictures of the robot could be planned to show; the roadmap "
            "section says why."
        )
    files = report_files(
        folder,
        {
            "every number of this run, for programs": "summary.json",
            "the route's via-points": "path.csv",
        },
    )
    return write_story(
        folder, title=f"vcs demo: {run.name}", lead=lead, sections=sections, files=files
    )
