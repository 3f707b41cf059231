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
rosbags does not, each in its own module:

* every file of the bag is a regular file (a FIFO would block, ``/dev/zero`` never ends) and
  starts with the magic of the format its name says (:mod:`vcs.io.bag_files`);
* what a compressed bag expands to is bounded before it is expanded: each compressed message,
  each mcap or ROS 1 chunk (against what it declares and a share of the memory budget,
  :mod:`vcs.io.bag_budget`), each file-compressed storage file (against the free space of the
  folder it is expanded in) (:mod:`vcs.io.bag_compression`, :mod:`vcs.io.bag_integrity`);
* an mcap file's data-section and summary CRCs, where its writer filled them in (rosbags
  checks the chunks' own CRCs, not these) (:mod:`vcs.io.bag_integrity`);
* the message types a bag defines for itself have the fields the reader takes, with their
  types, so that a bag cannot turn ``msg.header`` into an ``AttributeError``
  (:mod:`vcs.io.bag_types`);
* a picture's declared size (PNG header, JPEG frame header) before it is decoded (here, with
  :mod:`vcs.io.ros_images`).

Whatever rosbags still raises on a damaged file becomes a :class:`~vcs.errors.FileFormatError`
naming the bag (:mod:`vcs.io.bag_source`). Where the format has no checksum (ROS 1, sqlite3)
a flipped byte that still parses cannot be told from a recording; the frames then read are
the bag's.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from vcs._progress import progress_bar
from vcs._validation import check_number
from vcs.errors import FileFormatError, InputError
from vcs.io.bag_budget import MAX_PIXELS, Budget
from vcs.io.bag_source import Source, import_anyreader, opened
from vcs.io.bag_types import COMPRESSED_IMAGE, IMAGE, JOINT_STATE, check_types
from vcs.io.ros_images import (
    compressed_image_size,
    compressed_image_to_rgb,
    decoding_bytes,
    raw_image_to_rgb,
)
from vcs.io.untrusted import checked_path, memory_budget

if TYPE_CHECKING:
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import Connection

__all__ = ["BagFrames", "BagReport", "read_bag_frames"]

_NS = 1_000_000_000
#: Header stamps count seconds in 32 bits, so no two lie further apart than this: a larger
#: max_lag means nothing, and 1e300 would overflow the nanoseconds.
_MAX_LAG = float(2**32)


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
    anyreader = import_anyreader()
    bag = checked_path(path, "ROS bag")
    if not bag.exists() and not bag.is_symlink():
        raise InputError(f"{bag} does not exist")
    if image_topic == joint_topic:
        raise InputError(f"the image topic and the joint topic are both {image_topic!r}")
    try:
        wanted = _check_joints(joints)
        lag = None if max_lag is None else _check_lag(max_lag)
        budget = Budget(memory_budget())
        with opened(bag, anyreader, budget) as source:
            reader = source.reader
            images = _connections(reader, bag, image_topic, (IMAGE, COMPRESSED_IMAGE))
            joint_connections = _connections(reader, bag, joint_topic, (JOINT_STATE,))
            check_types(reader, images + joint_connections)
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
    source: Source, connections: list[Connection], joints: tuple[str, ...] | None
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
    source: Source,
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

    def __init__(self, declared: int, budget: Budget, topic: str) -> None:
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
        if height * width > MAX_PIXELS:
            raise FileFormatError(
                f"frame at {t / _NS:.6f} s on {self._topic} declares {width}x{height} pixels, "
                f"more than {MAX_PIXELS} (no camera takes such pictures: a decompression bomb)"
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
