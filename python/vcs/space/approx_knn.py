"""Approximate k-NN of many sightings: random projections, then exact re-ranking (paper,
algorithm 1, step 1, for sighting sets too large for the exact search).

The exact search (:func:`vcs._core.knn`) multiplies the whole ``N x N`` Gram matrix in the
image dimension ``D``: ``N^2 D / 2`` flops, well over an hour on one core for ``N = 200000``
64x64 RGB sightings. Here the sightings are projected onto ``p << D`` orthonormal random
directions (Johnson-Lindenstrauss), a few candidates per sighting are found in that
``p``-dimensional space, and only those candidates are measured in the full image space
(``N c D``). The candidate search is either exact in the projected space (``"brute"``,
:func:`vcs._core.knn` on the projection: quadratic in ``N``, since the per-pair bookkeeping
of the top candidates, not the ``p``-dimensional dot products, dominates) or a
random-projection forest (``"forest"``, linear in ``N``). The distances returned are exact
euclidean image distances; only the neighbour sets can miss a true neighbour, which
:func:`knn_recall` measures against an exact reference.

Input may be a numpy memmap (for example :attr:`vcs.io.store.SightingStore.images`): it is read
in row chunks and never copied whole.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from vcs import _core
from vcs._validation import check_choice
from vcs.errors import InputError, InputTypeError
from vcs.space.graph import KnnGraph, graph_from_neighbours

__all__ = ["approximate_knn", "approximate_knn_graph", "knn_recall"]

# Bytes of the per-chunk temporaries (the gathered candidate rows and their differences):
# small enough to stay in the last-level cache of a small machine (docs/design-notes.md).
_CHUNK_BYTES = 16 << 20

# Above this many runs of consecutive varying columns, gathering the runs one by one costs
# more Python overhead than the constant columns it skips; the full rows are used instead
# (a constant column adds exactly 0 to every difference, so the result is the same).
_MAX_RUNS = 256

# uint8 differences are at most 255 in magnitude, so a squared distance is at most
# 65025 * D; it fits int32 accumulation below this many columns.
_INT32_MAX_COLUMNS = (2**31 - 1) // (255 * 255)

# method="auto" searches candidates by brute force up to this many samples; beyond it the
# forest is faster at the same recall (docs/design-notes.md).
_BRUTE_MAX_SAMPLES = 10000


@dataclass(frozen=True)
class _Prepared:
    """What the passes over X share: the validated array and its column statistics."""

    data: NDArray  # X itself (a memmap stays one), (n, ...) with rows of d values
    n: int
    d: int
    exact_int: bool  # uint8/bool data: differences and squared distances in integers
    varying: NDArray[np.int64]  # columns that take more than one value
    mean: NDArray[np.float64]  # mean of every column
    runs: list[tuple[int, int]] | None  # varying columns as [start, stop) runs, or None


def _check_positive_int(value: object, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise InputError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _rows(data: NDArray, start: int, stop: int) -> NDArray:
    """Rows ``start:stop`` as a plain (b, d) array: a view for C-contiguous input (a memmap
    slice is only read when used), a copy of just those rows otherwise."""
    block = np.asarray(data[start:stop])
    return block.reshape(block.shape[0], -1)


def _gather(data: NDArray, index: NDArray[np.int64]) -> NDArray:
    """Rows ``index`` as a (len(index), d) array (fancy indexing reads a memmap row by row)."""
    block = np.asarray(data[index])
    return block.reshape(block.shape[0], -1)


def _column_runs(varying: NDArray[np.int64]) -> list[tuple[int, int]]:
    if varying.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(varying) != 1)
    starts = np.concatenate([varying[:1], varying[breaks + 1]])
    stops = np.concatenate([varying[breaks] + 1, varying[-1:] + 1])
    return list(zip(starts.tolist(), stops.tolist(), strict=True))


def _auto_chunk(chunk: int | None, bytes_per_row: int) -> int:
    if chunk is not None:
        return chunk
    return max(1, _CHUNK_BYTES // max(1, bytes_per_row))


def _as_samples(X: ArrayLike) -> NDArray:
    """X as an array of rows, checked for type and shape without reading its values.

    Raises
    ------
    InputError
        Wrong ndim, empty, or a dtype that is not real.
    """
    if sp.issparse(X):
        raise InputTypeError("X: sparse matrices are not supported; pass a dense array")
    # Keep an ndarray (a memmap in particular) as it is: slicing it then reads only the
    # rows a chunk needs.
    data = X if isinstance(X, np.ndarray) else np.asarray(X)
    if data.dtype == np.bool_:
        data = data.view(np.uint8)
    if np.iscomplexobj(data):
        raise InputError(f"X: complex data not supported (dtype {data.dtype})")
    if not np.issubdtype(data.dtype, np.number):
        raise InputTypeError(f"X: expected a real or uint8 array, got dtype {data.dtype}")
    if data.ndim < 2 or data.ndim > 4:
        raise InputError(
            f"X must be (n_samples, n_features) or an image stack (n, H, W[, C]); got an "
            f"array of ndim {data.ndim} and shape {data.shape}"
        )
    if data.shape[0] == 0 or int(np.prod(data.shape[1:])) == 0:
        raise InputError(f"X is empty (shape {data.shape})")
    return data


def _prepare(data: NDArray, chunk: int | None) -> _Prepared:
    """Each column's mean and whether it varies, in one chunked pass over the rows.

    Raises
    ------
    InputError
        NaN or inf (the first bad row is named).
    """
    n = int(data.shape[0])
    d = int(np.prod(data.shape[1:]))
    exact_int = data.dtype == np.uint8
    step = _auto_chunk(chunk, 8 * d)
    lo = hi = None
    total = np.zeros(d, dtype=np.int64 if exact_int else np.float64)
    for s in range(0, n, step):
        block = _rows(data, s, min(s + step, n))
        if not exact_int:
            finite = np.isfinite(block).all(axis=1)
            if not finite.all():
                bad = s + int(np.flatnonzero(~finite)[0])
                raise InputError(f"X must be finite; row {bad} holds NaN or inf")
        bmin, bmax = block.min(axis=0), block.max(axis=0)
        lo = bmin if lo is None else np.minimum(lo, bmin)
        hi = bmax if hi is None else np.maximum(hi, bmax)
        # Integer sums of uint8 are exact, so the mean does not depend on the chunking.
        total += block.sum(axis=0, dtype=total.dtype)
    varying = np.flatnonzero(lo != hi).astype(np.int64)
    runs = _column_runs(varying)
    return _Prepared(
        data=data,
        n=n,
        d=d,
        exact_int=exact_int,
        varying=varying,
        mean=np.asarray(total / n, dtype=np.float64),
        runs=runs if len(runs) <= _MAX_RUNS else None,
    )


def _projection(prep: _Prepared, n_projections: int, rng: np.random.Generator) -> NDArray:
    """Orthonormal random directions in the varying columns, ``(n_varying, p)`` float32.

    Orthonormal rather than plain Gaussian columns: the projection is then a contraction,
    so a projected distance never exceeds the image distance, and for ``p >= n_varying`` it
    is a rotation that keeps every distance. With ``D >> p`` the two differ little otherwise.
    """
    dv = prep.varying.size
    p = max(1, min(n_projections, dv))
    gauss = rng.standard_normal((max(dv, 1), p))
    q, r = np.linalg.qr(gauss)
    # Fix the signs so the basis is a function of the seed only, not of the QR routine.
    q *= np.where(np.diag(r) < 0, -1.0, 1.0)
    if dv == 0:
        q[:] = 0.0  # every sample is the same image: all distances are 0
    return np.ascontiguousarray(q, dtype=np.float32)


def _project(prep: _Prepared, basis: NDArray[np.float32], chunk: int | None) -> NDArray:
    """Centred varying columns times ``basis``, chunk by chunk: ``(n, p)`` float32."""
    n, p = prep.n, basis.shape[1]
    out = np.empty((n, p), dtype=np.float32)
    if prep.varying.size == 0:
        out[:] = 0.0
        return out
    cols = prep.varying
    mean = prep.mean[cols]
    step = _auto_chunk(chunk, 12 * cols.size)
    for s in range(0, n, step):
        block = _rows(prep.data, s, min(s + step, n))
        # Centre in float64, then round to float32, as vcs.space.isomap.centre_varying does: the
        # mean sighting carries most of each image's norm, which float32 would lose.
        centred = (block[:, cols] - mean).astype(np.float32)
        out[s : s + len(block)] = centred @ basis
    return out


def _sq_distances(prep: _Prepared, rows: NDArray[np.int64], cand: NDArray[np.int64]) -> NDArray:
    """Exact squared distances from ``rows[i]`` to each of ``cand[i]``, shape (b, c) float64.

    uint8 data is differenced in int16 and summed in int32/int64: exact integers, hence
    the same result whatever the chunking and whether X is in memory or a memmap. Other
    dtypes are differenced and summed in float64.
    """
    b, c = cand.shape
    a = _gather(prep.data, rows)[:, None, :]
    g = _gather(prep.data, cand.ravel()).reshape(b, c, -1)
    if prep.exact_int:
        diff_t: type = np.int16
        acc: type = np.int32 if prep.varying.size <= _INT32_MAX_COLUMNS else np.int64
    else:
        diff_t, acc = np.float64, np.float64
    if prep.runs is None:
        diff = np.subtract(g, a, dtype=diff_t)
    else:
        # Only the varying columns: the others add 0 to every difference (40% of the pixels
        # of the built-in arms never change).
        diff = np.empty((b, c, prep.varying.size), dtype=diff_t)
        o = 0
        for lo, hi in prep.runs:
            # dtype names the loop: uint8 - uint8 would wrap around before the cast to out.
            np.subtract(g[..., lo:hi], a[..., lo:hi], out=diff[..., o : o + hi - lo], dtype=diff_t)
            o += hi - lo
    return np.einsum("bcd,bcd->bc", diff, diff, dtype=acc).astype(np.float64)


@dataclass(frozen=True)
class _Params:
    k: int
    p: int
    c: int
    chunk: int | None
    block: int
    method: Literal["brute", "forest"]
    n_trees: int
    leaf_size: int


def _validate_params(
    n: int,
    n_neighbors: object,
    n_projections: object,
    candidates: object,
    chunk: object,
    block_size: object,
    method: object,
    n_trees: object,
    leaf_size: object,
) -> _Params:
    k = _check_positive_int(n_neighbors, "n_neighbors")
    p = _check_positive_int(n_projections, "n_projections")
    if n < k + 1:
        raise InputError(
            f"Found array with {n} sample(s); the k-NN graph with n_neighbors = {k} needs at "
            f"least n_neighbors + 1 = {k + 1} samples"
        )
    if candidates is None:
        c = 4 * k
    else:
        c = _check_positive_int(candidates, "candidates")
        if c < k:
            raise InputError(f"candidates = {c} must be at least n_neighbors = {k}")
    c = min(c, n - 1)
    step = None if chunk is None else _check_positive_int(chunk, "chunk")
    block = _check_positive_int(block_size, "block_size")
    if method not in ("auto", "brute", "forest"):
        raise InputError(f"method must be 'auto', 'brute' or 'forest', got {method!r}")
    trees = _check_positive_int(n_trees, "n_trees")
    leaf = _check_positive_int(leaf_size, "leaf_size")
    if method == "auto":
        method = "brute" if n <= _BRUTE_MAX_SAMPLES else "forest"
    return _Params(k, p, c, step, block, method, trees, leaf)  # type: ignore[arg-type]


# -- the candidate search in the projected space --------------------------------------------


def _best_candidates(
    projected: NDArray[np.float32],
    start: int,
    cand: NDArray[np.int64],
    c: int,
) -> NDArray[np.int64]:
    """The ``c`` distinct candidates of rows ``start .. start + len(cand) - 1`` nearest in the
    projected space, nearest first (ties by index); ``-1`` entries, repeats and the row
    itself are dropped. Every row must hold at least ``c`` distinct valid candidates."""
    b = len(cand)
    rows = np.arange(start, start + b, dtype=np.int64)
    cc = np.sort(cand, axis=1)
    bad = (cc < 0) | (cc == rows[:, None])
    bad[:, 1:] |= cc[:, 1:] == cc[:, :-1]
    cc = np.where(bad, 0, cc)
    diff = projected[cc] - projected[rows][:, None, :]
    d2: NDArray[np.float32] = np.einsum("bcp,bcp->bc", diff, diff)
    d2[bad] = np.inf
    order = np.lexsort((cc, d2), axis=-1)[:, :c]
    return np.take_along_axis(cc, order, axis=1)


def _merge(
    projected: NDArray[np.float32],
    c: int,
    parts: Callable[[int, int], NDArray[np.int64]],
) -> NDArray[np.int64]:
    """Best ``c`` of the candidate columns ``parts(s, e)`` of each row, in row chunks (the
    chunk's ``(rows, candidates, p)`` temporary stays near 16 MiB)."""
    n = len(projected)
    out = np.empty((n, c), dtype=np.int64)
    first = parts(0, 1)
    step = _auto_chunk(None, 8 * first.shape[1] * (projected.shape[1] + 2))
    for s in range(0, n, step):
        e = min(s + step, n)
        out[s:e] = _best_candidates(projected, s, parts(s, e), c)
    return out


def _tree_candidates(
    projected: NDArray[np.float32], c: int, leaf_size: int, block: int, rng: np.random.Generator
) -> NDArray[np.int64]:
    """Candidates from one random-projection tree: each leaf's exact ``c``-NN in the
    projected space (``-1`` where a leaf has fewer than ``c + 1`` samples).

    The tree halves every node at the median of a random direction (one direction per level,
    as in Dasgupta and Freund's RP trees) until the leaves hold between ``leaf_size`` and
    ``2 leaf_size`` samples; a level is one segmented sort of all rows.
    """
    n = len(projected)
    depth = int(np.floor(np.log2(n / leaf_size))) if n >= 2 * leaf_size else 0
    seg = np.zeros(n, dtype=np.int64)
    for level in range(depth):
        direction = rng.standard_normal(int(projected.shape[1])).astype(np.float32)
        order = np.lexsort((projected @ direction, seg))
        sorted_seg = seg[order]
        counts = np.bincount(seg, minlength=2**level)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        rank = np.arange(n) - starts[sorted_seg]
        seg[order] = 2 * sorted_seg + (rank >= counts[sorted_seg] // 2)
    order = np.argsort(seg, kind="stable")
    bounds = np.concatenate([[0], np.cumsum(np.bincount(seg))])
    out = np.full((n, c), -1, dtype=np.int64)
    for lo, hi in zip(bounds[:-1].tolist(), bounds[1:].tolist(), strict=True):
        members = order[lo:hi]
        m = min(c, len(members) - 1)
        if m < 1:
            continue
        local, _ = _core.knn(np.ascontiguousarray(projected[members]), m, block)
        out[members, :m] = members[local]
    return out


def _joined(*parts: NDArray[np.int64]) -> Callable[[int, int], NDArray[np.int64]]:
    """Rows ``s:e`` of several candidate arrays side by side, for :func:`_merge`."""
    return lambda s, e: np.concatenate([part[s:e] for part in parts], axis=1)


def _forest_candidates(
    projected: NDArray[np.float32], params: _Params, rng: np.random.Generator
) -> NDArray[np.int64]:
    """``c`` candidates per row from a random-projection forest and one round of
    neighbours-of-neighbours, all in the projected space.

    Each tree finds the exact projected neighbours inside its leaves: ``O(n leaf_size p)``
    instead of the brute search's ``O(n^2 p)``. A true neighbour on the far side of a split
    is missed by that tree but rarely by all of them; one round of "a neighbour's neighbour
    is likely a neighbour" (the NN-descent step of Dong, Charikar and Li, 2011) recovers
    most of the rest.
    """
    c = params.c
    # Every leaf needs c + 1 samples, so that each tree gives every row c valid candidates.
    leaf = max(params.leaf_size, c + 1)
    best = _tree_candidates(projected, c, leaf, params.block, rng)
    for _ in range(params.n_trees - 1):
        best = _merge(
            projected, c, _joined(best, _tree_candidates(projected, c, leaf, params.block, rng))
        )
    m = min(params.k, c)
    old = best

    def with_neighbours_of_neighbours(s: int, e: int) -> NDArray[np.int64]:
        near = old[s:e, :m]
        return np.concatenate([old[s:e], old[near][:, :, :m].reshape(e - s, -1)], axis=1)

    return _merge(projected, c, with_neighbours_of_neighbours)


def _approximate_knn(
    X: ArrayLike,
    n_neighbors: object,
    n_projections: object,
    candidates: object,
    random_state: int | None,
    chunk: object,
    block_size: object,
    method: object,
    n_trees: object,
    leaf_size: object,
) -> tuple[NDArray[np.int64], NDArray[np.float64], _Prepared, NDArray[np.float32], _Params]:
    data = _as_samples(X)
    # Arguments first: a bad k should not cost a pass over a large memmap.
    params = _validate_params(
        int(data.shape[0]),
        n_neighbors,
        n_projections,
        candidates,
        chunk,
        block_size,
        method,
        n_trees,
        leaf_size,
    )
    k, c, step = params.k, params.c, params.chunk
    prep = _prepare(data, step)
    projection_seed, forest_seed = np.random.SeedSequence(random_state).spawn(2)
    basis = _projection(prep, params.p, np.random.default_rng(projection_seed))
    projected = _project(prep, basis, step)
    if params.method == "brute":
        # The exact c-NN in the projected space: N^2 p / 2 flops, but at about 10-20 ns per
        # pair for the top-c bookkeeping it is quadratic in practice whatever p is.
        cand, _ = _core.knn(projected, c, params.block)
    else:
        cand = _forest_candidates(projected, params, np.random.default_rng(forest_seed))
    idx = np.empty((prep.n, k), dtype=np.int64)
    dist = np.empty((prep.n, k), dtype=np.float64)
    diff_bytes = 2 if prep.exact_int else 8
    width = prep.varying.size if prep.runs is not None else prep.d
    rstep = _auto_chunk(step, c * (prep.d * prep.data.itemsize + max(width, 1) * diff_bytes))
    for s in range(0, prep.n, rstep):
        e = min(s + rstep, prep.n)
        cc = cand[s:e]
        sq = _sq_distances(prep, np.arange(s, e, dtype=np.int64), cc)
        # Nearest first, ties by index: the order of vcs._core.knn.
        order = np.lexsort((cc, sq), axis=-1)[:, :k]
        idx[s:e] = np.take_along_axis(cc, order, axis=1)
        dist[s:e] = np.sqrt(np.take_along_axis(sq, order, axis=1))
    return idx, dist, prep, projected, params


def approximate_knn(
    X: ArrayLike,
    n_neighbors: int,
    *,
    n_projections: int = 64,
    candidates: int | None = None,
    random_state: int | None = 0,
    chunk: int | None = None,
    block_size: int = 384,
    method: Literal["auto", "brute", "forest"] = "auto",
    n_trees: int = 4,
    leaf_size: int = 768,
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Approximate k nearest neighbours of every row: random projections, exact re-ranking.

    Parameters
    ----------
    X : array-like of shape (n_samples, n_features) or (n_samples, H, W[, C])
        Sightings (uint8 images) or vectors; a :class:`numpy.memmap` is read in row chunks.
    n_neighbors : int
        Neighbours per sample, ``k``; at most ``n_samples - 1``.
    n_projections : int, default=64
        Dimension ``p`` of the random projection in which candidates are searched (capped
        at the number of varying columns, where the projection becomes a rotation).
    candidates : int, optional
        Candidates per sample re-ranked in the full space, ``c >= k``; default ``4 k``,
        capped at ``n_samples - 1``.
    random_state : int or None, default=0
        Seed of the projection and the forest: the same seed gives the same result.
    chunk : int, optional
        Rows per chunk of the passes over ``X``; default: chunks whose temporaries stay
        near 16 MiB.
    block_size : int, default=384
        Rows per Gram block of the brute candidate search (see :func:`vcs._core.knn`).
    method : {"auto", "brute", "forest"}, default="auto"
        How candidates are found in the projected space. ``"brute"``: its exact ``c``-NN
        (:func:`vcs._core.knn`), quadratic in ``n``. ``"forest"``: ``n_trees``
        random-projection trees and one neighbours-of-neighbours round, linear in ``n``.
        ``"auto"``: brute up to 10000 samples, forest above.
    n_trees : int, default=4
        Trees of the forest.
    leaf_size : int, default=768
        The forest's leaves hold between ``leaf_size`` and ``2 leaf_size`` samples (at
        least ``c + 1``).

    Returns
    -------
    indices : ndarray of shape (n_samples, n_neighbors), int64
        Each sample's approximate nearest neighbours, itself excluded, nearest first (ties
        by index): the convention of :func:`vcs._core.knn`.
    distances : ndarray of shape (n_samples, n_neighbors), float64
        Their exact euclidean distances in the full space.

    Raises
    ------
    InputError
        Wrong ndim, empty or non-real ``X``, NaN or inf, ``n_neighbors >= n_samples``,
        ``candidates < n_neighbors``, an unknown ``method`` or a parameter that is not a
        positive integer.

    Notes
    -----
    1. One pass over ``X`` finds the columns that vary and the mean of each.
    2. A second pass projects the centred varying columns onto ``p`` orthonormal directions
       (QR of a seeded Gaussian ``(D_varying, p)`` matrix): ``P = (X - mean) Q``. For
       ``p = O(log N / eps^2)`` this keeps all pairwise distances within ``1 +- eps`` up to
       the common factor ``sqrt(p / D)`` (Johnson-Lindenstrauss); sightings of a robot lie
       near a manifold of its few degrees of freedom, where far fewer dimensions suffice.
    3. The ``c`` nearest rows of each row of ``P`` are found (``method``).
    4. The ``c`` candidates of each row are measured in the full space and the ``k`` nearest
       kept. uint8 images are differenced in integers, so those distances are exact, and
       the result does not depend on the chunking or on ``X`` being a memmap.

    Peak memory, besides ``X`` itself: the projection ``N p`` float32, the candidate lists
    (``N c`` int64, three of them in the forest), the result ``N k`` (int64 and float64),
    plus one chunk (about 16 MiB). For ``N = 200000``, ``p = 64``, ``k = 10``, ``c = 40``:
    about 300 MB. A memmap's pages are read through the page cache, which the system can
    reclaim.

    Cost of step 4: ``N c D_varying`` integer operations, against ``N^2 D / 2`` flops for
    the exact search.
    """
    idx, dist, _, _, _ = _approximate_knn(
        X,
        n_neighbors,
        n_projections,
        candidates,
        random_state,
        chunk,
        block_size,
        method,
        n_trees,
        leaf_size,
    )
    return idx, dist


def approximate_knn_graph(
    X: ArrayLike,
    n_neighbors: int,
    *,
    n_projections: int = 64,
    candidates: int | None = None,
    random_state: int | None = 0,
    chunk: int | None = None,
    block_size: int = 384,
    method: Literal["auto", "brute", "forest"] = "auto",
    n_trees: int = 4,
    leaf_size: int = 768,
    disconnected: Literal["raise", "connect"] = "raise",
) -> KnnGraph:
    """The neighbourhood graph of step 1 from :func:`approximate_knn`, connected or refused.

    Built as :func:`vcs.space.isomap.knn_graph` builds it from the exact neighbours: one
    undirected edge per neighbour, weighted by its exact image distance.

    Parameters
    ----------
    X, n_neighbors, n_projections, candidates, random_state, chunk, block_size, method, \
    n_trees, leaf_size
        As for :func:`approximate_knn`.
    disconnected : {"raise", "connect"}, default="raise"
        What to do when the graph falls apart: raise, or join every pair of components.

    Returns
    -------
    KnnGraph

    Raises
    ------
    InputError
        As for :func:`approximate_knn`, or a bad ``disconnected``.
    DisconnectedGraphError
        The graph falls apart and ``disconnected="raise"``; it carries the component sizes.

    Notes
    -----
    ``"connect"`` joins each pair of components by the pair of samples closest in the
    *projected* space (:func:`vcs._core.closest_pairs_between_components` on ``P``), weighted
    by its exact image distance. The exact closest pair would need every centred sighting in
    memory at once, which a memmap of many sightings is meant to avoid; the projected pair
    is a short cross edge (the projection is a contraction that keeps neighbourhoods), and
    any cross edge joins the components. The same rule applies to in-memory input, so a
    memmap and an array give the same graph.
    """
    check_choice("disconnected", disconnected, ("raise", "connect"))
    idx, dist, prep, projected, params = _approximate_knn(
        X,
        n_neighbors,
        n_projections,
        candidates,
        random_state,
        chunk,
        block_size,
        method,
        n_trees,
        leaf_size,
    )

    def bridge(labels: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray]:
        # Closest pairs in the projection, weighted by their exact image distance.
        bi, bj, _ = _core.closest_pairs_between_components(projected, labels, params.block)
        return bi, bj, np.sqrt(_sq_distances(prep, bi, bj[:, None])[:, 0])

    return graph_from_neighbours(
        idx,
        dist,
        disconnected,
        bridge,
        what="approximate k-NN graph",
        advice="raise n_neighbors or candidates, add sightings, or pass disconnected='connect'",
    )


def knn_recall(approx_idx: ArrayLike, exact_idx: ArrayLike) -> float:
    """Mean fraction of each sample's true ``k`` nearest neighbours that were found.

    Parameters
    ----------
    approx_idx : array-like of int, shape (n_samples, k)
        Neighbours to judge (the order within a row does not matter).
    exact_idx : array-like of int, shape (n_samples, k)
        The exact neighbours, e.g. from :func:`vcs._core.knn`.

    Returns
    -------
    float
        ``mean_i |approx_i ∩ exact_i| / k``, in ``[0, 1]``.

    Raises
    ------
    InputError
        Shapes that differ or are not 2-D, or non-integer indices.

    Notes
    -----
    Where several samples tie at the k-th distance, an exact search may keep any of them;
    such a tie counts as a miss here, so recall slightly understates the approximation on
    data with many equal distances.
    """
    a, e = np.asarray(approx_idx), np.asarray(exact_idx)
    if a.ndim != 2 or a.shape != e.shape or a.shape[1] == 0:
        raise InputError(
            f"approx_idx and exact_idx must be (n_samples, k) of one shape, got {a.shape} "
            f"and {e.shape}"
        )
    if not (np.issubdtype(a.dtype, np.integer) and np.issubdtype(e.dtype, np.integer)):
        raise InputError(f"indices must be integers, got {a.dtype} and {e.dtype}")
    if a.shape[0] == 0:
        raise InputError("approx_idx and exact_idx hold no samples")
    found = 0
    # Rows in chunks: the (rows, k, k) comparison stays a few MB for any n.
    step = max(1, (4 << 20) // (a.shape[1] ** 2))
    for s in range(0, a.shape[0], step):
        hit = a[s : s + step, :, None] == e[s : s + step, None, :]
        found += int(hit.any(axis=2).sum())
    return found / a.size
