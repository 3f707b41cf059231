"""``index.html`` of a list of figures and tables: a page that needs no server."""

from __future__ import annotations

import html
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np

from vcs.app.report.files import write_bytes
from vcs.app.report.summary import jsonable
from vcs.errors import InputError

__all__ = ["write_index"]

_IMAGE_SUFFIXES = {".png", ".gif", ".jpg", ".jpeg", ".svg", ".webp", ".bmp"}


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
    flat = _flatten(jsonable(summary, "", keep_nan=True))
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
    return write_bytes(folder / "index.html", page.encode("utf-8"))
