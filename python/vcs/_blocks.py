"""Running independent blocks of work on a Dask cluster, or in this process without one.

The embarrassingly parallel stages of the pipeline (babbling, :mod:`vcs.world.distributed`;
the k-NN rows and landmark geodesics, :mod:`vcs.space.distributed`; an obstacle's node tests,
:mod:`vcs.plan.distributed`) split into blocks that are pure functions of their arguments:
shared inputs scattered once to every worker, the block's own rows, and for babbling a seed
derived from the sighting's index. Nothing depends on which worker runs a block, in which
order, or how many times, so ``client=None`` (one block after another here) gives the same
result, bit for bit, and the cluster is fault tolerant: the scheduler reruns a dead worker's
blocks on the survivors, and ``retries`` reruns a block whose function raised.

Pointing it at a cluster: start a scheduler and workers where ``vcs`` is installed (``dask
scheduler`` on one machine, ``dask worker tcp://scheduler:8786 --nthreads 1`` on each, or
dask-jobqueue / dask-kubernetes), then pass ``distributed.Client("tcp://scheduler:8786")``.
The Rust kernels release the GIL and parallelise with rayon inside a block; give a worker
either one Dask thread and let rayon use the cores, or one Dask thread per core with
``RAYON_NUM_THREADS=1``, not both.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from vcs.errors import InputError

if TYPE_CHECKING:
    import distributed


# Reruns of a block whose function raised. A worker that dies is handled apart from this: the
# scheduler reschedules its blocks on its own, up to ``distributed.scheduler.allowed-failures``
# deaths per block (3 by default).
_RETRIES = 2


class _Shared:
    """An input that every block reads, sent to each worker once.

    Dask hands a worker the arrays it receives as views into its network buffers, at any
    byte offset: often not aligned even to the element size, which the Rust core refuses
    (and numpy runs slowly on). The wrapper realigns its array once when it is unpickled on
    a worker, including a replacement worker that fetches it from a peer, rather than once
    per block.
    """

    __slots__ = ("value",)

    def __init__(self, value: Any) -> None:
        self.value = value

    def __reduce__(self) -> tuple[Callable[[Any], _Shared], tuple[Any]]:
        return (_arrive, (self.value,))


def _arrive(value: Any) -> _Shared:
    return _Shared(_aligned(value))


def _aligned(value: Any) -> Any:
    """``value``, as a C-contiguous aligned array if it is an array (copied only if not)."""
    if isinstance(value, np.ndarray):
        return np.require(value, requirements=("C", "A"))
    return value


def _run_blocks(
    client: distributed.Client | None,
    fn: Callable[..., Any],
    blocks: Sequence[tuple[Any, ...]],
    *,
    shared: Mapping[str, Any] | None = None,
    const: Mapping[str, Any] | None = None,
    retries: int = _RETRIES,
) -> list[Any]:
    """``[fn(*args, **shared, **const) for args in blocks]``, on ``client``'s cluster if any.

    ``shared`` holds the large inputs every block reads, each passed to ``fn`` as a
    :class:`_Shared`: they are sent to every worker once (``broadcast=True``) rather than
    once per block, and a replica surviving on another worker is what lets a block rerun
    after its worker died. ``const`` holds small arguments, embedded in each task. The
    blocks' own arguments are embedded too, so that the scheduler can always recompute a
    lost block from its task alone (data scattered to one worker would be lost with it);
    ``fn`` must realign them (:func:`_aligned`).
    """
    wrapped = {name: _Shared(value) for name, value in (shared or {}).items()}
    const = dict(const or {})
    if client is None:
        return [fn(*args, **wrapped, **const) for args in blocks]
    if not blocks:
        return []
    # hash=False: a random key, so that dask does not pickle a large input only to name it.
    futures_shared = {
        name: client.scatter(value, broadcast=True, hash=False) for name, value in wrapped.items()
    }
    futures = client.map(fn, *zip(*blocks, strict=True), retries=retries, **futures_shared, **const)
    return list(client.gather(futures))


def _check_block(block: int, name: str = "block") -> int:
    if not isinstance(block, int | np.integer) or isinstance(block, bool) or block < 1:
        raise InputError(f"{name} must be a positive integer, got {block!r}")
    return int(block)


def _ranges(n: int, block: int) -> list[tuple[int, int]]:
    return [(s, min(s + block, n)) for s in range(0, n, block)]
