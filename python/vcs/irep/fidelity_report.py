"""What :func:`vcs.irep.fidelity.joint_fidelity` finds, as records that an i-representation
keeps and its file stores: per joint, how precisely pictures locate it, and the DOF against
the commands."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

from vcs.maps.distinguishability import DistinguishabilityReport

__all__ = ["FidelityReport", "JointFidelity"]

#: Why the images can read more DOF than a rigid robot's commands allow.
READING_HIGH = (
    "Aliased (point-sampled) pictures, a moving background or camera, changing light, a "
    "second moving body, strong noise or JPEG compression make the images read high"
)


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

    @classmethod
    def from_record(cls, record: Mapping[str, Any]) -> JointFidelity:
        """A joint read from a file, its fields checked for type."""
        return cls(
            name=str(record["name"]),
            span=_measure(record, "span", positive=True),
            query_error=_measure(record, "query_error"),
            # NaN where the inverse map held nothing out; infinite where the joint changes
            # no pixel.
            inverse_error=_measure(record, "inverse_error", nan=True),
            image_change=_measure(record, "image_change"),
            resolution=_measure(record, "resolution", infinite=True),
            resolved=_flag(record["resolved"]),
        )


def _measure(
    record: Mapping[str, Any],
    key: str,
    *,
    positive: bool = False,
    nan: bool = False,
    infinite: bool = False,
) -> float:
    """A non-negative number of a record read from a file (ValueError otherwise)."""
    value = record[key]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TypeError(f"{key} is {value!r}, not a number")
    x = float(value)
    if math.isnan(x) and nan:
        return x
    if not (x > 0 if positive else x >= 0) or (math.isinf(x) and not infinite):
        raise ValueError(
            f"{key} is {value!r}, not a {'positive' if positive else 'non-negative'} measure"
        )
    return x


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
    image_dof : int or None
        What the images alone read, when :func:`vcs.discover` estimated the DOF; it can
        exceed ``dof``, which the commands bound. None when the DOF was given, and in files
        written before this field.
    """

    joints: tuple[JointFidelity, ...]
    distinguishability: DistinguishabilityReport
    tolerance: float
    n_probes: int
    dof: int
    command_dof: int
    image_dof: int | None = None

    @property
    def dof_verdict(self) -> str:
        """The DOF against the commands, in words: what a difference means."""
        n_joints = len(self.joints)
        moved = (
            f"the {n_joints} commanded joints move in {self.command_dof} independent directions"
            if self.command_dof < n_joints
            else f"the {n_joints} commanded joints move independently"
        )
        if self.image_dof is not None and self.image_dof > self.dof:
            return (
                f"DOF {self.dof}, bounded by the commands: the images alone read "
                f"{self.image_dof}, but {moved}, and a rigid robot under a fixed camera cannot "
                f"show more than {self.command_dof}. {READING_HIGH}; check the sightings."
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

    def to_record(self) -> dict[str, Any]:
        """Plain JSON types, as the i-representation file stores them. The
        distinguishability check is not stored: it follows from the file's neighbours and
        commands, and :meth:`from_record` takes it recomputed."""
        return {
            "joints": [asdict(j) for j in self.joints],
            "tolerance": self.tolerance,
            "n_probes": self.n_probes,
            "dof": self.dof,
            "command_dof": self.command_dof,
            "image_dof": self.image_dof,
        }

    @classmethod
    def from_record(
        cls, record: Mapping[str, Any], distinguishability: DistinguishabilityReport
    ) -> FidelityReport:
        """The report read from a file; raises KeyError, TypeError or ValueError when the
        record is malformed."""
        joints = record["joints"]
        if not isinstance(joints, list):
            raise TypeError(f"fidelity joints must be a list, got {type(joints).__name__}")
        return cls(
            joints=tuple(JointFidelity.from_record(j) for j in joints),
            distinguishability=distinguishability,
            tolerance=_measure(record, "tolerance", positive=True),
            n_probes=int(record["n_probes"]),
            dof=int(record["dof"]),
            command_dof=int(record["command_dof"]),
            image_dof=_optional_count(record.get("image_dof")),
        )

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
        names = [j.name for j in self.joints]
        lines.append(self.distinguishability.summary(names, self.unresolved))
        return "\n".join(lines)


def _optional_count(value: object) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise TypeError(f"image_dof must be a positive integer or null, got {value!r}")
    return value


def _flag(value: object) -> bool:
    if not isinstance(value, bool):
        raise TypeError(f"resolved must be true or false, got {value!r}")
    return value
