"""Names a user gave (joints, cameras, files) that are markup or cannot be encoded, in every
output: figures drawn by matplotlib into real PNGs, the via-points CSV read back with the csv
module, HTML pages and summary.json read back with the standard library's parsers."""

from __future__ import annotations

import csv
import io
import json
import os
import subprocess
import sys
import types
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote_to_bytes

import cv2
import numpy as np
import pytest

import vcs
from vcs._names import encodable, plot_text, printable, spreadsheet_cell
from vcs.app.plots import scree_plot, vcs_scatter
from vcs.app.report import vcs_path_figure, write_index, write_summary
from vcs.app.report.pictures import outcomes_figure, pictures_figure
from vcs.app.report.route_figures import joint_space_figure, overlap_figure, pair_ends_figure
from vcs.app.report.story import Section, write_story
from vcs.io.figures import plt, save_figure
from vcs.io.via_points import via_points_csv, write_via_points
from vcs.maps.figure6 import plot_figure6

#: What a CSV header or a file name may hold: mathtext that fails to parse, mathtext that
#: parses (and must not be typeset either), backslashes, control characters, undecodable
#: bytes as surrogateescape keeps them, a lone high surrogate, a spreadsheet formula, CSV
#: syntax. Only glyphs of matplotlib's default font, so that no "missing glyph" warning is
#: due to the test's own choice of names.
HOSTILE = [
    r"$\foo$",
    "$a_$",
    "$$",
    "a$b$c",
    "x_1^2",
    r"$\n$",
    "back\\slash\\",
    "tab\tname",
    "new\nline",
    "\x1b[31mred",
    "bad\udc80byte",
    "\ud800",
    '=HYPERLINK("http://x","y")',
    'quo"te,comma',
    "+1",
    "-joint",
    "@sum",
    "é",
]


def _read_png(path: Path) -> np.ndarray:
    # Decoded from bytes read here: OpenCV's own imread crashes on a name that is not UTF-8.
    img = cv2.imdecode(np.frombuffer(path.read_bytes(), np.uint8), cv2.IMREAD_COLOR)
    assert img is not None and img.size > 0, f"{path} is not a decodable PNG"
    return img


# ------------------------------------------------------------------------------ the helper


@pytest.mark.parametrize("name", HOSTILE)
def test_every_spelling_encodes_and_stays_one_line(name):
    for spelled in (printable(name), plot_text(name), spreadsheet_cell(name)):
        spelled.encode("utf-8")  # raises on a lone surrogate
        assert spelled.isprintable()
        assert "\n" not in spelled and "\r" not in spelled and "\x1b" not in spelled
    encodable(name).encode("utf-8")


def test_spellings_say_what_the_name_held():
    assert printable("bad\udc80byte") == "bad\\x80byte"  # the byte surrogateescape kept
    assert printable("\ud800") == "\\ud800"
    assert printable("a\nb\tc\x1b") == "a\\nb\\tc\\x1b"
    assert encodable("a\nb\udcff") == "a\nb\\xff"  # control characters kept
    assert plot_text(r"$\foo$ 5$") == r"\$\foo\$ 5\$"
    assert printable("ok: é, x_1") == plot_text("ok: é, x_1") == "ok: é, x_1"
    for formula in ("=1+1", "+1", "-1", "@A1"):
        assert spreadsheet_cell(formula) == "'" + formula
    assert spreadsheet_cell("\tx") == "\\tx"  # spelled out, so no longer a leading tab
    assert spreadsheet_cell("a=b") == "a=b"


@pytest.mark.parametrize("name", HOSTILE)
def test_plot_text_draws_exactly_what_parse_math_off_draws(tmp_path, name):
    """Matplotlib's own literal mode (``parse_math=False``) is the reference: the escaped
    name, parsed as usual, must give the same pixels."""
    pictures = []
    for k, (text, parse) in enumerate(((plot_text(name), True), (printable(name), False))):
        fig, ax = plt.subplots(figsize=(3, 1))
        ax.set_axis_off()
        ax.text(0.05, 0.4, text, parse_math=parse)
        pictures.append(_read_png(save_figure(fig, tmp_path / f"{k}.png")))
    np.testing.assert_array_equal(pictures[0], pictures[1])


# ----------------------------------------------------------------------------- the figures


def _names(n: int) -> list[str]:
    return [HOSTILE[k % len(HOSTILE)] for k in range(n)]


def test_every_figure_draws_hostile_names(tmp_path):
    """Each figure function that puts a caller's text on a figure, given every hostile name
    where it takes one: a PNG that decodes, and no error while drawing."""
    rng = np.random.default_rng(0)
    written = []
    for k, name in enumerate(HOSTILE):
        written.append(scree_plot([0.5, 0.1, 0.05], 2, tmp_path / f"scree{k}.png", title=name))
        v = rng.normal(size=(40, 2))
        written.append(
            vcs_scatter(v, v[:, 0], tmp_path / f"scatter{k}.png", label=name, title=name)
        )
    q = rng.uniform(-1, 1, (60, 3))
    route = np.linspace(q[0], q[-1], 5)
    for dof in (1, 2, 3):  # dof 1 puts a name in the y label, dof 3 mathtext in the title
        v = np.concatenate([q, rng.normal(size=(60, 1))], axis=1)[:, :dof]
        written.append(
            vcs_path_figure(
                v,
                q,
                tmp_path / f"vcs{dof}.png",
                joint_names=_names(3)[dof - 1 :] + _names(3)[: dof - 1],
                node_free=q[:, 0] > 0,
                routes_v=[v[:5], v[5:10]],
                route_labels=HOSTILE[:2],
                title=HOSTILE[dof],
            )
        )
    for k in range(0, len(HOSTILE), 3):
        written.append(
            joint_space_figure(
                q,
                q[:, 0] > 0,
                [route, route[::-1]],
                tmp_path / f"joints{k}.png",
                joint_names=HOSTILE[k : k + 3] + _names(3)[: max(0, k + 3 - len(HOSTILE))],
                labels=HOSTILE[k : k + 2],
                clearances=[{0: 3.0}, {0: -1.0}],
            )
        )
    picture = rng.integers(0, 255, (12, 10, 3), dtype=np.uint8)
    masks = rng.random((2, 12, 10)) > 0.5
    for k, name in enumerate(HOSTILE):
        written.append(
            overlap_figure(
                np.stack([picture, picture]), masks, ~masks, tmp_path / f"o{k}.png", title=name
            )
        )
    written.append(
        pair_ends_figure(
            [(name, picture, picture, q[0], q[1]) for name in HOSTILE[:6]], tmp_path / "ends.png"
        )
    )
    written.append(
        pictures_figure(
            [(picture, f"start as given\n{name}") for name in HOSTILE], tmp_path / "pics.png"
        )
    )
    written.append(
        outcomes_figure(
            {name: k + 1 for k, name in enumerate(HOSTILE)}, tmp_path / "bars.png", good=HOSTILE[:1]
        )
    )
    results = {
        name: types.SimpleNamespace(
            image_curve=np.geomspace(1, 0.1, 5),
            vcs_curve=np.geomspace(0.5, 0.01, 5),
            image_rmse=0.1,
            vcs_rmse=0.01,
            ratio=10.0,
            hidden=(8, 8),
        )
        for name in HOSTILE[:4]
    }
    written.append(plot_figure6(results, tmp_path / "f6.png", units={n: n for n in HOSTILE[:4]}))
    for path in written:
        _read_png(path)


# ---------------------------------------------------------------------------- via-points


def test_via_points_header_reads_back_cell_for_cell_and_numbers_stay_numbers(tmp_path):
    q = np.array([[-0.5, 1.25, 2.0], [3.0, -4.125, 0.0]])
    q = np.repeat(q, -(-len(HOSTILE) // 3), axis=1)[:, : len(HOSTILE)]
    path = write_via_points(tmp_path / "path.csv", q, HOSTILE)
    raw = path.read_bytes()
    raw.decode("utf-8")  # strict: the surrogates are spelled out
    text = raw.decode("utf-8")
    lines = text.split("\n")
    assert len(lines) == 1 + len(q) + 1 and lines[-1] == ""  # the header is one line
    rows = list(csv.reader(io.StringIO(text)))
    header = rows[0]
    assert header == [spreadsheet_cell(n) for n in HOSTILE]
    assert header[HOSTILE.index('=HYPERLINK("http://x","y")')] == '\'=HYPERLINK("http://x","y")'
    assert header[HOSTILE.index('quo"te,comma')] == 'quo"te,comma'  # one cell, quotes kept
    assert header[HOSTILE.index("bad\udc80byte")] == "bad\\x80byte"
    assert header[HOSTILE.index("new\nline")] == "new\\nline"
    assert header[HOSTILE.index("x_1^2")] == "x_1^2"
    # No formula left: no cell starts as a spreadsheet formula does.
    assert not any(cell.startswith(("=", "+", "-", "@", "\t", "\r")) for cell in header)
    # The numbers are plain numbers: unquoted, negatives with no quote before them.
    for line, want in zip(lines[1:3], q, strict=True):
        assert '"' not in line and "'" not in line
        np.testing.assert_array_equal([float(c) for c in line.split(",")], np.round(want, 6))
    np.testing.assert_array_equal(np.loadtxt(path, delimiter=",", skiprows=1), q)


def test_via_points_of_plain_names_are_unchanged():
    assert via_points_csv([[1.0, -2.0]], ["shoulder", "elbow"]) == (
        "shoulder,elbow\n1.000000,-2.000000\n"
    )


# ------------------------------------------------------------------- HTML and summary.json


class _Text(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.text: list[str] = []
        self.tags: list[str] = []
        self.srcs: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        self.srcs += [v for k, v in attrs if k == "src" and v]

    def handle_data(self, data):
        self.text.append(data)


def test_report_pages_and_summary_hold_hostile_names(tmp_path):
    folder = tmp_path / "report"
    folder.mkdir()
    # A figure whose file name is not UTF-8, as the file system hands it to Python.
    odd = folder / os.fsdecode(b"fig\x80 <b>.png")
    fig, ax = plt.subplots(figsize=(2, 1))
    ax.set_title(plot_text("bad\udc80byte"))
    save_figure(fig, odd)
    names = HOSTILE + ["<script>alert(1)</script>"]
    summary = {"joints": names, **{f"name {k}": n for k, n in enumerate(names)}}
    write_summary(folder, summary)
    back = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    assert back["joints"] == names  # a lone surrogate reads back as itself
    page = write_index(
        folder,
        title="run of " + "bad\udc80byte",
        summary=summary,
        figures=[(n, odd) for n in names],
        tables=[("joints", ["name"], [[n] for n in names])],
    )
    story = write_story(
        tmp_path / "story",
        title="bad\udc80byte",
        lead=[f"joints {', '.join(names)}."],
        sections=[Section("s", "joint \udc80", [f"joint {names[0]}"], [])],
    )
    for html_file in (page, story):
        text = html_file.read_bytes().decode("utf-8")  # strict
        parsed = _Text()
        parsed.feed(text)
        assert "script" not in parsed.tags and "&lt;script&gt;" in text
        assert "bad\\x80byte" in "".join(parsed.text)
    srcs = _Text()
    srcs.feed(page.read_text(encoding="utf-8"))
    # The link names the file's own bytes, so that a browser finds it.
    assert set(srcs.srcs) == {"fig%80%20%3Cb%3E.png"}
    assert (folder / os.fsdecode(unquote_to_bytes(srcs.srcs[0]))).is_file()
    _read_png(odd)


# --------------------------------------------------------------------------- file names

_VIDEO_SCRIPT = """
import sys
from vcs.io.sightings import Sightings
s = Sightings.from_video(sys.argv[1], sys.argv[2])  # the name as Python holds it: surrogates
print(len(s), s.images.shape[1:])
"""


def test_a_video_whose_name_is_not_utf8_is_read(tmp_path):
    """OpenCV crashes (SIGSEGV) on a path with a lone surrogate, which is how Python holds a
    file name's undecodable bytes: the video is opened by its bytes. In a child process, so
    that a crash fails this test and not the test run."""
    plain = tmp_path / "plain.avi"
    writer = cv2.VideoWriter(str(plain), cv2.VideoWriter_fourcc(*"MJPG"), 10, (16, 12))
    assert writer.isOpened()
    for i in range(3):
        writer.write(np.full((12, 16, 3), 60 * i, np.uint8))
    writer.release()
    odd = os.fsencode(tmp_path) + b"/robot\x80\xff.avi"
    os.rename(os.fsencode(plain), odd)
    (tmp_path / "q.csv").write_text("a\n0\n1\n2\n")
    env = {**os.environ, "PYTHONPATH": str(Path(vcs.__file__).parents[1])}
    run = subprocess.run(
        [sys.executable, "-c", _VIDEO_SCRIPT, odd, os.fsencode(tmp_path / "q.csv")],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert run.returncode == 0, (run.returncode, run.stderr[-2000:])
    assert run.stdout.split()[0] == "3"
