"""What the camera sees of each joint: how precisely an i-representation locates it.

The Image Manifold Theorem makes the VCS the configuration space seen through the camera, but
a camera sees some joints better than others. A joint whose motion changes few pixels (a short
last link, a small wrist) is squashed in image distance: the sightings that look nearest to a
picture can be far from it in that joint, and a visual query returns a confident but wrong
command for it. :func:`joint_fidelity` measures this per joint, from the i-representation
alone, so that a user is told which joints to trust:

* the **query error**: each of a sample of sightings is located as if it were new (its own
  image excluded from its neighbours) and ``f^-1(v)`` compared with its command;
* the **inverse map's held-out error** (its validation split);
* the **resolution**: how much of the joint's range changes the picture as much as the
  spacing between neighbouring sightings does. It comes from the local Jacobian of the image
  features with respect to the commands, fitted on each sampled sighting's nearest
  sightings in ``q``: the image change per unit of the joint.

A joint is *resolved* when its query error is within ``tolerance`` of its range.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from vcs._joints import joint_span
from vcs._validation import check_number
from vcs.errors import InputError
from vcs.irep.fidelity_report import FidelityReport, JointFidelity
from vcs.irep.representation import IRepresentation

__all__ = ["FidelityReport", "JointFidelity", "command_dimension", "joint_fidelity"]

#: Within this share of its range a joint counts as resolved (the project's fidelity target).
DEFAULT_TOLERANCE = 0.02
#: A direction of the commands counts when its local variance is at least this share of the
#: largest: uniform babbling gives shares near 1, a constraint leaves only curvature (<< 1).
_COMMAND_SHARE = 0.05


def command_dimension(q_scaled: NDArray[np.float64], probes: NDArray[np.int64]) -> int:
    """How many independent directions the commands take near each probe, median over the
    probes: the local PCA of each probe's nearest commands, counting the directions with at
    least :data:`_COMMAND_SHARE` of the largest one's variance. Joints that move together (a
    closed chain, say) take fewer directions than there are joints."""
    n, n_joints = q_scaled.shape
    k = min(n - 1, 4 * n_joints + 8)
    _, near = cKDTree(q_scaled).query(q_scaled[probes], k=k + 1)
    hood = q_scaled[near] - q_scaled[near].mean(axis=1, keepdims=True)
    variances = np.linalg.svd(hood, compute_uv=False) ** 2  # (probes, n_joints), descending
    counts = (variances >= _COMMAND_SHARE * variances[:, :1]).sum(axis=1)
    return int(np.median(counts))


def _image_change(
    features: NDArray[np.float32], q_scaled: NDArray[np.float64], probes: NDArray[np.int64]
) -> NDArray[np.float64]:
    """Median norm of each column of the local Jacobian d(features)/d(q_scaled), fitted by
    least squares on each probe's nearest sightings in ``q_scaled``."""
    n, n_joints = q_scaled.shape
    k = min(n - 1, 2 * n_joints + 6)
    _, near = cKDTree(q_scaled).query(q_scaled[probes], k=k + 1)
    f = features.astype(np.float64)
    norms = np.empty((len(probes), n_joints))
    for row, (i, hood) in enumerate(zip(probes, near[:, 1:], strict=True)):
        dq = q_scaled[hood] - q_scaled[i]
        df = f[hood] - f[i]
        jac, *_ = np.linalg.lstsq(dq, df, rcond=None)  # (n_joints, n_features)
        norms[row] = np.linalg.norm(jac, axis=1)
    return np.median(norms, axis=0)


def joint_fidelity(
    irep: IRepresentation,
    *,
    n_probes: int = 500,
    tolerance: float = DEFAULT_TOLERANCE,
    random_state: int = 0,
    image_dof: int | None = None,
) -> FidelityReport:
    """Measure, per joint, how precisely the i-representation locates it from pictures.

    Parameters
    ----------
    irep : IRepresentation
    n_probes : int, default=500
        Sightings (drawn without replacement, seeded) located as if they were new.
    tolerance : float, default=0.02
        The share of a joint's range within which it counts as resolved.
    random_state : int, default=0
    image_dof : int, optional
        What the images alone read, before the commands bounded it (:func:`vcs.discover`
        passes it); the report's verdict says so when it is more than ``irep.dof``.

    Returns
    -------
    FidelityReport

    Notes
    -----
    The commands' own dimension is read from the local PCA of each probe's nearest commands:
    babbling that draws each joint freely fills every direction, while joints that move
    together (the carrier's two arms holding one box) leave some directions empty. Against it,
    the VCS's dimension says whether the camera sees every direction the robot moves in.
    """
    if isinstance(n_probes, bool) or not isinstance(n_probes, int | np.integer) or n_probes < 1:
        raise InputError(f"n_probes must be a positive integer, got {n_probes!r}")
    tol = check_number("tolerance", tolerance, minimum=0.0, inclusive=False)
    vq = irep.querier
    n = vq.n_fitted_
    rng = np.random.default_rng(int(random_state))
    # A picture model is judged on the sightings it never trained on.
    pool = np.arange(n) if irep.picture_model is None else irep.picture_model.validation_rows(n)
    probes = np.sort(rng.choice(pool, size=min(int(n_probes), len(pool)), replace=False))
    probes = probes.astype(np.int64)
    if vq.n_fitted_ == len(vq.features_):
        v, _, idx, w = vq.locate_fitted(probes)  # the fit's own neighbour lists: no new search
    else:
        v, _, idx, w = vq.locate_features(vq.features_[probes], exclude=probes)
    q_hat, _, _ = irep.place(vq.features_[probes], v, idx, w)
    q_true = irep.q[probes]
    query_rms = np.sqrt(np.mean(irep.periods.difference(q_hat, q_true) ** 2, axis=0))
    span = joint_span(irep.q[:n])
    per_unit = _image_change(vq.features_[:n], irep.q[:n] / span, probes)
    spacing = float(np.median(vq.knn_distances_[:n, 0]))
    joints = tuple(
        JointFidelity(
            name=name,
            span=float(span[j]),
            query_error=float(query_rms[j]),
            inverse_error=float(irep.inverse_map.validation_rmse_[j]),
            image_change=float(per_unit[j] / 100),
            resolution=float(spacing / per_unit[j]) if per_unit[j] > 0 else float("inf"),
            resolved=bool(query_rms[j] <= tol * span[j]),
        )
        for j, name in enumerate(irep.joint_names)
    )
    return FidelityReport(
        joints,
        irep.check_distinguishability(),
        tol,
        len(probes),
        dof=irep.dof,
        command_dof=command_dimension(irep.q[:n] / span, probes),
        image_dof=image_dof,
    )
