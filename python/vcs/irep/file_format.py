"""The i-representation's file (format version 2; version 1 is read too).

One zip archive of ``.npy`` members (an ``.npz``, readable by ``numpy.load(...,
allow_pickle=False)``), deflate-compressed. Its first member, ``header``, is UTF-8 JSON in a
uint8 array: the marker ``"vcs-irep"``, the format version, the settings of
:func:`vcs.discover`, and the dtype and shape of every other member. :func:`read_members`
reads the header first, checks the marker, the version, that the declared shapes agree with
each other, and that each member's own ``.npy`` header and stored size agree with the
declaration, before it reads (and allocates) any array (:class:`vcs.io.safe_npz.SafeArchive`).
Files are written to a temporary file in the same folder, flushed to disk and renamed over
the destination.

Version 2 adds the header's ``fidelity`` record (per joint, how precisely pictures locate
it: :class:`vcs.irep.fidelity_report.FidelityReport`); version 1 files load without it.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vcs.errors import FileFormatError
from vcs.io.safe_npz import SafeArchive, write_npz
from vcs.maps.sensorimotor import SensorimotorMap

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "MAP_NAMES",
    "READABLE_VERSIONS",
    "read_members",
    "write_members",
]

FORMAT_NAME = "vcs-irep"
FORMAT_VERSION = 2
#: Versions this reader understands: 1 lacks only the fidelity record.
READABLE_VERSIONS = (1, 2)
MAP_NAMES = ("forward", "inverse")
_KIND = "vcs i-representation"
_MAX_HEADER_BYTES = 1 << 20


def write_members(
    path: str | os.PathLike[str], header: dict[str, Any], arrays: dict[str, NDArray[Any]]
) -> Path:
    """Write the header (with the marker, the version and every member's dtype and shape
    added) and the arrays, atomically."""
    arrays = {k: np.ascontiguousarray(a) for k, a in arrays.items()}
    full = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        **header,
        "arrays": {k: {"dtype": a.dtype.str, "shape": list(a.shape)} for k, a in arrays.items()},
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
        raw = archive.read_bytes("header", _MAX_HEADER_BYTES)
        try:
            header = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise FileFormatError(f"{what}: header is not JSON ({exc})") from exc
        if not isinstance(header, dict) or header.get("format") != FORMAT_NAME:
            raise FileFormatError(f"{what}: not a {_KIND} (no {FORMAT_NAME!r} marker)")
        version = header.get("version")
        if isinstance(version, bool) or version not in READABLE_VERSIONS:
            raise FileFormatError(
                f"{what}: i-representation file version {version!r}; this vcs "
                f"reads versions {', '.join(map(str, READABLE_VERSIONS))}"
            )
        try:
            declared = {
                k: (str(v["dtype"]), tuple(int(s) for s in v["shape"]))
                for k, v in header["arrays"].items()
            }
            expected = _expected_shapes(header)
        except FileFormatError:
            raise
        except (KeyError, IndexError, TypeError, ValueError, AttributeError) as exc:
            raise FileFormatError(f"{what}: header is incomplete or malformed ({exc!r})") from exc
        if set(declared) != set(expected):
            extra, missing = set(declared) - set(expected), set(expected) - set(declared)
            raise FileFormatError(
                f"{what}: header lists unexpected {sorted(extra)} / lacks {sorted(missing)}"
            )
        if archive.names - {"header"} != set(expected):
            raise FileFormatError(
                f"{what}: archive members {sorted(archive.names)} do not match the header"
            )
        for name, (dtype, shape) in declared.items():
            want_dtype = _member_dtype(name)
            if shape != expected[name] or dtype != want_dtype or min(shape, default=1) < 0:
                raise FileFormatError(
                    f"{what}: header declares {name} as {dtype} {shape}; "
                    f"the other sizes need {want_dtype} {expected[name]}"
                )
        arrays = {
            name: archive.read(name, dtype, shape) for name, (dtype, shape) in declared.items()
        }
    _check_values(arrays, what)
    return header, arrays


def _expected_shapes(header: dict[str, Any]) -> dict[str, tuple[int, ...]]:
    """The shape every member must have, derived from a few declared sizes.

    The declared shapes of ``images``, ``features`` and the graph fix N, H, W, D and the
    edge count; everything else follows from those and the header's scalars, so a header
    whose shapes disagree with each other is caught here, before any array is read.
    """
    decl = {k: tuple(int(s) for s in v["shape"]) for k, v in header["arrays"].items()}
    n, h, w, c = decl["images"]
    d = decl["features"][1]
    k = int(header["querier"]["n_neighbors"])
    n_joints = len(header["joint_names"])
    dof = int(header["dof"])
    n_fitted = int(header["n_fitted"])
    if c != 3 or not 0 < n_fitted <= n or dof < 1 or n_joints < 1 or k < 1:
        raise FileFormatError(
            f"header sizes are invalid (images {decl['images']}, "
            f"n_fitted {n_fitted}, dof {dof}, joints {n_joints}, k {k})"
        )
    n_edges = decl["graph_indices"][0]
    shapes: dict[str, tuple[int, ...]] = {
        "images": (n, h, w, 3),
        "masks": (n, -(-(h * w) // 64)),
        "background": (h, w, 3),
        "q": (n, n_joints),
        "v": (n, dof),
        "features": (n, d),
        "knn_indices": (n, k),
        "knn_distances": (n, k),
        "loo_residuals": (n_fitted,),
        "graph_indptr": (n + 1,),
        "graph_indices": (n_edges,),
        "graph_weights": (n_edges,),
        "residual_variance": decl["residual_variance"],
    }
    sizes = {"forward": (n_joints, dof), "inverse": (dof, n_joints)}
    for name in MAP_NAMES:
        config = header["maps"][name]
        if (int(config["n_features_in"]), int(config["n_outputs"])) != sizes[name]:
            raise FileFormatError(
                f"header: the {name} map is {config['n_features_in']} -> {config['n_outputs']}, "
                f"expected {sizes[name][0]} -> {sizes[name][1]}"
            )
        for k2, s in SensorimotorMap.array_shapes(config).items():
            shapes[f"{name}.{k2}"] = s
    return shapes


_DTYPE_OF = {
    "images": "|u1",
    "background": "|u1",
    "masks": "<u8",
    "q": "<f8",
    "v": "<f8",
    "features": "<f4",
    "knn_indices": "<i8",
    "knn_distances": "<f8",
    "loo_residuals": "<f8",
    "graph_indptr": "<i8",
    "graph_indices": "<i8",
    "graph_weights": "<f8",
    "residual_variance": "<f8",
}


def _member_dtype(name: str) -> str:
    """The dtype a member must have: fixed for the sightings' arrays; for a map's arrays
    float64 standardisation and float32 layer weights (as trained)."""
    if name in _DTYPE_OF:
        return _DTYPE_OF[name]
    part = name.split(".", 1)[-1]
    return "<f8" if part in ("x_mean", "x_scale", "y_mean", "y_scale") else "<f4"


def _check_values(arrays: dict[str, NDArray[Any]], what: str) -> None:
    """Values a well-formed file can hold: finite floats, in-range indices, a valid CSR."""
    n = arrays["q"].shape[0]
    for name, a in arrays.items():
        if a.dtype.kind == "f" and not np.isfinite(a).all() and name != "residual_variance":
            raise FileFormatError(f"{what}: {name} holds NaN or infinity")
    for name in ("knn_indices", "graph_indices"):
        a = arrays[name]
        if a.size and (a.min() < 0 or a.max() >= n):
            raise FileFormatError(f"{what}: {name} refers to sightings outside 0..{n - 1}")
    indptr = arrays["graph_indptr"]
    if indptr[0] != 0 or indptr[-1] != len(arrays["graph_indices"]) or np.any(np.diff(indptr) < 0):
        raise FileFormatError(f"{what}: graph_indptr is not a valid CSR row pointer")
