"""Joint via-points as CSV: one header row of joint names, one row of commands per point,
as a controller or a spreadsheet reads them."""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Sequence
from pathlib import Path
from typing import BinaryIO

import numpy as np
from numpy.typing import ArrayLike

from vcs._names import spreadsheet_cell
from vcs.errors import InputError
from vcs.io.atomic import atomic_write

__all__ = ["via_points_csv", "write_via_points"]


def via_points_csv(q: ArrayLike, joint_names: Sequence[str]) -> str:
    """The via-points ``q`` ``(n_points, n_joints)`` as CSV text, six decimals.

    Parameters
    ----------
    q : array-like of shape (n_points, n_joints)
    joint_names : sequence of str
        The header, one name per joint.

    Returns
    -------
    str
        A header row, then one row of numbers per via-point.

    Raises
    ------
    InputError
        ``q`` is not ``(n_points, len(joint_names))``.

    Notes
    -----
    The header is written by the csv module, so a name holding a comma or a quote is quoted
    and stays one cell. Each name is spelled out as :func:`vcs._names.spreadsheet_cell` does:
    control characters and lone surrogates as backslash escapes (the header stays one line,
    and encodes as UTF-8), and a name a spreadsheet would run as a formula (starting with
    ``=``, ``+``, ``-`` or ``@``) behind a single quote, ``'=A1``. Only the names are changed:
    the commands stay plain numbers (``-0.500000`` is not quoted), so ``np.loadtxt(...,
    skiprows=1)`` reads them.
    """
    arr = np.asarray(q, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != len(joint_names):
        raise InputError(
            f"via-points must be (n_points, {len(joint_names)}) for joints "
            f"{list(joint_names)}, got {arr.shape}"
        )
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([spreadsheet_cell(j) for j in joint_names])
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
