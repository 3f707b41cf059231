"""Progress bars that show only where a person watches: on a terminal, when asked for.

Every long step of vcs reports through :func:`progress_bar`. A run whose stderr goes to a
file or a pipe (CI, a batch job, ``2> log``) gets no bar lines: tqdm would otherwise write
one per refresh into the log.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import wait as futures_wait
from contextlib import contextmanager
from typing import Any, TypeVar

from tqdm import tqdm

__all__ = ["counted_run", "progress_bar", "shows_progress", "stage_bar"]

T = TypeVar("T")
R = TypeVar("R")


def shows_progress(enabled: bool) -> bool:
    """Whether a bar asked for with ``enabled`` is drawn: stderr must be a terminal."""
    try:
        return bool(enabled) and sys.stderr.isatty()
    except (AttributeError, ValueError):  # replaced or closed stderr
        return False


def progress_bar(
    iterable: Iterable[T] | None = None, *, enabled: bool, leave: bool = False, **kwargs: Any
) -> tqdm:
    """A tqdm bar on stderr, drawn only when ``enabled`` and stderr is a terminal."""
    return tqdm(iterable, disable=not shows_progress(enabled), leave=leave, **kwargs)


#: How often a bar of stages redraws its clock, and a counted kernel's bar its count.
TICK_SECONDS = 0.25


@contextmanager
def stage_bar(
    stages: Sequence[str], *, desc: str, enabled: bool
) -> Iterator[Callable[[str], None]]:
    """A bar over named stages whose clock keeps moving inside each: yields ``enter``, to be
    called with each stage's name as it starts. A stage with no count of its own (one
    eigendecomposition, one sparse solve) still shows the user that it runs, and for how
    long. Bars open inside it take the lines below (tqdm places nested bars)."""
    names = list(stages)
    bar = progress_bar(total=len(names), desc=desc, enabled=enabled)
    stop = threading.Event()

    def tick() -> None:
        while not stop.wait(TICK_SECONDS):
            bar.refresh()

    def enter(name: str) -> None:
        bar.n = names.index(name)
        bar.set_postfix_str(name)

    clock = None if bar.disable else threading.Thread(target=tick, daemon=True)
    if clock is not None:
        clock.start()
    try:
        yield enter
        bar.n = len(names)
        bar.set_postfix_str("done")
    finally:
        stop.set()
        if clock is not None:
            clock.join()
        bar.close()


def counted_run(
    kernel: Callable[..., R],
    *args: Any,
    total: int,
    desc: str,
    unit: str,
    enabled: bool,
    **kwargs: Any,
) -> R:
    """``kernel(*args, counter=..., **kwargs)``, a Rust kernel that counts its work into a
    :class:`vcs._core.Counter` without the GIL, with that count on a bar (on a terminal
    only; else the kernel alone, uncounted)."""
    if not shows_progress(enabled):
        return kernel(*args, **kwargs)
    from vcs import _core  # local: the bar module stays importable without the core

    counter = _core.Counter()
    with (
        progress_bar(total=total, desc=desc, unit=unit, enabled=True) as bar,
        ThreadPoolExecutor(max_workers=1) as pool,
    ):
        job = pool.submit(kernel, *args, counter=counter, **kwargs)
        while not job.done():
            futures_wait([job], timeout=TICK_SECONDS)
            bar.update(counter.value - bar.n)
        return job.result()
