"""The robot along a planned path: a filmstrip of frames side by side (the paper's figure 7,
row 4, "path being executed") and an animated GIF."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import BinaryIO

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs._validation import check_images
from vcs.app.report.files import write_png
from vcs.errors import InputError
from vcs.io.atomic import atomic_write

__all__ = ["filmstrip", "animation"]

# Between frames and between cameras: thin enough not to waste space, wide enough to see where
# one picture ends when two neighbouring frames are nearly the same (they are, along a path).
_SEPARATOR_PX = 2
_SEPARATOR_VALUE = 255  # white: the simulated scenes have dark or grey backgrounds
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_FONT_SCALE = 0.4
_CAPTION_PAD_PX = 4

# GIF delays are stored in hundredths of a second; below 1/100 s the delay would round to 0,
# which viewers treat as "as fast as you can" or replace by 1/10 s.
_MAX_FPS = 100.0


def _check_frames(images: ArrayLike, name: str = "images") -> NDArray[np.uint8]:
    """``(n, H, W, 3)`` or ``(n, n_cameras, H, W, 3)`` uint8, returned as
    ``(n, n_cameras, H, W, 3)``."""
    arr = check_images(images, name, cameras=True)
    return arr[:, None] if arr.ndim == 4 else arr


def _check_scale(scale: int) -> int:
    if isinstance(scale, bool) or not isinstance(scale, int | np.integer) or scale < 1:
        raise InputError(f"scale must be an integer >= 1, got {scale!r}")
    return int(scale)


def _pick(n: int, max_frames: int) -> NDArray[np.intp]:
    """Up to ``max_frames`` indices into ``range(n)``, evenly spaced, first and last included.

    Rounding ``linspace`` keeps the gaps within one frame of each other; ``unique`` only matters
    when ``n < max_frames``, where every frame is taken.
    """
    k = min(n, max_frames)
    return np.unique(np.rint(np.linspace(0, n - 1, k)).astype(np.intp))


def _upscale(img: NDArray[np.uint8], scale: int) -> NDArray[np.uint8]:
    # Nearest neighbour, so that each sensor pixel stays a crisp square; the simulated cameras
    # are small and any smoothing would blur the silhouette the pipeline actually saw.
    if scale == 1:
        return img
    return np.repeat(np.repeat(img, scale, axis=0), scale, axis=1)


def _column(cams: NDArray[np.uint8], scale: int) -> NDArray[np.uint8]:
    """One instant: the cameras ``(n_cameras, H, W, 3)`` upscaled and stacked vertically."""
    n_cam, h, w, _ = cams.shape
    out = np.full(
        (n_cam * h * scale + (n_cam - 1) * _SEPARATOR_PX, w * scale, 3),
        _SEPARATOR_VALUE,
        dtype=np.uint8,
    )
    for c in range(n_cam):
        top = c * (h * scale + _SEPARATOR_PX)
        out[top : top + h * scale] = _upscale(cams[c], scale)
    return out


def _text_width(text: str) -> int:
    return int(cv2.getTextSize(text, _FONT, _FONT_SCALE, 1)[0][0])


def _fit_text(text: str, width: int) -> list[str]:
    """The caption's lines: its own (``"\n"``), each wrapped at spaces to the frame's width,
    a word too wide for it cut."""
    # Hershey fonts only draw ASCII; anything else would come out as '?' glyphs anyway, so say
    # so plainly, then keep the caption within its frame rather than let it run into the next.
    text = text.encode("ascii", "replace").decode("ascii")
    lines: list[str] = []
    for own in text.split("\n"):
        line = ""
        for word in own.split(" "):
            joined = f"{line} {word}" if line else word
            if line and _text_width(joined) > width - 2:
                lines.append(line)
                joined = word
            line = joined
            while line and _text_width(line) > width - 2:
                line = line[:-1]
        lines.append(line)
    return lines


def _line_height() -> int:
    (_, h), baseline = cv2.getTextSize("Ag", _FONT, _FONT_SCALE, 1)
    return h + baseline + 2


def filmstrip(
    images: ArrayLike,
    path: str | os.PathLike[str],
    *,
    max_frames: int = 10,
    scale: int = 2,
    captions: Sequence[str] | None = None,
) -> Path:
    """The robot along a planned path as one row of frames, written as a PNG.

    Up to ``max_frames`` evenly spaced frames are taken, always the first and the last, and
    tiled left to right with a thin white separator; with several cameras each frame is a
    column of the cameras, top to bottom. Pixels are enlarged by nearest neighbour.

    Parameters
    ----------
    images : ndarray of uint8, shape (n, H, W, 3) or (n, n_cameras, H, W, 3)
        RGB frames in the order of the path, for instance
        ``np.stack([scene.observe(q) for q in path.q])``.
    path : str or path-like
        PNG file to write (atomically); its folder is created.
    max_frames : int, default 10
        Most frames to show; at least 2 so that start and goal both appear.
    scale : int, default 2
        Integer enlargement of every pixel.
    captions : sequence of str, optional
        One caption per *input* frame (length ``n``), for instance the step index; those of the
        chosen frames are written in a white band under them. A ``"\n"`` starts a new line,
        and a line too wide for its frame is wrapped at spaces (a word too wide is cut). Only
        ASCII is drawn (OpenCV's fonts).

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    InputError
        ``images`` not uint8 of one of the two shapes, ``scale`` or ``max_frames`` out of range,
        or ``captions`` not one per frame.

    Notes
    -----
    The PNG is ``k * W * scale + (k - 1) * 2`` pixels wide for ``k`` chosen frames and
    ``n_cameras * H * scale + (n_cameras - 1) * 2`` high, plus the caption band if any.
    """
    frames = _check_frames(images)
    scale = _check_scale(scale)
    if isinstance(max_frames, bool) or not isinstance(max_frames, int | np.integer):
        raise InputError(f"max_frames must be an integer, got {max_frames!r}")
    if max_frames < 2:
        raise InputError(f"max_frames must be >= 2 (start and goal), got {max_frames}")
    n = len(frames)
    texts: list[str] = []
    if captions is not None:
        if isinstance(captions, str):
            raise InputError("captions must be a sequence of str, one per frame, not one str")
        texts = [str(c) for c in captions]
        if len(texts) != n:
            raise InputError(f"captions has {len(texts)} entries for {n} frames")
    chosen = _pick(n, int(max_frames))
    columns = [_column(frames[i], scale) for i in chosen]
    col_h, col_w, _ = columns[0].shape
    wrapped = [_fit_text(texts[i], col_w) for i in chosen] if any(texts) else []
    n_lines = max((len(w) for w in wrapped), default=0)
    band = n_lines * _line_height() + 2 * _CAPTION_PAD_PX if n_lines else 0
    strip = np.full(
        (col_h + band, len(chosen) * col_w + (len(chosen) - 1) * _SEPARATOR_PX, 3),
        _SEPARATOR_VALUE,
        dtype=np.uint8,
    )
    descent = cv2.getTextSize("g", _FONT, _FONT_SCALE, 1)[1]
    for slot, col in enumerate(columns):
        left = slot * (col_w + _SEPARATOR_PX)
        strip[:col_h, left : left + col_w] = col
        for k, line in enumerate(wrapped[slot] if band else []):
            baseline_y = col_h + _CAPTION_PAD_PX + (k + 1) * _line_height() - descent - 2
            cv2.putText(
                strip, line, (left + 1, baseline_y), _FONT, _FONT_SCALE, (0, 0, 0), 1, cv2.LINE_AA
            )
    return write_png(path, strip)


def animation(
    images: ArrayLike,
    path: str | os.PathLike[str],
    *,
    fps: float = 10,
    scale: int = 3,
) -> Path:
    """The robot along a planned path as an animated GIF that loops.

    Parameters
    ----------
    images : ndarray of uint8, shape (n, H, W, 3) or (n, n_cameras, H, W, 3)
        RGB frames in the order of the path; several cameras are stacked top to bottom with a
        thin white separator, as in :func:`filmstrip`.
    path : str or path-like
        GIF file to write (atomically); its folder is created.
    fps : float, default 10
        Frames per second, in ``(0, 100]``: GIF delays are whole hundredths of a second.
    scale : int, default 3
        Integer (nearest-neighbour) enlargement of every pixel.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    InputError
        ``images`` not uint8 of one of the two shapes, ``fps`` or ``scale`` out of range.

    Notes
    -----
    GIF holds at most 256 colours per frame, so each frame is quantised with its own adaptive
    palette (Pillow's default). Pillow merges consecutive identical frames into one that lasts
    as long as they did together, so a robot standing still costs no space and the timing is
    kept, but the file may hold fewer frames than ``n``. Many browsers show delays under
    2/100 s as 1/10 s, so ``fps`` above 50 may play slower than asked.
    """
    # Pillow comes with matplotlib; imported here so that importing vcs.app.report stays light.
    from PIL import Image

    frames = _check_frames(images)
    scale = _check_scale(scale)
    try:
        fps_f = float(fps)
    except (TypeError, ValueError):
        raise InputError(f"fps must be a number, got {fps!r}") from None
    if not (0.0 < fps_f <= _MAX_FPS):
        raise InputError(f"fps must be in (0, {_MAX_FPS:g}], got {fps!r}")
    pictures = [Image.fromarray(_column(f, scale)) for f in frames]
    duration = int(1000 / fps_f)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)

    def write(fh: BinaryIO) -> None:
        pictures[0].save(
            fh,
            format="GIF",
            save_all=True,
            append_images=pictures[1:],
            duration=duration,
            loop=0,
        )

    return atomic_write(path, write)
