"""The reports of ``vcs plan --report``: one plan (its route, or why there is none) and many
pairs planned on one roadmap (``--pairs``), each on an i-representation file with no robot at
hand, put together from the stage sections."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from vcs.app.report.pictures import outcomes_figure
from vcs.app.report.plan_ends import PlanEnd, ends_section, offline_frames
from vcs.app.report.plan_sections import (
    deleted_sentence,
    execution_section,
    obstacle_section,
    overlap_part,
    roadmap_section,
)
from vcs.app.report.route_figures import joint_space_figure, pair_ends_figure
from vcs.app.report.runs import irep_stage_sections, report_files
from vcs.app.report.story import Figure, Section, Table, write_story
from vcs.app.report.summary import write_summary
from vcs.app.report.vcs_figure import vcs_path_figure
from vcs.app.report.words import (
    BAD_INPUT,
    REFUSAL_SENTENCES,
    clearance_words,
    count,
    failure_sentences,
    joined,
    q_text,
)
from vcs.errors import PlanReason

if TYPE_CHECKING:
    from vcs.errors import PlanningError
    from vcs.plan.pictures import PictureRoadmap
    from vcs.plan.roadmap import RoadmapPath

__all__ = ["PairOutcome", "write_plan_report", "write_pairs_report"]

#: Rows of the pairs table on the page; summary.json (and summary.csv) keep every row.
_ROWS_SHOWN = 100
#: Routes drawn in the VCS: more would hide the roadmap under red lines.
_ROUTES_DRAWN = 40
#: Pairs whose start and goal are drawn as thumbnails, and routes drawn in joint space: more
#: make a figure too tall, or too tangled, to read.
_THUMBNAILS = 12
_ROUTES_IN_JOINTS = 8
#: Blocked ends whose overlap is drawn.
_OVERLAPS = 4


def _irep_numbers(roadmap: PictureRoadmap, source: str) -> dict[str, Any]:
    irep = roadmap.irep
    return {
        "i_representation": source,
        "dof": irep.dof,
        "joints": list(irep.joint_names),
        "n_sightings": irep.n_sightings,
        "dof_evidence": irep.dof_evidence,
        "fidelity": irep.fidelity.to_record() if irep.fidelity is not None else None,
        "distinguishable": (
            irep.fidelity.distinguishability.distinguishable if irep.fidelity is not None else None
        ),
        "roadmap": {
            "nodes": roadmap.n_nodes,
            "kept": int(roadmap.node_free[: roadmap.irep.n_sightings].sum()),
        },
    }


def _about(roadmap: PictureRoadmap, source: str) -> str:
    irep = roadmap.irep
    return (
        f"A plan on the i-representation {source}: {irep.n_sightings} sightings, DOF "
        f"{irep.dof}, joints {joined(irep.joint_names)}, around "
        f"{count(len(roadmap.workspace.obstacles), 'pictured obstacle')}."
    )


def write_plan_report(
    folder: str | Path,
    roadmap: PictureRoadmap,
    path: RoadmapPath | None,
    *,
    source: str,
    ends: Sequence[PlanEnd] = (),
    failure: PlanningError | None = None,
    frames: NDArray[np.uint8] | None = None,
    summary: Mapping[str, Any] | None = None,
) -> Path:
    """Write the report of one ``vcs plan`` into ``folder``: ``summary.json`` and
    ``index.html`` with the i-representation's stages, the obstacles, the start and the goal
    as given, the roadmap and the route, and the frames along it. Returns the page.

    Parameters
    ----------
    folder : str or Path
    roadmap : PictureRoadmap
        With its obstacles.
    path : RoadmapPath or None
        The route; None when the plan was refused (``failure`` says why, and the page says it
        in words, with the scene and the roadmap).
    source : str
        The i-representation file, as named.
    ends : sequence of PlanEnd
        The start and the goal as given, shown each beside its nearest sighting.
    failure : PlanningError, optional
        Why there is no ``path``.
    frames : ndarray of uint8, optional
        What to show along the route; by default the nearest sightings drawn over the
        workspace with its obstacles (:func:`offline_frames`), as the offline local planner
        checked it.
    summary : mapping, optional
        More numbers for ``summary.json``.
    """
    if (path is None) == (failure is None):
        raise ValueError("give the route or the failure, one of them")
    folder = Path(folder)
    sections = irep_stage_sections(folder, roadmap.irep)
    sections.append(obstacle_section(folder, roadmap))
    ends_q: tuple[NDArray[np.float64] | None, ...] = (None, None)
    if ends:
        section, ends_q = ends_section(folder, roadmap, ends)
        sections.append(section)
    by_side = {end.side: q for end, q in zip(ends, ends_q, strict=False)}
    start_q, goal_q = by_side.get("start"), by_side.get("goal")
    sections.append(
        roadmap_section(folder, roadmap, path, failure=failure, ends_q=(start_q, goal_q))
    )
    numbers = _irep_numbers(roadmap, source)
    lead = [_about(roadmap, source)]
    if path is not None:
        sections.append(
            execution_section(
                folder,
                offline_frames(roadmap, path.q) if frames is None else frames,
                path.q,
                sentences=[
                    "No robot was moved: the plan was made offline. Each frame is the sighting "
                    "nearest to the via-point, its robot drawn over the workspace with the "
                    "obstacles, the way the offline local planner checked it. Execute it with "
                    "care, or check it again with the robot at hand."
                ],
            )
        )
        numbers["plan"] = {
            "found": True,
            "nodes": len(path.nodes),
            "via_points": len(path.q),
            "length": path.length,
            "observations": path.observations,
            "clearance_px": {str(k): v for k, v in path.clearance.items()},
            "start_q": path.q[0],
            "goal_q": path.q[-1],
        }
        lead.append(
            f"The route from q = ({q_text(path.q[0])}) to ({q_text(path.q[-1])}) passes "
            f"{count(len(path.nodes), 'roadmap node')}."
        )
    else:
        assert failure is not None  # checked above
        numbers["plan"] = {
            "found": False,
            "reason": str(failure.reason),
            "side": failure.side,
            "message": str(failure),
            "start_q": start_q,
            "goal_q": goal_q,
        }
        lead.append(
            f"No route was planned: {REFUSAL_SENTENCES[failure.reason]}. The roadmap section "
            "says more; nothing was written to execute."
        )
    numbers.update(summary or {})
    write_summary(folder, numbers)
    files = report_files(folder, {"every number of this plan, for programs": "summary.json"})
    return write_story(
        folder, title=f"vcs plan: {Path(source).name}", lead=lead, sections=sections, files=files
    )


@dataclass(frozen=True)
class PairOutcome:
    """One row of ``vcs plan --pairs`` and how it ended.

    Attributes
    ----------
    row : int
        Its number in the pairs file, from 1.
    start, goal : str
        The ends as the row gives them, for a person: a picture's file, or ``q = (...)``.
    path : RoadmapPath or None
        The route, when planned.
    reason : str
        Why not: a :class:`~vcs.errors.PlanReason` value, or ``"bad_input"`` for a row that
        could not be read; ``""`` when planned.
    message : str
        The planner's or the reader's words on it.
    side : {"start", "goal"} or None
        The end a refusal concerns, when it concerns one (:attr:`PlanningError.side`).
    start_value, goal_value : ndarray or None
        The ends as read: a picture ``(H, W, 3)`` uint8 or commands; None where the row
        could not be read.
    silhouettes : ndarray of bool or None
        For an end refused as blocked, the silhouettes it was judged by
        (:attr:`PlanningError.silhouettes`).
    """

    row: int
    start: str
    goal: str
    path: RoadmapPath | None = None
    reason: str = ""
    message: str = ""
    side: str | None = None
    start_value: NDArray[np.generic] | None = None
    goal_value: NDArray[np.generic] | None = None
    silhouettes: NDArray[np.bool_] | None = None


def _outcome_words(p: PairOutcome) -> str:
    if p.path is not None:
        return (
            f"planned: {count(len(p.path.q), 'via-point')}, {p.path.length:.3g} long in q, "
            f"from ({q_text(p.path.q[0])}) to ({q_text(p.path.q[-1])}); the robot keeps "
            f"{clearance_words(p.path.clearance)}"
        )
    if p.reason == BAD_INPUT:
        return f"not planned, the row could not be read: {p.message}"
    which = f" ({p.side})" if p.side else ""
    # The planner's own words: what the pictures showed, which joint, how far.
    return f"refused{which}: {p.message or REFUSAL_SENTENCES[PlanReason(p.reason)]}"


def _failures(outcomes: Sequence[PairOutcome]) -> dict[str, int]:
    """The pairs not planned, counted by reason."""
    counts: dict[str, int] = {}
    for p in outcomes:
        if p.path is None:
            counts[p.reason] = counts.get(p.reason, 0) + 1
    return counts


def _nbsp(text: str) -> str:
    return text.replace(" ", "\N{NO-BREAK SPACE}")


def _pairs_sections(
    folder: Path, roadmap: PictureRoadmap, outcomes: Sequence[PairOutcome], pairs_file: str
) -> list[Section]:
    irep = roadmap.irep
    planned = [p for p in outcomes if p.path is not None]
    drawn = planned[:_ROUTES_DRAWN]
    figure = vcs_path_figure(
        irep.v,
        irep.q,
        folder / "vcs.png",
        joint_names=irep.joint_names,
        node_free=roadmap.node_free[: roadmap.irep.n_sightings],
        routes_v=[irep.forward(p.path.q) for p in drawn if p.path is not None],
        route_labels=[str(p.row) for p in drawn],
        title="Visual Roadmap in the VCS",
    )
    which = (
        f"the first {len(drawn)} of the {len(planned)} routes planned"
        if len(drawn) < len(planned)
        else f"the {count(len(planned), 'route')} planned"
    )
    routes = (
        f"{which} in red, each from its start (green) to its goal (star), numbered by its row"
        if planned
        else "no route was planned"
    )
    roadmap_part = Section(
        "roadmap",
        "The roadmap and the routes",
        [
            deleted_sentence(roadmap),
            f"All {count(len(outcomes), 'pair')} were planned on this one roadmap: "
            f"{len(planned)} planned, {len(outcomes) - len(planned)} not.",
        ],
        [
            Figure(
                figure,
                f"The VCS coloured by each joint; the nodes the obstacle deleted in black; "
                f"{routes} (paper, figures 1, 7 and 8).",
            )
        ],
    )
    refused = _failures(outcomes)
    bars = {"planned": len(planned)}
    for reason, n in sorted(refused.items(), key=lambda kv: -kv[1]):
        what = "not read" if reason == BAD_INPUT else "refused"
        bars[f"{what}: {reason.replace('_', ' ')}"] = n
    chart = outcomes_figure(bars, folder / "pairs.png", good=["planned"])
    shown = outcomes[:_ROWS_SHOWN]
    # No line breaks inside a pose: "q = (0.15" over "0.5)" reads as two things.
    rows = [[p.row, _nbsp(p.start), _nbsp(p.goal), _outcome_words(p)] for p in shown]
    more = (
        f" The table shows the first {len(shown)} rows; summary.json has every one."
        if len(shown) < len(outcomes)
        else ""
    )
    sentences = [
        f"{count(len(outcomes), 'start/goal pair')} from {Path(pairs_file).name}, planned "
        f"on one roadmap: {len(planned)} planned" + (", every one." if not refused else ".")
    ]
    sentences.extend(failure_sentences(refused))
    figures = [Figure(chart, "How each start/goal pair of the file ended.")]
    blocked = [(p, p.silhouettes) for p in outcomes if p.silhouettes is not None]
    for p, seen in blocked[:_OVERLAPS]:
        name = f"pair-{p.row:04d}-overlap.png"
        figures.append(overlap_part(folder, roadmap, seen, p.side, name))
    ends = _pair_ends(roadmap, shown[:_THUMBNAILS])
    if ends:
        picture = pair_ends_figure(ends, folder / "pair-ends.png")
        figures.append(
            Figure(
                picture,
                f"The start and goal of the first {count(len(ends), 'pair')}: a picture as "
                "given, titled with the commands the visual query located it at; commands as "
                "given, beside the sighting nearest to them.",
            )
        )
    paths = [p.path for p in planned[:_ROUTES_IN_JOINTS] if p.path is not None]
    if paths:
        joints = joint_space_figure(
            irep.q,
            roadmap.node_free[: irep.n_sightings],
            [path.q for path in paths],
            folder / "joints.png",
            joint_names=irep.joint_names,
            labels=[f"row {p.row}" for p in planned[: len(paths)]],
            clearances=[path.clearance for path in paths],
        )
        in_joints = Figure(
            joints,
            f"The first {count(len(paths), 'route')} in joint space, each pair of joints: the "
            "sightings the obstacle deleted in black, each route from its start (circle) to "
            "its goal (star), its clearance in the pictures in the legend.",
        )
        roadmap_part = replace(roadmap_part, figures=[*roadmap_part.figures, in_joints])
    pairs_part = Section(
        "pairs",
        "The pairs",
        sentences + ([more.strip()] if more else []),
        figures,
        tables=[Table("Each pair, by its row", ["row", "start", "goal", "outcome"], rows)],
    )
    return [roadmap_part, pairs_part]


#: A pair's label, start and goal pictures, and start and goal commands.
_PairEnds = tuple[
    str, NDArray[np.uint8], NDArray[np.uint8], NDArray[np.float64], NDArray[np.float64]
]


def _pair_ends(roadmap: PictureRoadmap, outcomes: Sequence[PairOutcome]) -> list[_PairEnds]:
    """Per pair read, its start and goal as a picture and commands: a picture as given with
    where the query locates it, commands with their nearest sighting's picture."""
    out = []
    for p in outcomes:
        if p.start_value is None or p.goal_value is None:
            continue
        ends = []
        for value in (p.start_value, p.goal_value):
            arr = np.asarray(value)
            if arr.dtype == np.uint8 and arr.ndim == 3:
                ends.append((arr, roadmap.locate(arr).q))
            else:
                q = arr.astype(np.float64).ravel()
                ends.append((offline_frames(roadmap, q)[0], q))
        (start, qa), (goal, qb) = ends
        out.append((f"row {p.row}", start, goal, qa, qb))
    return out


def write_pairs_report(
    folder: str | Path,
    roadmap: PictureRoadmap,
    outcomes: Sequence[PairOutcome],
    *,
    source: str,
    pairs_file: str,
) -> Path:
    """Write the report of ``vcs plan --pairs`` into ``folder``: ``summary.json`` and
    ``index.html`` with the i-representation's stages, the obstacles, the roadmap with every
    route planned, and the pairs, each refusal counted by reason in words. Returns the
    page."""
    folder = Path(folder)
    sections = irep_stage_sections(folder, roadmap.irep)
    sections.append(obstacle_section(folder, roadmap))
    sections.extend(_pairs_sections(folder, roadmap, outcomes, pairs_file))
    found = sum(p.path is not None for p in outcomes)
    failures = _failures(outcomes)
    numbers = _irep_numbers(roadmap, source)
    numbers["pairs"] = {
        "file": pairs_file,
        "pairs": len(outcomes),
        "found": found,
        "failures": failures,
        "rows": [
            {
                "row": p.row,
                "start": p.start,
                "goal": p.goal,
                "found": p.path is not None,
                "reason": p.reason or None,
                "message": p.message or None,
                "length": p.path.length if p.path is not None else None,
                "via_points": len(p.path.q) if p.path is not None else None,
                "clearance_px": (
                    {str(k): v for k, v in p.path.clearance.items()} if p.path is not None else None
                ),
                "start_q": p.path.q[0] if p.path is not None else None,
                "goal_q": p.path.q[-1] if p.path is not None else None,
            }
            for p in outcomes
        ],
    }
    write_summary(folder, numbers)
    lead = [
        _about(roadmap, source),
        f"{count(len(outcomes), 'start/goal pair')} from {Path(pairs_file).name}: {found} "
        f"planned, {len(outcomes) - found} not; the pairs section says why, pair by pair.",
    ]
    files = report_files(
        folder,
        {
            "every number of these plans, for programs": "summary.json",
            "each pair's outcome as CSV": "summary.csv",
        },
    )
    return write_story(
        folder,
        title=f"vcs plan --pairs: {Path(source).name}",
        lead=lead,
        sections=sections,
        files=files,
    )
