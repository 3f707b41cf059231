"""How joints are compared: the range each moves over a set of commands (the one scale by
which joints in different units, metres and radians, are compared, interpolated or
reported), and which joints turn full circles.

A revolute joint that turns without stops (a continuous wrist, a rigid body spinning on the
floor) puts every link at the same place at ``q`` and ``q + 2 pi``: its commands live on a
circle. Compared as plain numbers, the two sides of the seam (``-pi + e`` and ``pi - e``) are
a whole turn apart while their pictures are one and the same, so an average of neighbours
lands half a turn away and an MLP regressing the angle must jump. :class:`JointPeriods`
compares, averages and encodes such joints on their circle.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["FULL_TURNS", "JointPeriods", "joint_span", "still_joints"]

#: The periods a joint that turns full circles may have: radians, or degrees.
FULL_TURNS = (2 * np.pi, 360.0)


def joint_span(q: ArrayLike) -> NDArray[np.float64]:
    """The range each joint spans over the commands ``q`` ``(n, n_joints)``, with 1 for a
    joint that never moves, so that dividing by it is always safe."""
    arr = np.asarray(q, dtype=np.float64)
    span = arr.max(axis=0) - arr.min(axis=0)
    return np.where(span > 0, span, 1.0)


def still_joints(q: ArrayLike) -> NDArray[np.intp]:
    """The joints whose commands ``(n, n_joints)`` never move: one value in every row (to a
    part in 10^9 of its size, a float's rounding). The pictures can tell nothing of them."""
    arr = np.asarray(q, dtype=np.float64)
    if arr.size == 0:
        return np.zeros(0, dtype=np.intp)
    span = arr.max(axis=0) - arr.min(axis=0)
    size = np.maximum(np.abs(arr).max(axis=0), 1.0)
    return np.flatnonzero(span <= 1e-9 * size)


@dataclass(frozen=True)
class JointPeriods:
    """Which joints turn full circles, and how their commands are compared.

    Attributes
    ----------
    periods : ndarray of shape (n_joints,)
        Each joint's period in its own units (``2 pi`` for a revolute joint without stops
        commanded in radians), 0 for a joint that does not wrap around.
    low : ndarray of shape (n_joints,)
        Where each periodic joint's turn starts: commands this class returns lie in
        ``[low, low + period)``, the sighted turn, so they read like the sightings'.
    """

    periods: NDArray[np.float64]
    low: NDArray[np.float64]

    @classmethod
    def none(cls, n_joints: int) -> JointPeriods:
        """No joint wraps around: every method is the plain arithmetic on numbers."""
        return cls(np.zeros(n_joints), np.zeros(n_joints))

    @classmethod
    def of(cls, periods: ArrayLike, q: ArrayLike) -> JointPeriods:
        """The periods given, each periodic joint's turn starting at its least sighted
        command in ``q`` ``(n, n_joints)``."""
        p = np.asarray(periods, dtype=np.float64).reshape(-1)
        arr = np.asarray(q, dtype=np.float64)
        low = np.where(p > 0, arr.min(axis=0) if len(arr) else 0.0, 0.0)
        return cls(p, low)

    @property
    def periodic(self) -> NDArray[np.bool_]:
        """Per joint, whether it wraps around."""
        return self.periods > 0

    @property
    def any(self) -> bool:
        """Whether some joint wraps around."""
        return bool(np.any(self.periods > 0))

    @property
    def n_encoded(self) -> int:
        """Columns of :meth:`encode`: one per joint, two per periodic one."""
        return len(self.periods) + int(np.count_nonzero(self.periods > 0))

    def describe(self, joint_names: Sequence[str]) -> str:
        """The periodic joints in words, or ``""`` when none wraps around."""
        if not self.any:
            return ""
        turning = ", ".join(
            f"{n} (period {p:g})"
            for n, p, wraps in zip(joint_names, self.periods, self.periodic, strict=True)
            if wraps
        )
        return (
            f"Turning full circles: {turning}. Their commands are compared and averaged the "
            "shorter way round; plans keep to the sighted turn, as the VCS is cut at its seam."
        )

    def wrap(self, q: ArrayLike) -> NDArray[np.float64]:
        """Commands with each periodic joint brought into its sighted turn."""
        arr = np.asarray(q, dtype=np.float64)
        if not self.any:
            return arr
        p = np.where(self.periodic, self.periods, 1.0)
        return np.where(self.periodic, self.low + np.mod(arr - self.low, p), arr)

    def difference(self, a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
        """``a - b`` per joint, the shorter way round for a periodic joint (in
        ``[-period / 2, period / 2)``)."""
        d = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
        if not self.any:
            return d
        p = np.where(self.periodic, self.periods, 1.0)
        return np.where(self.periodic, np.mod(d + p / 2, p) - p / 2, d)

    def around(self, q: ArrayLike, centre: ArrayLike) -> NDArray[np.float64]:
        """``q`` with each periodic joint moved by whole turns to lie within half a turn of
        ``centre`` (broadcast): commands that can be subtracted, averaged and interpolated
        as plain numbers near ``centre``."""
        c = np.asarray(centre, dtype=np.float64)
        return c + self.difference(q, c)

    def mean(self, weights: ArrayLike, q: ArrayLike) -> NDArray[np.float64]:
        """Per row, the weighted mean of ``q`` ``(n, k, n_joints)`` under ``weights``
        ``(n, k)`` summing to one, taken on the circle for a periodic joint (about the
        row's first command, which the rest lie within half a turn of when they are
        neighbours)."""
        w = np.asarray(weights, dtype=np.float64)
        arr = np.asarray(q, dtype=np.float64)
        if self.any and arr.shape[1] > 0:
            arr = self.around(arr, arr[:, :1, :])
        out = np.einsum("nk,nkj->nj", w, arr)
        return self.wrap(out)

    def straddles(self, q: ArrayLike) -> NDArray[np.bool_]:
        """Per row of ``q`` ``(n, k, n_joints)``, whether its commands lie on both sides of
        a periodic joint's seam (as numbers, more than half a turn apart)."""
        arr = np.asarray(q, dtype=np.float64)
        if not self.any or arr.shape[1] == 0:
            return np.zeros(len(arr), dtype=bool)
        apart = arr.max(axis=1) - arr.min(axis=1)
        return np.any(self.periodic & (apart > self.periods / 2), axis=1)

    def encode(self, q: ArrayLike) -> NDArray[np.float64]:
        """What a smooth function of the commands is fitted on: each joint's command, with a
        periodic joint's replaced by its cosine and sine (scaled to the period over ``2 pi``,
        so that small moves keep their length); ``(n, n_joints) -> (n, n_encoded)``."""
        arr = np.asarray(q, dtype=np.float64)
        if not self.any:
            return arr
        cols = [arr[:, ~self.periodic]]
        radius = self.periods[self.periodic] / (2 * np.pi)
        angle = arr[:, self.periodic] / radius
        cols += [radius * np.cos(angle), radius * np.sin(angle)]
        return np.concatenate(cols, axis=1)

    def decode(self, x: ArrayLike) -> NDArray[np.float64]:
        """The commands of :meth:`encode`'s columns, each periodic joint's angle read off its
        cosine and sine and brought into its sighted turn."""
        arr = np.asarray(x, dtype=np.float64)
        if not self.any:
            return arr
        n_turn = int(np.count_nonzero(self.periodic))
        n_plain = len(self.periods) - n_turn
        out = np.empty((len(arr), len(self.periods)))
        out[:, ~self.periodic] = arr[:, :n_plain]
        cos, sin = arr[:, n_plain : n_plain + n_turn], arr[:, n_plain + n_turn :]
        out[:, self.periodic] = np.arctan2(sin, cos) * self.periods[self.periodic] / (2 * np.pi)
        return self.wrap(out)
