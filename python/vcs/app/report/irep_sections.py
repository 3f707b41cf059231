"""The report's sections of algorithm 1, read from an i-representation: what the robot saw,
its degrees of freedom, the VCS with how precisely each joint is located, the
distinguishability check, and figure 6 when it was measured. Each writes its figures into the
report folder and says what they show."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from vcs.app.plots import scree_plot
from vcs.app.report.pictures import lookalike_figure, sightings_grid
from vcs.app.report.story import Figure, Section, Table
from vcs.app.report.vcs_figure import vcs_path_figure
from vcs.app.report.words import (
    FIDELITY_HEADER,
    count,
    dof_sentences,
    fidelity_rows,
    joined,
)

if TYPE_CHECKING:
    from vcs.irep.representation import IRepresentation
    from vcs.maps.figure6 import Figure6Result

__all__ = [
    "sightings_section",
    "dof_section",
    "vcs_section",
    "distinguishability_section",
    "figure6_section",
]

#: Pairs the distinguishability figure shows: the worst look-alikes, or the closest calls.
_PAIRS_SHOWN = 3


def sightings_section(
    folder: Path, irep: IRepresentation, *, n_cameras: int = 1, seed: int = 0
) -> Section:
    """What the robot saw: a grid of its sightings, each with its command."""
    n = irep.n_sightings
    h, w, _ = irep.image_shape
    grid = sightings_grid(irep.images, irep.q, folder / "sightings.png", seed=seed)
    shown = min(24, n)
    cameras = (
        f" It was filmed by {n_cameras} cameras; the VCS comes from the first, shown here."
        if n_cameras > 1
        else ""
    )
    return Section(
        "sightings",
        "What the robot saw",
        [
            f"The robot babbled: it moved to {count(n, 'random pose')} in its empty workspace "
            f"and a camera took a {w}x{h} picture of each, with the command "
            f"({joined(irep.joint_names)}) that put it there.{cameras} Nothing else is known "
            "of the robot: not its shape, not its kinematics (paper, algorithm 1, step 1).",
        ],
        [
            Figure(
                grid,
                f"{shown} of the {n} sightings, chosen at random, each titled with its "
                "sighting number and command.",
            )
        ],
    )


def dof_section(folder: Path, irep: IRepresentation, *, true_dof: int | None = None) -> Section:
    """The degrees of freedom: the scree plot and the estimators' verdicts in words."""
    rv = np.asarray(irep.residual_variance, dtype=float)
    sentences = []
    if true_dof is not None:
        right = "right" if true_dof == irep.dof else "WRONG"
        sentences.append(
            f"From the pictures alone the robot has {irep.dof} degrees of freedom; the "
            f"simulated robot has {true_dof}, so the estimate is {right}."
        )
    else:
        sentences.append(f"From the pictures alone the robot has {irep.dof} degrees of freedom.")
    if irep.fidelity is not None:
        sentences.append(irep.fidelity.dof_verdict)
    if irep.periods.any:
        sentences.append(irep.periods.describe(irep.joint_names))
    figures = []
    if np.isfinite(rv).any():
        sentences.append(
            "The scree plot shows how much of the pictures' geodesic distances an embedding "
            f"of each dimension leaves unexplained: at dimension {irep.dof} it is "
            f"{rv[irep.dof - 1]:.3g}"
            + (f", against {rv[irep.dof - 2]:.3g} one dimension lower." if irep.dof > 1 else ".")
        )
        sentences.extend(dof_sentences(irep.dof_evidence, irep.dof))
        scree = scree_plot(rv, irep.dof, folder / "scree.png", title="residual variance")
        figures.append(
            Figure(
                scree,
                "Residual variance of the Isomap embedding against its dimension; the "
                "chosen DOF dashed (paper, figures 1c and 2).",
            )
        )
    else:
        sentences.append(
            f"The DOF was given ({irep.dof_evidence}), not estimated, so there is no curve."
        )
    return Section("dof", "How many degrees of freedom", sentences, figures)


def vcs_section(folder: Path, irep: IRepresentation) -> Section:
    """The VCS coloured by each joint, and the per-joint fidelity record as a table."""
    figure = vcs_path_figure(
        irep.v,
        irep.q,
        folder / "vcs-joints.png",
        joint_names=irep.joint_names,
        title="The VCS",
    )
    sentences = [
        f"Isomap laid the {irep.n_sightings} sightings out in {irep.dof} dimensions: the "
        "visual configuration space. Coloured by each joint, a smooth gradient across a panel "
        "means the VCS orders the sightings as that joint does (paper, figure 1d)."
    ]
    tables = []
    fid = irep.fidelity
    if fid is None:
        sentences.append(
            "This i-representation's file holds no fidelity record (format version 1), so "
            "how precisely each joint is located is not known."
        )
    else:
        if fid.unresolved:
            sentences.append(
                f"Not resolved from pictures within {100 * fid.tolerance:g}% of their range: "
                f"{joined(fid.unresolved)}. Give their commands where you can (start_q=, "
                "--start-q), film more sightings, or move the camera closer."
            )
        else:
            sentences.append(
                f"Every joint is located from a picture within {100 * fid.tolerance:g}% of "
                f"its range, measured on {fid.n_probes} sightings each located as if it "
                "were new."
            )
        tables.append(
            Table(
                "How precisely a picture locates each joint: errors and steps as shares of the "
                "joint's range; the image change in the pictures' features per 1% of the "
                "joint's range (the larger, the better the camera sees the joint)",
                FIDELITY_HEADER,
                fidelity_rows(fid),
            )
        )
    return Section(
        "vcs",
        "The visual configuration space",
        sentences,
        [Figure(figure, "The VCS (its first two coordinates), coloured by each joint.")],
        tables,
    )


def distinguishability_section(folder: Path, irep: IRepresentation) -> Section:
    """The distinguishability check's verdict (paper, figure 3), with the pairs behind it."""
    report = (
        irep.fidelity.distinguishability
        if irep.fidelity is not None
        else irep.check_distinguishability()
    )
    unresolved = irep.fidelity.unresolved if irep.fidelity is not None else ()
    verdict = report.summary(irep.joint_names, unresolved)
    sentences = [verdict[0].upper() + verdict[1:] + ("" if verdict.endswith(".") else ".")]
    if report.distinguishable:
        # Every neighbour pair, most different commands first: the closest calls.
        closest = irep.check_distinguishability(threshold=0.0)
        pairs, q_distance = closest.pairs[:_PAIRS_SHOWN], closest.q_distance[:_PAIRS_SHOWN]
        caption = (
            "The neighbouring pictures whose commands differ most: still under the "
            f"{report.threshold:.0%} the check allows, so no two distant poses look alike."
        )
    else:
        pairs, q_distance = report.pairs[:_PAIRS_SHOWN], report.q_distance[:_PAIRS_SHOWN]
        caption = "The worst look-alikes: neighbouring pictures of distant poses (figure 3)."
    figures = []
    if len(pairs):
        path = lookalike_figure(
            irep.images,
            irep.q,
            pairs,
            q_distance,
            report.threshold,
            folder / "distinguishability.png",
        )
        figures.append(Figure(path, caption))
    return Section("distinguishability", "Do distant poses look alike?", sentences, figures)


def figure6_section(
    folder: Path,
    result: Figure6Result,
    figure: Path,
    epochs: int,
    joint_names: Sequence[str] | None = None,
) -> Section:
    """Figure 6: learning the commands from the images against learning them from the VCS,
    with each joint's error (in its own units) from either."""
    better = result.ratio >= 1
    names = joint_names or [f"q{i}" for i in range(len(result.vcs_rmse_per_joint))]
    per_joint = Table(
        "Held-out RMS error per joint, in the joint's units",
        ["joint", "from the pictures", "from the VCS"],
        [
            [name, f"{image:.3g}", f"{vcs:.3g}"]
            for name, image, vcs in zip(
                names, result.image_rmse_per_joint, result.vcs_rmse_per_joint, strict=True
            )
        ],
    )
    return Section(
        "figure6",
        "Learning from the VCS against learning from the pictures (figure 6)",
        [
            f"Two networks of the same size learnt the commands for {epochs} epochs on "
            f"{result.n_train} sightings, one from the raw pictures, one from the VCS "
            f"coordinates, and were tested on {result.n_test} others.",
            (
                f"From the VCS the error is {result.ratio:.1f} times lower "
                f"({result.vcs_rmse:.3g} against {result.image_rmse:.3g} in the units of q)."
                if better
                else f"Here the pictures did better ({result.image_rmse:.3g} against "
                f"{result.vcs_rmse:.3g}): the VCS did not help."
            ),
            "The paper reports two orders of magnitude.",
        ],
        [Figure(figure, "Held-out error of both learners after each epoch.")],
        tables=[per_joint],
    )
