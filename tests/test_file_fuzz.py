"""Files from strangers (issue 20): every mutant of every file format is refused with a vcs
error naming the file, or loads exactly as the original; a save killed at any moment leaves
the old file whole and its temporary file is swept by the next save.

The mutants (:mod:`file_mutants`) are loaded in a child process under a memory limit
(:mod:`fuzz_runner`), which attributes a crash or a hang to the mutant that caused it.
``benches/file_fuzz.py`` runs many more.
"""

from __future__ import annotations

import sys

import file_mutants as fm
import fuzz_runner as fr
import pytest
from kill_saves import kill_rounds

N_MUTANTS = 300
SEED = 20

pytestmark = pytest.mark.skipif(
    sys.platform != "linux", reason="the loader child limits itself with RLIMIT_AS and /proc"
)


@pytest.fixture(scope="module")
def originals(tmp_path_factory):
    return fm.make_originals(tmp_path_factory.mktemp("originals"))


def _plan(originals, n, seed):
    recipes = []
    for fmt in fm.FORMATS:
        recipes += fm.plan(fmt, originals[fmt], n, seed)
    return [{**r, "index": i} for i, r in enumerate(recipes)]


def test_every_mutant_is_refused_or_loads_unchanged(originals, tmp_path):
    results = fr.run_mutants(originals, _plan(originals, N_MUTANTS, SEED), scratch=tmp_path)
    for fmt in fm.FORMATS:
        assert sum(r.format == fmt for r in results) >= N_MUTANTS
    escapes = [r for r in results if r.escaped]
    report = "\n".join(f"{r.format} {r.outcome}: {r.label[:120]}: {r.detail}" for r in escapes)
    assert not escapes, f"\n{fr.table(results)}\n{report}"
    # Every family was tried on every format, and the bombs were refused before anything
    # near what they declare (1.2 GB) was allocated.
    families = {(r.format, r.family) for r in results}
    for fmt in fm.FORMATS:
        for family in (
            "truncate",
            "flip",
            "npy",
            "member" if fmt != "store" else "meta",
            "bomb",
            "path",
        ):
            assert (fmt, family) in families
    # Numbers no float or 64 bits hold, at every number of the JSON headers.
    assert {("irep", "numbers"), ("store", "numbers")} <= families
    bombs = [r for r in results if r.family == "bomb"]
    assert bombs and all(r.outcome == "refused" and r.peak_mb < 64 for r in bombs), bombs


def test_the_runner_attributes_crashes_and_hangs(originals, tmp_path):
    """A mutant that kills the child or stalls it is recorded as such, and the mutants after
    it are still judged (by a new child)."""
    some = {"sightings": originals["sightings"]}
    good = fm.plan("sightings", originals["sightings"], 1, SEED)[0]
    recipes = [
        good,
        {"format": "sightings", "op": "selftest", "do": "crash"},
        good,
        {"format": "sightings", "op": "selftest", "do": "hang"},
        good,
    ]
    results = fr.run_mutants(some, recipes, timeout_s=3, scratch=tmp_path)
    assert [r.outcome for r in results][1::2] == ["crashed", "hung"]
    assert all(r.outcome == results[0].outcome and not r.escaped for r in results[::2])


def test_a_killed_save_leaves_the_old_file_and_its_temporary_is_swept(tmp_path):
    report = kill_rounds(tmp_path / "saves", rounds=3, seed=1)
    assert report.intact == report.rounds == 3, report.line()
    assert report.cut_short >= 1, report.line()  # at least one kill landed mid-save
    assert report.swept == report.cut_short and not report.left, report.line()


@pytest.mark.parametrize("writer", ["irep", "via_points"])
def test_the_other_writers_killed_leave_a_whole_file(originals, tmp_path, writer):
    """An i-representation and a route's via-points saved in a loop and killed: the file is
    one of the two versions, whole, every time."""
    import vcs

    folder = tmp_path / writer
    folder.mkdir()
    if writer == "irep":
        irep = vcs.IRepresentation.load(originals["irep"])
        irep.save(folder / "version-0.vcs")
        weight, bias = irep.forward_map.layers_[0]
        irep.forward_map.layers_[0] = (weight + 1.0, bias)  # another valid file
        irep.save(folder / "version-1.vcs")
    report = kill_rounds(folder, rounds=3, seed=1, writer=writer)
    assert report.intact == report.rounds == 3, report.line()
    assert report.swept == report.cut_short and not report.left, report.line()
