"""``index.html`` of a list of figures and tables: a page that needs no server."""

from __future__ import annotations

import html
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from vcs.app.report.files import write_bytes
from vcs.app.report.html_parts import IMAGE_SUFFIXES, html_page, relative_src, table
from vcs.app.report.summary import jsonable
from vcs.errors import InputError

__all__ = ["write_index"]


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
        body.append(table("Summary", ["quantity", "value"], flat))

    for caption, header, rows in tables or []:
        header = list(header)
        rows = [list(r) for r in rows]
        for i, row in enumerate(rows):
            if header and len(row) != len(header):
                raise InputError(
                    f"table {caption!r}: row {i} has {len(row)} cells for {len(header)} columns"
                )
        body.append(table(caption, header, rows))

    for caption, figure in figures:
        caption = str(caption)
        src = relative_src(folder, figure, caption)
        cap = html.escape(caption)
        if Path(figure).suffix.lower() in IMAGE_SUFFIXES:
            inner = f'<img src="{html.escape(src)}" alt="{cap}">'
        else:
            inner = f'<a href="{html.escape(src)}">{html.escape(Path(figure).name)}</a>'
        body.append(f"<figure>\n{inner}\n<figcaption>{cap}</figcaption>\n</figure>")

    page = html_page(str(title), body)
    return write_bytes(folder / "index.html", page.encode("utf-8"))
