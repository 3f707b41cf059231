"""Bytes and pictures written into a report folder atomically, so that the folder never holds
a half-written file, even if the run is killed while writing it."""

from __future__ import annotations

import os
from pathlib import Path
from typing import BinaryIO

import cv2
import numpy as np
from numpy.typing import NDArray

from vcs.errors import VcsError
from vcs.io.atomic import atomic_write

__all__ = ["write_bytes", "write_png"]


def write_bytes(path: Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns ``path``."""

    def write(fh: BinaryIO) -> None:
        fh.write(data)

    return atomic_write(path, write)


def write_png(path: str | os.PathLike[str], rgb: NDArray[np.uint8]) -> Path:
    """Write an RGB picture ``(H, W, 3)`` uint8 as a PNG atomically, creating its folder."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # OpenCV encodes BGR; the pipeline's images are RGB.
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    if not ok:
        raise VcsError(f"OpenCV could not encode a PNG of shape {rgb.shape}")
    return write_bytes(path, buf.tobytes())
