"""ROS bags in: a camera topic's frames, each paired with the joint state nearest in time
(:mod:`vcs.io.bag_sightings` makes :class:`~vcs.io.sightings.Sightings` of them).

Reads ROS 1 ``.bag`` files and ROS 2 bags (sqlite3 or mcap storage: the bag's folder, or its
single ``.db3`` or ``.mcap`` file) with the `rosbags <https://pypi.org/project/rosbags/>`_
library, which needs no ROS installation. It is imported only when a bag is read, and comes
with ``pip install 'visual-cspace[ros]'``.

The bag is read twice, one topic at a time: first the joint states, which are small, then the
frames, each paired as it is read. Only the paired frames are kept, so a long recording never
has to fit in memory, only the sightings taken from it.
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
from vcs.errors import FileFormatError, InputError, MissingDependencyError
from vcs.io.ros_images import compressed_image_to_rgb, raw_image_to_rgb

if TYPE_CHECKING:
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import Connection

__all__ = ["BagFrames", "BagReport", "read_bag_frames"]

_IMAGE = "sensor_msgs/msg/Image"
_COMPRESSED = "sensor_msgs/msg/CompressedImage"
_JOINT_STATE = "sensor_msgs/msg/JointState"
_NS = 1_000_000_000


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
    if not bag.exists():
        raise InputError(f"{bag} does not exist")
    if image_topic == joint_topic:
        raise InputError(f"the image topic and the joint topic are both {image_topic!r}")
    wanted = _check_joints(joints)
    lag = None if max_lag is None else check_number("max_lag", max_lag, minimum=0.0)
    try:
        with anyreader.AnyReader([bag], default_typestore=anyreader.typestore()) as reader:
            images = _connections(reader, bag, image_topic, (_IMAGE, _COMPRESSED))
            joint_states = _read_joint_states(
                reader, _connections(reader, bag, joint_topic, (_JOINT_STATE,)), wanted
            )
            if lag is None:
                lag = joint_states.median_period(joint_topic)
            return _read_frames(
                reader,
                images,
                joint_states,
                lag,
                camera_name if camera_name is not None else image_topic,
                progress,
                (image_topic, joint_topic),
            )
    except anyreader.errors as exc:
        raise FileFormatError(f"{bag}: not a readable ROS bag ({exc})") from None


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
    reader: AnyReader, connections: list[Connection], joints: tuple[str, ...] | None
) -> _JointStates:
    times: list[int] = []
    rows: list[NDArray[np.float64]] = []
    named: dict[str, None] = {}  # every name seen, in order, for the error message
    columns: dict[tuple[str, ...], NDArray[np.intp] | None] = {}  # per name order seen
    skipped = bag_time_used = 0
    topic = connections[0].topic
    for connection, bag_ns, raw in reader.messages(connections=connections):
        msg: Any = reader.deserialize(raw, connection.msgtype)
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
    reader: AnyReader,
    connections: list[Connection],
    joint_states: _JointStates,
    max_lag: float,
    camera_name: str,
    progress: bool,
    topics: tuple[str, str],
) -> BagFrames:
    lag_ns = int(round(max_lag * _NS))
    total = sum(c.msgcount for c in connections)
    frames: NDArray[np.uint8] | None = None  # allocated once the first frame's size is known
    q_rows: list[int] = []
    dropped = skipped = 0
    bag_time_used = joint_states.bag_time_used
    nearest_dropped = math.inf
    messages = reader.messages(connections=connections)
    for connection, bag_ns, raw in progress_bar(
        messages, total=total, desc="bag frames", enabled=progress
    ):
        msg: Any = reader.deserialize(raw, connection.msgtype)
        t, by_bag = _time(msg, bag_ns)
        bag_time_used += by_bag
        row = joint_states.nearest(t)
        off = abs(int(joint_states.times[row]) - t)
        if off > lag_ns:
            dropped += 1
            nearest_dropped = min(nearest_dropped, off / _NS)
            continue  # before decoding: a dropped frame costs no decoding
        picture = _decode(msg, connection.msgtype)
        if picture is None:
            skipped += 1
            continue
        if frames is None:
            frames = np.empty((max(total, 1), *picture.shape), dtype=np.uint8)
        elif picture.shape != frames.shape[1:]:
            raise InputError(
                f"frame at {t / _NS:.6f} s on {topics[0]} is {picture.shape[1]}x"
                f"{picture.shape[0]}, the first paired frame {frames.shape[2]}x{frames.shape[1]}"
            )
        if len(q_rows) == len(frames):  # the bag's index undercounted the topic
            frames.resize((2 * len(frames), *frames.shape[1:]), refcheck=False)
        frames[len(q_rows)] = picture
        q_rows.append(row)
    n_frames = len(q_rows) + dropped + skipped
    if frames is None:
        raise InputError(
            _nothing_paired(topics, n_frames, dropped, skipped, max_lag, nearest_dropped)
        )
    # shrinks in place: the frames are never held twice
    frames.resize((len(q_rows), *frames.shape[1:]), refcheck=False)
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
        frames, joint_states.positions[q_rows], camera_name, joint_states.names, report
    )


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


def _decode(msg: Any, msgtype: str) -> NDArray[np.uint8] | None:
    if msgtype == _COMPRESSED:
        return compressed_image_to_rgb(msg.data, msg.format)
    return raw_image_to_rgb(msg.data, msg.height, msg.width, msg.encoding, msg.step)


# -- the bag ---------------------------------------------------------------------------------


def _time(msg: Any, bag_ns: int) -> tuple[int, bool]:
    """A message's time in nanoseconds from its header, or from the bag when the header's
    stamp is zero; and whether the bag's was used."""
    stamp = msg.header.stamp
    ns = int(stamp.sec) * _NS + int(stamp.nanosec)
    return (ns, False) if ns else (int(bag_ns), True)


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
