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

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from vcs._joints import joint_span
from vcs._validation import check_number
from vcs.errors import InputError
from vcs.irep.representation import IRepresentation
from vcs.maps.distinguishability import DistinguishabilityReport

__all__ = ["FidelityReport", "JointFidelity", "joint_fidelity"]

#: Within this share of its range a joint counts as resolved (the project's fidelity target).
DEFAULT_TOLERANCE = 0.02
#: A direction of the commands counts when its local variance is at least this share of the
#: largest: uniform babbling gives shares near 1, a constraint leaves only curvature (<< 1).
_COMMAND_SHARE = 0.05


@dataclass(frozen=True)
class JointFidelity:
    """How precisely one joint is located from pictures.

    Attributes
    ----------
    name : str
    span : float
        The range the joint spans over the sightings, in its own units.
    query_error : float
        RMS error of visual querying, leave-one-out, in the joint's units.
    inverse_error : float
        Held-out RMS error of the inverse map ``f^-1``, in the joint's units.
    image_change : float
        Median change of the image features per 1% of the joint's range (the norm of the
        local Jacobian's column, times a hundredth of the span).
    resolution : float
        The share of the joint's range that changes the features as much as the median
        distance between a sighting and its nearest other sighting: the finest step of the
        joint the sightings tell apart.
    resolved : bool
        ``query_error <= tolerance * span``.
    """

    name: str
    span: float
    query_error: float
    inverse_error: float
    image_change: float
    resolution: float
    resolved: bool

    @property
    def query_share(self) -> float:
        """``query_error`` as a share of the joint's range."""
        return self.query_error / self.span

    @property
    def inverse_share(self) -> float:
        """``inverse_error`` as a share of the joint's range."""
        return self.inverse_error / self.span


@dataclass(frozen=True)
class FidelityReport:
    """Per joint, how precisely pictures locate it; and whether poses look alike.

    Attributes
    ----------
    joints : tuple of JointFidelity
    distinguishability : DistinguishabilityReport
        Image-space neighbours far apart in ``q`` (figure 3 of the paper).
    tolerance : float
        The share of a joint's range within which it counts as resolved.
    n_probes : int
        Sightings the errors were measured on.
    dof : int
        The VCS's dimension: the degrees of freedom the images show.
    command_dof : int
        The independent directions the commands take (:func:`joint_fidelity`, Notes).
    """

    joints: tuple[JointFidelity, ...]
    distinguishability: DistinguishabilityReport
    tolerance: float
    n_probes: int
    dof: int
    command_dof: int

    @property
    def dof_verdict(self) -> str:
        """The DOF against the commands, in words: what a difference means."""
        n_joints = len(self.joints)
        moved = (
            f"the {n_joints} commanded joints move in {self.command_dof} independent directions"
            if self.command_dof < n_joints
            else f"the {n_joints} commanded joints move independently"
        )
        if self.dof > self.command_dof:
            return (
                f"DOF {self.dof} from the images, but {moved}: impossible for a rigid robot "
                "under a fixed camera. Something else changes the pictures (a moving "
                "background or camera, lighting, a second body, strong noise), or the "
                "sightings are too few for the estimate; check the sightings."
            )
        if self.dof < self.command_dof:
            hidden = ", ".join(self.unresolved) or "none individually"
            return (
                f"DOF {self.dof} from the images, but {moved}: the camera does not see "
                f"{self.command_dof - self.dof} of those directions. Joints not resolved "
                f"from pictures: {hidden}."
            )
        if self.command_dof < n_joints:
            return (
                f"DOF {self.dof}: {moved} (joints that move together, as in a closed "
                "chain), and the images show all of them."
            )
        return f"DOF {self.dof}: one per commanded joint."

    @property
    def unresolved(self) -> tuple[str, ...]:
        """Names of the joints located worse than the tolerance."""
        return tuple(j.name for j in self.joints if not j.resolved)

    def summary(self) -> str:
        """A table of the joints and a verdict in words."""
        lines = [f"{'joint':>10} {'query %':>8} {'f^-1 %':>8} {'resolution %':>13} {'resolved':>9}"]
        for j in self.joints:
            lines.append(
                f"{j.name:>10} {100 * j.query_share:8.2f} {100 * j.inverse_share:8.2f} "
                f"{100 * j.resolution:13.2f} {'yes' if j.resolved else 'NO':>9}"
            )
        if self.unresolved:
            lines.append(
                f"Not resolved within {100 * self.tolerance:g}% of their range: "
                f"{', '.join(self.unresolved)}. The camera sees too little of them to locate "
                "them from a picture; give their commands where you can (start_q=, --start-q), "
                "film more sightings, or move the camera closer."
            )
        else:
            lines.append(f"Every joint is located within {100 * self.tolerance:g}% of its range.")
        lines.append(self.dof_verdict)
        lines.append(self.distinguishability.summary())
        return "\n".join(lines)


def _command_dimension(q_scaled: NDArray[np.float64], probes: NDArray[np.int64]) -> int:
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
    probes = np.sort(rng.choice(n, size=min(int(n_probes), n), replace=False)).astype(np.int64)
    v, _, _, _ = vq.locate_features(vq.features_[probes], exclude=probes)
    q_true = irep.q[probes]
    query_rms = np.sqrt(np.mean((irep.inverse_map.predict(v) - q_true) ** 2, axis=0))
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
        command_dof=_command_dimension(irep.q[:n] / span, probes),
    )
