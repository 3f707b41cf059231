"""A sighting store's ``meta.json``: what it holds, written atomically with its own CRC-32,
and checked field by field when read (:mod:`vcs.io.store` is the store itself).

Version 2 (this vcs writes it) adds ``checksums`` (the CRC-32 of every block of rows,
:mod:`vcs.io.store_checksums`) and ``meta_crc32``, the CRC-32 of the rest of the metadata
as canonical JSON (sorted keys, no spaces), so a changed digit in ``n`` or a name is found
like a changed pixel. Version-1 stores (no checksums) are still read, unverified.
"""

from __future__ import annotations

import json
import math
import os
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any, BinaryIO

from vcs.errors import FileFormatError, InputError
from vcs.io.atomic import atomic_write
from vcs.io.untrusted import parse_json, read_capped

__all__ = [
    "META",
    "READABLE_VERSIONS",
    "STORE_FORMAT",
    "STORE_VERSION",
    "check_image_shape",
    "check_meta",
    "check_meta_crc32",
    "mask_words",
    "meta_crc32",
    "read_meta",
    "write_meta",
]

STORE_FORMAT = "vcs-sighting-store"
STORE_VERSION = 2
#: Version 1 lacks the checksums; its stores are read unverified.
READABLE_VERSIONS = (1, 2)
META = "meta.json"
# The metadata grows with the store by one checksum per block and array (4 MiB of images):
# 12 bytes each, so 64 MiB is a store of many terabytes.
_MAX_META_BYTES = 1 << 26


def mask_words(image_shape: tuple[int, ...]) -> int:
    """uint64 words of one packed silhouette of images of ``image_shape``."""
    h, w = image_shape[-3], image_shape[-2]
    return -(-(h * w) // 64)


def check_image_shape(image_shape: Sequence[int], n_cameras: int) -> tuple[int, ...]:
    """``image_shape`` as a tuple, or InputError unless it is ``(H, W, 3)`` for one camera or
    ``(n_cameras, H, W, 3)``, of positive sizes."""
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


def meta_crc32(meta: dict[str, Any]) -> int:
    """CRC-32 of the metadata without its own checksum, as canonical JSON."""
    rest = {k: v for k, v in meta.items() if k != "meta_crc32"}
    text = json.dumps(rest, sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return zlib.crc32(text.encode("ascii"))


def write_meta(folder: Path, meta: dict[str, Any]) -> dict[str, Any]:
    """Write ``meta`` (version 2, with its checksum) atomically; returns what was written."""
    meta = {**meta, "version": STORE_VERSION}
    meta["meta_crc32"] = meta_crc32(meta)
    text = json.dumps(meta, indent=1).encode("utf-8")

    def write(fh: BinaryIO) -> None:
        fh.write(text)

    atomic_write(folder / META, write)
    return meta


def read_meta(folder: Path) -> dict[str, Any]:
    """``folder``'s metadata, checked (:func:`check_meta`) but not yet against its checksum
    (:func:`check_meta_crc32`, which the store calls once the array files agree with it, so
    that a damaged field is named before the checksum is).

    Raises
    ------
    FileNotFoundError
        ``folder`` holds no ``meta.json``.
    FileFormatError
        ``meta.json`` is not a regular file, too large, not JSON, or not a readable store's.
    """
    path = folder / META
    if not os.path.lexists(path):  # a symlink loop in its place is damage, not absence
        raise FileNotFoundError(f"{folder} is not a sighting store (no {META})")
    meta = parse_json(read_capped(path, "sighting store's metadata", _MAX_META_BYTES), str(path))
    check_meta(meta, path)
    return meta


def check_meta_crc32(meta: dict[str, Any], path: Path) -> None:
    """Refuse version-2 metadata that does not match its own checksum."""
    if meta["version"] >= 2 and meta.get("meta_crc32") != meta_crc32(meta):
        raise FileFormatError(
            f"{path}: does not match its checksum (meta_crc32); the file was altered or damaged"
        )


def _is_int(v: object) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _check_checksums(meta: dict[str, Any]) -> None:
    sums = meta.get("checksums")
    if not isinstance(sums, dict) or not _is_int(sums.get("block_rows")):
        raise InputError(f"checksums = {sums!r}")
    rows = sums["block_rows"]
    if rows < 1:
        raise InputError(f"checksums.block_rows = {rows!r}")
    n_blocks = math.ceil(meta["complete"] / rows)
    arrays = ["images", "q"] + (["masks"] if meta["mask_words"] is not None else [])
    if set(sums) != {"block_rows", *arrays}:
        raise InputError(f"checksums holds {sorted(sums)}, the arrays are {arrays}")
    for name in arrays:
        crcs = sums[name]
        if (
            not isinstance(crcs, list)
            or len(crcs) != n_blocks
            or not all(_is_int(c) and 0 <= c < 1 << 32 for c in crcs)
        ):
            raise InputError(f"checksums.{name} is not {n_blocks} CRC-32 values")


def check_meta(meta: object, path: Path) -> None:
    """Refuse metadata that is not a readable store's or contradicts itself."""
    if not isinstance(meta, dict) or meta.get("format") != STORE_FORMAT:
        raise FileFormatError(f"{path}: not a vcs sighting store (no {STORE_FORMAT!r} marker)")
    version = meta.get("version")
    if not _is_int(version) or version not in READABLE_VERSIONS:
        raise FileFormatError(
            f"{path}: sighting store version {version!r}; this vcs reads versions "
            f"{', '.join(map(str, READABLE_VERSIONS))}"
        )
    keys = ("n", "image_shape", "n_dof", "joint_names", "camera_names", "mask_words")
    more = ("checksums", "meta_crc32") if version >= 2 else ()
    missing = [k for k in (*keys, "complete", "sampling", *more) if k not in meta]
    if missing:
        raise FileFormatError(f"{path}: lacks {missing}")
    try:
        if not (_is_int(meta["n"]) and meta["n"] >= 1 and _is_int(meta["n_dof"])):
            raise InputError(f"n = {meta['n']!r}, n_dof = {meta['n_dof']!r}")
        if not isinstance(meta["image_shape"], list) or not all(
            _is_int(s) for s in meta["image_shape"]
        ):
            raise InputError(f"image_shape = {meta['image_shape']!r}")
        for key in ("joint_names", "camera_names"):
            if not isinstance(meta[key], list) or not all(isinstance(s, str) for s in meta[key]):
                raise InputError(f"{key} = {meta[key]!r}")
        cams = meta["camera_names"]
        if not cams or len(set(cams)) != len(cams):
            raise InputError(f"camera_names = {cams!r}")
        shape = check_image_shape(meta["image_shape"], len(cams))
        if len(meta["joint_names"]) != meta["n_dof"] or meta["n_dof"] < 1:
            raise InputError(f"{len(meta['joint_names'])} joint_names for n_dof {meta['n_dof']}")
        words = meta["mask_words"]
        if words is not None and words != mask_words(shape):
            raise InputError(f"mask_words = {words!r} for images {shape}")
        if not (_is_int(meta["complete"]) and 0 <= meta["complete"] <= meta["n"]):
            raise InputError(f"complete = {meta['complete']!r} for n = {meta['n']}")
        if meta["sampling"] is not None and not isinstance(meta["sampling"], dict):
            raise InputError(f"sampling = {meta['sampling']!r}")
        if version >= 2:
            _check_checksums(meta)
    except InputError as e:
        raise FileFormatError(f"{path}: inconsistent sighting store metadata ({e})") from None
