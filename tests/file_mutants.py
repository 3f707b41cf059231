"""Mutants of the three vcs file formats: the engine of tests/test_file_fuzz.py and
benches/file_fuzz.py (:mod:`fuzz_runner` loads them in a child process).

A mutant is a recipe, a small JSON-able dict drawn by :func:`plan` from a seeded generator,
and :func:`materialise` writes it next to nothing else, so that a child process can rebuild
any mutant from its recipe alone. The families:

``truncate``, ``flip``
    The file cut at a point, or a few bytes set to random values (for the zip formats half of
    them aimed at the zip headers).
``zip``
    One field of a local header, a central-directory entry or the end record rewritten:
    compression method 99 (and bzip2, lzma), "version needed" 9.9, the encrypted, patched and
    strong-encryption flags, sizes, name and extra lengths, offsets, CRCs.
``npy``
    One member's ``.npy`` header edited and the archive rebuilt with valid CRCs: an
    unbalanced parenthesis, huge or negative shapes, object dtype, Fortran order, other
    versions, 65 dimensions, header lengths that lie.
``member``
    Members dropped, swapped, renamed, duplicated, added or replaced (a non-scalar
    ``version``, NaN, out-of-range indices); for the i-representation the JSON header edited
    field by field to values it must refuse, or replaced by hostile JSON (nesting a hundred
    thousand deep, a 5000-digit number, invalid UTF-8).
``meta`` (store)
    ``meta.json`` fields changed with or without re-signing its checksum, or replaced.
``bomb``
    Members that declare more than memory (honest zip sizes over highly compressible zeros,
    or zip sizes that lie), a feature matrix wider than the images allow, sparse store files
    of tens of gigabytes, ``n = 2**62``.
``path``
    A folder, a FIFO, a symlink to ``/dev/zero`` or a symlink loop in place of the file; a
    missing path; an empty file.
``numbers``
    A number of the i-representation's JSON header or the store's ``meta.json`` (signed
    again) replaced by one JSON cannot hold as a float: ``10**400``, ``Infinity``,
    ``-Infinity``, ``NaN``, ``1e308``, ``2**63``; each leaf once, its value drawn, or every
    value at every leaf (``plan(..., numbers="all")``).

A mutant may be harmless (a flipped byte in a zip field Python ignores): then loading it must
give back exactly the original content. :func:`plan` never draws an edit that makes another
valid file (a joint renamed, a row of commands rewritten with a matching checksum).
"""

from __future__ import annotations

import functools
import io
import json
import math
import os
import random
import shutil
import struct
import time
import zlib
from pathlib import Path
from typing import Any

import numpy as np

FORMATS = ("irep", "sightings", "store")
Recipe = dict[str, Any]

# -- the originals --------------------------------------------------------------------------


def make_originals(folder: Path) -> dict[str, Path]:
    """Small real files of each format, from one simulated sighting set: an
    i-representation of 200 sightings (short training), the sightings, and a store of 210
    rows (200 complete, masks kept) in blocks of 12 rows, so that it has many checksums."""
    from vcs.io import store_checksums
    from vcs.io.store import SightingStore
    from vcs.irep import discover
    from vcs.world import demo_scene, sample

    folder.mkdir(parents=True, exist_ok=True)
    s = sample(demo_scene("disk", obstacles=False), 200, seed=0, progress=False)
    irep = discover(
        s.images,
        s.q,
        progress=False,
        max_epochs=20,
        hidden=(8,),
        joint_names=s.joint_names,
        device="cpu",
    )
    paths = {"irep": irep.save(folder / "original.vcs"), "sightings": s.save(folder / "s.npz")}
    saved = store_checksums._BLOCK_BYTES
    store_checksums._BLOCK_BYTES = 12 * int(np.prod(s.images.shape[1:]))
    try:
        store = SightingStore.create(
            folder / "store",
            210,
            s.images.shape[1:],
            s.n_dof,
            joint_names=s.joint_names,
            masks=True,
        )
        store.write(0, s.images[:130], s.q[:130], irep.masks[:130])
        store.write(130, s.images[130:], s.q[130:], irep.masks[130:])
        store.close()
    finally:
        store_checksums._BLOCK_BYTES = saved
    paths["store"] = folder / "store"
    return paths


# -- zip archives, by hand ------------------------------------------------------------------

_LOCAL = {
    "version": (4, "H"),
    "flags": (6, "H"),
    "method": (8, "H"),
    "crc": (14, "I"),
    "csize": (18, "I"),
    "usize": (22, "I"),
    "namelen": (26, "H"),
    "extralen": (28, "H"),
}
_CENTRAL = {
    "made_by": (4, "H"),
    "version": (6, "H"),
    "flags": (8, "H"),
    "method": (10, "H"),
    "crc": (16, "I"),
    "csize": (20, "I"),
    "usize": (24, "I"),
    "namelen": (28, "H"),
    "extralen": (30, "H"),
    "commentlen": (32, "H"),
    "disk": (34, "H"),
    "offset": (42, "I"),
}
_END = {
    "disk": (4, "H"),
    "cd_disk": (6, "H"),
    "entries_here": (8, "H"),
    "entries": (10, "H"),
    "cd_size": (12, "I"),
    "cd_offset": (16, "I"),
    "commentlen": (20, "H"),
}


def _zip_layout(data: bytes) -> tuple[list[tuple[str, int, int]], int]:
    """(name, local header offset, central entry offset) per member, and the end record's."""
    end = data.rfind(b"PK\x05\x06")
    pos = struct.unpack_from("<I", data, end + 16)[0]
    out = []
    while data[pos : pos + 4] == b"PK\x01\x02":
        n, e, c = struct.unpack_from("<HHH", data, pos + 28)
        local = struct.unpack_from("<I", data, pos + 42)[0]
        out.append((data[pos + 46 : pos + 46 + n].decode(), local, pos))
        pos += 46 + n + e + c
    return out, end


def _members(data: bytes) -> list[tuple[str, bytes]]:
    """The archive's members, uncompressed, in order (names with ``.npy``)."""
    import zipfile

    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        return [(name, zf.read(name)) for name in zf.namelist()]


class _Raw:
    """A member's bytes as they go into the archive (already deflated, or stored)."""

    def __init__(self, payload: bytes, method: int, crc: int, usize: int) -> None:
        self.payload, self.method, self.crc, self.usize = payload, method, crc, usize


def _deflated(data: bytes) -> _Raw:
    c = zlib.compressobj(6, zlib.DEFLATED, -15)
    return _Raw(c.compress(data) + c.flush(), 8, zlib.crc32(data), len(data))


def _build_zip(members: list[tuple[str, bytes | _Raw]]) -> bytes:
    """A zip archive as ``zipfile`` would write it, from raw or ready member bytes."""
    out, central = io.BytesIO(), io.BytesIO()
    for name, content in members:
        raw = content if isinstance(content, _Raw) else _deflated(content)
        encoded = name.encode()
        offset = out.tell()
        out.write(
            struct.pack(
                "<4s5H3I2H",
                b"PK\x03\x04",
                20,
                0,
                raw.method,
                0,
                0x21,
                raw.crc,
                len(raw.payload),
                raw.usize,
                len(encoded),
                0,
            )
        )
        out.write(encoded + raw.payload)
        central.write(
            struct.pack(
                "<4s6H3I5HII",
                b"PK\x01\x02",
                20,
                20,
                0,
                raw.method,
                0,
                0x21,
                raw.crc,
                len(raw.payload),
                raw.usize,
                len(encoded),
                0,
                0,
                0,
                0,
                0o600 << 16,
                offset,
            )
        )
        central.write(encoded)
    cd = central.getvalue()
    start = out.tell()
    out.write(cd)
    out.write(
        struct.pack("<4s4H2IH", b"PK\x05\x06", 0, 0, len(members), len(members), len(cd), start, 0)
    )
    return out.getvalue()


def _npy(arr: Any) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.asarray(arr), allow_pickle=False)
    return buf.getvalue()


def _npy_parts(member: bytes) -> tuple[str, bytes]:
    """A ``.npy`` member's header text and its data."""
    major = member[6]
    size = 2 if major == 1 else 4
    length = int.from_bytes(member[8 : 8 + size], "little")
    return member[8 + size : 8 + size + length].decode("latin1"), member[8 + size + length :]


def _npy_with(text: str, data: bytes, major: int = 1, length: int | None = None) -> bytes:
    raw = text.encode("latin1" if major < 3 else "utf-8")
    size = 2 if major == 1 else 4
    declared = len(raw) if length is None else length
    return b"\x93NUMPY" + bytes([major, 0]) + declared.to_bytes(size, "little") + raw + data


# -- .npy header edits (shared by the zip formats and the store's files) --------------------

_SHAPE = "'shape': ("


def _edit_shape(text: str, edit: Any) -> str:
    start = text.index(_SHAPE) + len(_SHAPE)
    end = text.index(")", start)
    dims = [int(d) for d in text[start:end].replace(" ", "").split(",") if d]
    new = edit(dims)
    inner = ", ".join(str(d) for d in new) + ("," if len(new) == 1 else "")
    return text[:start] + inner + text[end:]


NPY_EDITS = (
    "paren_open",
    "paren_close",
    "huge_first",
    "huge_all",
    "negative",
    "object",
    "fortran",
    "big_endian",
    "half",
    "version_9",
    "version_2",
    "version_3",
    "length_huge",
    "length_short",
    "garbage",
    "no_magic",
    "latin1",
    "extra_key",
    "float_dim",
    "dims_65",
    "scalar",
    "reversed",
    "unicode_huge",
    "void",
    "datetime",
    "compact",
)


def edit_npy(member: bytes, edit: str) -> bytes:
    """``member`` (a whole ``.npy``) with its header edited as ``edit`` names."""
    text, data = _npy_parts(member)
    major = 1
    length = None
    if edit == "paren_open":
        text = text.replace(_SHAPE, _SHAPE + "(", 1)
    elif edit == "paren_close":
        text = text.replace("), }", ", }", 1)
    elif edit == "huge_first":
        text = _edit_shape(text, lambda d: [10**12, *d[1:]] if d else [10**12])
    elif edit == "huge_all":
        text = _edit_shape(text, lambda d: [2**40] * max(1, len(d)))
    elif edit == "negative":
        text = text.replace(_SHAPE, _SHAPE + "-", 1)
    elif edit == "object":
        text = text.replace(
            text[text.index("'descr': '") : text.index("', 'fortran")], "'descr': '|O", 1
        )
    elif edit == "fortran":
        text = text.replace("'fortran_order': False", "'fortran_order': True")
    elif edit == "big_endian":
        text = text.replace("'descr': '<", "'descr': '>").replace("'descr': '|u1", "'descr': '>u2")
    elif edit == "half":
        text = text.replace(
            text[text.index("'descr': '") : text.index("', 'fortran")], "'descr': '<f2", 1
        )
    elif edit == "version_9":
        return b"\x93NUMPY\x09\x00" + member[8:]
    elif edit in ("version_2", "version_3"):  # valid: numpy writes both
        major = 2 if edit == "version_2" else 3
    elif edit == "length_huge":
        length = 0xFFFF
    elif edit == "length_short":
        length = len(text) - 9
    elif edit == "garbage":
        text = text.rstrip("\n") + "\x00junk\n"
    elif edit == "no_magic":
        return b"\x92NUMPZ" + member[6:]
    elif edit == "latin1":
        text = text.replace("'descr'", "'d\xe9scr'")
    elif edit == "extra_key":
        text = text.replace("}", "'evil': __import__('os'), }", 1)
    elif edit == "float_dim":
        text = text.replace(_SHAPE, _SHAPE + "1.5, ", 1)
    elif edit == "dims_65":
        text = _edit_shape(text, lambda d: [1] * 65)
    elif edit == "scalar":
        text = _edit_shape(text, lambda d: [])
    elif edit == "reversed":
        text = _edit_shape(text, lambda d: d[::-1] if len(set(d)) > 1 else [*d, 1])
    elif edit == "unicode_huge":
        text = text.replace(
            text[text.index("'descr': '") : text.index("', 'fortran")], "'descr': '<U999999999", 1
        )
    elif edit == "void":
        text = text.replace(
            text[text.index("'descr': '") : text.index("', 'fortran")], "'descr': '|V8", 1
        )
    elif edit == "datetime":
        text = text.replace(
            text[text.index("'descr': '") : text.index("', 'fortran")], "'descr': '<M8", 1
        )
    elif edit == "compact":  # valid: the same shape without the spaces numpy writes
        start = text.index(_SHAPE) + len(_SHAPE)
        end = text.index(")", start)
        text = text[:start] + text[start:end].replace(" ", "") + text[end:]
    else:
        raise ValueError(edit)
    return _npy_with(text, data, major, length)


# -- recipes for the two zip formats -------------------------------------------------------

_ZIP_EDITS = (
    [("central", "method", v) for v in (99, 12, 14, 0, 1)]
    + [("local", "method", v) for v in (99, 0)]
    + [("central", "version", v) for v in (99, 63, 0)]
    + [("local", "version", 99)]
    + [("central", "flags", v) for v in (0x1, 0x20, 0x40, 0x8, 0x800)]
    + [("local", "flags", v) for v in (0x1, 0x20, 0x40, 0x8)]
    + [
        (w, f, v)
        for w in ("central", "local")
        for f in ("csize", "usize")
        for v in ("zero", "one", "max", "minus", "plus", "double", "huge")
    ]
    + [
        (w, f, v)
        for w in ("central", "local")
        for f in ("namelen", "extralen")
        for v in ("zero", "plus", "max")
    ]
    + [
        ("central", "crc", "plus"),
        ("local", "crc", "plus"),
        ("central", "commentlen", "max"),
        ("central", "disk", "one"),
        ("central", "offset", "plus"),
        ("central", "offset", "max"),
    ]
)
_END_EDITS = [(f, v) for f in _END for v in ("zero", "plus", "max", "minus")]


def _field_value(old: int, how: Any, fmt: str) -> int:
    top = 0xFFFF if fmt == "H" else 0xFFFFFFFF
    table = {
        "zero": 0,
        "one": 1,
        "max": top,
        "minus": max(0, old - 1),
        "plus": min(top, old + 1),
        "double": min(top, 2 * old),
        "huge": min(top, 1 << 31),
    }
    return how if isinstance(how, int) else table[how]


def _sightings_members(rng: random.Random, names: list[str]) -> list[Recipe]:
    out: list[Recipe] = [
        {"action": "replace", "member": "version.npy", "value": "version_pair"},
        {"action": "replace", "member": "version.npy", "value": "version_2"},
        {"action": "replace", "member": "version.npy", "value": "version_float"},
        {"action": "replace", "member": "version.npy", "value": "version_text"},
        {"action": "replace", "member": "format.npy", "value": "format_other"},
        {"action": "replace", "member": "format.npy", "value": "format_pair"},
        {"action": "replace", "member": "q.npy", "value": "q_nan"},
        {"action": "replace", "member": "q.npy", "value": "q_column"},
        {"action": "replace", "member": "q.npy", "value": "q_short"},
        {"action": "replace", "member": "images.npy", "value": "images_short"},
        {"action": "replace", "member": "images.npy", "value": "images_grey"},
        {"action": "replace", "member": "images.npy", "value": "images_cameras"},
        {"action": "replace", "member": "joint_names.npy", "value": "names_one"},
        {"action": "replace", "member": "joint_names.npy", "value": "names_not_unicode"},
        {"action": "replace", "member": "camera_names.npy", "value": "names_two_same"},
    ]
    return out


_HEADER_EDITS: list[tuple[str, list[Any]]] = [
    ("format", ["vcs-other", None, 1]),
    ("version", [0, 3, "2", True, None, 2.0]),
    ("dof", [0, -1, 2.5, "2", None, True, 10**30, 3]),
    ("n_fitted", [0, -1, 201, "x", None, 1]),
    ("joint_names", [[], "xy", [1, 2], ["x"], ["x", "y", "z"], None]),
    ("dof_evidence", [5, None, []]),
    ("settings", ["x", [], None]),
    ("settings.n_neighbors", [0, -1, "x", 2.5]),
    ("settings.blur", [-1, "NaN", "x", None]),
    ("settings.hidden", [[0], [-1], "x", [1.5]]),
    ("settings.smoothing", [-1, "NaN", "Infinity"]),
    ("settings.learning_rate", [0, -1, "x"]),
    ("settings.geodesics", ["x", 3]),
    ("settings.neighbourhoods", ["x"]),
    ("settings.axes", ["x"]),
    ("settings.disconnected", ["x"]),
    ("settings.max_epochs", [0, -3]),
    ("settings.random_state", [-1, "x"]),
    ("settings.segmentation", ["x", {"threshold": -1}, {"min_area": 0}]),
    ("querier", ["x", None]),
    ("querier.n_neighbors", [0, 1000, "x", None, 2.5, 200]),
    ("querier.reg", [-1, 0, "NaN", "x"]),
    ("querier.blur", [-1, "NaN", 0.5, 0.0, "x"]),
    ("querier.threshold", [-1, "NaN", "Infinity", "x"]),
    ("querier.residual_scale", [0, -1, "NaN", None]),
    ("querier.threshold_in_use", [-1, "NaN", "Infinity", None, "x"]),
    ("maps", ["x", {}]),
    ("maps.forward", ["x", None]),
    ("maps.forward.n_features_in", [3, 0, -1, "2"]),
    ("maps.forward.n_outputs", [3, 0]),
    ("maps.forward.hidden", [[1000000], [-1], "x", [9]]),
    ("maps.forward.activation", ["nonexistent", 5]),
    ("maps.forward.params", ["x", {"learning_rate": -1}]),
    ("maps.inverse.hidden", [[], [8, 8]]),
    ("arrays", ["x", [], {}]),
    ("arrays.images", ["x", {"dtype": "|u1"}]),
    (
        "arrays.images.shape",
        [[200, 64, 64, 4], [2**40, 64, 64, 3], [-1, 64, 64, 3], [200, 64, 64], [0, 64, 64, 3]],
    ),
    ("arrays.images.dtype", ["<f4", "|O", 5]),
    ("arrays.features.shape", ["D+1", "D*1000", [200]]),
    ("arrays.q.dtype", ["<f4", "|O"]),
    ("arrays.q.crc32", ["flip", -1, 2**32, "x"]),
    ("arrays.graph_indices.shape", [[1, 2], [-1]]),
    ("arrays.residual_variance.shape", [[2, 3]]),
    ("fidelity", ["x", 5, []]),
    ("fidelity.joints", ["x", None, [{}]]),
    ("fidelity.tolerance", [None, "x", []]),
]

_HEADER_RAW = ("deep", "long_int", "not_utf8", "list", "nan", "empty_object", "too_long", "empty")

_IREP_REPLACE = (
    "q_nan_signed",
    "knn_out_of_range_signed",
    "indptr_bad_signed",
    "graph_negative_signed",
    "images_zeros",
    "v_swapped_with_q",
    "x_mean_swapped",
    "features_zeros",
    "features_huge_signed",
)


def _irep_members(rng: random.Random, names: list[str]) -> list[Recipe]:
    out: list[Recipe] = []
    for path, values in _HEADER_EDITS:
        for value in values:
            out.append({"action": "header", "path": path, "value": value})
    out += [{"action": "header_raw", "value": v} for v in _HEADER_RAW]
    out += [{"action": "replace", "member": "", "value": v} for v in _IREP_REPLACE]
    return out


def _zip_recipes(fmt: str, data: bytes, rng: random.Random) -> list[Recipe]:
    layout, _ = _zip_layout(data)
    names = [name for name, _, _ in layout]
    fixed: list[Recipe] = []
    for where, field, value in _ZIP_EDITS:
        member = rng.randrange(len(names))
        fixed.append(
            {"op": "zip", "where": where, "field": field, "value": value, "member": member}
        )
    for field, value in _END_EDITS:
        fixed.append({"op": "zip", "where": "end", "field": field, "value": value, "member": 0})
    for edit in NPY_EDITS:
        fixed.append({"op": "npy", "member": rng.choice(names), "edit": edit})
    for name in names:
        fixed.append({"op": "npy", "member": name, "edit": rng.choice(NPY_EDITS)})
    members = [
        {"action": "drop", "member": rng.choice(names)},
        {"action": "drop", "member": names[0]},
        {"action": "swap", "a": names[0], "b": names[-1]},
        {"action": "dup", "member": rng.choice(names)},
        {"action": "rename", "member": rng.choice(names), "to": "evil.npy"},
        {"action": "rename", "member": rng.choice(names), "to": "../evil.npy"},
        {"action": "extra", "name": "evil.npy"},
        {"action": "extra", "name": "evil.txt"},
        {"action": "stored"},  # valid: every member stored, not deflated
        {"action": "reorder"},  # valid: members in another order
    ]
    for _ in range(6):
        a, b = rng.sample(names, 2)
        members.append({"action": "swap", "a": a, "b": b})
    members += (_irep_members if fmt == "irep" else _sightings_members)(rng, names)
    fixed += [{"op": "member", **m} for m in members]
    fixed += [{"op": "bomb", "kind": k} for k in _BOMBS[fmt]]
    fixed += [{"op": "path", "kind": k} for k in _PATHS]
    return fixed


def _zip_regions(data: bytes) -> list[tuple[int, int]]:
    layout, end = _zip_layout(data)
    regions = [(end, len(data))]
    for _, local, central in layout:
        regions += [(local, local + 60), (central, central + 60)]
    return regions


def _random_recipe(
    data_len: int,
    regions: list[tuple[int, int]],
    rng: random.Random,
    truncate: bool,
    file: str | None = None,
) -> Recipe:
    """A truncation at a random point (three in five near the start or the end, where the
    headers are), or one to three bytes set to random values (half in ``regions``)."""
    extra = {"file": file} if file is not None else {}
    if truncate:
        r = rng.random()
        near = min(4096, data_len)
        if r < 0.4:
            at = rng.randrange(data_len)
        elif r < 0.7:
            at = rng.randrange(near)
        else:
            at = data_len - 1 - rng.randrange(near)
        return {"op": "truncate", "at": at, **extra}
    flips = []
    for _ in range(rng.choice((1, 1, 2, 3))):
        if regions and rng.random() < 0.5:
            lo, hi = rng.choice(regions)
            off = rng.randrange(lo, min(hi, data_len))
        else:
            off = rng.randrange(data_len)
        flips.append([off, rng.randrange(256)])
    return {"op": "flip", "bytes": flips, **extra}


def _random_recipes(
    data_len: int, regions: list[tuple[int, int]], rng: random.Random, n: int
) -> list[Recipe]:
    """A third truncations, two thirds flips."""
    return [_random_recipe(data_len, regions, rng, i % 3 == 0) for i in range(n)]


# -- recipes for the store -------------------------------------------------------------------

_STORE_FILES = ("meta.json", "images.npy", "q.npy", "masks.npy")
_META_UNSIGNED: list[tuple[str, Any]] = [
    ("n", 211),
    ("complete", 199),
    ("joint_names", ["x", "z"]),
    ("camera_names", ["cam"]),
    ("sampling", {"seed": 1}),
    ("checksums.q.0", "plus"),
    ("meta_crc32", "plus"),
    ("n_dof", 3),
    ("image_shape", [64, 64, 4]),
]
_META_SIGNED: list[tuple[str, Any]] = [
    ("n", 0),
    ("n", -1),
    ("n", 2.5),
    ("n", "210"),
    ("complete", -1),
    ("complete", 211),
    ("complete", True),
    ("image_shape", [64, 64]),
    ("image_shape", [0, 64, 3]),
    ("image_shape", [64, 64, 4]),
    ("image_shape", "x"),
    ("n_dof", 3),
    ("n_dof", 0),
    ("joint_names", ["x"]),
    ("joint_names", [1, 2]),
    ("camera_names", []),
    ("camera_names", ["a", "a"]),
    ("camera_names", ["a", "b"]),
    ("mask_words", 7),
    ("mask_words", None),
    ("sampling", "x"),
    ("sampling", []),
    ("checksums", None),
    ("checksums", "x"),
    ("checksums.block_rows", 0),
    ("checksums.block_rows", 13),
    ("checksums.block_rows", -1),
    ("checksums.images", []),
    ("checksums.images.0", "plus"),
    ("checksums.masks.3", "plus"),
    ("checksums.q.16", -1),
    ("checksums.q.16", 2**32),
    ("checksums.extra", []),
    ("version", 3),
    ("version", 0),
    ("version", "2"),
    ("format", "other"),
    ("version_1", None),
]
_META_RAW = (
    "deep",
    "long_int",
    "not_utf8",
    "list",
    "nan",
    "empty_object",
    "too_long",
    "empty",
    "bom",
)
_BOMBS = {
    "irep": ("features_wide", "images_huge", "usize_lie", "zeros_total"),
    "sightings": ("images_zeros", "images_zeros_total", "usize_lie", "q_zeros"),
    "store": ("sparse", "n_2_62", "sparse_q"),
}
_PATHS = ("folder", "fifo", "dev_zero", "loop", "missing", "empty")
_STORE_PATHS = ("folder_is_file", "missing", "empty_folder")


def _store_fixed() -> list[Recipe]:
    fixed: list[Recipe] = []
    for file in _STORE_FILES[1:]:
        for edit in NPY_EDITS:
            fixed.append({"op": "npy", "file": file, "edit": edit})
    fixed += [{"op": "meta", "path": p, "value": v, "signed": False} for p, v in _META_UNSIGNED]
    fixed += [{"op": "meta", "path": p, "value": v, "signed": True} for p, v in _META_SIGNED]
    fixed += [{"op": "meta_raw", "value": v} for v in _META_RAW]
    for file in _STORE_FILES:
        for kind in _PATHS:
            if kind != "empty" or file != "meta.json":
                fixed.append({"op": "path", "kind": kind, "file": file})
    fixed += [{"op": "path", "kind": k} for k in _STORE_PATHS]
    fixed += [
        {"op": "swap_files", "a": "images.npy", "b": "masks.npy"},
        {"op": "swap_files", "a": "q.npy", "b": "masks.npy"},
    ]
    fixed += [{"op": "bomb", "kind": k} for k in _BOMBS["store"]]
    return fixed


def _store_random(folder: Path, rng: random.Random, n: int) -> list[Recipe]:
    """Truncations and flips spread over the four files, a fifth of them in meta.json;
    half the flips of an array file hit its ``.npy`` header."""
    out: list[Recipe] = []
    for i in range(n):
        file = _STORE_FILES[i % 4] if i % 5 else "meta.json"
        regions = [(0, 128)] if file != "meta.json" else []
        size = (folder / file).stat().st_size
        out.append(_random_recipe(size, regions, rng, i % 3 == 0, file))
    return out


#: Numbers no field of either format holds: beyond a float or 64 bits, infinite, or NaN
#: (drawn only where NaN is not a value: the maps' held-out errors are NaN when nothing was
#: held out). A finite float such as 1e308 is not drawn: where a field takes any float it
#: would make another valid file.
HOSTILE_NUMBERS: tuple[Any, ...] = ("big_int", "Infinity", "-Infinity", "NaN", 2**63)
_NAN_IS_A_VALUE = ("validation_rmse", "inverse_error")
#: ... and infinity, a joint's resolution where it changes no pixel.
_INF_IS_A_VALUE = ("resolution",)


def _number_paths(obj: Any, prefix: str = "") -> list[str]:
    """The dotted paths of the numbers in a JSON value; of a list of numbers only its first
    and last (a training history of hundreds reads the same)."""
    if isinstance(obj, bool):
        return []
    if isinstance(obj, int | float):
        return [prefix]
    out: list[str] = []
    if isinstance(obj, dict):
        for key, value in obj.items():
            out += _number_paths(value, f"{prefix}.{key}" if prefix else key)
    elif isinstance(obj, list):
        keep = {0, len(obj) - 1} if all(isinstance(v, int | float) for v in obj) else None
        for i, value in enumerate(obj):
            if keep is None or i in keep:
                out += _number_paths(value, f"{prefix}.{i}")
    return out


def _under(path: str, keys: tuple[str, ...]) -> bool:
    return any(f".{key}." in f".{path}." for key in keys)


def _number_recipes(doc: Any, rng: random.Random, numbers: str) -> list[Recipe]:
    out = []
    for path in _number_paths(doc):
        values = [
            v
            for v in HOSTILE_NUMBERS
            if not (v == "NaN" and _under(path, _NAN_IS_A_VALUE))
            and not (v == "Infinity" and _under(path, _INF_IS_A_VALUE))
        ]
        drawn = values if numbers == "all" else [rng.choice(values)]
        out += [{"path": path, "value": v} for v in drawn]
    return out


def plan(fmt: str, original: Path, n: int, seed: int, numbers: str = "one") -> list[Recipe]:
    """Mutants of ``original``, drawn from ``seed``: every fixed edit of the format, then
    random truncations and flips, a third of ``n`` at least and as many as make ``n``; each
    recipe carries its format and index."""
    rng = random.Random(f"{fmt}-{seed}")
    if fmt == "store":
        fixed = _store_fixed()
        meta = json.loads((original / "meta.json").read_text())
        fixed += [
            {"op": "meta", "signed": True, "family": "numbers", **r}
            for r in _number_recipes(meta, rng, numbers)
            if r["path"] != "meta_crc32"  # signing writes it again: the original
        ]
    else:
        data = original.read_bytes()
        fixed = _zip_recipes(fmt, data, rng)
        if fmt == "irep":
            header = _json_header(_members(data))
            fixed += [
                {"op": "member", "action": "header", "family": "numbers", **r}
                for r in _number_recipes(header, rng, numbers)
            ]
    n_random = max(n - len(fixed), n // 3)
    if fmt == "store":
        rand = _store_random(original, rng, n_random)
    else:
        rand = _random_recipes(len(data), _zip_regions(data), rng, n_random)
    return [{"format": fmt, "index": i, **r} for i, r in enumerate(fixed + rand)]


def family(recipe: Recipe) -> str:
    if "family" in recipe:
        return str(recipe["family"])
    return {"meta_raw": "meta", "swap_files": "member"}.get(recipe["op"], recipe["op"])


# -- materialising ----------------------------------------------------------------------------


@functools.lru_cache(maxsize=16)
def zeros_crc(n_bytes: int, start: int = 0) -> int:
    """CRC-32 of ``n_bytes`` zero bytes following data whose CRC-32 is ``start``."""
    crc, chunk = start, bytes(1 << 20)
    for _ in range(n_bytes >> 20):
        crc = zlib.crc32(chunk, crc)
    return zlib.crc32(bytes(n_bytes & ((1 << 20) - 1)), crc)


def _zeros_member(header: bytes, n_zero: int) -> _Raw:
    """A deflated ``.npy``: ``header`` then ``n_zero`` zero bytes, compressed in
    milliseconds. After a full flush deflate starts afresh, byte-aligned, so every MiB of
    zeros compresses to the same bytes: compress one, repeat it."""
    c = zlib.compressobj(9, zlib.DEFLATED, -15)
    payload = c.compress(header) + c.flush(zlib.Z_FULL_FLUSH)
    k, rest = divmod(n_zero, 1 << 20)
    if k:
        payload += (c.compress(bytes(1 << 20)) + c.flush(zlib.Z_FULL_FLUSH)) * k
    payload += c.compress(bytes(rest)) + c.flush()
    return _Raw(payload, 8, zeros_crc(n_zero, zlib.crc32(header)), len(header) + n_zero)


def _npy_header_bytes(descr: str, shape: tuple[int, ...]) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        buf, {"descr": descr, "fortran_order": False, "shape": shape}
    )
    return buf.getvalue()


def _json_header(members: list[tuple[str, bytes | _Raw]]) -> dict[str, Any]:
    raw = dict(members)["header.npy"]
    assert isinstance(raw, bytes)
    return json.loads(_npy_parts(raw)[1].decode())


def _set_json_header(
    members: list[tuple[str, bytes | _Raw]], header: Any, text: bytes | None = None
) -> None:
    blob = json.dumps(header).encode() if text is None else text
    i = [n for n, _ in members].index("header.npy")
    members[i] = ("header.npy", _npy(np.frombuffer(blob, np.uint8)))


_SPECIAL = {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf, "big_int": 10**400}


def _value(v: Any) -> Any:
    return _SPECIAL.get(v, v) if isinstance(v, str) else v


def _set_path(obj: Any, dotted: str, value: Any) -> None:
    keys = dotted.split(".")
    for key in keys[:-1]:
        obj = obj[int(key)] if isinstance(obj, list) else obj.setdefault(key, {})
    last = keys[-1]
    old = obj[int(last)] if isinstance(obj, list) else obj.get(last)
    if value == "plus":
        value = (old + 1) % (1 << 32)
    elif value == "flip":
        value = old ^ 1
    if isinstance(obj, list):
        obj[int(last)] = _value(value)
    else:
        obj[last] = _value(value)


def _header_edit(header: dict[str, Any], path: str, value: Any) -> None:
    if path == "arrays.features.shape" and isinstance(value, str):
        n, d = header["arrays"]["features"]["shape"]
        value = [n, d + 1] if value == "D+1" else [n, d * 1000]
    _set_path(header, path, value)


def _hostile_json(kind: str) -> bytes:
    return {
        "deep": b"[" * 100_000 + b"]" * 100_000,
        "long_int": b'{"format": "vcs-irep", "version": ' + b"7" * 5000 + b"}",
        "not_utf8": b'{"format": "\xff\xfe"}',
        "list": b"[1, 2, 3]",
        "nan": b"NaN",
        "empty_object": b"{}",
        "too_long": b" " * ((1 << 26) + 16) + b"{}",
        "empty": b"",
        "bom": b"\xef\xbb\xbf{}",
    }[kind]


def _signed_replace(members: list[tuple[str, bytes | _Raw]], name: str, arr: np.ndarray) -> None:
    """Replace member ``name`` by ``arr`` and its checksum in the header to match."""
    from vcs.io.safe_npz import array_crc32

    i = [n for n, _ in members].index(f"{name}.npy")
    members[i] = (f"{name}.npy", _npy(arr))
    header = _json_header(members)
    header["arrays"][name]["crc32"] = array_crc32(arr)
    _set_json_header(members, header)


def _irep_replace(members: list[tuple[str, bytes | _Raw]], value: str) -> None:
    arrays = {n[:-4]: np.load(io.BytesIO(b)) for n, b in members if isinstance(b, bytes)}
    index = {n: i for i, (n, _) in enumerate(members)}

    def put(name: str, arr: np.ndarray) -> None:
        members[index[f"{name}.npy"]] = (f"{name}.npy", _npy(arr))

    if value == "q_nan_signed":
        q = arrays["q"].copy()
        q[3, 1] = np.nan
        _signed_replace(members, "q", q)
    elif value == "knn_out_of_range_signed":
        k = arrays["knn_indices"].copy()
        k[5, 0] = len(k)
        _signed_replace(members, "knn_indices", k)
    elif value == "indptr_bad_signed":
        p = arrays["graph_indptr"].copy()
        p[10] = p[20]
        _signed_replace(members, "graph_indptr", p)
    elif value == "graph_negative_signed":
        g = arrays["graph_indices"].copy()
        g[0] = -1
        _signed_replace(members, "graph_indices", g)
    elif value == "images_zeros":
        put("images", np.zeros_like(arrays["images"]))
    elif value == "v_swapped_with_q":
        put("v", arrays["q"])
        put("q", arrays["v"])
    elif value == "x_mean_swapped":
        put("forward.x_mean", arrays["inverse.x_mean"])
        put("inverse.x_mean", arrays["forward.x_mean"])
    elif value == "features_zeros":
        put("features", np.zeros_like(arrays["features"]))
    elif value == "features_huge_signed":
        # Finite, but squared past float32: the query's neighbour search overflowed.
        _signed_replace(members, "features", np.full_like(arrays["features"], 3e38))
    else:
        raise ValueError(value)


def _sightings_replace(members: list[tuple[str, bytes | _Raw]], name: str, value: str) -> None:
    arrays = {n[:-4]: np.load(io.BytesIO(b)) for n, b in members if isinstance(b, bytes)}
    q, images = arrays["q"], arrays["images"]
    make = {
        "version_pair": lambda: np.array([1, 1]),
        "version_2": lambda: np.array(2),
        "version_float": lambda: np.array(1.0),
        "version_text": lambda: np.array("1"),
        "format_other": lambda: np.array("vcs-irep"),
        "format_pair": lambda: np.array(["vcs-sightings", "vcs-sightings"]),
        "q_nan": lambda: np.where(np.arange(q.size).reshape(q.shape) == 7, np.nan, q),
        "q_column": lambda: q[:, :1],
        "q_short": lambda: q[:-1],
        "images_short": lambda: images[:-1],
        "images_grey": lambda: images[..., 0],
        "images_cameras": lambda: images[:, None],
        "names_one": lambda: np.array(["x"]),
        "names_two_same": lambda: np.array(["a", "a"]),
    }
    i = [n for n, _ in members].index(name)
    if value == "names_not_unicode":  # a code point beyond unicode, as numpy stores text
        members[i] = (name, _npy_header_bytes("<U1", (2,)) + struct.pack("<2I", 0x110000, 0x41))
    else:
        members[i] = (name, _npy(make[value]()))


def _member_action(
    recipe: Recipe, fmt: str, members: list[tuple[str, bytes | _Raw]]
) -> list[tuple[str, bytes | _Raw]]:
    action = recipe["action"]
    names = [n for n, _ in members]
    if action == "drop":
        return [(n, b) for n, b in members if n != recipe["member"]]
    if action == "swap":
        d = dict(members)
        a, b = recipe["a"], recipe["b"]
        return [(n, d[b] if n == a else d[a] if n == b else c) for n, c in members]
    if action == "dup":
        return members + [(recipe["member"], dict(members)[recipe["member"]])]
    if action == "rename":
        return [(recipe["to"] if n == recipe["member"] else n, b) for n, b in members]
    if action == "extra":
        return members + [(recipe["name"], _npy(np.zeros(3)))]
    if action == "stored":
        out: list[tuple[str, bytes | _Raw]] = []
        for n, b in members:
            assert isinstance(b, bytes)
            out.append((n, _Raw(b, 0, zlib.crc32(b), len(b))))
        return out
    if action == "reorder":
        return members[::-1]
    members = list(members)
    if action == "header":
        header = _json_header(members)
        _header_edit(header, recipe["path"], recipe["value"])
        _set_json_header(members, header)
    elif action == "header_raw":
        _set_json_header(members, None, _hostile_json(recipe["value"]))
    elif action == "replace" and fmt == "irep":
        _irep_replace(members, recipe["value"])
    elif action == "replace":
        _sightings_replace(members, recipe["member"], recipe["value"])
    else:
        raise ValueError(action)
    assert names  # the order of the others is kept
    return members


# The memory a bomb declares: above any budget a child of fuzz_runner gives a file (it
# limits the address space to 1 GiB above what it uses), and below 4 GiB (no zip64).
BOMB_BYTES = 1200 << 20
# Between half the child's headroom (the budget) and the headroom itself: refused by the
# budget alone, allocated without one.
TOTAL_BYTES = 700 << 20


def _bomb(
    kind: str, fmt: str, members: list[tuple[str, bytes | _Raw]]
) -> list[tuple[str, bytes | _Raw]]:
    members = list(members)
    index = {n: i for i, (n, _) in enumerate(members)}
    if kind == "usize_lie":
        # A member whose zip entry claims 4 GiB from its few compressed bytes.
        raw = _deflated(dict(members)["q.npy"])  # type: ignore[arg-type]
        raw.usize = 0xFFFFFFF0
        members[index["q.npy"]] = ("q.npy", raw)
        return members
    if fmt == "sightings":
        row = 64 * 64 * 3
        n = (BOMB_BYTES if kind != "images_zeros_total" else TOTAL_BYTES) // row
        if kind == "q_zeros":
            head = _npy_header_bytes("<f8", (BOMB_BYTES // 16, 2))
            members[index["q.npy"]] = ("q.npy", _zeros_member(head, (BOMB_BYTES // 16) * 16))
            return members
        head = _npy_header_bytes("|u1", (n, 64, 64, 3))
        members[index["images.npy"]] = ("images.npy", _zeros_member(head, n * row))
        members[index["q.npy"]] = ("q.npy", _npy(np.zeros((n, 2))))
        return members
    header = _json_header(members)
    if kind == "features_wide":
        n, d = header["arrays"]["features"]["shape"]
        wide = BOMB_BYTES // (4 * n)
        header["arrays"]["features"]["shape"] = [n, wide]
        header["arrays"]["features"]["crc32"] = zeros_crc(4 * n * wide)
        head = _npy_header_bytes("<f4", (n, wide))
        members[index["features.npy"]] = ("features.npy", _zeros_member(head, 4 * n * wide))
    elif kind == "images_huge":
        side = int(math.sqrt(BOMB_BYTES / (3 * 200)))
        header["arrays"]["images"]["shape"] = [200, side, side, 3]
        header["arrays"]["images"]["crc32"] = zeros_crc(200 * side * side * 3)
        head = _npy_header_bytes("|u1", (200, side, side, 3))
        members[index["images.npy"]] = ("images.npy", _zeros_member(head, 200 * side * side * 3))
    elif kind == "zeros_total":
        # Two members each within deflate's ratio, together above the budget.
        n, d = header["arrays"]["features"]["shape"]
        wide = TOTAL_BYTES // (4 * n)
        header["arrays"]["features"]["shape"] = [n, wide]
        head = _npy_header_bytes("<f4", (n, wide))
        members[index["features.npy"]] = ("features.npy", _zeros_member(head, 4 * n * wide))
    else:
        raise ValueError(kind)
    _set_json_header(members, header)
    return members


def _path_mutant(kind: str, dest: Path, original: Path | None) -> None:
    if kind == "folder":
        dest.mkdir()
        if original is not None:
            shutil.copy(original, dest / "inside")
    elif kind == "fifo":
        os.mkfifo(dest)
    elif kind == "dev_zero":
        dest.symlink_to("/dev/zero")
    elif kind == "loop":
        dest.symlink_to(dest.name)
    elif kind == "empty":
        dest.write_bytes(b"")
    elif kind == "missing":
        pass
    else:
        raise ValueError(kind)


def _set_field(data: bytearray, offset: int, fmt: str, how: Any) -> None:
    old = struct.unpack_from("<" + fmt, data, offset)[0]
    struct.pack_into("<" + fmt, data, offset, _field_value(old, how, fmt))


def _zip_mutant(recipe: Recipe, fmt: str, data: bytes) -> bytes:
    op = recipe["op"]
    if op == "truncate":
        return data[: recipe["at"]]
    if op == "flip":
        b = bytearray(data)
        for off, val in recipe["bytes"]:
            b[off] = val
        return bytes(b)
    if op == "zip":
        b = bytearray(data)
        layout, end = _zip_layout(data)
        _, local, central = layout[recipe["member"]]
        table, base = {
            "local": (_LOCAL, local),
            "central": (_CENTRAL, central),
            "end": (_END, end),
        }[recipe["where"]]
        off, f = table[recipe["field"]]
        _set_field(b, base + off, f, recipe["value"])
        return bytes(b)
    members: list[tuple[str, bytes | _Raw]] = list(_members(data))
    if op == "npy":
        members = [
            (n, edit_npy(b, recipe["edit"]) if n == recipe["member"] else b) for n, b in members
        ]  # type: ignore[arg-type]
    elif op == "member":
        members = _member_action(recipe, fmt, members)
    elif op == "bomb":
        members = _bomb(recipe["kind"], fmt, members)
    else:
        raise ValueError(op)
    return _build_zip(members)


def _store_meta_edit(folder: Path, recipe: Recipe) -> None:
    from vcs.io.store_meta import meta_crc32

    path = folder / "meta.json"
    meta = json.loads(path.read_text())
    if recipe["path"] == "version_1":  # a valid version-1 store: no checksums at all
        meta.pop("checksums")
        meta.pop("meta_crc32")
        meta["version"] = 1
        path.write_text(json.dumps(meta))
        return
    _set_path(meta, recipe["path"], recipe["value"])
    if recipe["signed"]:
        meta["meta_crc32"] = meta_crc32(meta)
    path.write_text(json.dumps(meta))


def _store_bomb(folder: Path, kind: str) -> None:
    """The store claims many more rows; its files are made sparse to match and its metadata
    is re-signed, so only the size of the claim is wrong."""
    from vcs.io.store_meta import meta_crc32

    meta = json.loads((folder / "meta.json").read_text())
    n = 2**62 if kind == "n_2_62" else (64 << 30) // (64 * 64 * 3)
    meta["n"] = n
    meta["meta_crc32"] = meta_crc32(meta)
    (folder / "meta.json").write_text(json.dumps(meta))
    for file in ("images.npy", "q.npy", "masks.npy"):
        if kind == "sparse_q" and file != "q.npy":
            continue
        path = folder / file
        data = path.read_bytes()
        text, _ = _npy_parts(data)
        new = _edit_shape(text, lambda d: [n, *d[1:]])
        header = _npy_with(new.rstrip("\n").ljust(len(text) - 1) + "\n", b"")
        with open(path, "r+b") as fh:
            fh.write(header)
            if kind != "n_2_62":
                itemsize = {"images.npy": 1, "q.npy": 8, "masks.npy": 8}[file]
                row = math.prod(_shape_of(new)[1:]) * itemsize
                fh.truncate(len(header) + n * row)


def _shape_of(text: str) -> list[int]:
    start = text.index(_SHAPE) + len(_SHAPE)
    return [int(d) for d in text[start : text.index(")", start)].replace(" ", "").split(",") if d]


def _store_mutant(recipe: Recipe, original: Path, dest: Path) -> Path:
    op = recipe["op"]
    if op == "path" and recipe.get("file") is None:
        kind = recipe["kind"]
        if kind == "folder_is_file":
            dest.write_bytes((original / "meta.json").read_bytes())
        elif kind == "empty_folder":
            dest.mkdir()
        return dest
    shutil.copytree(original, dest)
    file = dest / recipe.get("file", "meta.json")
    if op == "truncate":
        with open(file, "r+b") as fh:
            fh.truncate(recipe["at"])
    elif op == "flip":
        b = bytearray(file.read_bytes())
        for off, val in recipe["bytes"]:
            b[off] = val
        file.write_bytes(bytes(b))
    elif op == "npy":
        file.write_bytes(edit_npy(file.read_bytes(), recipe["edit"]))
    elif op == "meta":
        _store_meta_edit(dest, recipe)
    elif op == "meta_raw":
        file.write_bytes(_hostile_json(recipe["value"]))
    elif op == "path":
        file.unlink()
        _path_mutant(recipe["kind"], file, None)
    elif op == "swap_files":
        a, b = dest / recipe["a"], dest / recipe["b"]
        tmp = dest / "swap.tmp"
        a.rename(tmp)
        b.rename(a)
        tmp.rename(b)
    elif op == "bomb":
        _store_bomb(dest, recipe["kind"])
    else:
        raise ValueError(op)
    return dest


def materialise(recipe: Recipe, original: Path, workdir: Path) -> Path:
    """Write the mutant ``recipe`` of ``original`` under ``workdir``; returns the path to load
    (a file, or the store's folder).

    The op ``selftest`` (never drawn by :func:`plan`) kills or stalls the process that
    materialises it, so that a test can check the runner attributes crashes and hangs.
    """
    fmt = recipe["format"]
    if recipe["op"] == "selftest":
        if recipe["do"] == "crash":
            os.kill(os.getpid(), 9)
        time.sleep(3600)
    dest = workdir / ("store" if fmt == "store" else original.name)
    if fmt == "store":
        return _store_mutant(recipe, original, dest)
    if recipe["op"] == "path":
        _path_mutant(recipe["kind"], dest, original)
        return dest
    dest.write_bytes(_zip_mutant(recipe, fmt, original.read_bytes()))
    return dest


def may_be_missing(recipe: Recipe) -> bool:
    """Whether FileNotFoundError is a right answer: the path, or the store's metadata, is
    not there."""
    if recipe["op"] != "path":
        return False
    if recipe["format"] != "store":
        return recipe["kind"] == "missing"
    file = recipe.get("file")
    return recipe["kind"] in ("missing", "empty_folder") and file in (None, "meta.json")
