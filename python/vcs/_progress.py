"""Progress bars that show only where a person watches: on a terminal, when asked for.

Every long step of vcs reports through :func:`progress_bar`. A run whose stderr goes to a
file or a pipe (CI, a batch job, ``2> log``) gets no bar lines: tqdm would otherwise write
one per refresh into the log.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable
from typing import Any, TypeVar

from tqdm import tqdm

__all__ = ["progress_bar", "shows_progress"]

T = TypeVar("T")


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
