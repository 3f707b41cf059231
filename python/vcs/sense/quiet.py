"""The floor's sensor noise taken out of a picture before it becomes features.

A picture's features blur the whole frame, so the noise of every floor pixel the blur reaches
lands beside the robot's: on the built-in 3-link arm at 64 x 64, sensor noise of 5 grey levels
in the sightings and the pictures left the third joint located to 9.6% of its range, where
clean pictures locate it to 0.8%; the third link's pictures change less than the floor's noise
under the blur. The floor is known (the empty workspace), so a pixel the floor explains within
its noise is the floor: set to the background, it carries no noise into the features, and
what noise is left is the robot's own pixels' (:func:`quiet_floor`). With the floor quieted the
same arm's joints are located to 0.27 / 0.51 / 0.83%.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = ["QUIET_SIGMAS", "quiet_floor"]

#: How far from the floor, in robust standard deviations of the picture's own floor after a
#: 1-px blur, a pixel of any channel must stand to be something there: 4 leaves 2 floor
#: pixels in 10000 under white noise at the three channels' maximum.
QUIET_SIGMAS = 4.0
#: Below this threshold (grey levels) a floor pixel already is the background, and the
#: picture is left as it is: a simulator's pictures are exactly their renders.
_LEAST_THRESHOLD = 0.5
#: Median absolute deviation to standard deviation, for Gaussian noise.
_MAD_TO_STD = 1.4826
#: The share of the floor's own pixels a kept pixel stands beyond, where the floor is known:
#: a JPEG's noise is quantised into a narrow middle and long tails (at quality 70 over
#: noise 5, a threshold from the spread alone kept 8.5% of the floor).
_FLOOR_QUANTILE = 0.999


def quiet_floor(
    images: NDArray[np.uint8],
    background: NDArray[np.uint8],
    still: NDArray[np.bool_] | None = None,
) -> tuple[NDArray[np.uint8], NDArray[np.bool_] | None]:
    """``images`` ``(N, H, W, 3)`` with the pixels the ``background`` explains within their
    noise set to the background, and the pixels kept, ``(N, H, W)`` (``None`` where no image
    was changed).

    A pixel is kept where, blurred by 1 px, some channel stands :data:`QUIET_SIGMAS` robust
    standard deviations from the floor blurred alike, and around such pixels (one pixel on,
    where a link's edge covers part of a pixel). The deviation is read on each picture's own
    blurred difference from the floor, over the ``still`` pixels (those no pose covers; all
    pixels where not given, the robot a minority of them): a JPEG's noise comes in blocks the
    blur does not thin as it thins white noise (at quality 70 over noise 5, a threshold from
    the pixel-to-pixel noise kept 21% of the floor noisy). The images are expected in the
    background's light and camera (:meth:`~vcs.sense.camera_model.CameraModel.correct`).
    """
    # Blurred alike, so that a textured floor is the floor, not something there.
    floor = cv2.GaussianBlur(background.astype(np.float32), (0, 0), 1.0)
    ring = np.ones((3, 3), np.uint8)
    out: NDArray[np.uint8] | None = None
    kept = np.ones(images.shape[:3], bool)
    for i, image in enumerate(images):
        diff = cv2.GaussianBlur(image.astype(np.float32), (0, 0), 1.0) - floor
        threshold = _threshold(diff, still)
        if threshold < _LEAST_THRESHOLD:
            continue
        there = (np.abs(diff).max(axis=2) > threshold).astype(np.uint8)
        kept[i] = cv2.dilate(there, ring).astype(bool)
        if out is None:
            out = images.copy()
        out[i][~kept[i]] = background[~kept[i]]
    return (images, None) if out is None else (out, kept)


def _threshold(diff: NDArray[np.float32], still: NDArray[np.bool_] | None) -> float:
    """How far from the floor (grey levels, any channel, blurred) a pixel of one picture's
    difference ``diff`` ``(H, W, 3)`` stands to be something there (0: leave the picture as
    it is): :data:`QUIET_SIGMAS`
    robust standard deviations of the floor's pixels, and where the ``still`` pixels are
    known (so only floor is sampled) and noisy, past all but :data:`_FLOOR_QUANTILE` of
    them."""
    known = still is not None and bool(still.any())
    sample = (diff[still] if known else diff).reshape(-1, 3)
    centre = np.median(sample, axis=0)
    spread = np.median(np.abs(sample - centre), axis=0)
    threshold = QUIET_SIGMAS * _MAD_TO_STD * float(spread.max())
    # A floor lit otherwise than the background (sightings taken as given under drifting
    # light) is not the background within its noise anywhere: left alone, not quieted in
    # patches (which turned a 20% drift's 1.9% error into 18.7%).
    if float(np.abs(centre).max()) > threshold / 2:
        return 0.0
    # A floor without noise (a render, a JPEG of one: its blocks flat) is left alone; the
    # quantile only lifts the threshold over a noisy floor's tails.
    if known and threshold >= _LEAST_THRESHOLD:
        threshold = max(threshold, float(np.quantile(np.abs(sample).max(axis=1), _FLOOR_QUANTILE)))
    return threshold
