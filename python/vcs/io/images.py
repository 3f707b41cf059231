"""Reading one picture from a file that may come from anyone (sightings folders, the obstacle,
start and goal pictures of ``vcs plan``).

``cv2.imread`` prints a warning line of its own for a missing file and lets libpng print
``libpng error: ...`` for a damaged one, and a few bytes of PNG can declare a picture of a
billion pixels. Here the file is read by :func:`vcs.io.untrusted.open_regular`, its declared
size is checked against the memory budget before decoding (PNG, JPEG and BMP headers; other
formats are bounded by OpenCV's own pixel limit), and the decoder's stderr is captured into
the :class:`~vcs.errors.FileFormatError` instead of the terminal.
"""

from __future__ import annotations

import os
import struct
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from vcs.errors import FileFormatError
from vcs.io.untrusted import memory_budget, open_regular

__all__ = ["read_image"]

# A picture file beyond this is not a sighting (a 64x64 PNG is a few kB).
_MAX_FILE_BYTES = 1 << 28


def _declared_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) as a PNG, JPEG or BMP header declares them; None for other formats."""
    if data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) >= 24:
        return struct.unpack(">II", data[16:24])
    if data[:2] == b"BM" and len(data) >= 26:
        w, h = struct.unpack("<ii", data[18:26])
        return abs(w), abs(h)
    if data[:2] == b"\xff\xd8":
        pos = 2
        while pos + 9 <= len(data) and data[pos] == 0xFF:
            marker = data[pos + 1]
            length = struct.unpack(">H", data[pos + 2 : pos + 4])[0]
            if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
                h, w = struct.unpack(">HH", data[pos + 5 : pos + 9])
                return w, h
            pos += 2 + length
    return None


@contextmanager
def captured_stderr() -> Iterator[list[str]]:
    """The process's stderr (file descriptor 2, where C libraries print) goes to a
    temporary file inside; what was printed is appended to the yielded list.

    Descriptor 2 is shared by every thread, so a line another thread prints while a picture
    decodes lands here too; decoding takes milliseconds, and the alternative, libpng's lines
    in the user's terminal, is what this module exists to avoid.
    """
    lines: list[str] = []
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no usable descriptor 2 (a GUI or service host)
        yield lines
        return
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            lines.extend(sink.read(4096).decode("utf-8", "replace").split("\n"))


def read_image(path: str | os.PathLike[str]) -> NDArray[np.uint8]:
    """One picture as ``(H, W, 3)`` RGB uint8 (any format OpenCV decodes; grey and alpha
    are converted).

    Raises
    ------
    FileNotFoundError
        ``path`` does not exist.
    FileFormatError
        ``path`` is a folder or not a regular file, empty, larger than a picture should be,
        declares more pixels than memory allows, or cannot be decoded (the decoder's own
        message is included).
    """
    import cv2

    path = Path(path)
    kind = "picture"
    with open_regular(path, kind) as fh:
        data = fh.read(_MAX_FILE_BYTES + 1)
    if not data:
        raise FileFormatError(f"{path}: empty file, not a {kind}")
    if len(data) > _MAX_FILE_BYTES:
        raise FileFormatError(f"{path}: more than {_MAX_FILE_BYTES} bytes, not a {kind}")
    size = _declared_size(data)
    if size is not None and 3 * size[0] * size[1] > memory_budget():
        raise FileFormatError(
            f"{path}: declares a {size[0]}x{size[1]} {kind}, more pixels than memory allows"
        )
    with captured_stderr() as printed:
        bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None or bgr.ndim != 3 or bgr.shape[2] != 3:
        said = "; ".join(line.strip() for line in printed if line.strip())
        raise FileFormatError(
            f"{path}: cannot be decoded as a {kind}" + (f" ({said})" if said else "")
        )
    return np.ascontiguousarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), dtype=np.uint8)
