"""Paths and option values a careless user or an attacker gives: every loader and the
command line answer with a vcs error (or FileNotFoundError for a path that is not there),
in one line, never an OSError, a ValueError of Python's own or a traceback."""

from __future__ import annotations

import os
import subprocess
import sys

import cv2
import numpy as np
import pytest

import vcs
from vcs.app.cli import main
from vcs.io import Sightings, SightingStore, read_bag, read_q_csv
from vcs.io.images import read_image
from vcs.io.via_points import write_via_points
from vcs.irep import IRepresentation

HOSTILE = {
    "nul": "/tmp/a\x00b",
    "too_long": "/tmp/" + "x" * 5000,
    "deep_too_long": "/tmp/" + "/".join(["y" * 200] * 30),
    "proc_mem": "/proc/self/mem",
    "dev_zero": "/dev/zero",
}


def _loaders(tmp_path):
    q_csv = tmp_path / "q.csv"
    q_csv.write_text("a\n1\n")
    return {
        "irep": IRepresentation.load,
        "sightings": Sightings.load,
        "store": SightingStore.open,
        "folder": lambda p: Sightings.from_folder(p, q_csv),
        "video": lambda p: Sightings.from_video(p, q_csv),
        "q_csv": read_q_csv,
        "picture": read_image,
        "bag": lambda p: read_bag(p, "/camera", "/joints"),
    }


@pytest.mark.parametrize("path_kind", sorted(HOSTILE))
def test_every_loader_refuses_a_hostile_path_with_a_vcs_error(tmp_path, path_kind):
    if path_kind == "proc_mem" and not os.path.exists("/proc/self/mem"):
        pytest.skip("no /proc here")
    for name, load in _loaders(tmp_path).items():
        with pytest.raises((vcs.VcsError, FileNotFoundError)) as err:
            load(HOSTILE[path_kind])
        assert not isinstance(err.value, vcs.KernelError), name
        if path_kind == "nul":
            assert "NUL" in str(err.value), name


@pytest.mark.parametrize("path_kind", ["nul", "too_long", "deep_too_long"])
def test_a_save_refuses_a_path_the_system_cannot_take(path_kind):
    with pytest.raises(vcs.InputError):
        write_via_points(HOSTILE[path_kind], [[0.0]], ["a"])


def test_a_video_the_demuxer_complains_of_says_so_in_its_error(tmp_path):
    ok = tmp_path / "ok.avi"
    writer = cv2.VideoWriter(str(ok), cv2.VideoWriter_fourcc(*"MJPG"), 10, (32, 32))
    for i in range(5):
        writer.write(np.full((32, 32, 3), 40 * i, np.uint8))
    writer.release()
    data = ok.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: 2 * len(data) // 3])
    (tmp_path / "q.csv").write_text("a\n" + "\n".join(str(i) for i in range(5)) + "\n")
    # In a child: what OpenCV prints goes to descriptor 2, beneath pytest's capture.
    script = (
        "import sys; from vcs.app.cli import main; "
        f"sys.exit(main(['discover', '--images', {str(cut)!r}, '--q', "
        f"{str(tmp_path / 'q.csv')!r}, '--out', {str(tmp_path / 'x.vcs')!r}]))"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vcs: error: ")
    assert "cannot be opened as a video (" in lines[0]
    # The whole video still reads, its frames in order.
    s = Sightings.from_video(ok, tmp_path / "q.csv")
    assert s.images.shape == (5, 32, 32, 3)
    assert np.all(np.diff(s.images.reshape(5, -1).mean(axis=1)) > 0)


OPTIONS = [
    (["plan", "x.vcs", "--margin", "-5"], "--margin: -5 is not at least 0"),
    (["dof", "--seed", str(2**70)], "--seed: 1180591620717411303424 is not from 0 to"),
    (["dof", "--n", "0"], "--n: 0 is not at least 1"),
    (["dof", "--max-dim", "x"], "--max-dim: 'x' is not an integer"),
    (["demo", "--seed", "-1"], "--seed: -1 is not from 0 to"),
    (["discover", "--out", "x.vcs", "--n-neighbors", "0"], "--n-neighbors: 0 is not at least 1"),
    (["frob"], "invalid choice: 'frob'"),
    (["plan"], "the following arguments are required: irep"),
]


@pytest.mark.parametrize(("argv", "message"), OPTIONS)
def test_a_bad_option_is_one_line_naming_it(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err  # no usage block beside it
    assert lines[0].startswith("vcs: error: ") and message in lines[0]
    assert "--help" in lines[0]


def test_option_values_the_work_cannot_take_are_refused_by_the_api():
    # --smoothing 1e308 made the smoothing's system singular (scipy's RuntimeError); a seed
    # of 2**70 overflowed the kernels' u64; a margin of a million asked for 3.6 TiB.
    with pytest.raises(vcs.InputError, match="smoothing must be at most"):
        vcs.DiscoverSettings(smoothing=1e308)
    with pytest.raises(vcs.InputError, match=r"random_state must be an integer in \[0, 2\*\*63\)"):
        vcs.DiscoverSettings(random_state=2**70)
    with pytest.raises(vcs.InputError, match="random_state"):
        vcs.Isomap(random_state=2**64).fit(np.random.default_rng(0).random((30, 3)))
    with pytest.raises(vcs.InputError, match="finite number"):
        vcs.DiscoverSettings(smoothing=10**400)


def test_a_margin_past_the_pictures_is_refused_before_any_dilation():
    from vcs.plan.roadmap import MaskRoadmap
    from vcs.plan.senses import NearestSightingSenses
    from vcs.space.graph import NeighbourhoodGraph

    q = np.array([[0.0], [1.0]])
    masks = np.zeros((2, 16, 16), bool)
    graph = NeighbourhoodGraph.from_edges(2, [0], [1], [1.0])
    for margin in (-5, 17, 1_000_000, 1.5):
        with pytest.raises(vcs.InputError, match="margin must be a whole number of pixels"):
            MaskRoadmap(q, masks, graph, senses=NearestSightingSenses(q, masks), margin=margin)
    senses = NearestSightingSenses(q, masks)
    assert MaskRoadmap(q, masks, graph, senses=senses, margin=16).margin == 16
