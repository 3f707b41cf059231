"""Input checks at the Python/Rust boundary.

Sample arrays are checked here before a kernel sees them, so that a bad argument produces an
:class:`~vcs.errors.InputError` that names the argument and what is wrong with it. Flattening
image stacks to rows is a view, not a copy, wherever the input is C-contiguous.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from vcs.errors import InputError

__all__ = ["check_choice", "check_number", "flatten_samples"]


def _check_dtype(arr: np.ndarray, name: str) -> None:
    if np.iscomplexobj(arr):
        raise InputError(f"{name}: complex data not supported (dtype {arr.dtype})")
    if not (np.issubdtype(arr.dtype, np.number) or arr.dtype == np.bool_):
        raise InputError(f"{name}: expected a real or uint8 array, got dtype {arr.dtype}")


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


def check_choice(name: str, value: object, choices: tuple[str, ...]) -> None:
    """Raise :class:`~vcs.errors.InputError` naming ``name`` unless ``value`` is one of
    ``choices``."""
    if value not in choices:
        listed = " or ".join(repr(c) for c in choices)
        raise InputError(f"{name} must be {listed}, got {value!r}")


def check_number(name: str, value: object, *, minimum: float, inclusive: bool = True) -> float:
    """``value`` as a float, or :class:`~vcs.errors.InputError` naming ``name`` unless it is
    a finite real number at least (``inclusive``) or above ``minimum``. Booleans and strings
    are refused rather than read as numbers."""
    real = isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )
    x = float(value) if real else math.nan  # type: ignore[arg-type]
    if not (math.isfinite(x) and (x >= minimum if inclusive else x > minimum)):
        bound = f"{'>=' if inclusive else '>'} {minimum:g}"
        raise InputError(f"{name} must be a finite number {bound}, got {value!r}")
    return x
