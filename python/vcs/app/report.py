"""The report of a run of the pipeline: what a person would rather look at than numbers.

A run leaves a folder that opens in a browser with no server: ``index.html`` (written by
:func:`write_index`) shows the summary, the tables and every figure; ``summary.json`` (written by
:func:`write_summary`) keeps the same numbers for programs. The figures are

- :func:`filmstrip`: the robot along a planned path, a few frames side by side (the paper's
  figure 7, row 4, "path being executed");
- :func:`animation`: the same path as an animated GIF;
- :func:`vcs_path_figure`: the VCS coloured by each joint, the nodes the obstacle deleted in
  black and the planned route drawn through it (figures 1d, 7 row 3 and 8);
- the scree plot and the VCS scatter of :mod:`vcs.app.plots`, and the convergence curves of
  the two learners of figure 6, which :func:`~vcs.maps.figure6.plot_figure6` already draws
  (so this module has no function of its own for them).

Every file is written through :func:`vcs.io.atomic.atomic_write`, so a report folder never holds a
half-written picture or page, even if the run is killed while writing it.
"""

from __future__ import annotations

import dataclasses
import html
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO
from urllib.parse import quote

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs._validation import check_images
from vcs.errors import InputError, VcsError
from vcs.io.atomic import atomic_write
from vcs.io.figures import plt, save_figure

if TYPE_CHECKING:
    from vcs.irep.representation import IRepresentation
    from vcs.plan.roadmap import VisualRoadmap

__all__ = [
    "filmstrip",
    "animation",
    "vcs_path_figure",
    "roadmap_figure",
    "write_index",
    "write_summary",
]

# Between frames and between cameras: thin enough not to waste space, wide enough to see where
# one picture ends when two neighbouring frames are nearly the same (they are, along a path).
_SEPARATOR_PX = 2
_SEPARATOR_VALUE = 255  # white: the simulated scenes have dark or grey backgrounds
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_FONT_SCALE = 0.4
_CAPTION_PAD_PX = 4
_MAX_PANELS = 4
# GIF delays are stored in hundredths of a second; below 1/100 s the delay would round to 0,
# which viewers treat as "as fast as you can" or replace by 1/10 s.
_MAX_FPS = 100.0
_IMAGE_SUFFIXES = {".png", ".gif", ".jpg", ".jpeg", ".svg", ".webp", ".bmp"}


# --------------------------------------------------------------------------- frames of a path


def _check_frames(images: ArrayLike, name: str = "images") -> NDArray[np.uint8]:
    """``(n, H, W, 3)`` or ``(n, n_cameras, H, W, 3)`` uint8, returned as
    ``(n, n_cameras, H, W, 3)``."""
    arr = check_images(images, name, cameras=True)
    return arr[:, None] if arr.ndim == 4 else arr


def _check_scale(scale: int) -> int:
    if isinstance(scale, bool) or not isinstance(scale, int | np.integer) or scale < 1:
        raise InputError(f"scale must be an integer >= 1, got {scale!r}")
    return int(scale)


def _pick(n: int, max_frames: int) -> NDArray[np.intp]:
    """Up to ``max_frames`` indices into ``range(n)``, evenly spaced, first and last included.

    Rounding ``linspace`` keeps the gaps within one frame of each other; ``unique`` only matters
    when ``n < max_frames``, where every frame is taken.
    """
    k = min(n, max_frames)
    return np.unique(np.rint(np.linspace(0, n - 1, k)).astype(np.intp))


def _upscale(img: NDArray[np.uint8], scale: int) -> NDArray[np.uint8]:
    # Nearest neighbour, so that each sensor pixel stays a crisp square; the simulated cameras
    # are small and any smoothing would blur the silhouette the pipeline actually saw.
    if scale == 1:
        return img
    return np.repeat(np.repeat(img, scale, axis=0), scale, axis=1)


def _column(cams: NDArray[np.uint8], scale: int) -> NDArray[np.uint8]:
    """One instant: the cameras ``(n_cameras, H, W, 3)`` upscaled and stacked vertically."""
    n_cam, h, w, _ = cams.shape
    out = np.full(
        (n_cam * h * scale + (n_cam - 1) * _SEPARATOR_PX, w * scale, 3),
        _SEPARATOR_VALUE,
        dtype=np.uint8,
    )
    for c in range(n_cam):
        top = c * (h * scale + _SEPARATOR_PX)
        out[top : top + h * scale] = _upscale(cams[c], scale)
    return out


def _fit_text(text: str, width: int) -> str:
    # Hershey fonts only draw ASCII; anything else would come out as '?' glyphs anyway, so say
    # so plainly, then cut the caption to the frame's width rather than let it run into the next.
    text = text.encode("ascii", "replace").decode("ascii")
    while text and cv2.getTextSize(text, _FONT, _FONT_SCALE, 1)[0][0] > width - 2:
        text = text[:-1]
    return text


def _caption_band_height() -> int:
    (_, h), baseline = cv2.getTextSize("Ag", _FONT, _FONT_SCALE, 1)
    return h + baseline + 2 * _CAPTION_PAD_PX


def _write_bytes(path: Path, data: bytes) -> Path:
    def write(fh: BinaryIO) -> None:
        fh.write(data)

    return atomic_write(path, write)


def _write_png(path: str | os.PathLike[str], rgb: NDArray[np.uint8]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # OpenCV encodes BGR; the pipeline's images are RGB.
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    if not ok:
        raise VcsError(f"OpenCV could not encode a PNG of shape {rgb.shape}")
    return _write_bytes(path, buf.tobytes())


def filmstrip(
    images: ArrayLike,
    path: str | os.PathLike[str],
    *,
    max_frames: int = 10,
    scale: int = 2,
    captions: Sequence[str] | None = None,
) -> Path:
    """The robot along a planned path as one row of frames, written as a PNG.

    Up to ``max_frames`` evenly spaced frames are taken, always the first and the last, and
    tiled left to right with a thin white separator; with several cameras each frame is a
    column of the cameras, top to bottom. Pixels are enlarged by nearest neighbour.

    Parameters
    ----------
    images : ndarray of uint8, shape (n, H, W, 3) or (n, n_cameras, H, W, 3)
        RGB frames in the order of the path, for instance
        ``np.stack([scene.observe(q) for q in path.q])``.
    path : str or path-like
        PNG file to write (atomically); its folder is created.
    max_frames : int, default 10
        Most frames to show; at least 2 so that start and goal both appear.
    scale : int, default 2
        Integer enlargement of every pixel.
    captions : sequence of str, optional
        One caption per *input* frame (length ``n``), for instance the step index; those of the
        chosen frames are written in a white band under them. Only ASCII is drawn (OpenCV's
        fonts), and a caption too wide for its frame is cut.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    InputError
        ``images`` not uint8 of one of the two shapes, ``scale`` or ``max_frames`` out of range,
        or ``captions`` not one per frame.

    Notes
    -----
    The PNG is ``k * W * scale + (k - 1) * 2`` pixels wide for ``k`` chosen frames and
    ``n_cameras * H * scale + (n_cameras - 1) * 2`` high, plus the caption band if any.
    """
    frames = _check_frames(images)
    scale = _check_scale(scale)
    if isinstance(max_frames, bool) or not isinstance(max_frames, int | np.integer):
        raise InputError(f"max_frames must be an integer, got {max_frames!r}")
    if max_frames < 2:
        raise InputError(f"max_frames must be >= 2 (start and goal), got {max_frames}")
    n = len(frames)
    texts: list[str] = []
    if captions is not None:
        if isinstance(captions, str):
            raise InputError("captions must be a sequence of str, one per frame, not one str")
        texts = [str(c) for c in captions]
        if len(texts) != n:
            raise InputError(f"captions has {len(texts)} entries for {n} frames")
    chosen = _pick(n, int(max_frames))
    columns = [_column(frames[i], scale) for i in chosen]
    col_h, col_w, _ = columns[0].shape
    band = _caption_band_height() if any(texts) else 0
    strip = np.full(
        (col_h + band, len(chosen) * col_w + (len(chosen) - 1) * _SEPARATOR_PX, 3),
        _SEPARATOR_VALUE,
        dtype=np.uint8,
    )
    for slot, (i, col) in enumerate(zip(chosen, columns, strict=True)):
        left = slot * (col_w + _SEPARATOR_PX)
        strip[:col_h, left : left + col_w] = col
        if band:
            text = _fit_text(texts[i], col_w)
            baseline_y = (
                col_h + band - _CAPTION_PAD_PX - cv2.getTextSize("g", _FONT, _FONT_SCALE, 1)[1]
            )
            cv2.putText(
                strip,
                text,
                (left + 1, baseline_y),
                _FONT,
                _FONT_SCALE,
                (0, 0, 0),
                1,
                cv2.LINE_AA,
            )
    return _write_png(path, strip)


def animation(
    images: ArrayLike,
    path: str | os.PathLike[str],
    *,
    fps: float = 10,
    scale: int = 3,
) -> Path:
    """The robot along a planned path as an animated GIF that loops.

    Parameters
    ----------
    images : ndarray of uint8, shape (n, H, W, 3) or (n, n_cameras, H, W, 3)
        RGB frames in the order of the path; several cameras are stacked top to bottom with a
        thin white separator, as in :func:`filmstrip`.
    path : str or path-like
        GIF file to write (atomically); its folder is created.
    fps : float, default 10
        Frames per second, in ``(0, 100]``: GIF delays are whole hundredths of a second.
    scale : int, default 3
        Integer (nearest-neighbour) enlargement of every pixel.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    InputError
        ``images`` not uint8 of one of the two shapes, ``fps`` or ``scale`` out of range.

    Notes
    -----
    GIF holds at most 256 colours per frame, so each frame is quantised with its own adaptive
    palette (Pillow's default). Pillow merges consecutive identical frames into one that lasts
    as long as they did together, so a robot standing still costs no space and the timing is
    kept, but the file may hold fewer frames than ``n``. Many browsers show delays under
    2/100 s as 1/10 s, so ``fps`` above 50 may play slower than asked.
    """
    # Pillow comes with matplotlib; imported here so that importing vcs.app.report stays light.
    from PIL import Image

    frames = _check_frames(images)
    scale = _check_scale(scale)
    try:
        fps_f = float(fps)
    except (TypeError, ValueError):
        raise InputError(f"fps must be a number, got {fps!r}") from None
    if not (0.0 < fps_f <= _MAX_FPS):
        raise InputError(f"fps must be in (0, {_MAX_FPS:g}], got {fps!r}")
    pictures = [Image.fromarray(_column(f, scale)) for f in frames]
    duration = int(1000 / fps_f)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)

    def write(fh: BinaryIO) -> None:
        pictures[0].save(
            fh,
            format="GIF",
            save_all=True,
            append_images=pictures[1:],
            duration=duration,
            loop=0,
        )

    return atomic_write(path, write)


# ------------------------------------------------------------------- the VCS and the route


def _as_2d(x: ArrayLike, name: str) -> NDArray[np.float64]:
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a real array") from None
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or 0 in arr.shape:
        raise InputError(f"{name} must have shape (N, d) with N, d >= 1, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite")
    return arr


def _as_point(x: ArrayLike, dof: int, name: str) -> NDArray[np.float64]:
    arr = np.asarray(x, dtype=np.float64).reshape(-1)
    if arr.shape != (dof,) or not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be {dof} finite VCS coordinates, got {np.shape(x)}")
    return arr


def vcs_path_figure(
    v: ArrayLike,
    q: ArrayLike,
    path: str | os.PathLike[str],
    *,
    joint_names: Sequence[str],
    node_free: ArrayLike | None = None,
    route_v: ArrayLike | None = None,
    start_v: ArrayLike | None = None,
    goal_v: ArrayLike | None = None,
    title: str = "",
) -> Path:
    """The Visual Roadmap in the VCS: one panel per joint, obstacle nodes black, the route red.

    Each panel scatters the first two VCS coordinates of every sighting coloured by one joint
    (viridis, with a colourbar), so the panels side by side show how each motor parameter lies
    across the space the robot discovered (paper, figures 1d, 7 row 3 and 8).

    Parameters
    ----------
    v : array-like of shape (N, dof)
        VCS coordinates of the sightings (roadmap nodes); ``(N,)`` is read as dof 1.
    q : array-like of shape (N, n_joints)
        Their motor commands; the first four joints get a panel each.
    path : str or path-like
        Image file to write (PNG unless the suffix says otherwise), atomically.
    joint_names : sequence of str
        One name per column of ``q``.
    node_free : array-like of bool, shape (N,), optional
        :attr:`vcs.plan.roadmap.VisualRoadmap.node_free`; the ``False`` nodes, deleted by the
        obstacle, are drawn in black over the others.
    route_v : array-like of shape (m, dof), optional
        VCS coordinates along the planned route, drawn as a red line.
    start_v, goal_v : array-like of shape (dof,), optional
        Start (green circle) and goal (red star); default the ends of ``route_v``.
    title : str, optional
        Figure title.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    InputError
        Shapes that do not agree, non-finite values, ``node_free`` not boolean.

    Notes
    -----
    With dof >= 3 only ``v_1, v_2`` are drawn. With dof 1 the vertical axis is the first joint
    ``q_1``, in every panel: plotting ``v_1`` against zeros would pile every sighting, black
    ones included, onto one line where they hide each other, while ``(v_1, q_1)`` spreads them
    out and shows at a glance whether ``v_1`` parametrises the joint (a clean curve) or folds.
    Using the same joint in every panel keeps one point layout across the panels, as for
    dof >= 2, so only the colouring changes from panel to panel. The route's height is then
    the first joint of the sighting nearest to each route point in ``v_1``.
    """
    v_arr = _as_2d(v, "v")
    q_arr = _as_2d(q, "q")
    n, dof = v_arr.shape
    if len(q_arr) != n:
        raise InputError(f"q has {len(q_arr)} rows for {n} rows of v")
    if isinstance(joint_names, str):
        raise InputError("joint_names must be a sequence of str, not one str")
    names = [str(j) for j in joint_names]
    if len(names) != q_arr.shape[1]:
        raise InputError(f"{len(names)} joint_names for {q_arr.shape[1]} columns of q")
    deleted = np.zeros(n, dtype=bool)
    if node_free is not None:
        free = np.asarray(node_free)
        # Only booleans: an index array of free nodes passed here by mistake would otherwise be
        # read as a mask and draw the wrong nodes black without complaint.
        if free.dtype != np.bool_ or free.shape != (n,):
            raise InputError(
                f"node_free must be a bool array of shape ({n},), "
                f"got dtype {free.dtype} shape {free.shape}"
            )
        deleted = ~free
    route = None
    if route_v is not None:
        route = _as_2d(route_v, "route_v") if dof > 1 else _as_2d(np.ravel(route_v), "route_v")
        if route.shape[1] != dof:
            raise InputError(f"route_v must have {dof} columns like v, got {route.shape}")
    start = _as_point(start_v, dof, "start_v") if start_v is not None else None
    goal = _as_point(goal_v, dof, "goal_v") if goal_v is not None else None
    if route is not None:
        start = route[0] if start is None else start
        goal = route[-1] if goal is None else goal

    if dof >= 2:

        def xy(points: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
            return points[:, 0], points[:, 1]

        y_label = "$v_2$"
    else:
        order = np.argsort(v_arr[:, 0], kind="stable")
        sorted_v = v_arr[order, 0]

        def xy(points: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
            # The nearest sighting in v_1, found by bisection on the sorted coordinates: of the
            # two neighbours of each insertion point, the closer one.
            x = points[:, 0]
            right = np.clip(np.searchsorted(sorted_v, x), 0, n - 1)
            left = np.clip(right - 1, 0, n - 1)
            take_left = np.abs(x - sorted_v[left]) <= np.abs(sorted_v[right] - x)
            nearest = order[np.where(take_left, left, right)]
            return x, q_arr[nearest, 0]

        y_label = f"{names[0]} (first joint; dof 1)"

    n_panels = min(len(names), _MAX_PANELS)
    n_cols = n_panels if n_panels <= 2 else 2
    n_rows = 1 if n_panels <= 2 else 2
    fig, axes = plt.subplots(
        n_rows,
        n_cols,
        figsize=(4.4 * n_cols, 3.8 * n_rows),
        squeeze=False,
        layout="constrained",
    )
    flat = axes.ravel()
    for ax in flat[n_panels:]:
        ax.remove()
    x_all, y_all = xy(v_arr)
    for j, ax in enumerate(flat[:n_panels]):
        # Rasterised: thousands of dots would make a vector file (pdf, svg) slow to open.
        sc = ax.scatter(x_all, y_all, c=q_arr[:, j], s=4, cmap="viridis", rasterized=True)
        fig.colorbar(sc, ax=ax, label=names[j])
        if deleted.any():
            ax.scatter(
                x_all[deleted],
                y_all[deleted],
                c="black",
                s=5,
                rasterized=True,
                label=f"deleted by the obstacle ({int(deleted.sum())})",
            )
        if route is not None:
            rx, ry = xy(route)
            ax.plot(rx, ry, "-", color="red", lw=1.6, label="planned route")
        if start is not None:
            sx, sy = xy(start[None])
            ax.plot(sx, sy, "o", color="limegreen", mec="black", ms=8, label="start")
        if goal is not None:
            gx, gy = xy(goal[None])
            ax.plot(gx, gy, "*", color="red", mec="black", ms=13, label="goal")
        ax.set_xlabel("$v_1$")
        ax.set_ylabel(y_label)
        ax.set_title(f"coloured by {names[j]}", fontsize=9)
        if dof >= 2:
            # Distances in the VCS mean something (geodesics); do not stretch one axis.
            ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.2)
    # One legend is enough, since every panel draws the same layers, and below the panels so
    # that it hides no node. Only with labelled layers: an empty legend warns.
    handles, labels = flat[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncol=len(handles), fontsize=8)
    extra = f" (first 4 of {len(names)} joints)" if len(names) > _MAX_PANELS else ""
    head = title or "Visual Roadmap in the VCS"
    fig.suptitle(f"{head}{extra}" + (f", dof {dof}: $v_1, v_2$ shown" if dof > 2 else ""))
    return save_figure(fig, Path(path))


# -------------------------------------------------------------------- summary and the page


def _jsonable(x: Any, where: str, *, keep_nan: bool = False) -> Any:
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
        return _jsonable(x.tolist(), where, keep_nan=keep_nan)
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
            out[key] = _jsonable(val, f"{where}.{key}", keep_nan=keep_nan)
        return out
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        # Results such as Figure6Result: their fields, as a mapping.
        fields = {f.name: getattr(x, f.name) for f in dataclasses.fields(x)}
        return _jsonable(fields, where, keep_nan=keep_nan)
    if isinstance(x, list | tuple):
        return [_jsonable(val, f"{where}[{i}]", keep_nan=keep_nan) for i, val in enumerate(x)]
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
    data = _jsonable(summary, "")
    text = json.dumps(data, indent=2, ensure_ascii=False, allow_nan=False) + "\n"
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    return _write_bytes(folder / "summary.json", text.encode("utf-8"))


def _flatten(data: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    rows: list[tuple[str, Any]] = []
    for k, val in data.items():
        key = f"{prefix}{k}"
        if isinstance(val, Mapping):
            rows.extend(_flatten(val, f"{key}."))
        elif not isinstance(val, list):
            rows.append((key, val))
        # Lists and arrays are left to summary.json: a row of 4000 numbers helps no reader.
    return rows


def _cell(x: Any) -> str:
    if isinstance(x, np.generic):
        x = x.item()
    if x is None:
        return "\N{EM DASH}"
    if isinstance(x, float):
        return f"{x:.6g}"
    return str(x)


_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2em auto;
       max-width: 70em; padding: 0 1em; color: #222; background: #fff; }
h1 { font-size: 1.5em; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }
caption { text-align: left; font-weight: 600; padding: 0.3em 0; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
tr:nth-child(even) td { background: #f6f6f6; }
figure { margin: 1.5em 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #555; margin-top: 0.3em; }
"""


def _td(x: Any) -> str:
    numeric = isinstance(x, int | float | np.number) and not isinstance(x, bool | np.bool_)
    cls = ' class="num"' if numeric else ""
    return f"<td{cls}>{html.escape(_cell(x))}</td>"


def _table(caption: str, header: Sequence[Any], rows: Sequence[Sequence[Any]]) -> str:
    parts = ["<table>", f"<caption>{html.escape(str(caption))}</caption>"]
    if header:
        parts.append(
            "<thead><tr>"
            + "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
            + "</tr></thead>"
        )
    parts.append("<tbody>")
    parts.extend("<tr>" + "".join(_td(x) for x in row) + "</tr>" for row in rows)
    parts.append("</tbody></table>")
    return "\n".join(parts)


def _relative_src(folder: Path, figure: str | os.PathLike[str], caption: str) -> str:
    """The figure's path relative to the report folder, as a URL path, or InputError."""
    p = Path(figure)
    # Resolved, so that "a/../../b" and symbolic links are judged by where they really lead:
    # the page must keep working when the folder alone is copied or archived.
    real = p.resolve()
    if not real.is_file():
        raise InputError(f"figure {caption!r}: {os.fspath(p)!r} does not exist or is not a file")
    try:
        rel = real.relative_to(folder.resolve())
    except ValueError:
        raise InputError(
            f"figure {caption!r}: {os.fspath(p)!r} lies outside the report folder "
            f"{os.fspath(folder)!r} (a relative path is read from the current directory)"
        ) from None
    # Percent-encode: a '#', '?' or space in a file name would otherwise cut the URL.
    return quote(rel.as_posix())


def write_index(
    folder: str | os.PathLike[str],
    *,
    title: str,
    summary: Mapping[str, Any],
    figures: Sequence[tuple[str, str | os.PathLike[str]]],
    tables: Sequence[tuple[str, Sequence[Any], Sequence[Sequence[Any]]]] | None = None,
) -> Path:
    """Write ``folder/index.html``: the report of a run as one page that needs no server.

    The page is self-contained (inline CSS, no script, nothing fetched from the network) and
    refers to the figures by paths relative to the folder, so it opens straight from the file
    system, and keeps working when the folder is moved or archived whole. GIFs animate.

    Parameters
    ----------
    folder : str or path-like
        Report folder; created if missing.
    title : str
        Heading and window title.
    summary : mapping
        The run's numbers; its scalar entries (str, numbers, bools, None, numpy scalars) are
        listed in a table, nested mappings flattened to ``a.b`` keys. Lists and arrays are left
        out (write them with :func:`write_summary`).
    figures : sequence of (caption, path)
        Each figure in order. The path must name an existing file inside ``folder`` (a relative
        path is read from the current directory, like any path in Python, so the paths that
        :func:`filmstrip` and friends return can be passed on as they are). Images are shown;
        other files (a PDF, say) are linked.
    tables : sequence of (caption, header, rows), optional
        Extra tables; every row as long as its header (when the header is not empty).

    Returns
    -------
    pathlib.Path
        The HTML file.

    Raises
    ------
    InputError
        A figure missing or outside ``folder``, a table row of the wrong length, or a summary
        that :func:`write_summary` would refuse.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if not isinstance(summary, Mapping):
        raise InputError(f"summary must be a mapping, got {type(summary).__name__}")
    flat = _flatten(_jsonable(summary, "", keep_nan=True))
    body = [f"<h1>{html.escape(str(title))}</h1>"]
    if flat:
        body.append(_table("Summary", ["quantity", "value"], flat))

    for caption, header, rows in tables or []:
        header = list(header)
        rows = [list(r) for r in rows]
        for i, row in enumerate(rows):
            if header and len(row) != len(header):
                raise InputError(
                    f"table {caption!r}: row {i} has {len(row)} cells for {len(header)} columns"
                )
        body.append(_table(caption, header, rows))

    for caption, figure in figures:
        caption = str(caption)
        src = _relative_src(folder, figure, caption)
        cap = html.escape(caption)
        if Path(figure).suffix.lower() in _IMAGE_SUFFIXES:
            inner = f'<img src="{html.escape(src)}" alt="{cap}">'
        else:
            inner = f'<a href="{html.escape(src)}">{html.escape(Path(figure).name)}</a>'
        body.append(f"<figure>\n{inner}\n<figcaption>{cap}</figcaption>\n</figure>")

    page = "\n".join(
        [
            "<!DOCTYPE html>",
            '<html lang="en">',
            "<head>",
            '<meta charset="utf-8">',
            '<meta name="viewport" content="width=device-width, initial-scale=1">',
            f"<title>{html.escape(str(title))}</title>",
            f"<style>{_CSS}</style>",
            "</head>",
            "<body>",
            *body,
            "</body>",
            "</html>",
            "",
        ]
    )
    return _write_bytes(folder / "index.html", page.encode("utf-8"))


def roadmap_figure(
    irep: IRepresentation,
    roadmap: VisualRoadmap,
    route_q: ArrayLike,
    path: str | os.PathLike[str],
    *,
    title: str = "",
) -> Path:
    """:func:`vcs_path_figure` of a planned route on an i-representation's roadmap: the VCS
    coloured by each joint, the nodes the obstacles deleted in black, and the route mapped
    into the VCS by ``f`` (paper, figures 1, 7 and 8)."""
    route_v = irep.forward(np.asarray(route_q, dtype=np.float64))
    return vcs_path_figure(
        irep.v,
        irep.q,
        path,
        joint_names=irep.joint_names,
        node_free=roadmap.node_free[: roadmap.n_sightings],
        route_v=route_v,
        start_v=route_v[0],
        goal_v=route_v[-1],
        title=title,
    )
