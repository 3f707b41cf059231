"""The pieces every report page is made of: its style sheet, tables, figure paths relative to
the report folder, and the page around a body. Pages are self-contained (inline CSS, no script,
nothing fetched from the network), so they open straight from the file system."""

from __future__ import annotations

import html
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np

from vcs._names import encodable
from vcs.errors import InputError

__all__ = ["CSS", "IMAGE_SUFFIXES", "html_page", "relative_src", "table"]

IMAGE_SUFFIXES = {".png", ".gif", ".jpg", ".jpeg", ".svg", ".webp", ".bmp"}


def _cell(x: Any) -> str:
    if isinstance(x, np.generic):
        x = x.item()
    if x is None:
        return "\N{EM DASH}"
    if isinstance(x, float):
        return f"{x:.6g}"
    return str(x)


CSS = """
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
h2 { font-size: 1.2em; margin-top: 2.2em; border-bottom: 1px solid #ddd; padding-bottom: 0.2em; }
p { line-height: 1.45; max-width: 60em; }
p.lead { font-size: 1.05em; }
nav ol { columns: 2; font-size: 0.95em; }
section { margin-bottom: 1em; }
footer { margin-top: 3em; font-size: 0.9em; color: #555; border-top: 1px solid #ddd; }
"""


def _td(x: Any) -> str:
    numeric = isinstance(x, int | float | np.number) and not isinstance(x, bool | np.bool_)
    cls = ' class="num"' if numeric else ""
    return f"<td{cls}>{html.escape(_cell(x))}</td>"


def table(caption: str, header: Sequence[Any], rows: Sequence[Sequence[Any]]) -> str:
    """An HTML table; every cell escaped, numbers right-aligned."""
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


def relative_src(folder: Path, figure: str | os.PathLike[str], caption: str) -> str:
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
    # Percent-encode: a '#', '?' or space in a file name would otherwise cut the URL. A byte
    # of the name that is not UTF-8 (a surrogateescape surrogate) goes as itself, %80, so that
    # the link finds the file the file system holds.
    return quote(rel.as_posix(), errors="surrogateescape")


def html_page(title: str, body: Sequence[str]) -> str:
    """A whole HTML document: ``title`` (escaped here) and the ``body``'s HTML lines, with
    every lone surrogate of a name in them spelled out (:func:`vcs._names.encodable`), so that
    the page always encodes as UTF-8."""
    return encodable(
        "\n".join(
            [
                "<!DOCTYPE html>",
                '<html lang="en">',
                "<head>",
                '<meta charset="utf-8">',
                '<meta name="viewport" content="width=device-width, initial-scale=1">',
                f"<title>{html.escape(title)}</title>",
                f"<style>{CSS}</style>",
                "</head>",
                "<body>",
                *body,
                "</body>",
                "</html>",
                "",
            ]
        )
    )
