"""Joint via-points as CSV: one header row of joint names, one row of commands per point,
as a controller or a spreadsheet reads them."""

from __future__ import annotations

import io
import os
from collections.abc import Sequence
from pathlib import Path
from typing import BinaryIO

import numpy as np
from numpy.typing import ArrayLike

from vcs.errors import InputError
from vcs.io.atomic import atomic_write

__all__ = ["via_points_csv", "write_via_points"]


def via_points_csv(q: ArrayLike, joint_names: Sequence[str]) -> str:
    """The via-points ``q`` ``(n_points, n_joints)`` as CSV text, six decimals."""
    arr = np.asarray(q, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != len(joint_names):
        raise InputError(
            f"via-points must be (n_points, {len(joint_names)}) for joints "
            f"{list(joint_names)}, got {arr.shape}"
        )
    buf = io.StringIO()
    buf.write(",".join(joint_names) + "\n")
    np.savetxt(buf, arr, delimiter=",", fmt="%.6f")
    return buf.getvalue()


def write_via_points(
    path: str | os.PathLike[str], q: ArrayLike, joint_names: Sequence[str]
) -> Path:
    """Write :func:`via_points_csv` to ``path`` atomically."""
    text = via_points_csv(q, joint_names).encode("utf-8")

    def write(fh: BinaryIO) -> None:
        fh.write(text)

    return atomic_write(path, write)
