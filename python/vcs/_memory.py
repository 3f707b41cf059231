"""How much memory this process may still take, and a refusal before it takes more.

Two callers: the file readers, which refuse a file whose arrays would not fit before
allocating any (:mod:`vcs.io.untrusted`), and the kernels whose buffers grow with the square
of the sightings (geodesic distances), which refuse with the number of sightings that would
fit instead of letting Rust abort the process or the kernel's out-of-memory killer end it.
"""

from __future__ import annotations

import os
import sys

from vcs.errors import TooLargeError

__all__ = ["memory_budget", "require_memory"]

# Where neither the machine's free memory nor an address-space limit can be read (not
# Linux), arrays are bounded by the file's own consistency checks and this much in total.
_FALLBACK_BUDGET = 1 << 36


def _meminfo_available() -> int | None:
    try:
        with open("/proc/meminfo", "rb") as fh:
            for line in fh:
                if line.startswith(b"MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _address_space_left() -> int | None:
    """What ``RLIMIT_AS`` leaves this process (Linux: the limit less ``VmSize``)."""
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
        if soft == resource.RLIM_INFINITY:
            return None
        with open("/proc/self/statm", "rb") as fh:
            used = int(fh.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
        return max(0, soft - used)
    except (ImportError, OSError, ValueError, IndexError):
        return None


def memory_budget() -> int:
    """Bytes the arrays of one file may take together: half of what this process can still
    allocate (the machine's available memory, or what an address-space limit leaves, the
    smaller).

    Why half: the loaders build objects beside the arrays (unpacked masks, torch copies of
    the map weights), and a file that would take all the memory there is can only end in a
    ``MemoryError`` or the kernel's out-of-memory killer. Refusing it before allocating
    anything turns both into a :class:`FileFormatError` that says how much it wanted.
    """
    known = [b for b in (_meminfo_available(), _address_space_left()) if b is not None]
    if not known and sys.platform != "linux" and hasattr(os, "sysconf"):
        try:
            known = [os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")]
        except (ValueError, OSError):
            known = []
    return min(known) // 2 if known else _FALLBACK_BUDGET


def require_memory(n_bytes: float, what: str, *, remedy: str) -> None:
    """Refuse, with :class:`~vcs.errors.TooLargeError`, work whose buffers need ``n_bytes``
    beyond :func:`memory_budget`: ``what`` names them, ``remedy`` says what would fit."""
    budget = memory_budget()
    if n_bytes > budget:
        raise TooLargeError(
            f"{what} need {n_bytes / 1e9:.3g} GB, and this process can have {budget / 1e9:.3g} "
            f"GB (half of the memory free now): {remedy}"
        )
