"""Saves killed with SIGKILL at random moments: the file they replace stays whole, and the
temporary files they leave are swept by the next save to the same folder (issue 20).

Used by tests/test_file_fuzz.py (a few rounds) and benches/file_fuzz.py (many). Each round
starts a child that saves to one path in a loop, alternating two versions, and kills it
after a random delay; the parent then checks that the path holds one of the versions,
whole, notes whether the kill left a temporary file (the save was cut short), saves once
itself and checks that no temporary file is left. The writers (:data:`WRITERS`): sightings
(``Sightings.save``), an i-representation (``IRepresentation.save``) and joint via-points
(``write_via_points``).
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vcs.errors import FileFormatError
from vcs.io.sightings import Sightings


@dataclass
class KillReport:
    rounds: int = 0
    intact: int = 0  # the path held one of the saved versions, whole
    cut_short: int = 0  # the kill left a temporary file behind
    swept: int = 0  # ... which the parent's next save removed
    left: list[str] = field(default_factory=list)  # temporaries the next save did not remove

    def line(self) -> str:
        return (
            f"{self.rounds} rounds: old or new file intact in {self.intact}, killed mid-save "
            f"(temporary left) in {self.cut_short}, swept by the next save in {self.swept}, "
            f"temporaries left after it: {len(self.left)}"
        )


@dataclass(frozen=True)
class Writer:
    """One kind of save: its two versions (made from a seed, or read from the files the
    parent left in the folder), how it saves and loads one, and when two are the same."""

    file_name: str
    versions: Callable[[int, Path], list[Any]]
    save: Callable[[Any, Path], Any]
    load: Callable[[Path], Any]
    same: Callable[[Any, Any], bool]


def _sightings_versions(seed: int, folder: Path) -> list[Sightings]:
    """Two sightings sets of noise (incompressible, so a save takes ~0.1 s)."""
    rng = np.random.default_rng(seed)
    return [
        Sightings(
            rng.integers(0, 256, (200, 64, 64, 3), dtype=np.uint8),
            rng.standard_normal((200, 2)),
        )
        for _ in range(2)
    ]


def _same(a: Sightings, b: Sightings) -> bool:
    return bool(np.array_equal(a.images, b.images) and np.array_equal(a.q, b.q))


def _irep_versions(seed: int, folder: Path) -> list[Any]:
    """Two i-representations: the one in ``folder/version-0.vcs`` and the same with other
    map weights (``version-1.vcs``), written there by the parent first."""
    from vcs.irep.representation import IRepresentation

    return [IRepresentation.load(folder / f"version-{k}.vcs") for k in range(2)]


def _irep_members(irep: Any) -> tuple[str, dict[str, bytes]]:
    import json

    header, arrays = irep._members()
    return json.dumps(header, sort_keys=True), {
        k: np.asarray(v).tobytes() for k, v in arrays.items()
    }


def _via_versions(seed: int, folder: Path) -> list[NDArray[np.float64]]:
    rng = np.random.default_rng(seed)
    return [rng.standard_normal((20000, 6)) for _ in range(2)]


def _write_via(q: NDArray[np.float64], path: Path) -> None:
    from vcs.io.via_points import write_via_points

    write_via_points(path, q, [f"j{k}" for k in range(q.shape[1])])


WRITERS: dict[str, Writer] = {
    "sightings": Writer(
        "sightings.npz", _sightings_versions, Sightings.save, Sightings.load, _same
    ),
    "irep": Writer(
        "irep.vcs",
        _irep_versions,
        lambda irep, path: irep.save(path),
        lambda path: __import__("vcs").IRepresentation.load(path),
        lambda a, b: _irep_members(a) == _irep_members(b),
    ),
    "via_points": Writer(
        "route.csv",
        _via_versions,
        _write_via,
        lambda path: np.loadtxt(path, delimiter=",", skiprows=1),
        lambda a, b: bool(np.allclose(a, b, atol=5e-7, rtol=0)),
    ),
}


def _child(path: str, seed: int, kind: str) -> None:
    writer = WRITERS[kind]
    versions = writer.versions(seed, Path(path).parent)
    print("ready", flush=True)
    for i in range(10**9):
        writer.save(versions[i % 2], Path(path))


def kill_after(script: str, args: list[str], delay_s: float) -> None:
    """Run ``script`` with ``args`` in a child that can import vcs and these helpers, wait
    for it to print ``ready``, and SIGKILL it ``delay_s`` seconds later."""
    import vcs

    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(Path(vcs.__file__).resolve().parent.parent), str(Path(__file__).resolve().parent)]
    )
    child = subprocess.Popen([sys.executable, script, *args], stdout=subprocess.PIPE, env=env)
    assert child.stdout is not None
    assert child.stdout.readline().strip() == b"ready"
    time.sleep(delay_s)
    child.send_signal(signal.SIGKILL)
    child.wait()
    child.stdout.close()


def kill_rounds(
    folder: Path,
    rounds: int,
    seed: int = 0,
    max_delay_s: float = 0.4,
    writer: str = "sightings",
) -> KillReport:
    """``rounds`` saves of ``writer`` (:data:`WRITERS`) killed at random moments in
    ``folder``; an ``irep`` needs ``folder/version-0.vcs`` and ``version-1.vcs`` there."""
    folder.mkdir(parents=True, exist_ok=True)
    kind = WRITERS[writer]
    path = folder / kind.file_name
    versions = kind.versions(seed, folder)
    kind.save(versions[0], path)
    rng = random.Random(seed)
    report = KillReport()
    for _ in range(rounds):
        kill_after(__file__, [str(path), str(seed), writer], rng.uniform(0.0, max_delay_s))
        report.rounds += 1
        try:
            got = kind.load(path)
            report.intact += any(kind.same(got, v) for v in versions)
        except (FileFormatError, ValueError):  # np.loadtxt of a cut CSV
            pass
        temps = [p for p in folder.iterdir() if p.name.endswith(".tmp")]
        if temps:
            report.cut_short += 1
        kind.save(versions[0], path)
        remaining = [p.name for p in folder.iterdir() if p.name.endswith(".tmp")]
        if temps and not remaining:
            report.swept += 1
        report.left += remaining
    return report


if __name__ == "__main__":
    _child(sys.argv[1], int(sys.argv[2]), sys.argv[3] if len(sys.argv) > 3 else "sightings")
