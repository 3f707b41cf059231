"""Silhouettes as bitmasks: 64 pixels to a word, the form in which the Visual Roadmap's
overlap tests (Rust, :func:`vcs._core.overlap_any`) compare robot and obstacle."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs import _core
from vcs.errors import InputError

__all__ = ["dilate_masks", "erode_masks", "pack_masks", "unpack_masks"]


def _masks(masks: ArrayLike) -> NDArray[np.bool_]:
    m = np.asarray(masks)
    if m.ndim != 3:
        raise InputError(f"masks must have shape (N, H, W), got {m.shape}")
    if m.dtype == np.uint8:
        m = m != 0
    elif m.dtype != np.bool_:
        raise InputError(f"masks must be bool or uint8, got {m.dtype}")
    return np.ascontiguousarray(m)


def pack_masks(masks: ArrayLike) -> NDArray[np.uint64]:
    """Pack silhouettes into bitmasks, one row of 64-bit words per mask.

    Parameters
    ----------
    masks : array_like of shape (N, H, W), bool or uint8 (nonzero is True)

    Returns
    -------
    ndarray of shape (N, ceil(H * W / 64)), uint64
        Pixel ``p = row * W + col`` is bit ``p % 64`` (least significant first) of word
        ``p // 64``; the padding bits of the last word are zero.

    """
    # A bool array is one byte per pixel, 0 or 1: the core reads it as uint8 without a copy.
    return _core.pack_masks(_masks(masks).view(np.uint8))


def unpack_masks(bits: ArrayLike, shape: tuple[int, int]) -> NDArray[np.bool_]:
    """Inverse of :func:`pack_masks`: ``(N, n_words)`` uint64 to ``(N, H, W)`` bool."""
    b = np.asarray(bits)
    h, w = shape
    if b.dtype != np.uint64 or b.ndim != 2 or b.shape[1] * 64 < h * w:
        raise InputError(
            f"bits must be uint64 (N, >= {-(-(h * w) // 64)}), got {b.dtype} {b.shape}"
        )
    flat = np.unpackbits(
        np.ascontiguousarray(b).astype("<u8").view(np.uint8), axis=1, bitorder="little"
    )
    return flat[:, : h * w].reshape(len(b), h, w).astype(bool)


def dilate_masks(masks: ArrayLike, pixels: int = 1) -> NDArray[np.bool_]:
    """Each ``(H, W)`` mask of a stack ``(n, H, W)`` grown by ``pixels``: every pixel within
    ``pixels`` of it in chessboard distance (a square of side ``2 pixels + 1``), as the
    roadmap's margin grows obstacles."""
    m = np.asarray(masks, dtype=bool)
    if pixels <= 0:
        return m.copy()
    kernel = np.ones((2 * pixels + 1,) * 2, np.uint8)
    return np.stack([cv2.dilate(v.astype(np.uint8), kernel) > 0 for v in m])


def erode_masks(masks: ArrayLike, pixels: int = 1) -> NDArray[np.bool_]:
    """Each ``(H, W)`` mask of a stack ``(n, H, W)`` less the pixels within ``pixels`` of its
    edge (those with a chessboard neighbour outside; the image border is not an edge)."""
    m = np.asarray(masks, dtype=bool)
    kernel = np.ones((2 * pixels + 1,) * 2, np.uint8)
    return np.stack([cv2.erode(v.astype(np.uint8), kernel) > 0 for v in m])
