"""The report of a run: real files in a temporary folder, read back with independent decoders
(OpenCV for PNG, Pillow for GIF, json and the html parser of the standard library)."""

from __future__ import annotations

import json
import math
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote

import cv2
import numpy as np
import pytest
from PIL import Image, ImageSequence

from vcs.app.report import (
    animation,
    filmstrip,
    vcs_path_figure,
    write_index,
    write_summary,
)
from vcs.errors import InputError

SEP = 2  # the separator width the report promises in its docstrings


def _frames(n: int, h: int = 6, w: int = 5, n_cameras: int | None = None) -> np.ndarray:
    """Frames that tell which input they came from: frame i is filled with a colour encoding
    i, camera c gets a different blue, and one pixel is marked so that a flip would show."""
    shape = (n, h, w, 3) if n_cameras is None else (n, n_cameras, h, w, 3)
    img = np.zeros(shape, dtype=np.uint8)
    for i in range(n):
        img[i, ..., 0] = 10 + 7 * i
        img[i, ..., 1] = 200 - 5 * i
        if n_cameras is None:
            img[i, ..., 2] = 40
        else:
            for c in range(n_cameras):
                img[i, c, ..., 2] = 40 + 60 * c
        img[i, ..., 0, 0, :] = (255, 0, 0)  # top-left pixel pure red (RGB)
    return img


def _up(img: np.ndarray, s: int) -> np.ndarray:
    return np.kron(img, np.ones((s, s, 1), dtype=np.uint8))  # independent of np.repeat


def _read_rgb(path: Path) -> np.ndarray:
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert bgr is not None, f"{path} is not a decodable image"
    return bgr[..., ::-1]


def _no_temporaries(folder: Path) -> None:
    assert [p.name for p in folder.iterdir() if p.name.endswith(".tmp")] == []


# ------------------------------------------------------------------------------- filmstrip


@pytest.mark.parametrize(("n", "max_frames", "k"), [(23, 10, 10), (4, 10, 4), (2, 2, 2), (1, 5, 1)])
def test_filmstrip_tiles_evenly_spaced_frames(tmp_path, n, max_frames, k):
    h, w, s = 6, 5, 3
    images = _frames(n, h, w)
    out = filmstrip(images, tmp_path / "strip.png", max_frames=max_frames, scale=s)
    assert out == tmp_path / "strip.png"
    png = _read_rgb(out)
    assert png.shape == (h * s, k * w * s + (k - 1) * SEP, 3)
    picked = []
    for slot in range(k):
        left = slot * (w * s + SEP)
        tile = png[:, left : left + w * s]
        # Which input is this? Its red channel says 10 + 7 i away from the marked pixel.
        i = (int(tile[-1, -1, 0]) - 10) // 7
        np.testing.assert_array_equal(tile, _up(images[i], s))
        picked.append(i)
        if slot < k - 1:
            assert np.all(png[:, left + w * s : left + w * s + SEP] == 255)
    assert picked[0] == 0 and picked[-1] == n - 1
    gaps = np.diff(picked)
    assert np.all(gaps > 0) and (len(gaps) == 0 or gaps.max() - gaps.min() <= 1)
    _no_temporaries(tmp_path)


def test_filmstrip_stacks_cameras_and_draws_captions(tmp_path):
    n, h, w, s, n_cam = 7, 6, 8, 2, 3
    images = _frames(n, h, w, n_cameras=n_cam)
    plain = _read_rgb(filmstrip(images, tmp_path / "plain.png", max_frames=3, scale=s))
    col_h = n_cam * h * s + (n_cam - 1) * SEP
    assert plain.shape == (col_h, 3 * w * s + 2 * SEP, 3)
    for c in range(n_cam):
        top = c * (h * s + SEP)
        np.testing.assert_array_equal(plain[top : top + h * s, : w * s], _up(images[0, c], s))
    np.testing.assert_array_equal(
        plain[-h * s :, -w * s :], _up(images[-1, -1], s)
    )  # last camera of the last frame, bottom right

    captions = [f"step {i}" for i in range(n)]
    cap = _read_rgb(
        filmstrip(images, tmp_path / "cap.png", max_frames=3, scale=s, captions=captions)
    )
    assert cap.shape[1] == plain.shape[1] and cap.shape[0] > plain.shape[0]
    np.testing.assert_array_equal(cap[:col_h], plain)  # captions never cover the robot
    band = cap[col_h:]
    assert band.min() < 128  # some dark text was drawn on the white band


def test_filmstrip_in_a_new_folder(tmp_path):
    out = filmstrip(_frames(3), tmp_path / "a" / "b" / "strip.png")
    assert _read_rgb(out).shape[0] == 6 * 2


@pytest.mark.parametrize(
    ("images", "kwargs"),
    [
        (_frames(3).astype(np.float32), {}),
        (_frames(3) > 0, {}),
        (_frames(3)[..., :2], {}),
        (_frames(3)[0], {}),  # one frame without the leading axis
        (np.zeros((0, 4, 4, 3), np.uint8), {}),
        (np.zeros((2, 1, 0, 4, 3), np.uint8), {}),
        (np.zeros((2, 1, 1, 4, 4, 3), np.uint8), {}),
        (_frames(3), {"scale": 0}),
        (_frames(3), {"scale": 1.5}),
        (_frames(3), {"max_frames": 1}),
        (_frames(3), {"captions": ["a", "b"]}),
        (_frames(3), {"captions": "abc"}),
    ],
)
def test_filmstrip_refuses_bad_input(tmp_path, images, kwargs):
    with pytest.raises(InputError):
        filmstrip(images, tmp_path / "x.png", **kwargs)
    assert not (tmp_path / "x.png").exists()
    _no_temporaries(tmp_path)


# ------------------------------------------------------------------------------- animation


def test_animation_frames_size_and_delay(tmp_path):
    n, h, w, s = 6, 6, 5, 3
    images = _frames(n, h, w)
    out = animation(images, tmp_path / "path.gif", fps=20, scale=s)
    with Image.open(out) as gif:
        assert gif.format == "GIF"
        assert gif.info.get("loop") == 0
        frames = []
        for frame in ImageSequence.Iterator(gif):
            assert frame.size == (w * s, h * s)
            assert frame.info["duration"] == 50
            frames.append(np.asarray(frame.convert("RGB")))
    assert len(frames) == n
    # Few colours per frame, so the GIF palette holds them exactly.
    for i in (0, n - 1):
        np.testing.assert_array_equal(frames[i], _up(images[i], s))
    _no_temporaries(tmp_path)


def test_animation_several_cameras(tmp_path):
    n, h, w, n_cam = 4, 5, 7, 2
    out = animation(_frames(n, h, w, n_cameras=n_cam), tmp_path / "two.gif", fps=10, scale=1)
    with Image.open(out) as gif:
        sizes = [f.size for f in ImageSequence.Iterator(gif)]
        assert gif.info["duration"] == 100
    assert sizes == [(w, n_cam * h + (n_cam - 1) * SEP)] * n


@pytest.mark.parametrize(
    ("images", "kwargs"),
    [
        (_frames(3).astype(np.int16), {}),
        (np.zeros((3, 4, 4), np.uint8), {}),
        (_frames(3), {"fps": 0}),
        (_frames(3), {"fps": -5}),
        (_frames(3), {"fps": 1000}),
        (_frames(3), {"fps": "fast"}),
        (_frames(3), {"scale": -1}),
    ],
)
def test_animation_refuses_bad_input(tmp_path, images, kwargs):
    with pytest.raises(InputError):
        animation(images, tmp_path / "x.gif", **kwargs)
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------- VCS and route


def _vcs(n: int, dof: int, n_joints: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-1, 1, (n, n_joints))
    v = np.concatenate([q, rng.normal(size=(n, max(0, dof - n_joints)))], axis=1)[:, :dof]
    v = v + 0.01 * rng.normal(size=v.shape)
    free = np.linalg.norm(v[:, : min(dof, 2)], axis=1) > 0.4
    route = np.linspace(v[np.argmin(v[:, 0])], v[np.argmax(v[:, 0])], 12)
    return v, q, free, route


# Every dof 1-3 and every panel count 1-4 (and 5 joints, of which 4 get a panel), without the
# full product: each figure costs most of a second.
@pytest.mark.parametrize(
    ("dof", "n_joints"), [(1, 1), (1, 3), (2, 2), (2, 4), (3, 1), (3, 3), (2, 5)]
)
def test_vcs_path_figure_writes_a_png(tmp_path, dof, n_joints):
    v, q, free, route = _vcs(150, dof, n_joints)
    names = [f"joint <{j}>" for j in range(n_joints)]
    out = vcs_path_figure(
        v,
        q,
        tmp_path / "vcs.png",
        joint_names=names,
        node_free=free,
        route_v=route,
        title="test",
    )
    img = _read_rgb(out)
    # Panels on a 1x1, 1x2 or 2x2 grid: wider than tall unless there are two rows.
    assert img.shape[0] > 100 and img.shape[1] > 100
    if n_joints <= 2:
        assert img.shape[1] > img.shape[0]
    _no_temporaries(tmp_path)


def test_vcs_path_figure_without_obstacle_or_route(tmp_path):
    v, q, _, _ = _vcs(80, 2, 2)
    out = vcs_path_figure(v, q, tmp_path / "plain.png", joint_names=["a", "b"])
    assert _read_rgb(out).size > 0
    # Start and goal alone, without a route; dof 1 given as a flat array.
    v1, q1, free1, _ = _vcs(50, 1, 1)
    out = vcs_path_figure(
        v1.ravel(),
        q1,
        tmp_path / "ends.png",
        joint_names=["theta"],
        node_free=free1,
        start_v=v1[0],
        goal_v=v1[-1],
    )
    assert _read_rgb(out).size > 0


@pytest.mark.parametrize(
    "change",
    [
        {"q": np.zeros((79, 2))},
        {"joint_names": ["only one"]},
        {"joint_names": "ab"},
        {"node_free": np.arange(80) % 2},  # 0/1 ints are not a mask
        {"node_free": np.ones(79, bool)},
        {"route_v": np.zeros((5, 3))},
        {"start_v": np.zeros(3)},
        {"goal_v": [np.nan, 0.0]},
        {"v": np.full((80, 2), np.inf)},
    ],
)
def test_vcs_path_figure_refuses_bad_input(tmp_path, change):
    v, q, free, route = _vcs(80, 2, 2)
    kwargs = {"v": v, "q": q, "joint_names": ["a", "b"], "node_free": free, "route_v": route}
    kwargs.update(change)
    with pytest.raises(InputError):
        vcs_path_figure(path=tmp_path / "bad.png", **kwargs)
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------ summary and page


class _Page(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.srcs: list[str] = []
        self.tags: list[str] = []
        self.cells: list[str] = []
        self._in_td = False

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        if tag == "img":
            self.srcs.append(dict(attrs)["src"])
        self._in_td = tag in ("td", "th")

    def handle_endtag(self, tag):
        self._in_td = False

    def handle_data(self, data):
        if self._in_td:
            self.cells.append(data)


def _report_folder(tmp_path: Path) -> tuple[Path, list[tuple[str, Path]]]:
    folder = tmp_path / "report"
    images = _frames(5)
    figs = [
        ("Path as a <script>alert(1)</script> filmstrip", filmstrip(images, folder / "strip.png")),
        ("Path & animation", animation(images, folder / "anim" / "path #1.gif")),
    ]
    return folder, figs


def test_write_index_page(tmp_path):
    folder, figs = _report_folder(tmp_path)
    summary = {
        "robot": "arm2 <two links>",
        "dof": np.int64(2),
        "vcs": {"residual": np.float32(0.125), "graph": {"k": 10, "connected": np.bool_(True)}},
        "rmse": float("nan"),
        "curve": np.arange(100.0),  # arrays stay out of the table
    }
    tables = [("Queries", ["query", "error"], [["a<b", 0.5], ["c", np.float64(1.25)]])]
    out = write_index(folder, title="Run <1>", summary=summary, figures=figs, tables=tables)
    assert out == folder / "index.html"
    text = out.read_text(encoding="utf-8")
    page = _Page()
    page.feed(text)

    assert page.srcs == ["strip.png", "anim/path%20%231.gif"]
    for src in page.srcs:
        assert (folder / unquote(src)).is_file()
    assert "<script" not in text and "&lt;script&gt;" in text
    assert "script" not in page.tags
    assert "Run &lt;1&gt;" in text and "Path &amp; animation" in text
    assert "arm2 &lt;two links&gt;" in text and "a&lt;b" in text
    for key in ("robot", "dof", "vcs.residual", "vcs.graph.k", "vcs.graph.connected", "rmse"):
        assert key in page.cells
    assert "curve" not in page.cells
    assert "0.125" in page.cells and "nan" in page.cells and "1.25" in page.cells
    # Self-contained: nothing fetched from elsewhere, no script needed.
    assert "http://" not in text and "https://" not in text and "<link" not in text
    assert figs[0][1].stat().st_size > 0
    _no_temporaries(folder)
    _no_temporaries(folder / "anim")


def test_write_index_accepts_relative_paths(tmp_path, monkeypatch):
    folder, figs = _report_folder(tmp_path)
    monkeypatch.chdir(tmp_path)
    out = write_index(
        Path("report"), title="t", summary={}, figures=[("s", Path("report/strip.png"))]
    )
    page = _Page()
    page.feed(out.read_text(encoding="utf-8"))
    assert page.srcs == ["strip.png"]


def test_write_index_refuses_outside_or_missing_figures(tmp_path):
    folder, figs = _report_folder(tmp_path)
    outside = filmstrip(_frames(3), tmp_path / "elsewhere.png")
    for bad in (outside, folder / ".." / "elsewhere.png", folder / "missing.png", folder / "anim"):
        with pytest.raises(InputError):
            write_index(folder, title="t", summary={}, figures=[*figs, ("bad", bad)])
        assert not (folder / "index.html").exists()
    with pytest.raises(InputError):
        write_index(folder, title="t", summary={}, figures=figs, tables=[("t", ["a", "b"], [[1]])])
    _no_temporaries(folder)


def test_write_summary_round_trips(tmp_path):
    summary = {
        "dof": np.int32(2),
        "ok": np.bool_(False),
        "rmse": np.float64(0.5),
        "missing": float("nan"),
        "far": np.float32("inf"),
        "curve": np.array([1.0, np.nan, 3.0]),
        "counts": np.array([[1, 2], [3, 4]], dtype=np.uint16),
        "nested": {"names": ("q0", "q1"), "path": Path("a/b.png"), 3: None},
        "label": np.str_("arm"),
    }
    out = write_summary(tmp_path, summary)
    assert out == tmp_path / "summary.json"
    text = out.read_text(encoding="utf-8")
    assert "NaN" not in text and "Infinity" not in text
    data = json.loads(text)
    assert data == {
        "dof": 2,
        "ok": False,
        "rmse": 0.5,
        "missing": None,
        "far": None,
        "curve": [1.0, None, 3.0],
        "counts": [[1, 2], [3, 4]],
        "nested": {"names": ["q0", "q1"], "path": "a/b.png", "3": None},
        "label": "arm",
    }
    assert type(data["dof"]) is int and type(data["rmse"]) is float
    assert not any(isinstance(x, float) and math.isnan(x) for x in data["curve"])
    _no_temporaries(tmp_path)


@pytest.mark.parametrize(
    "summary",
    [
        {"z": 1 + 2j},
        {"z": np.array([1j])},
        {"o": object()},
        {(1, 2): 3},
        {"a": {1: "x", "1": "y"}},
        [1, 2],
    ],
)
def test_write_summary_refuses_what_json_cannot_hold(tmp_path, summary):
    with pytest.raises(InputError):
        write_summary(tmp_path, summary)
    assert list(tmp_path.iterdir()) == []
