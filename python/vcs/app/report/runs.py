"""The two reports the command line writes, put together from the stage sections:
``vcs demo``'s (the whole paper on a simulated robot, judged by its ground truth) and
``vcs plan --report``'s (a plan on an i-representation file, with no robot at hand)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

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
from vcs.app.report.summary import write_summary
from vcs.app.report.words import count, joined, q_text

if TYPE_CHECKING:
    from vcs.irep.representation import IRepresentation
    from vcs.maps.figure6 import Figure6Result
    from vcs.plan.pictures import PictureRoadmap
    from vcs.plan.roadmap import RoadmapPath

__all__ = ["DemoRun", "write_demo_report", "write_plan_report"]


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


def _irep_sections(
    folder: Path, irep: IRepresentation, *, n_cameras: int = 1, true_dof: int | None = None
) -> list[Section]:
    return [
        sightings_section(folder, irep, n_cameras=n_cameras),
        dof_section(folder, irep, true_dof=true_dof),
        vcs_section(folder, irep),
        distinguishability_section(folder, irep),
    ]


def _files(folder: Path, names: Mapping[str, str]) -> list[tuple[str, Path]]:
    return [(what, folder / name) for what, name in names.items() if (folder / name).is_file()]


def write_demo_report(folder: str | Path, run: DemoRun) -> Path:
    """Write ``index.html`` of a demo run into ``folder`` (which already holds its
    ``summary.json``), with every stage's figures; returns the page."""
    folder = Path(folder)
    irep, t = run.irep, run.trials
    sections = _irep_sections(folder, irep, n_cameras=run.n_cameras, true_dof=run.true_dof)
    if run.figure6 is not None:
        result, figure, epochs = run.figure6
        sections.append(figure6_section(folder, result, figure, epochs))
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
    files = _files(
        folder,
        {
            "every number of this run, for programs": "summary.json",
            "the route's via-points": "path.csv",
        },
    )
    return write_story(
        folder, title=f"vcs demo: {run.name}", lead=lead, sections=sections, files=files
    )


def write_plan_report(
    folder: str | Path,
    roadmap: PictureRoadmap,
    path: RoadmapPath,
    frames: NDArray[np.uint8],
    *,
    source: str,
    summary: Mapping[str, Any] | None = None,
) -> Path:
    """Write the report of a ``vcs plan`` into ``folder``: ``summary.json`` and
    ``index.html`` with the i-representation's stages, the obstacles, the route and the
    frames along it (``frames``: the workspace with its obstacles, the robot drawn in from the
    nearest sightings, as the offline local planner checked it). Returns the page."""
    folder = Path(folder)
    irep = roadmap.irep
    sections = _irep_sections(folder, irep)
    sections.append(obstacle_section(folder, roadmap))
    sections.append(roadmap_section(folder, roadmap, path))
    sections.append(
        execution_section(
            folder,
            frames,
            path.q,
            sentences=[
                "No robot was moved: the plan was made offline. Each frame is the sighting "
                "nearest to the via-point, its robot drawn over the workspace with the "
                "obstacles, the way the offline local planner checked it. Execute it with "
                "care, or check it again with the robot at hand."
            ],
        )
    )
    numbers: dict[str, Any] = {
        "i_representation": source,
        "dof": irep.dof,
        "joints": list(irep.joint_names),
        "n_sightings": irep.n_sightings,
        "dof_evidence": irep.dof_evidence,
        "fidelity": irep.fidelity.to_record() if irep.fidelity is not None else None,
        "distinguishable": (
            irep.fidelity.distinguishability.distinguishable if irep.fidelity is not None else None
        ),
        "roadmap": {"nodes": roadmap.n_nodes, "kept": int(roadmap.node_free.sum())},
        "plan": {
            "nodes": len(path.nodes),
            "via_points": len(path.q),
            "length": path.length,
            "observations": path.observations,
            "start_q": path.q[0],
            "goal_q": path.q[-1],
        },
        **(summary or {}),
    }
    write_summary(folder, numbers)
    lead = [
        f"A plan on the i-representation {source}: {irep.n_sightings} sightings, DOF "
        f"{irep.dof}, joints {joined(irep.joint_names)}. The route from q = "
        f"({q_text(path.q[0])}) to ({q_text(path.q[-1])}) passes "
        f"{count(len(path.nodes), 'roadmap node')} around "
        f"{count(len(roadmap.workspace.obstacles), 'pictured obstacle')}."
    ]
    files: Sequence[tuple[str, Path]] = _files(
        folder, {"every number of this plan, for programs": "summary.json"}
    )
    return write_story(
        folder, title=f"vcs plan: {Path(source).name}", lead=lead, sections=sections, files=files
    )
