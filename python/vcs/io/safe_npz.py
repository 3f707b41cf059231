"""Reading ``.npz`` archives from strangers without trusting them, and writing them.

Both vcs archive formats (the i-representation, :mod:`vcs.irep.file_format`, and the
sightings, :mod:`vcs.io.sightings`) are zip files of ``.npy`` members. A file may come from
anyone, so :class:`SafeArchive` never lets numpy or :mod:`zipfile` decide what to allocate:

* only a regular file is opened (:func:`vcs.io.untrusted.open_regular`): a folder, a FIFO
  or a device is refused, not waited on;
* each member's ``.npy`` header is parsed here, by a strict pattern of the one form numpy
  writes (``{'descr': ..., 'fortran_order': ..., 'shape': (...), }``), never evaluated;
* only the dtypes the caller names are accepted: plain numbers and unicode text, never
  objects, so nothing in a file is unpickled or executed;
* a member's declared size must agree with its ``.npy`` header and with what deflate can
  expand its compressed bytes to (a zip bomb lies about one of them), and all members
  together must fit the memory budget (:func:`vcs.io.untrusted.memory_budget`), before
  anything is allocated; an array is then read into its own buffer, chunk by chunk, with no
  second copy;
* each member is read to its end, so the zip layer checks its CRC-32; a caller that knows
  a member's checksum (the i-representation's header lists them) has it checked too;
* every failure of the zip or deflate layers, whatever its exception, becomes a
  :class:`~vcs.errors.FileFormatError` naming the file and the member.
"""

from __future__ import annotations

import io
import os
import re
import struct
import zipfile
import zlib
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, BinaryIO

import numpy as np
from numpy.typing import NDArray

from vcs.errors import FileFormatError
from vcs.io.atomic import atomic_write
from vcs.io.untrusted import memory_budget, open_regular

__all__ = [
    "NpyHeader",
    "SafeArchive",
    "array_crc32",
    "read_npy_header",
    "write_npz",
    "ZIP_SIGNATURE",
]

ZIP_SIGNATURE = b"PK\x03\x04"

# Deflate expands at most about 1032:1; a member claiming more is lying about its size.
_DEFLATE_MAX_RATIO = 1032
_NPY_MAGIC = b"\x93NUMPY"
# numpy pads headers to 64 bytes; a header beyond this is not one numpy wrote.
_MAX_NPY_HEADER = 1 << 16
# numpy's own limit: an array of more dimensions cannot be made.
_MAX_NDIM = 64
_NPY_HEADER = re.compile(
    r"\{'descr': '(?P<descr>[<>|=][a-zA-Z]\d*)', 'fortran_order': (?P<fortran>True|False), "
    r"'shape': \((?P<shape>(?:\d+, ?)*\d*)\), \} *\n?"
)
# Arrays are read through a buffer of this size: large enough to keep zlib busy, small
# beside any budget.
_CHUNK = 1 << 20
# What the zip and deflate layers raise on a damaged or hostile archive: an unknown
# compression method or zip version is NotImplementedError, an encrypted member
# RuntimeError, a short extra field struct.error, a bad CRC BadZipFile.
_DAMAGED = (
    zipfile.BadZipFile,
    zipfile.LargeZipFile,
    EOFError,
    OSError,
    KeyError,
    IndexError,
    ValueError,
    OverflowError,
    struct.error,
    zlib.error,
    NotImplementedError,
    RuntimeError,
)


@dataclass(frozen=True)
class NpyHeader:
    """What a ``.npy`` member's header declares."""

    dtype: np.dtype[Any]
    shape: tuple[int, ...]
    fortran: bool

    @property
    def n_bytes(self) -> int:
        """Bytes of data the header announces (Python integers: no overflow)."""
        n = self.dtype.itemsize
        for s in self.shape:
            n *= s
        return n


def read_npy_header(fh: IO[bytes], what: str) -> NpyHeader:
    """The header of the ``.npy`` data at ``fh``'s position, parsed by the one pattern numpy
    writes; ``fh`` is left at the start of the data."""
    magic = fh.read(8)
    if len(magic) != 8 or magic[:6] != _NPY_MAGIC:
        raise FileFormatError(f"{what}: not a readable .npy (no .npy magic)")
    major = magic[6]
    size_bytes = {1: 2, 2: 4, 3: 4}.get(major)
    if size_bytes is None:
        raise FileFormatError(f"{what}: .npy format version {major}.{magic[7]} is not supported")
    length = int.from_bytes(fh.read(size_bytes), "little")
    if length > _MAX_NPY_HEADER:
        raise FileFormatError(f"{what}: .npy header of {length} bytes is implausibly large")
    raw = fh.read(length)
    try:
        text = raw.decode("latin1" if major < 3 else "utf-8")
    except UnicodeDecodeError as exc:
        raise FileFormatError(f"{what}: .npy header is not text ({exc})") from None
    m = _NPY_HEADER.fullmatch(text)
    if len(raw) != length or m is None:
        raise FileFormatError(f"{what}: .npy header {text[:80]!r} is not of the form numpy writes")
    try:
        dtype = np.dtype(m["descr"])
    except TypeError:
        raise FileFormatError(f"{what}: unknown dtype {m['descr']!r}") from None
    shape = tuple(int(s) for s in m["shape"].replace(" ", "").split(",") if s)
    if len(shape) > _MAX_NDIM:
        raise FileFormatError(f"{what}: .npy header declares {len(shape)} dimensions")
    return NpyHeader(dtype, shape, m["fortran"] == "True")


def array_crc32(arr: NDArray[Any]) -> int:
    """CRC-32 of an array's bytes in C order (what :meth:`SafeArchive.read` checks)."""
    data = np.ascontiguousarray(arr)
    return zlib.crc32(data.reshape(-1).view(np.uint8).data) if data.nbytes else 0


@contextmanager
def _zip_layer(what: str, kind: str) -> Iterator[None]:
    """Whatever the zip and deflate layers raise inside becomes a FileFormatError."""
    try:
        yield
    except FileFormatError:
        raise
    except _DAMAGED as exc:
        raise FileFormatError(f"{what}: truncated or corrupt {kind} ({exc!r})") from None


class SafeArchive:
    """An ``.npz`` archive opened for reading without trusting its content.

    Use :meth:`open` as a context manager.

    Parameters
    ----------
    zf : zipfile.ZipFile
    what : str
        How messages name the file (its path).
    kind : str
        What the file should be, for messages ("vcs sightings file").
    budget : int
        Bytes all members may expand to together.
    """

    def __init__(self, zf: zipfile.ZipFile, what: str, kind: str, budget: int) -> None:
        self._zf = zf
        self.what = what
        self.kind = kind
        infos: dict[str, zipfile.ZipInfo] = {}
        for info in zf.infolist():
            if not info.filename.endswith(".npy") or info.filename in infos:
                raise FileFormatError(
                    f"{what}: not a {kind} (it holds {info.filename!r}, which is not one "
                    "array or is there twice)"
                )
            if info.flag_bits & 0x1:
                raise FileFormatError(f"{what}: member {info.filename} is encrypted")
            if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
                raise FileFormatError(
                    f"{what}: member {info.filename} uses compression method "
                    f"{info.compress_type}; vcs files are stored or deflated"
                )
            stored = info.compress_type == zipfile.ZIP_STORED
            if (stored and info.file_size != info.compress_size) or (
                info.file_size > _DEFLATE_MAX_RATIO * info.compress_size + 4096
            ):
                raise FileFormatError(
                    f"{what}: member {info.filename} claims {info.file_size} bytes from "
                    f"{info.compress_size} {'stored' if stored else 'compressed'} (more than "
                    "the file can hold)"
                )
            infos[info.filename] = info
        total = sum(i.file_size for i in infos.values())
        if total > budget:
            raise FileFormatError(
                f"{what}: its arrays would take {total} bytes, above the {budget} bytes this "
                "process may give one file (half the memory it can still allocate)"
            )
        self._infos = {name[: -len(".npy")]: info for name, info in infos.items()}

    @classmethod
    @contextmanager
    def open(
        cls, path: str | os.PathLike[str], kind: str, *, budget: int | None = None
    ) -> Iterator[SafeArchive]:
        """Open ``path``; its members together may expand to ``budget`` bytes (default
        :func:`vcs.io.untrusted.memory_budget`).

        Raises
        ------
        FileNotFoundError
            ``path`` does not exist.
        FileFormatError
            ``path`` is a folder or not a regular file, not a zip archive, or damaged.
        """
        path = Path(path)
        what = str(path)
        with open_regular(path, kind) as fh:
            if fh.read(4) != ZIP_SIGNATURE:
                raise FileFormatError(f"{what}: not a {kind} (no .npz/zip signature)")
            fh.seek(0)
            with _zip_layer(what, kind):
                zf = zipfile.ZipFile(fh)
            with zf:
                yield cls(zf, what, kind, memory_budget() if budget is None else budget)

    @property
    def names(self) -> frozenset[str]:
        """Member names, without the ``.npy`` suffix."""
        return frozenset(self._infos)

    def _info(self, name: str) -> zipfile.ZipInfo:
        if name not in self._infos:
            raise FileFormatError(f"{self.what}: {self.kind} lacks the member {name!r}")
        return self._infos[name]

    def header(self, name: str) -> NpyHeader:
        """The member's ``.npy`` header, read without reading its data."""
        where = f"{self.what}: member {name}"
        with _zip_layer(where, self.kind), self._zf.open(self._info(name)) as fh:
            return read_npy_header(fh, where)

    def read(
        self,
        name: str,
        dtype: str | tuple[str, ...],
        shape: tuple[int, ...] | None = None,
        *,
        crc32: int | None = None,
    ) -> NDArray[Any]:
        """The member as an array, after checking its header against ``dtype`` (one or
        several ``numpy`` dtype strings, such as ``"<f8"``) and ``shape`` (None: any) and its
        stored size against the header; only then is the array allocated. ``crc32``, when
        given, is checked against the data (:func:`array_crc32`)."""
        info = self._info(name)
        allowed = (dtype,) if isinstance(dtype, str) else dtype
        where = f"{self.what}: member {name}"
        with _zip_layer(where, self.kind), self._zf.open(info) as fh:
            head = read_npy_header(fh, where)
            if head.dtype.str not in allowed and not (
                head.dtype.kind == "U" and any(a.endswith("U") for a in allowed)
            ):
                raise FileFormatError(
                    f"{where} has dtype {head.dtype.str}; a {self.kind} holds {'/'.join(allowed)} "
                    "there (objects and pickles are refused)"
                )
            if head.fortran or (shape is not None and head.shape != shape):
                raise FileFormatError(
                    f"{where} is {head.dtype.str} {head.shape}"
                    f"{' (Fortran order)' if head.fortran else ''}; expected {shape}"
                )
            n_bytes = head.n_bytes
            if info.file_size - fh.tell() != n_bytes:
                raise FileFormatError(
                    f"{where} holds {info.file_size - fh.tell()} data bytes, its shape "
                    f"needs {n_bytes}"
                )
            arr = np.empty(head.shape, head.dtype)
            crc = self._fill(fh, arr, n_bytes, where)
            # Reading past the end lets the zip layer compare the member's CRC-32.
            if fh.read(1):
                raise FileFormatError(f"{where} holds more data than its header says")
        if crc32 is not None and crc != crc32:
            raise FileFormatError(f"{where} does not match its checksum (the file was altered)")
        if head.dtype.kind == "U" and arr.nbytes:
            # numpy stores UCS-4; a code point beyond unicode fails only when read as str.
            if int(arr.reshape(-1).view(f"{arr.dtype.byteorder}u4").max()) > 0x10FFFF:
                raise FileFormatError(f"{where} holds characters that are not unicode")
        return arr

    @staticmethod
    def _fill(fh: IO[bytes], arr: NDArray[Any], n_bytes: int, where: str) -> int:
        """Read ``n_bytes`` into ``arr``'s own memory; returns their CRC-32."""
        crc = 0
        if n_bytes == 0:
            return crc
        buf = arr.reshape(-1).view(np.uint8).data
        pos = 0
        while pos < n_bytes:
            chunk = fh.read(min(_CHUNK, n_bytes - pos))
            if not chunk:
                raise FileFormatError(f"{where} is truncated")
            buf[pos : pos + len(chunk)] = chunk
            crc = zlib.crc32(chunk, crc)
            pos += len(chunk)
        return crc

    def read_bytes(self, name: str, max_bytes: int, *, crc32: int | None = None) -> bytes:
        """A one-dimensional uint8 member (a JSON header, say) of at most ``max_bytes``."""
        head = self.header(name)
        if head.dtype.str != "|u1" or len(head.shape) != 1:
            raise FileFormatError(
                f"{self.what}: member {name} is {head.dtype} {head.shape}, not bytes"
            )
        if head.shape[0] > max_bytes:
            raise FileFormatError(
                f"{self.what}: member {name} of {head.shape[0]} bytes is implausibly large"
            )
        return self.read(name, "|u1", crc32=crc32).tobytes()

    def read_text(self, name: str, max_chars: int = 256) -> str:
        """A unicode scalar member (a format marker, say)."""
        head = self.header(name)
        if head.dtype.kind != "U" or head.shape != () or head.dtype.itemsize > 4 * max_chars:
            raise FileFormatError(
                f"{self.what}: member {name} is {head.dtype} {head.shape}, not a short text"
            )
        return str(self.read(name, head.dtype.str, ())[()])

    def read_int(self, name: str) -> int:
        """An integer scalar member (a format version, say)."""
        head = self.header(name)
        if head.dtype.kind not in "iu" or head.shape != ():
            raise FileFormatError(
                f"{self.what}: member {name} is {head.dtype} {head.shape}, not an integer"
            )
        return int(self.read(name, head.dtype.str, ())[()])


def write_npz(
    path: str | os.PathLike[str], members: Mapping[str, NDArray[Any]], *, deflate: bool = True
) -> Path:
    """Write ``members`` as a deflated ``.npz`` (readable by ``numpy.load`` with
    ``allow_pickle=False``), atomically; member order is kept. ``deflate=False`` stores
    them as they are (a file written to be read back soon, where deflate costs more time
    than the bytes it saves)."""
    method = zipfile.ZIP_DEFLATED if deflate else zipfile.ZIP_STORED

    def write(fh: BinaryIO) -> None:
        with zipfile.ZipFile(fh, "w", compression=method) as zf:
            for name, arr in members.items():
                buf = io.BytesIO()
                np.lib.format.write_array(buf, np.ascontiguousarray(arr), allow_pickle=False)
                zf.writestr(f"{name}.npy", buf.getvalue())

    return atomic_write(path, write)
