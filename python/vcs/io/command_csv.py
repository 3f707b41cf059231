"""The CSV of motor commands that comes with a folder of images or a video: one row of ``q``
per frame, a header row of joint names optional (:func:`read_q_csv`).

The file is read a chunk at a time, its rows converted as they come into one float64 array
that grows in place: what it takes beside that array is a few MiB, whatever its length, and
the array is refused (a :class:`~vcs.errors.FileFormatError`) before it outgrows
:func:`~vcs.io.untrusted.memory_budget`. Reading the whole text first, then its lines, then
its rows as lists of strings, took 12 bytes of memory per byte of a file of six commands a
row, and 67 per byte of one of two one-digit commands a row (2.5 GB for 38 MB).
"""

from __future__ import annotations

import codecs
import csv
import itertools
import math
import os
from collections.abc import Iterable, Iterator
from typing import BinaryIO

import numpy as np
from numpy.typing import NDArray

from vcs.errors import FileFormatError
from vcs.io.untrusted import memory_budget, open_regular

__all__ = ["read_q_csv"]

# A command row is a few numbers; a CSV of this size is not one of commands.
_MAX_CSV_BYTES = 1 << 30
#: Bytes read and decoded at a time.
_CHUNK_BYTES = 1 << 20
#: Values converted into one float64 block at a time (1 MiB of them).
_BLOCK_VALUES = 1 << 17
#: Bytes of Python objects one character of a line may become once the csv module has cut it
#: into cells ("0," is a 50-byte string and a list slot): a line is refused beyond the
#: memory budget over this.
_BYTES_PER_CHAR = 64

_Row = tuple[int, list[str]]


def read_q_csv(path: str | os.PathLike[str]) -> tuple[NDArray[np.float64], tuple[str, ...] | None]:
    """Read a CSV of motor commands, one row per image; the header row is optional.

    Returns
    -------
    q : ndarray of shape (n_rows, n_dof)
    joint_names : tuple of str or None
        The header, when the first row is not numbers.

    Raises
    ------
    FileNotFoundError
        ``path`` does not exist.
    FileFormatError
        Not a regular UTF-8 text file, ragged rows, a value that is not a finite number (line
        number given), or no rows; or commands (or one line) that would take more memory
        than :func:`~vcs.io.untrusted.memory_budget` allows (file and size given).

    Notes
    -----
    Lines are cut as ``str.splitlines`` cuts them and numbered as the csv module reads rows
    (blank rows count, and are skipped). Of several faults, the one named is the one the
    whole file decoded before its rows were read would name: a file too large, then text that
    is not UTF-8, then text that is not CSV, then the first bad row.
    """
    with open_regular(path, "CSV of commands") as fh:
        size = os.fstat(fh.fileno()).st_size
        if size > _MAX_CSV_BYTES:
            raise _too_large(path)
        room = memory_budget()
        text = _decoded(fh, path)
        lines = _split_lines(text, path, max_chars=room // _BYTES_PER_CHAR)
        return _commands(_numbered_rows(lines, path), path, room, size)


def _too_large(path: str | os.PathLike[str]) -> FileFormatError:
    return FileFormatError(f"{path}: more than {_MAX_CSV_BYTES} bytes, not a CSV of commands")


def _decoded(fh: BinaryIO, path: str | os.PathLike[str]) -> Iterator[str]:
    """The file's text a chunk at a time, decoded as ``"utf-8-sig"`` (UTF-8, a leading BOM
    dropped), named in the error as the whole file decoded at once names it."""
    decoder = codecs.getincrementaldecoder("utf-8")()
    fed = 0  # bytes given to the decoder (after the BOM, which utf-8-sig counts from)
    total = 0
    while True:
        # The first chunk holds the whole BOM if the file starts with one.
        chunk = fh.read(_CHUNK_BYTES if total else max(_CHUNK_BYTES, len(codecs.BOM_UTF8)))
        end = not chunk
        total += len(chunk)
        if total > _MAX_CSV_BYTES:  # a file that grew since it was opened
            raise _too_large(path)
        if total == len(chunk) and chunk.startswith(codecs.BOM_UTF8):
            chunk = chunk[len(codecs.BOM_UTF8) :]
        # The decoder keeps an unfinished character's bytes and counts an error from them.
        start = fed - len(decoder.getstate()[0])
        try:
            text = decoder.decode(chunk, final=end)
        except UnicodeDecodeError as e:
            _skip_rest(fh, total, path)
            raise FileFormatError(f"{path}: not UTF-8 text ({_decode_words(e, start)})") from None
        fed += len(chunk)
        if text:
            yield text
        if end:
            return


def _skip_rest(fh: BinaryIO, total: int, path: str | os.PathLike[str]) -> None:
    """Read to the end, to refuse a file too large before naming a bad byte in it."""
    while chunk := fh.read(_CHUNK_BYTES):
        total += len(chunk)
        if total > _MAX_CSV_BYTES:
            raise _too_large(path)


def _decode_words(e: UnicodeDecodeError, offset: int) -> str:
    """``str(e)`` with the positions counted from the start of the file, not of the chunk."""
    start, end = offset + e.start, offset + e.end
    if e.end == e.start + 1:
        byte = e.object[e.start]
        return (
            f"'{e.encoding}' codec can't decode byte 0x{byte:02x} in position {start}: {e.reason}"
        )
    return f"'{e.encoding}' codec can't decode bytes in position {start}-{end - 1}: {e.reason}"


def _ends_line(piece: str) -> bool:
    return len(piece.splitlines()[0]) < len(piece)


def _split_lines(
    texts: Iterable[str], path: str | os.PathLike[str], *, max_chars: int
) -> Iterator[str]:
    """The lines of the texts put together, without their ends, cut as ``str.splitlines``
    cuts the whole text, though they come a chunk at a time.

    Two things join across chunks: a line that goes on into the next chunk (held until it
    ends, refused beyond ``max_chars``), and ``"\\r\\n"``, one line end that a chunk may cut
    after its ``"\\r"`` (held back until the next chunk says which it is).
    """
    held: list[str] = []  # the start of a line not yet ended; no line break in it
    n_held = 0
    cr = False
    for chunk in texts:
        text = "\r" + chunk if cr else chunk
        cr = text.endswith("\r")
        pieces = (text[:-1] if cr else text).splitlines(keepends=True)
        rest = pieces.pop() if pieces and not _ends_line(pieces[-1]) else None
        for piece in pieces:
            line = piece.splitlines()[0]
            if held:
                line = "".join(held) + line
                held, n_held = [], 0
            yield line
        if rest is not None:
            held.append(rest)
            n_held += len(rest)
            if n_held > max_chars:
                raise FileFormatError(
                    f"{path}: a line of more than {max_chars} characters would take more "
                    "memory than this process can give it"
                )
    if held or cr:  # the last line, unended, or ended by a "\r" that was held back
        yield "".join(held)


def _numbered_rows(lines: Iterator[str], path: str | os.PathLike[str]) -> Iterator[_Row]:
    """The CSV rows that hold something, each with its number as the csv module counts rows
    (from 1, blank rows included)."""
    reader = csv.reader(lines)
    number = 0
    while True:
        try:
            row = next(reader)
        except StopIteration:
            return
        except csv.Error as e:
            # Text that is not UTF-8 further on is named first, as when the whole file was
            # decoded before it was parsed: read (and decode) the rest.
            for _ in lines:
                pass
            raise FileFormatError(f"{path}: not a CSV ({e})") from None
        number += 1
        if row and any(c.strip() for c in row):
            yield number, row


def _is_numbers(row: list[str]) -> bool:
    try:
        [float(c) for c in row]
    except ValueError:
        return False
    return True


def _commands(
    rows: Iterator[_Row], path: str | os.PathLike[str], room: int, size: int
) -> tuple[NDArray[np.float64], tuple[str, ...] | None]:
    """The commands of the rows and the header, if the first row is not numbers."""
    first = next(rows, None)
    if first is None:
        raise FileFormatError(f"{path} has no rows")
    header = None
    if not _is_numbers(first[1]):
        header = tuple(c.strip() for c in first[1])
        first = next(rows, None)
        if first is None:
            raise FileFormatError(f"{path} has a header but no rows")
    width = len(header) if header is not None else len(first[1])
    table = _Rows(width, room, f"{path} ({size} bytes)")
    fault = None
    # itertools.chain, not a generator: breaking out must not close ``rows``, read on below.
    for line, row in itertools.chain([first], rows):
        try:
            table.append(_row_values(path, line, row, width))
        except FileFormatError as e:
            fault = e
            break
    if fault is not None:
        # As for a CSV error: text further on that is not UTF-8 or not CSV is named first.
        for _ in rows:
            pass
        raise fault
    return table.array(), header


def _row_values(path: str | os.PathLike[str], line: int, row: list[str], width: int) -> list[float]:
    if len(row) != width:
        raise FileFormatError(f"{path}, line {line}: {len(row)} values, expected {width}")
    try:
        values = [float(c) for c in row]
    except ValueError as e:
        raise FileFormatError(f"{path}, line {line}: {e}") from None
    if not all(map(math.isfinite, values)):
        raise FileFormatError(f"{path}, line {line}: values must be finite")
    return values


class _Rows:
    """Rows of floats gathered into one float64 array that grows by a quarter as they come,
    refused beyond ``room`` bytes, so that the file's text never has to be held.

    The array grows in place (``ndarray.resize``: ``realloc``, which moves the pages of a
    large block rather than copying them), so the memory held is the rows' own and never
    twice that, as gathering blocks to join at the end would be.
    """

    def __init__(self, width: int, room: int, what: str) -> None:
        self._width = width
        self._room = room
        self._what = what
        self._max_rows = room // (8 * width)
        self._block_rows = max(1, _BLOCK_VALUES // width)
        self._rows = 0  # rows taken, in the array or pending
        self._stored = 0  # rows in the array
        self._pending: list[float] = []
        self._array = np.empty((0, width), dtype=np.float64)

    def append(self, values: list[float]) -> None:
        if self._rows >= self._max_rows:
            raise FileFormatError(
                f"{self._what}: its commands would take more than the {self._room} bytes of "
                f"memory this process can give them (past row {self._rows} of "
                f"{self._width} values)"
            )
        self._pending.extend(values)
        self._rows += 1
        if self._rows - self._stored >= self._block_rows:
            self._store()

    def _store(self) -> None:
        """Convert the pending rows (a list is 32 bytes a value) into the array (8)."""
        block = np.array(self._pending, dtype=np.float64).reshape(-1, self._width)
        self._pending = []
        end = self._stored + len(block)
        if end > len(self._array):
            grown = max(end, len(self._array) * 5 // 4 + self._block_rows)
            self._array.resize((min(grown, self._max_rows), self._width), refcheck=False)
        self._array[self._stored : end] = block
        self._stored = end

    def array(self) -> NDArray[np.float64]:
        """The rows as one ``(n_rows, width)`` array, cut to its length."""
        if self._pending:
            self._store()
        self._array.resize((self._rows, self._width), refcheck=False)
        return self._array
