"""Seeing the robot and the obstacle: background subtraction and silhouette bitmasks.

Algorithm 2, step 1 of the paper: the robot is the foreground of each sighting against the
background of the empty workspace, and the obstacle is the foreground of one picture of the
workspace with the obstacle and without the robot, against the same background. The
silhouettes are then packed into bitmasks, the form in which the Rust core counts the pixels a
robot silhouette shares with an obstacle's (the Visual Collision Theorem test of step 2).
"""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs import _core
from vcs.errors import InputError, NotFittedError

__all__ = [
    "BackgroundSubtractor",
    "median_background",
    "segment",
    "segment_obstacle",
    "pack_masks",
    "unpack_masks",
]

Method = Literal["median", "mog2"]


def _images(images: ArrayLike, name: str = "images") -> tuple[NDArray[np.uint8], bool]:
    """Validate ``(N, H, W, 3)`` or a single ``(H, W, 3)`` uint8 image; report which it was."""
    arr = np.asarray(images)
    if arr.dtype != np.uint8:
        raise InputError(f"{name} must be uint8, got {arr.dtype}")
    single = arr.ndim == 3
    if single:
        arr = arr[None]
    if arr.ndim != 4 or arr.shape[-1] != 3 or arr.shape[0] == 0:
        raise InputError(f"{name} must have shape (N, H, W, 3) or (H, W, 3), got {arr.shape}")
    return arr, single


def median_background(images: ArrayLike) -> NDArray[np.uint8]:
    """Per-pixel, per-channel median of a stack of images, ``(N, H, W, 3) -> (H, W, 3)``.

    Given pictures of the empty workspace this is their noise-reduced average; given the
    sightings themselves it is still the background wherever the robot covers a pixel in fewer
    than half of them (a robot's fixed base, covered always, counts as background then).
    """
    arr, _ = _images(images)
    return np.rint(np.median(arr, axis=0)).astype(np.uint8)


def _open(masks: NDArray[np.bool_], size: int) -> NDArray[np.bool_]:
    if size <= 1:
        return masks
    kernel = np.ones((size, size), np.uint8)
    out = np.empty_like(masks)
    for i, m in enumerate(masks.view(np.uint8)):
        out[i] = cv2.morphologyEx(m, cv2.MORPH_OPEN, kernel).astype(bool)
    return out


class BackgroundSubtractor:
    """Foreground silhouettes by comparison with a model of the empty workspace.

    Parameters
    ----------
    method : {"median", "mog2"}
        ``"median"``: the background is the per-pixel median of the images given to
        :meth:`fit`, and a pixel is foreground when some colour channel differs from it by more
        than ``threshold``. ``"mog2"``: OpenCV's adaptive Gaussian-mixture model
        (``cv2.createBackgroundSubtractorMOG2``) learns from the images given to :meth:`fit`
        and is then applied without further learning.
    threshold : float
        Grey levels of difference above which a pixel is foreground (``"median"`` only).
    opening : int
        Side of the square structuring element of the morphological opening that removes
        speckle (1 turns it off).
    var_threshold : float
        MOG2's squared Mahalanobis distance threshold (``"mog2"`` only).

    Attributes
    ----------
    background_ : ndarray of shape (H, W, 3), uint8
        The background image after :meth:`fit`.
    """

    def __init__(
        self,
        *,
        method: Method = "median",
        threshold: float = 40.0,
        opening: int = 3,
        var_threshold: float = 25.0,
    ) -> None:
        self.method = method
        self.threshold = threshold
        self.opening = opening
        self.var_threshold = var_threshold

    def fit(self, images: ArrayLike) -> BackgroundSubtractor:
        """Learn the background from ``images`` (``(N, H, W, 3)`` or ``(H, W, 3)``, uint8):
        pictures of the empty workspace or, lacking them, the sightings themselves."""
        if self.method not in ("median", "mog2"):
            raise InputError(f"method must be 'median' or 'mog2', got {self.method!r}")
        if not self.threshold >= 0 or int(self.opening) < 1:
            raise InputError(
                f"need threshold >= 0 and opening >= 1, got {self.threshold}, {self.opening}"
            )
        arr, _ = _images(images)
        if self.method == "median":
            self.background_ = median_background(arr)
            self._mog = None
        else:
            self._mog = cv2.createBackgroundSubtractorMOG2(
                history=max(len(arr), 1),
                varThreshold=float(self.var_threshold),
                detectShadows=False,
            )
            for img in arr:
                self._mog.apply(img, learningRate=-1)
            self.background_ = self._mog.getBackgroundImage()
        return self

    def transform(self, images: ArrayLike) -> NDArray[np.bool_]:
        """Foreground masks of ``images``: ``(N, H, W, 3) -> (N, H, W)`` bool, or one
        ``(H, W, 3)`` image to one ``(H, W)`` mask.

        Raises
        ------
        NotFittedError
            Before :meth:`fit`.
        InputError
            Images of another size than the background.
        """
        if not hasattr(self, "background_"):
            raise NotFittedError("BackgroundSubtractor.transform called before fit")
        arr, single = _images(images)
        if arr.shape[1:] != self.background_.shape:
            raise InputError(
                f"images are {arr.shape[1:]}, the background is {self.background_.shape}"
            )
        if self._mog is None:
            # Max over channels of |I - B|: a robot part differs from the floor in its hue, not
            # necessarily in its brightness.
            diff = np.abs(arr.astype(np.int16) - self.background_.astype(np.int16)).max(axis=-1)
            fg = diff > self.threshold
        else:
            fg = np.stack([self._mog.apply(img, learningRate=0) > 0 for img in arr])
        fg = _open(np.ascontiguousarray(fg), int(self.opening))
        return fg[0] if single else fg

    def fit_transform(self, images: ArrayLike) -> NDArray[np.bool_]:
        """:meth:`fit` then :meth:`transform` on the same images (background = their median)."""
        return self.fit(images).transform(images)


def segment(
    images: ArrayLike,
    background: ArrayLike | None = None,
    *,
    method: Method = "median",
    threshold: float = 40.0,
    opening: int = 3,
) -> NDArray[np.bool_]:
    """Robot silhouettes of sightings by background subtraction (paper, algorithm 2, step 1).

    Parameters
    ----------
    images : array_like of shape (N, H, W, 3), uint8
        The sightings of one camera.
    background : array_like of shape (M, H, W, 3) or (H, W, 3), uint8, optional
        Pictures of the empty workspace; default: the sightings themselves.
    method, threshold, opening
        See :class:`BackgroundSubtractor`.

    Returns
    -------
    ndarray of shape (N, H, W), bool
    """
    sub = BackgroundSubtractor(method=method, threshold=threshold, opening=opening)
    sub.fit(images if background is None else background)
    return sub.transform(images)


def segment_obstacle(
    obstacle_image: ArrayLike,
    background: ArrayLike | BackgroundSubtractor,
    *,
    threshold: float = 40.0,
    opening: int = 3,
) -> NDArray[np.bool_]:
    """Obstacle silhouette from a picture of the workspace with the obstacle and no robot.

    Parameters
    ----------
    obstacle_image : array_like of shape (H, W, 3), uint8
        The paper's ``I_o``.
    background : array_like or BackgroundSubtractor
        The same background the robot was segmented against: a fitted subtractor, or pictures
        of the empty workspace (``(M, H, W, 3)`` or ``(H, W, 3)``).
    threshold, opening
        Used only when ``background`` is images; see :class:`BackgroundSubtractor`.

    Returns
    -------
    ndarray of shape (H, W), bool
    """
    img = np.asarray(obstacle_image)
    if img.ndim != 3:
        raise InputError(f"obstacle_image must have shape (H, W, 3), got {img.shape}")
    if isinstance(background, BackgroundSubtractor):
        sub = background
    else:
        sub = BackgroundSubtractor(threshold=threshold, opening=opening).fit(background)
    return sub.transform(img)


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
