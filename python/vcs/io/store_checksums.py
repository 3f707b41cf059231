"""CRC-32 of each block of a sighting store's rows, so that a changed byte is found.

The store's arrays are raw ``.npy`` files mapped into memory; nothing in them says when a
byte was flipped by a disk, a copy or a hand. The metadata (:mod:`vcs.io.store_meta`)
keeps, per array, the CRC-32 of every block of ``block_rows`` complete rows (4 MiB of
images; the last block holds the rows up to ``complete``). The store checks a block the
first time a read touches it (:meth:`BlockChecksums.verify`) and recomputes the blocks a
write touched when it commits (:meth:`BlockChecksums.update`).

Blocks rather than one checksum per write: writes come in any size, rows may be written
again, and a reader of a few rows should not have to read the whole store to trust them.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from vcs.errors import FileFormatError

__all__ = ["BlockChecksums", "block_rows_for"]

_BLOCK_BYTES = 1 << 22


def block_rows_for(row_bytes: int) -> int:
    """Rows of a block: about 4 MiB of images (at least one row)."""
    return max(1, _BLOCK_BYTES // max(1, row_bytes))


def _crc(arr: np.ndarray, lo: int, hi: int) -> int:
    # A slice of rows of a C-ordered map is contiguous: zlib reads it in place.
    return zlib.crc32(np.ascontiguousarray(arr[lo:hi]).reshape(-1).view(np.uint8).data)


class BlockChecksums:
    """The checksums of a store's complete rows.

    Parameters
    ----------
    block_rows : int
    sums : mapping of str to list of int
        Per array name, one CRC-32 per block of the complete rows.
    files : mapping of str to Path
        The array files, for messages.
    """

    def __init__(
        self, block_rows: int, sums: Mapping[str, list[int]], files: Mapping[str, Path]
    ) -> None:
        self.block_rows = int(block_rows)
        self.sums = {k: list(v) for k, v in sums.items()}
        self._files = dict(files)
        self._verified: set[tuple[str, int]] = set()

    def to_meta(self) -> dict[str, Any]:
        return {"block_rows": self.block_rows, **self.sums}

    def _span(self, block: int, complete: int) -> tuple[int, int]:
        lo = block * self.block_rows
        return lo, min(lo + self.block_rows, complete)

    def blocks(self, rows: slice | np.ndarray, complete: int) -> Iterable[int]:
        """The blocks that hold ``rows`` (a slice or row indices, all complete)."""
        if isinstance(rows, slice):
            sel = range(*rows.indices(complete))
            if not sel:
                return []
            first, last = min(sel[0], sel[-1]), max(sel[0], sel[-1])
            if abs(sel.step) <= self.block_rows:
                return range(first // self.block_rows, last // self.block_rows + 1)
            return sorted({r // self.block_rows for r in sel})
        return np.unique(np.asarray(rows) // self.block_rows).tolist()

    def verify(
        self, arrays: Mapping[str, np.ndarray], blocks: Iterable[int], complete: int
    ) -> None:
        """Check each block of each array once per opening.

        Raises
        ------
        FileFormatError
            A block whose rows do not match its checksum.
        """
        for block in blocks:
            for name, arr in arrays.items():
                if (name, block) in self._verified:
                    continue
                lo, hi = self._span(block, complete)
                if _crc(arr, lo, hi) != self.sums[name][block]:
                    raise FileFormatError(
                        f"{self._files[name]}: rows {lo}..{hi - 1} do not match their checksum "
                        "(the file was altered or damaged)"
                    )
                self._verified.add((name, block))

    def update(self, arrays: Mapping[str, np.ndarray], lo: int, hi: int, complete: int) -> None:
        """Recompute the checksums of the blocks holding rows ``lo .. hi - 1`` (just written
        and flushed) for ``complete`` rows; blocks past ``complete`` are dropped."""
        n_blocks = -(-complete // self.block_rows)
        for name, arr in arrays.items():
            sums = self.sums.setdefault(name, [])
            del sums[n_blocks:]
            sums.extend([0] * (n_blocks - len(sums)))
            first = lo // self.block_rows
            last = min(n_blocks, -(-hi // self.block_rows))
            for block in range(first, last):
                sums[block] = _crc(arr, *self._span(block, complete))
                self._verified.add((name, block))
