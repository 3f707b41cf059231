"""ROS bags in: a camera topic's frames, each paired with the joint state nearest in time
(:mod:`vcs.io.bag_sightings` makes :class:`~vcs.io.sightings.Sightings` of them).

Reads ROS 1 ``.bag`` files and ROS 2 bags (sqlite3 or mcap storage: the bag's folder, or its
single ``.db3`` or ``.mcap`` file) with the `rosbags <https://pypi.org/project/rosbags/>`_
library, which needs no ROS installation. It is imported only when a bag is read, and comes
with ``pip install 'visual-cspace[ros]'``.

The bag is read twice, one topic at a time: first the joint states, which are small, then the
frames, each paired as it is read. Only the paired frames are kept, so a long recording never
has to fit in memory, only the sightings taken from it.

A bag may come from anyone (issue 37), so before rosbags parses a byte the reader checks what
rosbags does not (the second half of this file):

* every file of the bag is a regular file (a FIFO would block, ``/dev/zero`` never ends) and
  starts with the magic of the format its name says;
* what a compressed bag expands to is bounded before it is expanded: each compressed message,
  each mcap or ROS 1 chunk (against what it declares and a share of :func:`memory_budget`),
  each file-compressed storage file (against the free space of the folder it is expanded in);
* an mcap file's data-section and summary CRCs, where its writer filled them in (rosbags
  checks the chunks' own CRCs, not these);
* the message types a bag defines for itself have the fields the reader takes, with their
  types, so that a bag cannot turn ``msg.header`` into an ``AttributeError``;
* a picture's declared size (PNG header, JPEG frame header) before it is decoded.

Whatever rosbags still raises on a damaged file becomes a :class:`~vcs.errors.FileFormatError`
naming the bag. Where the format has no checksum (ROS 1, sqlite3) a flipped byte that still
parses cannot be told from a recording; the frames then read are the bag's.
"""

from __future__ import annotations

import bz2
import contextlib
import functools
import math
import os
import shutil
import struct
import tempfile
import zlib
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path, PurePath
from typing import TYPE_CHECKING, Any, BinaryIO, NamedTuple

import numpy as np
from numpy.typing import NDArray

from vcs._progress import progress_bar
from vcs._validation import check_number
from vcs.errors import FileFormatError, InputError, MissingDependencyError, VcsError
from vcs.io.ros_images import (
    compressed_image_size,
    compressed_image_to_rgb,
    decoding_bytes,
    raw_image_to_rgb,
)
from vcs.io.untrusted import memory_budget, open_regular, read_capped

if TYPE_CHECKING:
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import Connection

__all__ = ["BagFrames", "BagReport", "read_bag_frames"]

_IMAGE = "sensor_msgs/msg/Image"
_COMPRESSED = "sensor_msgs/msg/CompressedImage"
_JOINT_STATE = "sensor_msgs/msg/JointState"
_NS = 1_000_000_000
#: Header stamps count seconds in 32 bits, so no two lie further apart than this: a larger
#: max_lag means nothing, and 1e300 would overflow the nanoseconds.
_MAX_LAG = float(2**32)
#: The most pixels a frame may have: eight times the largest robot camera's (16 Mpx).
#: Beyond it a frame is a decompression bomb whatever the memory, and OpenCV refuses
#: 2**30 anyway.
_MAX_PIXELS = 1 << 27
#: The most bytes one message may expand to: a frame of _MAX_PIXELS in rgba8, and room for
#: its header.
_MAX_MESSAGE = 4 * _MAX_PIXELS + (1 << 20)


@dataclass(frozen=True)
class BagReport:
    """What became of a bag's frames and joint states (:func:`read_bag`).

    Every frame is counted once: ``frames == paired + dropped + skipped``.

    Attributes
    ----------
    frames : int
        Messages on the image topic.
    paired : int
        Frames kept as sightings, each with the joint state nearest in time.
    dropped : int
        Frames with no joint state within ``max_lag``: the robot's pose then is not known.
    skipped : int
        Frames within the lag whose data did not decode (truncated or corrupt).
    joint_states : int
        Joint-state messages that gave a position for every selected joint.
    joint_states_skipped : int
        Joint-state messages left out: a selected joint missing, a position count that differs
        from the name count, or a position that is not finite.
    bag_time_used : int
        Messages (of either topic) whose header stamp was zero, timed by the bag instead.
    max_lag : float
        The largest time, in seconds, between a frame and its joint state.
    """

    image_topic: str
    joint_topic: str
    frames: int
    paired: int
    dropped: int
    skipped: int
    joint_states: int
    joint_states_skipped: int
    bag_time_used: int
    max_lag: float

    def summary(self) -> str:
        """One line for a person: the counts above, zeros left out after the first three."""
        text = (
            f"{self.frames} frames on {self.image_topic}: {self.paired} paired with "
            f"{self.joint_topic} within {self.max_lag:.3g} s, {self.dropped} dropped "
            "(no joint state that near)"
        )
        if self.skipped:
            text += f", {self.skipped} skipped (undecodable)"
        if self.joint_states_skipped:
            text += (
                f"; {self.joint_states_skipped} of "
                f"{self.joint_states + self.joint_states_skipped} joint states left out"
            )
        if self.bag_time_used:
            text += f"; {self.bag_time_used} messages without header stamps timed by the bag"
        return text


class BagFrames(NamedTuple):
    """What :func:`read_bag_frames` reads from a bag: the paired frames and joint states, and
    the report of how they were paired. :func:`vcs.io.read_bag` and
    :meth:`vcs.io.Sightings.from_bag` make :class:`~vcs.io.Sightings` of them; this module
    stays below the sightings so that each can build on it."""

    frames: NDArray[np.uint8]
    q: NDArray[np.float64]
    camera_name: str
    joint_names: tuple[str, ...]
    report: BagReport


def read_bag_frames(
    path: str | os.PathLike[str],
    image_topic: str,
    joint_topic: str,
    *,
    joints: Sequence[str] | None = None,
    max_lag: float | None = None,
    camera_name: str | None = None,
    progress: bool = False,
) -> BagFrames:
    """The frames of a ROS bag: each frame of ``image_topic`` with the joint state of
    ``joint_topic`` nearest to it in time.

    Parameters
    ----------
    path : path-like
        A ROS 1 ``.bag`` file, or a ROS 2 bag: its folder (with ``metadata.yaml``) or its
        single ``.db3`` or ``.mcap`` file.
    image_topic : str
        A topic of ``sensor_msgs/Image`` (encodings in :data:`vcs.io.ros_images.RAW_ENCODINGS`,
        rows may be padded) or ``sensor_msgs/CompressedImage`` (JPEG, PNG).
    joint_topic : str
        A topic of ``sensor_msgs/JointState``.
    joints : sequence of str, optional
        The joints to take, by name, in the order given: they are the columns of ``q``, found
        in each message by its ``name`` field, whatever order that message lists them in.
        Default: every joint of the first message with a position per name, in its order.
    max_lag : float, optional
        The most seconds a frame may lie from its joint state; farther frames are dropped.
        Default: the median time between consecutive joint states. A steady stream then has
        a joint state within half that of every frame, even with jitter of up to half a period,
        so nothing is dropped but the frames in a gap of more than two periods, where the
        robot's pose is older than the stream ever gives it.
    camera_name : str, optional
        Name of the camera in the sightings; default ``image_topic``.
    progress : bool, default=False
        Show a progress bar over the frames.

    Returns
    -------
    BagFrames
        ``(frames, q, camera_name, joint_names, report)``: ``(N, H, W, 3)`` RGB uint8 frames
        (grey pictures get three equal channels, alpha is dropped) in the bag's order,
        ``q`` of shape ``(N, len(joints))``, and the :class:`BagReport`.

    Raises
    ------
    InputError
        No such file or topic (the message lists the bag's topics), a topic of another
        message type, a joint no message names (the message lists those named), an
        unsupported encoding, frames of different sizes, or no frame paired.
    FileFormatError
        Not a ROS bag, or a damaged one.
    MissingDependencyError
        rosbags is not installed.

    Notes
    -----
    Times are the messages' header stamps, which say when the picture was taken and the
    joints measured; the time a message reached the recorder comes later, by a delay that
    differs between the topics. A message whose header stamp is zero (a publisher that does not
    set it) is timed by the bag instead, and counted in ``report.bag_time_used``.
    Of two joint states equally near a frame, the earlier is taken.
    """
    anyreader = _import_anyreader()
    bag = Path(path)
    if not bag.exists() and not bag.is_symlink():
        raise InputError(f"{bag} does not exist")
    if image_topic == joint_topic:
        raise InputError(f"the image topic and the joint topic are both {image_topic!r}")
    try:
        wanted = _check_joints(joints)
        lag = None if max_lag is None else _check_lag(max_lag)
        budget = _Budget(memory_budget())
        with _opened(bag, anyreader, budget) as source:
            reader = source.reader
            images = _connections(reader, bag, image_topic, (_IMAGE, _COMPRESSED))
            joint_connections = _connections(reader, bag, joint_topic, (_JOINT_STATE,))
            _check_types(reader, images + joint_connections)
            joint_states = _read_joint_states(source, joint_connections, wanted)
            if lag is None:
                lag = joint_states.median_period(joint_topic)
            return _read_frames(
                source,
                images,
                joint_states,
                lag,
                camera_name if camera_name is not None else image_topic,
                progress,
                (image_topic, joint_topic),
            )
    except (InputError, FileFormatError) as exc:
        if str(bag) in str(exc):
            raise
        raise type(exc)(f"{bag}: {exc}") from None


def _check_lag(max_lag: float) -> float:
    lag = check_number("max_lag", max_lag, minimum=0.0)
    if lag > _MAX_LAG:
        raise InputError(
            f"max_lag must be at most {_MAX_LAG:.0f} s (2^32 s: the span of ROS time), "
            f"got {max_lag!r}"
        )
    return lag


# -- the joint states ------------------------------------------------------------------------


@dataclass
class _JointStates:
    """The usable joint states of a topic, sorted by time."""

    times: NDArray[np.int64]  # nanoseconds, ascending; equal times keep the bag's order
    positions: NDArray[np.float64]  # (n, n_joints), row i measured at times[i]
    names: tuple[str, ...]
    skipped: int
    bag_time_used: int

    def median_period(self, topic: str) -> float:
        distinct = np.unique(self.times)
        if len(distinct) < 2:
            raise InputError(
                f"{topic} has joint states at one time only, so no period to pair frames "
                "within; give max_lag"
            )
        return float(np.median(np.diff(distinct))) / _NS

    def nearest(self, t: int) -> int:
        """Row of the joint state nearest ``t``: the earlier of two equally near, and the first
        in the bag of several at one time."""
        i = int(np.searchsorted(self.times, t))
        if i == len(self.times) or (i > 0 and t - self.times[i - 1] <= self.times[i] - t):
            i = int(np.searchsorted(self.times, self.times[i - 1]))
        return i


def _read_joint_states(
    source: _Source, connections: list[Connection], joints: tuple[str, ...] | None
) -> _JointStates:
    times: list[int] = []
    rows: list[NDArray[np.float64]] = []
    named: dict[str, None] = {}  # every name seen, in order, for the error message
    columns: dict[tuple[str, ...], NDArray[np.intp] | None] = {}  # per name order seen
    skipped = bag_time_used = 0
    topic = connections[0].topic
    for msg, bag_ns in source.messages(connections):
        names = tuple(str(n) for n in msg.name)
        position = np.asarray(msg.position, dtype=np.float64)
        named.update(dict.fromkeys(names))
        well_formed = len(position) == len(names) > 0 and len(set(names)) == len(names)
        if well_formed and joints is None:
            joints = names
        cols = _columns(columns, names, joints) if well_formed and joints else None
        if cols is None or not np.all(np.isfinite(position[cols])):
            skipped += 1
            continue
        t, by_bag = _time(msg, bag_ns)
        bag_time_used += by_bag
        times.append(t)
        rows.append(position[cols])
    if joints is not None and (missing := [j for j in joints if j not in named]):
        raise InputError(
            f"no joint state on {topic} names {', '.join(missing)}; "
            f"the joints named there: {', '.join(named) or 'none'}"
        )
    if not rows:
        wanted = f" a position for each of {', '.join(joints)}" if joints else " a position"
        raise InputError(f"no joint state on {topic} gives{wanted}")
    assert joints is not None  # set by the first usable message
    order = np.argsort(np.asarray(times, dtype=np.int64), kind="stable")
    return _JointStates(
        np.asarray(times, dtype=np.int64)[order],
        np.stack(rows)[order],
        joints,
        skipped,
        bag_time_used,
    )


def _columns(
    cache: dict[tuple[str, ...], NDArray[np.intp] | None],
    names: tuple[str, ...],
    joints: tuple[str, ...],
) -> NDArray[np.intp] | None:
    """Where each of ``joints`` sits in a message naming ``names``, None if one is absent;
    worked out once per name order, since a topic's publishers keep theirs."""
    if names not in cache:
        index = {name: i for i, name in enumerate(names)}
        found = all(j in index for j in joints)
        cache[names] = np.array([index[j] for j in joints], dtype=np.intp) if found else None
    return cache[names]


# -- the frames ------------------------------------------------------------------------------


def _read_frames(
    source: _Source,
    connections: list[Connection],
    joint_states: _JointStates,
    max_lag: float,
    camera_name: str,
    progress: bool,
    topics: tuple[str, str],
) -> BagFrames:
    lag_ns = int(round(max_lag * _NS))
    total = sum(_declared_count(c) for c in connections)
    stack = _FrameStack(total, source.budget, topics[0])
    q_rows: list[int] = []
    dropped = skipped = 0
    bag_time_used = joint_states.bag_time_used
    nearest_dropped = math.inf
    messages = source.messages(connections)
    for msg, bag_ns in progress_bar(messages, total=total, desc="bag frames", enabled=progress):
        t, by_bag = _time(msg, bag_ns)
        bag_time_used += by_bag
        row = joint_states.nearest(t)
        off = abs(int(joint_states.times[row]) - t)
        if off > lag_ns:
            dropped += 1
            nearest_dropped = min(nearest_dropped, off / _NS)
            continue  # before decoding: a dropped frame costs no decoding
        picture = _decode(msg, stack, t)
        if picture is None:
            skipped += 1
            continue
        stack.append(picture, t)
        q_rows.append(row)
    n_frames = len(q_rows) + dropped + skipped
    if not q_rows:
        raise InputError(
            _nothing_paired(topics, n_frames, dropped, skipped, max_lag, nearest_dropped)
        )
    report = BagReport(
        image_topic=topics[0],
        joint_topic=topics[1],
        frames=n_frames,
        paired=len(q_rows),
        dropped=dropped,
        skipped=skipped,
        joint_states=len(joint_states.times),
        joint_states_skipped=joint_states.skipped,
        bag_time_used=bag_time_used,
        max_lag=max_lag,
    )
    return BagFrames(
        stack.frames(), joint_states.positions[q_rows], camera_name, joint_states.names, report
    )


class _FrameStack:
    """The paired frames, in one array allocated once the first frame's size is known and
    grown by doubling: never larger than the bag's declared frame count (which may lie) or
    half the memory budget allows."""

    def __init__(self, declared: int, budget: _Budget, topic: str) -> None:
        self._declared = declared
        self._budget = budget
        self._topic = topic
        self._array: NDArray[np.uint8] | None = None
        self._n = 0

    @property
    def shape(self) -> tuple[int, int] | None:
        """``(height, width)`` of the frames, once the first is in."""
        return None if self._array is None else self._array.shape[1:3]

    def check_size(self, height: int, width: int, t: int, decoding: int) -> None:
        """Refuse a frame of ``height`` x ``width`` before it is decoded: another size than
        the first frame's, more pixels than a camera has, or more memory than there is."""
        first = self.shape
        if first is not None and (height, width) != first:
            raise InputError(
                f"frame at {t / _NS:.6f} s on {self._topic} is {width}x{height}, "
                f"the first paired frame {first[1]}x{first[0]}"
            )
        if height * width > _MAX_PIXELS:
            raise FileFormatError(
                f"frame at {t / _NS:.6f} s on {self._topic} declares {width}x{height} pixels, "
                f"more than {_MAX_PIXELS} (no camera takes such pictures: a decompression bomb)"
            )
        self._budget.check(f"decoding the {width}x{height} frame at {t / _NS:.6f} s", decoding)

    def append(self, picture: NDArray[np.uint8], t: int) -> None:
        if self._array is None:
            self.check_size(picture.shape[0], picture.shape[1], t, 0)
            fit = self._budget.frames // max(picture.nbytes, 1)
            if fit < 1:
                self._budget.check(f"the frame at {t / _NS:.6f} s", 4 * picture.nbytes)
            self._array = np.empty((max(min(self._declared, fit), 1), *picture.shape), np.uint8)
        elif picture.shape != self._array.shape[1:]:
            self.check_size(picture.shape[0], picture.shape[1], t, 0)
        if self._n == len(self._array):  # the bag's index undercounted the topic
            self._grow(t)
        self._array[self._n] = picture
        self._n += 1

    def _grow(self, t: int) -> None:
        assert self._array is not None
        frame = self._array[0].nbytes
        fit = self._budget.frames // frame
        if self._n >= fit:
            raise InputError(
                f"the frames paired on {self._topic} up to {t / _NS:.6f} s need more than "
                f"{self._budget.frames} bytes, half the memory there is "
                f"({self._budget.total} bytes): {fit} frames of {frame} bytes fit; "
                "read a shorter stretch of the bag"
            )
        self._array.resize((min(2 * self._n, fit), *self._array.shape[1:]), refcheck=False)

    def frames(self) -> NDArray[np.uint8]:
        assert self._array is not None
        # shrinks in place: the frames are never held twice
        self._array.resize((self._n, *self._array.shape[1:]), refcheck=False)
        return self._array


def _nothing_paired(
    topics: tuple[str, str], frames: int, dropped: int, skipped: int, lag: float, nearest: float
) -> str:
    if frames == 0:
        return f"{topics[0]} has no frames"
    text = f"none of the {frames} frames on {topics[0]} was paired: "
    if dropped:
        text += (
            f"{dropped} had no joint state on {topics[1]} within max_lag={lag:.3g} s "
            f"(the nearest {nearest:.3g} s away)"
        )
    if skipped:
        text += f"{', ' if dropped else ''}{skipped} did not decode"
    return text


def _decode(msg: Any, stack: _FrameStack, t: int) -> NDArray[np.uint8] | None:
    if hasattr(msg, "format"):  # a CompressedImage: its header says what decoding takes
        declared = compressed_image_size(msg.data)
        if declared is None:
            return None
        codec, width, height = declared
        stack.check_size(height, width, t, decoding_bytes(codec, width, height))
        return compressed_image_to_rgb(msg.data, msg.format)
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height * width and len(msg.data) >= height * step:  # else skipped as damaged
        stack.check_size(height, width, t, 3 * height * width)
    return raw_image_to_rgb(msg.data, height, width, msg.encoding, step)


# -- the bag ---------------------------------------------------------------------------------


def _time(msg: Any, bag_ns: int) -> tuple[int, bool]:
    """A message's time in nanoseconds from its header, or from the bag when the header's
    stamp is zero; and whether the bag's was used."""
    stamp = msg.header.stamp
    ns = int(stamp.sec) * _NS + int(stamp.nanosec)
    if ns:
        return ns, False
    if not 0 <= int(bag_ns) < 2**63:  # mcap's log times are unsigned
        raise FileFormatError(f"a message is timed {bag_ns} ns by the bag, not a time")
    return int(bag_ns), True


def _declared_count(connection: Connection) -> int:
    """How many messages the bag says a connection has: a hint for allocating, which may be
    wrong, but must be a count."""
    count = connection.msgcount
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise FileFormatError(
            f"declares {count!r} messages on {connection.topic}, not a message count"
        )
    return count


def _connections(
    reader: AnyReader, bag: Path, topic: str, msgtypes: Iterable[str]
) -> list[Connection]:
    found = [c for c in reader.connections if c.topic == topic]
    if not found:
        listing = ", ".join(f"{name} ({info.msgtype})" for name, info in reader.topics.items())
        raise InputError(f"{bag} has no topic {topic!r}; its topics: {listing or 'none'}")
    wrong = sorted({c.msgtype for c in found} - set(msgtypes))
    if wrong:
        raise InputError(
            f"topic {topic!r} in {bag} carries {', '.join(wrong)}, not {' or '.join(msgtypes)}"
        )
    return found


def _check_joints(joints: Sequence[str] | None) -> tuple[str, ...] | None:
    if joints is None:
        return None
    if isinstance(joints, str):
        raise InputError(f"joints must be a sequence of names, e.g. [{joints!r}], not a string")
    names = tuple(str(j) for j in joints)
    if not names or len(set(names)) != len(names):
        raise InputError(f"joints must be distinct names, at least one; got {list(names)}")
    return names


# -- what one reading may allocate -----------------------------------------------------------


@dataclass(frozen=True)
class _Budget:
    """The bytes one bag's reading may take (:func:`memory_budget` when it starts): half for
    the frames kept, a quarter for one expanded message, chunk or picture being decoded, the
    rest for what rosbags and OpenCV hold beside them."""

    total: int

    @property
    def frames(self) -> int:
        return self.total // 2

    @property
    def one(self) -> int:
        return self.total // 4

    def check(self, what: str, need: int) -> None:
        if need > self.one:
            raise FileFormatError(
                f"{what} needs {need} bytes, more than the memory budget allows "
                f"({self.one} bytes, a quarter of the {self.total} this process may use)"
            )


# -- the bag's files, checked before rosbags opens them --------------------------------------

_MAGIC = {
    "ros1": b"#ROSBAG V2.0\n",
    "sqlite3": b"SQLite format 3\0",
    "mcap": b"\x89MCAP0\r\n",
    "zstd": b"\x28\xb5\x2f\xfd",
}
_FORMAT_NAMES = {
    "ros1": "a ROS 1 bag",
    "sqlite3": "a sqlite3 database",
    "mcap": "an MCAP file",
    "zstd": "a zstd-compressed file",
}
_SUFFIXES = {".bag": "ros1", ".db3": "sqlite3", ".mcap": "mcap"}
_MCAP_MAGIC = _MAGIC["mcap"]
_MAX_METADATA = 1 << 24


def _check_file(path: Path, expected: str | None) -> None:
    """Refuse ``path`` unless it is a regular file (opened without blocking) starting with
    the magic of ``expected`` (one of :data:`_MAGIC`'s formats; None: any)."""
    try:
        with open_regular(path, "ROS bag file") as fh:
            head = fh.read(16)
    except FileNotFoundError:
        return  # rosbags names the missing file
    if expected is None:
        return
    if not head.startswith(_MAGIC[expected]):
        found = next((k for k, magic in _MAGIC.items() if head.startswith(magic)), None)
        what = f"it is {_FORMAT_NAMES[found]}" if found else f"it starts {head[:8]!r}"
        raise FileFormatError(
            f"{path}: not a readable ROS bag: {_FORMAT_NAMES[expected]} was expected, {what}"
        )


def _metadata(bag: Path) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` of a ROS 2 bag folder's ``metadata.yaml``."""
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError

    meta = bag / "metadata.yaml"
    if not meta.exists():
        raise FileFormatError(f"{bag}: not a readable ROS bag (a folder without metadata.yaml)")
    text = read_capped(meta, "rosbag2 metadata.yaml", _MAX_METADATA)
    try:
        loaded = YAML(typ="safe").load(text.decode("utf-8"))
    except (YAMLError, UnicodeDecodeError, RecursionError) as exc:
        raise FileFormatError(f"{meta}: not a readable ROS bag ({exc})") from None
    info = loaded.get("rosbag2_bagfile_information") if isinstance(loaded, dict) else None
    if not isinstance(info, dict):
        raise FileFormatError(f"{meta}: not a readable ROS bag (no rosbag2_bagfile_information)")
    return info


class _Storage(NamedTuple):
    paths: list[Path]  # what to hand rosbags
    compressed: bool  # whether each message is zstd-compressed (_Source expands them)
    mcaps: list[Path]  # the mcap files rosbags will read


def _storage(bag: Path, budget: _Budget, stack: contextlib.ExitStack) -> _Storage:
    """What to hand rosbags for ``bag``, every file of it checked.

    A compressed ROS 2 bag is not handed to rosbags as a folder, because rosbags expands
    what it holds without a bound: a file-compressed bag's files are expanded here, each
    bounded, into a temporary folder, and a message-compressed bag's storage files are read
    as they are, their messages expanded one by one."""
    if not bag.is_dir():
        _check_file(bag, _SUFFIXES.get(bag.suffix))
        return _Storage([bag], False, [bag] if bag.suffix == ".mcap" else [])
    info = _metadata(bag)
    storage_id = info.get("storage_identifier")
    names = info.get("relative_file_paths")
    if storage_id not in ("sqlite3", "mcap") or not isinstance(names, list):
        return _Storage([bag], False, [])  # rosbags says what is wrong with it
    mode = str(info.get("compression_mode") or "").lower()
    mode = "" if mode == "none" else mode
    if mode and info.get("compression_format") != "zstd":
        raise FileFormatError(
            f"{bag}: not a readable ROS bag (compression {info.get('compression_format')!r})"
        )
    files = [bag / PurePath(str(name)).name for name in names]  # as rosbags finds them
    for file in files:
        _check_file(file, "zstd" if mode == "file" else storage_id)
    if not files or not all(f.exists() for f in files):
        return _Storage([bag], False, [])  # rosbags names the missing ones
    if mode == "file":
        folder = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="vcs-bag-")))
        suffix = ".db3" if storage_id == "sqlite3" else ".mcap"
        files_in = files
        files = [folder / f"{k}{suffix}" for k in range(len(files))]
        for packed, out in zip(files_in, files, strict=True):
            _unzstd_file(packed, out, storage_id, budget)
    mcaps = files if storage_id == "mcap" else []
    if mode:
        return _Storage(files, mode == "message", mcaps)
    return _Storage([bag], False, mcaps)


def _disk_room(folder: Path, budget: _Budget) -> int:
    """Bytes a file expanded into ``folder`` may take: what is free there, what
    ``RLIMIT_FSIZE`` allows one file, and the memory budget, since the temporary folder is
    often a RAM-backed tmpfs."""
    room = min(shutil.disk_usage(folder).free, budget.total)
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
        if soft != resource.RLIM_INFINITY:
            room = min(room, soft)
    except (ImportError, OSError, ValueError):
        pass
    return room


def _unzstd_file(packed: Path, out: Path, storage_id: str, budget: _Budget) -> None:
    """``packed`` (zstd) expanded into ``out``, refused beyond the disk room, or for a
    database beyond the size its own header declares (padding is how a 131 KB file expands
    to 4 GiB and still opens)."""
    limit = _disk_room(out.parent, budget)
    head = b""
    written = 0
    with open_regular(packed, "zstd file") as fin, out.open("wb") as fout:
        pieces = _zstd_pieces(iter(lambda: fin.read(1 << 20), b""), packed)
        for piece in pieces:
            if len(head) < 100:
                head += piece[: 100 - len(head)]
                if len(head) == 100 and storage_id == "sqlite3":
                    declared = _sqlite_size(head)
                    if declared and declared < limit:
                        limit = declared
            written += len(piece)
            if written > limit:
                raise FileFormatError(
                    f"{packed}: expands to more than {limit} bytes, "
                    + (
                        "the size of the database its header declares: padded, a decompression bomb"
                        if storage_id == "sqlite3" and limit == _sqlite_size(head)
                        else f"the room there is to expand it in {out.parent}"
                    )
                    + "; expand it yourself (zstd -d) and give vcs the expanded file"
                )
            fout.write(piece)


def _sqlite_size(head: bytes) -> int | None:
    """The bytes a sqlite database says it holds (its page size times its page count),
    where its header's count is valid (written by sqlite 3.7 or later)."""
    (page_size,) = struct.unpack_from(">H", head, 16)
    (pages,) = struct.unpack_from(">I", head, 28)
    valid = head[24:28] == head[92:96]
    return (65536 if page_size == 1 else page_size) * pages if valid and pages else None


def _zstd_pieces(chunks: Iterable[bytes], what: object) -> Iterator[bytes]:
    """A zstd stream (frames one after another, as ``zstd.decompress`` reads them) expanded
    in pieces of at most 4 MiB, so that a caller bounds the total before it is held."""
    from backports import zstd

    decompressor = zstd.ZstdDecompressor()
    fresh = True
    try:
        for data in chunks:
            pending = data
            while True:
                if decompressor.eof:
                    pending = decompressor.unused_data + pending
                    decompressor = zstd.ZstdDecompressor()
                    fresh = True
                if not pending and decompressor.needs_input:
                    break
                fresh = fresh and not pending
                piece = decompressor.decompress(pending, max_length=1 << 22)
                pending = b""
                if piece:
                    yield piece
    except zstd.ZstdError as exc:
        raise FileFormatError(f"{what}: damaged zstd data ({exc})") from None
    if not (decompressor.eof or fresh):
        raise FileFormatError(f"{what}: zstd data cut short")


def _unzstd_message(raw: bytes, budget: _Budget, topic: str) -> bytes:
    """One message of a message-compressed bag, expanded: refused past what one frame may
    take or the memory budget allows, before that much is held."""
    limit = min(_MAX_MESSAGE, budget.one)
    bound = _zstd_bound(bytes(raw))  # from the block headers: refused before expanding
    if bound is not None and bound > limit:
        raise FileFormatError(
            f"a message on {topic} expands to up to {bound} bytes ({len(raw)} compressed), "
            f"more than the {limit} one message may take: a decompression bomb"
        )
    pieces: list[bytes] = []
    size = 0
    for piece in _zstd_pieces([bytes(raw)], f"a message on {topic}"):
        size += len(piece)
        if size > limit:
            raise FileFormatError(
                f"a message on {topic} expands to more than {limit} bytes "
                f"({len(raw)} compressed): a decompression bomb"
            )
        pieces.append(piece)
    return b"".join(pieces)


# -- mcap: CRCs and chunks -------------------------------------------------------------------


def _check_mcap(path: Path, budget: _Budget) -> None:
    """What rosbags does not check of an mcap file: the CRCs of its data section and of its
    summary (where the writer filled them in: rosbag2's does for the summary, rosbags' does
    not), and that no chunk expands to more than it declares or the budget allows.

    A file whose structure is broken is left to rosbags to refuse; only what rosbags would
    read is looked at."""
    with open_regular(path, "mcap file") as fh:
        size = os.fstat(fh.fileno()).st_size
        if size < 8 + 37:
            return
        fh.seek(size - 37)
        footer = fh.read(37)
        if footer[:9] != b"\x02\x14" + bytes(7) or footer[-8:] != _MCAP_MAGIC:
            return
        summary_start, _, summary_crc = struct.unpack_from("<QQI", footer, 9)
        footer_start = size - 37
        if summary_start and not 8 <= summary_start <= footer_start:
            return
        data_end = summary_start or footer_start
        if summary_crc:
            begin = summary_start or footer_start
            if _crc32(fh, begin, size - 12 - begin) != summary_crc:
                raise FileFormatError(f"{path}: damaged (the CRC of its summary does not match)")
        if data_end >= 8 + 13:
            fh.seek(data_end - 13)
            op, length, data_crc = struct.unpack("<BQI", fh.read(13))
            if op == 0x0F and length == 4 and data_crc:
                if _crc32(fh, 0, data_end - 13) != data_crc:
                    raise FileFormatError(
                        f"{path}: damaged (the CRC of its data section does not match)"
                    )
        chunks = _mcap_chunks(fh, 8, data_end, size, index=False)
        if summary_start:
            chunks += _mcap_chunks(fh, summary_start, footer_start, size, index=True)
        for offset, codec, csize, declared in chunks:
            _check_chunk(fh, path, codec, offset, csize, declared, budget)


def _crc32(fh: BinaryIO, start: int, length: int) -> int:
    fh.seek(start)
    crc = 0
    while length > 0:
        block = fh.read(min(length, 1 << 22))
        if not block:
            break
        crc = zlib.crc32(block, crc)
        length -= len(block)
    return crc


def _mcap_chunks(
    fh: BinaryIO, start: int, end: int, size: int, *, index: bool
) -> list[tuple[int, str, int, int]]:
    """``(offset, compression, compressed size, declared size)`` of the chunks rosbags
    would expand: the chunk records between ``start`` and ``end`` (``index=False``, read
    when a file has no summary), or the chunk index records there (``index=True``), with the
    offset where rosbags reads each chunk's bytes."""
    chunks = []
    pos = start
    while pos + 9 <= end:
        fh.seek(pos)
        op, length = struct.unpack("<BQ", fh.read(9))
        if pos + 9 + length > end:
            break  # broken: rosbags refuses it, or never reads here
        if op == (0x08 if index else 0x06):
            body = fh.read(min(length, 1 << 16))
            parsed = _chunk_fields(body, index)
            if parsed is not None:
                offset, codec, csize, declared = parsed
                offset = offset if index else pos + 9 + offset
                if codec and offset + csize <= size:
                    chunks.append((offset, codec, csize, declared))
        elif index and op in (0x02, 0x0E):
            break  # where rosbags stops reading the summary
        pos += 9 + length
    return chunks


def _chunk_fields(body: bytes, index: bool) -> tuple[int, str, int, int] | None:
    """From a chunk record (offset of its bytes within it) or a chunk index record (offset
    in the file), as rosbags reads them."""
    try:
        if not index:
            (declared,) = struct.unpack_from("<Q", body, 16)
            (name_len,) = struct.unpack_from("<I", body, 28)
            codec = body[32 : 32 + name_len].decode()
            (csize,) = struct.unpack_from("<Q", body, 32 + name_len)
            return 40 + name_len, codec, csize, declared
        (chunk_start,) = struct.unpack_from("<Q", body, 16)
        (offsets_len,) = struct.unpack_from("<I", body, 32)
        at = 36 + offsets_len + 8
        (name_len,) = struct.unpack_from("<I", body, at)
        codec = body[at + 4 : at + 4 + name_len].decode()
        csize, declared = struct.unpack_from("<QQ", body, at + 4 + name_len)
        return chunk_start + 9 + 40 + name_len, codec, csize, declared
    except (struct.error, UnicodeDecodeError):
        return None


def _check_chunk(
    fh: BinaryIO, path: Path, codec: str, offset: int, csize: int, declared: int, budget: _Budget
) -> None:
    """Refuse a chunk that declares more than the budget allows, or whose bytes may expand
    to more than it declares (rosbags expands them all before comparing)."""
    what = f"{path}: the {codec} chunk at byte {offset}"
    budget.check(f"{what} (as it declares)", declared)
    bound = _expansion_bound(fh, codec, offset, csize)
    if bound is not None and bound <= declared + (4 << 20):
        return  # the last block may be short of its maximum size
    if _expanded_size(fh, codec, offset, csize, declared) > declared:
        raise FileFormatError(
            f"{what} expands to more than the {declared} bytes it declares: "
            "a decompression bomb, or a damaged file"
        )


# -- how much compressed bytes may expand to -------------------------------------------------

#: The most bytes one zstd block regenerates (RFC 8878: Block_Maximum_Size is 128 KiB).
_ZSTD_BLOCK = 1 << 17
_LZ4_BLOCKS = {4: 1 << 16, 5: 1 << 18, 6: 1 << 20, 7: 1 << 22}


def _expansion_bound(fh: BinaryIO, codec: str, offset: int, length: int) -> int | None:
    """An upper bound on what ``length`` compressed bytes at ``offset`` expand to, read from
    the frames' block headers alone (a zstd or lz4 block has a maximum size); None for bz2,
    whose blocks cannot be found without decoding, or for bytes that are not such frames."""
    fh.seek(offset)
    data = fh.read(length)
    try:
        if codec == "zstd":
            return _zstd_bound(data)
        if codec == "lz4":
            return _lz4_bound(data)
    except (struct.error, IndexError):
        pass
    return None


def _zstd_bound(data: bytes) -> int | None:
    total = pos = 0
    while pos < len(data):
        (magic,) = struct.unpack_from("<I", data, pos)
        if magic & 0xFFFFFFF0 == 0x184D2A50:  # a skippable frame
            (size,) = struct.unpack_from("<I", data, pos + 4)
            pos += 8 + size
            continue
        if magic != 0xFD2FB528:
            return None
        descriptor = data[pos + 4]
        single = descriptor >> 5 & 1
        fcs_bytes = (1 if single else 0, 2, 4, 8)[descriptor >> 6]
        pos += 5 + (0 if single else 1) + (0, 1, 2, 4)[descriptor & 3] + fcs_bytes
        while True:
            header = int.from_bytes(data[pos : pos + 3], "little")
            if len(data) < pos + 3:
                return None
            kind, size = header >> 1 & 3, header >> 3
            if kind == 3:
                return None
            total += size if kind < 2 else _ZSTD_BLOCK
            pos += 3 + (1 if kind == 1 else size)
            if header & 1:
                break
        pos += 4 if descriptor & 4 else 0  # the content checksum
    return total


def _lz4_bound(data: bytes) -> int | None:
    total = pos = 0
    while pos + 4 <= len(data):
        (magic,) = struct.unpack_from("<I", data, pos)
        if magic & 0xFFFFFFF0 == 0x184D2A50:
            (size,) = struct.unpack_from("<I", data, pos + 4)
            pos += 8 + size
            continue
        if magic != 0x184D2204:
            break  # lz4.frame.decompress ignores what follows its frames
        flags, block_id = data[pos + 4], data[pos + 5] >> 4 & 7
        if block_id not in _LZ4_BLOCKS:
            return None
        pos += 4 + 2 + (8 if flags & 8 else 0) + (4 if flags & 1 else 0) + 1
        while True:
            (word,) = struct.unpack_from("<I", data, pos)
            pos += 4
            if word == 0:
                break
            size = word & 0x7FFFFFFF
            total += size if word >> 31 else _LZ4_BLOCKS[block_id]
            pos += size + (4 if flags & 0x10 else 0)
        pos += 4 if flags & 4 else 0
    return total


def _expanded_size(fh: BinaryIO, codec: str, offset: int, length: int, limit: int) -> int:
    """What ``length`` compressed bytes at ``offset`` expand to, found by expanding them
    without keeping the result, and no further than ``limit + 1`` bytes."""
    fh.seek(offset)
    data = fh.read(length)
    total = 0
    try:
        if codec == "zstd":
            for piece in _zstd_pieces([data], "chunk"):
                total += len(piece)
                if total > limit:
                    break
        elif codec == "lz4":
            import lz4.frame  # type: ignore[import-untyped]

            with lz4.frame.LZ4FrameDecompressor() as decompressor:
                piece = decompressor.decompress(data, max_length=limit + 1)
                total = len(piece)
        elif codec == "bz2":
            while data and total <= limit:
                decompressor = bz2.BZ2Decompressor()
                total += len(decompressor.decompress(data, max_length=limit + 1 - total))
                while not decompressor.eof and not decompressor.needs_input and total <= limit:
                    total += len(decompressor.decompress(b"", max_length=limit + 1 - total))
                data = decompressor.unused_data if decompressor.eof else b""
    except (OSError, RuntimeError, EOFError, FileFormatError):
        return 0  # undecodable: rosbags refuses it when it reads it
    return total


# -- ROS 1: chunks ---------------------------------------------------------------------------


def _check_ros1_chunks(reader: AnyReader, budget: _Budget) -> None:
    """No ROS 1 chunk may expand to more than its header's ``size`` (rosbags does not
    compare) or than the budget allows. The chunks are those rosbags found in the bag's
    index, read where it will read them."""
    from rosbags.rosbag1 import reader as ros1

    codecs = {id(f): name for name, f in ros1.decompressors.items()}
    for sub in reader.readers:
        chunks = getattr(sub, "chunks", None) or {}
        path = Path(str(sub.path))
        with open_regular(path, "ROS 1 bag") as fh:
            for pos, chunk in chunks.items():
                codec = codecs.get(id(chunk.decompressor), "none")
                if codec == "none":
                    continue
                declared = _ros1_chunk_size(fh, pos)
                if declared is None:
                    continue  # rosbags read it: it is there
                _check_chunk(fh, path, codec, chunk.datapos, chunk.datasize, declared, budget)


def _ros1_chunk_size(fh: BinaryIO, pos: int) -> int | None:
    """The ``size`` field of the ROS 1 chunk record header at ``pos``."""
    fh.seek(pos)
    (header_len,) = struct.unpack("<I", fh.read(4))
    header = fh.read(min(header_len, 1 << 16))
    at = 0
    while at + 4 <= len(header):
        (field_len,) = struct.unpack_from("<I", header, at)
        field = header[at + 4 : at + 4 + field_len]
        if field.startswith(b"size=") and len(field) == 9:
            return int(struct.unpack_from("<I", field, 5)[0])
        at += 4 + field_len
    return None


# -- the message types a bag defines ---------------------------------------------------------

#: The fields the reader takes of each message type, and the types it takes them as:
#: ``T[]`` is a sequence or array of ``T``.
_FIELDS: dict[str, dict[str, tuple[str, ...]]] = {
    "builtin_interfaces/msg/Time": {"sec": ("int32", "uint32"), "nanosec": ("uint32", "int32")},
    "std_msgs/msg/Header": {"stamp": ("builtin_interfaces/msg/Time",)},
    _IMAGE: {
        "header": ("std_msgs/msg/Header",),
        "height": ("uint32",),
        "width": ("uint32",),
        "encoding": ("string",),
        "step": ("uint32",),
        "data": ("uint8[]",),
    },
    _COMPRESSED: {
        "header": ("std_msgs/msg/Header",),
        "format": ("string",),
        "data": ("uint8[]",),
    },
    _JOINT_STATE: {
        "header": ("std_msgs/msg/Header",),
        "name": ("string[]",),
        "position": ("float64[]",),
    },
}


def _check_types(reader: AnyReader, connections: list[Connection]) -> None:
    """Refuse message types whose definition (the bag's own, or rosbags' default) lacks a
    field the reader takes, or gives it another type."""
    fielddefs = reader.typestore.fielddefs
    todo = sorted({c.msgtype for c in connections})
    seen: set[str] = set()
    while todo:
        msgtype = todo.pop()
        if msgtype in seen:
            continue
        seen.add(msgtype)
        if msgtype not in fielddefs:
            raise FileFormatError(f"defines no message type {msgtype}, yet has messages of it")
        fields = dict(fielddefs[msgtype][1])
        for name, allowed in _FIELDS.get(msgtype, {}).items():
            if name not in fields:
                raise FileFormatError(f"defines {msgtype} without its field {name!r}")
            kind = _kind(fields[name])
            if kind not in allowed:
                raise FileFormatError(
                    f"defines {msgtype} with {name!r} of type {kind}, not {' or '.join(allowed)}"
                )
            if kind in _FIELDS:
                todo.append(kind)


def _kind(spec: Any) -> str:
    """A field's type as ``.msg`` writes it (``uint8[]``, ``std_msgs/msg/Header``)."""
    from rosbags.interfaces import Nodetype

    node, detail = spec
    if node == Nodetype.BASE:
        return str(detail[0])
    if node == Nodetype.NAME:
        return str(detail)
    if node in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        return _kind(detail[0]) + "[]"
    return str(node)


# -- reading through rosbags -----------------------------------------------------------------

_END = object()


def _rosbags(call: Callable[[], Any]) -> Any:
    """``call()``, a call into rosbags on the bag's bytes, with whatever it raises turned
    into a :class:`FileFormatError`.

    Why every exception: rosbags parses the file with ``struct``, ``assert``, dictionary
    look-ups and numpy, so a damaged or hostile bag surfaces as ``AssertionError``,
    ``KeyError``, ``IndexError``, ``struct.error``, ``UnicodeDecodeError``... as often as
    rosbags' own errors. Only rosbags' code runs inside: the reader's own code is outside,
    so its bugs are not hidden."""
    try:
        return call()
    except (VcsError, PermissionError):
        raise
    except Exception as exc:  # noqa: BLE001  (see above)
        reason = str(exc) if type(exc).__name__.endswith("ReaderError") else repr(exc)
        raise FileFormatError(f"not a readable ROS bag ({reason})") from exc


class _Source:
    """An open bag's messages, deserialised: each expanded first when the bag compresses
    them one by one, every call into rosbags guarded (:func:`_rosbags`)."""

    def __init__(self, reader: AnyReader, budget: _Budget, compressed: bool) -> None:
        self.reader = reader
        self.budget = budget
        self._compressed = compressed

    def messages(self, connections: list[Connection]) -> Iterator[tuple[Any, int]]:
        """``(message, bag time in ns)`` of ``connections``, in the bag's time order."""
        stream = _rosbags(lambda: iter(self.reader.messages(connections=connections)))
        while (item := _rosbags(lambda: next(stream, _END))) is not _END:
            connection, bag_ns, raw = item
            if self._compressed:
                raw = _unzstd_message(raw, self.budget, connection.topic)
            deserialize = functools.partial(self.reader.deserialize, raw, connection.msgtype)
            yield _rosbags(deserialize), bag_ns


@contextlib.contextmanager
def _opened(bag: Path, anyreader: _AnyReaderModule, budget: _Budget) -> Iterator[_Source]:
    """``bag`` open for reading, once its files have passed the checks rosbags does not do."""
    with contextlib.ExitStack() as stack:
        storage = _storage(bag, budget, stack)
        for mcap in storage.mcaps:
            _check_mcap(mcap, budget)
        reader = _rosbags(
            lambda: anyreader.AnyReader(storage.paths, default_typestore=anyreader.typestore())
        )
        _rosbags(reader.open)
        stack.callback(lambda: _rosbags(reader.close))
        if not reader.is2:
            _check_ros1_chunks(reader, budget)
        yield _Source(reader, budget, storage.compressed)


class _AnyReaderModule(NamedTuple):
    AnyReader: type[AnyReader]
    typestore: Any  # () -> the typestore for bags that do not carry their message types
    errors: tuple[type[Exception], ...]


def _import_anyreader() -> _AnyReaderModule:
    """rosbags' reader, imported on first use: it is an optional dependency."""
    try:
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.rosbag1 import ReaderError as Ros1ReaderError
        from rosbags.rosbag2 import ReaderError as Ros2ReaderError
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:
        raise MissingDependencyError(
            "reading ROS bags needs the rosbags library: "
            "python3 -m pip install 'visual-cspace[ros]' (or: python3 -m pip install rosbags)"
        ) from exc

    def typestore() -> Any:
        # ROS 2 bags recorded before Iron may lack the message definitions; sensor_msgs'
        # Image, CompressedImage and JointState have not changed since Humble.
        return get_typestore(Stores.ROS2_HUMBLE)

    # A folder without metadata.yaml makes rosbags raise FileNotFoundError: the path exists
    # (read_bag checked), so it is not a bag.
    errors = (AnyReaderError, Ros1ReaderError, Ros2ReaderError, FileNotFoundError)
    return _AnyReaderModule(AnyReader, typestore, errors)
