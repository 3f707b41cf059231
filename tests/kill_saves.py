"""Saves killed with SIGKILL at random moments: the file they replace stays whole, and the
temporary files they leave are swept by the next save to the same folder (issue 20).

Used by tests/test_file_fuzz.py (a few rounds) and benches/file_fuzz.py (many). Each round
starts a child that saves sightings to one path in a loop, alternating two versions, and
kills it after a random delay; the parent then checks that the path holds one of the
versions, whole, notes whether the kill left a temporary file (the save was cut short), saves
once itself and checks that no temporary file is left.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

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


def _versions(seed: int) -> list[Sightings]:
    """Two sightings sets of noise (incompressible, so a save takes ~0.1 s)."""
    rng = np.random.default_rng(seed)
    return [
        Sightings(
            rng.integers(0, 256, (200, 64, 64, 3), dtype=np.uint8),
            rng.standard_normal((200, 2)),
        )
        for _ in range(2)
    ]


def _child(path: str, seed: int) -> None:
    versions = _versions(seed)
    print("ready", flush=True)
    for i in range(10**9):
        versions[i % 2].save(path)


def _same(a: Sightings, b: Sightings) -> bool:
    return bool(np.array_equal(a.images, b.images) and np.array_equal(a.q, b.q))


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


def kill_rounds(folder: Path, rounds: int, seed: int = 0, max_delay_s: float = 0.4) -> KillReport:
    """``rounds`` saves killed at random moments in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "sightings.npz"
    versions = _versions(seed)
    versions[0].save(path)
    rng = random.Random(seed)
    report = KillReport()
    for _ in range(rounds):
        kill_after(__file__, [str(path), str(seed)], rng.uniform(0.0, max_delay_s))
        report.rounds += 1
        try:
            got = Sightings.load(path)
            report.intact += any(_same(got, v) for v in versions)
        except FileFormatError:
            pass
        temps = [p for p in folder.iterdir() if p.name.endswith(".tmp")]
        if temps:
            report.cut_short += 1
        versions[0].save(path)
        remaining = [p.name for p in folder.iterdir() if p.name.endswith(".tmp")]
        if temps and not remaining:
            report.swept += 1
        report.left += remaining
    return report


if __name__ == "__main__":
    _child(sys.argv[1], int(sys.argv[2]))
