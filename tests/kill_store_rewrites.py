"""Rewrites of a sighting store's committed rows killed with SIGKILL at random moments: the
store reopens whole, holding one of the two versions the child alternated (issue 37).

Used by tests/test_store.py (a few rounds) and for measurements (many:
``PYTHONPATH=python python tests/kill_store_rewrites.py FOLDER ROUNDS [--rows N]
[--drop-journal]``;
``--drop-journal`` deletes the journal a kill leaves before reopening, as vcs did before it
kept one). Each round starts a child that opens
the store and rewrites all its rows in a loop, alternating two versions, and kills it after a
random delay; the parent then opens the store, checks every row against its checksum and
compares the rows with both versions.
"""

from __future__ import annotations

import random
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from kill_saves import kill_after

from vcs.errors import FileFormatError
from vcs.io.store import SightingStore
from vcs.io.store_journal import JOURNAL

_SHAPE = (64, 64, 3)


@dataclass
class RewriteReport:
    rounds: int = 0
    intact: int = 0  # the store opened, verified, and held one version whole
    rolled_back: int = 0  # ... after a journal showed the kill cut a rewrite short
    lost: int = 0  # it did not open, or held neither version

    def line(self) -> str:
        return (
            f"{self.rounds} rounds: whole in {self.intact} (a cut-short rewrite rolled back "
            f"in {self.rolled_back}), lost in {self.lost}"
        )


def _versions(seed: int, rows: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [
        (rng.integers(0, 256, (rows, *_SHAPE), dtype=np.uint8), rng.standard_normal((rows, 2)))
        for _ in range(2)
    ]


def _child(folder: str, seed: int, rows: int) -> None:
    versions = _versions(seed, rows)
    store = SightingStore.open(folder, "r+")
    print("ready", flush=True)
    for i in range(10**9):
        store.write(0, *versions[i % 2])


def kill_rewrites(
    folder: Path,
    rounds: int,
    seed: int = 0,
    max_delay_s: float = 0.4,
    *,
    rows: int = 200,
    drop_journal: bool = False,
) -> RewriteReport:
    """``rounds`` rewrites of a store of ``rows`` 64 x 64 sightings in ``folder`` killed at
    random moments; with ``drop_journal``, the undo journal a kill leaves is deleted before
    the store reopens."""
    versions = _versions(seed, rows)
    store = SightingStore.create(folder, rows, _SHAPE, 2, joint_names=("a", "b"))
    store.write(0, *versions[0])
    store.close()
    rng = random.Random(seed)
    report = RewriteReport()
    for _ in range(rounds):
        args = ["--child", str(folder), str(seed), str(rows)]
        kill_after(__file__, args, rng.uniform(0.0, max_delay_s))
        report.rounds += 1
        journal = (folder / JOURNAL).exists()
        if journal and drop_journal:
            (folder / JOURNAL).unlink()
        try:
            back = SightingStore.open(folder)
            back.verify()
            got = back.to_sightings()
            back.close()
        except FileFormatError:
            report.lost += 1
            continue
        whole = any(
            np.array_equal(got.images, v[0]) and np.array_equal(got.q, v[1]) for v in versions
        )
        report.intact += whole
        report.lost += not whole
        report.rolled_back += whole and journal
    return report


if __name__ == "__main__":
    if sys.argv[1] == "--child":
        _child(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]))
    else:
        drop = "--drop-journal" in sys.argv[3:]
        rows = int(sys.argv[sys.argv.index("--rows") + 1]) if "--rows" in sys.argv else 200
        # Long enough for a few rewrites of that many rows.
        delay = 0.4 * max(1.0, rows / 200)
        report = kill_rewrites(
            Path(sys.argv[1]), int(sys.argv[2]), rows=rows, max_delay_s=delay, drop_journal=drop
        )
        print(report.line())
