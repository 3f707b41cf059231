"""A ROS bag opened through rosbags: its files and chunks checked first, every call into
rosbags guarded, and its messages expanded one by one where the bag compresses them so.

rosbags parses a bag with ``struct``, ``assert``, dictionary look-ups and numpy, so a damaged
or hostile bag surfaces as almost any exception; and it is an optional dependency. Here
rosbags is imported on first use (:func:`import_anyreader`, a
:class:`~vcs.errors.MissingDependencyError` naming the ``ros`` extra when it is missing), a
bag is opened only once its files (:mod:`vcs.io.bag_files`) and chunks
(:mod:`vcs.io.bag_integrity`) have passed, and whatever rosbags raises on the bag's bytes
becomes a :class:`~vcs.errors.FileFormatError` (:func:`opened`, :class:`Source`).
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

from vcs.errors import FileFormatError, MissingDependencyError, VcsError
from vcs.io.bag_budget import Budget
from vcs.io.bag_compression import unzstd_message
from vcs.io.bag_files import checked_storage
from vcs.io.bag_integrity import check_mcap, check_ros1_chunks

if TYPE_CHECKING:
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import Connection

__all__ = ["AnyReaderModule", "Source", "import_anyreader", "opened"]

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


class Source:
    """An open bag's messages, deserialised: each expanded first when the bag compresses
    them one by one, every call into rosbags guarded (:func:`_rosbags`)."""

    def __init__(self, reader: AnyReader, budget: Budget, compressed: bool) -> None:
        self.reader = reader
        self.budget = budget
        self._compressed = compressed

    def messages(self, connections: list[Connection]) -> Iterator[tuple[Any, int]]:
        """``(message, bag time in ns)`` of ``connections``, in the bag's time order."""
        stream = _rosbags(lambda: iter(self.reader.messages(connections=connections)))
        while (item := _rosbags(lambda: next(stream, _END))) is not _END:
            connection, bag_ns, raw = item
            if self._compressed:
                raw = unzstd_message(raw, self.budget, connection.topic)
            deserialize = functools.partial(self.reader.deserialize, raw, connection.msgtype)
            yield _rosbags(deserialize), bag_ns


@contextlib.contextmanager
def opened(bag: Path, anyreader: AnyReaderModule, budget: Budget) -> Iterator[Source]:
    """``bag`` open for reading, once its files have passed the checks rosbags does not do."""
    with contextlib.ExitStack() as stack:
        storage = checked_storage(bag, budget, stack)
        for mcap in storage.mcaps:
            check_mcap(mcap, budget)
        reader = _rosbags(
            lambda: anyreader.AnyReader(storage.paths, default_typestore=anyreader.typestore())
        )
        _rosbags(reader.open)
        stack.callback(lambda: _rosbags(reader.close))
        if not reader.is2:
            check_ros1_chunks(reader, budget)
        yield Source(reader, budget, storage.compressed)


class AnyReaderModule(NamedTuple):
    AnyReader: type[AnyReader]
    typestore: Any  # () -> the typestore for bags that do not carry their message types


def import_anyreader() -> AnyReaderModule:
    """rosbags' reader, imported on first use: it is an optional dependency."""
    try:
        from rosbags.highlevel import AnyReader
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

    # What rosbags raises is turned into FileFormatError where it is called (_rosbags).
    return AnyReaderModule(AnyReader, typestore)
