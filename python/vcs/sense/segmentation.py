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
from vcs._validation import check_images
from vcs.errors import InputError, NotFittedError

__all__ = [
    "BackgroundSubtractor",
    "drop_speckle",
    "median_background",
    "segment",
    "segment_obstacle",
    "scene_background",
    "paint_out",
]

Method = Literal["median", "mog2"]


def _images(images: ArrayLike, name: str = "images") -> tuple[NDArray[np.uint8], bool]:
    """``(N, H, W, 3)`` or a single ``(H, W, 3)`` uint8 image as a stack; and which it was."""
    return check_images(images, name, single=True), np.ndim(images) == 3


def median_background(images: ArrayLike) -> NDArray[np.uint8]:
    """Per-pixel, per-channel median of a stack of images, ``(N, H, W, 3) -> (H, W, 3)``.

    Given pictures of the empty workspace this is their noise-reduced average; given the
    sightings themselves it is still the background wherever the robot covers a pixel in fewer
    than half of them (a robot's fixed base, covered always, counts as background then).
    """
    arr, _ = _images(images)
    # Counted per pixel in the core: numpy's median sorts along the stack's strided first
    # axis (1.4 s against 0.05 s on 4000 64 x 64 sightings), with the same rounding.
    return _core.median_u8(np.ascontiguousarray(arr))


def drop_speckle(masks: NDArray[np.bool_], min_area: int) -> NDArray[np.bool_]:
    """Drop the 8-connected foreground regions of fewer than ``min_area`` pixels.

    Not a morphological opening: an opening erases every structure thinner than its element,
    and a link or a pillar one or two pixels wide is exactly what a collision test must not
    lose. Isolated noise pixels are small regions; thin parts are long ones.
    """
    if min_area <= 1 or masks.size == 0:
        return masks
    # All masks labelled in one call, stacked into one tall picture with an empty row after
    # each: no region can reach across an empty row, so each is one mask's own. One call
    # instead of one per mask is 10x faster on 4000 sightings.
    # (In chunks, so that the labels, 4 bytes a pixel, stay small.)
    n, h, w = masks.shape
    out = np.empty_like(masks)
    for start in range(0, n, _SPECKLE_CHUNK):
        part = masks[start : start + _SPECKLE_CHUNK]
        tall = np.zeros((len(part), h + 1, w), np.uint8)
        tall[:, :h] = part
        _, labels, stats, _ = cv2.connectedComponentsWithStats(
            tall.reshape(-1, w), connectivity=8, ltype=cv2.CV_32S
        )
        keep = stats[:, cv2.CC_STAT_AREA] >= min_area
        keep[0] = False  # label 0 is the background
        kept = keep[np.asarray(labels, dtype=np.intp)]
        out[start : start + len(part)] = kept.reshape(len(part), h + 1, w)[:, :h]
    return out


#: Masks labelled per call of :func:`drop_speckle`.
_SPECKLE_CHUNK = 1024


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
    min_area : int
        Foreground regions of fewer pixels are speckle and dropped (1 keeps everything).
        Thin parts survive, unlike under a morphological opening.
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
        min_area: int = 4,
        var_threshold: float = 25.0,
    ) -> None:
        self.method = method
        self.threshold = threshold
        self.min_area = min_area
        self.var_threshold = var_threshold

    def fit(self, images: ArrayLike) -> BackgroundSubtractor:
        """Learn the background from ``images`` (``(N, H, W, 3)`` or ``(H, W, 3)``, uint8):
        pictures of the empty workspace or, lacking them, the sightings themselves."""
        if self.method not in ("median", "mog2"):
            raise InputError(f"method must be 'median' or 'mog2', got {self.method!r}")
        if not self.threshold >= 0 or int(self.min_area) < 1:
            raise InputError(
                f"need threshold >= 0 and min_area >= 1, got {self.threshold}, {self.min_area}"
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
            self.background_ = np.asarray(self._mog.getBackgroundImage(), dtype=np.uint8)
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
            fg = _core.foreground_u8(
                np.ascontiguousarray(arr),
                np.ascontiguousarray(self.background_, dtype=np.uint8),
                float(self.threshold),
            )
        else:
            fg = np.stack([self._mog.apply(img, learningRate=0) > 0 for img in arr])
        fg = drop_speckle(np.ascontiguousarray(fg), int(self.min_area))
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
    min_area: int = 4,
) -> NDArray[np.bool_]:
    """Robot silhouettes of sightings by background subtraction (paper, algorithm 2, step 1).

    Parameters
    ----------
    images : array_like of shape (N, H, W, 3), uint8
        The sightings of one camera.
    background : array_like of shape (M, H, W, 3) or (H, W, 3), uint8, optional
        Pictures of the empty workspace; default: the sightings themselves.
    method, threshold, min_area
        See :class:`BackgroundSubtractor`.

    Returns
    -------
    ndarray of shape (N, H, W), bool
    """
    sub = BackgroundSubtractor(method=method, threshold=threshold, min_area=min_area)
    sub.fit(images if background is None else background)
    return sub.transform(images)


def segment_obstacle(
    obstacle_images: ArrayLike,
    background: ArrayLike | BackgroundSubtractor,
    *,
    threshold: float = 40.0,
    min_area: int = 4,
) -> NDArray[np.bool_]:
    """Obstacle silhouette from pictures of the workspace with the obstacle (paper's ``I_o``).

    A robot that cannot be taken out of the scene may stand in the pictures: give several,
    with the robot moved between them, and the obstacle is what is foreground in every one.
    (The robot's fixed base is background already when the background is the sightings'
    median, and a moving link covers a pixel in one picture but not in all.)

    Parameters
    ----------
    obstacle_images : array_like of shape (H, W, 3) or (M, H, W, 3), uint8
        One picture with the obstacle and without the robot, or ``M`` pictures with the robot
        in different poses.
    background : array_like or BackgroundSubtractor
        The same background the robot was segmented against: a fitted subtractor, or pictures
        of the empty workspace (``(M, H, W, 3)`` or ``(H, W, 3)``).
    threshold, min_area
        Used only when ``background`` is images; see :class:`BackgroundSubtractor`.

    Returns
    -------
    ndarray of shape (H, W), bool
    """
    imgs, _ = _images(obstacle_images, "obstacle_images")
    if isinstance(background, BackgroundSubtractor):
        sub = background
    else:
        sub = BackgroundSubtractor(threshold=threshold, min_area=min_area).fit(background)
    # What stays in every picture, less its own speckle: the pictures' speckle differs, and
    # where their silhouettes only just meet (a JPEG's rim) a pixel or two can stay alone.
    stays = np.asarray(sub.transform(imgs).all(axis=0), dtype=bool)
    return drop_speckle(stays[None], int(sub.min_area))[0]


def scene_background(
    background: ArrayLike, obstacle_images: ArrayLike, obstacle_mask: ArrayLike
) -> NDArray[np.uint8]:
    """What the camera sees of the workspace with the obstacle but without the robot.

    While planning, the robot is what differs from this picture: where it passes over an
    obstacle the pixels change, so the overlap test still sees it. The picture is composed
    from the empty ``background`` with the obstacle's pixels taken from ``obstacle_images``
    (their median when several), so a robot standing in those pictures leaves no trace.

    Parameters
    ----------
    background : array_like of shape (H, W, 3), uint8
        The empty workspace.
    obstacle_images : array_like of shape (H, W, 3) or (M, H, W, 3), uint8
        The pictures the obstacle was segmented from.
    obstacle_mask : array_like of shape (H, W), bool
        Their obstacle silhouette (:func:`segment_obstacle`).

    Returns
    -------
    ndarray of shape (H, W, 3), uint8
    """
    bg, _ = _images(background, "background")
    imgs, _ = _images(obstacle_images, "obstacle_images")
    mask = np.asarray(obstacle_mask, dtype=bool)
    if imgs.shape[1:] != bg.shape[1:] or mask.shape != bg.shape[1:3]:
        raise InputError(
            f"background {bg.shape[1:]}, obstacle images {imgs.shape[1:]} and obstacle mask "
            f"{mask.shape} must share one image size"
        )
    out = bg[0].copy()
    out[mask] = median_background(imgs)[mask]
    return out


def paint_out(image: ArrayLike, mask: ArrayLike, background: ArrayLike) -> NDArray[np.uint8]:
    """``image`` with the pixels of ``mask`` replaced by ``background``'s: removes an obstacle
    from a picture of the robot before it is located among sightings taken without it."""
    img, single = _images(image, "image")
    bg, _ = _images(background, "background")
    m = np.asarray(mask, dtype=bool)
    if img.shape[1:] != bg.shape[1:] or m.shape != img.shape[1:3]:
        raise InputError(
            f"image {img.shape[1:]}, mask {m.shape} and background {bg.shape[1:]} must share "
            "one image size"
        )
    out = img.copy()
    out[:, m] = bg[0][m]
    return out[0] if single else out
