"""Visual distinguishability (paper, section III and figure 3).

The Image Manifold Theorem needs every pose to give a distinct image. A symmetric robot breaks
it: two distant poses look alike, become neighbours in the graph, and the VCS folds them
together. :func:`distinguishability` finds such pairs among the sightings' image-space
neighbours, and :func:`plot_pairs` draws the worst of them side by side.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs._joints import JointPeriods, joint_span
from vcs.errors import InputError

__all__ = ["DistinguishabilityReport", "distinguishability", "plot_pairs"]


@dataclass(frozen=True)
class DistinguishabilityReport:
    """Pairs of sightings that look alike but were taken at distant commands.

    Attributes
    ----------
    pairs : ndarray of shape (n_pairs, 2), int64
        Sighting indices ``(i, j)``, ``i < j``, most distant in q first.
    image_distance : ndarray of shape (n_pairs,)
        Their feature-space distance, in units of the median nearest-neighbour distance of
        the sightings (so 1 means "as alike as typical neighbours").
    q_distance : ndarray of shape (n_pairs,)
        ``sqrt(mean_j ((q_i - q_j) / range_j)^2)``: the RMS over joints of the command
        difference as a fraction of each joint's range.
    threshold : float
        The ``q_distance`` above which an image-space neighbour pair is reported.
    n_checked : int
        Neighbour pairs examined.
    joint_shares : ndarray of shape (n_joints,)
        Each joint's share of the reported pairs' squared command differences (each as a
        fraction of its range), summing to 1; zeros when no pair is reported. One joint
        carrying most of it is either a symmetry about that joint or a joint the camera
        barely tells apart (:meth:`summary`).
    """

    pairs: NDArray[np.int64]
    image_distance: NDArray[np.float64]
    q_distance: NDArray[np.float64]
    threshold: float
    n_checked: int
    joint_shares: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.pairs)

    @property
    def distinguishable(self) -> bool:
        """True when no pair was found: the sightings support the assumption of note 1."""
        return len(self.pairs) == 0

    def summary(
        self, joint_names: Sequence[str] | None = None, unresolved: Sequence[str] = ()
    ) -> str:
        """One paragraph for a person. ``joint_names`` name the joints the look-alikes
        differ in; those in ``unresolved`` (the joint report's, :class:`vcs.FidelityReport`)
        are said to be barely seen rather than symmetric."""
        if self.distinguishable:
            return (
                f"visually distinguishable: none of {self.n_checked} image-space neighbour "
                f"pairs differ by more than {self.threshold:.0%} of the joint ranges in q"
            )
        worst = self.pairs[0]
        names = (
            list(joint_names)
            if joint_names is not None
            else [f"q{j}" for j in range(len(self.joint_shares))]
        )
        if len(names) != len(self.joint_shares):
            raise InputError(f"{len(names)} joint names for {len(self.joint_shares)} joints")
        # the main joint always, then the others that carry a tenth or more
        ranked = np.argsort(-self.joint_shares, kind="stable")
        order = [ranked[0]] + [j for j in ranked[1:3] if self.joint_shares[j] >= 0.1]
        along = ", ".join(f"{names[j]} ({self.joint_shares[j]:.0%})" for j in order)
        main = names[order[0]]
        why = (
            f"{main} is not resolved (the joint report): the camera barely tells its values "
            "apart, and"
            if main in unresolved
            else f"The robot probably has a visual symmetry in {main}, or {main} changes the "
            "picture little next to the other joints:"
        )
        return (
            f"NOT visually distinguishable: {len(self)} of {self.n_checked} image-space "
            f"neighbour pairs differ by more than {self.threshold:.0%} of the joint ranges in q "
            f"(worst: sightings {worst[0]} and {worst[1]}, q distance "
            f"{self.q_distance[0]:.2f} at image distance {self.image_distance[0]:.2f} x the "
            f"typical neighbour distance), most in {along} of the squared difference. "
            f"{why} poses planned through these sightings may be confused (paper, figure 3)."
        )


def distinguishability(
    knn_indices: ArrayLike,
    knn_distances: ArrayLike,
    q: ArrayLike,
    *,
    threshold: float = 0.2,
    joint_range: ArrayLike | None = None,
    periods: JointPeriods | None = None,
) -> DistinguishabilityReport:
    """Report image-space neighbours whose commands are far apart (paper, figure 3).

    Parameters
    ----------
    knn_indices, knn_distances : array-like of shape (n, k)
        Each sighting's nearest other sightings in image space and their distances.
    q : array-like of shape (n, n_joints)
        The commands of the sightings.
    threshold : float, default=0.2
        Report a pair when its ``q_distance`` (see :class:`DistinguishabilityReport`) exceeds
        this fraction of the joint ranges. Neighbours in a well-sampled set differ by a few
        percent; a symmetric robot's look-alikes by a large part of the range.
    joint_range : array-like of shape (n_joints,), optional
        Range of each joint; default the range spanned by ``q``.
    periods : JointPeriods, optional
        The joints that turn full circles, whose commands are compared the shorter way round
        (the two sides of the seam draw one picture); default none.

    Returns
    -------
    DistinguishabilityReport
    """
    idx = np.asarray(knn_indices, dtype=np.int64)
    dist = np.asarray(knn_distances, dtype=np.float64)
    Q = np.asarray(q, dtype=np.float64)
    if Q.ndim == 1:
        Q = Q[:, None]
    if idx.ndim != 2 or idx.shape != dist.shape or len(Q) != len(idx):
        raise InputError(
            f"knn_indices {idx.shape}, knn_distances {dist.shape} and q {Q.shape} "
            "must describe the same sightings"
        )
    if not np.isfinite(Q).all():
        raise InputError("q contains NaN or infinity")
    rng = joint_span(Q) if joint_range is None else np.asarray(joint_range, dtype=np.float64)
    if rng.shape != (Q.shape[1],):
        raise InputError(f"joint_range must have shape ({Q.shape[1]},), got {rng.shape}")
    rng = np.where(rng > 0, rng, 1.0)
    i = np.repeat(np.arange(len(idx)), idx.shape[1])
    j = idx.ravel()
    a, b = np.minimum(i, j), np.maximum(i, j)
    key, first = np.unique(a * len(idx) + b, return_index=True)
    a, b, d = a[first], b[first], dist.ravel()[first]
    keep = a != b
    a, b, d = a[keep], b[keep], d[keep]
    turns = JointPeriods.none(Q.shape[1]) if periods is None else periods
    apart = (turns.difference(Q[a], Q[b]) / rng) ** 2  # per pair and joint, in range units
    qd = np.sqrt(np.mean(apart, axis=1))
    unit = float(np.median(dist[:, 0])) or 1.0
    far = np.flatnonzero(qd > float(threshold))
    order = far[np.argsort(-qd[far], kind="stable")]
    squared = apart[far].sum(axis=0)
    total = float(squared.sum())
    return DistinguishabilityReport(
        pairs=np.column_stack([a[order], b[order]]).astype(np.int64).reshape(-1, 2),
        image_distance=d[order] / unit,
        q_distance=qd[order],
        threshold=float(threshold),
        n_checked=int(len(a)),
        joint_shares=squared / total if total > 0 else np.zeros(Q.shape[1]),
    )


def plot_pairs(
    report: DistinguishabilityReport,
    images: ArrayLike,
    path: str | Path,
    *,
    q: ArrayLike | None = None,
    max_pairs: int = 6,
) -> Path:
    """Draw the worst look-alike pairs side by side, as in the paper's figure 3.

    Parameters
    ----------
    report : DistinguishabilityReport
    images : array-like of shape (n, H, W, 3), uint8
        The sightings the report indexes.
    path : str or Path
        PNG to write (atomically).
    q : array-like of shape (n, n_joints), optional
        Printed under each image.
    max_pairs : int, default=6
        Rows of the figure.
    """
    from vcs.io.figures import plt, save_figure

    imgs = np.asarray(images)
    rows = max(1, min(int(max_pairs), len(report)))
    fig, axes = plt.subplots(rows, 2, figsize=(4.4, 2.2 * rows), squeeze=False)
    for r in range(rows):
        for c in range(2):
            ax = axes[r, c]
            ax.set_axis_off()
            if r >= len(report):
                continue
            s = int(report.pairs[r, c])
            ax.imshow(imgs[s])
            label = f"#{s}"
            if q is not None:
                label += " q=" + ",".join(f"{x:.2f}" for x in np.asarray(q)[s])
            ax.set_title(label, fontsize=7)
        if r < len(report):
            axes[r, 0].text(
                0,
                -0.12,
                f"q dist {report.q_distance[r]:.2f}, image dist {report.image_distance[r]:.2f}",
                transform=axes[r, 0].transAxes,
                fontsize=7,
                va="top",
            )
    if not len(report):
        axes[0, 0].set_title("no look-alike pairs", fontsize=8)
    fig.suptitle("Visually indistinguishable sightings", fontsize=9)
    return save_figure(fig, path)
