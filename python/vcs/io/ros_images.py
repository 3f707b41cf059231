"""ROS camera messages as the RGB pictures :class:`~vcs.io.sightings.Sightings` holds.

``sensor_msgs/Image`` carries raw pixels in a named encoding with ``step`` bytes per row (rows
may be padded); ``sensor_msgs/CompressedImage`` carries a JPEG or PNG file. Both become
``(H, W, 3)`` uint8 RGB, as :meth:`Sightings.from_folder` reads a picture file: grey pictures
get three equal channels and alpha is dropped. The functions take the messages' fields, not
rosbags' message objects, so they need no ROS library.
"""

from __future__ import annotations

import struct

import cv2
import numpy as np
from numpy.typing import NDArray

from vcs.errors import FileFormatError, InputError
from vcs.io.images import captured_stderr

__all__ = [
    "RAW_ENCODINGS",
    "compressed_image_size",
    "compressed_image_to_rgb",
    "decoding_bytes",
    "raw_image_to_rgb",
]

#: Bytes per pixel that decoding a picture may hold at its peak: the decoded BGR picture and
#: its RGB copy (6), and for JPEG the coefficients libjpeg keeps of a progressive file
#: (2 bytes for each of up to 4 components).
_PEAK_BYTES_PER_PIXEL = {"png": 6, "jpeg": 14}
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: JPEG start-of-frame markers (baseline, progressive, lossless, arithmetic), which carry the
#: picture's size; 0xC4, 0xC8 and 0xCC are other tables.
_JPEG_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}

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


def compressed_image_size(data: NDArray[np.uint8] | bytes) -> tuple[str, int, int] | None:
    """The codec and the ``(width, height)`` a PNG or JPEG file declares, read from its
    header (PNG's IHDR, JPEG's start-of-frame marker) without decoding it.

    A decoder allocates the declared size before it reads a pixel, so a file of a few
    kilobytes can declare a picture of gigabytes: this is what a reader checks first.

    Returns
    -------
    (codec, width, height) or None
        ``codec`` is ``"png"`` or ``"jpeg"``; None when ``data`` is neither, or its header
        is cut short or declares a zero size.
    """
    head = np.frombuffer(data, dtype=np.uint8)[: 1 << 16].tobytes()
    if head.startswith(_PNG_SIGNATURE) and head[12:16] == b"IHDR" and len(head) >= 24:
        width, height = struct.unpack_from(">II", head, 16)
        return ("png", width, height) if width and height else None
    if head.startswith(b"\xff\xd8"):
        return _jpeg_size(np.frombuffer(data, dtype=np.uint8))
    return None


def _jpeg_size(buf: NDArray[np.uint8]) -> tuple[str, int, int] | None:
    """Walk a JPEG's marker segments to its first start-of-frame."""
    pos = 2
    while pos + 4 <= buf.size:
        if buf[pos] != 0xFF:
            return None
        marker = int(buf[pos + 1])
        if marker == 0xFF:  # fill byte before a marker
            pos += 1
            continue
        if marker in (0x01, *range(0xD0, 0xD8)):  # markers without a length
            pos += 2
            continue
        if marker in (0xD9, 0xDA):  # end of image, or the scan: no frame header before it
            return None
        length = int(buf[pos + 2]) << 8 | int(buf[pos + 3])
        if marker in _JPEG_SOF:
            if pos + 9 > buf.size:
                return None
            height = int(buf[pos + 5]) << 8 | int(buf[pos + 6])
            width = int(buf[pos + 7]) << 8 | int(buf[pos + 8])
            return ("jpeg", width, height) if width and height else None
        pos += 2 + length
    return None


def decoding_bytes(codec: str, width: int, height: int) -> int:
    """The most bytes decoding a ``codec`` picture of ``width`` x ``height`` may hold."""
    return _PEAK_BYTES_PER_PIXEL[codec] * width * height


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
        None when the bytes do not decode, or are not a PNG or JPEG file: a damaged frame.
        Other files OpenCV reads are left undecoded, because only these two declare their
        size in a header read beforehand (:func:`compressed_image_size`), and no camera
        driver sends others.

    Raises
    ------
    InputError
        A depth picture (``compressedDepth``), which is not a picture of the robot's colours.
    FileFormatError
        OpenCV refused the picture outright (it declares more than 2^30 pixels, say): call
        :func:`compressed_image_size` first to refuse large ones before decoding.
    """
    if "compresseddepth" in fmt.replace(" ", "").lower():
        raise InputError(
            f"sensor_msgs/CompressedImage format {fmt!r} is a depth picture; "
            "give the colour or grey camera's topic"
        )
    buf = np.frombuffer(data, dtype=np.uint8)
    if compressed_image_size(buf) is None:
        return None
    try:
        # libpng prints what it dislikes to descriptor 2 ("libpng error: IDAT: CRC error"):
        # a damaged frame is skipped and counted, not a line beside vcs's own.
        with captured_stderr():
            decoded = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    except cv2.error as exc:
        reason = str(exc).strip().splitlines()[-1]
        raise FileFormatError(f"a {fmt!r} frame OpenCV refuses to decode ({reason})") from None
    if decoded is None:
        return None
    # OpenCV returns the channels in the order they were stored. image_transport stores colour
    # as bgr8 (its format then ends "compressed bgr8"); a publisher that says it stored rgb8
    # wrote them the other way round.
    _, said, stored = fmt.lower().rpartition("compressed")
    if said and stored.strip().startswith("rgb"):
        return np.ascontiguousarray(decoded)
    return np.asarray(cv2.cvtColor(decoded, cv2.COLOR_BGR2RGB), dtype=np.uint8)
