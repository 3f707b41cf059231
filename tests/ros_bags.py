"""ROS bags written with rosbags' own writers, for the tests and ``benches/bag_read.py``.

``RosBag(folder, storage)`` collects camera frames and joint states, each with its header
stamp and the time the bag received it, and writes them in the bag's time order on ``close``
(as a recorder does), as a ROS 1 ``.bag`` (``storage="ros1"``) or a ROS 2 bag folder in
sqlite3 or mcap storage, compressed as rosbag2 and rosbag compress (``compression``), with
message types the bag defines itself (``msgdefs``), and for mcap with the CRCs rosbag2's
writer adds (:func:`add_mcap_crcs`; rosbags' writer leaves them zero).

The hostile pieces that tests/test_bag_hostile.py puts in bags are built here too, as bytes:
zstd frames that expand a thousandfold (:func:`zstd_zeros`), PNG and JPEG files declaring
sizes their bytes do not hold (:func:`png_declaring`, :func:`jpeg_declaring`).
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

STORAGES = ("ros1", "sqlite3", "mcap")
IMAGE_TOPIC = "/camera/image_raw"
JOINT_TOPIC = "/joint_states"
NS = 1_000_000_000


def encode(rgb: np.ndarray, encoding: str, rng: np.random.Generator) -> np.ndarray:
    """The pixels of ``rgb`` (or of a grey ``(H, W)`` picture for mono8) as ``encoding``
    lays them out; alpha is noise, which the reader must drop."""
    if encoding == "mono8":
        assert rgb.ndim == 2
        return rgb[:, :, None]
    alpha = rng.integers(0, 256, rgb.shape[:2] + (1,), dtype=np.uint8)
    return {
        "rgb8": rgb,
        "bgr8": rgb[:, :, ::-1],
        "rgba8": np.concatenate([rgb, alpha], axis=2),
        "bgra8": np.concatenate([rgb[:, :, ::-1], alpha], axis=2),
    }[encoding]


class RosBag:
    """A bag being written: add frames and joint states, then ``close()``."""

    def __init__(
        self,
        folder: Path,
        storage: str,
        name: str = "robot",
        *,
        compression: str | None = None,
        msgdefs: Mapping[str, str] | None = None,
        compressor: Callable[[bytes], bytes] | None = None,
    ) -> None:
        """``compression``: ``"bz2"`` or ``"lz4"`` chunks for ros1; ``"file"``, ``"message"``
        (zstd) or, for mcap, ``"storage"`` (zstd chunks) for ROS 2. ``msgdefs`` maps message
        types to the ``.msg`` text the bag declares for them instead of the standard one.
        ``compressor`` replaces the writer's chunk compressor (ros1, or mcap storage
        compression): how a test writes a chunk whose bytes expand to more than it says."""
        self.storage = storage
        self.path = folder / (f"{name}.bag" if storage == "ros1" else name)
        self.typestore = get_typestore(
            Stores.ROS1_NOETIC if storage == "ros1" else Stores.ROS2_HUMBLE
        )
        if msgdefs:
            custom: dict[str, Any] = {}
            for msgtype, text in msgdefs.items():
                custom.update(get_types_from_msg(text, msgtype))
            # the bag's own types replace the standard ones of the same name
            self.typestore = get_typestore(Stores.EMPTY)
            base = get_typestore(Stores.ROS1_NOETIC if storage == "ros1" else Stores.ROS2_HUMBLE)
            self.typestore.register({**base.fielddefs, **custom})
        self.compression = compression
        self.compressor = compressor
        self._messages: list[tuple[int, str, str, Any]] = []
        self._seq = 0

    def _header(self, stamp_ns: int) -> Any:
        types = self.typestore.types
        stamp = types["builtin_interfaces/msg/Time"](sec=stamp_ns // NS, nanosec=stamp_ns % NS)
        fields: dict[str, Any] = {"stamp": stamp, "frame_id": "camera"}
        if self.storage == "ros1":
            self._seq += 1
            fields["seq"] = self._seq
        return types["std_msgs/msg/Header"](**fields)

    def _add(self, bag_ns: int, topic: str, msgtype: str, **fields: Any) -> None:
        msg = self.typestore.types[msgtype](**fields)
        self._messages.append((bag_ns, topic, msgtype, msg))

    def message(self, bag_ns: int, topic: str, msgtype: str, **fields: Any) -> None:
        """A message of any type the bag knows (its own ``msgdefs`` included), as given."""
        self._add(bag_ns, topic, msgtype, **fields)

    def header(self, stamp_ns: int) -> Any:
        """A ``std_msgs/Header`` stamped ``stamp_ns``, as the other messages get."""
        return self._header(stamp_ns)

    def image(
        self,
        stamp_ns: int,
        picture: np.ndarray,
        *,
        encoding: str = "rgb8",
        pad: int = 0,
        bag_ns: int | None = None,
        topic: str = IMAGE_TOPIC,
        rng: np.random.Generator | None = None,
    ) -> None:
        """A ``sensor_msgs/Image`` of ``picture`` (RGB, or grey for mono8), each row padded
        with ``pad`` bytes of noise."""
        rng = rng or np.random.default_rng(0)
        pixels = encode(picture, encoding, rng)
        h, w, c = pixels.shape
        rows = pixels.reshape(h, w * c)
        if pad:
            rows = np.concatenate([rows, rng.integers(0, 256, (h, pad), dtype=np.uint8)], axis=1)
        self._add(
            stamp_ns if bag_ns is None else bag_ns,
            topic,
            "sensor_msgs/msg/Image",
            header=self._header(stamp_ns),
            height=h,
            width=w,
            encoding=encoding,
            is_bigendian=0,
            step=w * c + pad,
            data=np.ascontiguousarray(rows).reshape(-1),
        )

    def raw(self, stamp_ns: int, *, bag_ns: int | None = None, **fields: Any) -> None:
        """A ``sensor_msgs/Image`` with the fields as given (damaged ones, other encodings)."""
        self._add(
            stamp_ns if bag_ns is None else bag_ns,
            IMAGE_TOPIC,
            "sensor_msgs/msg/Image",
            header=self._header(stamp_ns),
            **fields,
        )

    def compressed(
        self,
        stamp_ns: int,
        rgb: np.ndarray,
        *,
        codec: str = "png",
        fmt: str | None = None,
        bag_ns: int | None = None,
        data: bytes | None = None,
    ) -> None:
        """A ``sensor_msgs/CompressedImage`` of ``rgb``, stored as bgr8 as image_transport
        stores colour; ``data`` replaces the encoded bytes."""
        if data is None:
            ok, buf = cv2.imencode(f".{codec}", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
            assert ok
            data = buf.tobytes()
        self._add(
            stamp_ns if bag_ns is None else bag_ns,
            IMAGE_TOPIC,
            "sensor_msgs/msg/CompressedImage",
            header=self._header(stamp_ns),
            format=codec if fmt is None else fmt,
            data=np.frombuffer(data, dtype=np.uint8),
        )

    def joint_state(
        self,
        stamp_ns: int,
        names: Sequence[str],
        positions: Sequence[float],
        *,
        bag_ns: int | None = None,
        topic: str = JOINT_TOPIC,
    ) -> None:
        """A ``sensor_msgs/JointState`` with positions only (velocity and effort empty)."""
        self._add(
            stamp_ns if bag_ns is None else bag_ns,
            topic,
            "sensor_msgs/msg/JointState",
            header=self._header(stamp_ns),
            name=list(names),
            position=np.array(positions, dtype=np.float64),  # a contiguous copy, as CDR needs
            velocity=np.zeros(0),
            effort=np.zeros(0),
        )

    def close(self) -> Path:
        """Write every message, in the order the bag received them; returns the bag's path."""
        if self.storage == "ros1":
            writer: Any = Ros1Writer(self.path)
            serialize = self.typestore.serialize_ros1
            if self.compression:
                writer.set_compression(Ros1Writer.CompressionFormat[self.compression.upper()])
        else:
            plugin = StoragePlugin.SQLITE3 if self.storage == "sqlite3" else StoragePlugin.MCAP
            writer = Ros2Writer(self.path, version=9, storage_plugin=plugin)
            serialize = self.typestore.serialize_cdr
            if self.compression:
                mode = CompressionMode[self.compression.upper()]
                writer.set_compression(mode, CompressionFormat.ZSTD)
        connections: dict[tuple[str, str], Any] = {}
        with writer:
            if self.compressor is not None:  # rosbags' writers keep it as an attribute
                (writer if self.storage == "ros1" else writer.storage).compressor = self.compressor
            for bag_ns, topic, msgtype, msg in sorted(self._messages, key=lambda m: m[0]):
                if (topic, msgtype) not in connections:
                    connections[topic, msgtype] = writer.add_connection(
                        topic, msgtype, typestore=self.typestore
                    )
                writer.write(connections[topic, msgtype], bag_ns, serialize(msg, msgtype))
        return self.path


# -- hostile pieces --------------------------------------------------------------------------

#: The most bytes one zstd block may regenerate (RFC 8878, Block_Maximum_Size).
ZSTD_BLOCK = 1 << 17


def zstd_raw(data: bytes) -> bytes:
    """``data`` as one zstd frame of raw (stored) blocks, with its content size declared."""
    blocks = [data[i : i + ZSTD_BLOCK] for i in range(0, len(data), ZSTD_BLOCK)] or [b""]
    out = bytearray(struct.pack("<IB", 0xFD2FB528, 0xE0) + struct.pack("<Q", len(data)))
    for k, block in enumerate(blocks):
        last = k == len(blocks) - 1
        out += (len(block) << 3 | int(last)).to_bytes(3, "little") + block
    return bytes(out)


def zstd_zeros(n_bytes: int, *, declare: bool = False) -> bytes:
    """A zstd frame of ``n_bytes`` zeros in RLE blocks: 4 bytes for every 128 KiB, so 33 KB
    expand to 1 GiB. ``declare`` writes the content size in the frame header (most writers
    do); without it a reader learns the size only by decompressing."""
    # single-segment frames declare their size; otherwise a 128 KiB window (log 17)
    header = struct.pack("<IB", 0xFD2FB528, 0xE0) + struct.pack("<Q", n_bytes)
    if not declare:
        header = struct.pack("<IBB", 0xFD2FB528, 0x00, (17 - 10) << 3)
    full, rest = divmod(n_bytes, ZSTD_BLOCK)
    sizes = [ZSTD_BLOCK] * full + ([rest] if rest or not full else [])
    blocks = bytearray()
    for k, size in enumerate(sizes):
        last = k == len(sizes) - 1
        blocks += (size << 3 | 1 << 1 | int(last)).to_bytes(3, "little") + b"\0"
    return header + bytes(blocks)


def png_declaring(width: int, height: int, rows: int | None = None) -> bytes:
    """A 1-bit grey PNG of ``width`` x ``height`` black pixels, holding the first ``rows`` of
    them (default all): decoded as colour it takes 24 times its raw size, a thousand times
    its compressed size."""

    def chunk(kind: bytes, body: bytes) -> bytes:
        crc = zlib.crc32(kind + body)
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", crc)

    ihdr = struct.pack(">IIBBBBB", width, height, 1, 0, 0, 0, 0)
    row = bytes(1 + (width + 7) // 8)  # the filter byte, then the row's bits
    compressor = zlib.compressobj(9)
    n_rows = height if rows is None else rows
    idat = b"".join(compressor.compress(row) for _ in range(n_rows)) + compressor.flush()
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat) + chunk(b"IEND", b"")


def jpeg_declaring(width: int, height: int) -> bytes:
    """A small real JPEG whose frame header (SOF0) is rewritten to declare ``width`` x
    ``height``."""
    ok, buf = cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))
    assert ok
    data = bytearray(buf.tobytes())
    sof = data.index(b"\xff\xc0")
    data[sof + 5 : sof + 9] = struct.pack(">HH", height, width)
    return bytes(data)


def add_mcap_crcs(path: Path) -> None:
    """Fill in the CRCs of an mcap file as rosbag2's mcap writer does (rosbags' leaves them
    zero): each chunk's CRC of its records, the data section's and the summary's."""
    data = bytearray(path.read_bytes())
    pos = 8
    while data[pos] != 0x0F:  # up to the Data End record
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        if data[pos] == 0x06:  # a chunk: start, end, uncompressed size, CRC, compression, ...
            body = pos + 9
            (size,) = struct.unpack_from("<Q", data, body + 16)
            (name_len,) = struct.unpack_from("<I", data, body + 28)
            (csize,) = struct.unpack_from("<Q", data, body + 32 + name_len)
            start = body + 40 + name_len
            compression = bytes(data[body + 32 : body + 32 + name_len]).decode()
            raw = bytes(data[start : start + csize])
            if compression == "zstd":
                from backports import zstd

                raw = zstd.decompress(raw)
            assert len(raw) == size
            struct.pack_into("<I", data, body + 24, zlib.crc32(raw))
        pos += 9 + length
    struct.pack_into("<I", data, pos + 9, zlib.crc32(data[:pos]))
    (summary_start,) = struct.unpack_from("<Q", data, len(data) - 37 + 9)
    footer_crc = len(data) - 12
    struct.pack_into("<I", data, footer_crc, zlib.crc32(data[summary_start:footer_crc]))
    path.write_bytes(bytes(data))
