"""Several case studies at once: ``vcs demo all``.

Each case study is a whole :func:`~vcs.app.demo.run_demo` in a process of its own, so that
``--jobs`` of them share the machine. Much of a case study runs on one core (pybullet's
renderer, the planner's pictures, the report's figures): run one after another, the eight
demos kept 1.3 of this machine's 2 cores busy (``vcs demo all``: 341 s, of which 444 s of
CPU). Each process gets its share of the cores for torch and the Rust core, since threads
beyond the cores wait on each other (``vcs.maps.figure6``), and the longest case studies
start first, so that a short one, not the Panda, finishes last.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vcs._progress import progress_bar
from vcs.errors import MissingDependencyError, VcsError

__all__ = ["CaseResult", "default_jobs", "run_demos"]

#: Case studies in the order they start, longest first (seconds each alone on this 2-core
#: machine: panda 99, xarm 60, scara 51, arm3 35, arm2 33, carrier 29, trajectory 16, disk
#: 14). Names not listed start after these, in the order given.
_LONGEST_FIRST = ("panda", "xarm", "scara", "arm3", "arm2", "carrier", "trajectory", "disk")

#: Case studies at once by default: each may hold a few GB (the SCARA's 3000 sightings with
#: two cameras), so more than this asks for more memory than a laptop has.
_MAX_DEFAULT_JOBS = 4


@dataclass(frozen=True)
class CaseResult:
    """How one case study ended: its summary, or why there is none."""

    name: str
    summary: dict[str, Any] | None = None
    skipped: str | None = None  # an optional extra not installed
    failed: str | None = None  # a vcs error


def default_jobs(n_cases: int) -> int:
    """Case studies run at once when the user does not say: one per core, at most
    :data:`_MAX_DEFAULT_JOBS`, at most one per case."""
    return max(1, min(n_cases, os.cpu_count() or 1, _MAX_DEFAULT_JOBS))


def _case(
    name: str, folder: str, n: int | None, seed: int, progress: bool, threads: int | None
) -> CaseResult:
    """One case study, caught: a vcs error ends this case only. Runs in a worker process
    (``threads`` set) or in the caller's (None)."""
    if threads is not None:
        import torch

        torch.set_num_threads(threads)
    from vcs.app.demo import run_demo

    # A worker's stdout is a pipe, buffered: each line must reach the user as it is said.
    log = print if threads is None else _print_now
    try:
        summary = run_demo(name, folder, n_sightings=n, seed=seed, progress=progress, log=log)
        return CaseResult(name, summary=summary)
    except MissingDependencyError as exc:
        return CaseResult(name, skipped=str(exc))
    except VcsError as exc:
        return CaseResult(name, failed=str(exc))


def _print_now(line: str) -> None:
    print(line, flush=True)


def _worker_threads(threads: int) -> None:
    """Before a worker's first Rust kernel: the core's thread pool reads this once."""
    os.environ["RAYON_NUM_THREADS"] = str(threads)


def _start_order(names: Sequence[str]) -> list[str]:
    rank = {name: i for i, name in enumerate(_LONGEST_FIRST)}
    return sorted(names, key=lambda name: rank.get(name, len(rank)))


def run_demos(
    names: Sequence[str],
    out: Path,
    *,
    jobs: int,
    n_sightings: int | None = None,
    seed: int = 0,
    progress: bool = True,
) -> list[CaseResult]:
    """Run the case studies ``names`` into ``out / name``, ``jobs`` at a time; their results
    in the order of ``names``.

    With one job the cases run in this process, one after another, each with its own
    progress bars. With more, each runs in a fresh process (``spawn``: no state of this
    one is shared) and a bar counts the cases finished; every case still prints its own
    lines as it goes.
    """
    if jobs <= 1:
        results = []
        for name in names:
            result = _case(name, str(out / name), n_sightings, seed, progress, None)
            _say(result)
            results.append(result)
        return results
    threads = max(1, (os.cpu_count() or 1) // jobs)
    done: dict[str, CaseResult] = {}
    context = multiprocessing.get_context("spawn")
    with (
        ProcessPoolExecutor(
            max_workers=jobs, mp_context=context, initializer=_worker_threads, initargs=(threads,)
        ) as pool,
        progress_bar(total=len(names), desc="demo all", unit="case", enabled=progress) as bar,
    ):
        futures: dict[Future[CaseResult], str] = {
            pool.submit(_case, name, str(out / name), n_sightings, seed, False, threads): name
            for name in _start_order(names)
        }
        for future in as_completed(futures):
            result = future.result()
            done[result.name] = result
            _say(result)
            bar.update()
    return [done[name] for name in names]


def _say(result: CaseResult) -> None:
    if result.skipped is not None:
        print(f"{result.name}: skipped: {result.skipped}", file=sys.stderr)
    elif result.failed is not None:
        print(f"{result.name}: failed: {result.failed}", file=sys.stderr)
