"""An undo journal for rewrites of a sighting store's committed rows.

Appending is crash-safe by order alone: rows are flushed before ``meta.json`` counts them, so
a kill leaves rows past ``complete`` that nothing trusts. Rewriting committed rows is not: a
kill between the rows' write and the metadata's leaves rows that match neither their old
checksums nor any new ones, and the store is unreadable (40 of 50 kills at random moments,
issue 37). So before committed rows are overwritten, their old bytes are saved, atomically,
to :data:`JOURNAL` with the checksum of the metadata they belong to; the rewrite commits by
replacing ``meta.json`` and then deletes the journal (:func:`discard_undo`).

A store opened with a journal beside it (:func:`roll_back`) compares the two: metadata that is
still the journal's means the rewrite never committed, and the old rows are written back;
metadata that has moved on means it committed and only the journal's deletion was cut short.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vcs.errors import FileFormatError
from vcs.io.atomic import fsync_dir
from vcs.io.safe_npz import SafeArchive, write_npz
from vcs.io.store_meta import meta_crc32

__all__ = ["JOURNAL", "discard_undo", "roll_back", "save_undo"]

JOURNAL = "rewrite-undo.npz"
_KIND = "sighting store's undo journal"


def save_undo(folder: Path, meta_crc32: int, start: int, rows: Mapping[str, NDArray[Any]]) -> None:
    """Save the committed ``rows`` (per array name, from row ``start``) that a rewrite is
    about to overwrite, with the checksum (:func:`~vcs.io.store_meta.meta_crc32`) of the
    metadata they are committed under."""
    members = {
        "meta_crc32": np.array([meta_crc32], np.int64),
        "start": np.array([start], np.int64),
        **{f"rows_{name}": np.ascontiguousarray(arr) for name, arr in rows.items()},
    }
    # Stored, not deflated: the journal lives for one rewrite, and deflate would make a
    # rewrite of 2000 rows of 64 x 64 take a second longer.
    write_npz(folder / JOURNAL, members, deflate=False)


def discard_undo(folder: Path) -> None:
    """Delete the journal once its rewrite has committed (nothing if there is none)."""
    path = folder / JOURNAL
    if os.path.lexists(path):
        path.unlink()
        fsync_dir(folder)


def roll_back(
    folder: Path,
    meta: Mapping[str, Any],
    arrays: Mapping[str, tuple[Path, np.dtype, tuple[int, ...], int]],
) -> tuple[int, int] | None:
    """Undo a rewrite that was cut short before it committed; returns the rows written back
    (``None`` if there was nothing to undo). ``arrays`` holds, per array name, its file,
    dtype, shape and data offset, as the store checked them.

    Raises
    ------
    FileFormatError
        The journal is damaged or does not fit the store (then the rows it should restore
        are lost, and the message says which), or the store cannot be written to restore
        them.
    """
    path = folder / JOURNAL
    if not os.path.lexists(path):
        return None
    complete = int(meta["complete"])
    with SafeArchive.open(path, _KIND) as journal:
        base = int(journal.read("meta_crc32", "<i8", (1,))[0])
        if base != meta_crc32(dict(meta)):
            discard_undo(folder)  # the rewrite committed; its journal outlived it
            return None
        start = int(journal.read("start", "<i8", (1,))[0])
        rows = {}
        for name, (_, dtype, shape, _) in arrays.items():
            head = journal.header(f"rows_{name}")
            b = head.shape[0] if head.shape else -1
            if not (0 <= start and 0 <= b and start + b <= complete):
                raise FileFormatError(
                    f"{path}: rows {start}..{start + b - 1} of {name} lie outside the "
                    f"store's {complete} complete rows"
                )
            rows[name] = journal.read(f"rows_{name}", dtype.str, (b, *shape[1:]))
    stops = {start + len(r) for r in rows.values()}
    if len(stops) != 1:
        raise FileFormatError(f"{path}: its arrays hold different numbers of rows")
    stop = stops.pop()
    try:
        for name, (file, dtype, shape, offset) in arrays.items():
            target = np.memmap(file, dtype=dtype, mode="r+", offset=offset, shape=shape)
            target[start:stop] = rows[name]
            target.flush()
            del target
    except OSError as exc:
        raise FileFormatError(
            f"{folder}: a rewrite of rows {start}..{stop - 1} was cut short and its old rows "
            f"wait in {JOURNAL}, but the store cannot be written to restore them ({exc}); "
            "open it where it can be written"
        ) from None
    discard_undo(folder)
    return start, stop
