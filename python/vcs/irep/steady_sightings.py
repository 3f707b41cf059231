"""Sightings taken by a real camera, brought back to one camera before discovery.

A robot babbling in front of a real camera is filmed under auto-exposure that never settles,
by a tripod people lean on, and now and then with someone's arm in view. Discovery measures
poses by image distance, so each of these reads as motion: a 10% drop of the light moves a
picture farther than a joint's whole range does. Before the features are made, every sighting
is brought back to the camera of the others:

1. **the light**: a gain per channel against the sightings' median picture, fit robustly on
   a sample of the lit pixels (the robot covers a minority of them, and the fit sets them
   aside);
2. **where the camera points**: where the still pixels (the floor the robot never covers and
   its fixed base) show texture, and undoing a few sightings' nudges lines those pixels up,
   each sighting is registered to the background
   (:class:`~vcs.sense.camera_model.CameraModel`);
3. **frames with something else in them**: a sighting with a region that lies outside what
   both its nearest sightings in the commands and its nearest in the pictures show there (a
   person's arm, on no other frame at that place), or that differs from the background where
   the robot never goes, is dropped and counted. Commands that leave out a joint the
   pictures show make the first neighbours disagree but not the second: such frames stay.

Sightings a simulator rendered (one light, one camera, nothing else in view) pass unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs._joints import joint_span
from vcs.sense.camera_model import CameraModel
from vcs.sense.features import preprocess_images
from vcs.sense.segmentation import BackgroundSubtractor, median_background
from vcs.space.graph import command_neighbours

__all__ = ["SteadiedSightings", "steady_sightings"]

#: A sighting's light is corrected only when some sighting's gain differs from the others'
#: by more than this: a simulator's renders (and a camera on manual exposure) are left as
#: they are, bit for bit.
_LIGHT_TOLERANCE = 0.01
#: Sightings tried for a nudge of the camera before all are registered, and the shift (px)
#: one of them must show.
_JITTER_PROBES = 24
_JITTER_SEEN = 0.25
#: ... and undoing it must bring the still pixels this much closer to the background
#: (a real nudge of a pixel on a mottled floor: to a fifth or less).
_JITTER_GAIN = 0.6
#: A sighting is unexplained by its commands when more than this share of its pixels lie
#: outside what its nearest sightings in the commands show there, by more than the noise and
#: this many grey levels. Rendered 2- and 3-link arms reach 1.0% at most (1500 sightings,
#: noise 5, JPEG 70); a forearm reaching in covers 2% to 8% of a 64 x 64 view.
_UNEXPLAINED_SHARE = 0.015
_UNEXPLAINED_LEVELS = 6.0
#: ... and more than twice that share outside what its nearest pictures show: a sparse set's
#: nearest pictures lie farther (a 3-DOF body from 600 sightings: 1.7% at most), a forearm's
#: nearest pictures do not hold it (3.3% to 7%, on 2- and 3-link arms).
_PICTURE_LIMIT = 2.0
#: The side, in pixels, at which pictures are compared with their neighbours.
_CHECK_SIDE = 64
#: Lit pixels sampled per sighting for its light (all of them below this): a gain fit
#: robustly on 2000 pixels is within 0.1% of one on all.
_LIGHT_PIXELS = 2048


@dataclass(frozen=True)
class SteadiedSightings:
    """Sightings brought back to one camera (:func:`steady_sightings`).

    Attributes
    ----------
    images : ndarray of shape (M, H, W, 3), uint8
        The kept sightings, corrected.
    kept : ndarray of shape (M,), int64
        Their indices among the sightings given.
    background : ndarray of shape (H, W, 3), uint8
        The empty workspace as the corrected sightings show it.
    gains : ndarray of shape (N, 3)
        The light found in each sighting given, per channel, against the others (1: as
        they are).
    shifts : ndarray of shape (N, 2)
        ``(dx, dy)`` pixels each sighting's camera pointed off the others' (0 where the
        still pixels show no nudge, or none was corrected).
    features : ndarray of shape (M, n_features), float32
        The kept sightings' image features (:func:`~vcs.sense.preprocess_images`), which
        discovery goes on with.
    dropped : dict of str to ndarray of int64
        The indices of the sightings set aside, by why.
    """

    images: NDArray[np.uint8]
    kept: NDArray[np.int64]
    background: NDArray[np.uint8]
    gains: NDArray[np.float64]
    shifts: NDArray[np.float64]
    features: NDArray[np.float32]
    dropped: dict[str, NDArray[np.int64]] = field(default_factory=dict)

    @property
    def n_dropped(self) -> int:
        """How many sightings were set aside."""
        return int(sum(len(v) for v in self.dropped.values()))

    @property
    def changed(self) -> bool:
        """Whether any sighting was corrected or set aside."""
        return (
            self.n_dropped > 0
            or bool(np.any(self.gains != 1.0))
            or bool(np.any(self.shifts != 0.0))
        )

    def summary(self) -> str:
        """One line: what was corrected and what was set aside."""
        n = len(self.gains)
        parts = []
        if np.any(self.gains != 1.0):
            lo, hi = float(self.gains.mean(axis=1).min()), float(self.gains.mean(axis=1).max())
            parts.append(f"light corrected (gains {lo:.2f} to {hi:.2f})")
        if np.any(self.shifts != 0.0):
            far = float(np.hypot(*self.shifts.T).max())
            parts.append(f"camera nudges corrected (up to {far:.1f} px)")
        for why, idx in self.dropped.items():
            parts.append(f"{len(idx)} dropped: {why}")
        if not parts:
            return f"{n} sightings, one camera: none corrected or dropped"
        return f"{n} sightings: " + "; ".join(parts)


def steady_sightings(
    images: ArrayLike,
    q: ArrayLike,
    *,
    background: ArrayLike | None = None,
    threshold: float = 40.0,
    min_area: int = 4,
    blur: float = 0.09,
    n_neighbors: int = 10,
) -> SteadiedSightings:
    """Bring sightings ``(N, H, W, 3)`` uint8 with their commands ``(N, n_joints)`` back to one
    camera, and set aside the frames that show something besides the robot.

    Parameters
    ----------
    images : array_like of shape (N, H, W, 3), uint8
    q : array_like of shape (N, n_joints)
    background : array_like of shape (H, W, 3) or (M, H, W, 3), uint8, optional
        The empty workspace; default the sightings' median.
    threshold, min_area : float, int
        The background subtraction's (:class:`~vcs.sense.BackgroundSubtractor`).
    blur : float
        The features' blur (:func:`~vcs.sense.preprocess_images`).
    n_neighbors : int
        Nearest sightings in the commands each one is compared with.
    """
    imgs = np.asarray(images)
    qa = np.asarray(q, dtype=np.float64)
    n = len(imgs)
    given_bg = None if background is None else median_background(background)
    bg = median_background(imgs) if given_bg is None else given_bg

    gains = _gains(imgs, bg)
    out = imgs
    if np.abs(gains / np.median(gains, axis=0) - 1.0).max() > _LIGHT_TOLERANCE:
        out = _relit(imgs, gains)
        bg = median_background(out) if given_bg is None else given_bg
    else:
        gains = np.ones_like(gains)

    shifts = np.zeros((n, 2))
    dropped: dict[str, NDArray[np.int64]] = {}
    sub = BackgroundSubtractor(threshold=threshold, min_area=min_area).fit(bg)
    camera = CameraModel.from_sightings(out, sub.transform(out), bg, threshold=threshold)
    if camera.registrable:
        out, shifts, moved = _registered(out, camera)
        if moved.size:
            dropped["the camera pointed elsewhere"] = moved
        if np.any(shifts != 0.0) and given_bg is None:
            bg = median_background(np.delete(out, moved, axis=0))
            sub = BackgroundSubtractor(threshold=threshold, min_area=min_area).fit(bg)

    keep = np.setdiff1d(np.arange(n), np.concatenate([np.zeros(0, np.int64), *dropped.values()]))
    # The features discovery compares, made once here and handed on (of the pictures as
    # given, not a copy, when none was set aside).
    kept_images = out if len(keep) == n else out[keep]
    features = preprocess_images(kept_images, blur)
    rows = np.arange(len(keep))
    found = _unexplained(kept_images, features, qa[keep], camera.noise_std, n_neighbors)
    if found.size:
        dropped["something besides the robot moves in them"] = keep[found]
        keep, rows = np.delete(keep, found), np.delete(rows, found)
    masks = sub.transform(out[keep])
    camera = CameraModel.from_sightings(out[keep], masks, bg, threshold=threshold)
    strays = _with_strays(out[keep], camera)
    if strays.size:
        dropped["something is in view where the robot never goes"] = keep[strays]
        keep, rows = np.delete(keep, strays), np.delete(rows, strays)
    return SteadiedSightings(
        features=features if len(rows) == len(features) else features[rows],
        images=np.ascontiguousarray(out[keep]),
        kept=keep.astype(np.int64),
        background=bg,
        gains=gains,
        shifts=shifts,
        dropped={k: v.astype(np.int64) for k, v in dropped.items()},
    )


def _gains(images: NDArray[np.uint8], background: NDArray[np.uint8]) -> NDArray[np.float64]:
    """Each picture's gain per channel against the background ``(N, 3)``, robustly: the
    median ratio over a sample of the lit pixels to start, then least squares on the pixels
    within three robust deviations (the robot's are not), three times."""
    h, w = background.shape[:2]
    flat = background.reshape(h * w, 3)
    lit = np.flatnonzero((flat > 16).all(axis=1))
    gains = np.ones((len(images), 3))
    if lit.size < 16:
        return gains
    take = lit
    if lit.size > _LIGHT_PIXELS:
        take = np.sort(np.random.default_rng(0).choice(lit, size=_LIGHT_PIXELS, replace=False))
    x = flat[take].astype(np.float32)[None]  # (1, P, 3)
    for lo in range(0, len(images), 512):
        y = images[lo : lo + 512].reshape(-1, h * w, 3)[:, take].astype(np.float32)
        g = np.median(y / x, axis=1)  # (B, 3)
        # Pictures under the background's own light (a simulator's) are done: most of their
        # pixels are the background's, exactly.
        steady = np.abs(g - 1.0).max() <= 0.5 * _LIGHT_TOLERANCE
        for _ in range(0 if steady else 3):
            r = y - g[:, None, :] * x
            med = np.median(r, axis=1, keepdims=True)
            spread = np.maximum(1.4826 * np.median(np.abs(r - med), axis=1, keepdims=True), 2.0)
            fit = (np.abs(r) <= 3.0 * spread).astype(np.float32)
            sxx = (fit * x * x).sum(axis=1)
            g = np.where(sxx > 0, (fit * x * y).sum(axis=1) / np.maximum(sxx, 1e-9), g)
        gains[lo : lo + 512] = np.clip(g, 0.05, 20.0)
    return gains


def _relit(images: NDArray[np.uint8], gains: NDArray[np.float64]) -> NDArray[np.uint8]:
    """The pictures under the sightings' typical light: each divided by its gain relative
    to the median one."""
    rel = (np.median(gains, axis=0)[None] / gains).astype(np.float32)
    out = np.empty_like(images)
    for i, (im, g) in enumerate(zip(images, rel, strict=True)):
        out[i] = np.clip(np.rint(im.astype(np.float32) * g), 0, 255).astype(np.uint8)
    return out


def _registered(
    images: NDArray[np.uint8], camera: CameraModel
) -> tuple[NDArray[np.uint8], NDArray[np.float64], NDArray[np.int64]]:
    """The pictures registered to the camera's background where a few of them show a nudge:
    the registered pictures, each one's shift, and those that moved beyond correction."""
    n = len(images)
    shifts = np.zeros((n, 2))
    probes = np.linspace(0, n - 1, min(n, _JITTER_PROBES)).astype(int)
    seen = [camera.correct(images[i]) for i in probes]
    nudged = [i for i, c in zip(probes, seen, strict=True) if np.hypot(*c.shift) >= _JITTER_SEEN]
    # A nudge is real when undoing it lines the still pixels up: something that moves on
    # pixels the silhouettes missed (a carried box's shadow) reads as one and explains nothing.
    lined_up = [
        _still_misfit(c.image, camera) <= _JITTER_GAIN * _still_misfit(images[i], camera)
        for i, c in zip(probes, seen, strict=True)
        if i in nudged
    ]
    if len(nudged) < 0.25 * len(probes) or np.mean(lined_up) < 0.75:
        return images, shifts, np.zeros(0, np.int64)
    out = images.copy()
    moved = []
    for i in range(n):
        corr = camera.correct(images[i])
        if corr.problem is not None and corr.moved > camera.max_shift:
            moved.append(i)
            continue
        out[i], shifts[i] = corr.image, corr.shift
    return out, shifts, np.asarray(moved, np.int64)


def _still_misfit(image: NDArray[np.uint8], camera: CameraModel) -> float:
    """RMS grey-level difference from the background over the still pixels."""
    diff = image.astype(np.float32) - camera.background.astype(np.float32)
    return float(np.sqrt(np.mean(diff[camera.still] ** 2)))


def _unexplained(
    images: NDArray[np.uint8],
    features: NDArray[np.float32],
    q: NDArray[np.float64],
    noise_std: float,
    k: int,
) -> NDArray[np.int64]:
    """The pictures with a region that none of the sightings of their nearest commands
    explains: each pixel is compared with the range the neighbours' pictures span there
    (grown by a pixel, for the pose between them, and by the noise); a frame whose pixels
    fall outside it over more than :data:`_UNEXPLAINED_SHARE` of the picture shows something
    the commands do not move (a person's arm). Compared at most :data:`_CHECK_SIDE` pixels a
    side, so that the pose step between neighbours is a pixel at any resolution."""
    n = len(images)
    if n < 2 * k + 2:
        return np.zeros(0, np.int64)
    h, w = images.shape[1:3]
    factor = max(1.0, max(h, w) / _CHECK_SIDE)
    size = (max(1, round(w / factor)), max(1, round(h / factor)))
    small = np.stack(
        [
            cv2.GaussianBlur(
                cv2.resize(im, size, interpolation=cv2.INTER_AREA).astype(np.float32), (0, 0), 1.0
            )
            for im in images
        ]
    )
    # Noise after the area average and the blur (a Gaussian of sigma 1 keeps 1 / (2 sqrt(pi))
    # of white noise's deviation), four deviations of it, and JPEG's ringing.
    margin = 4.0 * noise_std / (factor * 2.0 * np.sqrt(np.pi)) + _UNEXPLAINED_LEVELS
    # Unexplained by both the nearest commands and the nearest pictures: commands that do not
    # say everything the pictures show (a joint left out of q, or one the camera does not
    # see) leave the first unexplained and not the second; a forearm, on no other frame
    # there, leaves both.
    by_command = command_neighbours(features, q / joint_span(q), k).indices
    grow = np.ones((3, 3), np.uint8)
    limit = _UNEXPLAINED_SHARE * size[0] * size[1]

    def unexplained_pixels(i: int, near: NDArray[np.int64]) -> int:
        theirs = small[near]
        low = cv2.erode(theirs.min(axis=0), grow) - margin
        high = cv2.dilate(theirs.max(axis=0), grow) + margin
        outside = ((small[i] < low) | (small[i] > high)).any(axis=2).astype(np.uint8)
        # Slivers along a link's edge are the pose between neighbours; a body is wider.
        return int(cv2.morphologyEx(outside, cv2.MORPH_OPEN, grow).sum())

    suspects = np.array([i for i in range(n) if unexplained_pixels(i, by_command[i]) > limit])
    if suspects.size == 0:
        return np.zeros(0, np.int64)
    # The nearest pictures of the few suspects only, by brute force: discovery's one k-NN
    # search comes later, on the sightings kept.
    by_picture = _nearest_pictures(features, suspects, k)
    hits = [
        i
        for i, near in zip(suspects, by_picture, strict=True)
        if unexplained_pixels(int(i), near) > _PICTURE_LIMIT * limit
    ]
    return np.asarray(hits, np.int64)


def _nearest_pictures(
    features: NDArray[np.float32], rows: NDArray[np.int64], k: int
) -> NDArray[np.int64]:
    """The ``k`` nearest other sightings in the features of each of ``rows``."""
    f = features.astype(np.float64)
    norms = np.einsum("ij,ij->i", f, f)
    d = norms[rows, None] + norms[None, :] - 2.0 * (f[rows] @ f.T)
    d[np.arange(len(rows)), rows] = np.inf
    return np.argsort(d, axis=1, kind="stable")[:, :k]


def _with_strays(images: NDArray[np.uint8], camera: CameraModel) -> NDArray[np.int64]:
    """The pictures that differ from the background like foreground where the robot never
    goes (a person's arm reaching in, a box put down)."""
    limit = camera.stray_limit()
    hits = [i for i, im in enumerate(images) if camera.strays(im).sum() > limit]
    return np.asarray(hits, np.int64)
