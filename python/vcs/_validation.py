"""Input checks at the Python/Rust boundary.

Sample arrays are checked here before a kernel sees them, so that a bad argument produces an
:class:`~vcs.errors.InputError` that names the argument and what is wrong with it. Flattening
image stacks to rows is a view, not a copy, wherever the input is C-contiguous.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs.errors import InputError

__all__ = ["check_choice", "check_images", "check_number", "check_q", "flatten_samples"]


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


def check_number(
    name: str,
    value: object,
    *,
    minimum: float,
    inclusive: bool = True,
    maximum: float = math.inf,
) -> float:
    """``value`` as a float, or :class:`~vcs.errors.InputError` naming ``name`` unless it is
    a finite real number at least (``inclusive``) or above ``minimum``, and at most
    ``maximum``. Booleans and strings are refused rather than read as numbers."""
    real = isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )
    try:
        x = float(value) if real else math.nan  # type: ignore[arg-type]
    except OverflowError:  # an integer past any float (10**400)
        x = math.inf
    if not (math.isfinite(x) and (x >= minimum if inclusive else x > minimum)):
        bound = f"{'>=' if inclusive else '>'} {minimum:g}"
        raise InputError(f"{name} must be a finite number {bound}, got {_shown(value)}")
    if x > maximum:
        raise InputError(f"{name} must be at most {maximum:g}, got {_shown(value)}")
    return x


def check_seed(name: str, value: object) -> int:
    """A random seed: an integer in [0, 2**63), what numpy, torch and the kernels all take,
    or :class:`~vcs.errors.InputError` naming ``name``."""
    if (
        isinstance(value, bool | np.bool_)
        or not isinstance(value, int | np.integer)
        or not 0 <= value < 2**63
    ):
        raise InputError(f"{name} must be an integer in [0, 2**63), got {_shown(value)}")
    return int(value)


def _shown(value: object) -> str:
    # An integer of thousands of digits is not worth printing whole.
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:20]}... ({len(text)} characters)"


def check_images(
    images: ArrayLike,
    name: str = "images",
    *,
    shape: tuple[int, ...] | None = None,
    single: bool = False,
    cameras: bool = False,
) -> NDArray[np.uint8]:
    """``images`` as a C-contiguous stack of uint8 RGB images, or :class:`InputError` naming
    ``name`` and what is wrong.

    Parameters
    ----------
    shape : (H, W, 3), optional
        The shape every image must have (the sightings', say).
    single : bool, default=False
        Also take one ``(H, W, 3)`` picture, returned as a stack of one.
    cameras : bool, default=False
        Also take ``(n, n_cameras, H, W, 3)``: one picture per camera per row.

    Returns
    -------
    ndarray of shape (n, H, W, 3) or (n, n_cameras, H, W, 3), uint8
    """
    arr = np.asarray(images)
    if arr.dtype != np.uint8:
        # No silent rescaling: a float image in [0, 1] and one in [0, 255] look the same.
        raise InputError(f"{name} must be uint8 RGB images, got dtype {arr.dtype}")
    if single and arr.ndim == 3:
        arr = arr[None]
    layouts = ["(N, H, W, 3)"] + (["(H, W, 3)"] if single else [])
    layouts += ["(N, n_cameras, H, W, 3)"] if cameras else []
    if arr.ndim == 5 and not cameras:
        raise InputError(
            f"{name}: sightings of several cameras {arr.shape} are not supported here; "
            "pass one camera's images (Sightings.view)"
        )
    if arr.ndim not in ((4, 5) if cameras else (4,)) or arr.shape[-1] != 3:
        raise InputError(f"{name} must have shape {' or '.join(layouts)}, got {arr.shape}")
    if 0 in arr.shape:
        raise InputError(f"{name} is empty (shape {arr.shape})")
    if shape is not None and arr.shape[-3:] != tuple(shape):
        raise InputError(
            f"{name} must be images of shape {tuple(shape)} like the sightings, got {arr.shape}"
        )
    return np.ascontiguousarray(arr)


def check_q(q: ArrayLike, n: int, n_joints: int | None = None) -> NDArray[np.float64]:
    try:
        arr = np.asarray(q, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"q cannot be read as a real array ({exc})") from exc
    if arr.ndim == 1 and n_joints is not None and arr.shape[0] == n_joints and n == 1:
        arr = arr[None]
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] != n:
        raise InputError(f"q must have one row per image, shape ({n}, n_joints); got {arr.shape}")
    if n_joints is not None and arr.shape[1] != n_joints:
        raise InputError(f"q has {arr.shape[1]} joints per row; the sightings have {n_joints}")
    if not np.isfinite(arr).all():
        row = int(np.argwhere(~np.isfinite(arr))[0, 0])
        raise InputError(f"q must be finite; row {row} is {arr[row].tolist()}")
    return np.ascontiguousarray(arr)
