"""The report's sections of algorithm 2: the obstacle pictures and the obstacle segmented from
them, the roadmap with the route through it, the execution with the obstacle in view, and the
planning trials counted by outcome. Each writes its figures into the report folder and says
what they show."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from vcs.app.report.frames import animation, filmstrip
from vcs.app.report.pictures import obstacle_figure, outcomes_figure
from vcs.app.report.plan_ends import within_sightings
from vcs.app.report.route_figures import joint_space_figure, overlap_figure
from vcs.app.report.story import Figure, Section
from vcs.app.report.vcs_figure import roadmap_figure, vcs_path_figure
from vcs.app.report.words import (
    REFUSAL_SENTENCES,
    clearance_words,
    count,
    failure_sentences,
    q_text,
)
from vcs.plan.senses import NearestSightingSenses

if TYPE_CHECKING:
    from vcs.errors import PlanningError
    from vcs.plan.pictures import PictureRoadmap
    from vcs.plan.roadmap import RoadmapPath

__all__ = [
    "Trials",
    "obstacle_section",
    "deleted_sentence",
    "roadmap_section",
    "execution_section",
    "trials_section",
]

#: Frames of the execution's filmstrip.
_FILM_FRAMES = 8


def obstacle_section(folder: Path, roadmap: PictureRoadmap) -> Section:
    """The obstacle pictures and, beside them, the obstacle segmented from them."""
    ws = roadmap.workspace
    empty = [ws.background(c) for c in range(ws.n_cameras)]
    figures = []
    sentences = [
        f"The robot was shown {count(len(ws.obstacles), 'obstacle')} as pictures of its "
        "workspace, nothing more (paper, algorithm 2, step 1)."
    ]
    for k, (oid, obstacle) in enumerate(sorted(ws.obstacles.items()), start=1):
        pictures = obstacle.pictures
        n_pictures = max(1 if p.ndim == 3 else len(p) for p in pictures)
        name = f"obstacle-{k}.png" if len(ws.obstacles) > 1 else "obstacle.png"
        path = obstacle_figure(pictures, obstacle.masks, empty, folder / name)
        covered = [int(m.sum()) for m in obstacle.masks]
        if n_pictures > 1:
            how = (
                f"Obstacle {k}: {n_pictures} pictures with the robot moved between them; the "
                "obstacle is what differs from the empty workspace in every picture, less "
                "what the robot explains."
            )
        else:
            how = f"Obstacle {k}: one picture without the robot, compared with the empty workspace."
        sentences.append(
            f"{how} Its silhouette covers {' and '.join(map(str, covered))} pixels"
            + (" in the cameras' views." if len(covered) > 1 else ".")
        )
        figures.append(
            Figure(
                path,
                f"Obstacle {k} (id {oid}): the pictures it was segmented from (at most 4 per "
                "camera shown), and the segmented obstacle in white over the empty workspace, "
                "dimmed.",
            )
        )
    if not ws.obstacles:
        sentences.append("No obstacle was pictured: every node is free.")
    return Section("obstacle", "The obstacle", sentences, figures)


def deleted_sentence(roadmap: PictureRoadmap) -> str:
    """How many roadmap nodes the obstacles deleted, and how many remain."""
    free = roadmap.node_free[: roadmap.irep.n_sightings]
    return (
        f"Every sighting is a node of the Visual Roadmap, joined to its neighbours. The "
        f"obstacle deleted {int((~free).sum())} of the {len(free)} nodes, those whose silhouette "
        f"overlaps it in every view; {int(free.sum())} remain (algorithm 2, step 2)."
    )


def roadmap_section(
    folder: Path,
    roadmap: PictureRoadmap,
    path: RoadmapPath | None,
    *,
    colliding: NDArray[np.bool_] | None = None,
    detour: float | None = None,
    refusals: Mapping[str, int] | None = None,
    failure: PlanningError | None = None,
    ends_q: tuple[NDArray[np.float64] | None, NDArray[np.float64] | None] = (None, None),
) -> Section:
    """The Visual Roadmap in the VCS with the obstacle's nodes deleted and the route drawn.

    ``colliding`` is the simulator's ground truth per node, when there is one. Without a
    ``path`` the roadmap is drawn alone, and either ``failure`` (the one plan asked for was
    refused) or ``refusals`` (PlanReason value to count: the pairs tried) say why; ``ends_q``
    (start and goal commands, where known) are then marked at their nearest sightings.
    """
    irep = roadmap.irep
    free = roadmap.node_free[: roadmap.irep.n_sightings]
    n = len(free)
    sentences = [deleted_sentence(roadmap)]
    if colliding is not None:
        kept_bad = int((free & colliding).sum())
        sentences.append(
            f"The simulator's ground truth: {int(colliding.sum())} of the {n} sighted poses "
            f"truly collide, and the roadmap kept {kept_bad} of them"
            + (" (none: every kept node is free)." if kept_bad == 0 else ".")
        )
    if path is not None:
        sentences.append(
            f"The route from the start to the goal passes {count(len(path.nodes), 'node')} "
            f"in {count(len(path.q), 'via-point')}, {path.length:.3g} long in q"
            + (f", {detour:.2f} times the straight line" if detour is not None else "")
            + f"; the local planner looked at {count(path.observations, 'pose')} to check it. "
            f"Along it the robot keeps {clearance_words(path.clearance)} in the pictures "
            f"(the roadmap's margin is {count(roadmap.mask_roadmap.margin, 'pixel')})."
        )
        figure = roadmap_figure(irep, roadmap.mask_roadmap, path.q, folder / "vcs.png")
        caption = (
            "The VCS coloured by each joint; the nodes the obstacle deleted in black; the "
            "route in red from the start (green) to the goal (star) (paper, figures 1, 7 and 8)."
        )
        joints = joint_space_figure(
            irep.q,
            free,
            [path.q],
            folder / "joints.png",
            joint_names=irep.joint_names,
            labels=["the route"],
            clearances=[path.clearance],
        )
        in_joints = (
            "The same route in joint space, each pair of joints: the sightings the obstacle "
            "deleted in black, the route from its start (circle) to its goal (star), its "
            "clearance in the pictures in the legend."
        )
        return Section(
            "roadmap",
            "The roadmap and the route",
            sentences,
            [Figure(figure, caption), Figure(joints, in_joints)],
        )
    heading = "The roadmap and the route"
    extra: list[Figure] = []
    if failure is not None:
        heading = "The roadmap, and why there is no route"
        why = REFUSAL_SENTENCES[failure.reason]
        sentences.append(f"No route was planned: {why}.")
        # The planner's own words where they say more (how far, which joints), not the
        # same sentence twice.
        if not set(_words(str(failure))) <= set(_words(f"{failure.side} {why}")):
            sentences.append(f"The planner said: {str(failure).rstrip('.')}.")
        if failure.silhouettes is not None:
            name = f"{failure.side or 'pose'}-overlap.png"
            extra.append(overlap_part(folder, roadmap, failure.silhouettes, failure.side, name))
    else:
        tried = sum((refusals or {}).values())
        sentences.append(
            f"None of the {count(tried, 'pair')} of pictures tried could be planned, so no "
            "route is shown."
        )
        sentences.extend(failure_sentences(refusals or {}))
    nearest = NearestSightingSenses(irep.q, irep.masks)
    start_v, goal_v = (
        irep.v[nearest.nearest(q)] if q is not None and within_sightings(irep.q, q) else None
        for q in ends_q
    )
    figure = vcs_path_figure(
        irep.v,
        irep.q,
        folder / "vcs.png",
        joint_names=irep.joint_names,
        node_free=free,
        start_v=start_v,
        goal_v=goal_v,
        title="Visual Roadmap in the VCS",
    )
    caption = "The VCS coloured by each joint; the nodes the obstacle deleted in black"
    marks = {"start": ("the start (green)", start_v), "goal": ("the goal (star)", goal_v)}
    marked = [what for what, v in marks.values() if v is not None]
    if marked:
        each = "each" if len(marked) > 1 else "it"
        caption += f"; {' and '.join(marked)} at the sighting nearest to {each}"
    outside = [
        side
        for (side, (_, v)), q in zip(marks.items(), ends_q, strict=True)
        if q is not None and v is None
    ]
    if outside:
        caption += f" ({' and '.join(outside)} not marked: outside the sighted range)"
    return Section("roadmap", heading, sentences, [Figure(figure, caption + "."), *extra])


def overlap_part(
    folder: Path,
    roadmap: PictureRoadmap,
    silhouettes: NDArray[np.bool_],
    side: str | None,
    name: str,
) -> Figure:
    """The silhouettes a start or goal was refused by, over the workspace with the
    obstacles: what the pictures showed (``folder / name``)."""
    robot = np.asarray(silhouettes, dtype=bool)
    views = range(len(robot))
    workspace = roadmap.workspace
    figure = overlap_figure(
        np.stack([workspace.scene_picture(c) for c in views]),
        robot,
        np.stack([workspace.obstacle_mask(c) for c in views]),
        folder / name,
        title=f"the {side} as the planner judged it",
    )
    return Figure(
        figure,
        f"What the refusal of the {side} rests on, per camera: the robot's silhouette it was "
        "judged by (blue; offline, its nearest sighting's, grown by a pixel), the obstacles "
        "(red) and the pixels they share (yellow), over the workspace.",
    )


def _words(text: str) -> list[str]:
    return re.findall(r"[a-z]+", text.lower())


def execution_section(
    folder: Path,
    frames: NDArray[np.uint8],
    q: NDArray[np.float64],
    *,
    sentences: Sequence[str],
    fps: float = 10,
) -> Section:
    """The route executed: a filmstrip captioned with each frame's step and command, and an
    animation. ``frames`` are ``(n, H, W, 3)`` or ``(n, n_cameras, H, W, 3)`` along ``q``."""
    captions = [f"step {i + 1}/{len(q)}\nq {q_text(qi)}" for i, qi in enumerate(q)]
    strip = filmstrip(frames, folder / "filmstrip.png", max_frames=_FILM_FRAMES, captions=captions)
    gif = animation(frames, folder / "execution.gif", fps=fps)
    return Section(
        "execution",
        "The execution",
        sentences,
        [
            Figure(
                strip,
                f"{min(_FILM_FRAMES, len(q))} of the {len(q)} steps, evenly spaced, first and "
                "last included; under each, its step and command.",
            ),
            Figure(gif, "The whole route, animated."),
        ],
    )


@dataclass(frozen=True)
class Trials:
    """Random start/goal pairs planned to measure the planner.

    Attributes
    ----------
    pairs : int
    safe : int
        Planned, and collision-free by the ground truth along the whole route.
    unsafe : int
        Planned, but the route collides.
    refused : mapping of str to int
        :class:`~vcs.errors.PlanReason` value to how many pairs were refused for it.
    """

    pairs: int
    safe: int
    unsafe: int
    refused: Mapping[str, int]


def trials_section(folder: Path, trials: Trials) -> Section:
    """The planning trials: a bar per outcome, and each refusal's reason in words."""
    found = trials.safe + trials.unsafe
    sentences = [
        f"{count(trials.pairs, 'random start/goal pair')} of free poses were planned on the "
        f"same roadmap: {found} planned, "
        + (
            f"all {found} collision-free by the simulator's ground truth."
            if trials.unsafe == 0 and found
            else f"{trials.safe} of them collision-free by the simulator's ground truth."
        )
    ]
    sentences.extend(failure_sentences(trials.refused))
    outcomes = {"planned, collision-free": trials.safe}
    if trials.unsafe:
        outcomes["planned, but collides"] = trials.unsafe
    for reason, n in sorted(trials.refused.items(), key=lambda kv: -kv[1]):
        outcomes[f"refused: {reason.replace('_', ' ')}"] = n
    figure = outcomes_figure(outcomes, folder / "trials.png")
    return Section(
        "trials",
        "Planning trials",
        sentences,
        [Figure(figure, "How each random start/goal pair ended.")],
    )
