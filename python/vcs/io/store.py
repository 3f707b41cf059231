"""Sightings on disk, in chunks: many sightings without holding them in memory at once.

:class:`vcs.world.Sightings` keeps every image in memory and saves them as one compressed
``.npz``; 200000 64x64 RGB sightings are 2.5 GB of pixels, more than a small machine should
hold beside the k-NN search. A :class:`SightingStore` is a folder of uncompressed ``.npy``
files that numpy maps into memory (:class:`numpy.memmap`): a reader touches only the pages of
the rows it reads, and a writer fills the store chunk by chunk (:func:`sample_to_store`).

Folder layout (format version 2; version-1 stores, without checksums, are read too):

``images.npy``
    ``(N,) + image_shape`` uint8: ``(N, H, W, 3)`` for one camera, ``(N, n_cameras, H, W, 3)``
    for several (the layout of :class:`vcs.world.Sightings`).
``q.npy``
    ``(N, n_dof)`` float64, the motor command of each sighting.
``masks.npy`` (optional)
    Robot silhouettes packed by :func:`vcs.sense.pack_masks`: ``(N, n_words)`` uint64 for
    one camera, ``(N, n_cameras, n_words)`` for several.
``meta.json``
    ``format`` (``"vcs-sighting-store"``), ``version``, ``n``, ``image_shape``, ``n_dof``,
    ``joint_names``, ``camera_names``, ``mask_words`` (null without masks), ``complete`` (rows
    ``0 .. complete - 1`` are written), ``sampling`` (what :func:`sample_to_store` needs to
    resume; null for a store filled by hand), ``checksums`` (the CRC-32 of every block of
    complete rows of each array, :mod:`vcs.io.store_checksums`) and ``meta_crc32`` (the
    metadata's own, :mod:`vcs.io.store_meta`).

A store may come from anyone: :meth:`SightingStore.open` checks the metadata field by field
and against its checksum, parses each ``.npy`` header itself and checks the file holds the
bytes the header declares (in Python integers: no size overflows), and maps the arrays with
the offsets and shapes it checked, never numpy's own header parser. Reads through
:meth:`SightingStore.to_sightings` and :meth:`SightingStore.silhouettes` check the blocks
they touch against their checksums (:meth:`SightingStore.verify` checks all); the memory maps
themselves (:attr:`SightingStore.images`, ...) are the raw files. A version-1 store has no
checksums (:attr:`SightingStore.verified` is False); writing to it records them for every
complete row and makes it version 2.

Rows are committed in order: a chunk's arrays are flushed to disk before ``meta.json`` is
replaced (atomically, :func:`vcs.io.atomic.atomic_write`) with the larger ``complete``, so a crash
can leave unwritten rows beyond ``complete`` but never a ``complete`` that claims them.
Committed rows written again keep their old bytes in an undo journal until the rewrite
commits (``rewrite-undo.npz``, :mod:`vcs.io.store_journal`); a store opened after a rewrite
was cut short gets them back.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs._memory import require_memory
from vcs.errors import FileFormatError, InputError
from vcs.io.safe_npz import read_npy_header
from vcs.io.sightings import Sightings
from vcs.io.store_checksums import BlockChecksums, block_rows_for
from vcs.io.store_journal import discard_undo, roll_back, save_undo
from vcs.io.store_meta import META as _META
from vcs.io.store_meta import (
    STORE_FORMAT,
    STORE_VERSION,
    check_image_shape,
    check_meta_crc32,
    mask_words,
    meta_crc32,
    read_meta,
    write_meta,
)
from vcs.io.untrusted import checked_path, memory_budget, open_regular
from vcs.sense.masks import pack_masks, unpack_masks

__all__ = ["SightingStore", "STORE_FORMAT", "STORE_VERSION"]

_FILES = {"images": "images.npy", "q": "q.npy", "masks": "masks.npy"}


def _npy_header(path: Path) -> tuple[tuple[int, ...], bool, np.dtype, int]:
    """Shape, Fortran order, dtype and data offset of a ``.npy`` file, from its header."""
    with open_regular(path, "sighting store's array file") as fh:
        try:
            head = read_npy_header(fh, str(path))
            return head.shape, head.fortran, head.dtype, fh.tell()
        except OSError as e:
            raise FileFormatError(f"{path}: not a readable .npy file ({e})") from None


def _map(
    path: Path, dtype: np.dtype, shape: tuple[int, ...], offset: int, mode: Literal["r", "r+"]
) -> np.memmap:
    """The array file mapped with the dtype, shape and offset :meth:`SightingStore.open`
    checked. The mapping itself can fail for a file too large for the address space left
    (a sparse file claiming terabytes, or a limit set by ``ulimit -v``)."""
    try:
        return np.memmap(path, dtype=dtype, mode=mode, offset=offset, shape=shape)
    except (OSError, ValueError, OverflowError) as e:
        raise FileFormatError(f"{path}: cannot be mapped into memory ({e})") from None


class SightingStore:
    """A folder of sightings on disk, read and written through memory maps.

    Make one with :meth:`create` (or :func:`sample_to_store`), open one with :meth:`open`;
    the constructor is not meant to be called directly.

    Attributes
    ----------
    folder : pathlib.Path
        The store's folder.
    images : numpy.memmap of uint8, shape (n,) + image_shape
        All rows, written or not; rows ``>= complete`` hold zeros or leftovers.
    q : numpy.memmap of float64, shape (n, n_dof)
        The motor commands.
    masks : numpy.memmap of uint64 or None
        Packed silhouettes, ``(n, n_words)`` or ``(n, n_cameras, n_words)``; None when the
        store has none.
    mode : {"r", "r+"}
        Read-only, or read-write.
    """

    def __init__(
        self,
        folder: Path,
        meta: dict[str, Any],
        mode: Literal["r", "r+"],
        offsets: dict[str, int],
    ) -> None:
        self.folder = folder
        self.mode = mode
        self._meta = meta
        maps = {
            name: _map(folder / _FILES[name], dtype, shape, offsets[name], mode)
            for name, (dtype, shape) in self._expected(meta).items()
        }
        self.images: np.memmap = maps["images"]
        self.q: np.memmap = maps["q"]
        self.masks: np.memmap | None = maps.get("masks")
        files = {name: folder / _FILES[name] for name in maps}
        sums = meta.get("checksums")
        self._sums = (
            BlockChecksums(sums["block_rows"], {k: sums[k] for k in maps}, files)
            if sums is not None
            else None
        )
        # Rows written since the last commit, whose checksums the commit recomputes.
        self._dirty: tuple[int, int] | None = None

    # -- making and opening --------------------------------------------------------------

    @classmethod
    def create(
        cls,
        folder: str | os.PathLike[str],
        n: int,
        image_shape: Sequence[int],
        n_dof: int,
        *,
        joint_names: Sequence[str] | None = None,
        camera_names: Sequence[str] = ("camera",),
        masks: bool = False,
    ) -> SightingStore:
        """Make an empty store for ``n`` sightings (no row is complete yet).

        The ``.npy`` files are created at full size (sparse where the file system allows,
        so an empty store takes little disk until written); ``meta.json`` is written last, so
        a crash during creation leaves a folder that is not (yet) a store.

        Parameters
        ----------
        folder : path-like
            Where to put the store; created if missing. It must not hold a store already.
        n : int
            Number of sightings, at least 1.
        image_shape : sequence of int
            ``(H, W, 3)`` for one camera, ``(n_cameras, H, W, 3)`` for several.
        n_dof : int
            Motor commands per sighting.
        joint_names : sequence of str, optional
            One per joint; default ``("q0", "q1", ...)``.
        camera_names : sequence of str, default ("camera",)
            One per camera, distinct.
        masks : bool, default False
            Keep packed robot silhouettes beside the images (``masks.npy``).

        Returns
        -------
        SightingStore
            Open for writing (mode ``"r+"``).

        Raises
        ------
        InputError
            Bad sizes, shapes or names.
        FileExistsError
            ``folder`` already holds a store.
        """
        folder = checked_path(folder, "sighting store")
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise InputError(f"n must be a positive integer, got {n!r}")
        if isinstance(n_dof, bool) or not isinstance(n_dof, int | np.integer) or n_dof < 1:
            raise InputError(f"n_dof must be a positive integer, got {n_dof!r}")
        cams = tuple(str(c) for c in camera_names)
        if not cams or len(set(cams)) != len(cams):
            raise InputError(f"camera_names must be distinct and non-empty, got {cams}")
        shape = check_image_shape(image_shape, len(cams))
        joints = (
            tuple(f"q{i}" for i in range(int(n_dof)))
            if joint_names is None
            else tuple(str(j) for j in joint_names)
        )
        if len(joints) != int(n_dof):
            raise InputError(f"{len(joints)} joint_names for n_dof = {n_dof}")
        if (folder / _META).exists():
            raise FileExistsError(f"{folder} already holds a sighting store")
        folder.mkdir(parents=True, exist_ok=True)
        n = int(n)
        meta: dict[str, Any] = {
            "format": STORE_FORMAT,
            "version": STORE_VERSION,
            "n": n,
            "image_shape": list(shape),
            "n_dof": int(n_dof),
            "joint_names": list(joints),
            "camera_names": list(cams),
            "mask_words": mask_words(shape) if masks else None,
            "complete": 0,
            "sampling": None,
            "checksums": {
                "block_rows": block_rows_for(math.prod(shape)),
                "images": [],
                "q": [],
                **({"masks": []} if masks else {}),
            },
        }
        offsets = {}
        for name, (dtype, full) in cls._expected(meta).items():
            mm = np.lib.format.open_memmap(folder / _FILES[name], "w+", dtype, full)
            offsets[name] = mm.offset
            mm.flush()
            del mm
        meta = write_meta(folder, meta)
        return cls(folder, meta, "r+", offsets)

    @classmethod
    def open(cls, folder: str | os.PathLike[str], mode: Literal["r", "r+"] = "r") -> SightingStore:
        """Open a store, checking ``meta.json`` against the ``.npy`` files.

        Nothing is read beyond the headers: the arrays are memory maps, whose rows are
        checked against their checksums when :meth:`to_sightings` or :meth:`silhouettes`
        first reads them.

        Parameters
        ----------
        folder : path-like
        mode : {"r", "r+"}, default "r"
            ``"r+"`` to write (:meth:`write`).

        Raises
        ------
        FileNotFoundError
            ``folder`` holds no ``meta.json``.
        FileFormatError
            ``folder`` is a file; ``meta.json`` is not a regular file, not JSON, not a
            store's, of another version, inconsistent or not matching its checksum; an array
            file is missing, not a regular file, not a ``.npy``, of another shape or dtype
            than ``meta.json`` says, truncated, or cannot be mapped into memory.
        """
        if mode not in ("r", "r+"):
            raise InputError(f"mode must be 'r' or 'r+', got {mode!r}")
        folder = checked_path(folder, "sighting store")
        if folder.exists() and not folder.is_dir():
            raise FileFormatError(f"{folder}: is a file, not a sighting store (a folder)")
        meta = read_meta(folder)
        offsets = {}
        for name, (dtype, shape) in cls._expected(meta).items():
            file = folder / _FILES[name]
            if not os.path.lexists(file):
                raise FileFormatError(f"{folder}: {_FILES[name]} is missing")
            got_shape, fortran, got_dtype, offset = _npy_header(file)
            if got_shape != shape or got_dtype != dtype or fortran:
                raise FileFormatError(
                    f"{file}: holds {got_dtype} {got_shape}"
                    f"{' (Fortran order)' if fortran else ''}; {_META} says {dtype} {shape}"
                )
            # Python integers: n * H * W * 3 cannot wrap around as numpy's int64 would.
            size = offset + math.prod(shape) * dtype.itemsize
            if file.stat().st_size < size:
                raise FileFormatError(
                    f"{file}: truncated ({file.stat().st_size} bytes, header says {size})"
                )
            offsets[name] = offset
        check_meta_crc32(meta, folder / _META)
        # A rewrite of committed rows cut short before its commit: its old rows back first.
        arrays = {
            name: (folder / _FILES[name], dtype, shape, offsets[name])
            for name, (dtype, shape) in cls._expected(meta).items()
        }
        roll_back(folder, meta, arrays)
        return cls(folder, meta, mode, offsets)

    @staticmethod
    def _expected(meta: dict[str, Any]) -> dict[str, tuple[np.dtype, tuple[int, ...]]]:
        """dtype and shape of each array file, as ``meta.json`` describes them."""
        n, shape = int(meta["n"]), tuple(int(s) for s in meta["image_shape"])
        out: dict[str, tuple[np.dtype, tuple[int, ...]]] = {
            "images": (np.dtype(np.uint8), (n, *shape)),
            "q": (np.dtype(np.float64), (n, int(meta["n_dof"]))),
        }
        if meta["mask_words"] is not None:
            cams = () if len(meta["camera_names"]) == 1 else (len(meta["camera_names"]),)
            out["masks"] = (np.dtype(np.uint64), (n, *cams, int(meta["mask_words"])))
        return out

    # -- what it holds -------------------------------------------------------------------

    def __len__(self) -> int:
        """Number of sightings the store has room for (written or not)."""
        return int(self._meta["n"])

    @property
    def complete(self) -> int:
        """Rows written: rows ``0 .. complete - 1`` are sightings."""
        return int(self._meta["complete"])

    @property
    def image_shape(self) -> tuple[int, ...]:
        """Shape of one sighting's image(s)."""
        return tuple(int(s) for s in self._meta["image_shape"])

    @property
    def n_dof(self) -> int:
        """Motor commands per sighting."""
        return int(self._meta["n_dof"])

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(self._meta["joint_names"])

    @property
    def camera_names(self) -> tuple[str, ...]:
        return tuple(self._meta["camera_names"])

    @property
    def verified(self) -> bool:
        """Whether reads are checked against checksums: False for a version-1 store, written
        before them (writing to it records them)."""
        return self._sums is not None

    @property
    def sampling(self) -> dict[str, Any] | None:
        """What :func:`sample_to_store` recorded to resume (None for a store filled by hand)."""
        return self._meta["sampling"]

    def __repr__(self) -> str:
        return (
            f"SightingStore({str(self.folder)!r}, n={len(self)}, complete={self.complete}, "
            f"image_shape={self.image_shape}, masks={self.masks is not None}, mode={self.mode!r})"
        )

    def _rows(self, rows: slice | ArrayLike | None) -> slice | NDArray[np.int64]:
        """Validated row selection, all of them written."""
        done = self.complete
        if rows is None:
            return slice(0, done)
        if isinstance(rows, slice):
            start, stop, step = rows.indices(len(self))
            sel = range(start, stop, step)
            if len(sel) and max(sel[0], sel[-1]) >= done:
                raise InputError(f"rows {rows} reach past the {done} complete rows")
            return rows
        idx = np.asarray(rows)
        if idx.dtype == np.bool_:
            if idx.shape != (len(self),):
                raise InputError(f"a boolean row mask must have shape ({len(self)},)")
            idx = np.flatnonzero(idx)
        if idx.ndim == 0:
            idx = idx[None]
        if idx.ndim != 1 or not np.issubdtype(idx.dtype, np.integer):
            raise InputError(f"rows must be a slice, integers or a boolean mask, got {rows!r}")
        idx = np.where(idx < 0, idx + len(self), idx).astype(np.int64)
        if idx.size and (idx.min() < 0 or idx.max() >= done):
            raise InputError(f"rows must lie in [0, {done}) (the complete rows)")
        return idx

    def to_sightings(self, rows: slice | ArrayLike | None = None) -> Sightings:
        """Some complete rows as in-memory :class:`~vcs.world.Sightings` (a copy).

        Parameters
        ----------
        rows : slice, array of int or bool, optional
            Which rows; default all complete rows.

        Raises
        ------
        InputError
            A row that is not complete.
        FileFormatError
            A row that does not match its checksum, or (a version-1 store has none) whose
            commands are not finite: :meth:`write` never stores such, so the file is damaged.
        TooLargeError
            The rows would not fit in memory (read them in slices, or use :attr:`images`,
            which maps the file).
        """
        sel = self._rows(rows)
        row_bytes = self.images[0].nbytes + self.q[0].nbytes if len(self) else 0
        self._fits(sel, row_bytes, "images and commands")
        self._verify(sel, ("images", "q"))
        # np.array copies: the Sightings must not keep the store's files mapped (or be
        # read-only because the store is).
        q = np.array(self.q[sel])
        self._refuse_non_finite(q, np.arange(len(self))[sel])
        return Sightings(np.array(self.images[sel]), q, self.camera_names, self.joint_names)

    def _refuse_non_finite(self, q: NDArray[np.float64], rows: NDArray[np.int64]) -> None:
        """FileFormatError naming ``q.npy`` and the first row of ``q`` (rows ``rows`` of the
        store) that is not finite: damage, not a caller's mistake, whatever Sightings would
        say of it."""
        bad = ~np.isfinite(q).all(axis=1)
        if bad.any():
            k = int(np.argmax(bad))
            raise FileFormatError(
                f"{self.folder / _FILES['q']}: row {int(rows[k])} of q is {q[k].tolist()}, "
                "not finite: the store is damaged"
            )

    def silhouettes(self, rows: slice | ArrayLike | None = None) -> NDArray[np.bool_]:
        """Unpacked robot silhouettes of some complete rows: ``(b, H, W)`` or
        ``(b, n_cameras, H, W)`` bool.

        Raises
        ------
        InputError
            The store keeps no masks, or a row is not complete.
        """
        if self.masks is None:
            raise InputError(f"{self.folder} keeps no masks")
        sel = self._rows(rows)
        h, w = self.image_shape[-3], self.image_shape[-2]
        # Each packed word of a row is read (8 bytes) and unpacked to 64 pixels of a byte.
        self._fits(sel, self.masks[0].size * (8 + 64), "silhouettes")
        self._verify(sel, ("masks",))
        bits = np.asarray(self.masks[sel])
        flat = unpack_masks(bits.reshape(-1, bits.shape[-1]), (h, w))
        return flat.reshape(bits.shape[:-1] + (h, w))

    def _fits(self, rows: slice | NDArray[np.int64], row_bytes: int, what: str) -> None:
        """TooLargeError unless ``rows`` of ``row_bytes`` each fit in memory."""
        n = len(range(*rows.indices(len(self)))) if isinstance(rows, slice) else len(rows)
        step = max(1, int(memory_budget() // max(row_bytes, 1)))
        require_memory(
            float(n) * row_bytes,
            f"{n} rows of {self.folder}'s {what}",
            remedy=f"read them in slices of at most {step} rows, or use the store's memory "
            "maps (store.images, store.q)",
        )

    def _arrays(self, names: Sequence[str] = ("images", "q", "masks")) -> dict[str, np.ndarray]:
        every = {"images": self.images, "q": self.q, "masks": self.masks}
        return {k: every[k] for k in names if every[k] is not None}  # type: ignore[misc]

    def _verify(self, rows: slice | NDArray[np.int64], names: Sequence[str]) -> None:
        if self._sums is not None:
            blocks = self._sums.blocks(rows, self.complete)
            self._sums.verify(self._arrays(names), blocks, self.complete)

    def verify(self) -> None:
        """Check every complete row against its checksum (reads the whole store once).

        Raises
        ------
        FileFormatError
            Rows that do not match their checksum.
        """
        self._verify(slice(0, self.complete), ("images", "q", "masks"))

    # -- writing -------------------------------------------------------------------------

    def write(
        self,
        start: int,
        images: ArrayLike,
        q: ArrayLike,
        masks: ArrayLike | None = None,
    ) -> None:
        """Write a chunk of sightings at rows ``start .. start + len(images) - 1`` and commit.

        The arrays are flushed to disk before ``meta.json`` is replaced, so ``complete`` never
        counts a row that is not on disk.

        Parameters
        ----------
        start : int
            First row; at most :attr:`complete` (rows are filled without gaps; rewriting
            complete rows is allowed).
        images : array-like of uint8, shape (b,) + image_shape
        q : array-like of shape (b, n_dof)
            Finite motor commands.
        masks : array-like, optional
            Required exactly when the store keeps masks: silhouettes as bool or uint8
            ``(b, [n_cameras,] H, W)``, or already packed uint64 ``(b, [n_cameras,] n_words)``.

        Raises
        ------
        InputError
            A read-only store, a gap after :attr:`complete`, rows past the end, or arrays of
            the wrong dtype or shape.
        """
        stop = self._put(start, images, q, masks)
        self._commit(max(self.complete, stop))

    def _put(self, start: int, images: ArrayLike, q: ArrayLike, masks: ArrayLike | None) -> int:
        """Validate and copy a chunk into the maps (not yet flushed); returns its end row."""
        if self.mode != "r+":
            raise InputError(f"{self.folder} is open read-only; open it with mode='r+'")
        if isinstance(start, bool) or not isinstance(start, int | np.integer):
            raise InputError(f"start must be an integer, got {start!r}")
        start = int(start)
        imgs = np.asarray(images)
        b = len(imgs) if imgs.ndim else 0
        if not 0 <= start <= self.complete:
            raise InputError(
                f"start = {start} must lie in [0, complete = {self.complete}]: rows are "
                "written without gaps"
            )
        if start + b > len(self):
            raise InputError(f"rows {start}..{start + b - 1} reach past the store's {len(self)}")
        if imgs.dtype != np.uint8 or imgs.shape[1:] != self.image_shape:
            raise InputError(
                f"images must be uint8 of shape (b,) + {self.image_shape}, got "
                f"{imgs.dtype} {imgs.shape}"
            )
        qa = np.asarray(q, dtype=np.float64)
        if qa.ndim == 1 and self.n_dof == 1:
            qa = qa[:, None]
        if qa.shape != (b, self.n_dof):
            raise InputError(f"q must have shape ({b}, {self.n_dof}), got {qa.shape}")
        if not np.all(np.isfinite(qa)):
            raise InputError("q must be finite")
        bits = self._packed(masks, b)
        if self._sums is not None:
            # Rows of a block this chunk only partly rewrites keep their old checksum's
            # trust: check them before the block's checksum is recomputed over them.
            done, size = self.complete, self._sums.block_rows
            blocks = [
                k
                for k in range(start // size, (start + b - 1) // size + 1)
                if k * size < done and (k * size < start or min((k + 1) * size, done) > start + b)
            ]
            self._sums.verify(self._arrays(), blocks, done)
        if start < self.complete:
            # Committed rows are about to change: their old bytes first, to undo a rewrite
            # cut short (vcs.io.store_journal).
            end = min(start + b, self.complete)
            save_undo(
                self.folder,
                meta_crc32(self._meta),
                start,
                {name: arr[start:end] for name, arr in self._arrays().items()},
            )
        lo, hi = self._dirty or (start, start + b)
        self._dirty = (min(lo, start), max(hi, start + b))
        self.images[start : start + b] = imgs
        self.q[start : start + b] = qa
        if bits is not None:
            assert self.masks is not None
            self.masks[start : start + b] = bits
        return start + b

    def _packed(self, masks: ArrayLike | None, b: int) -> NDArray[np.uint64] | None:
        if self.masks is None:
            if masks is not None:
                raise InputError(f"{self.folder} keeps no masks; create it with masks=True")
            return None
        if masks is None:
            raise InputError(f"{self.folder} keeps masks: pass masks with every chunk")
        m = np.asarray(masks)
        want = self.masks.shape[1:]
        if m.dtype == np.uint64:
            if m.shape != (b, *want):
                raise InputError(f"packed masks must be uint64 {(b, *want)}, got {m.shape}")
            return m
        silhouette_shape = self.image_shape[:-1]
        if m.shape != (b, *silhouette_shape) or m.dtype not in (np.bool_, np.uint8):
            raise InputError(
                f"masks must be bool of shape {(b, *silhouette_shape)} (or packed uint64 "
                f"{(b, *want)}), got {m.dtype} {m.shape}"
            )
        h, w = silhouette_shape[-2:]
        return pack_masks(m.reshape(-1, h, w)).reshape(b, *want)

    def _commit(self, complete: int, sampling: dict[str, Any] | None = None) -> None:
        """Flush the maps, then record ``complete`` (and the sampler's state) atomically."""
        self.flush()
        meta = dict(self._meta, complete=int(complete))
        if sampling is not None:
            meta["sampling"] = sampling
        files = {name: self.folder / _FILES[name] for name in self._arrays()}
        if self._sums is None:  # a version-1 store: checksum every complete row
            # ...but not damage: a checksum would make it look written.
            done = np.arange(int(complete))
            self._refuse_non_finite(np.asarray(self.q[: int(complete)]), done)
            rows = block_rows_for(int(np.prod(self.image_shape)))
            self._sums = BlockChecksums(rows, {}, files)
            self._dirty = (0, int(complete))
        if self._dirty is not None:
            self._sums.update(self._arrays(), *self._dirty, int(complete))
            self._dirty = None
        meta["checksums"] = self._sums.to_meta()
        self._meta = write_meta(self.folder, meta)
        discard_undo(self.folder)

    def flush(self) -> None:
        """Write the maps' dirty pages to disk (``msync``)."""
        if self.mode == "r+":
            for arr in (self.images, self.q, self.masks):
                if arr is not None:
                    arr.flush()

    def close(self) -> None:
        """Flush and drop the memory maps (the files close once no array refers to them)."""
        self.flush()
        del self.images, self.q, self.masks

    def __enter__(self) -> SightingStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- motor babbling into a store ---------------------------------------------------------
