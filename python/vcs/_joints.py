"""How far each joint moves over a set of commands: the one scale by which commands of
joints in different units (metres, radians) are compared, interpolated or reported."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["joint_span"]


def joint_span(q: ArrayLike) -> NDArray[np.float64]:
    """The range each joint spans over the commands ``q`` ``(n, n_joints)``, with 1 for a
    joint that never moves, so that dividing by it is always safe."""
    arr = np.asarray(q, dtype=np.float64)
    span = arr.max(axis=0) - arr.min(axis=0)
    return np.where(span > 0, span, 1.0)
