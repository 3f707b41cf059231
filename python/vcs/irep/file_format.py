"""The i-representation's file (format version 3; versions 1 and 2 are read too).

One zip archive of ``.npy`` members (an ``.npz``, readable by ``numpy.load(...,
allow_pickle=False)``), deflate-compressed. Its first member, ``header``, is UTF-8 JSON in a
uint8 array: the marker ``"vcs-irep"``, the format version, the settings of
:func:`vcs.discover`, and the dtype, shape and CRC-32 of every other member.

A file may come from anyone. :func:`read_members` reads the header first and checks the
marker, the version and every field (:func:`vcs.irep.file_header.check_header`: types and
ranges, the settings, and each member's shape derived from the others, the feature width
from the image size and the query's blur); each member's own ``.npy`` header and stored size
must agree with the declaration and all members together must fit the memory budget before
any array is allocated (:class:`vcs.io.safe_npz.SafeArchive`); each array is then checked
against its CRC-32, so a member renamed or swapped for another of the same shape is found.
Files written before the checksums (no ``crc32`` in the header) are read without that check.
Files are written to a temporary file in the same folder, flushed to disk and renamed over
the destination.

Version 2 adds the header's ``fidelity`` record (per joint, how precisely pictures locate
it: :class:`vcs.irep.fidelity_report.FidelityReport`); version 1 files load without it.
Version 3 adds the picture model (:class:`vcs.maps.PictureModel`): the header's
``picture_model`` settings, or null, and its ``picture.*`` arrays; older files have none.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vcs.errors import FileFormatError
from vcs.io.safe_npz import SafeArchive, array_crc32, write_npz
from vcs.io.untrusted import parse_json
from vcs.irep.file_header import MAP_NAMES, PICTURE_MODEL, check_header

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "MAP_NAMES",
    "PICTURE_MODEL",
    "READABLE_VERSIONS",
    "read_members",
    "write_members",
]

FORMAT_NAME = "vcs-irep"
FORMAT_VERSION = 3
#: Versions this reader understands: 1 lacks the fidelity record, 1 and 2 the picture model.
READABLE_VERSIONS = (1, 2, 3)
_KIND = "vcs i-representation"
_MAX_HEADER_BYTES = 1 << 20


def write_members(
    path: str | os.PathLike[str], header: dict[str, Any], arrays: dict[str, NDArray[Any]]
) -> Path:
    """Write the header (with the marker, the version and every member's dtype, shape and
    CRC-32 added) and the arrays, atomically."""
    arrays = {k: np.ascontiguousarray(a) for k, a in arrays.items()}
    full = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        **header,
        "arrays": {
            k: {"dtype": a.dtype.str, "shape": list(a.shape), "crc32": array_crc32(a)}
            for k, a in arrays.items()
        },
    }
    blob = np.frombuffer(json.dumps(full).encode("utf-8"), dtype=np.uint8)
    return write_npz(path, {"header": blob, **arrays})


def read_members(path: str | os.PathLike[str]) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
    """The header and the arrays of an i-representation file, checked (see the module notes).

    Raises
    ------
    FileNotFoundError
        ``path`` does not exist.
    FileFormatError
        Anything else that is not a well-formed i-representation of this version.
    """
    with SafeArchive.open(path, _KIND) as archive:
        what = archive.what
        if "header" not in archive.names:
            raise FileFormatError(f"{what}: not a {_KIND} (no header member)")
        header = parse_json(archive.read_bytes("header", _MAX_HEADER_BYTES), f"{what}: header")
        if not isinstance(header, dict) or header.get("format") != FORMAT_NAME:
            raise FileFormatError(f"{what}: not a {_KIND} (no {FORMAT_NAME!r} marker)")
        version = header.get("version")
        if isinstance(version, bool) or version not in READABLE_VERSIONS:
            raise FileFormatError(
                f"{what}: i-representation file version {version!r}; this vcs "
                f"reads versions {', '.join(map(str, READABLE_VERSIONS))}"
            )
        declared = check_header(header, what)
        if archive.names - {"header"} != set(declared):
            raise FileFormatError(
                f"{what}: archive members {sorted(archive.names)} do not match the header"
            )
        arrays = {
            name: archive.read(name, dtype, shape, crc32=crc)
            for name, (dtype, shape, crc) in declared.items()
        }
    _check_values(arrays, what)
    return header, arrays


#: How far past [0, 1] a stored feature may lie (float32 rounding of the blur).
_FEATURE_SLACK = 1e-3


def _check_values(arrays: dict[str, NDArray[Any]], what: str) -> None:
    """Values a well-formed file can hold: finite floats, in-range indices, a valid CSR."""
    n = arrays["q"].shape[0]
    for name, a in arrays.items():
        if a.dtype.kind == "f" and not np.isfinite(a).all() and name != "residual_variance":
            raise FileFormatError(f"{what}: {name} holds NaN or infinity")
    features = arrays["features"]
    # Pictures' features are their pixels scaled to [0, 1] and blurred: far outside that, a
    # crafted file's distances would overflow float32 in the query's neighbour search.
    if features.size and (features.min() < -_FEATURE_SLACK or features.max() > 1 + _FEATURE_SLACK):
        raise FileFormatError(
            f"{what}: features hold values from {features.min():.3g} to {features.max():.3g}; "
            "a picture's features lie in [0, 1]"
        )
    for name in ("knn_indices", "graph_indices"):
        a = arrays[name]
        if a.size and (a.min() < 0 or a.max() >= n):
            raise FileFormatError(f"{what}: {name} refers to sightings outside 0..{n - 1}")
    indptr = arrays["graph_indptr"]
    if indptr[0] != 0 or indptr[-1] != len(arrays["graph_indices"]) or np.any(np.diff(indptr) < 0):
        raise FileFormatError(f"{what}: graph_indptr is not a valid CSR row pointer")
