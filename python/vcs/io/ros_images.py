"""ROS camera messages as the RGB pictures :class:`~vcs.io.sightings.Sightings` holds.

``sensor_msgs/Image`` carries raw pixels in a named encoding with ``step`` bytes per row (rows
may be padded); ``sensor_msgs/CompressedImage`` carries a JPEG or PNG file. Both become
``(H, W, 3)`` uint8 RGB, as :meth:`Sightings.from_folder` reads a picture file: grey pictures
get three equal channels and alpha is dropped. The functions take the messages' fields, not
rosbags' message objects, so they need no ROS library.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from vcs.errors import InputError

__all__ = ["RAW_ENCODINGS", "raw_image_to_rgb", "compressed_image_to_rgb"]

#: Channels per pixel of each raw encoding read, and where R, G and B sit among them.
_CHANNELS: dict[str, tuple[int, tuple[int, int, int]]] = {
    "rgb8": (3, (0, 1, 2)),
    "bgr8": (3, (2, 1, 0)),
    "rgba8": (4, (0, 1, 2)),
    "bgra8": (4, (2, 1, 0)),
    "mono8": (1, (0, 0, 0)),
}

#: The ``sensor_msgs/Image`` encodings :func:`raw_image_to_rgb` reads.
RAW_ENCODINGS: tuple[str, ...] = tuple(_CHANNELS)


def raw_image_to_rgb(
    data: NDArray[np.uint8] | bytes, height: int, width: int, encoding: str, step: int
) -> NDArray[np.uint8] | None:
    """The pixels of a ``sensor_msgs/Image`` as an ``(height, width, 3)`` RGB array.

    Parameters
    ----------
    data : ndarray of uint8 or bytes
        The message's ``data``: ``height`` rows of ``step`` bytes each.
    height, width : int
        The picture's size in pixels.
    encoding : str
        One of :data:`RAW_ENCODINGS` (8 bits per channel, so ``is_bigendian`` does not matter).
    step : int
        Bytes per row, at least ``width`` times the bytes per pixel; the rest is padding.

    Returns
    -------
    ndarray of uint8, shape (height, width, 3), or None
        A new array (the message's buffer is not kept), or None when ``data`` is shorter
        than its fields say, or ``step`` too short for a row: a damaged frame.

    Raises
    ------
    InputError
        An encoding not in :data:`RAW_ENCODINGS`.
    """
    name = encoding.strip().lower()
    if name not in _CHANNELS:
        raise InputError(
            f"sensor_msgs/Image encoding {encoding!r} is not supported; "
            f"supported: {', '.join(RAW_ENCODINGS)}, or sensor_msgs/CompressedImage"
        )
    channels, rgb = _CHANNELS[name]
    buf = np.frombuffer(data, dtype=np.uint8)
    if height <= 0 or width <= 0 or step < width * channels or buf.size < height * step:
        return None
    rows = buf[: height * step].reshape(height, step)
    pixels = rows[:, : width * channels].reshape(height, width, channels)
    return np.ascontiguousarray(pixels[:, :, list(rgb)])


def compressed_image_to_rgb(data: NDArray[np.uint8] | bytes, fmt: str) -> NDArray[np.uint8] | None:
    """The picture of a ``sensor_msgs/CompressedImage`` as an ``(H, W, 3)`` RGB array.

    Parameters
    ----------
    data : ndarray of uint8 or bytes
        The message's ``data``: a JPEG, PNG (or other file OpenCV decodes).
    fmt : str
        The message's ``format``: ``"jpeg"``, ``"png"``, or image_transport's
        ``"<encoding>; <codec> compressed <stored encoding>"``.

    Returns
    -------
    ndarray of uint8, shape (H, W, 3), or None
        None when the bytes do not decode: a damaged frame.

    Raises
    ------
    InputError
        A depth picture (``compressedDepth``), which is not a picture of the robot's colours.
    """
    if "compresseddepth" in fmt.replace(" ", "").lower():
        raise InputError(
            f"sensor_msgs/CompressedImage format {fmt!r} is a depth picture; "
            "give the colour or grey camera's topic"
        )
    buf = np.frombuffer(data, dtype=np.uint8)
    if buf.size == 0:
        return None
    decoded = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    if decoded is None:
        return None
    # OpenCV returns the channels in the order they were stored. image_transport stores colour
    # as bgr8 (its format then ends "compressed bgr8"); a publisher that says it stored rgb8
    # wrote them the other way round.
    _, said, stored = fmt.lower().rpartition("compressed")
    if said and stored.strip().startswith("rgb"):
        return np.ascontiguousarray(decoded)
    return np.asarray(cv2.cvtColor(decoded, cv2.COLOR_BGR2RGB), dtype=np.uint8)
