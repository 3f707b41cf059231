"""Reading ``.npz`` archives from strangers without trusting them, and writing them.

Both vcs archive formats (the i-representation, :mod:`vcs.irep.file_format`, and the
sightings, :mod:`vcs.io.sightings`) are zip files of ``.npy`` members. A file may come from
anyone, so :class:`SafeArchive` never lets numpy or :mod:`zipfile` decide what to allocate:

* each member's ``.npy`` header is parsed here, by a strict pattern of the one form numpy
  writes (``{'descr': ..., 'fortran_order': ..., 'shape': (...), }``), never evaluated;
* only the dtypes the caller names are accepted: plain numbers and unicode text, never
  objects, so nothing in a file is unpickled or executed;
* a member's declared size must agree with its ``.npy`` header, with what deflate can expand
  its compressed bytes to (a zip bomb lies about one of them), and with a budget for the
  whole archive, before anything is allocated;
* every failure of the zip or deflate layers, whatever its exception, becomes a
  :class:`~vcs.errors.FileFormatError` naming the file.
"""

from __future__ import annotations

import io
import os
import re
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

__all__ = ["NpyHeader", "SafeArchive", "read_npy_header", "write_npz", "ZIP_SIGNATURE"]

ZIP_SIGNATURE = b"PK\x03\x04"

# Deflate expands at most about 1032:1; a member claiming more is lying about its size.
_DEFLATE_MAX_RATIO = 1032
_NPY_MAGIC = b"\x93NUMPY"
# numpy pads headers to 64 bytes; a header beyond this is not one numpy wrote.
_MAX_NPY_HEADER = 1 << 16
_NPY_HEADER = re.compile(
    r"\{'descr': '(?P<descr>[<>|=][a-zA-Z]\d*)', 'fortran_order': (?P<fortran>True|False), "
    r"'shape': \((?P<shape>(?:\d+, ?)*\d*)\), \} *\n?"
)
# What the zip and deflate layers raise on a damaged or hostile archive (an unknown
# compression method is NotImplementedError, an encrypted member RuntimeError).
_DAMAGED = (
    zipfile.BadZipFile,
    zipfile.LargeZipFile,
    EOFError,
    OSError,
    KeyError,
    ValueError,
    OverflowError,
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
        raise FileFormatError(f"{what}: .npy header is not text ({exc})") from exc
    m = _NPY_HEADER.fullmatch(text)
    if len(raw) != length or m is None:
        raise FileFormatError(f"{what}: .npy header {text[:80]!r} is not of the form numpy writes")
    try:
        dtype = np.dtype(m["descr"])
    except TypeError as exc:
        raise FileFormatError(f"{what}: unknown dtype {m['descr']!r}") from exc
    shape = tuple(int(s) for s in m["shape"].replace(" ", "").split(",") if s)
    return NpyHeader(dtype, shape, m["fortran"] == "True")


class SafeArchive:
    """An ``.npz`` archive opened for reading without trusting its content.

    Use :meth:`open` as a context manager; every damaged-archive exception raised inside the
    ``with`` block becomes a :class:`~vcs.errors.FileFormatError` naming the file.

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
            if info.file_size > _DEFLATE_MAX_RATIO * info.compress_size + 4096:
                raise FileFormatError(
                    f"{what}: member {info.filename} claims {info.file_size} bytes from "
                    f"{info.compress_size} compressed (more than deflate can expand)"
                )
            infos[info.filename] = info
        total = sum(i.file_size for i in infos.values())
        if total > budget:
            raise FileFormatError(
                f"{what}: members expand to {total} bytes, above the {budget}-byte budget "
                "for a file of this size"
            )
        self._infos = {name[: -len(".npy")]: info for name, info in infos.items()}

    @classmethod
    @contextmanager
    def open(
        cls, path: str | os.PathLike[str], kind: str, *, max_ratio: int = _DEFLATE_MAX_RATIO
    ) -> Iterator[SafeArchive]:
        """Open ``path``; members together may expand to ``max_ratio`` times its size.

        Raises
        ------
        FileNotFoundError
            ``path`` does not exist.
        FileFormatError
            ``path`` is a folder, not a zip archive, or damaged.
        """
        path = Path(path)
        what = str(path)
        if path.is_dir():
            raise FileFormatError(f"{what}: is a folder, not a {kind}")
        with open(path, "rb") as fh:
            if fh.read(4) != ZIP_SIGNATURE:
                raise FileFormatError(f"{what}: not a {kind} (no .npz/zip signature)")
            size = fh.seek(0, io.SEEK_END)
            fh.seek(0)
            try:
                with zipfile.ZipFile(fh) as zf:
                    yield cls(zf, what, kind, max_ratio * size + (1 << 20))
            except FileFormatError:
                raise
            except _DAMAGED as exc:
                raise FileFormatError(f"{what}: truncated or corrupt {kind} ({exc!r})") from exc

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
        with self._zf.open(self._info(name)) as fh:
            return read_npy_header(fh, f"{self.what}: member {name}")

    def read(
        self, name: str, dtype: str | tuple[str, ...], shape: tuple[int, ...] | None = None
    ) -> NDArray[Any]:
        """The member as an array, after checking its header against ``dtype`` (one or
        several ``numpy`` dtype strings, such as ``"<f8"``) and ``shape`` (None: any) and its
        stored size against the header; only then is the array allocated."""
        info = self._info(name)
        allowed = (dtype,) if isinstance(dtype, str) else dtype
        where = f"{self.what}: member {name}"
        with self._zf.open(info) as fh:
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
            data = fh.read(n_bytes)
        if len(data) != n_bytes:
            raise FileFormatError(f"{where} is truncated")
        return np.frombuffer(data, dtype=head.dtype).reshape(head.shape).copy()

    def read_bytes(self, name: str, max_bytes: int) -> bytes:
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
        return self.read(name, "|u1").tobytes()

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


def write_npz(path: str | os.PathLike[str], members: Mapping[str, NDArray[Any]]) -> Path:
    """Write ``members`` as a deflated ``.npz`` (readable by ``numpy.load`` with
    ``allow_pickle=False``), atomically; member order is kept."""

    def write(fh: BinaryIO) -> None:
        with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for name, arr in members.items():
                buf = io.BytesIO()
                np.lib.format.write_array(buf, np.ascontiguousarray(arr), allow_pickle=False)
                zf.writestr(f"{name}.npy", buf.getvalue())

    return atomic_write(path, write)
