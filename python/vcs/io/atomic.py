"""Writing files so that a crash never leaves a half-written one (sightings, the
i-representation, figures).

The content goes to a temporary file in the destination's folder, is flushed to disk, and is
renamed over the destination; the folder is synced so that the rename itself survives a power
cut. A reader sees the old file or the new one, never a mixture.

A save killed before its rename (SIGKILL, a power cut) leaves its temporary file behind.
Each save sweeps the ones it can tell are abandoned from the folder it writes to
(:func:`sweep_temporaries`); see there for how a dead writer's file is told from a live one's.
"""

from __future__ import annotations

import hashlib
import os
import re
import socket
import stat
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

from vcs.errors import InputError

__all__ = ["atomic_write", "check_destination", "fsync_dir", "sweep_temporaries"]

# A temporary's name says who writes it: ".<destination>.<host>-<pid>.<random>.tmp".
_HOST = hashlib.blake2b(socket.gethostname().encode(), digest_size=4).hexdigest()
_OURS = re.compile(r"\.(?P<dest>.+)\.(?P<host>[0-9a-f]{8})-(?P<pid>\d+)\.[a-z0-9_]{8}\.tmp")
# Temporaries of vcs before the writer was named in them: ".<destination>.<random>.tmp".
_UNNAMED = re.compile(r"\..+\.[a-z0-9_]{8}\.tmp")
# A temporary not written to for this long is abandoned whoever wrote it: a save writes
# continuously from its start to its rename.
_ABANDONED_S = 3600.0


def fsync_dir(folder: Path) -> None:
    # Not every platform lets a folder be opened for syncing; the rename is still atomic there.
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _read_umask() -> int:
    # The umask can only be read by setting it; set it straight back, once, at import (not
    # per write, where another thread could create a file in the moment it is 0).
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _read_umask()


def _alive(pid: int) -> bool | None:
    """Whether process ``pid`` of this machine runs; None where that cannot be asked."""
    if sys.platform == "win32":
        return None  # os.kill(pid, 0) would terminate the process there
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process
    except OSError:
        return None
    return True


def _abandoned(entry: os.DirEntry[str], now: float) -> bool:
    m = _OURS.fullmatch(entry.name)
    try:
        idle = now - entry.stat(follow_symlinks=False).st_mtime
    except OSError:
        return False
    if m is None:
        return _UNNAMED.fullmatch(entry.name) is not None and idle > _ABANDONED_S
    pid = int(m["pid"])
    if m["host"] != _HOST or pid == os.getpid():
        # Another machine's writer (a shared folder) cannot be asked about, and one of this
        # process's own threads may be saving: only a long-idle file is theirs no more.
        return idle > _ABANDONED_S
    alive = _alive(pid)
    # A live process may be a new one that got a dead writer's number: age decides then.
    return idle > _ABANDONED_S if alive is None or alive else True


def sweep_temporaries(folder: str | os.PathLike[str]) -> list[Path]:
    """Remove the temporary files abandoned in ``folder`` by saves that never finished.

    Only files named as :func:`atomic_write` names its temporaries are considered. The name
    holds the writer's machine and process id: a file of this machine whose writer no
    longer runs is removed at once (the next save after a crash cleans up); a file of
    another machine, of a process still running (a concurrent save, or a new process that
    got a dead writer's number) or of an older vcs (no writer in the name) is removed only
    once nobody has written to it for an hour. A live save's file is never removed: it
    writes from its start to its rename.

    Returns
    -------
    list of pathlib.Path
        The files removed.
    """
    removed: list[Path] = []
    now = time.time()
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return removed
    for entry in entries:
        if entry.name.endswith(".tmp") and entry.is_file(follow_symlinks=False):
            if _abandoned(entry, now):
                try:
                    os.unlink(entry.path)
                    removed.append(Path(entry.path))
                except OSError:
                    pass  # another sweeper was first, or the folder is read-only
    return removed


def check_destination(path: str | os.PathLike[str]) -> Path:
    """``path`` as a destination a save may rename a new file onto: a new name in a folder
    that exists, or a regular file.

    A rename replaces whatever is at the destination. Over a FIFO, a device or a socket
    that would swap the channel a user pointed vcs at for a file (as root, ``/dev/full`` was
    replaced so); over a symlink it would cut the link instead of writing where it leads.
    Both are refused, as is a name ending in a separator (``out/``), which ``Path`` would
    read as the file ``out``.

    Raises
    ------
    FileNotFoundError, IsADirectoryError, InputError
        As :func:`atomic_write`.
    """
    raw = os.fspath(path)
    if "\0" in raw:
        raise InputError(f"{raw!r}: a path cannot hold a NUL character")
    if raw.endswith(os.sep) or (os.altsep is not None and raw.endswith(os.altsep)):
        if os.path.isdir(raw):
            raise IsADirectoryError(f"{raw}: is a folder, it cannot be written as a file")
        raise InputError(f"{raw}: names a folder (it ends in {raw[-1]!r}); give a file name")
    dest = Path(raw)
    folder = dest.parent
    try:
        os.stat(folder)
    except OSError as exc:
        if not isinstance(exc, FileNotFoundError | NotADirectoryError):
            shown = raw if len(raw) <= 200 else f"{raw[:80]}... ({len(raw)} characters)"
            raise InputError(f"{shown}: cannot be written ({exc.strerror})") from None
    if not folder.is_dir():
        raise FileNotFoundError(f"{dest}: cannot be written, the folder {folder} does not exist")
    try:
        mode = os.lstat(dest).st_mode
    except FileNotFoundError:
        return dest
    except OSError as exc:  # a name too long, a folder that may not be searched
        raise InputError(f"{dest}: cannot be written ({exc.strerror})") from None
    if stat.S_ISDIR(mode):
        raise IsADirectoryError(f"{dest}: is a folder, it cannot be written as a file")
    if stat.S_ISLNK(mode):
        raise InputError(
            f"{dest}: is a symlink; saving would replace the link by a file. Give the path "
            "it points to, or remove the link"
        )
    if not stat.S_ISREG(mode):
        raise InputError(
            f"{dest}: is not a regular file (a FIFO, device or socket); saving would replace "
            "it by a file. Give a file name"
        )
    return dest


def atomic_write(path: str | os.PathLike[str], write: Callable[[BinaryIO], None]) -> Path:
    """Call ``write(file)`` on a temporary file, then move it to ``path`` atomically.

    Temporaries abandoned in the folder by saves that were killed are swept first
    (:func:`sweep_temporaries`).

    Parameters
    ----------
    path : path-like
        Destination; its folder must exist.
    write : callable
        Writes the whole content to the binary file object it is given.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    FileNotFoundError
        The destination's folder does not exist.
    IsADirectoryError
        ``path`` is a folder.
    InputError
        ``path`` names a folder that is not there (it ends in a separator), or something
        other than a regular file is there: a FIFO, a device, a socket or a symlink, which
        the rename would replace by a file (:func:`check_destination`).
    """
    path = check_destination(path)
    folder = path.parent
    sweep_temporaries(folder)
    fd, tmp = tempfile.mkstemp(
        dir=folder, prefix=f".{path.name}.{_HOST}-{os.getpid()}.", suffix=".tmp"
    )
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        # mkstemp makes the file private (0600); give it the mode a plain open() would, so
        # that a report folder can be shared or served.
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)
    return path
