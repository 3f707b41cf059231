"""Opening files that may come from anyone: what every vcs reader does before it parses.

A path handed to a loader may be a folder, a FIFO that blocks forever, a device that never
ends, a JSON text nested a million levels deep, or a file whose arrays would need more
memory than the machine has. The helpers here turn each of those into a
:class:`~vcs.errors.FileFormatError` naming the file (or ``FileNotFoundError`` for a path
that is not there), so the formats (:mod:`vcs.io.safe_npz`, :mod:`vcs.io.store`,
:mod:`vcs.io.sightings`) never meet them.
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path
from typing import Any, BinaryIO

from vcs._memory import memory_budget
from vcs.errors import FileFormatError, InputError

__all__ = ["checked_path", "memory_budget", "open_regular", "parse_json", "read_capped"]


def checked_path(path: str | os.PathLike[str], kind: str) -> Path:
    """``path`` as a :class:`~pathlib.Path` the operating system can look up, whether or not
    anything is there.

    A path with a NUL character, one longer than the system takes (``ENAMETOOLONG``) or one
    through something that is not a folder would raise ``ValueError`` or ``OSError`` from
    the first ``Path.exists()`` or ``open`` that meets it; here they become vcs errors.

    Raises
    ------
    InputError
        ``path`` holds a NUL character.
    FileFormatError
        The system cannot look ``path`` up (its message is included).
    """
    text = os.fspath(path)
    if (b"\0" if isinstance(text, bytes) else "\0") in text:
        raise InputError(f"{text!r}: a path cannot hold a NUL character, not a {kind}")
    try:
        os.stat(text)
    except (FileNotFoundError, NotADirectoryError):
        pass  # nothing there: the caller says what it needed
    except PermissionError:
        raise
    except OSError as exc:  # a name too long, a symlink loop
        shown = text if len(text) <= 200 else f"{text[:80]}... ({len(text)} characters)"
        raise FileFormatError(
            f"{shown}: cannot be looked up as a {kind} ({exc.strerror})"
        ) from None
    return Path(os.fsdecode(text))


def open_regular(path: str | os.PathLike[str], kind: str) -> BinaryIO:
    """``path`` opened for reading, refused unless it is a regular file.

    The file is opened without blocking and checked on the open descriptor, so a FIFO
    (whose ``open`` would wait for a writer) or a path swapped between a check and the open
    is refused, never waited on.

    Raises
    ------
    FileNotFoundError
        ``path`` does not exist.
    PermissionError
        ``path`` may not be read.
    FileFormatError
        ``path`` is a folder, a FIFO, a device, a socket, a symlink loop, a name the system
        cannot look up, or a file that cannot be read.
    InputError
        ``path`` holds a NUL character.
    """
    path = checked_path(path, kind)
    if path.is_dir():  # os.open cannot open a folder on every platform; say what it is
        raise FileFormatError(f"{path}: is a folder, not a {kind}")
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(path, flags)
    except IsADirectoryError:
        raise FileFormatError(f"{path}: is a folder, not a {kind}") from None
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such file") from None
    except PermissionError:
        raise
    except OSError as exc:  # a symlink loop, a name too long, a device that refuses
        raise FileFormatError(f"{path}: cannot be opened as a {kind} ({exc.strerror})") from None
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise FileFormatError(f"{path}: is a folder, not a {kind}")
        if not stat.S_ISREG(mode):
            raise FileFormatError(f"{path}: is not a regular file (a FIFO or device), not a {kind}")
        if hasattr(os, "pread"):
            # A file that says it is regular and cannot be read (/proc/self/mem at 0): its
            # reader would meet EIO in the middle of a format.
            try:
                os.pread(fd, 1, 0)
            except OSError as exc:
                raise FileFormatError(
                    f"{path}: cannot be read as a {kind} ({exc.strerror})"
                ) from None
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_capped(path: str | os.PathLike[str], kind: str, max_bytes: int) -> bytes:
    """The whole of a small regular file (a ``meta.json``), refused beyond ``max_bytes``."""
    with open_regular(path, kind) as fh:
        data = fh.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise FileFormatError(f"{path}: more than {max_bytes} bytes, too large for a {kind}")
    return data


def parse_json(raw: bytes, what: str) -> Any:
    """JSON text from a file, or :class:`FileFormatError` naming ``what``.

    Besides malformed text, Python's parser raises ``RecursionError`` on deeply nested
    arrays and ``ValueError`` on integers of more than 4300 digits; both are the file's
    fault, not the program's.
    """
    try:
        return json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise FileFormatError(f"{what}: is not UTF-8 text ({exc})") from None
    except RecursionError:
        raise FileFormatError(f"{what}: JSON nested too deeply") from None
    except ValueError as exc:  # json.JSONDecodeError, or an integer too long to convert
        raise FileFormatError(f"{what}: is not valid JSON ({exc})") from None
