"""``index.html`` as a person reads it: one section per stage of the paper, each a few
sentences and its pictures, in the order the data flows. The numbers stay in
``summary.json`` beside it, for programs."""

from __future__ import annotations

import html
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from vcs.app.report.files import write_bytes
from vcs.app.report.html_parts import IMAGE_SUFFIXES, html_page, relative_src, table
from vcs.errors import InputError

__all__ = ["Figure", "Section", "Table", "write_story"]


@dataclass(frozen=True)
class Figure:
    """A picture of the report and the sentence under it."""

    path: Path
    caption: str


@dataclass(frozen=True)
class Table:
    """A table of a section: its caption, header and rows (as long as the header)."""

    caption: str
    header: Sequence[str]
    rows: Sequence[Sequence[object]]


@dataclass(frozen=True)
class Section:
    """One stage of the run.

    Attributes
    ----------
    key : str
        The section's HTML id (a link target, and what tests look for): ``"sightings"``.
    heading : str
    sentences : sequence of str
        What the stage found, in words; one paragraph.
    figures : sequence of Figure
    tables : sequence of Table
        Shown after the figures.
    """

    key: str
    heading: str
    sentences: Sequence[str]
    figures: Sequence[Figure] = ()
    tables: Sequence[Table] = field(default_factory=tuple)


def _paragraph(sentences: Sequence[str], cls: str = "") -> str:
    text = html.escape(" ".join(s.strip() for s in sentences if s.strip()))
    return f'<p class="{cls}">{text}</p>' if cls else f"<p>{text}</p>"


def _figure(folder: Path, fig: Figure) -> str:
    src = html.escape(relative_src(folder, fig.path, fig.caption))
    cap = html.escape(fig.caption)
    if Path(fig.path).suffix.lower() in IMAGE_SUFFIXES:
        inner = f'<img src="{src}" alt="{cap}">'
    else:
        inner = f'<a href="{src}">{html.escape(Path(fig.path).name)}</a>'
    return f"<figure>\n{inner}\n<figcaption>{cap}</figcaption>\n</figure>"


def _table(t: Table) -> str:
    rows = [list(r) for r in t.rows]
    for i, row in enumerate(rows):
        if len(row) != len(t.header):
            raise InputError(
                f"table {t.caption!r}: row {i} has {len(row)} cells for {len(t.header)} columns"
            )
    return table(t.caption, list(t.header), rows)


def write_story(
    folder: str | os.PathLike[str],
    *,
    title: str,
    lead: Sequence[str],
    sections: Sequence[Section],
    files: Sequence[tuple[str, str | os.PathLike[str]]] = (),
) -> Path:
    """Write ``folder/index.html``: a heading, a lead paragraph, a list of the sections, the
    sections, and links to the run's files.

    Parameters
    ----------
    folder : str or path-like
        The report folder; created if missing. Every figure and file must lie inside it, so
        that the page keeps working when the folder is moved or archived whole.
    title : str
    lead : sequence of str
        The run in a few sentences, above everything else.
    sections : sequence of Section
        In order; their keys must differ.
    files : sequence of (what, path)
        Linked in the footer: ``("the numbers, for programs", folder / "summary.json")``.

    Returns
    -------
    pathlib.Path
        The HTML file.

    Raises
    ------
    InputError
        A figure or file missing or outside ``folder``, two sections with one key, or a table
        row of the wrong length. Nothing is written then.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    keys = [s.key for s in sections]
    if len(set(keys)) != len(keys):
        raise InputError(f"section keys must differ, got {keys}")
    body = [f"<h1>{html.escape(title)}</h1>", _paragraph(lead, "lead")]
    body.append(
        "<nav><ol>"
        + "".join(
            f'<li><a href="#{html.escape(s.key)}">{html.escape(s.heading)}</a></li>'
            for s in sections
        )
        + "</ol></nav>"
    )
    for number, s in enumerate(sections, start=1):
        body.append(f'<section id="{html.escape(s.key)}">')
        body.append(f"<h2>{number}. {html.escape(s.heading)}</h2>")
        body.append(_paragraph(s.sentences))
        body.extend(_figure(folder, f) for f in s.figures)
        body.extend(_table(t) for t in s.tables)
        body.append("</section>")
    if files:
        links = []
        for what, path in files:
            src = html.escape(relative_src(folder, path, what))
            links.append(
                f'<li>{html.escape(what)}: <a href="{src}">{html.escape(Path(path).name)}</a></li>'
            )
        body.append("<footer><p>Files of this run:</p><ul>" + "".join(links) + "</ul></footer>")
    page = html_page(title, body)
    return write_bytes(folder / "index.html", page.encode("utf-8"))
