"""The embarrassingly parallel stages on a Dask cluster, or in-process without one.

Four stages of the paper's pipeline split into independent blocks: babbling (rendering the
sightings, section I), rows of the exact k-NN search (algorithm 1, step 1), geodesics from
landmarks (step 2 of Landmark Isomap) and the node tests of an obstacle on the Visual Roadmap
(algorithm 2, step 2). Each function here takes ``client``: a :class:`distributed.Client` runs
the blocks on its cluster, ``None`` runs the very same block function in this process, one
block after another. Either way the result is the same, bit for bit.

Why the results cannot depend on the cluster
--------------------------------------------
A block is a pure function of its arguments: the shared inputs (scattered once to every
worker), the block's own rows, and for babbling a seed derived from the sighting's index.
Nothing depends on which worker runs a block, in which order, or how many times. That is
also what makes the cluster fault tolerant: when a worker dies, the scheduler reruns its
blocks (and recomputes results it held) on the survivors; ``retries`` additionally reruns a
block whose function raised (a transient ``MemoryError``, say).

Pointing it at a cluster
------------------------
Start a scheduler and workers where ``vcs`` is installed (``dask scheduler`` on one machine,
``dask worker tcp://scheduler:8786 --nthreads 1`` on each, or dask-jobqueue / dask-kubernetes),
then pass ``distributed.Client("tcp://scheduler:8786")``. The Rust kernels release the GIL and
parallelise with rayon inside a block; give a worker either one Dask thread and let rayon use
the cores, or one Dask thread per core with ``RAYON_NUM_THREADS=1``, not both.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vcs import _core
from vcs._blocks import _RETRIES, _aligned, _check_block, _ranges, _run_blocks, _Shared
from vcs.errors import InputError
from vcs.space.graph import NeighbourhoodGraph

if TYPE_CHECKING:
    import distributed

__all__ = [
    "knn_blocks",
    "landmark_geodesics",
]


# --------------------------------------------------------------------------------------------
# Scenes on the workers


# --------------------------------------------------------------------------------------------
# One way to run blocks, with or without a cluster


# --------------------------------------------------------------------------------------------
# Babbling (paper, section I)


# --------------------------------------------------------------------------------------------
# Exact k-NN in row blocks (paper, algorithm 1, step 1)


def _not_self(idx: NDArray[np.int64], start: int = 0) -> NDArray[np.bool_]:
    """Which entries of a ``(m, k + 1)`` neighbour table to keep so that each row, sample
    ``start + r``, loses its own index and keeps ``k`` neighbours.

    The core's first neighbour is the row itself unless a duplicate with a smaller index
    ties with it (ties go by index), and ``k + 1`` duplicates push it out altogether: so the
    own index is dropped wherever it is, or the last column where it is absent. What remains
    is the ``k`` nearest other samples in (distance, index) order, as ``_core.knn`` returns.
    """
    own = idx == np.arange(start, start + len(idx), dtype=np.int64)[:, None]
    own[~own.any(axis=1), -1] = True
    return ~own


def _drop_self(
    idx: NDArray[np.int64], dist: NDArray[np.float64], start: int
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """A block's ``k + 1`` neighbours without each row's own index (row ``r`` is sample
    ``start + r``), keeping ``k``, with their distances."""
    keep = _not_self(idx, start)
    m, k = idx.shape[0], idx.shape[1] - 1
    return idx[keep].reshape(m, k), dist[keep].reshape(m, k)


def _knn_block(
    start: int, stop: int, *, x: _Shared, k: int
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    data = x.value
    # A row slice of a C-order array is C-contiguous: no copy.
    idx, dist = _core.knn_query(data[start:stop], data, k + 1)
    return _drop_self(idx, dist, start)


def knn_blocks(
    X: ArrayLike,
    k: int,
    *,
    block: int = 4096,
    client: distributed.Client | None = None,
    retries: int = _RETRIES,
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Exact ``k`` nearest neighbours of every sample, itself excluded, in blocks of rows.

    Parameters
    ----------
    X : array_like of shape (n_samples, n_features)
        Centred samples (:func:`vcs.space.isomap.centre_varying`), converted to C-contiguous
        float32; sent to every worker once.
    k : int
        Neighbours per sample.
    block : int
        Query rows per task; each task searches all ``n_samples`` rows.
    client : distributed.Client, optional
        Cluster to search on; None searches here.
    retries : int
        Reruns of a block whose function raised.

    Returns
    -------
    indices : ndarray of shape (n_samples, k), int64
        Nearest first, ties by index.
    distances : ndarray of shape (n_samples, k), float64
        Euclidean distances, recomputed exactly.

    Raises
    ------
    InputError
        ``X`` not 2-D or not finite, ``k < 1``, fewer than ``k + 1`` samples, bad ``block``.

    Notes
    -----
    Equal to ``_core.knn(X, k)`` wherever distances are not tied; with ties the two may pick
    different samples at the same distance, because each task's float32 Gram search
    shortlists candidates before the exact re-ranking. A task costs ``2 block n D`` flops
    and the full search ``2 n^2 D``, twice what ``_core.knn`` needs on one machine (it
    multiplies each pair of blocks once, for both): the price of independent tasks.
    """
    x = np.ascontiguousarray(X, dtype=np.float32)
    if x.ndim != 2:
        raise InputError(f"X must be 2-D (n_samples, n_features), got shape {x.shape}")
    if not np.isfinite(x).all():
        raise InputError("X must be finite (no NaN or inf)")
    k = _check_block(k, "k")
    n = x.shape[0]
    if n < k + 1:
        raise InputError(f"X has {n} samples; k = {k} needs at least k + 1 = {k + 1}")
    block = _check_block(block)
    parts = _run_blocks(
        client, _knn_block, _ranges(n, block), shared={"x": x}, const={"k": k}, retries=retries
    )
    return (
        np.concatenate([p[0] for p in parts]),
        np.concatenate([p[1] for p in parts]),
    )


# --------------------------------------------------------------------------------------------
# Geodesics from landmarks (Landmark Isomap, step 2)


def _geodesic_block(
    sources: NDArray[np.int64], *, indptr: _Shared, indices: _Shared, weights: _Shared
) -> NDArray[np.float64]:
    return _core.shortest_paths(indptr.value, indices.value, weights.value, _aligned(sources))


def landmark_geodesics(
    graph: NeighbourhoodGraph,
    sources: ArrayLike,
    *,
    block: int = 64,
    client: distributed.Client | None = None,
    retries: int = _RETRIES,
) -> NDArray[np.float64]:
    """Dijkstra distances on the neighbourhood graph from each source, in blocks of sources.

    Parameters
    ----------
    graph : NeighbourhoodGraph
        The k-NN graph; its CSR arrays are sent to every worker once.
    sources : array_like of int, shape (n_sources,)
        Source nodes (the landmarks).
    block : int
        Sources per task.
    client : distributed.Client, optional
        Cluster to run on; None runs here.
    retries : int
        Reruns of a block whose function raised.

    Returns
    -------
    ndarray of shape (n_sources, n_nodes), float64
        Equal to ``graph.shortest_paths(sources)``; ``inf`` where a node is unreachable.

    Raises
    ------
    InputError
        Sources not 1-D integers in ``[0, n_nodes)``, bad ``block``.
    """
    src = np.asarray(sources)
    if src.ndim != 1 or (src.size and not np.issubdtype(src.dtype, np.integer)):
        raise InputError(
            f"sources must be a 1-D array of node indices, got {src.dtype} {src.shape}"
        )
    src = np.ascontiguousarray(src, dtype=np.int64)
    n = graph.n_nodes
    if src.size and (src.min() < 0 or src.max() >= n):
        raise InputError(f"sources must lie in [0, {n}), got [{src.min()}, {src.max()}]")
    block = _check_block(block)
    csr = {
        "indptr": np.ascontiguousarray(graph.indptr, dtype=np.int64),
        "indices": np.ascontiguousarray(graph.indices, dtype=np.int64),
        "weights": np.ascontiguousarray(graph.weights, dtype=np.float64),
    }
    blocks = [(src[a:b],) for a, b in _ranges(len(src), block)]
    parts = _run_blocks(client, _geodesic_block, blocks, shared=csr, retries=retries)
    return np.concatenate(parts) if parts else np.empty((0, n), dtype=np.float64)


# --------------------------------------------------------------------------------------------
# Node tests of obstacles (paper, algorithm 2, step 2)
