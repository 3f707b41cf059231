"""Reading a report page back as a browser would: its sections, their words and captions, and
every picture it shows, each decoded by an independent reader (OpenCV for PNG, Pillow for
GIF)."""

from __future__ import annotations

from dataclasses import dataclass, field
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote

import cv2
from PIL import Image


@dataclass
class PageSection:
    key: str
    heading: str = ""
    text: str = ""
    images: list[str] = field(default_factory=list)
    figures: int = 0
    captions: list[str] = field(default_factory=list)
    tables: list[list[list[str]]] = field(default_factory=list)


class _Reader(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.sections: list[PageSection] = []
        self.images: list[str] = []
        self.links: list[str] = []
        self.lead = ""
        self._where: list[str] = []
        self._row: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self._where.append(tag)
        if tag == "section":
            self.sections.append(PageSection(a["id"]))
        elif tag == "img":
            self._where.pop()  # a void element: no end tag follows
            self.images.append(a["src"])
            if self.sections:
                self.sections[-1].images.append(a["src"])
        elif tag == "figure" and self.sections:
            self.sections[-1].figures += 1
        elif tag == "a" and "href" in a:
            self.links.append(a["href"])
        elif tag == "table" and self.sections:
            self.sections[-1].tables.append([])
        elif tag == "tr":
            self._row = []
        elif tag in ("td", "th") and self._row is not None:
            self._row.append("")

    def handle_endtag(self, tag):
        if tag == "tr" and self._row is not None and self.sections:
            self.sections[-1].tables[-1].append(self._row)
            self._row = None
        while self._where and self._where.pop() != tag:
            pass

    def handle_data(self, data):
        where = self._where[-1] if self._where else ""
        if where == "p" and "section" not in self._where and not self.sections:
            self.lead += data
        if not self.sections or "section" not in self._where:
            return
        s = self.sections[-1]
        if where == "h2":
            s.heading += data
        elif where == "p":
            s.text += data
        elif where == "figcaption":
            s.captions.append(data)
        elif where in ("td", "th") and self._row is not None:
            self._row[-1] += data


@dataclass
class Page:
    lead: str
    sections: dict[str, PageSection]
    order: list[str]
    images: list[str]
    links: list[str]
    text: str


def read_page(path: Path) -> Page:
    """Parse a report page; raises AssertionError when one of its pictures is missing or does
    not decode, or a section has no heading or no words."""
    text = path.read_text(encoding="utf-8")
    reader = _Reader()
    reader.feed(text)
    for src in reader.images:
        file = path.parent / unquote(src)
        assert file.is_file(), f"{path}: <img src={src!r}> does not exist"
        if file.suffix == ".png":
            assert file.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f"{src} is not a PNG"
            img = cv2.imread(str(file), cv2.IMREAD_UNCHANGED)
            assert img is not None and img.size > 0, f"{src} does not decode"
            assert min(img.shape[:2]) >= 20, f"{src} is only {img.shape[:2]} pixels"
        else:
            with Image.open(file) as im:
                im.load()
                assert im.size[0] >= 20 and im.size[1] >= 20, f"{src} is {im.size}"
    for link in reader.links:
        if not link.startswith("#"):
            assert (path.parent / unquote(link)).is_file(), f"{path}: link {link!r} is broken"
    for s in reader.sections:
        assert s.heading.strip() and s.text.strip(), f"section {s.key!r} has no heading or words"
        assert len(s.captions) == s.figures, f"section {s.key!r}: a figure without caption"
        assert all(c.strip() for c in s.captions), f"section {s.key!r}: an empty caption"
    return Page(
        lead=reader.lead,
        sections={s.key: s for s in reader.sections},
        order=[s.key for s in reader.sections],
        images=reader.images,
        links=reader.links,
        text=text,
    )
