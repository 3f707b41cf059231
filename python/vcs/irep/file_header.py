"""What an i-representation file's header may say, checked before any array is read.

The header (:mod:`vcs.irep.file_format`) declares every member's dtype and shape and holds
the settings and the scalars the arrays are used with. A file from a stranger may say
anything there, so each field's type and range is checked here, the settings as
:class:`~vcs.irep.settings.DiscoverSettings` checks its own, and every member's shape is
derived from a few sizes (N, H, W, the edge count, the maps' layers) and the settings: the
feature width, in particular, is what :func:`vcs.sense.features.feature_width` makes of the
images at the query's blur, so a file cannot declare a feature matrix of any other width.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vcs.errors import FileFormatError, InputError
from vcs.irep.settings import DiscoverSettings
from vcs.maps.sensorimotor import SensorimotorMap
from vcs.sense.features import feature_width

__all__ = ["MAP_NAMES", "PICTURE_MODEL", "check_header", "member_dtype"]

MAP_NAMES = ("forward", "inverse")
#: The prefix of the picture model's members (format version 3).
PICTURE_MODEL = "picture"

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


class _Bad(Exception):
    """A header field that is not what it must be (becomes a FileFormatError)."""


def _field(header: dict[str, Any], dotted: str) -> Any:
    value: Any = header
    for key in dotted.split("."):
        if not isinstance(value, dict) or key not in value:
            raise _Bad(f"lacks {dotted}")
        value = value[key]
    return value


def _int(header: dict[str, Any], dotted: str, minimum: int) -> int:
    value = _field(header, dotted)
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise _Bad(f"{dotted} is {value!r}; it must be an integer >= {minimum}")
    return value


def _number(
    header: dict[str, Any], dotted: str, minimum: float, *, inclusive: bool = True
) -> float:
    value = _field(header, dotted)
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    x = float(value) if ok else math.nan
    if not (math.isfinite(x) and (x >= minimum if inclusive else x > minimum)):
        raise _Bad(
            f"{dotted} is {value!r}; it must be a finite number {'>=' if inclusive else '>'} "
            f"{minimum:g}"
        )
    return x


def _strings(header: dict[str, Any], dotted: str) -> list[str]:
    value = _field(header, dotted)
    if not isinstance(value, list) or not value or not all(isinstance(s, str) for s in value):
        raise _Bad(f"{dotted} is {value!r}; it must be a non-empty list of names")
    return value


def member_dtype(name: str) -> str:
    """The dtype a member must have: fixed for the sightings' arrays; for a map's arrays
    float64 standardisation and float32 layer weights (as trained)."""
    if name in _DTYPE_OF:
        return _DTYPE_OF[name]
    part = name.split(".", 1)[-1]
    float64 = ("x_mean", "x_scale", "y_mean", "y_scale", "joint_low", "joint_high")
    return "<f8" if part in float64 else "<f4"


def _declared(header: dict[str, Any]) -> dict[str, tuple[str, tuple[int, ...], int | None]]:
    """Each member's declared dtype, shape and (files since checksums) CRC-32."""
    arrays = _field(header, "arrays")
    if not isinstance(arrays, dict):
        raise _Bad("arrays is not a table of members")
    out = {}
    for name, decl in arrays.items():
        if not isinstance(decl, dict):
            raise _Bad(f"arrays.{name} is {decl!r}, not a dtype and a shape")
        dtype, shape = decl.get("dtype"), decl.get("shape")
        if not isinstance(dtype, str) or not isinstance(shape, list) or len(shape) > 64:
            raise _Bad(f"arrays.{name} is {decl!r}, not a dtype and a shape")
        if not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in shape):
            raise _Bad(f"arrays.{name}.shape is {shape!r}, not sizes")
        crc = decl.get("crc32")
        if crc is not None and (
            isinstance(crc, bool) or not isinstance(crc, int) or not 0 <= crc < 1 << 32
        ):
            raise _Bad(f"arrays.{name}.crc32 is {crc!r}, not a CRC-32")
        out[name] = (dtype, tuple(shape), crc)
    return out


def _querier(header: dict[str, Any]) -> None:
    _int(header, "querier.n_neighbors", 1)
    _number(header, "querier.reg", 0.0, inclusive=False)
    _number(header, "querier.blur", 0.0)
    if _field(header, "querier.threshold") is not None:
        _number(header, "querier.threshold", 0.0)
    _number(header, "querier.residual_scale", 0.0, inclusive=False)
    _number(header, "querier.threshold_in_use", 0.0)


def _net_config(header: dict[str, Any], dotted: str, sizes: tuple[int, int], what: str) -> Any:
    """A net's checked settings, ``n_inputs -> n_outputs`` as ``sizes`` needs."""
    config = _field(header, dotted)
    if not isinstance(config, dict):
        raise _Bad(f"{dotted} is not a table")
    n_in = _int(header, f"{dotted}.n_features_in", 1)
    n_out = _int(header, f"{dotted}.n_outputs", 1)
    hidden = _field(header, f"{dotted}.hidden")
    if not isinstance(hidden, list) or not all(
        isinstance(h, int) and not isinstance(h, bool) and h >= 1 for h in hidden
    ):
        raise _Bad(f"{dotted}.hidden is {hidden!r}, not layer widths")
    if not isinstance(_field(header, f"{dotted}.activation"), str):
        raise _Bad(f"{dotted}.activation is not a name")
    if not isinstance(config.get("params", {}), dict):
        raise _Bad(f"{dotted}.params is not a table")
    for count in ("best_epoch", "n_epochs"):  # absent from the oldest files
        if count in config:
            _int(header, f"{dotted}.{count}", 0)
    rmse = config.get("validation_rmse", [])
    if not isinstance(rmse, list) or not all(
        isinstance(x, int | float) and not isinstance(x, bool) and not x < 0 for x in rmse
    ):  # NaN where nothing was held out
        raise _Bad(f"{dotted}.validation_rmse is {rmse!r}, not held-out errors")
    if (n_in, n_out) != sizes:
        raise _Bad(f"the {what} is {n_in} -> {n_out}, {sizes[0]} -> {sizes[1]} are needed")
    return config


def _map_shapes(header: dict[str, Any], sizes: dict[str, tuple[int, int]]) -> dict[str, Any]:
    shapes = {}
    for name in MAP_NAMES:
        config = _net_config(header, f"maps.{name}", sizes[name], f"{name} map")
        for key, shape in SensorimotorMap.array_shapes(config).items():
            shapes[f"{name}.{key}"] = shape
    return shapes


def stored_periods(header: dict[str, Any]) -> NDArray[np.float64]:
    """The joints' periods a header stores, 0 for a joint that does not wrap around; none
    wraps in files written before periods were stored.

    Raises
    ------
    FileFormatError
        Not one non-negative finite number per joint.
    """
    n_joints = len(_strings(header, "joint_names"))
    given = header.get("joint_periods")
    if given is None:
        return np.zeros(n_joints)
    if (
        not isinstance(given, list)
        or len(given) != n_joints
        or not all(
            isinstance(p, int | float) and not isinstance(p, bool) and math.isfinite(p) and p >= 0
            for p in given
        )
    ):
        raise _Bad(f"joint_periods is {given!r}, not one period (or 0) per joint")
    return np.asarray(given, dtype=np.float64)


def _picture_shapes(header: dict[str, Any], n_joints: int, n_features: int) -> dict[str, Any]:
    if header.get("picture_model") is None:
        return {}
    # The net reads a turning joint's cosine and sine.
    n_inputs = n_joints + int(np.count_nonzero(stored_periods(header)))
    config = _net_config(header, "picture_model", (n_inputs, n_features), "picture model")
    shapes = {f"{PICTURE_MODEL}.{k}": s for k, s in SensorimotorMap.array_shapes(config).items()}
    for key in ("joint_low", "joint_high"):
        shapes[f"{PICTURE_MODEL}.{key}"] = (n_joints,)
    return shapes


def _expected_shapes(
    header: dict[str, Any], declared: dict[str, tuple[str, tuple[int, ...], int | None]]
) -> dict[str, tuple[int, ...]]:
    """The shape every member must have, from N, H, W (the images), the edge count (the
    graph), the residual-variance length, the header's scalars and the settings."""
    for name in ("images", "graph_indices", "residual_variance"):
        if name not in declared:
            raise _Bad(f"arrays lacks {name}")
    images = declared["images"][1]
    if len(images) != 4 or images[3] != 3 or min(images[:3]) < 1:
        raise _Bad(f"arrays.images is {images}, not (N, H, W, 3) pictures")
    n, h, w, _ = images
    dof = _int(header, "dof", 1)
    n_fitted = _int(header, "n_fitted", 1)
    if n_fitted > n:
        raise _Bad(f"n_fitted = {n_fitted} of {n} sightings")
    n_joints = len(_strings(header, "joint_names"))
    k = _int(header, "querier.n_neighbors", 1)
    if k >= n_fitted:
        raise _Bad(f"querier.n_neighbors = {k} needs more than {n_fitted} fitted sightings")
    d = feature_width((h, w, 3), _number(header, "querier.blur", 0.0))
    n_edges = declared["graph_indices"][1][0] if len(declared["graph_indices"][1]) == 1 else -1
    if n_edges < 0 or len(declared["residual_variance"][1]) != 1:
        raise _Bad("arrays.graph_indices and residual_variance must be vectors")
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
        "residual_variance": declared["residual_variance"][1],
    }
    shapes.update(_map_shapes(header, {"forward": (n_joints, dof), "inverse": (dof, n_joints)}))
    shapes.update(_picture_shapes(header, n_joints, d))
    return shapes


#: No field of the header is an integer beyond 64 bits (JSON has no limit, numpy and torch do).
_INT64 = (-(1 << 63), (1 << 63) - 1)


def _check_numbers(value: Any, where: str) -> None:
    """Refuse, anywhere in the header, the numbers vcs never writes and Python cannot use
    as it reads them: infinities (a float's conversion to an integer overflows) and integers
    beyond 64 bits (``10**400`` overflows a float). NaN is a value some fields hold (the
    maps' held-out error, where nothing was held out), infinity one (a joint's resolution,
    where it changes no pixel); the fields check those."""
    if isinstance(value, dict):
        for key, item in value.items():
            _check_numbers(item, f"{where}.{key}" if where else str(key))
    elif isinstance(value, list):
        for i, item in enumerate(value):
            _check_numbers(item, f"{where}.{i}")
    elif isinstance(value, bool):
        return
    elif isinstance(value, int) and not _INT64[0] <= value <= _INT64[1]:
        shown = (
            f"{value:.3e}"
            if abs(value) < 10**300
            else f"an integer of {len(str(abs(value)))} digits"
        )
        raise _Bad(f"{where} is {shown}, beyond the 64 bits any field holds")
    elif isinstance(value, float) and math.isinf(value) and not _may_be_infinite(where):
        raise _Bad(f"{where} is {value!r}; only a joint's resolution may be infinite")


def _may_be_infinite(where: str) -> bool:
    # A joint that changes no pixel is resolved to no finer than infinity (vcs.irep.fidelity).
    parts = where.split(".")
    return len(parts) == 4 and parts[:2] == ["fidelity", "joints"] and parts[3] == "resolution"


def check_header(
    header: dict[str, Any], what: str
) -> dict[str, tuple[str, tuple[int, ...], int | None]]:
    """Check every field of a version-checked header; returns each member's dtype, shape and
    CRC-32 (None in files written before checksums).

    Raises
    ------
    FileFormatError
        A field of the wrong type or out of range, invalid settings, or declared members
        that are not exactly those the other sizes need, of the right dtype and shape.
    """
    try:
        _check_numbers(header, "")
        if not isinstance(_field(header, "dof_evidence"), str):
            raise _Bad("dof_evidence is not text")
        if not isinstance(header.get("sightings_note", ""), str | None):
            raise _Bad("sightings_note is not text")
        settings = _field(header, "settings")
        if not isinstance(settings, dict):
            raise _Bad("settings is not a table")
        DiscoverSettings.from_dict(settings)
        if header.get("fidelity") is not None and not isinstance(header["fidelity"], dict):
            raise _Bad("fidelity is not a table")
        _querier(header)
        stored_periods(header)
        declared = _declared(header)
        expected = _expected_shapes(header, declared)
    except _Bad as exc:
        raise FileFormatError(f"{what}: header {exc}") from None
    except InputError as exc:
        raise FileFormatError(f"{what}: header holds invalid settings ({exc})") from None
    if set(declared) != set(expected):
        extra, missing = set(declared) - set(expected), set(expected) - set(declared)
        raise FileFormatError(
            f"{what}: header lists unexpected {sorted(extra)} / lacks {sorted(missing)}"
        )
    for name, (dtype, shape, _) in declared.items():
        want = member_dtype(name)
        if shape != expected[name] or dtype != want:
            raise FileFormatError(
                f"{what}: header declares {name} as {dtype} {shape}; "
                f"the other sizes need {want} {expected[name]}"
            )
    return declared
