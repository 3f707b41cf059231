"""The report's sentences: what a program reads as codes and numbers, said for a person.

Every :class:`~vcs.errors.PlanReason` has a plain sentence here (a test holds each new reason
to one), and the per-joint fidelity record reads as a table of words.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

from vcs.errors import InputError, PlanReason
from vcs.irep.fidelity_report import FidelityReport

__all__ = [
    "BAD_INPUT",
    "REFUSAL_SENTENCES",
    "clearance_words",
    "count",
    "failure_sentences",
    "fidelity_rows",
    "FIDELITY_HEADER",
    "dof_sentences",
    "joined",
    "q_text",
]

#: Why a plan was refused, as the end of "N plans refused: ...".
REFUSAL_SENTENCES: Mapping[PlanReason, str] = {
    PlanReason.START_BLOCKED: "the start pose's pictures overlap an obstacle (or are hidden "
    "by one) in every view",
    PlanReason.GOAL_BLOCKED: "the goal pose's pictures overlap an obstacle (or are hidden "
    "by one) in every view",
    PlanReason.START_CUT_OFF: "no motion whose pictures keep the margin leads from the start "
    "to any of its nearest free roadmap nodes",
    PlanReason.GOAL_CUT_OFF: "no motion whose pictures keep the margin leads from any of the "
    "goal's nearest free roadmap nodes to the goal",
    PlanReason.DISCONNECTED: "at this resolution and margin, no motion the planner checked "
    "joins the start's free region to the goal's",
    PlanReason.OUTSIDE_SIGHTED_SPACE: "the start or the goal lies farther from every "
    "sighting than the roadmap's edges reach",
    PlanReason.NOT_LOCATED: "a picture of the start or the goal is unlike the sightings, or "
    "leaves a joint uncertain",
    PlanReason.NOT_VISIBLE: "the robot is not in the picture of the start or the goal "
    "(out of view, or hidden)",
    PlanReason.ROADMAP_EMPTY: "every roadmap node overlaps an obstacle",
    PlanReason.NO_TARGET: "no free sighted pose touches the target",
    PlanReason.CAMERA_CHANGED: "a camera changed beyond what vcs corrects (moved too far, "
    "light changed in part of the scene, or something new in view) since the sightings",
}

#: Rows that failed before planning (``vcs plan --pairs``: a missing picture, a word for a
#: number) carry this reason, which is not a :class:`PlanReason`.
BAD_INPUT = "bad_input"


def clearance_words(clearance: Mapping[int, float]) -> str:
    """A path's clearance (:attr:`RoadmapPath.clearance <vcs.plan.roadmap.RoadmapPath.clearance>`)
    said for a person, nearest obstacle first: ``"at least 2 px from obstacle 0, 5 px from
    obstacle 1"``; a start that touches reads ``"touches obstacle 0"``, one a pixel into it
    ``"1 px into obstacle 0 (at its start or goal, as pictured)"``."""
    if not clearance:
        return "no obstacles"
    parts = []
    for oid, gap in sorted(clearance.items(), key=lambda kv: (kv[1], kv[0])):
        if not np.isfinite(gap):
            parts.append(f"not seen beside obstacle {oid}")
        elif gap > 0:
            parts.append(f"{gap:.0f} px from obstacle {oid}")
        elif gap == 0:
            parts.append(f"touches obstacle {oid}")
        else:
            parts.append(f"{-gap:.0f} px into obstacle {oid}")
    closest = min(clearance.values())
    head = "at least " if closest > 0 else ""
    tail = " (at its start or goal, as pictured)" if closest <= 0 else ""
    return head + ", ".join(parts) + tail


def count(n: int, one: str, many: str | None = None) -> str:
    """``"1 plan"``, ``"3 plans"``: a number with its noun."""
    return f"{n} {one if n == 1 else (many or one + 's')}"


def failure_sentences(reasons: Mapping[str, int]) -> list[str]:
    """One sentence per reason, most frequent first, e.g. ``"3 plans refused: the start pose
    overlaps an obstacle (or is hidden by one) in every view."``

    Parameters
    ----------
    reasons : mapping of str to int
        :class:`~vcs.errors.PlanReason` values (or ``"bad_input"``) to how often each
        occurred; zero counts are left out.

    Raises
    ------
    InputError
        A reason that is neither a PlanReason nor ``"bad_input"``, or a negative count.
    """
    out = []
    for reason, n in sorted(reasons.items(), key=lambda kv: (-kv[1], kv[0])):
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
            raise InputError(f"the count of {reason!r} must be a whole number >= 0, got {n!r}")
        if n == 0:
            continue
        if reason == BAD_INPUT:
            out.append(f"{count(int(n), 'pair')} not planned: the row could not be read.")
            continue
        try:
            why = REFUSAL_SENTENCES[PlanReason(reason)]
        except ValueError:
            raise InputError(f"unknown planning failure reason {reason!r}") from None
        out.append(f"{count(int(n), 'plan')} refused: {why}.")
    return out


def q_text(q: ArrayLike, digits: int = 2) -> str:
    """Joint values for a caption: ``"0.21 0.35"``."""
    return " ".join(f"{x:.{digits}f}" for x in np.asarray(q, dtype=float).ravel())


def _share(x: float) -> str:
    if not np.isfinite(x):
        return "—"
    # Two significant digits below 10%, whole percents above: 0.19%, 2.2%, 13%.
    return f"{100 * x:.2g}%" if 100 * x < 10 else f"{100 * x:.0f}%"


#: The header of :func:`fidelity_rows`.
FIDELITY_HEADER = (
    "joint",
    "resolved from pictures",
    "visual query error (held-out sightings)",
    "inverse map f⁻¹ error (held-out)",
    "image change per 1% of the joint",
    "finest step the sightings tell apart",
    "in words",
)


def fidelity_rows(fidelity: FidelityReport) -> list[list[str]]:
    """One row per joint of the i-representation's fidelity record, in the order of
    :data:`FIDELITY_HEADER`: errors and steps as shares of the joint's range, and a
    sentence that says what they mean."""
    rows = []
    tol = _share(fidelity.tolerance)
    for j in fidelity.joints:
        if j.resolved:
            words = (
                f"A picture locates {j.name} within {_share(j.query_share)} of its range "
                f"(target {tol})."
            )
        else:
            words = (
                f"Pictures locate {j.name} only within {_share(j.query_share)} of its range, "
                f"worse than {tol}: the camera sees too little of it. Give its command where "
                "you can."
            )
        rows.append(
            [
                j.name,
                "yes" if j.resolved else "NO",
                _share(j.query_share),
                _share(j.inverse_share),
                f"{j.image_change:.3g}",
                _share(j.resolution),
                words,
            ]
        )
    return rows


def joined(items: Sequence[str]) -> str:
    """``"a, b and c"``."""
    items = list(items)
    if len(items) <= 1:
        return "".join(items)
    return ", ".join(items[:-1]) + " and " + items[-1]


#: The DOF estimators of :func:`vcs.space.dimension.estimate_dof`, by the names its evidence
#: uses, as a reader knows them.
_ESTIMATORS = {
    "twonn": "TwoNN (how fast the neighbours' distances grow)",
    "mle": "the maximum-likelihood estimator",
    "local_pca": "local PCA (the directions each neighbourhood spans)",
}
_VOTE = re.compile(
    r"^(?P<name>twonn|mle|local_pca)(?: \([^)]*\))? (?P<raw>\S+) -> (?P<cal>\S+) "
    r"\(votes (?P<vote>\w+)\)$"
)
_ELBOW = re.compile(r"^residual-variance elbow (?P<vote>\w+)")


def dof_sentences(evidence: str, dof: int) -> list[str]:
    """The DOF estimate's evidence (:attr:`vcs.IRepresentation.dof_evidence`) as sentences:
    what each estimator read and which dimension it votes for, and whether they agree.

    Parts of the evidence that are not an estimator's reading (notes on noise, duplicates, a
    near half-integer) are kept as they are, as is an evidence this does not recognise.
    """
    parts = [p.strip() for p in evidence.split(";") if p.strip()]
    said, dissent, notes = [], [], []
    for part in parts:
        vote = _VOTE.match(part)
        elbow = _ELBOW.match(part)
        if vote:
            v = vote["vote"]
            reading = f"{_ESTIMATORS[vote['name']]} reads {vote['cal']}"
            said.append(
                f"{reading} and votes for {v}" if v != "none" else f"{reading} and does not vote"
            )
            if v not in (str(dof), "none"):
                dissent.append(_ESTIMATORS[vote["name"]].split(" (")[0])
        elif elbow:
            v = elbow["vote"]
            said.append(
                f"the residual variance's elbow votes for {v}"
                if v != "None"
                else "the residual variance shows no elbow"
            )
            if v not in (str(dof), "None"):
                dissent.append("the residual variance's elbow")
        elif not part.startswith("disagree with"):
            notes.append(part)
    if not said:
        return [f"DOF {dof}: {evidence}."]
    # Semicolons between the estimators: each reading has commas and parentheses of its own.
    out = ["The estimators say: " + "; ".join(said) + "."]
    if dissent:
        who = joined(dissent)
        verb = "disagrees" if len(dissent) == 1 else "disagree"
        out.append(f"{who[0].upper()}{who[1:]} {verb} with the chosen DOF {dof}.")
    else:
        out.append(f"All agree on {dof}.")
    if notes:
        out.append("Note: " + "; ".join(notes) + ".")
    return out
