"""What a JPEG did to a picture: its quality, and the colour it bled about the robot.

A JPEG keeps colour at half the resolution of brightness (4:2:0 chroma subsampling, what
ROS ``CompressedImage`` topics and most cameras' encoders use) and quantises it coarser still,
so the robot's colour spreads a pixel or two onto the floor about it. Background subtraction
compares every channel, so each silhouette grows by that rim (at quality 70 on the 2-link arm,
121 pixels become 158) and two rims, the robot's and an obstacle's, close a passage the
sightings saw open. Brightness keeps its full resolution: where the robot differs from the
floor in brightness, the brightness says how much of a rim pixel it covers.

A JPEG's blocks and ringing also add to every picture's difference from the sightings, which
were not compressed: the query's acceptance would read them as an unfamiliar pose. Once the
picture's quality is known (:func:`jpeg_quality`), the sightings it is compared with can be
compressed as it was (:func:`compress`), and only the pose is left to differ.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = ["chroma_sharpness", "compress", "drop_colour_bleed", "jpeg_quality"]

#: ITU-R BT.601 luma weights (RGB), JPEG's own.
LUMA = np.array([0.299, 0.587, 0.114], dtype=np.float32)
#: Chroma gradient, in grey levels summed over a picture's pixels, below which a picture has
#: too little colour at its edges to tell a bleed from none.
_FAINT_CHROMA = 200.0


#: The qualities :func:`jpeg_quality` tells apart, and the side of the central crop it reads
#: (a multiple of JPEG's 16-pixel colour blocks, so the crop keeps the picture's block grid).
_QUALITIES = range(12, 99)
_QUALITY_CROP = 128
#: A quality is the picture's when compressing it again there changes it less than this
#: share of what the qualities 3 to 8 below do (measured on the 2-link arm, noise 4, with and
#: without a 15% change of light before the compression: 0.0 to 0.37 at the picture's own
#: quality, 30 to 95; 0.83 to 0.86 for pictures never compressed).
_GHOST = 0.5


def compress(images: NDArray[np.uint8], quality: int) -> NDArray[np.uint8]:
    """RGB ``images`` ``(H, W, 3)`` or ``(N, H, W, 3)`` uint8 after a round trip through
    OpenCV's JPEG codec (libjpeg, 4:2:0) at ``quality``."""
    stack = images if images.ndim == 4 else images[None]
    out = np.empty_like(stack)
    for i, image in enumerate(stack):
        # The codec takes BGR: its chroma subsampling must see the real colours.
        ok, data = cv2.imencode(
            ".jpg", np.ascontiguousarray(image[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, quality]
        )
        if not ok:  # pragma: no cover - OpenCV encodes every uint8 RGB image
            raise RuntimeError("OpenCV could not JPEG-encode a picture")
        out[i] = np.asarray(cv2.imdecode(data, cv2.IMREAD_COLOR), dtype=np.uint8)[..., ::-1]
    return out if images.ndim == 4 else out[0]


def jpeg_quality(image: NDArray[np.uint8]) -> int | None:
    """The quality a picture ``(H, W, 3)`` was JPEG-compressed at, or None when it shows none.

    A JPEG compressed again at its own quality hardly changes: its coefficients are already
    on that quality's grid (the "JPEG ghost"), while one step lower moves every one. The
    quality is where compressing again changes the picture least, if markedly less than a
    few qualities lower do; read on the top-left crop of :data:`_QUALITY_CROP` pixels.
    """
    crop = np.ascontiguousarray(image[:_QUALITY_CROP, :_QUALITY_CROP])
    h, w = crop.shape[:2]
    crop = crop[: max(16, h - h % 16), : max(16, w - w % 16)]
    ref = crop.astype(np.int16)
    change = {
        q: float(np.abs(compress(crop, q).astype(np.int16) - ref).mean())
        for q in range(_QUALITIES.start - 8, _QUALITIES.stop)
    }
    best = min(_QUALITIES, key=change.__getitem__)
    below = float(np.median([change[q] for q in range(best - 8, best - 2)]))
    return best if change[best] < _GHOST * below else None


def chroma_sharpness(image: NDArray[np.uint8]) -> float:
    """How sharp a picture's colour edges are beside its brightness edges: the ratio of the
    two's Laplacian-to-gradient ratios (``(H, W, 3)`` uint8 RGB in). Edges drawn by one
    lens keep it steady from picture to picture, whatever the robot's pose; a JPEG's
    subsampled colour halves it (1.43 to 0.57 at quality 70 on the 2-link arm over a mottled
    floor, 0.97 to 0.39 over a plain one). NaN where the picture has too little colour to say.
    """
    ycc = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2YCrCb).astype(np.float32)
    ratios = []
    for channel in range(3):
        x = ycc[..., channel]
        lap = float(np.abs(cv2.Laplacian(x, cv2.CV_32F, ksize=1)).sum())
        gx = cv2.Sobel(x, cv2.CV_32F, 1, 0, ksize=3)
        gy = cv2.Sobel(x, cv2.CV_32F, 0, 1, ksize=3)
        grad = float(np.hypot(gx, gy).sum())
        if channel > 0 and grad < _FAINT_CHROMA * 8.0:  # Sobel's gain is 8
            return float("nan")
        ratios.append(lap / max(grad, 1e-6))
    return 0.5 * (ratios[1] + ratios[2]) / max(ratios[0], 1e-6)


def _shifted(a: NDArray[np.float32], dy: int, dx: int) -> NDArray[np.float32]:
    """``a`` (stacked on its first axis) moved ``dy, dx`` pixels, zero where nothing moved in:
    ``out[:, y, x] = a[:, y + dy, x + dx]``."""
    out = np.zeros_like(a)
    h, w = a.shape[1:3]
    out[:, max(-dy, 0) : h - max(dy, 0), max(-dx, 0) : w - max(dx, 0)] = a[
        :, max(dy, 0) : h - max(-dy, 0), max(dx, 0) : w - max(-dx, 0)
    ]
    return out


def drop_colour_bleed(
    masks: NDArray[np.bool_],
    images: NDArray[np.uint8],
    background: NDArray[np.uint8],
    threshold: float,
    reach: int = 2,
) -> NDArray[np.bool_]:
    """Foreground ``masks`` ``(N, H, W)`` of JPEG ``images`` ``(N, H, W, 3)`` against
    ``background`` ``(H, W, 3)`` (max-channel difference above ``threshold``), less the
    pixels only the bleed of a nearby colour made foreground.

    A foreground pixel is a bleed when, within ``reach`` pixels, a pixel differs from the
    background in brightness by at least ``threshold`` (the source: the robot's or an
    obstacle's own colour), the pixel's own brightness difference, read as the share of it
    that source colour covers, rebuilds a colour that is not foreground, and its colour
    difference points the way the source's does. A pixel foreground by its brightness alone
    is never dropped (its rebuilt colour differs at least as much), nor one far from any
    brightness edge, nor one of another hue than its neighbour (a second colour of the robot
    that differs from the floor only in hue): the silhouette shrinks only by what the
    brightness shows the colour could not have covered.
    """
    diff = images.astype(np.float32) - background.astype(np.float32)
    luma = diff @ LUMA
    # The strongest brightness difference within reach, and that pixel's colour difference.
    source, source_diff = luma.copy(), diff.copy()
    for dy in range(-reach, reach + 1):
        for dx in range(-reach, reach + 1):
            if dy == 0 and dx == 0:
                continue
            near = _shifted(luma, dy, dx)
            better = np.abs(near) > np.abs(source)
            source = np.where(better, near, source)
            source_diff = np.where(better[..., None], _shifted(diff, dy, dx), source_diff)
    strong = np.abs(source) >= threshold
    cover = np.clip(np.divide(luma, source, out=np.zeros_like(luma), where=strong), 0.0, 1.0)
    rebuilt_fg = np.abs(cover[..., None] * source_diff).max(axis=-1) > threshold
    hue, source_hue = diff - luma[..., None], source_diff - source[..., None]
    alike = (hue * source_hue).sum(axis=-1) >= 0.5 * np.linalg.norm(hue, axis=-1) * (
        np.linalg.norm(source_hue, axis=-1)
    )
    return np.asarray(masks & ~(strong & ~rebuilt_fg & alike), dtype=bool)
