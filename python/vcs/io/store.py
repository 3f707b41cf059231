"""Sightings on disk, in chunks: many sightings without holding them in memory at once.

:class:`vcs.world.Sightings` keeps every image in memory and saves them as one compressed
``.npz``; 200000 64x64 RGB sightings are 2.5 GB of pixels, more than a small machine should
hold beside the k-NN search. A :class:`SightingStore` is a folder of uncompressed ``.npy``
files that numpy maps into memory (:class:`numpy.memmap`): a reader touches only the pages of
the rows it reads, and a writer fills the store chunk by chunk (:func:`sample_to_store`).

Folder layout (format version 1):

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
    ``0 .. complete - 1`` are written) and ``sampling`` (what :func:`sample_to_store` needs to
    resume; null for a store filled by hand).

Rows are committed in order: a chunk's arrays are flushed to disk before ``meta.json`` is
replaced (atomically, :func:`vcs.io.atomic.atomic_write`) with the larger ``complete``, so a crash
can leave unwritten rows beyond ``complete`` but never a ``complete`` that claims them.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, BinaryIO, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs.errors import FileFormatError, InputError
from vcs.io.atomic import atomic_write
from vcs.io.safe_npz import read_npy_header
from vcs.io.sightings import Sightings
from vcs.sense.masks import pack_masks, unpack_masks

__all__ = ["SightingStore", "STORE_FORMAT", "STORE_VERSION"]

STORE_FORMAT = "vcs-sighting-store"
STORE_VERSION = 1
_META = "meta.json"
_FILES = {"images": "images.npy", "q": "q.npy", "masks": "masks.npy"}


def _mask_words(image_shape: tuple[int, ...]) -> int:
    h, w = image_shape[-3], image_shape[-2]
    return -(-(h * w) // 64)


def _check_image_shape(image_shape: Sequence[int], n_cameras: int) -> tuple[int, ...]:
    shape = tuple(int(s) for s in image_shape)
    want = 3 if n_cameras == 1 else 4
    if len(shape) != want or shape[-1] != 3 or min(shape) < 1:
        layout = "(H, W, 3)" if n_cameras == 1 else f"({n_cameras}, H, W, 3)"
        raise InputError(
            f"image_shape must be {layout} for {n_cameras} camera(s), got {tuple(image_shape)}"
        )
    if n_cameras > 1 and shape[0] != n_cameras:
        raise InputError(f"image_shape has {shape[0]} cameras, camera_names {n_cameras}")
    return shape


def _npy_header(path: Path) -> tuple[tuple[int, ...], bool, np.dtype, int]:
    """Shape, Fortran order, dtype and data offset of a ``.npy`` file, from its header."""
    try:
        with open(path, "rb") as fh:
            head = read_npy_header(fh, str(path))
            return head.shape, head.fortran, head.dtype, fh.tell()
    except OSError as e:
        raise FileFormatError(f"{path}: not a readable .npy file ({e})") from e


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

    def __init__(self, folder: Path, meta: dict[str, Any], mode: Literal["r", "r+"]) -> None:
        self.folder = folder
        self.mode = mode
        self._meta = meta
        self.images: np.memmap = np.lib.format.open_memmap(folder / _FILES["images"], mode=mode)
        self.q: np.memmap = np.lib.format.open_memmap(folder / _FILES["q"], mode=mode)
        self.masks: np.memmap | None = (
            np.lib.format.open_memmap(folder / _FILES["masks"], mode=mode)
            if meta["mask_words"] is not None
            else None
        )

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
        folder = Path(folder)
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise InputError(f"n must be a positive integer, got {n!r}")
        if isinstance(n_dof, bool) or not isinstance(n_dof, int | np.integer) or n_dof < 1:
            raise InputError(f"n_dof must be a positive integer, got {n_dof!r}")
        cams = tuple(str(c) for c in camera_names)
        if not cams or len(set(cams)) != len(cams):
            raise InputError(f"camera_names must be distinct and non-empty, got {cams}")
        shape = _check_image_shape(image_shape, len(cams))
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
            "mask_words": _mask_words(shape) if masks else None,
            "complete": 0,
            "sampling": None,
        }
        for name, (dtype, full) in cls._expected(meta).items():
            mm = np.lib.format.open_memmap(folder / _FILES[name], "w+", dtype, full)
            mm.flush()
            del mm
        _write_meta(folder, meta)
        return cls(folder, meta, "r+")

    @classmethod
    def open(cls, folder: str | os.PathLike[str], mode: Literal["r", "r+"] = "r") -> SightingStore:
        """Open a store, checking ``meta.json`` against the ``.npy`` files.

        Nothing is read beyond the headers: the arrays are memory maps.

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
            ``meta.json`` is not JSON, not a store's, of another version or inconsistent; an
            array file is missing, not a ``.npy``, of another shape or dtype than ``meta.json``
            says, or truncated.
        """
        if mode not in ("r", "r+"):
            raise InputError(f"mode must be 'r' or 'r+', got {mode!r}")
        folder = Path(folder)
        path = folder / _META
        if not path.is_file():
            raise FileNotFoundError(f"{folder} is not a sighting store (no {_META})")
        try:
            meta = json.loads(path.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise FileFormatError(f"{path}: not valid JSON ({e})") from e
        _check_meta(meta, path)
        for name, (dtype, shape) in cls._expected(meta).items():
            file = folder / _FILES[name]
            if not file.is_file():
                raise FileFormatError(f"{folder}: {_FILES[name]} is missing")
            got_shape, fortran, got_dtype, offset = _npy_header(file)
            if got_shape != shape or got_dtype != dtype or fortran:
                raise FileFormatError(
                    f"{file}: holds {got_dtype} {got_shape}"
                    f"{' (Fortran order)' if fortran else ''}; {_META} says {dtype} {shape}"
                )
            size = offset + int(np.prod(shape)) * dtype.itemsize
            if file.stat().st_size < size:
                raise FileFormatError(
                    f"{file}: truncated ({file.stat().st_size} bytes, header says {size})"
                )
        return cls(folder, meta, mode)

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
        """
        sel = self._rows(rows)
        # np.array copies: the Sightings must not keep the store's files mapped (or be
        # read-only because the store is).
        return Sightings(
            np.array(self.images[sel]), np.array(self.q[sel]), self.camera_names, self.joint_names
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
        bits = np.asarray(self.masks[self._rows(rows)])
        h, w = self.image_shape[-3], self.image_shape[-2]
        flat = unpack_masks(bits.reshape(-1, bits.shape[-1]), (h, w))
        return flat.reshape(bits.shape[:-1] + (h, w))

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
        _write_meta(self.folder, meta)
        self._meta = meta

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


def _write_meta(folder: Path, meta: dict[str, Any]) -> None:
    text = json.dumps(meta, indent=1).encode("utf-8")

    def write(fh: BinaryIO) -> None:
        fh.write(text)

    atomic_write(folder / _META, write)


def _check_meta(meta: object, path: Path) -> None:
    """Refuse a ``meta.json`` that is not a version-1 store's or contradicts itself."""
    if not isinstance(meta, dict) or meta.get("format") != STORE_FORMAT:
        raise FileFormatError(f"{path}: not a vcs sighting store (no {STORE_FORMAT!r} marker)")
    if meta.get("version") != STORE_VERSION:
        raise FileFormatError(
            f"{path}: sighting store version {meta.get('version')!r}; this vcs reads version "
            f"{STORE_VERSION}"
        )
    keys = ("n", "image_shape", "n_dof", "joint_names", "camera_names", "mask_words")
    missing = [k for k in (*keys, "complete", "sampling") if k not in meta]
    if missing:
        raise FileFormatError(f"{path}: lacks {missing}")

    def is_int(v: object) -> bool:
        return isinstance(v, int) and not isinstance(v, bool)

    try:
        if not (is_int(meta["n"]) and meta["n"] >= 1 and is_int(meta["n_dof"])):
            raise InputError(f"n = {meta['n']!r}, n_dof = {meta['n_dof']!r}")
        if not isinstance(meta["image_shape"], list) or not all(
            is_int(s) for s in meta["image_shape"]
        ):
            raise InputError(f"image_shape = {meta['image_shape']!r}")
        for key in ("joint_names", "camera_names"):
            if not isinstance(meta[key], list) or not all(isinstance(s, str) for s in meta[key]):
                raise InputError(f"{key} = {meta[key]!r}")
        cams = meta["camera_names"]
        if not cams or len(set(cams)) != len(cams):
            raise InputError(f"camera_names = {cams!r}")
        shape = _check_image_shape(meta["image_shape"], len(cams))
        if len(meta["joint_names"]) != meta["n_dof"] or meta["n_dof"] < 1:
            raise InputError(f"{len(meta['joint_names'])} joint_names for n_dof {meta['n_dof']}")
        words = meta["mask_words"]
        if words is not None and words != _mask_words(shape):
            raise InputError(f"mask_words = {words!r} for images {shape}")
        if not (is_int(meta["complete"]) and 0 <= meta["complete"] <= meta["n"]):
            raise InputError(f"complete = {meta['complete']!r} for n = {meta['n']}")
        if meta["sampling"] is not None and not isinstance(meta["sampling"], dict):
            raise InputError(f"sampling = {meta['sampling']!r}")
    except InputError as e:
        raise FileFormatError(f"{path}: inconsistent sighting store metadata ({e})") from e


# -- motor babbling into a store ---------------------------------------------------------
