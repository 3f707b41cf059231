"""Which joints turn full circles, read off the commands and the pictures.

Nothing tells vcs a robot's kinematics, so nothing says that a joint has no stops. Two
things in the sightings do: the joint's commands cover a whole turn (2 pi, or 360 for a
joint in degrees) with no gap at the seam wider than the gaps between them elsewhere, and
the pictures on the two sides of the seam look alike, so that the sightings nearest a
picture at one end of the turn, in image distance, include sightings at the other end as
often as sightings just as near on its own side. A joint with stops near a full turn
(+-175 degrees) leaves a gap at the seam the babbling never fills; a prismatic joint whose
range happens to measure 2 pi draws different pictures at its ends.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs._joints import FULL_TURNS, JointPeriods
from vcs.errors import InputError

__all__ = ["JointPeriods", "full_turns", "joint_periods"]

#: The share of a turn at each end of a joint's sighted range whose sightings are tested, and
#: how far their neighbours are counted. Over 5 seeds each of 200, 400, 800 and 2000
#: sightings of a spinning body, the body with stops at +-175 and +-170 degrees and 2-link
#: arms with one or both joints free, 8% was wrong 4 times in 100 (3 of them the +-175 body
#: taken to turn, at 200-400 sightings: its ends, 10 degrees apart, look alike), 4% 9 times
#: (7 of them full turns missed, one at 800 sightings).
_END = 0.08
#: A seam gap up to this many times the widest gap between the sighted commands elsewhere
#: still counts as babbling across it.
_GAP_FACTOR = 3.0
#: Through the seam, at least this share as many image neighbours as as far the other way:
#: about 1 for a full turn, 0 for a joint whose ends look different.
_ACROSS_SHARE = 0.5
#: And at least this many such neighbours, not a chance few.
_MIN_ACROSS = 5


def full_turns(q: ArrayLike, image_neighbours: ArrayLike) -> NDArray[np.float64]:
    """Each joint's period where its commands cover a full turn and the pictures show that
    the turn closes; 0 elsewhere.

    Parameters
    ----------
    q : array-like of shape (n, n_joints)
        The sightings' commands.
    image_neighbours : array-like of shape (n, k), int
        Each sighting's nearest sightings in image distance.

    Returns
    -------
    ndarray of shape (n_joints,)
    """
    qa = np.asarray(q, dtype=np.float64)
    nbrs = np.asarray(image_neighbours, dtype=np.int64)
    periods = np.zeros(qa.shape[1])
    for j in range(qa.shape[1]):
        period = _covered_turn(qa[:, j])
        if period and _pictures_close(qa[:, j], nbrs, period):
            periods[j] = period
    return periods


def _covered_turn(values: NDArray[np.float64]) -> float:
    """The full turn the commands cover without a gap at the seam, or 0."""
    lo, hi = float(values.min()), float(values.max())
    steps = np.diff(np.unique(values))
    widest = float(steps.max()) if steps.size else 0.0
    for period in FULL_TURNS:
        seam = period - (hi - lo)
        if -1e-9 * period <= seam <= max(_GAP_FACTOR * widest, 1e-9 * period):
            return period
    return 0.0


def _pictures_close(values: NDArray[np.float64], nbrs: NDArray[np.int64], period: float) -> bool:
    """Whether the image neighbours of the sightings at the ends of the turn cross the seam
    about as often as they reach as far the other way.

    A sighting ``e`` from the seam has neighbours beyond the seam only if the turn closes;
    on a closed turn it has as many within ``(e, reach]`` through the seam as within
    ``(e, reach]`` away from it."""
    lo, hi = values.min(), values.max()
    reach = _END * period
    across = mirror = 0
    for end, toward in ((values <= lo + reach, -1.0), (values >= hi - reach, 1.0)):
        rows = np.flatnonzero(end)
        if rows.size == 0:
            continue
        own = values[rows]
        seam = (own - lo if toward < 0 else hi - own)[:, None]
        offset = values[nbrs[rows]] - own[:, None]
        offset = (np.mod(offset + period / 2, period) - period / 2) * toward  # + toward the seam
        across += int(np.count_nonzero((offset > seam) & (offset <= reach)))
        mirror += int(np.count_nonzero((-offset > seam) & (-offset <= reach)))
    return across >= _MIN_ACROSS and across >= _ACROSS_SHARE * mirror


def joint_periods(
    periods: str | Mapping[str, float] | Sequence[float] | None,
    q: NDArray[np.float64],
    joint_names: Sequence[str],
    image_neighbours: ArrayLike | None = None,
) -> JointPeriods:
    """The :class:`~vcs._joints.JointPeriods` a ``periods`` argument asks for.

    ``"auto"``: :func:`full_turns` (needs ``image_neighbours``); ``None``: no joint wraps; a
    mapping of joint names to periods (the rest do not wrap); or one period per joint, 0 for
    a joint that does not wrap.

    Raises
    ------
    InputError
        An unknown joint name, a period that is not a positive finite number, or a sequence
        of the wrong length.
    """
    n_joints = len(joint_names)
    if isinstance(periods, str):
        if periods != "auto":
            raise InputError(f"periods must be 'auto', a mapping or a sequence, got {periods!r}")
        if image_neighbours is None:
            raise InputError("periods='auto' needs the sightings' image neighbours")
        return JointPeriods.of(full_turns(q, image_neighbours), q)
    if periods is None:
        return JointPeriods.none(n_joints)
    if isinstance(periods, Mapping):
        unknown = sorted(set(periods) - set(joint_names))
        if unknown:
            raise InputError(f"periods names unknown joints {unknown}; joints: {list(joint_names)}")
        values = [float(periods.get(name, 0.0)) for name in joint_names]
        given = [float(periods[name]) for name in periods]
    else:
        values = [float(p) for p in periods]
        if len(values) != n_joints:
            raise InputError(f"periods has {len(values)} values for {n_joints} joints")
        given = [p for p in values if p != 0.0]
    if not all(np.isfinite(p) and p > 0 for p in given):
        raise InputError(f"a joint's period must be a positive finite number, got {given}")
    return JointPeriods.of(np.array(values), q)
