"""``summary.json``: the numbers of a run, for programs to read."""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from vcs.app.report.files import write_bytes
from vcs.errors import InputError

__all__ = ["write_summary", "jsonable"]


def jsonable(x: Any, where: str, *, keep_nan: bool = False) -> Any:
    """Plain JSON: numpy scalars and arrays to Python, non-finite floats to ``None`` (kept as
    they are with ``keep_nan``, for the page, where a NaN error must not read as "missing")."""
    if x is None or isinstance(x, bool | str):
        return x
    if isinstance(x, int):
        return x
    if isinstance(x, float):
        # JSON has no NaN or infinity; Python's json would write the non-standard ``NaN``,
        # which other readers (JavaScript's JSON.parse, jq) refuse.
        return x if keep_nan or math.isfinite(x) else None
    if isinstance(x, np.ndarray | np.generic):
        if np.iscomplexobj(x) or x.dtype.kind not in "biufUS":
            raise InputError(f"summary{where}: cannot write dtype {x.dtype} as JSON")
        return jsonable(x.tolist(), where, keep_nan=keep_nan)
    if isinstance(x, bytes):
        try:
            return x.decode("utf-8")
        except UnicodeDecodeError:
            raise InputError(f"summary{where}: bytes that are not UTF-8 text") from None
    if isinstance(x, os.PathLike):
        return os.fspath(x)
    if isinstance(x, Mapping):
        out: dict[str, Any] = {}
        for k, val in x.items():
            if isinstance(k, np.generic):
                k = k.item()
            if not isinstance(k, str | int | float | bool):
                raise InputError(f"summary{where}: key {k!r} is not a str or a number")
            key = str(k)
            if key in out:
                raise InputError(f"summary{where}: two keys read as {key!r}")
            out[key] = jsonable(val, f"{where}.{key}", keep_nan=keep_nan)
        return out
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        # Results such as Figure6Result: their fields, as a mapping.
        fields = {f.name: getattr(x, f.name) for f in dataclasses.fields(x)}
        return jsonable(fields, where, keep_nan=keep_nan)
    if isinstance(x, list | tuple):
        return [jsonable(val, f"{where}[{i}]", keep_nan=keep_nan) for i, val in enumerate(x)]
    raise InputError(f"summary{where}: cannot write {type(x).__name__} as JSON")


def write_summary(folder: str | os.PathLike[str], summary: Mapping[str, Any]) -> Path:
    """Write ``folder/summary.json``, the numbers of a run for programs to read.

    Parameters
    ----------
    folder : str or path-like
        Report folder; created if missing.
    summary : mapping
        Nested mappings, lists, tuples, str, numbers, bools, None, numpy scalars and arrays,
        paths and dataclass instances (written as their fields).

    Returns
    -------
    pathlib.Path
        The JSON file.

    Raises
    ------
    InputError
        A value that JSON cannot hold (complex numbers, arbitrary objects) or keys that are not
        strings or numbers; the message says where in ``summary`` it is.

    Notes
    -----
    NaN and infinities become ``null``: JSON has no literal for them, and a file that standard
    readers refuse would be worse than the loss of the sign of an infinity.
    """
    if not isinstance(summary, Mapping):
        raise InputError(f"summary must be a mapping, got {type(summary).__name__}")
    data = jsonable(summary, "")
    text = json.dumps(data, indent=2, ensure_ascii=False, allow_nan=False) + "\n"
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    # A lone surrogate (a file name's undecodable byte) as its JSON escape, "\udc80": UTF-8
    # cannot hold it, and the escape reads back as the same string.
    return write_bytes(folder / "summary.json", text.encode("utf-8", "backslashreplace"))
