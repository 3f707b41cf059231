"""A ROS bag's files, checked before rosbags opens them, and what to hand rosbags instead of
a compressed bag.

rosbags opens whatever path it is given and trusts a folder's ``metadata.yaml``. A hostile
bag may be a FIFO (``open`` blocks forever) or ``/dev/zero`` (never ends), a file of one
format named as another, a ``metadata.yaml`` of gigabytes or a YAML bomb, or a compressed
bag that rosbags would expand without a bound. Here each file is opened without blocking
and must start with its format's magic, the metadata is read capped and parsed safely, and a
compressed ROS 2 bag is expanded, bounded (:mod:`vcs.io.bag_compression`), before rosbags
sees it.
"""

from __future__ import annotations

import contextlib
import tempfile
from pathlib import Path, PurePath
from typing import Any, NamedTuple

from vcs.errors import FileFormatError
from vcs.io.bag_budget import Budget
from vcs.io.bag_compression import unzstd_file
from vcs.io.untrusted import open_regular, read_capped

__all__ = ["MAGIC", "Storage", "checked_storage"]

#: The first bytes of each format a bag's file may be in: the file's name says which to
#: expect, and these say what it is instead.
MAGIC = {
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
_MAX_METADATA = 1 << 24


def _check_file(path: Path, expected: str | None) -> None:
    """Refuse ``path`` unless it is a regular file (opened without blocking) starting with
    the magic of ``expected`` (one of :data:`MAGIC`'s formats; None: any)."""
    try:
        with open_regular(path, "ROS bag file") as fh:
            head = fh.read(16)
    except FileNotFoundError:
        return  # rosbags names the missing file
    if expected is None:
        return
    if not head.startswith(MAGIC[expected]):
        found = next((k for k, magic in MAGIC.items() if head.startswith(magic)), None)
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


class Storage(NamedTuple):
    paths: list[Path]  # what to hand rosbags
    compressed: bool  # whether each message is zstd-compressed (Source expands them)
    mcaps: list[Path]  # the mcap files rosbags will read


def checked_storage(bag: Path, budget: Budget, stack: contextlib.ExitStack) -> Storage:
    """What to hand rosbags for ``bag``, every file of it checked.

    A compressed ROS 2 bag is not handed to rosbags as a folder, because rosbags expands
    what it holds without a bound: a file-compressed bag's files are expanded here, each
    bounded, into a temporary folder, and a message-compressed bag's storage files are read
    as they are, their messages expanded one by one."""
    if not bag.is_dir():
        _check_file(bag, _SUFFIXES.get(bag.suffix))
        return Storage([bag], False, [bag] if bag.suffix == ".mcap" else [])
    info = _metadata(bag)
    storage_id = info.get("storage_identifier")
    names = info.get("relative_file_paths")
    if storage_id not in ("sqlite3", "mcap") or not isinstance(names, list):
        return Storage([bag], False, [])  # rosbags says what is wrong with it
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
        return Storage([bag], False, [])  # rosbags names the missing ones
    if mode == "file":
        folder = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="vcs-bag-")))
        suffix = ".db3" if storage_id == "sqlite3" else ".mcap"
        files_in = files
        files = [folder / f"{k}{suffix}" for k in range(len(files))]
        for packed, out in zip(files_in, files, strict=True):
            unzstd_file(packed, out, storage_id, budget)
    mcaps = files if storage_id == "mcap" else []
    if mode:
        return Storage(files, mode == "message", mcaps)
    return Storage([bag], False, mcaps)
