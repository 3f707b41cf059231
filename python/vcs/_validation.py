"""Input checks at the Python/Rust boundary.

Every public function funnels its arrays through these helpers before a kernel sees them, so
that a bad argument produces an :class:`~vcs.errors.InputError` that names the argument and
what is wrong with it. The helpers copy only when they must (another dtype, a non-contiguous
view); a C-contiguous float32 array goes through untouched.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs.errors import InputError

__all__ = ["as_samples", "check_finite", "flatten_samples"]


def _check_dtype(arr: np.ndarray, name: str) -> None:
    if np.iscomplexobj(arr):
        raise InputError(f"{name}: complex data not supported (dtype {arr.dtype})")
    if not (np.issubdtype(arr.dtype, np.number) or arr.dtype == np.bool_):
        raise InputError(f"{name}: expected a real or uint8 array, got dtype {arr.dtype}")


def check_finite(arr: np.ndarray, name: str) -> None:
    """Raise InputError if a floating-point array holds NaN or infinity."""
    if np.issubdtype(arr.dtype, np.floating) and not np.isfinite(arr).all():
        n_bad = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        raise InputError(f"{name} contains NaN or infinity ({n_bad} non-finite values)")


def flatten_samples(X: ArrayLike, name: str = "X") -> tuple[np.ndarray, tuple[int, ...]]:
    """View samples as rows: (N, D) stays, (N, H, W) and (N, H, W, C) images are flattened.

    Returns
    -------
    rows : ndarray of shape (n_samples, n_features)
        The samples, in their own dtype (no copy where the input is C-contiguous).
    sample_shape : tuple of int
        The shape of one sample, ``(D,)`` or ``(H, W[, C])``.
    """
    arr = np.asarray(X)
    _check_dtype(arr, name)
    if arr.ndim < 2 or arr.ndim > 4:
        raise InputError(
            f"{name} must be (n_samples, n_features) or an image stack (n, H, W[, C]); "
            f"got an array of ndim {arr.ndim} and shape {arr.shape}"
        )
    if arr.shape[0] == 0 or arr[0].size == 0:
        raise InputError(f"{name} is empty (shape {arr.shape})")
    sample_shape = tuple(int(s) for s in arr.shape[1:])
    return arr.reshape(arr.shape[0], -1), sample_shape


def as_samples(
    X: ArrayLike,
    name: str = "X",
    *,
    min_samples: int = 1,
    why: str = "",
    dtype: Any = np.float32,
) -> tuple[NDArray[Any], tuple[int, ...]]:
    """Validate samples and return them as a C-contiguous (N, D) array of ``dtype``.

    Parameters
    ----------
    X : array-like of shape (n_samples, n_features) or (n_samples, H, W[, C])
        Real-valued or uint8 samples.
    name : str
        Argument name used in error messages.
    min_samples : int
        Fewest samples accepted.
    why : str
        What needs ``min_samples`` samples, for the message (e.g. ``"n_neighbors + 1"``).

    Raises
    ------
    InputError
        Wrong ndim or dtype, empty input, NaN/inf values, or too few samples.
    """
    rows, sample_shape = flatten_samples(X, name)
    check_finite(rows, name)
    n = rows.shape[0]
    if n < min_samples:
        reason = f" ({why})" if why else ""
        raise InputError(
            f"{name} has n_samples = {n}; at least {min_samples} samples are needed{reason}"
        )
    out = np.ascontiguousarray(rows, dtype=dtype)
    return out, sample_shape
