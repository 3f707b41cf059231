"""ROS bags written with rosbags' own writers, for the tests and ``benches/bag_read.py``.

``RosBag(folder, storage)`` collects camera frames and joint states, each with its header
stamp and the time the bag received it, and writes them in the bag's time order on ``close``
(as a recorder does), as a ROS 1 ``.bag`` (``storage="ros1"``) or a ROS 2 bag folder in
sqlite3 or mcap storage.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore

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

    def __init__(self, folder: Path, storage: str, name: str = "robot") -> None:
        self.storage = storage
        self.path = folder / (f"{name}.bag" if storage == "ros1" else name)
        self.typestore = get_typestore(
            Stores.ROS1_NOETIC if storage == "ros1" else Stores.ROS2_HUMBLE
        )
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
        else:
            plugin = StoragePlugin.SQLITE3 if self.storage == "sqlite3" else StoragePlugin.MCAP
            writer = Ros2Writer(self.path, version=9, storage_plugin=plugin)
            serialize = self.typestore.serialize_cdr
        connections: dict[tuple[str, str], Any] = {}
        with writer:
            for bag_ns, topic, msgtype, msg in sorted(self._messages, key=lambda m: m[0]):
                if (topic, msgtype) not in connections:
                    connections[topic, msgtype] = writer.add_connection(
                        topic, msgtype, typestore=self.typestore
                    )
                writer.write(connections[topic, msgtype], bag_ns, serialize(msg, msgtype))
        return self.path
